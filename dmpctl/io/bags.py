"""Read a demonstration recorded as a ROS 1 / ROS 2 bag into a :class:`Recording`.

Accepted inputs (rosbags 0.11.9, docs/design/learning-chain.md): a ROS 1 ``.bag``, a ROS 2 bag directory (``metadata.yaml``
with sqlite3 or mcap storage) and bare ``.mcap`` / ``.db3`` files — rosbags' ``rosbag2.Reader`` opens the
storage file directly, so no temporary metadata is needed. Bags with and without embedded message definitions
are read: Humble-era sqlite3 bags carry none, so a default typestore (Noetic for ROS 1, Humble for ROS 2, both
with the Robotiq ``ft_sensor`` type registered) is always passed.

Topics are found by message type, one topic per role:

=========  ==========================================  =========================================
role       preferred (header stamp)                    fallback (no header: receive time)
=========  ==========================================  =========================================
joints     ``sensor_msgs/msg/JointState``              —
wrench     ``geometry_msgs/msg/WrenchStamped``         ``robotiq_ft_sensor/msg/ft_sensor``
pose       ``geometry_msgs/msg/PoseStamped``,          ``geometry_msgs/msg/Pose``; then
           ``TransformStamped`` (vicon_bridge),        ``tf2_msgs/msg/TFMessage`` (/tf, one
           ``PoseWithCovarianceStamped``,              child frame: ``tf_child``, or the only
           ``nav_msgs/msg/Odometry``                   one; not read beside joint states)
=========  ==========================================  =========================================

A stamped type is preferred over the headerless one (the FT300 ROS 1 node publishes the same reading as both
``robotiq_ft_wrench`` and ``robotiq_ft_sensor``); two candidates of the same kind (e.g. the UR driver's
``/wrench`` estimate next to ``/robotiq_ft_wrench``) are an error that lists them. A recording needs joints
or a tool pose; a task-space recording (a pose stream, no JointState: motion capture, teleoperation) is read
without joints, and otherwise the pose stream is optional (an ambiguous or empty one is left out, with a
note). The wrench is optional too: a set-up without a force sensor records joints or poses alone (or leaves an
advertised wrench topic empty), and the recording then has no wrench (said in its notes); ``--wrench-topic``
makes it required.

Times are aligned on ``header.stamp``: the bag's log (receive) time includes transport latency and jitter.
Receive time is used only for messages without a header, and the :class:`Recording` says so.

Speed: messages are not deserialised one by one. The first message of a topic is walked to find its byte
layout (CDR or ROS 1); every message with the same length and the same constant bytes (frame id, joint
names, sequence lengths) is then decoded at once with numpy views. The layout is cross-checked against
rosbags' own deserialiser on the first message, and any message that does not fit falls back to it.
"""

from __future__ import annotations

import contextlib
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from dmpctl.errors import DataError
from dmpctl.io.robotiq import FT_FRAME_ID, FT_SENSOR_TYPE, register_robotiq
from dmpctl.scenario import UR_JOINTS

if TYPE_CHECKING:  # rosbags is imported where a bag is read: 0.1 s that a CSV-only convert does not need
    from rosbags.typesys.store import Typestore

JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TRANSFORM_STAMPED = "geometry_msgs/msg/TransformStamped"  # vicon_bridge, one topic per tracked object
POSE_COV_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped"
ODOMETRY = "nav_msgs/msg/Odometry"
POSE = "geometry_msgs/msg/Pose"
#: /tf: many child frames per topic, one of them the tool (``tf/tfMessage`` is the old ROS 1 name)
TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
#: pose types with a std_msgs/Header, and whether a child_frame_id string follows the header
STAMPED_POSES = {POSE_STAMPED: False, TRANSFORM_STAMPED: True, POSE_COV_STAMPED: False, ODOMETRY: True}

#: Per role: tiers of accepted message types, most preferred first.
ROLE_TYPES: dict[str, tuple[tuple[str, ...], ...]] = {
    "joints": ((JOINT_STATE,),),
    "wrench": ((WRENCH_STAMPED,), (FT_SENSOR_TYPE,)),
    "pose": (tuple(STAMPED_POSES), (POSE,), TF_TYPES),
}


