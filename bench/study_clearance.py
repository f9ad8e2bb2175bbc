"""`make study-clearance`'s table, figure and page: success against the hole's clearance and tilt.

Reads the sweeps `make study-clearance` ran into DIR (``tilt<T>/d<D>/summary.json``: generate --tilt-spread T
— the holes tilted up to T°, the plans knowing it — and --hole-diameter D; ``misaligned/<name>/summary.json``:
the cell's holes tilted beyond what the plans know) and writes DIR/study.md (the tables, Wilson 95 %
intervals, and the peak force of the successful episodes: median and largest, beside the issue's 60 N),
DIR/success_vs_clearance.png and DIR/report.html; prints the tables. The rates come from the sweeps' own
summaries, the peak forces from their episodes (``episodes.jsonl``): nothing is recomputed but the layout.

    python bench/study_clearance.py build/study-clearance
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path
from typing import Any

PEG_MM = 10.2


def success_peaks(sweep: Path) -> dict[str, list[float]]:
    """Per strategy, the peak force [N] of every successful episode in the sweep (an iterative strategy's last
    attempt), sorted."""
    from dmpctl.stages.sweep import read_episodes

    peaks: dict[str, list[float]] = {}
    for (_, _, _, strategy), e in read_episodes(sweep / "episodes.jsonl", repair=False).items():
        last = e["rows"][-1]
        if last["success"]:
            peaks.setdefault(strategy, []).append(float(last["peak_force_n"]))
    return {k: sorted(v) for k, v in peaks.items()}


def load(out: Path) -> list[dict[str, Any]]:
    """One row per (sweep, strategy): the pooled rate, the worst radius and the sweep's cell."""
    rows = []
    for path in sorted(out.glob("*/*/summary.json")):
        doc = json.loads(path.read_text(encoding="utf-8"))
        group, name = path.parent.parent.name, path.parent.name
        settings = doc["settings"]
        m = re.fullmatch(r"tilt(\d+(?:\.\d+)?)", group)
        all_peaks = success_peaks(path.parent)
        for s in doc["strategies"]:
            mine = [r for r in doc["summary"] if r["strategy"] == s]
            pooled = next(r for r in mine if r["radius_mm"] == "all")
            radii = [r for r in mine if r["radius_mm"] != "all"]
            worst = min(radii, key=lambda r: r["rate"])
            peaks = all_peaks.get(s, [])
            rows.append({
                "group": group, "sweep": name,
                "strategy": s + (" + rotational" if settings.get("rotational") else "")
                + (" + phase stop" if settings.get("phase_stop") else ""),
                "clearance_mm": doc["clearance_mm"],
                "known_tilt_deg": float(m.group(1)) if m else float(settings.get("tilt_spread_deg", 0.0)),
                "unknown_tilt_deg": float(settings.get("hole_tilt_deg", 0.0)),
                "n": pooled["n"], "successes": pooled["successes"], "rate": pooled["rate"],
                "ci_low": pooled["ci_low"], "ci_high": pooled["ci_high"],
                "worst_radius_mm": worst["radius_mm"], "worst_rate": worst["rate"],
                "peak_median_n": peaks[len(peaks) // 2] if peaks else None,
                "peak_max_n": peaks[-1] if peaks else None,
                "robots": len(doc["robots"]), "peak_tilt_deg": max(float(r.get("tilt_deg") or 0.0) for r in mine),
            })  # fmt: skip
    return rows


def ordered(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The grid first (by strategy, clearance wide to tight, tilt), the misaligned cells last."""
    return sorted(rows, key=lambda r: (r["group"] == "misaligned", r["strategy"], -r["clearance_mm"],
                                       r["known_tilt_deg"]))  # fmt: skip


def worst(r: dict[str, Any]) -> str:
    if r["worst_rate"] == 1.0:
        return "100 % at every radius"
    return f"{100 * r['worst_rate']:.0f} % at {r['worst_radius_mm']:g} mm"


def peaks(r: dict[str, Any]) -> str:
    """The successes' peak force: median / largest [N]."""
    return "–" if r["peak_max_n"] is None else f"{r['peak_median_n']:.0f} / {r['peak_max_n']:.0f}"


def markdown(rows: list[dict[str, Any]]) -> str:
    head = ("| strategy | clearance [mm] | tilt known [°] | tilt unknown [°] | success | rate | 95 % CI (Wilson) "
            "| worst radius | peak force of successes, median / max [N] |\n"
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|")  # fmt: skip
    lines = [head]
    for r in ordered(rows):
        lines.append(
            f"| {r['strategy']} | {r['clearance_mm']:g} | ≤ {r['known_tilt_deg']:g} | {r['unknown_tilt_deg']:g} "
            f"| {r['successes']}/{r['n']} | {100 * r['rate']:.1f} % | {100 * r['ci_low']:.1f}–{100 * r['ci_high']:.1f} % "
            f"| {worst(r)} | {peaks(r)} |"
        )
    return "\n".join(lines) + "\n"


def figure(rows: list[dict[str, Any]], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dmpctl.report.png import save_figure

    grid = [r for r in rows if r["group"] != "misaligned"]
    tilts = sorted({r["known_tilt_deg"] for r in grid})
    fig, axes = plt.subplots(1, len(tilts), figsize=(5.5 * len(tilts), 4.2), sharey=True, squeeze=False)
    for ax, t in zip(axes[0], tilts, strict=True):
        for k, s in enumerate(sorted({r["strategy"] for r in grid})):
            mine = sorted((r for r in grid if r["strategy"] == s and r["known_tilt_deg"] == t),
                          key=lambda r: r["clearance_mm"])  # fmt: skip
            x = [r["clearance_mm"] * (1.0 + 0.04 * (k - 1)) for r in mine]  # side by side, not on top
            y = [100 * r["rate"] for r in mine]
            err = [
                [100 * (r["rate"] - r["ci_low"]) for r in mine],
                [100 * (r["ci_high"] - r["rate"]) for r in mine],
            ]
            ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label=s)
        ax.set_xscale("log")
        clearances = sorted({r["clearance_mm"] for r in grid})
        ax.set_xlim(clearances[0] / 1.4, clearances[-1] * 1.4)  # every clearance inside, 0.1 mm too
        ax.set_xticks(clearances)
        ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
        ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        ax.set_xlabel("diametral clearance [mm] (peg Ø 10.2 mm)")
        ax.set_title("upright holes" if t == 0 else f"holes tilted 0–{t:g}° (known to the plans)")
        ax.axhspan(76, 88, color="0.85", zorder=0, label="Gao et al. 2019: 76–88 %")
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("success [%] (Wilson 95 % interval)")
    axes[0][-1].legend(loc="lower left", fontsize=8)
    n = grid[0]["robots"] if grid else 0
    fig.suptitle(f"Success against hole clearance and tilt — {n} simulated robots, make study-clearance")
    return save_figure(fig, path)


def main(argv: list[str]) -> int:
    out = Path(argv[0] if argv else "build/study-clearance")
    rows = load(out)
    if not rows:
        print(f"error: {out}: no sweep summaries (run make study-clearance)", file=sys.stderr)
        return 1
    text = markdown(rows)
    (out / "study.md").write_text(text, encoding="utf-8")
    png = figure(rows, out / "success_vs_clearance.png")
    from dmpctl.report import html
    from dmpctl.report.rates import percent

    body = html.table(
        ("strategy", "clearance [mm]", "tilt known ≤ [°]", "tilt unknown [°]", "successes", "rate",
         "95 % interval (Wilson)", "worst radius", "peak force of successes, median / max [N]"),
        [(r["strategy"], f"{r['clearance_mm']:g}", f"{r['known_tilt_deg']:g}", f"{r['unknown_tilt_deg']:g}",
          f"{r['successes']}/{r['n']}", percent(r["rate"]),
          f"{percent(r['ci_low'])} – {percent(r['ci_high'])}",
          worst(r), peaks(r)) for r in ordered(rows)],
    )  # fmt: skip
    page = html.page("dmpctl — success against hole clearance and tilt",
                     [("Success per cell (pooled over radii)", body),
                      ("Figure", html.image(png, "success against clearance, upright and tilted holes"))])  # fmt: skip
    (out / "report.html").write_text(page, encoding="utf-8")
    print(text)
    print(f"wrote {out / 'study.md'}, {png}, {out / 'report.html'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
