"""Holes turned about the vertical: holes.csv ``yaw_deg``, generate --yaw-spread, the goal orientation turned.

Independent truth: forward kinematics of every trajectory's last sample against Rz(yaw) · R_goal (the model's
goal orientation turned about the base's vertical), for the joint chain (IK of the turned pose) and for the
task-space quaternion DMP (its rollout to the turned goal).
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from helpers.cli import run_cli

from dmpctl.errors import DataError
from dmpctl.robot.model import RobotModel
from dmpctl.scenario import UR_JOINTS
from dmpctl.stages.holes import hole_grid, read_holes


def rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def angle_between(R1: np.ndarray, R2: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(R1.T @ R2) - 1) / 2, -1, 1)))


def test_grid_yaw_is_uniform_in_the_spread_and_seeded():
    a = hole_grid(np.zeros(3), (30, 60), 50, yaw_spread_deg=15.0, seed=3)
    b = hole_grid(np.zeros(3), (30, 60), 50, yaw_spread_deg=15.0, seed=3)
    c = hole_grid(np.zeros(3), (30, 60), 50, yaw_spread_deg=15.0, seed=4)
    assert np.array_equal(a.yaw_deg, b.yaw_deg) and not np.array_equal(a.yaw_deg, c.yaw_deg)
    assert (
        np.abs(a.yaw_deg).max() <= 15.0 and np.abs(a.yaw_deg).max() > 13.0 and np.abs(a.yaw_deg.mean()) < 2.0
    )
    assert a.names[-1] == "yaw_deg" and hole_grid(np.zeros(3)).yaw_deg is None  # untilted: six columns
    with pytest.raises(ValueError, match="yaw spread"):
        hole_grid(np.zeros(3), yaw_spread_deg=-1.0)


@pytest.mark.parametrize("space", ["joint", "task"])
def test_every_goal_orientation_is_turned_with_its_hole(pipeline, tmp_path, space):
    model = pipeline["model"]
    if space == "task":
        model = tmp_path / "task_model.json"
        code, _, err = run_cli("fit", *sorted(pipeline["task"].glob("*.csv")), "--out", model, "--space", "task",
                               "--no-plots")  # fmt: skip
        assert code == 0, err
    outs = {}
    for name, extra in (("flat", ()), ("turned", ("--yaw-spread", "15", "--seed", "2"))):
        outs[name] = tmp_path / name
        code, _, err = run_cli("generate", model, "--out", outs[name], "--radii", "30,150", "--per-circle", "4",
                               "--no-plots", *extra)  # fmt: skip
        assert code == 0, err
    holes = pd.read_csv(outs["turned"] / "holes.csv")
    assert list(holes.columns)[-1] == "yaw_deg" and "yaw_deg" not in pd.read_csv(outs["flat"] / "holes.csv")
    manifest = json.loads((outs["turned"] / "manifest.json").read_text())
    flat = {e["hole_id"]: e for e in json.loads((outs["flat"] / "manifest.json").read_text())["trajectories"]}
    assert manifest["settings"]["yaw_spread_deg"] == 15.0 and manifest["settings"]["seed"] == 2
    R_goal = np.asarray(manifest["goal_rotation"])
    robot = RobotModel.load()
    worst = 0.0
    for e in manifest["trajectories"]:
        yaw = float(holes.loc[holes.hole_id == e["hole_id"], "yaw_deg"].iloc[0])
        assert e["yaw_deg"] == pytest.approx(yaw)
        q_end = pd.read_csv(outs["turned"] / e["file"])[list(UR_JOINTS)].to_numpy()[-1]
        p, R = robot.fk(q_end)
        worst = max(worst, angle_between(R, rz(np.radians(yaw)) @ R_goal))
        # the position goes where it went untilted (the tool turns about its own point)
        assert np.linalg.norm(p - np.array([e["x"], e["y"], e["z"]])) < 1e-4
        # joint space: the yaw is nearly all wrist 3, so the final descent stays on the hole axis
        assert abs(e["axis_deviation_m"] - flat[e["hole_id"]]["axis_deviation_m"]) < 5e-5
    # the joint chain solves the turned pose by IK (settles to 1e-5 rad); the quaternion DMP's rollout ends
    # within its settling tolerance of the turned goal
    assert worst < (2e-5 if space == "joint" else 2e-3), worst


def test_a_hole_list_turns_each_hole_and_bad_yaws_are_refused(pipeline, tmp_path):
    flat = pd.read_csv(pipeline["holes"] / "holes.csv").head(3)
    good = flat[["hole_id", "x", "y", "z"]].assign(yaw_deg=[0.0, 40.0, -90.0])
    good.to_csv(tmp_path / "holes.csv", index=False)
    code, _, err = run_cli("generate", pipeline["model"], "--out", tmp_path / "out", "--holes",
                           tmp_path / "holes.csv", "--no-plots")  # fmt: skip
    assert code == 0, err
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert [e["yaw_deg"] for e in manifest["trajectories"]] == [0.0, 40.0, -90.0]
    good.assign(yaw_deg=[0.0, 200.0, 0.0]).to_csv(tmp_path / "bad.csv", index=False)
    with pytest.raises(DataError, match="outside ±180"):
        read_holes(tmp_path / "bad.csv", np.zeros(3))
    code, _, err = run_cli(
        "generate", pipeline["model"], "--out", tmp_path / "x", "--holes", tmp_path / "bad.csv"
    )
    assert code == 1 and "bad.csv:3:yaw_deg" in err and len(err.strip().splitlines()) == 1
    code, _, err = run_cli("generate", pipeline["model"], "--out", tmp_path / "y", "--holes", tmp_path / "holes.csv",
                           "--yaw-spread", "5")  # fmt: skip
    assert code == 2 and "yaw_deg" in err


def test_unturned_keeps_the_goal_orientation_and_the_holes_yaw(pipeline, tmp_path):
    """generate --unturned (the align strategy's ablation): the holes keep their yaw, the tool does not turn."""
    out = tmp_path / "unturned"
    code, _, err = run_cli("generate", pipeline["model"], "--out", out, "--radii", "60", "--per-circle", "4",
                           "--yaw-spread", "15", "--unturned", "--no-plots")  # fmt: skip
    assert code == 0, err
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["settings"]["turn_with_hole"] is False
    R_goal = np.asarray(manifest["goal_rotation"])
    robot = RobotModel.load()
    assert all(abs(e["yaw_deg"]) > 0 for e in manifest["trajectories"])
    for e in manifest["trajectories"]:
        q_end = pd.read_csv(out / e["file"])[list(UR_JOINTS)].to_numpy()[-1]
        assert angle_between(robot.fk(q_end)[1], R_goal) < 2e-5
