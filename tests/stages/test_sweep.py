"""dmpctl sweep: the numbers are those of the stage commands run by hand, do not depend on the worker count or
on interruptions, and the summary is what scipy computes from results.csv."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import jsonschema
import pytest
from helpers.cli import run_cli, tiny_plan, with_learned_cells
from scipy.stats import binomtest

from dmpctl.io.schema import load_schema
from dmpctl.stages.sweep import EPISODES_FILE, Interrupted, sweep

TINY_OPTIONS = ("--robots", "0", "--teachers", "1", "--radii", "30", "--per-circle", "2", "--demos", "2",
                "--scaling", "none", "--strategy", "positional,hybrid")  # fmt: skip


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def typed(row: dict[str, str], schema: dict) -> dict:
    """A CSV row as the JSON object its schema describes (empty cells are null)."""
    out = {}
    for k, v in row.items():
        kind = schema["properties"][k].get("type", "number")
        kinds = kind if isinstance(kind, list) else [kind]
        if v == "" and "null" in kinds:
            out[k] = None
        elif "boolean" in kinds:
            out[k] = {"true": True, "false": False}[v]
        elif "integer" in kinds:
            out[k] = int(v)
        elif "number" in kinds or "oneOf" in schema["properties"][k]:
            out[k] = v if v == "all" else float(v)
        else:
            out[k] = v
    return out


def test_sweep_equals_the_commands_run_by_hand(tiny_sweep, tmp_path):
    """record → convert → fit → generate → execute → evaluate through the CLI, as make demo runs them."""
    b = tmp_path

    def ok(*args):
        code, _, err = run_cli(*args)
        assert code == 0, f"{args[0]}: {err}"

    ok("record", "--sim", "--demos", "2", "--seed", "1", "--robot-seed", "0", "--out", b / "bags")
    ok("convert", *sorted((b / "bags").glob("demo_*")), "--out", b / "task")
    ok(
        "fit",
        *sorted((b / "task").glob("*.csv")),
        "--out",
        b / "model.json",
        "--scaling",
        "none",
        "--no-plots",
    )
    ok("generate", b / "model.json", "--out", b / "holes", "--radii", "30", "--per-circle", "2", "--no-plots")
    ok(
        "execute",
        b / "holes",
        "--strategy",
        "positional,hybrid",
        "--robot-seed",
        "0",
        "--out",
        b / "runs",
        "--workers",
        "1",
    )
    ok("evaluate", b / "runs", "--out", b / "report", "--no-plots")
    by_hand = {(r["strategy"], int(r["hole_id"])): r for r in read_csv(b / "report" / "results.csv")}
    swept = read_csv(tiny_sweep / "results.csv")
    assert len(swept) == len(by_hand) == 4
    for r in swept:
        h = by_hand[(r["strategy"], int(r["hole_id"]))]
        assert r["success"] == h["success"] and r["reason"] == h["reason"]
        for col in ("depth_mm", "peak_force_n", "lateral_mm", "radius_mm", "angle_deg"):
            assert float(r[col]) == pytest.approx(float(h[col]), rel=1e-5, abs=1e-9), col


def test_results_and_summary_follow_their_schemas_and_scipy(tiny_sweep):
    res_schema, table_schema = load_schema("sweep_results"), load_schema("sweep_table")
    results = [typed(r, res_schema) for r in read_csv(tiny_sweep / "results.csv")]
    for r in results:
        jsonschema.validate(r, res_schema)
    assert [(r["hole_id"], r["strategy"]) for r in results] == [
        (1, "positional"), (1, "hybrid"), (2, "positional"), (2, "hybrid")]  # fmt: skip
    table = [typed(r, table_schema) for r in read_csv(tiny_sweep / "summary.csv")]
    for row in table:
        jsonschema.validate(row, table_schema)
        mine = [r for r in results if r["strategy"] == row["strategy"]
                and (row["radius_mm"] == "all" or r["radius_mm"] == row["radius_mm"])]  # fmt: skip
        k = sum(r["success"] for r in mine)
        assert (row["n"], row["successes"]) == (len(mine), k)
        ci = binomtest(k, len(mine)).proportion_ci(method="wilson")
        assert (row["ci_low"], row["ci_high"]) == pytest.approx((ci.low, ci.high), abs=1e-9)
    summary = json.loads((tiny_sweep / "summary.json").read_text())
    pooled = next(c for c in summary["comparisons"] if c["radius_mm"] == "all")
    ok = {(r["hole_id"], r["strategy"]): r["success"] for r in results}
    only_a = sum(ok[(h, "positional")] and not ok[(h, "hybrid")] for h in (1, 2))
    only_b = sum(ok[(h, "hybrid")] and not ok[(h, "positional")] for h in (1, 2))
    assert (pooled["only_a"], pooled["only_b"], pooled["pairs"]) == (only_a, only_b, 2)
    expected_p = binomtest(only_a, only_a + only_b).pvalue if only_a + only_b else 1.0
    assert pooled["p_value"] == pytest.approx(expected_p)
    assert summary["ran"] == 4 and summary["provenance"]["cells"][0]["model_sha256"]
    assert (tiny_sweep / "report.html").is_file()


def test_worker_count_and_interruptions_do_not_change_results(tiny_sweep, tmp_path):
    reference = (tiny_sweep / "results.csv").read_bytes()
    two = with_learned_cells(tiny_sweep, tmp_path / "two")
    assert sweep(two, tiny_plan(), workers=2, report=False)["ran"] == 4
    assert (two / "results.csv").read_bytes() == reference

    # interrupted after the first finished episode: that one is kept, nothing else is written
    cut = with_learned_cells(tiny_sweep, tmp_path / "cut")

    def stop(_episode):
        raise KeyboardInterrupt

    with pytest.raises(Interrupted, match=r"interrupted: 1 of 4 episodes done .* --resume runs the other 3"):
        sweep(cut, tiny_plan(), workers=1, on_episode=stop)
    lines = (cut / EPISODES_FILE).read_text().splitlines()
    assert len(lines) == 1 and not (cut / "results.csv").exists()
    # a kill in the middle of the next write leaves half a line: resume drops it and runs exactly 3
    with (cut / EPISODES_FILE).open("a") as fh:
        fh.write(lines[0][: len(lines[0]) // 2])
    ran = []
    summary = sweep(cut, None, resume=True, workers=1, report=False, on_episode=ran.append)
    assert summary["ran"] == 3 and len(ran) == 3
    assert (cut / "results.csv").read_bytes() == reference
    assert len((cut / EPISODES_FILE).read_text().splitlines()) == 4
    # resuming a finished sweep runs nothing and writes the same results
    assert sweep(cut, None, resume=True, report=False)["ran"] == 0
    assert (cut / "results.csv").read_bytes() == reference


def test_sweep_refuses_what_it_cannot_do_with_one_line(tiny_sweep, tmp_path):
    def fails(*args, match):
        code, _, err = run_cli("sweep", *args)
        assert code == 1, err
        assert len(err.strip().splitlines()) == 1 and match in err, err

    fails(*TINY_OPTIONS, "--out", tiny_sweep, match="already holds a sweep: --resume finishes it")
    fails("--out", tiny_sweep, "--resume", "--demos", "3", match="was planned with settings")
    fails("--out", tiny_sweep, "--resume", "--robots", "0-3", match="was planned with robots = [0]")
    fails("--out", tmp_path / "empty", "--resume", match="nothing to resume")
    code, _, err = run_cli("sweep", "--strategy", "banana", "--out", tmp_path / "x")
    assert code == 2 and "unknown strategy 'banana'" in err
    code, _, err = run_cli("sweep", "--robots", "5-2", "--out", tmp_path / "x")
    assert code == 2 and "range runs upwards" in err
    assert not (tmp_path / "x").exists()


def test_resume_through_the_cli_takes_the_plan_and_may_repeat_it(tiny_sweep, tmp_path):
    out = with_learned_cells(tiny_sweep, tmp_path / "again")
    code, _, err = run_cli("sweep", *TINY_OPTIONS, "--out", out, "--workers", "1", "--no-report")
    assert code == 0, err
    # the same options again with --resume are fine (nothing to run); so is --resume alone
    for args in ((*TINY_OPTIONS, "--resume"), ("--resume", "--json")):
        code, out_text, err = run_cli("sweep", *args, "--out", out, "--no-report")
        assert code == 0, err
    assert json.loads(out_text)["ran"] == 0
    assert (out / "results.csv").read_bytes() == (tiny_sweep / "results.csv").read_bytes()


def test_hole_diameter_changes_the_episodes_not_the_learning(tiny_sweep, tmp_path):
    """--hole-diameter is an execution setting: the cells learned in the thesis's hole are the ones the tighter
    hole runs (same learning key, not learned again), and results.csv and summary.json carry its clearance."""
    import dataclasses

    from dmpctl.stages.sweep import SweepPlan

    ref = tiny_plan()
    tight = SweepPlan(ref.robots, ref.teachers, ref.strategies,
                      dataclasses.replace(ref.settings, hole_diameter_mm=10.8))  # fmt: skip
    assert tight.settings.learning_key() == ref.settings.learning_key()
    out = with_learned_cells(tiny_sweep, tmp_path / "tight")
    cell_json = next((out / "cells").glob("*/cell.json"))
    before = cell_json.read_bytes()
    summary = sweep(out, tight, workers=1, report=False)
    assert summary["ran"] == 4 and cell_json.read_bytes() == before  # the cell was not learned again
    assert summary["clearance_mm"] == 0.6 and summary["settings"]["hole_diameter_mm"] == 10.8
    assert json.loads((tiny_sweep / "summary.json").read_text())["clearance_mm"] == 1.8
    res_schema = load_schema("sweep_results")
    rows = [typed(r, res_schema) for r in read_csv(out / "results.csv")]
    for r in rows:
        jsonschema.validate(r, res_schema)
    assert [r["clearance_mm"] for r in rows] == [0.6] * 4
    assert [float(r["clearance_mm"]) for r in read_csv(tiny_sweep / "results.csv")] == [1.8] * 4
    jsonschema.validate(json.loads((out / "plan.json").read_text()), load_schema("sweep_plan"))
