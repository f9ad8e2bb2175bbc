"""ROS export: goal YAMLs parse (JSON and YAML 1.1) into the trajectory's numbers; the bags read back equal.

Truths: the CSV values written by the test, JSON's and ruamel's YAML 1.1 parsers (independent of the
writer), PyYAML 1.1's float rule (regex from its resolver), rosbags' AnyReader, and ``sh -n`` for the script.
"""

from __future__ import annotations

import json
import math
import re
import subprocess

import numpy as np
import pandas as pd
import pytest
from helpers.gendirs import write_generate_dir
from hypothesis import given, settings
from hypothesis import strategies as st
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from ruamel.yaml import YAML

from dmpctl.errors import SafetyError
from dmpctl.scenario import UR_JOINTS
from dmpctl.stages.ros_export import MAX_GOAL_BYTES, ROS1_ACTION, ROS2_ACTION, export_ros, yaml_float

#: PyYAML's (YAML 1.1) float resolver; a number that does not match is read as int or *string*.
YAML11_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+][0-9]+)?$")
START = np.array([0.1, -1.4, 1.5, -1.7, -1.5708, 0.2])


def _trajectory(T: float, seed: int):
    rng = np.random.default_rng(seed)
    t = np.round(np.arange(0, T + 0.005, 0.01), 10)
    s = t / T
    dq = rng.uniform(-0.3, 0.3, 6)
    Q = START + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, dq) + 1e-7 * rng.standard_normal((len(t), 6))
    Qd = np.outer((30 * s**2 - 60 * s**3 + 30 * s**4) / T, dq)
    Qd[-1] += 1e-4  # a DMP ends close to, not at, rest
    return t, Q, Qd


def _csv(path):
    df = pd.read_csv(path)
    return df["t"].to_numpy(), df[list(UR_JOINTS)].to_numpy(), df[[f"{j}_vel" for j in UR_JOINTS]].to_numpy()


@pytest.fixture
def gen(tmp_path):
    d = tmp_path / "gen"
    d.mkdir()
    t = np.round(np.arange(0, 0.205, 0.01), 10)  # 1 rad of elbow in 0.2 s: min-jerk peak 9.4 rad/s > pi
    s = t / 0.2
    Q = START + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, [0, 0, 1.0, 0, 0, 0])
    Qd = np.outer((30 * s**2 - 60 * s**3 + 30 * s**4) / 0.2, [0, 0, 1.0, 0, 0, 0])
    return write_generate_dir(d, {3: _trajectory(1.0, 0), 5: (t, Q, Qd), 11: _trajectory(20.0, 1)})


def _numbers(text: str) -> list[str]:
    return re.findall(r"(?<![\w\"])-?\d[\d.eE+-]*", text)


@settings(max_examples=300, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False, width=64))
def test_yaml_float_reads_back_as_float_in_json_and_yaml11(v):
    s = yaml_float(v)
    assert YAML11_FLOAT.match(s), s
    assert math.isclose(float(json.loads(s)), v, rel_tol=1e-9, abs_tol=0.0)


