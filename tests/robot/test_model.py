"""RobotModel: FK against the UR5 DH table and Pinocchio, Jacobian against finite differences."""

import hashlib
import json

import numpy as np
import pinocchio as pin
import pytest

from dmpctl import scenario
from dmpctl.robot.model import ACCELERATION_LIMIT, RobotModel
from dmpctl.robot.urdf import example_robot_data_root, ur5_urdf_path

# UR5 (CB3) DH table of docs/design/robot.md, written out independently of dmpctl.robot.model
DH_D = (0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823)
DH_A = (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0)
DH_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)


def dh_tool0(q):
    T = np.eye(4)
    for th, d, a, al in zip(q, DH_D, DH_A, DH_ALPHA, strict=True):
        ct, st, ca, sa = np.cos(th), np.sin(th), np.cos(al), np.sin(al)
        T = T @ np.array(
            [[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]]
        )
    return T


@pytest.fixture(scope="module")
def ur5():
    return RobotModel.load()


@pytest.fixture(scope="module")
def ur5_tool0():
    return RobotModel.load(tcp=(0.0, 0.0, 0.0))


def test_fk_at_zero_matches_design_note(ur5_tool0, ur5):
    p, R = ur5_tool0.fk(np.zeros(6))
    np.testing.assert_allclose(p, [-0.81725, -0.19145, -0.005491], atol=1e-12)
    # the default TCP is 150 mm along tool0 z, which at q = 0 points along base -y
    np.testing.assert_allclose(R[:, 2], [0.0, -1.0, 0.0], atol=1e-10)
    np.testing.assert_allclose(ur5.fk(np.zeros(6))[0], p + 0.150 * R[:, 2], atol=1e-12)
    np.testing.assert_allclose(ur5.tcp, scenario.TCP_DEFAULT)


def test_fk_matches_dh_table_at_random_q(ur5_tool0):
    rng = np.random.default_rng(1)
    Q = rng.uniform(-2 * np.pi, 2 * np.pi, size=(200, 6))
    P, R = ur5_tool0.fk_batch(Q)
    for k, q in enumerate(Q):
        T = dh_tool0(q)
        assert np.abs(P[k] - T[:3, 3]).max() < 1.5e-11  # URDF constants are rounded (1.5707963267 9)
        assert np.abs(R[k] - T[:3, :3]).max() < 1.5e-11
    assert ur5_tool0.ur is not None and ur5_tool0.ur.name == "UR5"
    np.testing.assert_allclose(ur5_tool0.ur.lengths, [0.089159, -0.425, -0.39225, 0.10915, 0.09465, 0.0823])


def test_numpy_fk_equals_pinocchio_fk(ur5):
    rng = np.random.default_rng(2)
    Q = rng.uniform(-2 * np.pi, 2 * np.pi, size=(300, 6))
    P, R = ur5.fk_batch(Q)
    # independent Pinocchio evaluation on a freshly built model (base and tool0 frames, TCP composed here)
    model = pin.buildModelFromUrdf(str(ur5_urdf_path()))
    data = model.createData()
    b, t = model.getFrameId("base"), model.getFrameId("tool0")
    tcp = pin.SE3(np.eye(3), np.array(scenario.TCP_DEFAULT))
    for k, q in enumerate(Q):
        pin.framesForwardKinematics(model, data, q)
        M = data.oMf[b].inverse() * data.oMf[t] * tcp
        assert np.abs(P[k] - M.translation).max() < 1e-14
        assert np.abs(R[k] - M.rotation).max() < 1e-14
        if k < 20:  # the single-sample (Pinocchio) path agrees too
            p1, R1 = ur5.fk(q)
            assert np.abs(p1 - M.translation).max() < 1e-14 and np.abs(R1 - M.rotation).max() < 1e-14


