"""The real ur_rtde 1.6.5 (rtde_control, rtde_receive, dashboard_client) against the UR controller emulator.

Truths are independent of the emulator's own code paths where possible: Pinocchio FK for the TCP pose, the
trapezoid/first-order laws stated in dmpctl.testing.ur_controller, the contact stiffness times the depth.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from helpers.emulator import WAIT_S, consistent, emulator, opt, until

from dmpctl.robot.model import RobotModel
from dmpctl.testing.ur_controller import CONTACT_STIFFNESS, WRENCH_BIAS

rtde_control = pytest.importorskip("rtde_control")
rtde_receive = pytest.importorskip("rtde_receive")

Q0 = np.array([0.1, -1.4, 1.5, -1.67, -1.5708, 0.2])
VARS = ["timestamp", "actual_q", "actual_qd", "actual_TCP_pose", "actual_TCP_force", "safety_status_bits",
        "runtime_state"]  # fmt: skip


def _connect(host: str):
    rcv = rtde_receive.RTDEReceiveInterface(host, -1.0, VARS)
    ctl = rtde_control.RTDEControlInterface(host)
    return ctl, rcv


def _close(ctl, rcv) -> None:
    """Both at once: ur_rtde's disconnect waits half a second inside each."""
    import threading

    threads = [threading.Thread(target=iface.disconnect) for iface in (ctl, rcv)]
    for th in threads:
        th.start()
    for th in threads:
        th.join(10)


def _samples(rcv, n: int, *getters) -> list[tuple]:
    """``n`` consistent samples (:func:`emulator.consistent`) of ``n`` distinct controller cycles."""
    out: list[tuple] = []
    end = time.monotonic() + WAIT_S
    while len(out) < n and time.monotonic() < end:
        s = consistent(rcv, *getters)
        if not out or s[0] != out[-1][0]:
            out.append(s)
        time.sleep(0.001)
    assert len(out) == n, f"{len(out)} of {n} RTDE samples within {WAIT_S} s"
    return out


def _after(rcv, ts: float, *getters) -> tuple:
    """A consistent sample from controller time ``ts`` on (waits for the client's stream to get there)."""

    def probe():
        s = consistent(rcv, *getters)
        return s if s[0] >= ts - 1e-9 else None

    return until(probe, f"an RTDE sample at controller time {ts:.3f} s")


def _held(rcv, what: str) -> tuple[float, np.ndarray]:
    """(timestamp, q) once the arm reads the same joints in two samples 0.1 s (controller time) apart: the
    client's stream may show the motion before a stop for a while after the stop was confirmed."""

    def probe():
        ts0, q0 = consistent(rcv, rcv.getActualQ)
        ts1, q1 = _after(rcv, ts0 + 0.1, rcv.getActualQ)
        return (ts1, np.array(q1)) if q1 == q0 else None

    return until(probe, what)


@pytest.mark.realtime
def test_connect_and_read_state():
    model = RobotModel.load()
    with emulator(opt("q0", Q0)) as emu:
        ctl, rcv = _connect(emu.host)
        try:
            assert ctl.isConnected() and rcv.isConnected() and ctl.isProgramRunning()
            np.testing.assert_allclose(rcv.getActualQ(), Q0, atol=1e-12)
            p, R = model.fk(Q0)  # Pinocchio: an independent FK
            pose = np.array(rcv.getActualTCPPose())
            np.testing.assert_allclose(pose[:3], p, atol=1e-9)
            from scipy.spatial.transform import Rotation

            np.testing.assert_allclose(Rotation.from_rotvec(pose[3:]).as_matrix(), R, atol=1e-9)
            # controller time advances in whole 8 ms cycles (CB3) between the packages the client sees
            steps = np.diff([s[0] for s in _samples(rcv, 20)]) / 0.008
            np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)
            assert steps.min() > 1 - 1e-6
            assert not rcv.isProtectiveStopped()
            # before zeroFtSensor the CB3 estimate carries its bias (20 packages: sigma of the mean 0.02 N);
            # after it, only the 0.1 N noise is left
            f0 = np.mean([s[1] for s in _samples(rcv, 20, rcv.getActualTCPForce)], axis=0)
            np.testing.assert_allclose(f0[:3], WRENCH_BIAS[:3], atol=0.15)
            assert ctl.zeroFtSensor()
            # the client's stream shows the tare a few packages later: fz leaves the -3.5 N bias (35 sigma)
            until(lambda: abs(rcv.getActualTCPForce()[2]) < 0.5 * abs(WRENCH_BIAS[2]) or None, "the tare")
            f1 = np.mean([s[1] for s in _samples(rcv, 20, rcv.getActualTCPForce)], axis=0)
            assert np.abs(f1[:3]).max() < 0.15
        finally:
            _close(ctl, rcv)


