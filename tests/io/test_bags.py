"""Reading and writing bags: round trips through rosbags, name mapping, time sources, every bad input."""

from __future__ import annotations

import importlib.util
import os
import signal
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from scipy.interpolate import PchipInterpolator

import dmpctl.io.bags as bags
from dmpctl.errors import DataError
from dmpctl.io.bags import default_typestore, read_recording
from dmpctl.io.bagwrite import DEFAULT_T0_NS, DemoBagWriter, write_demo_bag
from dmpctl.io.resample import TRIM_MARGIN_S, resample
from dmpctl.io.robotiq import FT_FRAME_ID, FT_SENSOR_TYPE
from dmpctl.scenario import FT_OFFSET_Z, TCP_DEFAULT, UR_JOINTS

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = ROOT / "fixtures" / "bags"


def _load_make_bags():
    spec = importlib.util.spec_from_file_location("make_bags", ROOT / "fixtures" / "make_bags.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


make_bags = _load_make_bags()


def _arrays(n_j: int = 250, n_w: int = 200):
    """Distinct, non-trivial values per joint and sample so a wrong mapping cannot pass."""
    tj = np.arange(n_j) / 125.0
    tw = np.arange(n_w) / 100.0
    k = np.arange(1, 7)
    q = np.sin(tj[:, None] * k) + 0.1 * k
    qd = k * np.cos(tj[:, None] * k)
    w = np.cos(tw[:, None] * k) * 10 + k
    return tj, q, qd, tw, w


STORAGES = [
    ("bag_mcap", "mcap", {}),
    ("bag_sqlite3", "sqlite3", {}),
    ("bag_humble", "sqlite3", {"embed_definitions": False}),
    ("demo.bag", "ros1", {}),
    ("bare.mcap", "mcap", {}),
    ("bare.db3", "sqlite3", {}),
]


@pytest.mark.parametrize(("name", "storage", "kw"), STORAGES)
def test_round_trip_every_storage(tmp_path: Path, name: str, storage: str, kw: dict) -> None:
    tj, q, qd, tw, w = _arrays()
    path = write_demo_bag(
        tmp_path / name, tj, q, qd, tw, w, storage=storage, wrench_receive_delay_s=0.004, **kw
    )
    rec = read_recording(path)
    assert rec.joint_names == UR_JOINTS
    np.testing.assert_array_equal(rec.q, q)  # doubles survive serialisation bit for bit
    np.testing.assert_array_equal(rec.qd, qd)
    np.testing.assert_array_equal(rec.wrench, w)
    # stamps are integer ns: the float seconds agree to well below a nanosecond
    np.testing.assert_allclose(rec.joint_t, tj, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rec.wrench_t, tw, rtol=0, atol=1e-9)
    assert rec.t0_ns == DEFAULT_T0_NS
    assert rec.wrench_frame == "tool0" and rec.wrench_time_source == "header"
    assert rec.topics == {"joints": "/joint_states", "wrench": "/force_torque_sensor_broadcaster/wrench"}
    assert rec.message_counts == {
        "/joint_states": len(tj),
        "/force_torque_sensor_broadcaster/wrench": len(tw),
    }


def test_fast_path_equals_rosbags_deserialiser(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    tj, q, qd, tw, w = _arrays()
    for storage, name in (("mcap", "m"), ("ros1", "r.bag")):
        path = write_demo_bag(tmp_path / name, tj, q, qd, tw, w, storage=storage, robotiq=storage == "ros1")
        calls = []
        with monkeypatch.context() as m:
            original = bags._slow_fields
            m.setattr(bags, "_slow_fields", lambda *a, c=calls, f=original: c.append(1) or f(*a))
            fast = read_recording(path)
        assert len(calls) == 2  # one cross-check per topic: every other message took the fast path

        def no_layout(*args: object) -> None:
            raise bags._NoLayout

        with monkeypatch.context() as m:
            m.setattr(bags, "_layout", no_layout)
            slow = read_recording(path)
        for attr in ("joint_t", "q", "qd", "wrench_t", "wrench"):
            np.testing.assert_array_equal(getattr(fast, attr), getattr(slow, attr))
        assert fast.wrench_frame == slow.wrench_frame


def test_joint_names_mapped_by_name_from_any_order(tmp_path: Path) -> None:
    """A JointState in a scrambled order with an extra joint, the order changing mid-stream (slow path)."""
    tj, q, qd, _, _ = _arrays(40)
    ts = default_typestore(False)
    T = ts.types
    scrambled = ["wrist_2_joint", "finger_joint", "shoulder_pan_joint", "wrist_3_joint", "elbow_joint",
                 "wrist_1_joint", "shoulder_lift_joint"]  # fmt: skip
    path = tmp_path / "scrambled"
    with Writer2(path, version=9, storage_plugin=StoragePlugin.MCAP) as wr:
        cj = wr.add_connection("/joint_states", bags.JOINT_STATE, typestore=ts)
        cw = wr.add_connection("/wrench", bags.WRENCH_STAMPED, typestore=ts)
        for i, t in enumerate(tj):
            names = scrambled if i < 20 else list(reversed(scrambled))
            full_q = {**dict(zip(UR_JOINTS, q[i], strict=True)), "finger_joint": 99.0}
            full_v = {**dict(zip(UR_JOINTS, qd[i], strict=True)), "finger_joint": -99.0}
            ns = DEFAULT_T0_NS + int(round(t * 1e9))
            hdr = T["std_msgs/msg/Header"](
                stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""
            )
            msg = T[bags.JOINT_STATE](
                header=hdr, name=names, position=np.array([full_q[n] for n in names]),
                velocity=np.array([full_v[n] for n in names]), effort=np.zeros(0),
            )  # fmt: skip
            wr.write(cj, ns, ts.serialize_cdr(msg, bags.JOINT_STATE))
            V = T["geometry_msgs/msg/Vector3"]
            wmsg = T[bags.WRENCH_STAMPED](
                header=hdr, wrench=T["geometry_msgs/msg/Wrench"](force=V(1, 2, 3), torque=V(4, 5, 6))
            )
            wr.write(cw, ns, ts.serialize_cdr(wmsg, bags.WRENCH_STAMPED))
    rec = read_recording(path)
    np.testing.assert_array_equal(rec.q, q)
    np.testing.assert_array_equal(rec.qd, qd)
    np.testing.assert_array_equal(rec.wrench, np.tile([1.0, 2, 3, 4, 5, 6], (len(tj), 1)))


def test_writer_publishes_alphabetical_order_like_ur_drivers(tmp_path: Path) -> None:
    tj, q, qd, tw, w = _arrays(5, 5)
    path = write_demo_bag(tmp_path / "b", tj, q, qd, tw, w)
    with AnyReader([path]) as reader:
        conn = next(c for c in reader.connections if c.topic == "/joint_states")
        msg = reader.deserialize(next(reader.messages([conn]))[2], conn.msgtype)
    assert list(msg.name) == sorted(UR_JOINTS) and msg.name[0] == "elbow_joint"
    # values moved with their names
    chain = dict(zip(msg.name, msg.position, strict=True))
    np.testing.assert_array_equal([chain[j] for j in UR_JOINTS], q[0])
    assert msg.header.frame_id == ""


def test_header_stamps_not_receive_times(tmp_path: Path) -> None:
    tj, q, qd, tw, w = _arrays()
    delay = 0.003 + 0.002 * np.sin(np.arange(len(tw)))  # latency with jitter, always > 0
    path = write_demo_bag(
        tmp_path / "b", tj, q, qd, tw, w, joint_receive_delay_s=0.001, wrench_receive_delay_s=delay
    )
    rec = read_recording(path)
    np.testing.assert_allclose(rec.wrench_t, tw, atol=1e-9)
    np.testing.assert_allclose(rec.wrench_receive_t - rec.wrench_t, delay, atol=2e-9)
    np.testing.assert_allclose(rec.joint_receive_t - rec.joint_t, 0.001, atol=2e-9)


def test_robotiq_custom_type_uses_receive_time_and_its_frame(tmp_path: Path) -> None:
    tj, q, qd, tw, w = _arrays()
    path = write_demo_bag(tmp_path / "r.bag", tj, q, qd, tw, w, storage="ros1", robotiq=True,
                          wrench_topic="/robotiq_ft_wrench", wrench_frame=FT_FRAME_ID, wrench_receive_delay_s=0.002)  # fmt: skip
    stamped = read_recording(path)  # the stamped topic wins over the headerless one
    assert stamped.topics["wrench"] == "/robotiq_ft_wrench" and stamped.wrench_time_source == "header"
    raw = read_recording(path, wrench_topic="/robotiq_ft_sensor")
    assert raw.wrench_time_source == "receive" and raw.wrench_frame == FT_FRAME_ID
    np.testing.assert_allclose(raw.wrench_t, tw + 0.002, atol=1e-9)
    np.testing.assert_array_equal(raw.wrench, w.astype(np.float32).astype(float))  # float32 on the wire
    assert raw.wrench_receive_t is not None


def test_pose_stamped_and_headerless_pose(tmp_path: Path) -> None:
    tj, q, qd, tw, w = _arrays(30, 30)
    rng = np.random.default_rng(3)
    quat = rng.normal(size=(len(tj), 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    pose = np.hstack([rng.normal(size=(len(tj), 3)), quat])
    path = write_demo_bag(tmp_path / "p", tj, q, qd, tw, w, pose_t=tj, pose=pose)
    rec = read_recording(path)
    np.testing.assert_array_equal(rec.pose, pose)  # x y z qw qx qy qz round trip through (x y z w)
    assert rec.pose_frame == "base" and rec.pose_time_source == "header"
    # a bare geometry_msgs/Pose has no header: receive time
    ts = default_typestore(False)
    T = ts.types
    path2 = tmp_path / "bare_pose.mcap"
    with DemoBagWriter(path2) as bag:
        for i, t in enumerate(tj):
            ns = DEFAULT_T0_NS + int(round(t * 1e9))
            bag.write_joint_state(ns, UR_JOINTS, q[i])
            bag.write_wrench(ns, w[i])
            msg = T[bags.POSE](position=T["geometry_msgs/msg/Point"](*pose[i, :3]),
                               orientation=T["geometry_msgs/msg/Quaternion"](*pose[i, 4:], pose[i, 3]))  # fmt: skip
            bag._write("/pose", bags.POSE, msg, ns + 5_000_000)
    rec2 = read_recording(path2)
    assert rec2.pose_time_source == "receive" and rec2.qd is None
    np.testing.assert_allclose(rec2.pose_t, tj + 0.005, atol=1e-9)
    np.testing.assert_array_equal(rec2.pose, pose)


# --- fixtures ----------------------------------------------------------------------------------------


def _check_against_generator(t: np.ndarray, q: np.ndarray, qd: np.ndarray) -> None:
    """Forward kinematics of the read joints must retrace the generator's tip path (and J qd its velocity)."""
    p_true, v_true = make_bags.tip_path(t)
    for i in range(0, len(t), 5):
        p, rot, J = make_bags.tip_jacobian(q[i])
        np.testing.assert_allclose(p, p_true[i], atol=1e-12)
        np.testing.assert_allclose(rot, make_bags.TOOL_DOWN, atol=1e-12)
        np.testing.assert_allclose(J @ qd[i], np.concatenate([v_true[i], np.zeros(3)]), atol=1e-10)


@pytest.mark.parametrize(
    ("name", "wrench_topic", "frame"),
    [
        ("demo_ros1.bag", "/robotiq_ft_wrench", FT_FRAME_ID),
        ("demo_humble_sqlite3", "/force_torque_sensor_broadcaster/wrench", "tool0"),
        ("demo_mcap", "/force_torque_sensor_broadcaster/wrench", "tool0"),
        ("demo_gap.mcap", "/force_torque_sensor_broadcaster/wrench", "tool0"),
    ],
)
def test_fixture_bags_match_their_generator(name: str, wrench_topic: str, frame: str) -> None:
    rec = read_recording(FIXTURES / name)
    assert rec.topics["wrench"] == wrench_topic and rec.wrench_frame == frame
    assert rec.message_counts["/joint_states"] == 626
    _check_against_generator(rec.joint_t, rec.q, rec.qd)
    # the wrench is the generator's base-frame contact force seen from the topic's sensor frame
    q_w = PchipInterpolator(rec.joint_t, rec.q)(rec.wrench_t)  # joints at the wrench stamps (err ~1e-7 rad)
    f_base = make_bags.contact_force_base(rec.wrench_t)
    rz = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])  # +90 deg about z: FT300 frame in tool0
    origin = np.array([0.0, 0.0, FT_OFFSET_Z if frame == FT_FRAME_ID else 0.0])
    for i in range(0, len(rec.wrench_t), 7):
        r_frame = make_bags.tool0(q_w[i])[:3, :3] @ (rz if frame == FT_FRAME_ID else np.eye(3))
        f = r_frame.T @ f_base[i]
        lever = r_frame.T @ make_bags.tool0(q_w[i])[:3, :3] @ (np.asarray(TCP_DEFAULT) - origin)
        np.testing.assert_allclose(rec.wrench[i, :3], f, atol=0.25)  # noise sigma 0.05 N
        np.testing.assert_allclose(rec.wrench[i, 3:], np.cross(lever, f), atol=0.01)  # sigma 0.002 N m


def test_humble_fixture_really_has_no_definitions() -> None:
    path = FIXTURES / "demo_humble_sqlite3"
    with pytest.raises(AnyReaderError, match="no type definitions"), AnyReader([path]):
        pass
    assert read_recording(path).message_counts["/joint_states"] == 626


def test_ros1_fixture_custom_topic() -> None:
    rec = read_recording(FIXTURES / "demo_ros1.bag", wrench_topic="/robotiq_ft_sensor")
    ref = read_recording(FIXTURES / "demo_ros1.bag")
    assert rec.wrench_time_source == "receive"
    np.testing.assert_allclose(rec.wrench, ref.wrench, atol=1e-4)  # same reading, as float32
    latency = rec.wrench_t - ref.wrench_t
    assert latency.min() > 0.0035 and latency.max() < 0.0065  # 4-6 ms generated, +-0.2 ms stamp jitter


# --- bad inputs --------------------------------------------------------------------------------------


def _expect(path: Path, match: str, **kw: str) -> DataError:
    with pytest.raises(DataError, match=match) as info:
        read_recording(path, **kw)
    assert info.value.path == str(path)
    assert "\n" not in str(info.value)
    return info.value


def test_missing_and_unknown_paths(tmp_path: Path) -> None:
    _expect(tmp_path / "nope.bag", "no such file")
    (tmp_path / "dir").mkdir()
    _expect(tmp_path / "dir", "no metadata.yaml")
    (tmp_path / "x.txt").write_text("hi")
    _expect(tmp_path / "x.txt", "unknown recording format")
    (tmp_path / "x.bag.active").write_bytes(b"#ROSBAG V2.0\n")
    _expect(tmp_path / "x.bag.active", "reindex")


@pytest.mark.parametrize("fraction", [0.02, 0.5, 0.98])
def test_truncated_bags(tmp_path: Path, fraction: float) -> None:
    for src in (FIXTURES / "demo_ros1.bag", FIXTURES / "demo_gap.mcap"):
        data = src.read_bytes()
        dst = tmp_path / src.name
        dst.write_bytes(data[: int(len(data) * fraction)])
        _expect(dst, "truncated or corrupt")
    bag = tmp_path / "sq"
    bag.mkdir()
    db = (FIXTURES / "demo_humble_sqlite3" / "demo_humble_sqlite3.db3").read_bytes()
    (bag / "demo_humble_sqlite3.db3").write_bytes(db[: int(len(db) * fraction)])
    (bag / "metadata.yaml").write_text((FIXTURES / "demo_humble_sqlite3" / "metadata.yaml").read_text())
    _expect(bag, "truncated or corrupt")


def test_corrupt_bytes_inside_messages(tmp_path: Path) -> None:
    data = bytearray((FIXTURES / "demo_gap.mcap").read_bytes())
    mid = len(data) // 2
    data[mid : mid + 300] = b"\xff" * 300
    (tmp_path / "c.mcap").write_bytes(bytes(data))
    _expect(tmp_path / "c.mcap", "corrupt")


def test_explicit_topic_missing_or_wrong_type() -> None:
    path = FIXTURES / "demo_mcap"
    err = _expect(path, "not in the bag", joint_topic="/joints")
    assert "/joint_states [sensor_msgs/msg/JointState]" in str(err)  # lists what is there
    _expect(path, "has type geometry_msgs/msg/WrenchStamped, expected sensor_msgs/msg/JointState",
            joint_topic="/force_torque_sensor_broadcaster/wrench")  # fmt: skip
    err = _expect(path, "has type sensor_msgs/msg/JointState, expected geometry_msgs/msg/PoseStamped, ",
                  pose_topic="/joint_states")  # fmt: skip
    for pose_type in (
        bags.TRANSFORM_STAMPED,
        bags.ODOMETRY,
        bags.POSE_COV_STAMPED,
        bags.POSE,
        *bags.TF_TYPES,
    ):
        assert pose_type in err.message


def _bag_with(path: Path, topics: dict[str, str], n: int = 10, skip: tuple[str, ...] = ()) -> Path:
    """A ROS 2 bag with the given topic -> type, each filled with n valid messages unless in ``skip``."""
    ts = default_typestore(False)
    T = ts.types
    with Writer2(path, version=9, storage_plugin=StoragePlugin.MCAP) as wr:
        conns = {t: wr.add_connection(t, ty, typestore=ts) for t, ty in topics.items()}
        for i in range(n):
            ns = DEFAULT_T0_NS + i * 10_000_000
            hdr = T["std_msgs/msg/Header"](
                stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9), frame_id="f"
            )
            for topic, ty in topics.items():
                if topic in skip:
                    continue
                if ty == bags.JOINT_STATE:
                    msg = T[ty](
                        header=hdr,
                        name=list(UR_JOINTS),
                        position=np.full(6, float(i)),
                        velocity=np.zeros(0),
                        effort=np.zeros(0),
                    )
                else:
                    V = T["geometry_msgs/msg/Vector3"]
                    msg = T[ty](
                        header=hdr, wrench=T["geometry_msgs/msg/Wrench"](force=V(1, 2, 3), torque=V(4, 5, 6))
                    )
                wr.write(conns[topic], ns, ts.serialize_cdr(msg, ty))
    return path


def test_no_candidate_several_candidates_and_empty_topics(tmp_path: Path) -> None:
    js, ws = bags.JOINT_STATE, bags.WRENCH_STAMPED
    only_joints = _bag_with(tmp_path / "a", {"/joint_states": js})  # no force sensor: read without a wrench
    rec = read_recording(only_joints)
    assert rec.wrench is None and rec.wrench_t is None and "wrench" not in rec.topics
    assert any("without a force sensor" in n for n in rec.notes)
    _expect(
        only_joints, "wrench topic '/wrench' not in the bag", wrench_topic="/wrench"
    )  # asked for: required
    _expect(_bag_with(tmp_path / "e", {"/wrench": ws}), "no joints topic of type sensor_msgs/msg/JointState")
    two = _bag_with(tmp_path / "b", {"/joint_states": js, "/wrench": ws, "/robotiq_ft_wrench": ws})
    err = _expect(two, "several wrench topics")
    assert "/robotiq_ft_wrench" in str(err) and "/wrench" in str(err)
    rec = read_recording(two, wrench_topic="/wrench")  # an explicit choice resolves it
    assert rec.topics["wrench"] == "/wrench"
    # advertised but never published (``ros2 bag record -a`` with the FT driver up and no sensor): no force
    empty = _bag_with(tmp_path / "c", {"/joint_states": js, "/wrench": ws}, skip=("/wrench",))
    rec = read_recording(empty)
    assert rec.wrench is None and rec.topics == {"joints": "/joint_states"}
    np.testing.assert_array_equal(rec.q[:, 0], np.arange(10.0))
    assert "wrench topic '/wrench' is empty (no messages): no force columns" in rec.notes
    assert not any("without a force sensor" in n for n in rec.notes)  # one note, not two
    _expect(empty, "'/wrench' is empty", wrench_topic="/wrench")  # asked for: required
    posed = _pose_only_bag(tmp_path / "pw", ("/mocap/tool",), empty_wrench=True)
    rec = read_recording(posed)
    assert rec.wrench is None and rec.topics == {"pose": "/mocap/tool"} and len(rec.pose) == 50
    # an empty candidate next to a full one is not ambiguous
    both = _bag_with(tmp_path / "d", {"/joint_states": js, "/wrench": ws, "/w2": ws}, skip=("/w2",))
    assert read_recording(both).topics["wrench"] == "/wrench"


def test_task_space_recording_without_joint_states(tmp_path: Path) -> None:
    """PoseStamped + wrench, no JointState: read without joints, resampled and trimmed on the pose."""
    t = np.arange(0, 4.0, 0.008)
    s = np.clip((t - 1.0) / 2.0, 0, 1)
    s = 10 * s**3 - 15 * s**4 + 6 * s**5  # rest 0-1 s, move 1-3 s, rest 3-4 s
    pose = np.column_stack([0.1 * s, -0.45 + 0 * s, 0.05 - 0.02 * s, np.ones_like(s), 0 * s, 0 * s, 0 * s])
    path = tmp_path / "mocap.mcap"
    with DemoBagWriter(path) as bag:
        for i, ti in enumerate(t):
            ns = DEFAULT_T0_NS + int(round(ti * 1e9))
            bag.write_pose(ns, pose[i])
            bag.write_wrench(ns, np.arange(6.0))
    rec = read_recording(path)
    assert rec.q is None and rec.joint_t is None and rec.topics["pose"] == "/tcp_pose"
    assert any("task-space recording" in n for n in rec.notes)
    res = resample(rec)
    assert res.q is None and res.pose is not None
    t_abs = res.summary["start_s"] + res.t
    # trimmed on the position: 0.1 m * s(t) passes IDLE_TOL_M (1e-4 m) a little after 1 s
    assert 1.0 - TRIM_MARGIN_S < res.summary["start_s"] < 1.0 - TRIM_MARGIN_S + 0.15
    assert 3.0 + TRIM_MARGIN_S - 0.15 < t_abs[-1] <= 3.0 + TRIM_MARGIN_S
    s_abs = np.clip((t_abs - 1.0) / 2.0, 0, 1)
    np.testing.assert_allclose(
        res.pose[:, 0], 0.1 * (10 * s_abs**3 - 15 * s_abs**4 + 6 * s_abs**5), atol=1e-7
    )
    with pytest.raises(DataError, match="no joints topic"):
        read_recording(_bag_with(tmp_path / "w", {"/wrench": bags.WRENCH_STAMPED}))


def test_ambiguous_optional_pose_is_left_out_with_a_note(tmp_path: Path) -> None:
    tj, q, qd, tw, w = _arrays(20, 20)
    pose = np.tile([0.1, 0.2, 0.3, 1.0, 0.0, 0.0, 0.0], (len(tj), 1))
    path = tmp_path / "two_poses.mcap"
    with DemoBagWriter(path) as bag:
        for i, t in enumerate(tj):
            ns = DEFAULT_T0_NS + int(round(t * 1e9))
            bag.write_joint_state(ns, UR_JOINTS, q[i])
            bag.write_wrench(ns, w[i])
            bag.write_pose(ns, pose[i], topic="/tcp_pose")
            bag.write_pose(ns, pose[i], topic="/target_pose")
    rec = read_recording(path)
    assert rec.pose is None and "pose" not in rec.topics
    assert any("several pose topics: /target_pose, /tcp_pose" in n for n in rec.notes)
    chosen = read_recording(path, pose_topic="/tcp_pose")
    np.testing.assert_array_equal(chosen.pose, pose)


def test_missing_ur_joint_is_named(tmp_path: Path) -> None:
    path = tmp_path / "m.mcap"
    with DemoBagWriter(path) as bag:
        for i in range(5):
            bag.write_joint_state(DEFAULT_T0_NS + i * 8_000_000, UR_JOINTS[:5], np.zeros(5))
            bag.write_wrench(DEFAULT_T0_NS + i * 10_000_000, np.zeros(6))
    _expect(path, "UR joint 'wrist_3_joint' missing")


def test_stamps_going_backwards_and_duplicates(tmp_path: Path) -> None:
    stamps = [0, 8, 16, 12, 24]  # ms; the 4th message goes back in time
    path = tmp_path / "back.bag"
    with DemoBagWriter(path, storage="ros1") as bag:
        for i, ms in enumerate(stamps):
            bag.write_joint_state(
                DEFAULT_T0_NS + ms * 1_000_000,
                UR_JOINTS,
                np.full(6, i),
                receive_ns=DEFAULT_T0_NS + i * 8_000_000,
            )
            bag.write_wrench(DEFAULT_T0_NS + i * 10_000_000, np.zeros(6))
    err = _expect(path, "header stamps go backwards at message 4")
    assert "0.016000 s -> 0.012000 s" in str(err)
    path2 = tmp_path / "dup.mcap"
    with DemoBagWriter(path2) as bag:
        for i, ms in enumerate([0, 8, 8, 16, 24]):
            bag.write_joint_state(
                DEFAULT_T0_NS + ms * 1_000_000,
                UR_JOINTS,
                np.full(6, i),
                receive_ns=DEFAULT_T0_NS + i * 8_000_000,
            )
            bag.write_wrench(DEFAULT_T0_NS + i * 10_000_000, np.zeros(6))
    rec = read_recording(path2)
    np.testing.assert_array_equal(rec.q[:, 0], [0, 1, 3, 4])  # the repeated stamp is dropped, the first kept
    assert any("dropped 1 message" in n for n in rec.notes)


# --- the writer ----------------------------------------------------------------------------------------


def test_writer_is_atomic_and_survives_keyboard_interrupt(tmp_path: Path) -> None:
    path = tmp_path / "rec.mcap"
    with pytest.raises(KeyboardInterrupt), DemoBagWriter(path) as bag:
        for i in range(100):
            bag.write_joint_state(DEFAULT_T0_NS + i * 8_000_000, UR_JOINTS, np.full(6, i * 0.01))
            bag.write_wrench(DEFAULT_T0_NS + i * 8_000_000, np.full(6, float(i)))
            assert not path.exists()  # nothing at the final name until it is finalised
        raise KeyboardInterrupt
    rec = read_recording(path)
    assert rec.message_counts == {"/joint_states": 100, "/force_torque_sensor_broadcaster/wrench": 100}
    np.testing.assert_allclose(rec.q[-1], 0.99)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rec.mcap"]  # no temporary left behind
    with pytest.raises(FileExistsError):
        DemoBagWriter(path)


@pytest.mark.parametrize("storage", ["ros1", "sqlite3"])
def test_sigint_during_a_write_is_deferred_until_the_message_is_complete(
    tmp_path: Path, storage: str
) -> None:
    path = tmp_path / ("s.bag" if storage == "ros1" else "s")
    bag = DemoBagWriter(path, storage=storage)
    bag.open()
    inner = bag._writer
    original = inner.write
    calls = {"n": 0}

    def write_and_get_interrupted(conn: object, t: int, data: bytes) -> None:
        calls["n"] += 1
        if calls["n"] == 7:
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C arrives while rosbags is writing message 7
        original(conn, t, data)

    inner.write = write_and_get_interrupted
    with pytest.raises(KeyboardInterrupt), bag:
        for i in range(20):
            bag.write_joint_state(DEFAULT_T0_NS + i * 8_000_000, UR_JOINTS, np.full(6, float(i)))
            bag.write_wrench(DEFAULT_T0_NS + i * 8_000_000, np.zeros(6))
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handler restored
    rec = read_recording(path)
    # message 7 (the 4th joint state) was written whole, then the interrupt stopped the loop
    assert rec.message_counts["/joint_states"] == 4
    np.testing.assert_array_equal(rec.q[:, 0], [0, 1, 2, 3])


def test_second_ctrl_c_while_finalising_still_leaves_a_complete_bag(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    bag = DemoBagWriter(path).open()
    for i in range(10):
        bag.write_joint_state(DEFAULT_T0_NS + i * 8_000_000, UR_JOINTS, np.full(6, float(i)))
        bag.write_wrench(DEFAULT_T0_NS + i * 8_000_000, np.zeros(6))
    inner_close = bag._writer.close

    def close_and_get_interrupted() -> None:
        os.kill(os.getpid(), signal.SIGINT)
        inner_close()

    bag._writer.close = close_and_get_interrupted
    with pytest.raises(KeyboardInterrupt):
        bag.close()
    assert read_recording(path).message_counts["/joint_states"] == 10
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.mcap"]


def test_writer_overwrite_and_argument_checks(tmp_path: Path) -> None:
    tj, q, qd, tw, w = _arrays(10, 10)
    path = write_demo_bag(tmp_path / "d", tj, q, qd, tw, w)
    write_demo_bag(path, tj, q + 1.0, qd, tw, w, overwrite=True)
    np.testing.assert_array_equal(read_recording(path).q, q + 1.0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]
    with pytest.raises(ValueError, match="ROS 1 bag must end in .bag"):
        DemoBagWriter(tmp_path / "x.mcap", storage="ros1")
    with pytest.raises(ValueError, match="only meaningful for sqlite3"):
        DemoBagWriter(tmp_path / "y", storage="mcap", embed_definitions=False)
    with pytest.raises(ValueError, match="does not match storage"):
        DemoBagWriter(tmp_path / "z.db3", storage="mcap")


def test_robotiq_type_registered_in_default_typestores() -> None:
    for ros1 in (True, False):
        assert FT_SENSOR_TYPE in default_typestore(ros1).fielddefs


def test_ros1_writer_embeds_the_custom_definition(tmp_path: Path) -> None:
    path = tmp_path / "r.bag"
    with DemoBagWriter(path, storage="ros1") as bag:
        bag.write_robotiq(DEFAULT_T0_NS, [1, 2, 3, 4, 5, 6])
    with AnyReader([path]) as reader:  # no default typestore: the definition comes from the bag
        (conn,) = reader.connections
        msg = reader.deserialize(next(reader.messages())[2], conn.msgtype)
    assert conn.msgtype == FT_SENSOR_TYPE and (msg.Fx, msg.Mz) == (1.0, 6.0)


def test_tf_prefixed_joint_names_map_and_extra_joints_are_ignored(tmp_path: Path) -> None:
    """A UR driver started with tf_prefix "ur_" and a gripper joint in the same JointState."""
    path = tmp_path / "p.mcap"
    q = np.arange(6, dtype=float) / 10
    names = ["gripper_finger_joint", *(f"ur_{j}" for j in reversed(UR_JOINTS))]
    with DemoBagWriter(path) as bag:
        for i in range(5):
            bag.write_joint_state(DEFAULT_T0_NS + i * 8_000_000, names, np.concatenate([[0.7], q[::-1]]))
            bag.write_wrench(DEFAULT_T0_NS + i * 10_000_000, np.zeros(6))
    rec = read_recording(path)
    np.testing.assert_array_equal(rec.q[0], q)
    # two different prefixes for the same joints are ambiguous: still an error
    path2 = tmp_path / "p2.mcap"
    with DemoBagWriter(path2) as bag:
        for i in range(5):
            both = [*(f"a_{j}" for j in UR_JOINTS), *(f"b_{j}" for j in UR_JOINTS)]
            bag.write_joint_state(DEFAULT_T0_NS + i * 8_000_000, both, np.zeros(12))
            bag.write_wrench(DEFAULT_T0_NS + i * 10_000_000, np.zeros(6))
    _expect(path2, "UR joint 'shoulder_pan_joint' missing")


def _pose_only_bag(
    path: Path, pose_topics: tuple[str, ...], empty_joint_states: bool = False, empty_wrench: bool = False
) -> Path:
    """Motion capture as ``ros2 bag record -a`` writes it: PoseStamped topics, maybe an unused JointState."""
    ts = default_typestore(False)
    T = ts.types
    with Writer2(path, version=9, storage_plugin=StoragePlugin.MCAP) as wr:
        if empty_joint_states:
            wr.add_connection("/joint_states", bags.JOINT_STATE, typestore=ts)  # advertised, never published
        if empty_wrench:
            wr.add_connection("/wrench", bags.WRENCH_STAMPED, typestore=ts)
        conns = [wr.add_connection(t, bags.POSE_STAMPED, typestore=ts) for t in pose_topics]
        for i in range(50):
            ns = DEFAULT_T0_NS + i * 10_000_000
            hdr = T["std_msgs/msg/Header"](
                stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9), frame_id="base"
            )
            pose = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=0.001 * i, y=0.2, z=0.3),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            )
            msg = T[bags.POSE_STAMPED](header=hdr, pose=pose)
            for conn in conns:
                wr.write(conn, ns, ts.serialize_cdr(msg, bags.POSE_STAMPED))
    return path