@dataclass(frozen=True, eq=False)
class Recording:
    """One demonstration as recorded: each stream at its own rate and on its own time stamps.

    All times are float seconds relative to ``t0_ns`` (the earliest time of any stream used), so that
    sub-microsecond resolution survives the float conversion. Joint arrays are in chain order
    (``joint_names`` == ``dmpctl.scenario.UR_JOINTS``), mapped by name from the order the driver published.
    """

    source: Path
    t0_ns: int
    joint_names: tuple[str, ...]
    joint_t: np.ndarray | None  # (N,) s; None only for a task-space recording (pose, no joint states)
    q: np.ndarray | None  # (N, 6) rad
    qd: np.ndarray | None  # (N, 6) rad/s, None if the stream has no velocities
    wrench_t: np.ndarray | None  # (M,) s; None: recorded without a force sensor
    wrench: np.ndarray | None  # (M, 6) fx fy fz [N] tx ty tz [N m], in wrench_frame
    wrench_frame: str | None
    wrench_time_source: str | None  # "header" | "receive" | "controller" (RTDE)
    joint_time_source: str | None = "header"
    pose_t: np.ndarray | None = None  # (K,) s
    pose: np.ndarray | None = None  # (K, 7) x y z [m] qw qx qy qz
    pose_frame: str | None = None
    pose_time_source: str | None = None
    #: role ("joints", "wrench", "pose") -> topic (or CSV column group) used
    topics: dict[str, str] = field(default_factory=dict)
    #: topic -> number of messages read
    message_counts: dict[str, int] = field(default_factory=dict)
    #: receive (bag log) times of the same messages, s from t0_ns; None where the source has none
    joint_receive_t: np.ndarray | None = None
    wrench_receive_t: np.ndarray | None = None
    pose_receive_t: np.ndarray | None = None
    #: anything the reader had to decide on the user's behalf (dropped duplicates, zero stamps, ...)
    notes: tuple[str, ...] = ()


# ------------------------------------------------------------------------------------------------------
# Byte layout of one message, found by walking the first message of a topic.
# ------------------------------------------------------------------------------------------------------


class _NoLayout(Exception):
    """The message cannot be decoded by the fixed-layout fast path (the slow path takes it)."""


class _Walk:
    """Cursor over one serialised message that records where fields and constant bytes lie.

    CDR (ROS 2, OMG XCDR1 as rosbags and Fast-DDS write it): a 4-byte encapsulation header, then every
    primitive aligned to its own size relative to the end of that header; strings carry their NUL.
    ROS 1: no header, no alignment, strings without NUL. Only little-endian CDR takes the fast path.
    """

    def __init__(self, raw: bytes, cdr: bool) -> None:
        if cdr and (len(raw) < 4 or raw[1] != 1):
            raise _NoLayout
        self.raw = raw
        self.cdr = cdr
        self.base = 4 if cdr else 0
        self.pos = self.base
        self.const: list[tuple[int, int]] = [(0, self.base)] if cdr else []

    def _align(self, n: int) -> None:
        if self.cdr:
            self.pos += -(self.pos - self.base) % n

    def _take(self, size: int, align: int) -> int:
        self._align(align)
        if self.pos + size > len(self.raw):
            raise _NoLayout
        off = self.pos
        self.pos += size
        return off

    def value(self, size: int, count: int = 1) -> int:
        """Offset of ``count`` values of ``size`` bytes (the part that changes from message to message)."""
        return self._take(size * count, size)

    def const_u32(self) -> int:
        off = self._take(4, 4)
        self.const.append((off, off + 4))
        return struct.unpack_from("<I", self.raw, off)[0]

    def const_string(self) -> str:
        n = self.const_u32()
        off = self._take(n, 1)
        self.const.append((off, off + n))
        text = self.raw[off : off + n]
        return (text[:-1] if self.cdr and text.endswith(b"\0") else text).decode("utf-8", "replace")

    def header(self) -> tuple[int, int, str]:
        """std_msgs/Header: (offset of stamp seconds, offset of nanoseconds, frame_id)."""
        if not self.cdr:
            self.value(4)  # ROS 1 seq, not used
        sec = self.value(4)
        nsec = self.value(4)
        return sec, nsec, self.const_string()

    def f64_sequence(self) -> tuple[int, int]:
        """float64[]: (offset, count)."""
        n = self.const_u32()
        return (self.value(8, n) if n else self.pos), n


@dataclass(frozen=True)
class _Layout:
    length: int
    const_cols: np.ndarray  # byte columns that must equal the template in every message
    template: np.ndarray
    #: name -> (offset, numpy dtype, count)
    fields: dict[str, tuple[int, str, int]]
    frame_id: str
    names: tuple[str, ...] = ()


