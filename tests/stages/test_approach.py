"""generate's approach deviation (horizontal and vertical, against the demonstrated approach carried to each hole)
against the closed form of a DMP's response to a goal moved by dz, and against zero where the chain is exact."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
from click.testing import CliRunner

from dmpctl.cli import cli
from dmpctl.io.schema import read_json
from dmpctl.io.tables import read_table
from dmpctl.models.approach import APPROACH_WINDOW_M
from dmpctl.robot.model import RobotModel
from dmpctl.scenario import UR_JOINTS


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def test_task_chain_vertical_deviation_is_the_attractors_lag_at_another_height(tmp_path, pipeline):
    model_path = tmp_path / "task.json"
    fit = invoke(
        "fit", *sorted(pipeline["task"].glob("*.csv")), "--out", model_path, "--space", "task", "--no-plots"
    )
    assert fit.exit_code == 0, fit.output
    doc = json.loads(model_path.read_text())
    taught = np.array(doc["taught"]["goal_position"], dtype=float)
    taught[2] = np.mean(doc["taught"]["demo_goal_z"])  # the taught hole: the mean demonstrated goal height
    dz = 0.05
    holes = {
        1: taught,  # the taught hole itself: the reference
        2: taught + [0.06, 0.0, 0.0],  # 60 mm aside at the taught height: the shape is kept exactly
        3: taught + [0.0, 0.0, dz],  # 50 mm higher: the attractor lags behind the carried approach
        4: taught + [0.0, 0.0, -dz],
    }
    rows = ["hole_id,x,y,z"] + [
        f"{h},{float(p[0])!r},{float(p[1])!r},{float(p[2])!r}" for h, p in holes.items()
    ]
    (tmp_path / "holes.csv").write_text("\n".join(rows) + "\n")
    gen = invoke(
        "generate", model_path, "--out", tmp_path / "g", "--holes", tmp_path / "holes.csv", "--no-plots"
    )
    assert gen.exit_code == 0, gen.output
    entries = {
        e["hole_id"]: e for e in read_json(tmp_path / "g" / "manifest.json", "manifest")["trajectories"]
    }

    # the reference path by Pinocchio's FK of the taught hole's written trajectory (generate uses the DH chain)
    robot = RobotModel.load()
    traj = read_table(tmp_path / "g" / entries[1]["file"], "trajectory")
    p_ref = robot.fk_batch(traj[list(UR_JOINTS)].to_numpy())[0]
    t = traj["t"].to_numpy()
    t_s = t[
        np.flatnonzero(p_ref[:, 2] > p_ref[-1, 2] + APPROACH_WINDOW_M)[-1] + 1
    ]  # the window's first sample
    fm, tau = doc["dmps"]["task"]["formulation"], doc["dmps"]["task"]["tau"]
    w = np.sqrt(fm["alpha_z"] * fm["beta_z"]) / tau
    lag = (
        dz * (1 + w * t_s) * np.exp(-w * t_s)
    )  # critically damped: y - (y_ref + dz) = -dz (1 + w t) e^(-w t)
    assert lag > 2e-5  # the case has a vertical answer to find (here ~50 µm)

    for h in (1, 2):
        assert abs(entries[h]["approach_vertical_m"]) < 1e-7
    assert entries[1]["approach_horizontal_m"] < 1e-7
    # the lateral offset leaves only the attractor's own lag in x, largest at the window's start as well
    assert abs(entries[2]["approach_horizontal_m"] - 0.06 * (1 + w * t_s) * np.exp(-w * t_s)) < 1e-8
    assert abs(entries[3]["approach_vertical_m"] - -lag) < 1e-8  # below the carried approach: negative
    assert abs(entries[4]["approach_vertical_m"] - lag) < 1e-8
    for h in (3, 4):
        assert entries[h]["approach_horizontal_m"] < 1e-8


def test_joint_chain_deviation_equals_a_recomputation_by_pinocchio(tmp_path, pipeline):
    """The thesis's joint chain warps the approach (Fig. 4.7); generate's figures equal the deviation recomputed
    from the written trajectories with Pinocchio's FK (generate uses the DH chain), at the taught hole 0."""
    doc = json.loads(pipeline["model"].read_text())
    taught = np.array(doc["taught"]["goal_position"], dtype=float)
    taught[2] = np.mean(doc["taught"]["demo_goal_z"])
    angles = np.deg2rad([0.0, 90.0, 180.0, 270.0])
    holes = [taught] + [taught + 0.15 * np.array([np.cos(a), np.sin(a), 0.0]) for a in angles]
    rows = ["hole_id,x,y,z"] + [
        f"{h},{float(p[0])!r},{float(p[1])!r},{float(p[2])!r}" for h, p in enumerate(holes, 1)
    ]
    (tmp_path / "holes.csv").write_text("\n".join(rows) + "\n")
    gen = invoke("generate", pipeline["model"], "--out", tmp_path / "g", "--holes", tmp_path / "holes.csv",
                 "--no-plots")  # fmt: skip
    assert gen.exit_code == 0, gen.output
    entries = {
        e["hole_id"]: e for e in read_json(tmp_path / "g" / "manifest.json", "manifest")["trajectories"]
    }
    robot = RobotModel.load()
    paths = {
        h: robot.fk_batch(read_table(tmp_path / "g" / e["file"], "trajectory")[list(UR_JOINTS)].to_numpy())[0]
        for h, e in entries.items()
    }
    ref = paths[1]
    start = np.flatnonzero(ref[:, 2] > ref[-1, 2] + APPROACH_WINDOW_M)[-1] + 1
    assert abs(entries[1]["approach_vertical_m"]) < 1e-6 and entries[1]["approach_horizontal_m"] < 1e-6
    for h in range(2, 6):
        d = paths[h][start:] - (ref[start:] + holes[h - 1] - holes[0])
        vertical = d[np.abs(d[:, 2]).argmax(), 2]
        assert abs(entries[h]["approach_vertical_m"] - vertical) < 1e-6
        assert abs(entries[h]["approach_horizontal_m"] - np.linalg.norm(d[:, :2], axis=1).max()) < 1e-6
    # the warp this measures is there: millimetres at 150 mm, on opposite sides for opposite holes
    assert max(abs(entries[h]["approach_vertical_m"]) for h in range(2, 6)) > 1e-3