def test_pose_only_bag_with_two_pose_topics_names_the_ambiguity(tmp_path: Path) -> None:
    """Without joint states the pose is required: its ambiguity is the error, not "no joints topic"."""
    path = _pose_only_bag(tmp_path / "two", ("/mocap/tool", "/mocap/hole"))
    _expect(path, "several pose topics: /mocap/hole, /mocap/tool; choose one with --pose-topic")
    assert read_recording(path, pose_topic="/mocap/tool").topics == {"pose": "/mocap/tool"}
    err = _expect(_bag_with(tmp_path / "w", {"/wrench": bags.WRENCH_STAMPED}), "no joints topic")
    assert (
        "and no tool pose (geometry_msgs/msg/PoseStamped, geometry_msgs/msg/TransformStamped, " in err.message
    )


def test_empty_joint_states_beside_a_pose_stream_is_a_task_space_recording(tmp_path: Path) -> None:
    path = _pose_only_bag(tmp_path / "empty_js", ("/mocap/tool",), empty_joint_states=True)
    rec = read_recording(path)
    assert rec.q is None and rec.topics == {"pose": "/mocap/tool"}
    np.testing.assert_allclose(rec.pose[:, 0], 0.001 * np.arange(50))
    assert any("'/joint_states' is empty (no messages): not read" in n for n in rec.notes)
    _expect(path, "'/joint_states' is empty", joint_topic="/joint_states")  # asked for: required


