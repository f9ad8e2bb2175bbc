"""Joint-space samples → task-space table: tool point, orientation, base-frame forces (docs/design/learning-chain.md)."""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from dmpctl.dmp.lie import make_continuous
from dmpctl.robot.sensor import wrench_sensor_to_base

#: Frames a wrench may arrive in (its ``frame_id``), and how each is rotated into the robot base frame:
#: the FT300's own frame (tool0 turned +90 deg about z), the flange (the UR drivers' ``tool0``; ROS 1's
#: ``tool0_controller`` is taken with tool0's orientation, the controller's TCP rotation being unknown here),
#: the DH ``base`` (UR RTDE's TCP force) and ``base_link`` (base turned pi about z, the URDF's root).
SENSOR_FRAMES = ("sensor", "robotiq_ft_frame_id", "ft_frame", "robotiq_ft_frame")
TOOL_FRAMES = ("tool0", "tool0_controller", "flange")
BASE_FRAMES = ("base",)
BASE_LINK_FRAMES = ("base_link",)


def rotation_features(rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Quaternions (w, x, y, z; continuous, w >= 0 at the last sample) and unwrapped XYZ Euler angles.

    Euler: extrinsic x-y-z (roll, pitch, yaw), UR's RPY and the thesis's convention. A tool pointing down has
    roll near ±pi, on the seam: ``np.unwrap`` removes the 2*pi jumps in time, and the series is shifted by a
    multiple of 2*pi so that the final roll lies in [0, 2*pi) and pitch and yaw in [-pi, pi): demonstrations
    that end a hair either side of the seam then agree (roll ≈ +pi) instead of differing by 2*pi.
    """
    r = Rotation.from_matrix(rot)
    quat = make_continuous(r.as_quat(scalar_first=True))
    if quat[-1, 0] < 0:
        quat = -quat
    euler = np.unwrap(r.as_euler("xyz"), axis=0)
    low = np.array([0.0, -np.pi, -np.pi])  # the window each final angle is put in
    euler -= 2 * np.pi * np.floor((euler[-1] - low) / (2 * np.pi))
    return quat, euler


def forces_to_base(rot_tool: np.ndarray, wrench: np.ndarray, frame: str) -> np.ndarray:
    """Rotate a wrench series from its frame (sensor, tool0 or base) into the base frame."""
    wrench = np.asarray(wrench, dtype=float)
    if frame in BASE_FRAMES:
        return wrench
    if frame in BASE_LINK_FRAMES:
        return wrench * np.array([-1.0, -1.0, 1.0, -1.0, -1.0, 1.0])
    if frame in TOOL_FRAMES:
        out = np.empty_like(wrench)
        out[:, :3] = np.einsum("tij,tj->ti", rot_tool, wrench[:, :3])
        out[:, 3:] = np.einsum("tij,tj->ti", rot_tool, wrench[:, 3:])
        return out
    if frame in SENSOR_FRAMES:
        return wrench_sensor_to_base(rot_tool, wrench)
    known = ", ".join(SENSOR_FRAMES + TOOL_FRAMES + BASE_FRAMES + BASE_LINK_FRAMES)
    raise ValueError(
        f"wrench frame {frame!r} is not one dmpctl can rotate into the base frame (known: {known})"
    )


def pose_columns(
    t: np.ndarray, p: np.ndarray, rot: np.ndarray, wrench: np.ndarray | None, wrench_frame: str | None
) -> dict[str, np.ndarray]:
    """Task-space columns of a tool path: position, orientation and (with a force sensor) base-frame forces.

    ``wrench`` None (a recording without a force sensor): the force columns are left out, not zero-filled,
    so that fit knows there is no force to learn.
    """
    quat, euler = rotation_features(rot)
    cols: dict[str, np.ndarray] = {"t": t}
    cols.update(dict(zip(("x", "y", "z"), p.T, strict=True)))
    cols.update(dict(zip(("qw", "qx", "qy", "qz"), quat.T, strict=True)))
    cols.update(dict(zip(("rx", "ry", "rz"), euler.T, strict=True)))
    if wrench is not None:
        w_base = forces_to_base(rot, wrench, wrench_frame)
        cols.update(dict(zip(("fx", "fy", "fz", "tx", "ty", "tz"), w_base.T, strict=True)))
    return cols


def task_table(
    robot, t: np.ndarray, q: np.ndarray, wrench: np.ndarray | None, wrench_frame: str | None
) -> pd.DataFrame:
    """The task-space CSV of one demonstration (joint columns kept, for the IK branch and joint fits)."""
    p, rot = robot.fk_batch(q)
    cols = pose_columns(t, p, rot, wrench, wrench_frame)
    cols.update({n: q[:, j] for j, n in enumerate(robot.joint_names)})
    return pd.DataFrame(cols)
