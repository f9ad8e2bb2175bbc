"""dmpctl compare: paired outcomes of two sweeps, counted against a hand tally and scipy's binomial test."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers.cli import run_cli
from scipy.stats import binomtest

from dmpctl.stages.pipeline import StudySettings
from dmpctl.stages.sweep import EPISODES_FILE, PLAN_FILE, SweepPlan, plan_document
from dmpctl.stats import wilson_interval


def write_sweep(out: Path, outcomes: dict[tuple[int, int, int], bool], settings: StudySettings) -> None:
    """A sweep directory of positional episodes with the given outcomes (robot, teacher, hole) -> success."""
    robots = tuple(sorted({k[0] for k in outcomes}))
    teachers = tuple(sorted({k[1] for k in outcomes}))
    out.mkdir(parents=True)
    plan = SweepPlan(robots, teachers, ("positional",), settings)
    (out / PLAN_FILE).write_text(json.dumps(plan_document(plan)))
    radius = {h.hole_id: h.radius_mm for h in plan.holes()}
    lines = []
    for (r, t, h), ok in outcomes.items():
        row = {"robot_seed": r, "teacher_seed": t, "hole_id": h, "radius_mm": radius[h], "angle_deg": 0.0,
               "strategy": "positional", "iteration": 1, "success": ok, "depth_mm": 30.0 if ok else 1.0,
               "peak_force_n": 10.0, "duration_s": 12.0, "reason": "success" if ok else "force_limit",
               "lateral_mm": 0.5}  # fmt: skip
        lines.append(json.dumps({"robot_seed": r, "teacher_seed": t, "hole_id": h, "strategy": "positional",
                                 "rows": [row], "detail": "test"}))  # fmt: skip
    (out / EPISODES_FILE).write_text(
        "\n".join(lines) + "\n" + '{"robot_seed": 9, "cut'
    )  # a line being written


def test_compare_pairs_the_episodes_both_sweeps_ran_and_tests_them_exactly(tmp_path):
    rng = np.random.default_rng(7)
    keys = [(r, t, h) for r in (0, 1, 2) for t in (1, 11) for h in range(1, 41)]
    a = {k: bool(rng.random() < 0.7) for k in keys}
    b = {k: bool(rng.random() < 0.85) for k in keys}
    del b[(2, 11, 40)]  # B has not finished one episode: it is left out of the pairs
    write_sweep(tmp_path / "a", a, StudySettings(space="joint"))
    write_sweep(tmp_path / "b", b, StudySettings(space="task"))
    code, out, err = run_cli("compare", tmp_path / "a", tmp_path / "b", "--strategy", "positional", "--json")
    assert code == 0, err
    s = json.loads(out)
    paired = [k for k in keys if k in b]
    assert s["pairs"] == len(paired) and s["unpaired"] == {"a": 1, "b": 0}
    assert s["settings_differ"] == {"space": ["joint", "task"]}
    only_a = sum(a[k] and not b[k] for k in paired)
    only_b = sum(b[k] and not a[k] for k in paired)
    pooled = s["pooled"]
    assert (pooled["only_a"], pooled["only_b"]) == (only_a, only_b)
    assert pooled["p"] == pytest.approx(binomtest(only_a, only_a + only_b, 0.5).pvalue, rel=1e-12)
    k_b = sum(b[k] for k in paired)
    assert pooled["b"]["successes"] == k_b and pooled["b"]["wilson"] == list(
        wilson_interval(k_b, len(paired))
    )
    for row in s["per_robot"]:
        mine = [k for k in paired if k[0] == row["robot_seed"]]
        assert row["a"]["successes"] == sum(a[k] for k in mine) and row["b"]["n"] == len(mine)
    assert [r["radius_mm"] for r in s["per_radius"]] == [30.0, 60.0, 90.0, 120.0, 150.0]
    assert sum(r["a"]["n"] for r in s["per_radius"]) == len(paired)
    assert (
        (tmp_path / "b" / EPISODES_FILE).read_text().endswith('"cut')
    )  # read beside a running sweep: untouched


def test_compare_refuses_a_strategy_the_sweep_did_not_run_in_one_line(tmp_path):
    write_sweep(tmp_path / "a", {(0, 1, 1): True}, StudySettings())
    code, out, err = run_cli("compare", tmp_path / "a", tmp_path / "a", "--strategy", "hybrid")
    assert code == 1 and "plan.json" in err and "strategy 'hybrid' is not in this sweep" in err
    assert len(err.strip().splitlines()) == 1