@pytest.mark.parametrize("storage", ["mcap", "ros1"])
def test_a_grippers_joint_states_on_the_same_topic_are_dropped(tmp_path: Path, storage: str) -> None:
    """Two publishers on /joint_states (the arm's driver and a gripper's, first message the gripper's):
    the arm's messages are read exactly, the gripper's dropped with a note."""
    tj, q, qd, tw, w = _arrays(60, 50)
    path = tmp_path / ("two.bag" if storage == "ros1" else "two.mcap")
    with DemoBagWriter(path, storage=storage) as bag:
        for i, t in enumerate(tj):
            ns = DEFAULT_T0_NS + int(round(t * 1e9))
            if i % 3 == 0:
                bag.write_joint_state(ns - 1000, ["finger_joint"], [0.4], [0.0], receive_ns=ns - 500)
            bag.write_joint_state(ns, UR_JOINTS, q[i], qd[i])
    rec = read_recording(path)
    np.testing.assert_array_equal(rec.q, q)
    np.testing.assert_array_equal(rec.qd, qd)
    np.testing.assert_allclose(rec.joint_t, tj - tj[0], atol=1e-9)  # the dropped stamps count for nothing
    assert any("dropped 20 JointState message(s) without UR joints (finger_joint)" in n for n in rec.notes)
    only_gripper = tmp_path / ("g.bag" if storage == "ros1" else "g.mcap")
    with DemoBagWriter(only_gripper, storage=storage) as bag:
        for i in range(5):
            bag.write_joint_state(DEFAULT_T0_NS + i * 10**7, ["finger_joint"], [0.4])
    _expect(only_gripper, "UR joint 'shoulder_pan_joint' missing from JointState message 1")