def _fd_jacobian(model, q, h=1e-6):
    J = np.empty((6, model.n))
    for i in range(model.n):
        dq = np.zeros(model.n)
        dq[i] = h
        (pp, Rp), (pm, Rm) = model.fk(q + dq), model.fk(q - dq)
        J[:3, i] = (pp - pm) / (2 * h)
        W = Rp @ Rm.T  # rotation over 2h, world (base) axes: its axis-angle vector / 2h is ω
        ang = np.arccos(np.clip((np.trace(W) - 1) / 2, -1, 1))
        vee = np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]]) / 2
        J[3:, i] = vee * (ang / np.sin(ang) if ang > 1e-12 else 1.0) / (2 * h)
    return J


def test_jacobian_matches_finite_differences(ur5):
    rng = np.random.default_rng(3)
    Q = rng.uniform(-np.pi, np.pi, size=(20, 6))
    Jb = ur5.jacobian_batch(Q)
    for k, q in enumerate(Q):
        J = ur5.jacobian(q)
        assert J.shape == (6, 6)
        np.testing.assert_allclose(J, _fd_jacobian(ur5, q), atol=2e-8)
        np.testing.assert_allclose(Jb[k], J, atol=1e-14)


def test_limits_and_velocity_spec(ur5):
    np.testing.assert_allclose(ur5.velocity_limits, np.full(6, np.pi))  # UR5 data sheet, not the URDF's 3.15
    np.testing.assert_allclose(ur5.acceleration_limits, np.full(6, ACCELERATION_LIMIT))
    np.testing.assert_allclose(
        ur5.upper, [2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi], atol=1e-10
    )
    np.testing.assert_allclose(ur5.lower, -ur5.upper)
    assert ur5.joint_names == scenario.UR_JOINTS


def test_describe_is_json_provenance(ur5):
    d = json.loads(json.dumps(ur5.describe()))
    assert d["urdf_sha256"] == hashlib.sha256(ur5_urdf_path().read_bytes()).hexdigest()
    assert (d["base_frame"], d["tip_frame"], d["tcp"]) == ("base", "tool0", [0.0, 0.0, 0.15])
    assert d["joint_names"] == list(scenario.UR_JOINTS)
    assert "UR5 analytic" in d["kinematics"]


def test_missing_frame_is_named():
    with pytest.raises(ValueError, match=r"ur5_robot\.urdf: tip frame 'flange' does not exist"):
        RobotModel.load(tip_frame="flange")
    with pytest.raises(ValueError, match="base frame 'nope'"):
        RobotModel.load(base_frame="nope")
    with pytest.raises(ValueError, match="not on the path"):
        RobotModel.load(base_frame="tool0", tip_frame="base")
    with pytest.raises(FileNotFoundError):
        RobotModel.load("/nonexistent/robot.urdf")


def test_unparsable_urdf_is_named(tmp_path):
    bad = tmp_path / "broken.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint")
    with pytest.raises(ValueError, match=r"broken\.urdf: Pinocchio cannot parse"):
        RobotModel.load(bad)
    with pytest.raises(ValueError, match="tcp must be three finite numbers"):
        RobotModel.load(tcp=(0.0, 0.1))


@pytest.mark.parametrize(
    ("urdf", "name", "lengths", "speed_deg"),
    [
        (
            "ur3_robot.urdf",
            "UR3",
            (0.1519, -0.24365, -0.21325, 0.11235, 0.08535, 0.0819),
            (180,) * 3 + (360,) * 3,
        ),
        (
            "ur10_robot.urdf",
            "UR10",
            (0.1273, -0.612, -0.5723, 0.163941, 0.1157, 0.0922),
            (120, 120) + (180,) * 4,
        ),
    ],
)
def test_other_ur_arms_are_identified(urdf, name, lengths, speed_deg):
    m = RobotModel.load(ur5_urdf_path().parent / urdf, tcp=(0, 0, 0))
    assert m.ur is not None and m.ur.name == name
    np.testing.assert_allclose(m.ur.lengths, lengths)
    np.testing.assert_allclose(m.velocity_limits, np.deg2rad(speed_deg))
    q = np.array([0.3, -1.2, 1.1, -0.7, 0.5, 2.0])
    p, _ = m.fk(q)
    np.testing.assert_allclose(p, m.ur.fk(q)[0], atol=1e-10)


