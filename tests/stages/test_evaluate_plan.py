"""evaluate and the run plan: every strategy of the executor is counted, and a plan without its logs is
incomplete (exit 1 unless allowed); the rates carry Wilson intervals."""

from __future__ import annotations

import json

import pytest
from helpers.cli import run_cli
from helpers.execlogs import write_log
from scipy.stats import binomtest

from dmpctl.io.runplan import read_run_plan, write_run_plan


def test_every_strategy_is_counted_with_its_interval(tmp_path):
    run = tmp_path / "run"
    for strategy, outcomes in {"positional": [1, 0, 0], "search": [1, 1, 0], "ilc": [1, 1, 1]}.items():
        for hole, ok in enumerate(outcomes, start=1):
            write_log(run, strategy, hole, 30.0, 120.0 * hole, bool(ok))
    code, out, err = run_cli("evaluate", run, "--out", tmp_path / "report", "--no-plots", "--json")
    assert code == 0, err
    summary = json.loads(out)
    assert set(summary["strategies"]) == {"positional", "search", "ilc"}
    pooled = {r["strategy"]: r for r in summary["rates"] if r["radius_mm"] == "all"}
    for strategy, k in (("positional", 1), ("search", 2), ("ilc", 3)):
        ci = binomtest(k, 3).proportion_ci(method="wilson")
        assert (pooled[strategy]["successes"], pooled[strategy]["n"]) == (k, 3)
        assert (pooled[strategy]["ci_low"], pooled[strategy]["ci_high"]) == pytest.approx((ci.low, ci.high))
    assert summary["plan"] == {"planned": 0, "found": 0, "complete": True}  # no plan.json: nothing to compare


def test_a_plan_with_missing_logs_is_incomplete(tmp_path):
    run = tmp_path / "run"
    for hole in (1, 2, 3):
        write_log(run, "positional", hole, 30.0, 0.0, True)
    write_run_plan(run, [("positional", h) for h in (1, 2, 3, 4)] + [("hybrid", 1)], {"tool": "test"})
    code, _, err = run_cli("evaluate", run, "--out", tmp_path / "report", "--no-plots")
    assert code == 1
    assert "incomplete: 3 of 5 planned episodes have logs (2 missing, e.g. hole 4 positional)" in err
    code, out, err = run_cli("evaluate", run, "--out", tmp_path / "report", "--allow-incomplete", "--json")
    assert code == 0, err
    assert json.loads(out)["plan"] == {"planned": 5, "found": 3, "complete": False}
    # a second execute into the same directory (another strategy) keeps the plan of the logged one
    write_run_plan(run, [("hybrid", 1), ("hybrid", 2)], {"tool": "test"})
    assert read_run_plan(run) == [("positional", h) for h in (1, 2, 3, 4)] + [("hybrid", 1), ("hybrid", 2)]
