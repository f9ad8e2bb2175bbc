"""execute in the MuJoCo simulation: a small grid completes and evaluates; hybrid recovers lateral errors.

The trajectories here are made by the test (straight minimum-jerk descents, nominal IK), not by generate, so
that what is tested is execution alone. Like generate's output they aim at holes placed relative to the
*nominal* model's view of the taught hole: the taught goal is the nominal FK of the joints that put the peg
tip at the true taught goal on the simulated (mis-calibrated) robot, as a demonstration recorded on that robot
would give.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import mujoco
import numpy as np
import pandas as pd
import pytest
from helpers.execute import descent, write_sim_generate_dir

from dmpctl import scenario
from dmpctl.io.schema import read_json
from dmpctl.robot.model import RobotModel
from dmpctl.sim.errors import SimErrors
from dmpctl.sim.insertion import LATERAL_TOL_M, MIN_DEPTH_M
from dmpctl.sim.scene import Q_REF, Scene, solve_tip_ik
from dmpctl.stages.evaluate import evaluate
from dmpctl.stages.execute import classify, execute_sim, plan_jobs, taught_hole_true


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.load()


@pytest.fixture(scope="module")
def grid(tmp_path_factory, robot):
    """Four holes (30 mm and 150 mm, two directions each) on the default mis-calibrated robot."""
    errors = SimErrors(seed=0)
    q_taught = solve_tip_ik(Scene(errors), scenario.TAUGHT_GOAL, scenario.TOOL_DOWN, Q_REF)
    goal, R = robot.fk(q_taught)  # what a demonstration on this robot teaches, in nominal coordinates
    holes, trajs = [], {}
    for hid, (r, a) in enumerate([(30.0, 0.0), (30.0, 180.0), (150.0, 45.0), (150.0, 270.0)], start=1):
        g = goal + r / 1000 * np.array([np.cos(np.deg2rad(a)), np.sin(np.deg2rad(a)), 0.0])
        trajs[f"hole_{hid}.csv"] = descent(robot, g, R, q_taught)
        holes.append({"hole_id": hid, "radius_mm": r, "angle_deg": a, "x": float(g[0]), "y": float(g[1]),
                      "z": float(g[2]), "file": f"hole_{hid}.csv", "samples": 401, "duration_s": 4.0})  # fmt: skip
    base = tmp_path_factory.mktemp("grid")
    return {
        "dir": write_sim_generate_dir(base / "holes", holes, trajs, goal, R),
        "errors": errors,
        "goal": goal,
    }


@pytest.fixture(scope="module")
def grid_run(grid, tmp_path_factory):
    """The grid executed with both strategies over two worker processes."""
    out = tmp_path_factory.mktemp("grid_run") / "runs"
    return out, execute_sim(
        grid["dir"], out, strategy="positional,hybrid", workers=2, errors=grid["errors"], seed=0
    )


def test_small_grid_completes_and_evaluates(grid, grid_run, tmp_path, robot):
    out, rows = grid_run
    assert [(r["strategy"], r["hole_id"]) for r in rows] == [
        (s, h) for s in ("positional", "hybrid") for h in (1, 2, 3, 4)
    ]
    scene = Scene(grid["errors"])
    for r in rows:
        doc = read_json(out / r["strategy"] / f"hole_{r['hole_id']}.json", "execlog")
        log = pd.read_csv(out / r["strategy"] / doc["log_file"])
        assert doc["ticks"] == len(log) > 0
        # the true hole is the true taught rim moved like the hole, plus the sim's hole-estimate error
        rim = taught_hole_true(grid["errors"]) + np.array(
            [doc["hole"]["x"] - grid["goal"][0], doc["hole"]["y"] - grid["goal"][1], 0.0]
        )
        np.testing.assert_allclose(doc["true_hole_rim"], rim + grid["errors"].hole_offset(rim), atol=1e-12)
        # success is exactly the contact-physics criterion on the sim's truths, against the true hole
        inside = doc["final_lateral_m"] <= LATERAL_TOL_M and doc["final_depth_m"] >= MIN_DEPTH_M
        assert doc["success"] == (inside and doc["outcome"] == "completed" and not doc["protective_stop"])
        assert doc["criteria"]["min_depth_m"] == pytest.approx(0.011)
        assert doc["final_depth_m"] == pytest.approx(log["depth_m"].iloc[-1], abs=2e-3)
    # the 30 mm holes: the aim (true tip at the trajectory's end on the true robot) is inside the clearance,
    # so both strategies must insert there
    for hid in (1, 2):
        q_end = pd.read_csv(grid["dir"] / f"hole_{hid}.csv")[list(scenario.UR_JOINTS)].to_numpy()[-1]
        doc = read_json(out / "positional" / f"hole_{hid}.json", "execlog")
        scene.set_joints(q_end)
        mujoco.mj_forward(scene.model, scene.data)
        aim = np.hypot(*(scene.peg_tip_base()[:2] - np.asarray(doc["true_hole_rim"])[:2]))
        assert aim < LATERAL_TOL_M - 1e-4
        assert all(r["success"] for r in rows if r["hole_id"] == hid)

    summary = evaluate([out], tmp_path / "report", manifest=grid["dir"] / "manifest.json")
    assert summary["episodes"] == 8
    for s in ("positional", "hybrid"):
        mine = [r for r in rows if r["strategy"] == s]
        assert summary["overall"][s]["successes"] == sum(r["success"] for r in mine)
    names = {Path(f).name for f in summary["figures"]}
    assert {"hole_map_positional.png", "hole_map_hybrid.png", "success_vs_radius.png", "traces.png"} <= names
    assert "scene.png" in names  # a sim run's report shows the cell


def test_episode_does_not_depend_on_the_worker(grid, grid_run, tmp_path):
    # hole 3 alone, in this process, after no other episode: the same as in the pool, after others
    out, rows = grid_run
    a = execute_sim(
        grid["dir"], tmp_path / "a", strategy="hybrid", workers=1, errors=grid["errors"], holes=[3]
    )
    assert a[0] == next(r for r in rows if r["hole_id"] == 3 and r["strategy"] == "hybrid")
    la = pd.read_csv(tmp_path / "a" / "hybrid" / "hole_3.csv")
    lb = pd.read_csv(out / "hybrid" / "hole_3.csv")
    pd.testing.assert_frame_equal(la, lb)


@pytest.fixture(scope="module")
def lateral(tmp_path_factory, robot):
    """An ideal robot; one trajectory into the taught hole; the manifest moves the 8 holes 1.5 mm away."""
    goal = np.asarray(scenario.TAUGHT_GOAL)
    df = descent(robot, goal, scenario.TOOL_DOWN, Q_REF)
    holes = []
    for k in range(8):
        a = 45.0 * k
        g = goal + 0.0015 * np.array([np.cos(np.deg2rad(a)), np.sin(np.deg2rad(a)), 0.0])
        holes.append({"hole_id": k + 1, "radius_mm": 1.5, "angle_deg": a, "x": float(g[0]), "y": float(g[1]),
                      "z": float(g[2]), "file": "taught.csv", "samples": len(df), "duration_s": 4.0})  # fmt: skip
    base = tmp_path_factory.mktemp("lateral")
    return write_sim_generate_dir(base / "holes", holes, {"taught.csv": df}, goal, scenario.TOOL_DOWN)


def test_hybrid_recovers_a_lateral_error_position_control_does_not(lateral, tmp_path):
    errors = SimErrors.none().with_(force_noise_n=0.1, torque_noise_nm=0.005)
    rows = execute_sim(lateral, tmp_path / "runs", strategy="positional,hybrid", workers=1, errors=errors)
    hyb = [r for r in rows if r["strategy"] == "hybrid"]
    pos = [r for r in rows if r["strategy"] == "positional"]
    # measured: hybrid 8 of 8, position control 5 of 8 (jammed at the entry, stopped by the force limit)
    assert all(r["success"] for r in hyb)
    assert max(r["lateral_mm"] for r in hyb) <= 1000 * LATERAL_TOL_M
    assert sum(r["success"] for r in pos) <= 5 < sum(r["success"] for r in hyb)
    for r in pos:
        if not r["success"]:
            assert r["reason"] in ("force_limit", "protective_stop") and r["depth_mm"] < 1000 * MIN_DEPTH_M


def test_a_second_run_into_the_same_directory_is_refused(tmp_path):
    from dmpctl.errors import DataError
    from dmpctl.stages.execute import execute_sim

    (tmp_path / "runs" / "hybrid").mkdir(parents=True)
    (tmp_path / "runs" / "hybrid" / "hole_1.json").write_text("{}")
    with pytest.raises(DataError, match="already holds 1 execution log"):
        execute_sim(tmp_path / "holes", tmp_path / "runs", strategy="hybrid")


def test_new_holes_sit_at_the_true_taught_hole_plus_delta(grid):
    """Every hole's true rim is the *recorded* true taught hole + Δ + its own 0.2 mm estimate error.

    (Placed at the nominal taught hole + Δ, the error relative to the taught hole was 0–0.4 mm.)
    """
    from dmpctl.drivers.sim import SimDriver

    errors = grid["errors"]
    manifest = json.loads((grid["dir"] / "manifest.json").read_text())
    jobs = plan_jobs(grid["dir"], manifest, ["positional"], None, taught_hole_true(errors))
    driver = SimDriver(errors)
    taught = driver.scene.set_hole(scenario.TAUGHT_HOLE_TOP)  # what record --sim records as hole_true
    np.testing.assert_array_equal(taught, taught_hole_true(errors))
    for job in jobs:
        delta = np.array([job.x - grid["goal"][0], job.y - grid["goal"][1], 0.0])
        true = driver.scene.set_hole(np.array(job.rim_nominal))
        assert np.linalg.norm(true - taught - delta) == pytest.approx(
            errors.hole_estimate_mm * 1e-3, abs=1e-12
        )


class _Log:
    def __init__(self, outcome: str = "completed", stop: str = "", protective_stop: bool = False) -> None:
        self.outcome, self.stop, self.protective_stop = outcome, stop, protective_stop


def test_the_criterion_is_the_true_hole_not_the_planned_depth():
    """Inside and 11 mm deep is inserted, whatever depth was demonstrated or commanded (the 90 %-of-20 mm
    criterion failed a peg at 17.7 mm, inside, at its commanded depth); outside, shallow or stopped is not."""
    assert classify(_Log(), 0.0177, 0.72e-3) == (True, "success")
    assert classify(_Log(), 0.011, 0.0) == (True, "success")
    assert classify(_Log(), 0.0109, 0.0) == (False, "shallow")
    assert classify(_Log(), 0.0008, 0.5e-3) == (False, "shallow")  # held up on the chamfer
    assert classify(_Log(), 0.025, 0.96e-3) == (False, "missed")
    assert classify(_Log(), -0.0001, 3e-3) == (False, "missed")  # on the surface beside the hole
    assert classify(_Log(), float("nan"), float("nan")) == (False, "missed")
    assert classify(_Log("stopped", "force_limit"), 0.03, 0.0) == (False, "force_limit")
    assert classify(_Log(protective_stop=True), 0.03, 0.0) == (False, "protective_stop")


def test_an_insertion_short_of_the_demonstrated_depth_is_a_success(tmp_path, robot):
    """Ideal robot, the taught hole, a trajectory that stops 15 mm deep (75 % of 20, half the seated 30)."""
    goal = np.asarray(scenario.TAUGHT_HOLE_TOP) - [0.0, 0.0, 0.015]
    df = descent(robot, goal, scenario.TOOL_DOWN, Q_REF)
    holes = [{"hole_id": 1, "radius_mm": 0.0, "angle_deg": 0.0, "x": float(goal[0]), "y": float(goal[1]),
              "z": float(goal[2]), "file": "hole_1.csv", "samples": len(df), "duration_s": 4.0}]  # fmt: skip
    gen = write_sim_generate_dir(tmp_path / "holes", holes, {"hole_1.csv": df}, goal, scenario.TOOL_DOWN)
    rows = execute_sim(gen, tmp_path / "runs", strategy="positional", workers=1, errors=SimErrors.none())
    assert rows[0]["success"] and rows[0]["depth_mm"] == pytest.approx(15.0, abs=0.3)
    doc = read_json(tmp_path / "runs" / "positional" / "hole_1.json", "execlog")
    assert doc["seated"] is False


def test_workers_get_one_thread_each_unless_the_user_chose(monkeypatch):
    import os

    from dmpctl.parallel import WORKER_THREADS_ENV, single_threaded_workers

    for k in WORKER_THREADS_ENV:
        monkeypatch.delenv(k, raising=False)
    monkeypatch.setenv("MKL_NUM_THREADS", "3")
    with single_threaded_workers():
        assert os.environ["OPENBLAS_NUM_THREADS"] == "1" and os.environ["OMP_NUM_THREADS"] == "1"
        assert os.environ["MKL_NUM_THREADS"] == "3"  # the user's choice stands
    assert "OPENBLAS_NUM_THREADS" not in os.environ and os.environ["MKL_NUM_THREADS"] == "3"


def test_trajectories_taught_at_another_hole_are_refused(tmp_path, robot):
    """Demonstrations recorded at a hole elsewhere in the workspace (0.36 m from the cell's) ran every episode
    in the air and reported 'missed'; the sim now refuses them in one line naming the manifest."""
    from dmpctl.errors import DataError

    goal = np.array([0.35, -0.35, 0.08])
    traj = descent(robot, goal, scenario.TOOL_DOWN, np.array([0.6, -1.4, 2.0, -2.17, -1.5708, 2.2]), T=1.0)
    hole = {"hole_id": 1, "radius_mm": 0.0, "angle_deg": 0.0, "x": 0.35, "y": -0.35, "z": 0.08,
            "file": "hole_1.csv", "samples": len(traj), "duration_s": 1.0}  # fmt: skip
    d = write_sim_generate_dir(tmp_path / "holes", [hole], {"hole_1.csv": traj}, goal, scenario.TOOL_DOWN)
    with pytest.raises(DataError, match=r"manifest.json: taught 36\d\.\d mm beside .*dmpctl record --sim"):
        execute_sim(d, tmp_path / "runs", strategy="positional", workers=1)
    assert not (tmp_path / "runs").exists()


def test_the_cell_accepts_what_its_hole_captures_and_refuses_more():
    """The threshold is the peg's capture (clearance + chamfers, 1.9 mm) from the nominal reading of the cell's
    own hole, on a mis-calibrated robot (seed 5: its reading is ~14 mm from the true rim) as on an ideal one."""
    from dmpctl.errors import DataError
    from dmpctl.pegs import peg
    from dmpctl.stages.execute import cell_reading, check_taught_in_cell

    capture = peg("round").capture_m
    assert capture == pytest.approx(0.0019)
    for errors in (SimErrors(seed=5), SimErrors.none()):
        seated = bottom = cell_reading(errors, scenario.HOLE_DEPTH)  # the simulated teacher seats the peg
        rim = cell_reading(errors)
        for ok in (seated, seated + [capture - 1e-4, 0, 0], seated + [0, -(capture - 1e-4), 0], rim,
                   rim + [0, 0, capture - 1e-4], bottom - [0, 0, capture - 1e-4]):  # fmt: skip
            check_taught_in_cell(Path("m"), {"taught_goal": list(ok)}, errors, "round")  # no error
        for bad, where in ((seated + [capture + 2e-4, 0, 0], "2.1 mm beside"),
                           (seated + [0, capture + 2e-4, 0], "2.1 mm beside"),
                           (rim + [0, 0, capture + 2e-4], "2.1 mm above its rim"),
                           (bottom - [0, 0, capture + 2e-4], "2.1 mm below its bottom")):  # fmt: skip
            with pytest.raises(DataError, match=rf"^m/manifest.json: taught .*{where} .*captures a round peg only "
                               r"within 1.9 mm .*dmpctl record --sim"):  # fmt: skip
                check_taught_in_cell(Path("m"), {"taught_goal": list(bad)}, errors, "round")
    # the reading of a mis-calibrated robot's hole is far from its true rim: comparing the taught goal with the
    # rim would refuse every recording made on that robot in its own cell
    assert np.hypot(*(cell_reading(SimErrors(seed=5))[:2] - taught_hole_true(SimErrors(seed=5))[:2])) > 0.01


def test_the_fixture_demonstrations_are_refused_in_one_line(tmp_path):
    """The committed fixture demonstrations (taught at the nominal hole, not in the simulated cell) fitted and
    generated ran 40 episodes to the force guard (0/40 in issue 21, nothing said why); now one line, exit 1, naming
    the offset (5.4 mm on robot 0) and what to do, and nothing written."""
    from helpers.cli import DEMOS, run_cli

    assert len(DEMOS) == 8
    assert run_cli("convert", *DEMOS, "--out", tmp_path / "task")[0] == 0
    assert (
        run_cli("fit", *sorted((tmp_path / "task").glob("*.csv")), "--out", tmp_path / "model.json")[0] == 0
    )
    assert run_cli("generate", tmp_path / "model.json", "--out", tmp_path / "holes", "--no-plots")[0] == 0
    code, out, err = run_cli("execute", tmp_path / "holes", "--driver", "sim", "--out", tmp_path / "runs")
    assert code == 1 and out == ""
    assert len(err.strip().splitlines()) == 1, err
    assert re.search(
        r"manifest.json: taught 5\.\d mm beside the simulated cell's taught hole and 18\.\d mm below its rim "
        r"\(robot seed 0.*captures a round peg only within 1\.9 mm.*dmpctl record --sim",
        err,
    ), err
    assert not (tmp_path / "runs").exists()
    assert "execute --hole-at-taught" in err
    # asked, the sim puts its taught hole where they were taught, and says so: hybrid inserts at 30 mm (8 of 8
    # holes there measured; positional 7 of 8)
    code, out, err = run_cli("execute", tmp_path / "holes", "--driver", "sim", "--strategy", "hybrid", "--holes", "1",
                             "--hole-at-taught", "--out", tmp_path / "runs")  # fmt: skip
    assert code == 0, err
    assert "--hole-at-taught: the simulated cell's taught hole is where these trajectories were taught" in err
    doc = read_json(tmp_path / "runs" / "hybrid" / "hole_1.json", "execlog")
    assert doc["success"] and doc["settings"]["hole_at_taught"] is True
    from dmpctl.stages.execute import hole_at_taught_goal

    manifest = json.loads((tmp_path / "holes" / "manifest.json").read_text())
    rim = hole_at_taught_goal(tmp_path, manifest, SimErrors(seed=0), scenario.DEFAULT_TASK_DEPTH)
    np.testing.assert_allclose(doc["settings"]["taught_hole_true"], rim, atol=1e-12)
    code, _, err = run_cli(
        "execute", tmp_path / "holes", "--driver", "ros", "--hole-at-taught", "--out", tmp_path / "r"
    )
    assert code == 2 and "--hole-at-taught places the simulated cell's hole" in err