def _layout(raw: bytes, msgtype: str, cdr: bool) -> _Layout:
    raw = bytes(raw)  # storages may hand out memoryviews
    walk = _Walk(raw, cdr)
    sec_t = "<i4" if cdr else "<u4"  # builtin_interfaces/Time.sec is int32, ROS 1 time.secs uint32
    fields: dict[str, tuple[int, str, int]] = {}
    frame, names = "", ()
    if msgtype == JOINT_STATE:
        sec, nsec, frame = walk.header()
        names = tuple(walk.const_string() for _ in range(walk.const_u32()))
        for key in ("position", "velocity", "effort"):
            off, n = walk.f64_sequence()
            fields[key] = (off, "<f8", n)
    elif msgtype == WRENCH_STAMPED:
        sec, nsec, frame = walk.header()
        fields["values"] = (walk.value(8, 6), "<f8", 6)
    elif msgtype in STAMPED_POSES:
        sec, nsec, frame = walk.header()
        if STAMPED_POSES[msgtype]:
            walk.const_string()  # child_frame_id; Odometry's covariance and twist follow the pose, unread
        fields["values"] = (walk.value(8, 7), "<f8", 7)  # Pose and Transform: x y z, then qx qy qz qw
    elif msgtype == POSE:
        fields["values"] = (walk.value(8, 7), "<f8", 7)
    elif msgtype == FT_SENSOR_TYPE:
        fields["values"] = (walk.value(4, 6), "<f4", 6)
    else:
        raise _NoLayout
    if msgtype in (JOINT_STATE, WRENCH_STAMPED, *STAMPED_POSES):
        fields["sec"] = (sec, sec_t, 1)
        fields["nsec"] = (nsec, "<u4", 1)
    cols = np.concatenate([np.arange(a, b) for a, b in walk.const] or [np.zeros(0, int)]).astype(np.intp)
    template = np.frombuffer(raw, np.uint8)
    return _Layout(len(raw), cols, template[cols].copy(), fields, frame, names)


# ------------------------------------------------------------------------------------------------------
# Decoding a whole topic: fast path for messages that fit the layout, rosbags' deserialiser for the rest.
# ------------------------------------------------------------------------------------------------------


@dataclass
class _Stream:
    """One decoded topic, in bag order."""

    stamp_ns: np.ndarray | None  # int64, None for headerless types
    receive_ns: np.ndarray  # int64
    values: np.ndarray  # (n, k)
    frame_id: str | None
    velocity: np.ndarray | None = None
    notes: list[str] = field(default_factory=list)


def _column(block: np.ndarray, off: int, dtype: str, count: int) -> np.ndarray:
    width = np.dtype(dtype).itemsize * count
    return np.ascontiguousarray(block[:, off : off + width]).view(dtype).reshape(len(block), count)


def _slow_fields(
    msg: object, msgtype: str
) -> tuple[int | None, str | None, tuple[str, ...], list[np.ndarray]]:
    """(stamp ns, frame id, joint names, arrays) of one deserialised message."""
    header = getattr(msg, "header", None)
    stamp = None
    if header is not None:
        stamp = int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
    frame = header.frame_id if header is not None else None
    if msgtype == JOINT_STATE:
        arrays = [np.asarray(msg.position, float), np.asarray(msg.velocity, float)]
        return stamp, frame, tuple(msg.name), arrays
    if msgtype == WRENCH_STAMPED:
        w = msg.wrench
        vals = [w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z]
    elif msgtype == TRANSFORM_STAMPED:
        vals = _transform_values(msg.transform)
    elif msgtype in (*STAMPED_POSES, POSE):
        # Odometry and PoseWithCovarianceStamped wrap the pose in a PoseWithCovariance
        p = msg if msgtype == POSE else msg.pose if msgtype == POSE_STAMPED else msg.pose.pose
        o = p.orientation
        vals = [p.position.x, p.position.y, p.position.z, o.x, o.y, o.z, o.w]
    elif msgtype == FT_SENSOR_TYPE:
        vals = [msg.Fx, msg.Fy, msg.Fz, msg.Mx, msg.My, msg.Mz]
    else:  # pragma: no cover - roles only admit the types above
        raise AssertionError(msgtype)
    return stamp, frame, (), [np.asarray(vals, float)]


def _transform_values(tr: object) -> list[float]:
    """x y z qx qy qz qw of a geometry_msgs/Transform (the order of a Pose)."""
    p, o = tr.translation, tr.rotation
    return [p.x, p.y, p.z, o.x, o.y, o.z, o.w]


def _foreign(names: Sequence[str]) -> bool:
    """A JointState with none of the UR joints (a gripper's driver publishing on ``/joint_states`` too)."""
    return not any(n.endswith(j) for n in names for j in UR_JOINTS)


