"""Export generated trajectories for the Universal Robots ROS drivers (no ROS installation needed).

Per hole, a ``control_msgs/action/FollowJointTrajectory`` goal as YAML for

* ROS 2: ``ros2 action send_goal /scaled_joint_trajectory_controller/follow_joint_trajectory
  control_msgs/action/FollowJointTrajectory "$(cat hole_<id>.goal.yaml)"`` (``time_from_start`` as
  ``{sec, nanosec}``);
* ROS 1 (``ros1=True``): ``rostopic pub -1 /scaled_pos_joint_traj_controller/follow_joint_trajectory/goal
  control_msgs/FollowJointTrajectoryActionGoal "$(cat hole_<id>.goal.yaml)"`` (``{secs, nsecs}``);

a shell script with one such line per hole, and one bag holding every trajectory at full rate as a
``trajectory_msgs/msg/JointTrajectory`` (ROS 2 mcap directory, or a ROS 1 ``.bag``), written with rosbags.

Choices a user should know about:

* Every trajectory passes the same joint position, speed and acceleration limits as before execution on the
  robot (``dmpctl.robot.limits``); one that fails is not exported, and the script says why.

* The YAML is written in JSON-compatible flow style, so any JSON parser reads it, and every number is
  spelled so that YAML 1.1 (PyYAML, which ``ros2 action`` and ``rostopic`` use) reads it as a float:
  ``1e-05`` would be a *string* to YAML 1.1, so it is written ``1.0e-05``.
* Linux limits a single command-line argument to 128 KiB (MAX_ARG_STRLEN), and a 100 Hz goal with positions
  and velocities takes ~0.2 kB per point. A goal that would not fit keeps every ``stride``-th point (plus the
  last). The controllers interpolate between points with the cubic Hermite spline of positions and
  velocities, so the script's comment states the largest deviation of that spline from the full-rate
  trajectory. The bag always holds every point.
* The last point's velocities are written as exactly zero: the ROS 2 joint_trajectory_controller rejects
  goals ending in motion (``allow_nonzero_velocity_at_trajectory_end`` is false by default); a DMP only
  approaches its goal, so its final velocity is tiny but not zero. The largest value dropped is in the
  script's comment.
* Joint names are in chain order; the controllers map by name, so the driver's alphabetical
  ``/joint_states`` order does not matter. ``header.stamp`` is zero: "start now".
* The bag's topics are ``/dmpctl/trajectories/hole_<id>``, not controller topics, so playing the bag moves
  nothing unless a topic is deliberately remapped onto the controller's ``joint_trajectory`` topic.
"""

from __future__ import annotations

import json
import math
import re
import shlex
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import CubicHermiteSpline

from dmpctl.errors import SafetyError
from dmpctl.io.atomic import staged_dir
from dmpctl.io.generated import HolePlan, read_plans
from dmpctl.robot.limits import check_trajectory
from dmpctl.robot.model import RobotModel
from dmpctl.scenario import UR_JOINTS

ROS2_ACTION = "/scaled_joint_trajectory_controller/follow_joint_trajectory"
ROS2_ACTION_TYPE = "control_msgs/action/FollowJointTrajectory"
ROS1_ACTION = "/scaled_pos_joint_traj_controller/follow_joint_trajectory"
ROS1_GOAL_TYPE = "control_msgs/FollowJointTrajectoryActionGoal"
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
TOPIC_PREFIX = "/dmpctl/trajectories"

#: Linux MAX_ARG_STRLEN is 131072 bytes including the terminating NUL; keep a margin.
MAX_GOAL_BYTES = 120_000


def yaml_float(v: float) -> str:
    """A float that JSON and YAML 1.1 both read back as the same float (10 significant digits)."""
    v = float(v)
    if not math.isfinite(v):
        raise ValueError(f"cannot export a non-finite number: {v}")
    s = f"{v:.10g}"
    if not math.isfinite(float(s)):  # rounding up past the largest double: keep every digit
        s = repr(v)
    mantissa, _, exponent = s.partition("e")
    if "." not in mantissa:
        mantissa += ".0"
    return f"{mantissa}e{exponent}" if exponent else mantissa