# --- motion-capture pose types ---------------------------------------------------------------------------


def _mocap_msg(bag: DemoBagWriter, msgtype: str, ns: int, p: np.ndarray, child: str = "peg_tip") -> object:
    """One tool pose ``p`` (x y z qw qx qy qz) as ``msgtype`` in frame "world", stamped ``ns``."""
    T = bag._types
    hdr = bag._header("/mocap", ns, "world")
    quat = T["geometry_msgs/msg/Quaternion"](x=p[4], y=p[5], z=p[6], w=p[3])
    pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](*p[:3]), orientation=quat)
    cov = T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.arange(36.0))
    if msgtype == bags.POSE_COV_STAMPED:
        return T[msgtype](header=hdr, pose=cov)
    if msgtype == bags.ODOMETRY:
        V = T["geometry_msgs/msg/Vector3"]
        twist = T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=V(1, 2, 3), angular=V(4, 5, 6)), covariance=np.ones(36)
        )
        return T[msgtype](header=hdr, child_frame_id=child, pose=cov, twist=twist)
    tr = T["geometry_msgs/msg/Transform"](translation=T["geometry_msgs/msg/Vector3"](*p[:3]), rotation=quat)
    return T[bags.TRANSFORM_STAMPED](header=hdr, child_frame_id=child, transform=tr)