def _joint_permutation(path: Path, topic: str, names: Sequence[str], index: int) -> np.ndarray:
    """Indices that take a JointState's arrays (driver order) to chain order, by name.

    A ``tf_prefix`` (``ur_shoulder_pan_joint``, ``left_shoulder_pan_joint``) is accepted when every UR joint
    appears exactly once with one and the same prefix; other joints in the message (a gripper) are ignored.
    """
    lookup = {n: i for i, n in enumerate(names)}
    if not all(j in lookup for j in UR_JOINTS):
        prefixed = {j: [n for n in names if n.endswith(j)] for j in UR_JOINTS}
        prefixes = {n[: -len(j)] for j, ns in prefixed.items() for n in ns}
        if all(len(ns) == 1 for ns in prefixed.values()) and len(prefixes) == 1:
            lookup = {j: lookup[ns[0]] for j, ns in prefixed.items()}
    missing = [j for j in UR_JOINTS if j not in lookup]
    if missing:
        raise DataError(
            path,
            f"{topic}: UR joint {missing[0]!r} missing from JointState message {index + 1} "
            f"(names: {', '.join(names) or 'none'})",
        )
    return np.array([lookup[j] for j in UR_JOINTS], dtype=np.intp)


def _decode(
    path: Path,
    topic: str,
    msgtype: str,
    raws: list[bytes],
    receive_ns: list[int],
    cdr: bool,
    deserialize: Callable[[bytes, str], object],
) -> _Stream:
    n = len(raws)
    stamped = msgtype in (JOINT_STATE, WRENCH_STAMPED, *STAMPED_POSES)
    width = 7 if msgtype in (*STAMPED_POSES, POSE) else 6
    stamps = np.zeros(n, np.int64)
    values = np.full((n, width), np.nan)
    vel = np.full((n, width), np.nan) if msgtype == JOINT_STATE else None
    frames: dict[int, str] = {}  # message index -> frame_id, for the first message of each layout group
    foreign: dict[int, tuple[str, ...]] = {}  # JointStates without a UR joint: another publisher's
    done = np.zeros(n, bool)

    layout = None
    with contextlib.suppress(_NoLayout):
        layout = _layout(raws[0], msgtype, cdr)
    if layout is not None and not _layout_agrees(layout, raws[0], msgtype, deserialize):
        layout = None
    if layout is not None and msgtype == JOINT_STATE and _foreign(layout.names):
        layout = None  # the first message is another publisher's (a gripper): no template, slow path
    if layout is not None and msgtype == JOINT_STATE:
        npos = layout.fields["position"][2]
        if npos != len(layout.names):
            raise DataError(path, f"{topic}: JointState has {len(layout.names)} names but {npos} positions")
    if layout is not None:
        lengths = np.fromiter(map(len, raws), np.int64, count=n)
        idx = np.flatnonzero(lengths == layout.length)
        buf = b"".join(raws) if len(idx) == n else b"".join([raws[i] for i in idx])
        block = np.frombuffer(buf, np.uint8).reshape(len(idx), layout.length)
        ok = (block[:, layout.const_cols] == layout.template).all(axis=1)
        idx, block = idx[ok], block[ok]
        if stamped:
            sec = _column(block, *layout.fields["sec"]).ravel().astype(np.int64)
            nsec = _column(block, *layout.fields["nsec"]).ravel().astype(np.int64)
            stamps[idx] = sec * 1_000_000_000 + nsec
            frames[0] = layout.frame_id  # raws[0] made the template, so it is always in this group
        if msgtype == JOINT_STATE:
            perm = _joint_permutation(path, topic, layout.names, 0)
            values[idx] = _column(block, *layout.fields["position"])[:, perm]
            if vel is not None and layout.fields["velocity"][2] == len(layout.names):
                vel[idx] = _column(block, *layout.fields["velocity"])[:, perm]
        else:
            vals = _column(block, *layout.fields["values"]).astype(float)
            values[idx] = vals
        done[idx] = True

    for i in np.flatnonzero(~done):
        try:
            msg = deserialize(raws[i], msgtype)
        except Exception as err:  # a message that matches neither the layout nor its type: corrupt bytes
            raise DataError(path, f"{topic}: message {i + 1} cannot be decoded, bag corrupt ({err})") from err
        stamp, frame, names, arrays = _slow_fields(msg, msgtype)
        if msgtype == JOINT_STATE and _foreign(names):
            foreign[int(i)] = names
            continue
        if stamp is not None:
            stamps[i] = stamp
        if frame is not None:
            frames.setdefault(int(i), frame)
        if msgtype == JOINT_STATE:
            perm = _joint_permutation(path, topic, names, int(i))
            if len(arrays[0]) != len(names):
                raise DataError(
                    path,
                    f"{topic}: JointState message {i + 1} has {len(names)} names, {len(arrays[0])} positions",
                )
            values[i] = arrays[0][perm]
            if vel is not None and len(arrays[1]) == len(names):
                vel[i] = arrays[1][perm]
        else:
            values[i] = arrays[0]

    if msgtype in (*STAMPED_POSES, POSE):
        values = values[:, [0, 1, 2, 6, 3, 4, 5]]  # geometry_msgs (x y z w) -> dmpctl (w x y z)
    notes = []
    if foreign:
        if len(foreign) == n:
            _joint_permutation(path, topic, foreign[0], 0)  # raises: no message has the UR joints
        keep = np.setdiff1d(np.arange(n), list(foreign))
        stamps, values = stamps[keep], values[keep]
        vel = None if vel is None else vel[keep]
        receive_ns = [receive_ns[k] for k in keep]
        names = sorted({nm for ns in foreign.values() for nm in ns})
        notes.append(
            f"{topic}: dropped {len(foreign)} JointState message(s) without UR joints "
            f"({', '.join(names) or 'no names'}): another publisher on the topic"
        )
    distinct = sorted(set(frames.values()))
    if len(distinct) > 1:
        notes.append(f"{topic}: frame_id changes within the topic ({', '.join(distinct)}); using the first")
    if vel is not None and np.isnan(vel).any():
        if not np.isnan(vel).all():
            notes.append(f"{topic}: some JointState messages have no velocities; qd dropped")
        vel = None
    frame_id = frames[min(frames)] if stamped and frames else None  # the first message's frame
    return _Stream(
        stamps if stamped else None, np.asarray(receive_ns, np.int64), values, frame_id, vel, notes
    )


