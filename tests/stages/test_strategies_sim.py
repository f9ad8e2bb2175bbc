"""Search and ILC in the MuJoCo cell, through execute and evaluate, and the execute CLI's strategy contract.

The ideal robot (sensor noise only) and one straight trajectory into the taught hole; the manifest puts the
holes 3 mm away in four directions — beyond clearance + chamfer (1.9 mm), where the peg lands on the flat
top: position control cannot insert, hybrid control only by chance, the search must.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers.cli import run_cli
from helpers.execute import descent, write_sim_generate_dir

from dmpctl import scenario
from dmpctl.control.strategies.search import SearchSettings
from dmpctl.io.schema import read_json
from dmpctl.robot.model import RobotModel
from dmpctl.sim.errors import SimErrors
from dmpctl.sim.insertion import LATERAL_TOL_M, MIN_DEPTH_M
from dmpctl.sim.scene import Q_REF
from dmpctl.stages.evaluate import evaluate
from dmpctl.stages.execute import execute_sim

ERRORS = SimErrors.none().with_(force_noise_n=0.1, torque_noise_nm=0.005)
OFFSET_M = 0.003
#: the test's trajectory ends INSERT_DEPTH below the rim (not on the bottom, as the simulated teacher's do)
SETTINGS = {"search": SearchSettings(depth_m=scenario.INSERT_DEPTH)}


@pytest.fixture(scope="module")
def far(tmp_path_factory) -> Path:
    robot = RobotModel.load()
    goal = np.asarray(scenario.TAUGHT_GOAL)
    df = descent(robot, goal, scenario.TOOL_DOWN, Q_REF)
    holes = []
    for k, a in enumerate((30.0, 120.0, 210.0, 300.0)):
        g = goal + OFFSET_M * np.array([np.cos(np.deg2rad(a)), np.sin(np.deg2rad(a)), 0.0])
        holes.append({"hole_id": k + 1, "radius_mm": 3.0, "angle_deg": a, "x": float(g[0]), "y": float(g[1]),
                      "z": float(g[2]), "file": "taught.csv", "samples": len(df), "duration_s": 4.0})  # fmt: skip
    base = tmp_path_factory.mktemp("far")
    return write_sim_generate_dir(base / "holes", holes, {"taught.csv": df}, goal, scenario.TOOL_DOWN)


def test_search_inserts_where_position_and_hybrid_control_do_not(far, tmp_path):
    out = tmp_path / "runs"
    rows = execute_sim(
        far, out, strategy="positional,hybrid,search", workers=2, errors=ERRORS, settings=SETTINGS
    )
    by = {s: [r for r in rows if r["strategy"] == s] for s in ("positional", "hybrid", "search")}
    # measured: position control 0 of 4 (force limit), hybrid 1 of 4 (its compliance slid one peg over the top)
    assert not any(r["success"] for r in by["positional"])
    assert sum(r["success"] for r in by["hybrid"]) < 4
    for r in by["search"]:
        assert r["success"], r
        assert r["depth_mm"] >= 1000 * MIN_DEPTH_M
        assert r["lateral_mm"] <= 1000 * LATERAL_TOL_M
        assert r["peak_force_n"] < 60.0
        doc = read_json(out / "search" / f"hole_{r['hole_id']}.json", "execlog")
        sr = doc["strategy_result"]
        assert sr["outcome"] == "inserted" and sr["search_s"] > 0
        # where the search found the hole: the manifest's 3 mm offset, to within the clearance
        found = np.asarray(sr["found_xy_m"])
        want = OFFSET_M * np.array([np.cos(np.deg2rad(doc["hole"]["angle_deg"])),
                                    np.sin(np.deg2rad(doc["hole"]["angle_deg"]))])  # fmt: skip
        assert np.hypot(*(found - want)) < LATERAL_TOL_M + 0.0003
        assert doc["duration_s"] == pytest.approx(doc["ticks"] * 0.01)
    summary = evaluate([out], tmp_path / "report")
    assert summary["overall"]["search"]["successes"] == 4
    assert summary["durations"]["search"]["search_s"]["n"] == 4
    names = {Path(f).name for f in summary["figures"]}
    assert {"search_paths.png", "hole_map_search.png", "success_vs_radius.png"} <= names


def test_ilc_learns_the_offset_and_its_learned_trajectory_replays_open_loop(far, tmp_path):
    out = tmp_path / "runs"
    rows = execute_sim(
        far, out, strategy="ilc", workers=1, errors=ERRORS, holes=[2], iterations=5, settings=SETTINGS
    )
    # measured: peak force 10.0, 19.8, 14.6, 17.0, 0.9 N with MuJoCo 4.2 (attempts 2-4 meet the chamfer on the
    # way in; with 4.1 the fourth attempt was already the converged one), 9.3 s -> 7.2 s; learned error 2.56 ->
    # 0.03 mm. Holes 1, 3, 4 likewise end below their first attempt's peak within five attempts.
    assert [r["iteration"] for r in rows] == [1, 2, 3, 4, 5] and all(r["success"] for r in rows)
    assert (
        rows[-1]["peak_force_n"] < rows[0]["peak_force_n"] and rows[-1]["duration_s"] < rows[0]["duration_s"]
    )
    docs = [read_json(out / "ilc" / f"hole_2_it{k}.json", "execlog") for k in (1, 2, 3, 4, 5)]
    errors = [d["strategy_result"]["learning"]["error_mm"] for d in docs]
    assert errors[-1] < 0.5 * errors[0]  # convergence, measured
    learned = out / "ilc" / "learned"
    manifest = read_json(learned / "manifest.json", "manifest")
    assert [e["hole_id"] for e in manifest["trajectories"]] == [2]
    replay = execute_sim(learned, tmp_path / "replay", strategy="positional", workers=1, errors=ERRORS)
    assert replay[0]["success"], replay[0]
    summary = evaluate([out], tmp_path / "report", plots=False)
    assert [c["iteration"] for c in summary["convergence"]["ilc"]] == [1, 2, 3, 4, 5]
    assert summary["overall"]["ilc"]["n"] == 1  # the last attempt counts


def test_execute_cli_refuses_what_a_driver_cannot_run_in_one_line(far, tmp_path):
    code, out, err = run_cli(
        "execute", str(far), "--driver", "ros", "--strategy", "hybrid", "--out", str(tmp_path)
    )
    assert code == 2 and "Error: Invalid value for --strategy: --driver ros cannot run hybrid" in err
    code, out, err = run_cli("execute", str(far), "--driver", "rtde", "--strategy", "align", "--dry-run")
    assert code == 2 and "cannot run align" in err
    code, out, err = run_cli(
        "execute", str(far), "--strategy", "positional,spiral", "--out", str(tmp_path / "x")
    )
    assert code == 2 and "unknown strategy 'spiral'" in err and not (tmp_path / "x").exists()
    code, out, err = run_cli("execute", str(far), "--inject", "sensor-melt@1", "--out", str(tmp_path / "y"))
    assert code == 2 and "KIND@SECONDS" in err
    code, out, err = run_cli("execute", str(far), "--strategy", "hybrid", "--holes", "1", "--hole-at-taught", "--inject",
                             "protective-stop@1.5:1", "--out", str(tmp_path / "z"), "--json")  # fmt: skip
    assert code == 0, err
    (row,) = json.loads(out)["results"]
    assert row["reason"] == "protective_stop" and row["duration_s"] == pytest.approx(1.5, abs=0.03)


def test_ilc_learns_the_seats_height_so_its_trajectory_replays_onto_the_bottom_not_into_it(tmp_path):
    """A plan 2 mm below the bottom of the blind hole: position control drives the peg into the seat up to
    the force guard; ILC learns, inside the bore, how far the seat held the peg up, and its learned
    trajectory replays by position control onto the seat (issue 18: hole 35 of robot 3 replayed into it)."""
    depth = scenario.HOLE_DEPTH + 0.002
    robot = RobotModel.load()
    goal = scenario.TAUGHT_HOLE_TOP - np.array([0.0, 0.0, depth])
    df = descent(robot, goal, scenario.TOOL_DOWN, Q_REF)
    g = goal + 0.002 * np.array([np.cos(np.deg2rad(30.0)), np.sin(np.deg2rad(30.0)), 0.0])
    hole = {"hole_id": 1, "radius_mm": 2.0, "angle_deg": 30.0, "x": float(g[0]), "y": float(g[1]),
            "z": float(g[2]), "file": "taught.csv", "samples": len(df), "duration_s": 4.0}  # fmt: skip
    seat = scenario.TAUGHT_HOLE_TOP - np.array([0.0, 0.0, scenario.HOLE_DEPTH])  # taught in the cell: seated
    deep = write_sim_generate_dir(tmp_path / "holes", [hole], {"taught.csv": df}, seat, scenario.TOOL_DOWN)
    settings = {"search": SearchSettings(depth_m=depth)}
    (plain,) = execute_sim(
        deep, tmp_path / "pos", strategy="positional", workers=1, errors=ERRORS, settings=settings
    )
    assert plain["reason"] == "force_limit"  # measured: 128 N
    out = tmp_path / "ilc"
    rows = execute_sim(deep, out, strategy="ilc", workers=1, errors=ERRORS, iterations=5, settings=settings)
    assert all(r["success"] for r in rows)
    # measured: the learned z at the goal 0.82, 1.21, 1.40, 1.50, 1.56 mm (the rest is the arm's and the
    # contact's compliance), peak force 15.0 -> 3.1 N
    z_end = [read_json(out / "ilc" / f"hole_1_it{k}.json", "execlog")["strategy_result"]["learning"]
             ["correction_end_mm"][2] for k in range(1, 6)]  # fmt: skip
    assert all(b > a for a, b in zip(z_end, z_end[1:], strict=False)) and 1.0 < z_end[-1] < 2.0
    (replay,) = execute_sim(out / "ilc" / "learned", tmp_path / "replay", strategy="positional", workers=1,
                            errors=ERRORS)  # fmt: skip
    assert replay["success"] and replay["peak_force_n"] < 0.25 * plain["peak_force_n"], replay
