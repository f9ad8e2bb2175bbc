"""The rotational admittance on SO(3) (dmpctl.control.admittance.RotationalAdmittance) and its use in hybrid.

Truths: the continuous solution of J ω' + D ω = τ (a first-order lag), the composition of rotations on the
group (exp(b z) exp(a x), which is not exp(a x + b z)), the cross product of a force and its lever.
"""

from __future__ import annotations

import numpy as np
import pytest

from dmpctl.control.admittance import (
    RotationalAdmittance,
    RotationalGains,
    default_rotational_gains,
    torque_about,
)
from dmpctl.control.loop import PHASE_APPROACH, PHASE_INSERT, End, Tick
from dmpctl.control.plan import JointTrajectory, Plan
from dmpctl.control.strategies.hybrid import Hybrid, HybridSettings
from dmpctl.control.strategies.search import Search, SearchSettings
from dmpctl.dmp.lie import so3_exp, so3_log
from dmpctl.robot.model import RobotModel
from dmpctl.sim.scene import Q_REF

DT = 0.01
WIDE = dict(max_angle=3.0, max_rate=10.0, max_accel=1e6)


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.load()


@pytest.fixture(scope="module")
def still() -> Plan:
    """A plan that holds the robot at Q_REF for 1 s (no force profile)."""
    t = np.arange(0, 1.0001, DT)
    Q = np.repeat(Q_REF[None], len(t), 0)
    return Plan(0, JointTrajectory(t, Q, np.zeros_like(Q)))


def test_a_constant_torque_turns_at_the_continuous_solution():
    g = RotationalGains(inertia=0.5, damping=2.0, deadband=0.02, **WIDE)  # J/D = 0.25 s: a visible lag
    rot = RotationalAdmittance(g, DT)
    tau = np.array([0.0, 0.0, 0.52])
    u = 0.5  # the torque beyond the dead-band
    for k in range(1, 101):
        rv, w = rot.step(tau)
        t = k * DT
        w_exact = u / g.damping * (1 - np.exp(-g.damping * t / g.inertia))
        assert w[2] == pytest.approx(w_exact, rel=1e-12)
    # the angle: the exponential map of ω dt per period, about one axis the sum of ω dt exactly
    omegas = [u / g.damping * (1 - np.exp(-g.damping * k * DT / g.inertia)) for k in range(1, 101)]
    assert rv[2] == pytest.approx(sum(omegas) * DT, rel=1e-12)
    assert np.allclose(rv[:2], 0.0)


def test_turns_compose_on_the_group_not_as_summed_angles():
    g = RotationalGains(inertia=1e-4, damping=1.0, deadband=0.0, **WIDE)
    rot = RotationalAdmittance(g, DT)
    for _ in range(50):  # 0.5 rad/s about x for 0.5 s, then about z
        rot.step([0.5, 0.0, 0.0])
    for _ in range(50):
        rot.step([0.0, 0.0, 0.5])
    a = b = 0.25  # J/D = 0.1 ms: the lag is below 1e-3 of the angle
    R_group = so3_exp(np.array([0, 0, b])) @ so3_exp(np.array([a, 0, 0]))
    assert np.abs(rot.R - R_group).max() < 2e-3
    summed = so3_exp(np.array([a, 0.0, b]))
    assert np.abs(rot.R - summed).max() > 10 * np.abs(rot.R - R_group).max()  # Euler-like sums are wrong
    assert np.allclose(rot.R @ rot.R.T, np.eye(3), atol=1e-12) and np.linalg.det(rot.R) == pytest.approx(1.0)


def test_an_axis_turns_only_about_itself_and_the_limits_hold():
    g = RotationalGains(inertia=1e-4, damping=0.1, deadband=0.005, max_angle=np.radians(10), max_rate=0.2,
                        max_accel=2.0)  # fmt: skip
    rot = RotationalAdmittance(g, DT)
    axis = np.array([0.0, 0.6, 0.8])
    speeds = []
    for _ in range(300):
        rv, w = rot.step([0.3, 0.1, 0.2], axis=axis)
        assert np.linalg.norm(np.cross(rv, axis)) < 1e-12 and np.linalg.norm(np.cross(w, axis)) < 1e-12
        speeds.append(np.linalg.norm(w))
    assert np.linalg.norm(rv) == pytest.approx(np.radians(10), abs=1e-12)  # held at the angle limit
    # it brakes before the angle limit: never faster than 0.2 rad/s, changes of 2 rad/s² (the very last
    # braking step, where the remainder is cut, at most twice that)
    assert max(speeds) <= 0.2 + 1e-12 and np.max(np.abs(np.diff([0.0, *speeds]))) <= 2 * 2.0 * DT
    # lower gains: the turn slows down at max_accel, it does not jump (the wrist's acceleration limit)
    rot.reset()
    for _ in range(40):
        rot.step([0.0, 0.0, 1.0])
    before = np.linalg.norm(rot.w)
    rot.retune(RotationalGains(inertia=0.01, damping=40.0, max_angle=1.0, max_rate=0.05, max_accel=1.0))
    _, w = rot.step([0.0, 0.0, 1.0])
    assert before == pytest.approx(0.2) and np.linalg.norm(w) == pytest.approx(before - 1.0 * DT)