def _decode_tf(
    path: Path,
    topic: str,
    msgtype: str,
    raws: list[bytes],
    receive_ns: list[int],
    deserialize: Callable[[bytes, str], object],
    child: str | None,
) -> _Stream:
    """The transforms to one child frame on a /tf topic as a pose stream, one sample per transform.

    Every message is deserialised (a TFMessage has no fixed layout). ``child`` None: the topic must carry
    exactly one child frame, else the error lists them. A leading "/" (old ROS 1 tf names) is ignored.
    """
    by_child: dict[str, list[tuple[int, int, list[float], str]]] = {}
    for i, raw in enumerate(raws):
        try:
            msg = deserialize(raw, msgtype)
        except Exception as err:
            raise DataError(path, f"{topic}: message {i + 1} cannot be decoded, bag corrupt ({err})") from err
        for tr in msg.transforms:
            stamp = int(tr.header.stamp.sec) * 1_000_000_000 + int(tr.header.stamp.nanosec)
            row = (stamp, receive_ns[i], _transform_values(tr.transform), tr.header.frame_id)
            by_child.setdefault(tr.child_frame_id.lstrip("/"), []).append(row)
    listing = ", ".join(sorted(by_child)) or "none"
    notes = []
    if child is None:
        if len(by_child) != 1:
            raise DataError(
                path, f"{topic}: {len(by_child)} child frames ({listing}); choose the tool's with --tf-child"
            )
        child = next(iter(by_child))
        notes.append(f"{topic}: tool pose from child frame {child!r}, the only one on the topic")
    rows = by_child.get(child.lstrip("/"))
    if rows is None:
        raise DataError(path, f"{topic}: no transform to child frame {child!r} (child frames: {listing})")
    parents = list(dict.fromkeys(r[3] for r in rows))
    if len(parents) > 1:
        notes.append(f"{topic}: parent frame of {child!r} changes ({', '.join(parents)}); using the first")
    values = np.array([r[2] for r in rows], float)[:, [0, 1, 2, 6, 3, 4, 5]]  # (x y z w) -> (w x y z)
    stamps = np.array([r[0] for r in rows], np.int64)
    return _Stream(stamps, np.array([r[1] for r in rows], np.int64), values, parents[0], None, notes)