def test_base_link_frame_is_not_ur_dh():
    # base_link is base rotated by pi: the DH fit must reject it (the numerical IK will be used)
    m = RobotModel.load(base_frame="base_link")
    assert m.ur is None
    q = np.array([0.1, -1.0, 1.2, 0.3, -0.4, 0.5])
    p_base, _ = RobotModel.load().fk(q)
    np.testing.assert_allclose(m.fk(q)[0], [-p_base[0], -p_base[1], p_base[2]], atol=1e-10)


SYNTH_URDF = """<?xml version="1.0"?>
<robot name="synth">
  <link name="world"/><link name="l0"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="l4"/>
  <link name="side"/><link name="tip"/><link name="finger"/>
  <joint name="mount" type="fixed"><parent link="world"/><child link="l0"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.2 -0.1 0.4"/></joint>
  <joint name="j1" type="revolute"><parent link="l0"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0.1 0.2 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="2" effort="10"/></joint>
  <joint name="side_joint" type="revolute"><parent link="l1"/><child link="side"/>
    <origin xyz="0.05 0 0"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
  <joint name="j2" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.2 0 0" rpy="0 0.3 0"/><axis xyz="1 0 0"/>
    <limit lower="-0.1" upper="0.3" velocity="0.5" effort="10"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0 0.15 0" rpy="-0.4 0 0.2"/><axis xyz="0.36 0.48 0.8"/>
    <limit lower="-2" upper="2" velocity="2" effort="10"/></joint>
  <joint name="j4" type="continuous"><parent link="l3"/><child link="l4"/>
    <origin xyz="0.1 0.05 -0.02" rpy="0 0 1.0"/><axis xyz="0 1 0"/></joint>
  <joint name="tipj" type="fixed"><parent link="l4"/><child link="tip"/>
    <origin xyz="0 0 0.07" rpy="0.5 0.4 0.3"/></joint>
  <joint name="finger_joint" type="revolute"><parent link="tip"/><child link="finger"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
</robot>
"""


def test_general_chain_prismatic_unaligned_continuous_and_side_branches(tmp_path):
    urdf = tmp_path / "synth.urdf"
    urdf.write_text(SYNTH_URDF)
    tcp = np.array([0.01, -0.02, 0.05])
    m = RobotModel.load(urdf, base_frame="l0", tip_frame="tip", tcp=tcp)
    assert m.joint_names == ("j1", "j2", "j3", "j4") and m.ur is None
    np.testing.assert_allclose(m.lower[:3], [-3, -0.1, -2])
    assert np.isinf(m.lower[3]) and np.isinf(m.upper[3])  # continuous
    np.testing.assert_allclose(m.velocity_limits[:3], [2, 0.5, 2])
    # reference: Pinocchio on the full model, side and finger joints at 0, continuous joint as (cos, sin)
    full = pin.buildModelFromUrdf(str(urdf))
    data = full.createData()
    rng = np.random.default_rng(4)
    Q = np.column_stack(
        [rng.uniform(-3, 3, 30), rng.uniform(-0.1, 0.3, 30), rng.uniform(-2, 2, 30), rng.uniform(-9, 9, 30)]
    )
    P, R = m.fk_batch(Q)
    b, t = full.getFrameId("l0"), full.getFrameId("tip")
    for k, q in enumerate(Q):
        qf = pin.neutral(full)
        for name, v in zip(("j1", "j2", "j3"), q[:3], strict=True):
            qf[full.joints[full.getJointId(name)].idx_q] = v
        i4 = full.joints[full.getJointId("j4")].idx_q
        qf[i4 : i4 + 2] = np.cos(q[3]), np.sin(q[3])
        pin.framesForwardKinematics(full, data, qf)
        M = data.oMf[b].inverse() * data.oMf[t] * pin.SE3(np.eye(3), tcp)
        assert np.abs(P[k] - M.translation).max() < 1e-14
        assert np.abs(R[k] - M.rotation).max() < 1e-14
        if k < 5:
            np.testing.assert_allclose(m.jacobian(q), _fd_jacobian(m, q), atol=2e-8)
            np.testing.assert_allclose(m.jacobian_batch(q[None])[0], m.jacobian(q), atol=1e-13)


