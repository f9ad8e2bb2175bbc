"""generate --goal-orientation: the demonstrated goal orientation (default) or straight down."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from helpers.cli import run_cli

from dmpctl.robot.model import RobotModel
from dmpctl.scenario import UR_JOINTS


@pytest.mark.parametrize("orientation", ["taught", "down"])
def test_every_hole_ends_with_the_chosen_tool_orientation(pipeline, tmp_path, orientation):
    out = tmp_path / orientation
    code, _, err = run_cli("generate", pipeline["model"], "--out", out, "--radii", "30,150", "--per-circle", "4",
                           "--goal-orientation", orientation, "--no-plots")  # fmt: skip
    assert code == 0, err
    taught = np.asarray(json.loads(pipeline["model"].read_text())["taught"]["goal_rotation"])
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["settings"]["goal_orientation"] == orientation
    R_goal = np.asarray(manifest["goal_rotation"])
    if orientation == "taught":
        np.testing.assert_array_equal(R_goal, taught)
    else:
        np.testing.assert_allclose(R_goal[:, 2], [0.0, 0.0, -1.0], atol=1e-15)  # tool z straight down
        yaw = np.arctan2(R_goal[1, 0], R_goal[0, 0])
        assert yaw == pytest.approx(np.arctan2(taught[1, 0], taught[0, 0]), abs=1e-12)
    robot = RobotModel.load()
    for e in manifest["trajectories"]:
        q_end = pd.read_csv(out / e["file"])[list(UR_JOINTS)].to_numpy()[-1]
        _, R = robot.fk(q_end)
        np.testing.assert_allclose(R, R_goal, atol=2e-5)  # the rollout settles at the IK goal (1e-5 rad)


def test_an_unknown_goal_orientation_is_a_usage_error(pipeline, tmp_path):
    code, _, err = run_cli("generate", pipeline["model"], "--out", tmp_path / "x", "--goal-orientation", "up")
    assert code == 2 and "goal-orientation" in err