def test_execute_logs_and_evaluate_reports_each_holes_approach_deviation(tmp_path, pipeline):
    """The manifest's figures travel with the episodes: each log's hole carries them, results.csv has them in
    mm per hole, and a radius's row the largest horizontal one and the vertical one of largest magnitude."""
    doc = json.loads(pipeline["model"].read_text())
    taught = np.array(doc["taught"]["goal_position"], dtype=float)
    taught[2] = np.mean(doc["taught"]["demo_goal_z"])
    holes = [taught + 0.15 * np.array([np.cos(a), np.sin(a), 0.0]) for a in np.deg2rad([45.0, 225.0])]
    rows = ["hole_id,x,y,z"] + [f"{h},{p[0]:.17g},{p[1]:.17g},{p[2]:.17g}" for h, p in enumerate(holes, 1)]
    (tmp_path / "holes.csv").write_text("\n".join(rows) + "\n")
    gen = invoke("generate", pipeline["model"], "--out", tmp_path / "g", "--holes", tmp_path / "holes.csv",
                 "--no-plots")  # fmt: skip
    assert gen.exit_code == 0, gen.output
    entries = read_json(tmp_path / "g" / "manifest.json", "manifest")["trajectories"]
    run = invoke(
        "execute", tmp_path / "g", "--strategy", "positional", "--hole-at-taught", "--out", tmp_path / "runs"
    )
    assert run.exit_code == 0, run.output
    for e in entries:
        logged = read_json(tmp_path / "runs" / "positional" / f"hole_{e['hole_id']}.json", "execlog")["hole"]
        assert logged["approach_vertical_m"] == e["approach_vertical_m"]
        assert logged["approach_horizontal_m"] == e["approach_horizontal_m"]
    ev = invoke("evaluate", tmp_path / "runs", "--out", tmp_path / "report", "--no-plots")
    assert ev.exit_code == 0, ev.output
    assert "approach Δxy / Δz [mm]" in ev.output
    results = pd.read_csv(tmp_path / "report" / "results.csv")
    by_hole = {e["hole_id"]: e for e in entries}
    for _, r in results.iterrows():
        e = by_hole[int(r["hole_id"])]
        assert abs(r["approach_z_mm"] - 1000 * e["approach_vertical_m"]) < 1e-5
        assert abs(r["approach_xy_mm"] - 1000 * e["approach_horizontal_m"]) < 1e-5
    (row,) = json.loads((tmp_path / "report" / "summary.json").read_text())["per_radius"]
    vertical = [1000 * e["approach_vertical_m"] for e in entries]
    assert row["max_approach_z_mm"] == max(vertical, key=abs)
    assert row["max_approach_xy_mm"] == max(1000 * e["approach_horizontal_m"] for e in entries)
    # opposite holes of the joint chain are warped to opposite sides: the signed largest is not the largest
    assert vertical[0] * vertical[1] < 0


def test_the_default_chain_keeps_the_approach_within_half_a_millimetre_at_every_hole(tmp_path, pipeline):
    """Issue 18's goal for the default generalisation: vertical warp <= 0.5 mm over the last 35 mm at every hole
    of the thesis grid to 150 mm (the joint chain: millimetres, the test above)."""
    model = tmp_path / "default.json"
    fit = invoke("fit", *sorted(pipeline["task"].glob("*.csv")), "--out", model, "--no-plots")
    assert fit.exit_code == 0, fit.output
    assert json.loads(model.read_text())["space"] == "task"
    gen = invoke("generate", model, "--out", tmp_path / "g", "--no-plots")
    assert gen.exit_code == 0, gen.output
    entries = read_json(tmp_path / "g" / "manifest.json", "manifest")["trajectories"]
    assert len(entries) == 40 and max(e["radius_mm"] for e in entries) == 150.0
    assert max(abs(e["approach_vertical_m"]) for e in entries) <= 0.5e-3
    assert max(e["approach_horizontal_m"] for e in entries) <= 0.5e-3
