"""convert on real-robot recordings: the committed fixture bags and RTDE log, and a task-space pose bag."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from click.testing import CliRunner

from dmpctl.cli import cli
from dmpctl.io.bags import read_recording
from dmpctl.io.bagwrite import DemoBagWriter
from dmpctl.io.schema import read_json
from dmpctl.io.tables import read_table
from dmpctl.robot.model import RobotModel
from dmpctl.scenario import TAUGHT_GOAL, TOOL_DOWN, UR_JOINTS

BAGS = Path(__file__).resolve().parents[2] / "fixtures" / "bags"


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def test_every_recording_format_converts_to_the_same_demonstration(tmp_path):
    inputs = [
        BAGS / "demo_ros1.bag",
        BAGS / "demo_humble_sqlite3",
        BAGS / "demo_mcap",
        BAGS / "demo_rtde.csv",
    ]
    r = invoke("convert", *inputs, "--out", tmp_path, "--json")
    assert r.exit_code == 0, r.output
    tables = [read_table(tmp_path / f"{p.stem if p.is_file() else p.name}.csv", "taskspace") for p in inputs]
    ref = tables[0]
    for other in tables[1:]:
        # one motion recorded four ways: same joints and tool point on the 100 Hz grid
        n = min(len(ref), len(other))
        np.testing.assert_allclose(other[list(UR_JOINTS)][:n], ref[list(UR_JOINTS)][:n], atol=2e-4)
        np.testing.assert_allclose(other[["x", "y", "z"]][:n], ref[["x", "y", "z"]][:n], atol=2e-4)


def test_a_gap_needs_permission(tmp_path):
    r = invoke("convert", BAGS / "demo_gap.mcap", "--out", tmp_path / "a")
    assert r.exit_code == 1 and "gap of 0.260 s" in r.stderr and not (tmp_path / "a").exists()
    r = invoke("convert", BAGS / "demo_gap.mcap", "--out", tmp_path / "b", "--allow-gaps", "--json")
    assert r.exit_code == 0 and (tmp_path / "b" / "demo_gap.csv").exists()


def min_jerk(s):
    s = np.clip(s, 0, 1)
    return s**3 * (10 - 15 * s + 6 * s**2)


def test_pose_demonstrations_fit_and_generate_without_joints(tmp_path):
    """Tool poses from motion capture: convert → task-space CSV without joints → fit --space task → holes."""
    rng = np.random.default_rng(3)
    q_down = np.array([0.0, 1.0, 0.0, 0.0])  # rotation pi about x: tool pointing down (w, x, y, z)
    bags = []
    for k in range(3):
        start = TAUGHT_GOAL + np.array([0.1 * np.cos(k), 0.1 * np.sin(k), 0.15])
        t = np.arange(0, 4.0 + 0.5 * k, 0.008)
        s = min_jerk((t - 0.5) / (t[-1] - 1.0))
        p = start + s[:, None] * (TAUGHT_GOAL - start) + rng.normal(0, 2e-5, (len(t), 3))
        path = tmp_path / f"mocap_{k}.mcap"
        with DemoBagWriter(path, storage="mcap") as w:
            for i, ti in enumerate(t):
                ns = int(1e9 + ti * 1e9)
                w.write_pose(ns, [*p[i], *q_down])
                if i % 2 == 0:
                    w.write_wrench(ns, np.zeros(6))
        bags.append(path)
    r = invoke("convert", *bags, "--out", tmp_path / "task")
    assert r.exit_code == 0, r.output
    df = read_table(tmp_path / "task" / "mocap_0.csv", "taskspace")
    assert not any(j in df.columns for j in UR_JOINTS)
    tasks = sorted((tmp_path / "task").glob("*.csv"))
    r = invoke("fit", *tasks, "--out", tmp_path / "joint.json", "--space", "joint", "--no-plots")
    assert r.exit_code == 1 and "--space task" in r.stderr  # the thesis chain needs joints: say so
    r = invoke("fit", *tasks, "--out", tmp_path / "m.json", "--space", "task", "--no-plots")
    assert r.exit_code == 0, r.output
    r = invoke(
        "generate", tmp_path / "m.json", "--out", tmp_path / "holes", "--radii", "30", "--per-circle", "4"
    )
    assert r.exit_code == 0, r.output
    manifest = read_json(tmp_path / "holes" / "manifest.json", "manifest")
    robot = RobotModel.load()
    holes = pd.read_csv(tmp_path / "holes" / "holes.csv").set_index("hole_id")
    for e in manifest["trajectories"]:
        q = read_table(tmp_path / "holes" / e["file"], "trajectory")[list(UR_JOINTS)].to_numpy()
        p, rot = robot.fk(q[-1])
        assert np.linalg.norm(p - holes.loc[e["hole_id"], ["x", "y", "z"]].to_numpy(dtype=float)) < 1e-4
        np.testing.assert_allclose(rot[:, 2], TOOL_DOWN[:, 2], atol=1e-6)


def test_bad_recordings_exit_1_with_one_line_and_write_nothing(tmp_path):
    truncated = tmp_path / "truncated.bag"
    data = (BAGS / "demo_ros1.bag").read_bytes()
    truncated.write_bytes(data[: len(data) // 2])
    rtde = tmp_path / "rtde.csv"
    text = (BAGS / "demo_rtde.csv").read_text().splitlines()
    header = text[0].replace("actual_q_3", "actual_x_3")
    rtde.write_text("\n".join([header, *text[1:]]) + "\n")
    for bad, expect in (
        (truncated, str(truncated)),
        (rtde, "actual_q_3"),
        (BAGS / "demo_mcap", "'/no_such_topic' not in the bag"),  # an explicit topic the bag does not have
    ):
        extra = ("--joint-topic", "/no_such_topic") if bad.name == "demo_mcap" else ()
        good = () if extra else (BAGS / "demo_ros1.bag",)  # its output must not survive the failure
        out = tmp_path / f"out_{bad.stem}"
        r = invoke("convert", *good, bad, "--out", out, *extra)
        lines = r.stderr.strip().splitlines()
        assert r.exit_code == 1 and len(lines) == 1 and lines[0].startswith("error: "), r.stderr
        assert expect in lines[0], lines[0]
        assert not out.exists()


def test_wrench_frames_are_rotated_into_the_base_frame(tmp_path):
    """One recording, its wrench labelled in different frames: base-frame forces follow the frame's rotation."""
    from dmpctl.demos.taskspace import forces_to_base

    rot = np.repeat(TOOL_DOWN[None], 3, 0)  # tool0 axes in base: x, -y, -z
    w = np.tile([1.0, 2.0, 3.0, 0.1, 0.2, 0.3], (3, 1))
    np.testing.assert_allclose(forces_to_base(rot, w, "base")[0], w[0])
    np.testing.assert_allclose(forces_to_base(rot, w, "base_link")[0], [-1, -2, 3, -0.1, -0.2, 0.3])
    np.testing.assert_allclose(forces_to_base(rot, w, "tool0")[0], [1, -2, -3, 0.1, -0.2, -0.3])
    # FT300: sensor x = tool0 y, sensor y = -tool0 x (tool0 turned +90 deg about z)
    np.testing.assert_allclose(forces_to_base(rot, w, "robotiq_ft_frame_id")[0, :3], [-2, -1, -3], atol=1e-12)
    r = invoke("convert", BAGS / "demo_mcap", "--out", tmp_path / "a", "--wrench-frame", "mystery")
    assert r.exit_code == 1 and "wrench frame 'mystery'" in r.stderr and "--wrench-frame" in r.stderr
    r = invoke("convert", BAGS / "demo_mcap", "--out", tmp_path / "b", "--wrench-frame", "base")
    assert r.exit_code == 0, r.stderr