def test_torque_about_a_point_removes_the_lever_of_the_force():
    f = np.array([3.0, -1.0, 7.0])
    r = np.array([0.0, 0.0, 0.1085])  # sensor origin → the tool point
    # a force acting at the tool point has no moment about it, but the sensor measures r × f
    wrench = np.concatenate([f, np.cross(r, f)])
    np.testing.assert_allclose(torque_about(wrench, r), 0.0, atol=1e-15)
    pure = np.array([0.0, 0.0, 0.0, 0.01, 0.02, 0.03])
    np.testing.assert_allclose(torque_about(pure, r), pure[3:])


def test_hybrid_adds_the_rotation_only_when_asked(robot, still):
    twist = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.5])  # 0.5 N·m about base z, no force
    finals = {}
    for on in (False, True):
        h = Hybrid(HybridSettings(rotational=default_rotational_gains() if on else None))
        h.begin(still, robot, DT)
        for k in range(50):
            cmd = h.step(Tick(k, k * DT, Q_REF, twist))
        finals[on] = robot.fk(cmd.q)
    p0, R0 = robot.fk(Q_REF)
    assert np.abs(finals[False][1] - R0).max() < 1e-9  # the thesis's controller: no turn
    turned = so3_log(finals[True][1] @ R0.T)
    assert turned[2] > 0 and np.linalg.norm(turned[:2]) < 1e-3 * turned[2]  # about base z, the torque's way
    assert np.linalg.norm(finals[True][0] - p0) < 1e-6  # about the tool point: it does not move


def test_search_turns_before_the_bore_too_when_asked(robot, still):
    """The search with the rotational admittance turns by the torque about the tip from its first tick (a
    misaligned peg may enter the bore and jam during the approach, which the insert phase never reaches);
    without it the tool's orientation is the plan's."""
    tilt_torque = np.array([0.0, 0.0, 0.0, 0.3, 0.0, 0.0])  # 0.3 N·m about base x, no force
    finals = {}
    for on in (False, True):
        hybrid = HybridSettings(rotational=default_rotational_gains() if on else None)
        s = Search(SearchSettings(hybrid=hybrid))
        s.begin(still, robot, DT)
        for k in range(50):
            cmd = s.step(Tick(k, k * DT, Q_REF, tilt_torque))
            assert cmd.phase == PHASE_APPROACH
        finals[on] = robot.fk(cmd.q)
    p0, R0 = robot.fk(Q_REF)
    assert np.abs(finals[False][1] - R0).max() < 1e-9
    turned = so3_log(finals[True][1] @ R0.T)
    # about base x, the torque's way
    assert turned[0] > 1e-4 and np.linalg.norm(turned[1:]) < 1e-3 * turned[0]
    assert np.linalg.norm(finals[True][0] - p0) < 1e-6  # about the tool point


@pytest.mark.parametrize("strategy", ["hybrid", "search"])
@pytest.mark.parametrize(
    ("torque_nm", "expect_s"),
    [
        (0.01, 1.5),  # under the dead-band: no turn, the settle alone
        (0.2, 10.0 + 1.5),  # turning at 0.0045 rad/s: the whole wait, then the settle
        (0.5, None),  # turning at 0.012 rad/s: until the turn stops at the ±3° limit, then the settle
    ],
)
def test_the_settle_waits_while_the_rotational_admittance_still_turns_the_peg(
    robot, still, strategy, torque_nm, expect_s
):
    """At the plan's end the settle (1.5 s) waits while the admittance turns the peg faster than 0.002 rad/s,
    for at most 10 s: a jammed peg the walls still turn is not done (hybrid, and the search's insertion)."""
    gains = default_rotational_gains()
    hybrid = HybridSettings(rotational=gains)
    s = Hybrid(hybrid) if strategy == "hybrid" else Search(SearchSettings(hybrid=hybrid))
    s.begin(still, robot, DT)
    s.s = float(still.trajectory.t[-1])  # the plan at its end
    if strategy == "search":
        s.phase = PHASE_INSERT  # inserted
    wrench = np.array([0.0, 0.0, 0.0, torque_nm, 0.0, 0.0])
    k = 0
    while not isinstance(s.step(Tick(k, k * DT, Q_REF, wrench)), End):
        k += 1
        assert k < 3000
    if expect_s is None:  # w = (τ − dead-band)/D until the offset brakes at max_angle
        w = (torque_nm - gains.deadband) / gains.damping
        expect_s = gains.max_angle / w + w / (2 * gains.max_accel) + 1.5
        assert s.rot.rotvec @ s.rot.rotvec == pytest.approx(gains.max_angle**2, rel=1e-6)
    assert k * DT == pytest.approx(expect_s, abs=0.1)
    assert s.result()["turn_wait_s"] == pytest.approx(expect_s - 1.5, abs=0.1)