def _layout_agrees(
    layout: _Layout, raw: bytes, msgtype: str, deserialize: Callable[[bytes, str], object]
) -> bool:
    """Check the fast path against rosbags' deserialiser on one message (guards the layout walker)."""
    try:
        stamp, frame, names, arrays = _slow_fields(deserialize(raw, msgtype), msgtype)
    except Exception:  # the slow path will report the problem with the message itself
        return False
    block = np.frombuffer(raw, np.uint8).reshape(1, -1)
    if stamp is not None:
        sec = int(_column(block, *layout.fields["sec"])[0, 0])
        nsec = int(_column(block, *layout.fields["nsec"])[0, 0])
        if sec * 1_000_000_000 + nsec != stamp or frame != layout.frame_id:
            return False
    if msgtype == JOINT_STATE:
        if names != layout.names:
            return False
        pos = _column(block, *layout.fields["position"])[0]
        vel = _column(block, *layout.fields["velocity"])[0]
        return np.array_equal(pos, arrays[0]) and np.array_equal(vel, arrays[1])
    return np.array_equal(_column(block, *layout.fields["values"])[0].astype(float), arrays[0])


# ------------------------------------------------------------------------------------------------------
# Opening the bag and choosing topics
# ------------------------------------------------------------------------------------------------------


def default_typestore(ros1: bool) -> Typestore:
    """The typestore used for bags without definitions: Noetic (ROS 1) or Humble (ROS 2) + Robotiq."""
    from rosbags.typesys import Stores, get_typestore

    store = register_robotiq(get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE))
    if TF_TYPES[0] not in store.fielddefs:  # rosbags' Noetic store lacks tf2_msgs
        from rosbags.typesys import get_types_from_msg

        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF_TYPES[0]))
    return store


def _check_path(path: Path) -> bool:
    """Validate the input path; return True for a ROS 1 bag."""
    if not path.exists():
        raise DataError(path, "no such file or directory")
    if path.is_dir():
        if not (path / "metadata.yaml").exists():
            raise DataError(path, "not a ROS 2 bag directory (no metadata.yaml); pass the bag directory")
        return False
    if path.suffix == ".bag":
        return True
    if path.suffix == ".active":
        raise DataError(path, "unfinished ROS 1 bag (.active, the recorder was killed): run `rosbag reindex`")
    if path.suffix in (".mcap", ".db3"):
        return False
    raise DataError(
        path, f"unknown recording format {path.suffix!r} (expected .bag, .mcap, .db3 or a bag directory)"
    )


def _either(types: list[str]) -> str:
    return " or ".join(types) if len(types) < 3 else f"{', '.join(types[:-1])} or {types[-1]}"


def _choose(
    path: Path,
    topics: dict,
    role: str,
    explicit: str | None,
    required: bool,
    tiers: tuple[tuple[str, ...], ...] | None = None,
) -> str | None:
    accepted = [t for tier in ROLE_TYPES[role] for t in tier]  # a named topic may be of any of them
    listing = ", ".join(f"{n} [{i.msgtype}]" for n, i in sorted(topics.items())) or "none"
    tiers = ROLE_TYPES[role] if tiers is None else tiers
    if explicit is not None:
        if explicit not in topics:
            raise DataError(path, f"{role} topic {explicit!r} not in the bag (topics: {listing})")
        msgtype = topics[explicit].msgtype
        if msgtype not in accepted:
            raise DataError(
                path, f"{role} topic {explicit!r} has type {msgtype}, expected {_either(accepted)}"
            )
        return explicit
    empty: list[str] = []
    for tier in tiers:
        # /tf_static holds fixed transforms (sensor mounts), never a moving tool
        candidates = sorted(n for n, i in topics.items() if i.msgtype in tier and not n.endswith("tf_static"))
        full = [n for n in candidates if topics[n].msgcount > 0]
        empty += [n for n in candidates if topics[n].msgcount == 0]
        if len(full) > 1:
            raise DataError(
                path, f"several {role} topics: {', '.join(full)}; choose one with --{role.rstrip('s')}-topic"
            )
        if full:
            return full[0]
    if empty:
        raise DataError(path, f"{role} topic {empty[0]!r} is empty (no messages)")
    if required:
        alt = f" and no tool pose ({_either([t for tier in ROLE_TYPES['pose'] for t in tier])})"
        wanted = _either([t for tier in tiers for t in tier])
        raise DataError(
            path,
            f"no {role} topic of type {wanted}{alt if role == 'joints' else ''} in the bag (topics: {listing})",
        )
    return None