def _random_poses(n: int, seed: int = 4) -> np.ndarray:
    rng = np.random.default_rng(seed)
    quat = rng.normal(size=(n, 4))
    return np.hstack([rng.normal(size=(n, 3)), quat / np.linalg.norm(quat, axis=1, keepdims=True)])


@pytest.mark.parametrize("storage", ["mcap", "sqlite3", "ros1"])
@pytest.mark.parametrize("msgtype", [bags.TRANSFORM_STAMPED, bags.ODOMETRY, bags.POSE_COV_STAMPED])
def test_motion_capture_pose_types_are_read_as_the_tool_pose(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, storage: str, msgtype: str
) -> None:
    """vicon_bridge's TransformStamped, Odometry and PoseWithCovarianceStamped: a task-space recording
    whose poses and header stamps come back exactly, by the fast path and by rosbags' deserialiser alike."""
    t = np.arange(40) / 120.0
    pose = _random_poses(len(t))
    path = tmp_path / ("v.bag" if storage == "ros1" else "v")
    with DemoBagWriter(path, storage=storage) as bag:
        for i, ti in enumerate(t):
            ns = DEFAULT_T0_NS + int(round(ti * 1e9))
            bag._write("/vicon/peg/peg", msgtype, _mocap_msg(bag, msgtype, ns, pose[i]), ns + 2_000_000)
    calls: list[int] = []
    original = bags._slow_fields
    with monkeypatch.context() as m:
        m.setattr(bags, "_slow_fields", lambda *a: calls.append(1) or original(*a))
        rec = read_recording(path)
    assert len(calls) == 1  # the layout cross-check only: every message took the fast path
    assert rec.q is None and rec.topics == {"pose": "/vicon/peg/peg"}
    np.testing.assert_array_equal(rec.pose, pose)
    np.testing.assert_allclose(rec.pose_t, t, rtol=0, atol=1e-9)  # header stamps, not the receive times
    assert rec.pose_frame == "world" and rec.pose_time_source == "header"
    with monkeypatch.context() as m:
        m.setattr(bags, "_layout", lambda *a: (_ for _ in ()).throw(bags._NoLayout))
        slow = read_recording(path)
    np.testing.assert_array_equal(slow.pose, pose)
    np.testing.assert_array_equal(slow.pose_t, rec.pose_t)