def test_still_recordings_convert_with_a_warning_and_fit_refuses_only_still_demos(tmp_path):
    """A recording in which nothing moves converts (one warning line); fit refuses when every
    demonstration is still, naming them, and fits when one of them moves."""
    rng = np.random.default_rng(2)
    q0 = read_recording(BAGS / "demo_mcap").q[0]  # resting where the fixture's demonstration starts
    t = np.arange(0, 3.0, 1 / 125)
    bags = []
    for k in range(2):
        path = tmp_path / f"still{k}.mcap"
        with DemoBagWriter(path) as bag:
            for ti in t:
                ns = 10**18 + int(round(ti * 1e9))
                bag.write_joint_state(ns, UR_JOINTS, q0 + rng.normal(0, 2e-5, 6))
                bag.write_wrench(ns, rng.normal(0, 0.3, 6))
        bags.append(path)
    r = invoke("convert", *bags, "--out", tmp_path / "task")
    assert r.exit_code == 0, r.output
    warnings = [ln for ln in r.stderr.splitlines() if ln.startswith("warning: ")]
    assert len(warnings) == 2 and all("nothing moves" in w for w in warnings), r.stderr
    still = [tmp_path / "task" / f"still{k}.csv" for k in range(2)]
    r = invoke("fit", *still, "--out", tmp_path / "m.json", "--space", "task", "--no-plots")
    lines = r.stderr.strip().splitlines()
    assert r.exit_code == 1 and len(lines) == 1 and "nothing moves in any demonstration" in lines[0], r.stderr
    assert all(str(p) in lines[0] for p in still) and not (tmp_path / "m.json").exists()
    r = invoke("convert", BAGS / "demo_mcap", "--out", tmp_path / "moving")
    assert r.exit_code == 0 and "warning" not in r.stderr
    moving = tmp_path / "moving" / "demo_mcap.csv"
    r = invoke("fit", still[0], moving, "--out", tmp_path / "m.json", "--space", "task", "--no-plots")
    assert r.exit_code == 0, r.stderr  # one still demonstration among moving ones is no refusal