def test_panda_chain_locks_the_fingers():
    urdf = example_robot_data_root() / "robots/panda_description/urdf/panda.urdf"
    m = RobotModel.load(urdf, base_frame="panda_link0", tip_frame="panda_hand", tcp=(0, 0, 0.1))
    assert m.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8)) and m.ur is None
    full = pin.buildModelFromUrdf(str(urdf))
    data = full.createData()
    q = np.array([0.1, -0.5, 0.3, -2.0, 0.2, 1.5, 0.7])
    qf = pin.neutral(full)
    qf[:7] = q
    pin.framesForwardKinematics(full, data, qf)
    M = data.oMf[full.getFrameId("panda_link0")].inverse() * data.oMf[full.getFrameId("panda_hand")]
    np.testing.assert_allclose(m.fk(q)[0], M.translation + M.rotation @ [0, 0, 0.1], atol=1e-14)


# ---------------------------------------------------------------------------------------- recorded chains
def _recorded(model: RobotModel) -> dict:
    """describe() as a model file holds it (through JSON)."""
    return json.loads(json.dumps(model.describe(), allow_nan=False))


def _same_kinematics(a: RobotModel, b: RobotModel, Q: np.ndarray) -> None:
    assert a.joint_names == b.joint_names and (a.ur is None) == (b.ur is None)
    for key in ("lower", "upper", "velocity_limits", "acceleration_limits", "prismatic"):
        assert np.array_equal(getattr(a, key), getattr(b, key)), key
    for x, y in zip(a.fk_jacobian_batch(Q), b.fk_jacobian_batch(Q), strict=True):
        assert np.array_equal(x, y)  # bit for bit: the recorded floats are Pinocchio's own
    if a.ur is not None:
        assert a.ur == b.ur


@pytest.mark.parametrize("which", ["ur5", "synth"])
def test_a_recorded_chain_is_the_urdf_chain_bit_for_bit(which, tmp_path):
    """The UR5 and a non-UR chain (prismatic, unaligned axis, continuous joint, side branches): a model rebuilt
    from its JSON record has the same joints, limits (unbounded stays unbounded), FK and Jacobians to the bit,
    and its Pinocchio side (fk, built on first use) agrees with the vectorised chain."""
    if which == "ur5":
        ref, kw = RobotModel.load(), {}
    else:
        urdf = tmp_path / "synth.urdf"
        urdf.write_text(SYNTH_URDF)
        kw = {"urdf": urdf, "base_frame": "l0", "tip_frame": "tip", "tcp": (0.01, -0.02, 0.05)}
        ref = RobotModel.load(**kw)
    rec = RobotModel.load(**kw, recorded=_recorded(ref))  # no Pinocchio yet: test_a_model_from_its_record_…
    Q = np.random.default_rng(5).uniform(-2.0, 2.0, (50, ref.n))
    _same_kinematics(rec, ref, Q)
    for q in Q[:5]:
        np.testing.assert_allclose(rec.fk(q)[0], ref.fk_batch(q[None])[0][0], rtol=0, atol=1e-14)


def test_a_record_of_another_urdf_frame_or_tcp_is_not_used(tmp_path):
    """The record holds for one URDF file content (sha256), frames and TCP; otherwise the URDF is read."""
    urdf = tmp_path / "synth.urdf"
    urdf.write_text(SYNTH_URDF)
    kw = {"base_frame": "l0", "tip_frame": "tip", "tcp": (0.01, -0.02, 0.05)}
    record = _recorded(RobotModel.load(urdf, **kw))
    moved = SYNTH_URDF.replace(
        '<origin xyz="0.2 0 0" rpy="0 0.3 0"/>', '<origin xyz="0.25 0 0" rpy="0 0.3 0"/>'
    )
    urdf.write_text(moved)  # the robot changed after the record was made
    m = RobotModel.load(urdf, **kw, recorded=record)
    # read from the URDF: the moved joint, and the kinematics of the URDF as it is now
    np.testing.assert_allclose(m.describe()["chain"]["joint_translations"][1], [0.25, 0.0, 0.0], atol=1e-15)
    _same_kinematics(m, RobotModel.load(urdf, **kw), np.zeros((1, 4)))
    urdf.write_text(SYNTH_URDF)
    for change in ({"tcp": (0.0, 0.0, 0.05)}, {"tip_frame": "l4"}):
        m = RobotModel.load(urdf, **{**kw, **change}, recorded=record)
        _same_kinematics(m, RobotModel.load(urdf, **{**kw, **change}), np.zeros((1, 4)))
    # nor is a record of another chain version: its numbers equal the URDF's here, so what shows it is that
    # Pinocchio is loaded for it (test_a_model_from_its_record_loads_pinocchio_only_when_asked)