@pytest.mark.parametrize("storage", ["mcap", "ros1"])
def test_tf_child_frame_is_the_tool_pose(tmp_path: Path, storage: str) -> None:
    """/tf with several child frames: one-line error naming them; --tf-child picks one; a single child
    frame is taken without asking; /tf_static is never a candidate; beside joint states /tf is not read."""
    t = np.arange(30) / 100.0
    tool, other = _random_poses(len(t), 1), _random_poses(len(t), 2)
    tf = bags.TF_TYPES[0]

    def write(name: str, children: tuple[str, ...], joints: bool = False) -> Path:
        path = tmp_path / (f"{name}.bag" if storage == "ros1" else name)
        with DemoBagWriter(path, storage=storage) as bag:
            static = _mocap_msg(bag, bags.TRANSFORM_STAMPED, DEFAULT_T0_NS, other[0], "camera")
            bag._write("/tf_static", tf, bag._types[tf](transforms=[static]), DEFAULT_T0_NS)
            for i, ti in enumerate(t):
                ns = DEFAULT_T0_NS + int(round(ti * 1e9))
                poses = (tool[i], other[i])
                trs = [
                    _mocap_msg(bag, bags.TRANSFORM_STAMPED, ns, poses[k], c) for k, c in enumerate(children)
                ]
                bag._write("/tf", tf, bag._types[tf](transforms=trs), ns + 1_000_000)
                if joints:
                    bag.write_joint_state(ns, UR_JOINTS, np.full(6, ti))
        return path

    two = write("two", ("/peg_tip", "hole"))  # ROS 1 tf names may carry a leading slash
    _expect(two, r"/tf: 2 child frames \(hole, peg_tip\); choose the tool's with --tf-child")
    rec = read_recording(two, tf_child="peg_tip")
    assert rec.q is None and rec.topics == {"pose": "/tf"} and rec.pose_frame == "world"
    np.testing.assert_array_equal(rec.pose, tool)
    np.testing.assert_allclose(rec.pose_t, t, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(read_recording(two, tf_child="hole").pose, other)
    _expect(two, r"no transform to child frame 'camera' \(child frames: hole, peg_tip\)", tf_child="camera")
    one = read_recording(write("one", ("peg_tip",)))
    np.testing.assert_array_equal(one.pose, tool)
    assert any("child frame 'peg_tip', the only one" in n for n in one.notes)
    with_joints = write("joints", ("peg_tip",), joints=True)
    assert read_recording(with_joints).topics == {"joints": "/joint_states"}
    np.testing.assert_array_equal(read_recording(with_joints, tf_child="peg_tip").pose, tool)


@pytest.mark.parametrize("storage", ["mcap", "ros1"])
def test_a_bag_of_two_messages_is_too_short_not_non_overlapping(tmp_path: Path, storage: str) -> None:
    """Two joint states 8 ms apart (a recorder stopped at once): the error says how long it lasted."""
    path = tmp_path / ("two.bag" if storage == "ros1" else "two.mcap")
    with DemoBagWriter(path, storage=storage) as bag:
        for i in range(2):
            bag.write_joint_state(DEFAULT_T0_NS + i * 8_000_000, UR_JOINTS, np.full(6, 0.1 * i))
    with pytest.raises(DataError, match=r"too short: /joint_states lasts 0\.008 s \(2 samples\)") as info:
        resample(read_recording(path))
    assert "overlap" not in str(info.value) and "\n" not in str(info.value)


def test_joints_in_degrees_are_refused_naming_the_bag(tmp_path: Path) -> None:
    # the demonstration CSV's ±2π rule held only when fit read convert's output (naming that CSV, not the bag)
    tj, q, qd, tw, w = _arrays()
    path = write_demo_bag(tmp_path / "deg.bag", tj, np.degrees(q), qd, tw, w, storage="ros1")
    with pytest.raises(
        DataError, match=r"/joint_states: \w+ at [-\d.]+ rad at t=[\d.]+ s exceeds 2\*pi: looks like degrees"
    ) as err:
        resample(read_recording(path))
    assert err.value.path == str(path)