def _monotonic(
    path: Path, topic: str, times_ns: np.ndarray, t0_ns: int, what: str
) -> tuple[np.ndarray, str | None]:
    """Indices to keep (exact duplicates dropped); DataError if time goes backwards."""
    d = np.diff(times_ns)
    back = np.flatnonzero(d < 0)
    if len(back):
        i = int(back[0])
        raise DataError(
            path,
            f"{topic}: {what} go backwards at message {i + 2} "
            f"({(times_ns[i] - t0_ns) / 1e9:.6f} s -> {(times_ns[i + 1] - t0_ns) / 1e9:.6f} s)",
        )
    dup = np.flatnonzero(d == 0) + 1
    if not len(dup):
        return np.arange(len(times_ns)), None
    keep = np.setdiff1d(np.arange(len(times_ns)), dup)
    return keep, f"{topic}: dropped {len(dup)} message(s) repeating the previous {what[:-1]}"


# ------------------------------------------------------------------------------------------------------
# Public entry point
# ------------------------------------------------------------------------------------------------------


def read_recording(
    path: Path | str,
    joint_topic: str | None = None,
    wrench_topic: str | None = None,
    pose_topic: str | None = None,
    tf_child: str | None = None,
) -> Recording:
    """Read joints, wrench and (if present) pose of one demonstration from a bag.

    ``tf_child`` names the tool's child frame on a /tf (TFMessage) topic, which it then reads as the pose.

    Raises :class:`DataError` (with the file) for an unreadable, truncated or corrupt bag, a missing or empty
    topic, an explicit topic of the wrong type, several candidate topics for a role, a JointState without one
    of the UR joints, and header stamps that go backwards.
    """
    path = Path(path)
    ros1 = _check_path(path)
    fallback = default_typestore(ros1)
    try:
        explicit = {"joints": joint_topic, "wrench": wrench_topic, "pose": pose_topic}
        return _read(path, ros1, fallback, explicit, tf_child)
    except DataError:
        raise
    except Exception as err:  # rosbags / sqlite / mcap / struct errors: the file is not a readable bag
        raise DataError(path, f"unreadable, truncated or corrupt bag ({type(err).__name__}: {err})") from err


def _pose_tiers(path: Path, topics: dict, explicit: dict[str, str | None], tf_child: str | None) -> tuple:
    """Pose types to look for: /tf only when asked (``tf_child``) or when there are no joint states —
    next to joints it is the robot's own kinematics (robot_state_publisher), nothing a convert needs."""
    if tf_child is None:
        has_joints = explicit["joints"] is not None or any(
            i.msgtype == JOINT_STATE and i.msgcount > 0 for i in topics.values()
        )
        return ROLE_TYPES["pose"][:-1] if has_joints else ROLE_TYPES["pose"]
    named = explicit["pose"]
    if named is not None and named in topics and topics[named].msgtype not in TF_TYPES:
        raise DataError(
            path, f"--tf-child needs a {TF_TYPES[0]} pose topic; {named} is {topics[named].msgtype}"
        )
    return (TF_TYPES,)


def _only_empty(topics: dict, role: str) -> str | None:
    """The first of ``role``'s candidate topics when there are some and none has a message."""
    names = sorted(n for n, i in topics.items() if any(i.msgtype in tier for tier in ROLE_TYPES[role]))
    return names[0] if names and all(topics[n].msgcount == 0 for n in names) else None


