"""The thesis chain on the fixtures: every hole gets a trajectory that ends at the hole."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from dmpctl.io.schema import read_json
from dmpctl.io.tables import read_table
from dmpctl.models.file import load_model
from dmpctl.robot.model import RobotModel
from dmpctl.scenario import UR_JOINTS


def test_convert_writes_one_task_csv_per_demo(pipeline):
    from helpers.cli import DEMOS

    outs = sorted(p.name for p in pipeline["task"].glob("*.csv"))
    assert outs == [p.name for p in DEMOS]
    df = read_table(pipeline["task"] / outs[0], "taskspace")
    assert np.allclose(np.diff(df["t"]), 0.01)
    q = df[["qw", "qx", "qy", "qz"]].to_numpy()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    # the task-space point is the forward kinematics of the joints in the same row
    robot = RobotModel.load()
    p, _ = robot.fk_batch(df[list(UR_JOINTS)].to_numpy())
    np.testing.assert_allclose(p, df[["x", "y", "z"]].to_numpy(), atol=1e-11)


def test_generate_reaches_all_40_holes(pipeline):
    manifest = read_json(pipeline["holes"] / "manifest.json", "manifest")
    assert len(manifest["trajectories"]) == 40
    assert manifest["refused"] == [] and manifest["unreachable"] == []
    holes = read_table(pipeline["holes"] / "holes.csv", "holes").set_index("hole_id")
    robot = RobotModel.load()
    for entry in manifest["trajectories"]:
        traj = read_table(pipeline["holes"] / entry["file"], "trajectory")
        q_end = traj[list(UR_JOINTS)].to_numpy()[-1]
        p_end, r_end = robot.fk(q_end)
        hole = holes.loc[entry["hole_id"], ["x", "y", "z"]].to_numpy(dtype=float)
        assert np.linalg.norm(p_end - hole) < 1e-4  # within 0.1 mm of its hole
        assert r_end[2, 2] < -0.99999  # tool pointing straight down
        qd_end = traj[[f"{j}_vel" for j in UR_JOINTS]].to_numpy()[-1]
        assert np.abs(qd_end).max() < 1e-3


def test_grid_is_the_thesis_grid(pipeline):
    holes = pd.read_csv(pipeline["holes"] / "holes.csv")
    assert sorted(holes["radius_mm"].unique()) == [30, 60, 90, 120, 150]
    assert (holes.groupby("radius_mm").size() == 8).all()
    model = load_model(pipeline["model"])
    centre = model.taught.goal_position
    d = np.hypot(holes["x"] - centre[0], holes["y"] - centre[1]) * 1000
    np.testing.assert_allclose(d, holes["radius_mm"], atol=1e-6)
    assert np.allclose(holes["z"], np.mean(model.taught.demo_goal_z))


def test_force_profile_and_figures(pipeline):
    force = read_table(pipeline["holes"] / "force.csv", "force")
    traj = read_table(pipeline["holes"] / "hole_1.csv", "trajectory")
    np.testing.assert_array_equal(force["t"], traj["t"])
    assert force["fz"].max() > 5.0  # the insertion's reaction force is learned
    for name in ("model_task.png", "model_joints.png", "model_forces.png", "model_paths.png"):
        assert (pipeline["base"] / name).stat().st_size > 10_000
    assert (pipeline["holes"] / "generated.png").stat().st_size > 10_000


def test_model_records_provenance(pipeline):
    doc = json.loads(pipeline["model"].read_text())
    assert len(doc["provenance"]["inputs"]) == 8
    assert all(len(i["sha256"]) == 64 for i in doc["provenance"]["inputs"])
    assert doc["dmps"]["joint"]["formulation"]["scaling"] == "none"  # the default that inserts
    assert doc["robot"]["tip_frame"] == "tool0"


def test_user_hole_list_and_unreachable_holes(pipeline, tmp_path):
    from click.testing import CliRunner

    from dmpctl.cli import cli

    g = load_model(pipeline["model"]).taught.goal_position
    holes = pd.DataFrame(
        {"hole_id": [7, 8, 9], "x": [g[0] + 0.05, g[0], 2.0], "y": [g[1], g[1] - 0.04, 0.0], "z": [g[2]] * 3}
    )
    holes.to_csv(tmp_path / "holes.csv", index=False)
    run = CliRunner().invoke
    r = run(
        cli,
        [
            "generate",
            str(pipeline["model"]),
            "--out",
            str(tmp_path / "a"),
            "--holes",
            str(tmp_path / "holes.csv"),
        ],
    )
    assert r.exit_code == 1 and "hole 9 is unreachable" in r.stderr and not (tmp_path / "a").exists()
    r = run(cli, ["generate", str(pipeline["model"]), "--out", str(tmp_path / "b"), "--holes", str(tmp_path / "holes.csv"),
                  "--skip-unreachable", "--no-plots"])  # fmt: skip
    assert r.exit_code == 0, r.stderr
    manifest = read_json(tmp_path / "b" / "manifest.json", "manifest")
    assert [e["hole_id"] for e in manifest["trajectories"]] == [7, 8]
    assert [u["hole_id"] for u in manifest["unreachable"]] == [9]
    written = read_table(tmp_path / "b" / "holes.csv", "holes")
    np.testing.assert_allclose(written["radius_mm"][:2], [50.0, 40.0], atol=1e-6)  # computed from x, y
    np.testing.assert_allclose(written["angle_deg"][:2], [0.0, 270.0], atol=1e-6)