@pytest.mark.realtime
def test_movej_blocks_until_there_servoj_tracks_with_lag_servostop_stops():
    """Laws of dmpctl.testing.ur_controller, checked on samples stamped with the controller's clock (the
    client's reading lags the controller by however long the host keeps its receive thread waiting)."""
    with emulator(opt("q0", Q0)) as emu:
        ctl, rcv = _connect(emu.host)
        try:
            target = Q0 + np.array([0.2, -0.1, 0.1, 0.0, 0.05, -0.3])
            assert ctl.moveJ(list(target), 1.0, 2.0)
            assert ctl.isSteady()  # asked of the controller after moveJ returned: at rest, so it blocked
            _, q = _held(rcv, "the arm at rest after moveJ")
            np.testing.assert_allclose(q, target, atol=1e-9)  # moveJ ends on its target

            # servoJ to a fixed target: a first-order lag with tau = lookahead/2 = 50 ms, the joint speed
            # clipped at pi rad/s. The wrist joint steps 0.3 rad (clipped for the first cycles), the pan
            # joint 0.01 rad (never clipped: its error falls by exp(-dt/tau) per cycle, exactly)
            goal = target + np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.3])
            got: list[tuple] = []
            for _k in range(60):  # 60 periods of the client (>= 0.48 s of controller time: ~10 tau)
                t0 = ctl.initPeriod()
                assert ctl.servoJ(list(goal), 0.5, 0.5, 0.008, 0.1, 300.0)
                ctl.waitPeriod(t0)
                got.append(consistent(rcv, rcv.getActualQ, rcv.getActualQd))
            ts = np.array([g[0] for g in got])
            Q, QD = np.array([g[1] for g in got]), np.array([g[2] for g in got])
            err = goal[0] - Q[:, 0]
            moving = (err < 0.01 - 1e-12) & (err > 1e-7)
            assert moving.sum() >= 10, err
            slope, _ = np.polyfit(ts[moving], np.log(err[moving]), 1)
            assert slope == pytest.approx(-1.0 / 0.05, rel=1e-6)  # the lag's time constant
            assert np.abs(QD[:, 5]).max() == pytest.approx(np.pi, rel=1e-9)  # the speed clip
            np.testing.assert_allclose(Q[-1, 1:5], target[1:5], atol=1e-12)  # the rest stayed
            assert ctl.servoStop(4.0)
            _, q_stop = _held(rcv, "the arm at rest after servoStop")
            assert ctl.isSteady()
            ts_a, qd = consistent(rcv, rcv.getActualQd)
            assert np.abs(qd).max() < 1e-9
            # it stays stopped
            _, q_later = _after(rcv, ts_a + 0.1, rcv.getActualQ)
            np.testing.assert_array_equal(q_later, q_stop)
        finally:
            _close(ctl, rcv)