_LOADS_PINOCCHIO = """
import json, sys
from pathlib import Path
from dmpctl.robot.model import RobotModel
urdf, record, then_fk = Path(sys.argv[1]), json.loads(Path(sys.argv[2]).read_text()), sys.argv[3] == "fk"
kw = {"base_frame": "l0", "tip_frame": "tip", "tcp": (0.01, -0.02, 0.05)}
m = RobotModel.load(urdf, **kw, recorded=record)
loaded = ["pinocchio" in sys.modules]
if then_fk:
    m.fk([0.0] * m.n)
    loaded.append("pinocchio" in sys.modules)
print(json.dumps(loaded))
"""


def test_a_model_from_its_record_loads_pinocchio_only_when_asked(tmp_path):
    """What the record is for: a command that reads a fitted model (generate) builds the robot without
    importing Pinocchio, until something needs it (fk); a record of another chain version is not trusted, so
    Pinocchio reads the URDF. Each in a fresh interpreter, where nothing has imported Pinocchio before."""
    import subprocess
    import sys

    urdf = tmp_path / "synth.urdf"
    urdf.write_text(SYNTH_URDF)
    kw = {"base_frame": "l0", "tip_frame": "tip", "tcp": (0.01, -0.02, 0.05)}
    record = _recorded(RobotModel.load(urdf, **kw))
    old = {**record, "chain": {**record["chain"], "version": 0}}

    def loads(rec: dict, then: str) -> list[bool]:
        path = tmp_path / "record.json"
        path.write_text(json.dumps(rec))
        args = [sys.executable, "-c", _LOADS_PINOCCHIO, str(urdf), str(path), then]
        done = subprocess.run(args, capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        return json.loads(done.stdout)

    assert loads(record, "fk") == [False, True]
    assert loads(old, "") == [True]


def test_a_tampered_record_is_refused_when_pinocchio_sees_the_urdf():
    """Same URDF sha256 but a chain that is not the URDF's (edited by hand): the first Pinocchio use refuses."""
    record = _recorded(RobotModel.load())
    record["chain"]["joint_translations"][2][0] += 1e-6
    m = RobotModel.load(recorded=record)
    with pytest.raises(ValueError, match="recorded kinematic chain differs from this URDF"):
        m.fk(np.zeros(6))


def test_loading_a_recorded_robot_imports_no_pinocchio(tmp_path):
    """What the record is for: generate's robot without Pinocchio (and IK, FK and limit checks work)."""
    import subprocess
    import sys

    path = tmp_path / "robot.json"
    path.write_text(json.dumps(_recorded(RobotModel.load())))
    code = (
        "import json, sys; import numpy as np; from dmpctl.robot.model import RobotModel\n"
        "from dmpctl.robot.ik import ik_batch; from dmpctl.robot.limits import passes_limits\n"
        f"m = RobotModel.load(recorded=json.load(open({str(path)!r})))\n"
        "q = np.array([0.1, -1.6, 1.8, -1.7, -1.57, 0.2]); p, R = m.fk_batch(q[None])\n"
        "Q, ok = ik_batch(m, p, R[0], q); assert ok.all() and np.abs(Q[0] - q).max() < 1e-9\n"
        "print('pinocchio' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
