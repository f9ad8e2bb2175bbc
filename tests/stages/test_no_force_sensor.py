"""Demonstrations without a force sensor: motion-capture poses on one topic, joints alone, a demonstration CSV
without wrench columns. They convert (no force columns), fit learns no force model and says so, generate
writes no force profile and says so, and hybrid execution is refused in one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers.cli import DEMOS, ROOT

from dmpctl.io.schema import read_json
from dmpctl.io.tables import read_table

BAGS = ROOT / "fixtures" / "bags"
FORCES = ["fx", "fy", "fz", "tx", "ty", "tz"]


def run(*args):
    from click.testing import CliRunner

    from dmpctl.cli import cli

    return CliRunner().invoke(cli, [str(a) for a in args])


def true_tip(t: np.ndarray) -> np.ndarray:
    """The fixture's ground-truth peg-tip path (fixtures/make_bags.py), an independent truth for convert."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_bags", ROOT / "fixtures" / "make_bags.py")
    mb = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mb)
    return mb.tip_path(t)[0]


@pytest.mark.parametrize("bag", ["mocap_pose.bag", "mocap_posestamped.bag"])
def test_pose_only_ros1_bag_converts_without_force_columns(tmp_path, bag):
    r = run("convert", BAGS / bag, "--out", tmp_path / "task", "--json")
    assert r.exit_code == 0, r.stderr
    row = json.loads(r.stdout)["inputs"][0]
    assert row["force"] is False and any("without a force sensor" in n for n in row["notes"])
    df = read_table(tmp_path / "task" / f"{Path(bag).stem}.csv", "taskspace")
    assert not set(FORCES) & set(df.columns)
    assert list(df.columns) == ["t", "x", "y", "z", "qw", "qx", "qy", "qz", "rx", "ry", "rz"]
    # the converted path is the true one within the 0.1 mm marker noise; a headerless Pose is on receive time
    # (3-4 ms after the stamp the fixture moved at), which shifts the path by up to 0.3 mm at peak speed
    late = 0.0035 if bag == "mocap_pose.bag" else 0.0
    t_motion = df["t"].to_numpy() + row["trimmed_start_s"] + late
    err = np.linalg.norm(df[["x", "y", "z"]].to_numpy() - true_tip(t_motion), axis=1)
    assert np.median(err) < 2.5e-4 and err.max() < 6e-4


def test_task_model_without_force_generates_without_profile_and_refuses_hybrid(tmp_path):
    assert (
        run(
            "convert", BAGS / "mocap_pose.bag", BAGS / "mocap_posestamped.bag", "--out", tmp_path / "task"
        ).exit_code
        == 0
    )
    tasks = sorted((tmp_path / "task").glob("*.csv"))
    r = run("fit", *tasks, "--out", tmp_path / "m.json", "--space", "task", "--json", "--no-plots")
    assert r.exit_code == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["force_model"] is False and [m["name"] for m in summary["models"]] == ["task"]
    assert any("no force model" in n for n in summary["notes"])
    doc = json.loads((tmp_path / "m.json").read_text())
    assert "force" not in doc["dmps"] and {"task", "orientation"} <= set(doc["dmps"])
    # the thesis's joint chain needs joints: refused in one line, naming the file
    r = run("fit", *tasks, "--out", tmp_path / "j.json", "--space", "joint")
    assert (
        r.exit_code == 1 and "needs joint positions" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    )

    r = run("generate", tmp_path / "m.json", "--out", tmp_path / "holes", "--radii", "30", "--per-circle", "4",
            "--no-plots", "--json")  # fmt: skip
    assert r.exit_code == 0, r.stderr
    manifest = read_json(tmp_path / "holes" / "manifest.json", "manifest")
    assert manifest["force_profile"] is None and not (tmp_path / "holes" / "force.csv").exists()
    assert any("no force profile" in n for n in manifest["notes"]) and len(manifest["trajectories"]) == 4

    r = run("execute", tmp_path / "holes", "--strategy", "hybrid", "--out", tmp_path / "runs")
    lines = r.stderr.strip().splitlines()
    assert (
        r.exit_code == 1
        and len(lines) == 1
        and "no force profile" in lines[0]
        and "Traceback" not in r.output
    )
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("source", ["joints-only bag", "demonstration CSV without wrench"])
def test_joint_recordings_without_force_fit_the_joint_chain(tmp_path, source):
    if source == "joints-only bag":
        inputs = [BAGS / "demo_joints_only.mcap"]
    else:
        inputs = []
        for p in DEMOS[:3]:
            pd.read_csv(p).drop(columns=FORCES).to_csv(tmp_path / p.name, index=False)
            inputs.append(tmp_path / p.name)
    r = run("convert", *inputs, "--out", tmp_path / "task")
    assert r.exit_code == 0, r.stderr
    tasks = sorted((tmp_path / "task").glob("*.csv"))
    assert all(not set(FORCES) & set(read_table(p, "taskspace").columns) for p in tasks)
    r = run("fit", *tasks, "--out", tmp_path / "m.json", "--space", "joint", "--json", "--no-plots")
    assert r.exit_code == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["force_model"] is False and [m["name"] for m in summary["models"]] == ["joint", "task"]
    r = run("generate", tmp_path / "m.json", "--out", tmp_path / "holes", "--radii", "30", "--per-circle", "2",
            "--no-plots")  # fmt: skip
    assert r.exit_code == 0, r.stderr
    assert read_json(tmp_path / "holes" / "manifest.json", "manifest")["force_profile"] is None


def test_demonstrations_with_and_without_force_are_not_mixed(tmp_path):
    a = tmp_path / "a.csv"
    pd.read_csv(DEMOS[0]).drop(columns=FORCES).to_csv(a, index=False)
    r = run("convert", a, DEMOS[1], "--out", tmp_path / "task")
    assert r.exit_code == 0, r.stderr
    r = run("fit", *sorted((tmp_path / "task").glob("*.csv")), "--out", tmp_path / "m.json", "--no-plots")
    assert r.exit_code == 1 and "has no force columns" in r.stderr and "all demonstrations" in r.stderr
    assert not (tmp_path / "m.json").exists()