@pytest.mark.realtime
def test_stopscript_ends_the_program_and_later_commands_fail():
    with emulator(opt("q0", Q0)) as emu:
        ctl, rcv = _connect(emu.host)
        try:
            ctl.stopScript()
            # both interfaces' streams report it once they have caught up with the controller
            until(lambda: (not ctl.isProgramRunning()) or None, "the control interface: program stopped")
            until(lambda: rcv.getRuntimeState() == 1 or None, "runtime_state STOPPED")
            assert not ctl.servoJ(list(Q0), 0.5, 0.5, 0.008, 0.1, 300.0)
            assert not ctl.moveJ(list(Q0 + 0.1), 0.5, 0.5)
            np.testing.assert_allclose(rcv.getActualQ(), Q0, atol=1e-12)
            emu.wait_for("program stopped: stopScript")
        finally:
            _close(ctl, rcv)


@pytest.mark.realtime
def test_teach_mode_follows_the_hand_and_ends():
    with emulator(opt("q0", Q0)) as emu:
        ctl, rcv = _connect(emu.host)
        try:
            assert ctl.teachMode()

            # the emulated hand swings only the pan joint: q0 + A/2 (1 - cos 2 pi t / P), A = 0.2, P = 4 s
            def past(d: float):
                def probe():
                    q = np.array(rcv.getActualQ())
                    return q if q[0] - Q0[0] > d else None

                return probe

            seen = [until(past(d), f"the hand {d} rad along") for d in (0.01, 0.03, 0.05)]
            for q in seen:
                np.testing.assert_allclose(q[1:], Q0[1:], atol=1e-12)
                assert 0.0 < q[0] - Q0[0] <= 0.2 + 1e-12
            assert ctl.endTeachMode()
            _, held = _held(rcv, "the arm held after endTeachMode")
            assert 0.0 < held[0] - Q0[0] <= 0.2 + 1e-12
            np.testing.assert_allclose(held[1:], Q0[1:], atol=1e-12)
        finally:
            _close(ctl, rcv)


@pytest.mark.realtime
def test_contact_force_is_stiffness_times_depth():
    model = RobotModel.load()
    tip, _ = model.fk(Q0)
    rim = tip - np.array([0.01, 0.0, 0.002])  # block top 2 mm below the tip; the hole 10 mm to the side
    with emulator(opt("q0", Q0), opt("hole", rim), "--force-noise", "0") as emu:
        ctl, rcv = _connect(emu.host)
        try:
            assert ctl.zeroFtSensor()
            # noise-free: the bias reads exactly zero once the client's stream shows the tare
            until(lambda: not np.any(rcv.getActualTCPForce()) or None, "a zero wrench after zeroFtSensor")
            # press 1 mm into the surface: moveJ to the IK of a pose 3 mm lower
            q_down = _ik_lower(model, Q0, 0.003)
            assert ctl.moveJ(list(q_down), 0.2, 1.0)

            # the joints and the wrench of one package, once the stream shows the arm at q_down
            def at_q_down():
                s = consistent(rcv, rcv.getActualQ, rcv.getActualTCPForce)
                return s if np.allclose(s[1], q_down, rtol=0, atol=1e-12) else None

            _, q, f = until(at_q_down, "the arm at q_down")
            f = np.array(f)
            depth = rim[2] - model.fk(np.array(q))[0][2]
            np.testing.assert_allclose(f[2], CONTACT_STIFFNESS * depth, rtol=1e-6)
            np.testing.assert_allclose(depth, 0.001, atol=1e-6)
            np.testing.assert_allclose(f[:2], 0.0, atol=1e-9)
        finally:
            _close(ctl, rcv)


def _ik_lower(model: RobotModel, q: np.ndarray, dz: float) -> np.ndarray:
    """Joints that move the tool point ``dz`` straight down (Newton on Pinocchio's Jacobian)."""
    p0, R0 = model.fk(q)
    goal = p0 - np.array([0.0, 0.0, dz])
    qk = q.copy()
    for _ in range(20):
        p, R = model.fk(qk)
        E = R0 @ R.T
        err = np.concatenate(
            [goal - p, 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])]
        )
        qk = qk + np.linalg.lstsq(model.jacobian(qk), err, rcond=None)[0]
    return qk
