"""Benchmark: the execution strategies on ten simulated robots (robot seeds 0-9, the same teacher).

For every robot seed S: ``make demo``'s chain with ``record --robot-seed S`` (demonstrations and executions
share one robot) → convert → fit ``--scaling none`` → generate (the 40 holes of the thesis grid) → execute
positional, hybrid and search ``--robot-seed S`` → evaluate. Reported: successes per strategy over the
400 holes, whether search ever inserted fewer than hybrid at a radius, the largest peak force of a
successful search (the guard is 60 N), the median episode time of search against position control, the
search times, and every search failure with its reason.

Then ILC and the correction field on robot 0 (``make demo``'s robot): ILC (5 iterations) and, separately,
the search at the 8 holes of the 150 mm circle; the learned trajectories replayed with position control;
``generate --corrections`` from each and position control on the 40 corrected holes. Last, the round peg at
holes turned about the vertical (``generate --yaw-spread 15 --seed 0`` from robot 0's model) against the
untilted grid, per strategy and radius (docs/howto/square-peg.md, "the round peg loses nothing").

Run alone: ``.venv/bin/python bench/run.py bench_strategies`` (≈ 25 min on 2 cores; ``DMPCTL_BENCH_ROBOTS=3``
for fewer robots). Outputs stay in ``build/bench_strategies/``.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "build" / "bench_strategies"
DMPCTL = str(Path(sys.executable).parent / "dmpctl")
STRATEGIES = ("positional", "hybrid", "search")
OUTER = "33,34,35,36,37,38,39,40"  # the 150 mm circle of the thesis grid


def sh(*args: str) -> None:
    subprocess.run(
        [DMPCTL, *args, "--json"], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )


def pipeline(seed: int) -> Path:
    """One robot's demonstrations, model, 40 holes and the three strategies' runs; returns its directory."""
    d = OUT / f"robot_{seed}"
    if (d / "report" / "results.csv").is_file():
        return d  # kept from an earlier run of this benchmark
    shutil.rmtree(d, ignore_errors=True)
    sh("record", "--sim", "--demos", "6", "--seed", "1", "--robot-seed", str(seed), "--out", str(d / "bags"))
    sh("convert", *map(str, sorted((d / "bags").glob("demo_*"))), "--out", str(d / "task"))
    sh(
        "fit",
        *map(str, sorted((d / "task").glob("*.csv"))),
        "--out",
        str(d / "model.json"),
        "--scaling",
        "none",
    )
    sh("generate", str(d / "model.json"), "--out", str(d / "holes"), "--no-plots")
    sh("execute", str(d / "holes"), "--strategy", ",".join(STRATEGIES), "--robot-seed", str(seed), "--out",
       str(d / "runs"))  # fmt: skip
    sh("evaluate", str(d / "runs"), "--out", str(d / "report"), "--no-plots")
    return d


def results(path: Path) -> list[dict]:
    rows = list(csv.DictReader(path.open()))
    for r in rows:
        r["success"] = r["success"] == "true"
        for k in ("radius_mm", "peak_force_n", "duration_s"):
            r[k] = float(r[k])
    return rows


def run() -> list[dict]:
    n_robots = int(os.environ.get("DMPCTL_BENCH_ROBOTS", "10"))
    OUT.mkdir(parents=True, exist_ok=True)
    rows_out: list[dict] = []
    every: list[dict] = []
    worse_than_hybrid = []
    for seed in range(n_robots):
        d = pipeline(seed)
        rows = results(d / "report" / "results.csv")
        for r in rows:
            r["robot"] = seed
        every += rows
        for radius in sorted({r["radius_mm"] for r in rows}):
            ok = {s: sum(r["success"] for r in rows if r["strategy"] == s and r["radius_mm"] == radius)
                  for s in ("hybrid", "search")}  # fmt: skip
            if ok["search"] < ok["hybrid"]:
                worse_than_hybrid.append(f"robot {seed} at {radius:g} mm: {ok['search']} < {ok['hybrid']}")
        per = {s: sum(r["success"] for r in rows if r["strategy"] == s) for s in STRATEGIES}
        rows_out.append({"name": f"robot {seed}: successes of 40", "value": float(per["search"]), "unit": "holes",
                         "note": f"positional {per['positional']}, hybrid {per['hybrid']}, search {per['search']}"})  # fmt: skip
    n = 40 * n_robots
    for s in STRATEGIES:
        k = sum(r["success"] for r in every if r["strategy"] == s)
        rows_out.append({"name": f"{s}: inserted, {n_robots} robots", "value": float(k), "unit": f"of {n}",
                         "note": f"{100 * k / n:.1f} %"})  # fmt: skip
    rows_out.append({"name": "radii where search inserted fewer than hybrid", "value": float(len(worse_than_hybrid)),
                     "unit": f"of {5 * n_robots}", "note": "; ".join(worse_than_hybrid) or "none"})  # fmt: skip
    ok_search = [r for r in every if r["strategy"] == "search" and r["success"]]
    rows_out.append({"name": "peak force of a successful search, largest", "value": max(r["peak_force_n"] for r in ok_search),
                     "unit": "N", "note": f"median {np.median([r['peak_force_n'] for r in ok_search]):.1f} N; guard 60 N"})  # fmt: skip
    med = {s: float(np.median([r["duration_s"] for r in every if r["strategy"] == s])) for s in STRATEGIES}
    rows_out.append({"name": "median episode time, search / position control", "value": med["search"] / med["positional"],
                     "unit": "ratio", "note": f"search {med['search']:.2f} s, positional {med['positional']:.2f} s, "
                                              f"hybrid {med['hybrid']:.2f} s; target <= 2"})  # fmt: skip
    search_s = []
    for seed in range(n_robots):
        for p in sorted((OUT / f"robot_{seed}" / "runs" / "search").glob("hole_*.json")):
            v = (json.loads(p.read_text()).get("strategy_result") or {}).get("search_s")
            if v is not None:
                search_s.append(v)
    if search_s:
        q = np.percentile(search_s, [50, 90, 100])
        rows_out.append({"name": "search time, contact to hole found", "value": float(q[0]), "unit": "s (median)",
                         "note": f"{len(search_s)} searches; p90 {q[1]:.2f} s, max {q[2]:.2f} s"})  # fmt: skip
    failed = [f"robot {r['robot']} hole {r['hole_id']}: {r['reason']}" for r in every
              if r["strategy"] == "search" and not r["success"]]  # fmt: skip
    rows_out.append({"name": "search failures", "value": float(len(failed)), "unit": "episodes",
                     "note": "; ".join(failed) or "none"})  # fmt: skip
    rows_out += learning(OUT / "robot_0")
    rows_out += turned_round(OUT / "robot_0")
    return rows_out


def per_radius(rows: list[dict], strategy: str) -> list[int]:
    """Successes of ``strategy`` at each radius, in increasing radius."""
    radii = sorted({r["radius_mm"] for r in rows})
    return [
        sum(r["success"] for r in rows if r["strategy"] == strategy and r["radius_mm"] == rad)
        for rad in radii
    ]


def turned_round(d: Path) -> list[dict]:
    """The round peg at the grid's holes turned by up to ±15° (the tool turned with each hole) against the
    untilted grid of the same robot and model: a round peg must not care."""
    holes, runs, rep = d / "holes_yaw15", d / "runs_yaw15", d / "report_yaw15"
    if not (rep / "results.csv").is_file():
        for p in (holes, runs, rep):
            shutil.rmtree(p, ignore_errors=True)
        sh(
            "generate",
            str(d / "model.json"),
            "--out",
            str(holes),
            "--yaw-spread",
            "15",
            "--seed",
            "0",
            "--no-plots",
        )
        sh("execute", str(holes), "--strategy", ",".join(STRATEGIES), "--out", str(runs))
        sh("evaluate", str(runs), "--out", str(rep), "--no-plots")
    flat, turned = results(d / "report" / "results.csv"), results(rep / "results.csv")
    out = []
    for s in STRATEGIES:
        a, b = per_radius(flat, s), per_radius(turned, s)
        lost = sum(y < x for x, y in zip(a, b, strict=True))
        out.append({"name": f"round peg, holes turned ±15°: {s}, radii that lost", "value": float(lost),
                    "unit": f"of {len(a)}", "note": f"turned {' '.join(map(str, b))} ({sum(b)}/40) against "
                                                    f"untilted {' '.join(map(str, a))} ({sum(a)}/40); robot 0"})  # fmt: skip
    return out


def learning(d: Path) -> list[dict]:
    """ILC and the correction field on one robot's grid (see the module docstring)."""
    out = []
    ilc, search = d / "ilc_outer", d / "search_outer"
    if not (ilc / "ilc" / "learned" / "manifest.json").is_file():
        shutil.rmtree(ilc, ignore_errors=True)
        sh(
            "execute",
            str(d / "holes"),
            "--strategy",
            "ilc",
            "--iterations",
            "5",
            "--holes",
            OUTER,
            "--out",
            str(ilc),
        )
    if not any((search / "search").glob("hole_*.json")):
        shutil.rmtree(search, ignore_errors=True)
        sh("execute", str(d / "holes"), "--strategy", "search", "--holes", OUTER, "--out", str(search))
    for name, run, extra in (("ILC learned, replayed", ilc / "ilc" / "learned", ()),):
        target = d / "replay"
        if not (target / "positional").is_dir():
            sh("execute", str(run), "--strategy", "positional", "--out", str(target), *extra)
        k, n = positional_rate_dir(target)
        out.append({"name": f"{name} with position control", "value": float(k), "unit": f"of {n}",
                    "note": "the 8 holes of the 150 mm circle after 5 ILC iterations"})  # fmt: skip
    rep = d / "ilc_report"
    if not (rep / "summary.json").is_file():
        sh("evaluate", str(ilc), "--out", str(rep), "--no-plots")
    conv = json.loads((rep / "summary.json").read_text())["convergence"]["ilc"]
    out.append({"name": "ILC median peak force, iteration 1 -> 5", "value": conv[-1]["median_peak_force_n"], "unit": "N",
                "note": " -> ".join(f"{c['median_peak_force_n']:.1f}" for c in conv) + "; successes "
                        + " ".join(f"{c['successes']}/{c['n']}" for c in conv)})  # fmt: skip
    out.append({"name": "ILC median episode time, iteration 1 -> 5", "value": conv[-1]["median_duration_s"], "unit": "s",
                "note": " -> ".join(f"{c['median_duration_s']:.2f}" for c in conv)})  # fmt: skip
    for label, runs in (("search", search), ("ILC", ilc)):
        holes = d / f"corrected_{label.lower()}"
        runs_dir = d / f"corrected_{label.lower()}_runs"
        if not (runs_dir / "positional").is_dir():
            shutil.rmtree(holes, ignore_errors=True)
            sh(
                "generate",
                str(d / "model.json"),
                "--out",
                str(holes),
                "--corrections",
                str(runs),
                "--no-plots",
            )
            sh("execute", str(holes), "--strategy", "positional", "--out", str(runs_dir))
        k, n = positional_rate_dir(runs_dir)
        man = json.loads((holes / "manifest.json").read_text())
        sd = max(max(e["correction_sd_mm"][:2]) for e in man["trajectories"])
        out.append({"name": f"position control on the 40 holes corrected from {label} at 150 mm", "value": float(k),
                    "unit": f"of {n}", "note": f"uncorrected {positional_rate_dir(d / 'runs')[0]}/40; "
                                               f"largest lateral prediction sd {sd:.2f} mm"})  # fmt: skip
    return out


def positional_rate_dir(run: Path) -> tuple[int, int]:
    docs = [json.loads(p.read_text()) for p in sorted((run / "positional").glob("hole_*.json"))]
    return sum(d["success"] for d in docs), len(docs)


if __name__ == "__main__":
    for r in run():
        print(f"{r['name']:<60} {r['value']:10.4g} {r['unit']:<10} {r['note']}")