def _read(
    path: Path, ros1: bool, fallback: Typestore, explicit: dict[str, str | None], tf_child: str | None
) -> Recording:
    from rosbags.highlevel import AnyReader

    with AnyReader([path], default_typestore=fallback) as reader:
        topics = reader.topics
        pose_tiers = _pose_tiers(path, topics, explicit, tf_child)
        chosen: dict[str, str | None] = {}
        skipped: list[str] = []
        pose_error: DataError | None = None
        for role in ("wrench", "pose", "joints"):
            optional = role != "joints" or chosen["pose"] is not None or pose_error is not None
            optional = optional and not (role == "pose" and tf_child is not None)  # a named frame is needed
            empty = _only_empty(topics, role) if explicit[role] is None else None
            if empty is not None and (role == "wrench" or (role == "joints" and chosen["pose"] is not None)):
                # advertised, never published (``ros2 bag record -a`` on a PC without that sensor or driver)
                chosen[role] = None
                left_out = "no force columns" if role == "wrench" else "not read"
                skipped.append(f"{role} topic {empty!r} is empty (no messages): {left_out}")
                continue
            try:
                tiers = pose_tiers if role == "pose" else None
                chosen[role] = _choose(path, topics, role, explicit[role], not optional, tiers)
            except DataError as err:
                if role != "pose" or explicit[role] is not None or tf_child is not None:
                    raise
                # the pose is optional: an ambiguous or empty one is left out, and said so
                chosen[role], pose_error = None, err
                skipped.append(f"no pose read: {err.message}")
        if chosen["joints"] is None and chosen["pose"] is None and pose_error is not None:
            raise pose_error  # no joint states, so the pose was needed: its problem is the one to name
        if chosen["joints"] is None:
            skipped.append(f"no joint states: a task-space recording ({chosen['pose']})")
        if chosen["wrench"] is None and _only_empty(topics, "wrench") is None:
            skipped.append("no wrench topic: recorded without a force sensor, so no force columns")
        used = {role: t for role, t in chosen.items() if t is not None}
        conns = [c for t in used.values() for c in topics[t].connections]
        # one pass over the bag; keep raw bytes only, decoding happens per topic in bulk
        raws: dict[str, list[bytes]] = {t: [] for t in used.values()}
        recv: dict[str, list[int]] = {t: [] for t in used.values()}
        by_topic = {t: (raws[t].append, recv[t].append) for t in raws}
        for conn, t_ns, raw in reader.messages(connections=conns):
            add_raw, add_t = by_topic[conn.topic]
            add_raw(raw)
            add_t(t_ns)
        store = reader.typestore
        deser_store = {
            t: (store if topics[t].msgtype in store.fielddefs else fallback) for t in used.values()
        }

        def deserializer(topic: str) -> Callable[[bytes, str], object]:
            ts = deser_store[topic]
            return ts.deserialize_ros1 if ros1 else ts.deserialize_cdr

        streams: dict[str, _Stream] = {}
        for role, topic in used.items():
            if not raws[topic]:
                raise DataError(path, f"{role} topic {topic!r} is empty (no messages)")
            msgtype = topics[topic].msgtype
            if msgtype in TF_TYPES:
                streams[role] = _decode_tf(
                    path, topic, msgtype, raws[topic], recv[topic], deserializer(topic), tf_child
                )
                continue
            streams[role] = _decode(
                path, topic, msgtype, raws[topic], recv[topic], not ros1, deserializer(topic)
            )
        counts = {t: len(raws[t]) for t in used.values()}
    return _assemble(path, used, streams, counts, skipped)


def _assemble(
    path: Path, used: dict[str, str], streams: dict[str, _Stream], counts: dict[str, int], skipped: list[str]
) -> Recording:
    notes: list[str] = list(skipped)
    times: dict[str, np.ndarray] = {}
    sources: dict[str, str] = {}
    for role, s in streams.items():
        notes += s.notes
        if s.stamp_ns is not None and not np.all(s.stamp_ns == 0):
            times[role], sources[role] = s.stamp_ns, "header"
        else:
            if s.stamp_ns is not None:
                notes.append(f"{used[role]}: every header stamp is zero; using receive time")
            times[role], sources[role] = s.receive_ns, "receive"
    t0 = int(min(t[0] for t in times.values()))
    keep: dict[str, np.ndarray] = {}
    for role, t in times.items():
        what = "header stamps" if sources[role] == "header" else "receive times"
        keep[role], note = _monotonic(path, used[role], t, t0, what)
        if note:
            notes.append(note)

    def sec(role: str, t: np.ndarray) -> np.ndarray:
        return (t[keep[role]] - t0) / 1e9

    j, w, pose = streams.get("joints"), streams.get("wrench"), streams.get("pose")
    kj, kw, kp = keep.get("joints"), keep.get("wrench"), keep.get("pose")
    wrench_frame = None if w is None else w.frame_id if w.frame_id is not None else FT_FRAME_ID
    return Recording(
        source=path,
        t0_ns=t0,
        joint_names=UR_JOINTS,
        joint_t=None if j is None else sec("joints", times["joints"]),
        q=None if j is None else j.values[kj],
        qd=None if j is None or j.velocity is None else j.velocity[kj],
        wrench_t=None if w is None else sec("wrench", times["wrench"]),
        wrench=None if w is None else w.values[kw],
        wrench_frame=wrench_frame,
        wrench_time_source=sources.get("wrench"),
        joint_time_source=sources.get("joints"),
        pose_t=None if pose is None else sec("pose", times["pose"]),
        pose=None if pose is None else pose.values[kp],
        pose_frame=None if pose is None else (pose.frame_id or ""),
        pose_time_source=sources.get("pose"),
        topics=dict(used),
        message_counts=counts,
        joint_receive_t=None if j is None else (j.receive_ns[kj] - t0) / 1e9,
        wrench_receive_t=None if w is None else (w.receive_ns[kw] - t0) / 1e9,
        pose_receive_t=None if pose is None else (pose.receive_ns[kp] - t0) / 1e9,
        notes=tuple(notes),
    )
