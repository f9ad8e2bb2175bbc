"""The executor on a fake robot: limits, force guard, protective stop, tare, phase stopping, compliance.

The fake (:class:`PointMassTool`) is independent of MuJoCo: the UR5's nominal kinematics place a commanded
tool point; the tool tip is a point mass pulled there by a stiff spring-damper (the arm) and pushed by a
spring contact with a block whose hole has a 45° chamfer (peg radius folded into the hole: the tip must be
within the 0.9 mm clearance of the axis to go in).
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers.loop import CLEARANCE, DT, RIM, PointMassTool, descent, run_hybrid, run_positional

from dmpctl import scenario
from dmpctl.control.admittance import AdmittanceGains
from dmpctl.control.loop import (
    STOP_ACCELERATION,
    STOP_FORCE,
    STOP_POSITION,
    STOP_PROTECTIVE,
    STOP_SPEED,
    STOP_START,
    TickLimits,
)
from dmpctl.control.plan import ForceProfile, JointTrajectory
from dmpctl.control.strategies.hybrid import HybridSettings, VelocityStepLimit
from dmpctl.drivers.base import DriverState
from dmpctl.robot.ik import ik, ik_path
from dmpctl.robot.model import RobotModel
from dmpctl.sim.scene import Q_REF


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.load()


@pytest.fixture(scope="module")
def insert(robot) -> JointTrajectory:
    """30 mm above the taught rim to 20 mm below it in 2 s."""
    return descent(robot, RIM[:2], RIM[2] + 0.03, RIM[2] - 0.02, 2.0)


def far_rim() -> np.ndarray:
    return RIM - np.array([0.0, 0.0, 1.0])  # the block 1 m below: free motion


# ----------------------------------------------------------------------------------------- positional
def test_positional_sends_the_trajectory_unchanged(robot, insert):
    drv = PointMassTool(robot, insert.q[0], far_rim())
    log = run_positional(drv, insert, robot, settle_s=0.2, tare_ticks=5)
    assert log.outcome == "completed" and log.stop == ""
    n = len(insert.t)
    assert len(log.t) == 5 + n + 20  # tare, the trajectory, the settle
    sent = np.array(drv.sent)
    np.testing.assert_array_equal(sent[5 : 5 + n], insert.q)
    np.testing.assert_array_equal(sent[:5], np.tile(insert.q[0], (5, 1)))
    np.testing.assert_array_equal(sent[5 + n :], np.tile(insert.q[-1], (20, 1)))
    np.testing.assert_allclose(log.t, DT * np.arange(len(log.t)))


def test_too_fast_waypoint_is_refused_and_never_sent(robot, insert):
    q = insert.q.copy()
    q[60:, 2] += 0.05  # elbow jumps 0.05 rad in one period: 5 rad/s > pi rad/s
    bad = JointTrajectory(insert.t, q, insert.qd)
    drv = PointMassTool(robot, q[0], far_rim())
    log = run_positional(drv, bad, robot, tare_ticks=0)
    assert log.outcome == "stopped" and log.stop == STOP_SPEED
    assert "elbow_joint" in log.reason and "5.0" in log.reason
    assert drv.stops >= 1
    sent = np.array(drv.sent)
    assert len(sent) == 60  # waypoints 0..59 went out, the jump did not
    np.testing.assert_array_equal(sent[-1], q[59])
    np.testing.assert_array_equal(log.q_cmd[-1], log.q_meas[-1])  # the last row records "hold"


def test_sudden_acceleration_is_refused(robot, insert):
    q = insert.q.copy()
    ramp = 0.005 * np.arange(1, len(q) - 59)  # from rest to 0.5 rad/s in one period: 50 rad/s²
    q[60:, 0] += ramp
    drv = PointMassTool(robot, q[0], far_rim())
    log = run_positional(drv, JointTrajectory(insert.t, q, insert.qd), robot, tare_ticks=0)
    assert log.stop == STOP_ACCELERATION and "shoulder_pan_joint" in log.reason
    assert len(drv.sent) == 60


def test_position_limit_is_refused_before_it_is_reached(robot):
    q0 = Q_REF.copy()
    n = 401
    t = DT * np.arange(n)
    u = t / t[-1]
    s = u**3 * (10 - 15 * u + 6 * u**2)
    Q = q0 + np.outer(s, [0.0, 0.0, 1.3, 0.0, 0.0, 0.0])  # elbow 1.98 -> 3.28 rad (limit pi less 5 %)
    Qd = np.gradient(Q, DT, axis=0)
    drv = PointMassTool(robot, q0, far_rim())
    log = run_positional(drv, JointTrajectory(t, Q, Qd), robot, tare_ticks=0)
    assert log.stop == STOP_POSITION and "elbow_joint" in log.reason
    limit = np.pi - 0.05 * np.pi
    sent = np.array(drv.sent)
    assert sent[:, 2].max() <= limit < Q[len(sent), 2]  # everything sent is inside, the next is not


def test_start_pose_is_checked_before_anything_is_sent(robot, insert):
    drv = PointMassTool(robot, insert.q[0] + np.array([0, 0, 0, 0.05, 0, 0]), far_rim())
    log = run_positional(drv, insert, robot)
    assert log.stop == STOP_START and "wrist_1_joint" in log.reason
    assert drv.sent == []


def test_protective_stop_of_the_driver_ends_the_run(robot, insert):
    class Stopping(PointMassTool):
        def servo(self, q, qd):
            super().servo(q, qd)
            self.protective_stop = self.tick >= 30

    drv = Stopping(robot, insert.q[0], far_rim())
    log = run_positional(drv, insert, robot)
    assert log.stop == STOP_PROTECTIVE and log.protective_stop
    assert len(drv.sent) == 30


# ----------------------------------------------------------------------------------------- force guard
def test_force_guard_ignores_one_spike_and_stops_a_sustained_push(robot, insert):
    drv = PointMassTool(robot, insert.q[0], far_rim())
    drv.extra_force = {40: np.array([0.0, 0.0, 250.0])}  # one 250 N sample: 50 N over the 5-sample window
    log = run_positional(drv, insert, robot, force_limit_n=60.0, guard_window=5)
    assert log.outcome == "completed" and log.peak_force == pytest.approx(250.0)

    # pushing 20 mm into the flat top (the hole 10 mm away): position control builds up force until stopped
    drv = PointMassTool(robot, insert.q[0], RIM + np.array([0.01, 0.0, 0.0]))
    log = run_positional(drv, insert, robot, force_limit_n=60.0, guard_window=5)
    assert log.stop == STOP_FORCE and "exceeds the 60.0 N limit" in log.reason
    f = log.wrench[:, :3]
    # it stops at the first tick where the mean force of the last five samples exceeds the limit
    mean_norm = [np.linalg.norm(f[max(0, i - 4) : i + 1].mean(axis=0)) for i in range(len(f))]
    k = next(i for i, m in enumerate(mean_norm) if m > 60.0)
    assert len(f) - 1 == k and np.linalg.norm(f[k]) > 60.0


# ----------------------------------------------------------------------------------------- hybrid
def test_hybrid_in_free_motion_commands_the_trajectory_and_tares_the_bias(robot, insert):
    drv = PointMassTool(robot, insert.q[0], far_rim(), bias=np.array([2.0, -1.0, 5.0, 0.1, 0.0, 0.0]))
    log = run_hybrid(drv, insert, ForceProfile.zero(), robot, settle_s=0.2)
    assert log.outcome == "completed"
    np.testing.assert_allclose(log.wrench[10:], 0.0, atol=1e-12)  # tared after the 10 taring ticks
    assert np.all(log.offset == 0.0)
    np.testing.assert_allclose(np.array(drv.sent)[10 : 10 + len(insert.t)], insert.q, atol=1e-15)


def test_hybrid_offset_reaches_the_tip_through_the_jacobian(robot, insert):
    drv = PointMassTool(robot, insert.q[0], far_rim())
    drv.extra_force = {k: np.array([3.0, -2.0, 1.5]) for k in range(20, 400)}  # a steady push on the tool
    log = run_hybrid(drv, insert, ForceProfile.zero(), robot, settle_s=0.5)
    moving = log.t >= 0.1
    off = log.offset[moving]
    assert off[-1, 0] > 0.001 and off[-1, 1] < -0.0005 and off[-1, 2] > 0.0  # yields along the push
    # the commanded tool point is the nominal one plus the offset, orientation unchanged (DLS step and one
    # Newton correction on the exact FK: micrometres)
    for row in np.flatnonzero(moving)[::25]:
        q_nom, _ = insert.at(log.s[row])
        (p, R), (p0, R0) = robot.fk(log.q_cmd[row]), robot.fk(q_nom)
        np.testing.assert_allclose(p - p0, log.offset[row], atol=2e-6)
        np.testing.assert_allclose(R, R0, atol=1e-5)


def test_hybrid_recovers_a_lateral_error_that_jams_position_control(robot, insert):
    rim = RIM + np.array([0.0015, 0.0, 0.0])  # the hole 1.5 mm from where the trajectory goes
    pos = PointMassTool(robot, insert.q[0], rim)
    log_p = run_positional(pos, insert, robot)
    assert log_p.stop == STOP_FORCE and pos.insertion_depth() < 0.005  # jammed at the entry
    hyb = PointMassTool(robot, insert.q[0], rim)
    log_h = run_hybrid(hyb, insert, ForceProfile.zero(), robot)
    assert log_h.outcome == "completed"
    assert hyb.insertion_depth() > 0.018 and hyb.lateral_offset() <= CLEARANCE
    assert log_h.offset[-1, 0] > 0.0005  # the chamfer pushed the tool towards the hole (+x)


def test_force_profile_is_tracked_in_z(robot):
    # press 15 mm into the flat top: with a 10 N reference added to the spring's press (press="add") the
    # admittance settles where f_ext = f_ref + K_z x (press="max": the test of the press modes below)
    traj = descent(robot, RIM[:2] + np.array([0.01, 0.0]), RIM[2] + 0.01, RIM[2] - 0.015, 1.5)
    drv = PointMassTool(robot, traj.q[0], RIM)
    profile = ForceProfile(np.array([0.0, 10.0]), np.array([[0.0, 0.0, 10.0], [0.0, 0.0, 10.0]]))
    g = AdmittanceGains()
    settings = HybridSettings(gains=g, press="add")
    log = run_hybrid(drv, traj, profile, robot, settings, settle_s=3.0, force_limit_n=200.0)
    assert log.outcome == "completed"
    fz, xz = log.wrench[-1, 2], log.offset[-1, 2]
    # steady state of M x'' + D x' + K x = (f - band) - f_ref
    assert fz - g.deadband[2] - 10.0 == pytest.approx(g.stiffness[2] * xz, abs=0.05)
    assert 10.0 < fz < 30.0  # pressing, but with the admittance's force, not the arm's


# ----------------------------------------------------------------------------------------- phase stopping
def test_phase_stopping_slows_the_time_index_of_a_held_robot(robot):
    v, T = 0.005, 3.0  # 5 mm/s straight down, constant speed
    n = int(T / DT) + 1
    t = DT * np.arange(n)
    P = RIM + np.array([0.0, 0.0, 0.1]) - np.outer(v * t, [0.0, 0.0, 1.0])
    q0 = ik(robot, P[0], scenario.TOOL_DOWN, Q_REF)
    Q = ik_path(robot, P, scenario.TOOL_DOWN, q0)
    traj = JointTrajectory(t, Q, np.gradient(Q, DT, axis=0))
    alpha, band = 300.0, 0.001  # alpha v dt = 0.015: the explicit, one-tick-delayed update stays within 1 %
    settings = HybridSettings(phase_alpha=alpha, phase_deadband=band, max_time_factor=2.0)
    drv = PointMassTool(robot, Q[0], far_rim(), held=True)
    log = run_hybrid(drv, traj, None, robot, settings, phase_stop=True, tare_ticks=0, settle_s=0.0)
    # analytic: ds/dt = 1 while v s < band, then ds (1 + alpha (v s - band)) = dt
    s1 = band / v
    tt = log.t[log.t > s1 + 0.05]
    a, b = alpha * v / 2.0, 1.0 - alpha * band
    c = -(tt - s1) - (a * s1**2 + b * s1)
    s_true = (-b + np.sqrt(b * b - 4 * a * c)) / (2 * a)
    s_loop = log.s[log.t > s1 + 0.05]
    np.testing.assert_allclose(s_loop, s_true, rtol=0.01)  # explicit update + one-tick delay: O(dt)
    assert log.stop == "timeout" and log.s[-1] < 0.9 * T and log.t[-1] == pytest.approx(2.0 * T, abs=0.02)
    # without phase stopping the index is the time
    drv = PointMassTool(robot, Q[0], far_rim(), held=True)
    log = run_hybrid(drv, traj, None, robot, settings, tare_ticks=0, settle_s=0.0)
    np.testing.assert_allclose(log.s[:-1], log.t[:-1], atol=1e-12)


def test_tick_limits_apply_the_margin(robot):
    lim = TickLimits.of(robot, margin=0.05)
    q = Q_REF.copy()
    vmax = 0.95 * np.pi
    ok = lim.check(
        q + np.array([vmax * DT * 0.99, 0, 0, 0, 0, 0]),
        np.zeros(6),
        q,
        np.zeros(6),
        np.array([vmax * 0.99, 0, 0, 0, 0, 0]),
        DT,
    )
    assert ok is None
    bad = lim.check(
        q + np.array([vmax * DT * 1.01, 0, 0, 0, 0, 0]),
        np.zeros(6),
        q,
        np.zeros(6),
        np.array([vmax, 0, 0, 0, 0, 0]),
        DT,
    )
    assert bad is not None and bad[0] == STOP_SPEED


def test_a_velocity_step_the_executor_would_refuse_is_scaled_to_its_limit_and_no_other(robot):
    """VelocityStepLimit against the executor's own check (TickLimits): every shaped velocity passes it, a
    change within the limit is sent bit for bit, and a shaped change keeps its direction."""
    lim = TickLimits.of(robot)
    step = VelocityStepLimit(lim.amax, DT)
    rng = np.random.default_rng(7)
    q, last = Q_REF.copy(), np.zeros(6)
    shaped = 0
    for k in range(400):
        raw = 0.9 * last + rng.normal(0.0, 1.0, 6) * lim.amax * DT * (0.3 if k % 3 else 3.0)
        out = step(raw.copy())
        # positions held, so only the velocity's change is judged (and 0.9: it stays far below the speed limit)
        assert lim.check(q, out, q, last, np.zeros(6), DT) is None, k
        refused = lim.check(q, raw, q, last, np.zeros(6), DT) is not None
        if refused:
            shaped += 1
            change, wanted = out - last, raw - last
            cos = change @ wanted / (np.linalg.norm(change) * np.linalg.norm(wanted))
            assert cos == pytest.approx(1.0, abs=1e-12)
            assert np.max(np.abs(change) / (lim.amax * DT)) == pytest.approx(0.99, rel=1e-9)
        else:
            np.testing.assert_array_equal(out, raw)
        last = out
    assert 50 < shaped < 200  # both kinds of step were asked for


# ----------------------------------------------------------------------------------------- no force sensor
def test_a_driver_without_a_force_sensor_runs_position_control_only(robot, insert):
    from dmpctl.errors import SafetyError

    class NoSensor(PointMassTool):
        has_wrench = False

        def read(self):
            state = super().read()
            return DriverState(state.t, state.q, None, state.wrench_t, state.protective_stop)

    drv = NoSensor(robot, insert.q[0], far_rim())
    log = run_positional(drv, insert, robot, freeze_samples=10)  # no sensor: nothing to watch for a freeze
    assert log.outcome == "completed" and not np.any(log.wrench)
    with pytest.raises(SafetyError, match="strategy hybrid needs a force sensor; this driver has none"):
        run_hybrid(NoSensor(robot, insert.q[0], far_rim()), insert, ForceProfile.zero(), robot)


# ------------------------------------------------------------------------------ hybrid: press and friction
@pytest.mark.parametrize(("learned_n", "below_mm"), [(5.0, 3.0), (2.0, 3.0)])
def test_hybrid_presses_the_larger_of_the_learned_and_the_springs_press(robot, learned_n, below_mm):
    """A plan that slides ``below_mm`` under a flat surface, tracking a learned press: at rest on the surface
    the z spring (K_z) presses K_z δ by itself. press="add" tracks the learned press on top of it; "max"
    presses the larger of the two. The equilibrium of M x'' + D x' + K x = f - f_ref with the dead-band b
    (e > 0): f = f_ref + K x + b, x = δ (the surface holds the tool up), f_ref = max(0, F - K δ) for "max"."""
    beside = RIM[:2] + np.array([0.01, 0.0])  # on the flat top, 10 mm from the hole's axis
    below = below_mm / 1000.0
    traj = descent(robot, beside, RIM[2] + 0.01, RIM[2] - below, 1.0)
    gains = HybridSettings().gains
    k, band = gains.stiffness[2], gains.deadband[2]
    profile = ForceProfile(np.array([0.0, 1.0]), np.array([[0.0, 0.0, learned_n]] * 2))
    for press, expected in (("add", learned_n + k * below), ("max", max(learned_n, k * below))):
        drv = PointMassTool(robot, traj.q[0], RIM)
        log = run_hybrid(drv, traj, profile, robot, HybridSettings(press=press), settle_s=3.0)
        assert log.outcome == "completed"
        assert abs(log.wrench[-1, 2] - (expected + band)) < 0.1, (press, log.wrench[-1, 2], expected + band)


def test_hybrid_friction_allowance_ignores_lateral_force_below_mu_times_the_press():
    """ForceLoop with μ: a lateral force under μ fz moves nothing; above it the tool gives way at the damper's
    rate (f_lat - μ fz)/D (the admittance acts as a damper, M/D << dt)."""
    from dmpctl.control.strategies.hybrid import ForceLoop

    gains = HybridSettings().gains
    mu, fz, dt = 0.3, 5.0, 0.01
    for f_lat, rate in ((1.2, 0.0), (2.0, (2.0 - mu * fz) / gains.damping[0])):
        loop = ForceLoop(gains, HybridSettings().filter_hz, dt)
        w = np.array([f_lat, 0.0, fz, 0.0, 0.0, 0.0])
        xs = [loop.step(w, np.array([0, 0, fz, 0, 0, 0.0]), mu)[0][0] for _ in range(150)]
        assert abs((xs[-1] - xs[-51]) / (50 * dt) - rate) < 1e-6 * max(rate, 1.0)
        if rate == 0.0:
            assert max(map(abs, xs)) == 0.0
        no_allowance = ForceLoop(gains, HybridSettings().filter_hz, dt)
        x0 = [no_allowance.step(w, np.array([0, 0, fz, 0, 0, 0.0]))[0][0] for _ in range(150)]
        assert abs((x0[-1] - x0[-51]) / (50 * dt) - (f_lat - gains.deadband[0]) / gains.damping[0]) < 1e-6