def _duration(t: float, ros1: bool) -> tuple[int, int]:
    ns = int(round(t * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


def _point_yaml(q: np.ndarray, qd: np.ndarray, t: float, ros1: bool) -> str:
    sec, nsec = _duration(t, ros1)
    keys = ('"secs"', '"nsecs"') if ros1 else ('"sec"', '"nanosec"')
    pos = ", ".join(yaml_float(v) for v in q)
    vel = ", ".join(yaml_float(v) for v in qd)
    return (
        f'{{"positions": [{pos}], "velocities": [{vel}], '
        f'"time_from_start": {{{keys[0]}: {sec}, {keys[1]}: {nsec}}}}}'
    )


def _wrap(points: list[str], ros1: bool) -> str:
    names = ", ".join(json.dumps(n) for n in UR_JOINTS)
    body = ",\n    ".join(points)
    trajectory = f'{{"joint_names": [{names}],\n  "points": [\n    {body}\n  ]}}'
    if ros1:
        return f'{{"goal": {{"trajectory": {trajectory}}}}}\n'
    return f'{{"trajectory": {trajectory}}}\n'


def _decimate(t: np.ndarray, Q: np.ndarray, Qd: np.ndarray, ros1: bool) -> tuple[str, int, float]:
    """The goal YAML with the smallest stride that fits MAX_GOAL_BYTES; (yaml, stride, max deviation rad)."""
    n = len(t)
    points = [_point_yaml(Q[k], Qd[k], float(t[k]), ros1) for k in range(n)]
    stride = 1
    while True:
        idx = np.unique(np.r_[np.arange(0, n, stride), n - 1])
        text = _wrap([points[k] for k in idx], ros1)
        if len(text.encode()) <= MAX_GOAL_BYTES or len(idx) <= 2:
            break
        stride += 1
    if stride == 1:
        return text, 1, 0.0
    spline = CubicHermiteSpline(t[idx], Q[idx], Qd[idx], axis=0)
    deviation = float(np.abs(spline(t) - Q).max())
    return text, stride, deviation


def _topic(hole_id: int) -> str:
    return f"{TOPIC_PREFIX}/hole_{re.sub(r'[^A-Za-z0-9_]', '_', str(hole_id))}"


def _joint_trajectory_msg(typestore: Any, plan: HolePlan, Qd: np.ndarray, ros1: bool) -> Any:
    types = typestore.types
    Header = types["std_msgs/msg/Header"]
    Time = types["builtin_interfaces/msg/Time"]
    Duration = types["builtin_interfaces/msg/Duration"]
    Point = types["trajectory_msgs/msg/JointTrajectoryPoint"]
    Traj = types[JOINT_TRAJECTORY]
    header = (
        Header(seq=0, stamp=Time(sec=0, nanosec=0), frame_id="")
        if ros1
        else Header(stamp=Time(sec=0, nanosec=0), frame_id="")
    )
    empty = np.zeros(0, dtype=np.float64)
    points = []
    for k in range(len(plan.t)):
        sec, nsec = _duration(float(plan.t[k]), ros1)
        points.append(
            Point(
                positions=np.ascontiguousarray(plan.Q[k], dtype=np.float64),
                velocities=np.ascontiguousarray(Qd[k], dtype=np.float64),
                accelerations=empty,
                effort=empty,
                time_from_start=Duration(sec=sec, nanosec=nsec),
            )
        )
    return Traj(header=header, joint_names=list(UR_JOINTS), points=points)


def _write_bag(path: Path, plans: list[HolePlan], velocities: list[np.ndarray], ros1: bool) -> None:
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    # Receive times: one message per second from now, in manifest order.
    t0 = time.time_ns()
    if ros1:
        from rosbags.rosbag1 import Writer as Writer1

        with Writer1(path) as writer:
            for k, (plan, Qd) in enumerate(zip(plans, velocities, strict=True)):
                conn = writer.add_connection(_topic(plan.hole_id), JOINT_TRAJECTORY, typestore=typestore)
                msg = _joint_trajectory_msg(typestore, plan, Qd, ros1=True)
                writer.write(conn, t0 + k * 1_000_000_000, typestore.serialize_ros1(msg, JOINT_TRAJECTORY))
    else:
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

        with Writer2(path, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
            for k, (plan, Qd) in enumerate(zip(plans, velocities, strict=True)):
                conn = writer.add_connection(_topic(plan.hole_id), JOINT_TRAJECTORY, typestore=typestore)
                msg = _joint_trajectory_msg(typestore, plan, Qd, ros1=False)
                writer.write(conn, t0 + k * 1_000_000_000, typestore.serialize_cdr(msg, JOINT_TRAJECTORY))


def export_ros(
    traj_dir: str | Path, out_dir: str | Path, ros1: bool = False, *, model: RobotModel | None = None
) -> list[Path]:
    """Write goal YAMLs, a send script and a trajectory bag for every hole of a generate output.

    Each trajectory (with its final velocity zeroed) must pass the joint position, speed and acceleration
    limits of ``model`` (default: the UR5); one that fails is left out, with the reason as a comment in the
    script. Returns the paths written: ``hole_<id>.goal.yaml`` per exported hole, ``send_goals.sh``, and the
    bag (``trajectories`` directory for ROS 2, ``trajectories.bag`` for ROS 1). Everything is staged and
    moved into ``out_dir`` only when all of it was written. Raises SafetyError if no trajectory passes.
    """
    plans = read_plans(traj_dir)
    model = model if model is not None else RobotModel.load()
    out_dir = Path(out_dir)
    distro = "ROS 1 (Noetic)" if ros1 else "ROS 2 (Humble/Jazzy)"
    lines = [
        "#!/bin/sh",
        f"# dmpctl export: FollowJointTrajectory goals for the UR {distro} driver, one line per hole.",
        "# Run one line at a time, with the robot at the trajectory's start pose and the driver running.",
        'cd "$(dirname "$0")" || exit 1',
    ]
    goals: list[tuple[str, str]] = []
    exported: list[HolePlan] = []
    velocities: list[np.ndarray] = []
    refused: list[str] = []
    for plan in plans:
        Qd = plan.Qd.copy()
        dropped = float(np.abs(Qd[-1]).max())
        Qd[-1] = 0.0
        problems = check_trajectory(plan.t, plan.Q, Qd, model)
        if problems:
            refused.append(f"hole {plan.hole_id}: {problems[0]}")
            lines.append(f"# hole {plan.hole_id} refused, not exported: {'; '.join(problems)}")
            continue
        exported.append(plan)
        velocities.append(Qd)
        text, stride, deviation = _decimate(plan.t, plan.Q, Qd, ros1)
        name = f"hole_{plan.hole_id}.goal.yaml"
        goals.append((name, text))
        note = f"# hole {plan.hole_id}: {len(plan.t)} points, {plan.t[-1]:.2f} s"
        if stride > 1:
            note += f"; goal keeps every {stride}th point (spline deviation {deviation:.2e} rad)"
        note += f"; final velocity {dropped:.1e} rad/s set to 0"
        if ros1:
            cmd = f'rostopic pub -1 {ROS1_ACTION}/goal {ROS1_GOAL_TYPE} "$(cat {shlex.quote(name)})"'
        else:
            cmd = f'ros2 action send_goal {ROS2_ACTION} {ROS2_ACTION_TYPE} "$(cat {shlex.quote(name)})"'
        lines += [note, cmd]
    if not exported:
        raise SafetyError("no trajectory passes the joint limits: " + "; ".join(refused))
    bag_name = "trajectories.bag" if ros1 else "trajectories"
    with staged_dir(out_dir) as stage:
        for name, text in goals:
            (stage / name).write_text(text, encoding="utf-8")
        script = stage / "send_goals.sh"
        script.write_text("\n".join(lines) + "\n", encoding="utf-8")
        script.chmod(0o755)
        _write_bag(stage / bag_name, exported, velocities, ros1)
    return [out_dir / name for name, _ in goals] + [out_dir / "send_goals.sh", out_dir / bag_name]