def test_ros2_goals_parse_into_the_csv_numbers(gen, tmp_path):
    out = tmp_path / "ros2"
    paths = export_ros(gen, out)
    assert [p.name for p in paths] == [
        "hole_3.goal.yaml",
        "hole_11.goal.yaml",
        "send_goals.sh",
        "trajectories",
    ]
    yaml11 = YAML(typ="safe")
    yaml11.version = (1, 1)
    t, Q, Qd = _csv(gen / "hole_3.csv")
    text = (out / "hole_3.goal.yaml").read_text()
    goal = json.loads(text)
    assert goal == yaml11.load(text)  # the same document for a YAML 1.1 reader
    assert all(YAML11_FLOAT.match(n) or n.isdigit() for n in _numbers(text))
    traj = goal["trajectory"]
    assert traj["joint_names"] == list(UR_JOINTS)
    pts = traj["points"]
    assert len(pts) == len(t)  # a 1 s goal fits on one command line: every point kept
    np.testing.assert_allclose([p["positions"] for p in pts], Q, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose([p["velocities"] for p in pts][:-1], Qd[:-1], rtol=1e-9, atol=1e-12)
    assert pts[-1]["velocities"] == [0.0] * 6
    ns = [p["time_from_start"]["sec"] * 10**9 + p["time_from_start"]["nanosec"] for p in pts]
    assert ns == [round(v * 1e9) for v in t]
    assert all(0 <= p["time_from_start"]["nanosec"] < 10**9 for p in pts)


def test_long_goal_is_decimated_to_fit_one_argument(gen, tmp_path):
    out = tmp_path / "ros2"
    export_ros(gen, out)
    text = (out / "hole_11.goal.yaml").read_text()
    assert len(text.encode()) <= MAX_GOAL_BYTES < 131072
    pts = json.loads(text)["trajectory"]["points"]
    t, Q, _ = _csv(gen / "hole_11.csv")
    times = np.array([p["time_from_start"]["sec"] + p["time_from_start"]["nanosec"] * 1e-9 for p in pts])
    idx = np.searchsorted(t, times - 1e-9)
    np.testing.assert_allclose(t[idx], times, atol=1e-9)  # a subset of the samples …
    assert idx[-1] == len(t) - 1  # … that keeps the goal
    stride = int(idx[1] - idx[0])
    assert stride > 1 and np.all(np.diff(idx)[:-1] == stride)
    np.testing.assert_allclose([p["positions"] for p in pts], Q[idx], rtol=1e-9, atol=1e-12)
    script = (out / "send_goals.sh").read_text()
    assert f"every {stride}th point" in script


def test_script_lines_and_syntax(gen, tmp_path):
    out = tmp_path / "ros2"
    export_ros(gen, out)
    script = out / "send_goals.sh"
    lines = [ln for ln in script.read_text().splitlines() if ln.startswith("ros2 ")]
    action = f"ros2 action send_goal {ROS2_ACTION} control_msgs/action/FollowJointTrajectory"
    assert lines == [f'{action} "$(cat hole_{h}.goal.yaml)"' for h in (3, 11)]
    assert subprocess.run(["sh", "-n", str(script)], check=False).returncode == 0
    (refusal,) = [ln for ln in script.read_text().splitlines() if ln.startswith("# hole 5")]
    assert refusal.startswith("# hole 5 refused, not exported: speed: elbow_joint at ")
    assert not (out / "hole_5.goal.yaml").exists()


def test_nothing_exported_when_every_trajectory_is_refused(gen, tmp_path):
    manifest = json.loads((gen / "manifest.json").read_text())
    manifest["trajectories"] = [e for e in manifest["trajectories"] if e["hole_id"] == 5]
    (gen / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(SafetyError, match="no trajectory passes"):
        export_ros(gen, tmp_path / "out")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("ros1", [False, True])
def test_bag_reads_back_into_the_same_numbers(gen, tmp_path, ros1):
    out = tmp_path / ("ros1" if ros1 else "ros2")
    paths = export_ros(gen, out, ros1=ros1)
    bag = paths[-1]
    assert bag.name == ("trajectories.bag" if ros1 else "trajectories")
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    got = {}
    with AnyReader([bag], default_typestore=store) as reader:
        for conn, _, raw in reader.messages():
            assert conn.msgtype == "trajectory_msgs/msg/JointTrajectory"
            got[conn.topic] = reader.deserialize(raw, conn.msgtype)
    assert sorted(got) == ["/dmpctl/trajectories/hole_11", "/dmpctl/trajectories/hole_3"]
    for hole in (3, 11):
        t, Q, Qd = _csv(gen / f"hole_{hole}.csv")
        msg = got[f"/dmpctl/trajectories/hole_{hole}"]
        assert list(msg.joint_names) == list(UR_JOINTS)
        assert len(msg.points) == len(t)  # the bag keeps every point
        np.testing.assert_array_equal([p.positions for p in msg.points], Q)  # bit for bit
        np.testing.assert_array_equal([p.velocities for p in msg.points][:-1], Qd[:-1])
        np.testing.assert_array_equal(msg.points[-1].velocities, np.zeros(6))
        ns = [p.time_from_start.sec * 10**9 + p.time_from_start.nanosec for p in msg.points]
        assert ns == [round(v * 1e9) for v in t]


def test_ros1_goal_uses_secs_nsecs_and_action_goal_topic(gen, tmp_path):
    out = tmp_path / "ros1"
    export_ros(gen, out, ros1=True)
    goal = json.loads((out / "hole_3.goal.yaml").read_text())
    pt = goal["goal"]["trajectory"]["points"][1]
    assert set(pt["time_from_start"]) == {"secs", "nsecs"} and pt["time_from_start"]["nsecs"] == 10_000_000
    script = (out / "send_goals.sh").read_text()
    assert f"rostopic pub -1 {ROS1_ACTION}/goal control_msgs/FollowJointTrajectoryActionGoal" in script
