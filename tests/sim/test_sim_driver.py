"""SimDriver: insertion outcomes from contact physics, the protective stop, tracking, recording, frames."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.sim import nominal_scene, pin_model, pin_tool0_in_base, vertical_path

from dmpctl import scenario
from dmpctl.drivers.sim import SimDriver
from dmpctl.sim import scene as S


def _run(drv: SimDriver, qs: np.ndarray, qds: np.ndarray, settle: int = 50) -> None:
    drv.reset(qs[0])
    for q, qd in zip(qs, qds, strict=True):
        drv.servo(q, qd)
    for _ in range(settle):
        drv.servo(qs[-1], np.zeros(6))


def test_aligned_peg_inserts_to_the_demonstrated_depth() -> None:
    drv = SimDriver()
    qs, qds = vertical_path((0.0, 0.0), 0.02, -scenario.INSERT_DEPTH)
    _run(drv, qs, qds)
    assert not drv.protective_stop
    assert abs(drv.insertion_depth() - scenario.INSERT_DEPTH) < 2e-4
    assert drv.lateral_offset() < 1e-4
    assert drv.contact_force() < 1.0  # slid in without touching the wall


def test_peg_4mm_off_lands_on_the_top_and_does_not_go_in() -> None:
    """4 mm > clearance 0.9 mm + chamfer 1 mm: the peg end meets the flat top beside the chamfer."""
    drv = SimDriver()
    qs, qds = vertical_path((0.004, 0.0), 0.02, -scenario.INSERT_DEPTH)
    _run(drv, qs, qds)
    assert drv.insertion_depth() < 1e-3  # stays at the rim, far from the 20 mm demonstrated
    assert drv.lateral_offset() > 3e-3
    # pushing on towards 20 mm below the top is what stops the robot
    assert drv.protective_stop


def test_protective_stop_freezes_the_arm() -> None:
    qs, qds = vertical_path((0.0, 0.02), 0.01, -0.01, speed=0.02)  # 10 mm into the flat top
    drivers = [SimDriver(), SimDriver()]
    for drv in drivers:
        drv.reset(qs[0])
        k_stop = None
        for k, (q, qd) in enumerate(zip(qs, qds, strict=True)):
            drv.servo(q, qd)
            if drv.protective_stop:
                k_stop = k
                break
        assert k_stop is not None and k_stop < len(qs) - 1
        assert drv.protective_stop_time is not None and 0 < drv.protective_stop_time <= drv.time
        # when it stopped, the tool was pushing on the top with more than the limit (window mean ≥ 150 N)
        assert drv.protective_stop_force is not None and drv.protective_stop_force > 150.0
    frozen = drivers[0].joint_positions()
    for _ in range(30):
        drivers[0].servo(qs[-1] + 0.05, np.full(6, 0.3))  # ignored: the robot is in protective stop
        drivers[1].servo(frozen, np.zeros(6))  # its twin is told to hold
    # the commands changed nothing: both arms only relax against the contact they were stopped in
    assert np.array_equal(drivers[0].joint_positions(), drivers[1].joint_positions())
    assert np.abs(drivers[0].joint_positions() - frozen).max() < 1e-3
    assert drv.insertion_depth() < 1e-3  # did not go through the block
    drv.reset(qs[0])
    assert not drv.protective_stop and drv.time == 0.0


def test_tracking_with_velocity_feed_forward() -> None:
    """A 150 mm move: the true tip follows the commanded path within 0.2 mm (with feed-forward), and
    the measured joints agree with Pinocchio's FK of them (state consistency after every servo)."""
    start = scenario.TAUGHT_HOLE_TOP + [0, 0, 0.1]
    goal = start + [0.15, 0.0, -0.05]
    n = 150
    q = S.Q_REF
    qs, ps = [], []
    for k in range(n + 1):
        s = k / n
        s = 3 * s**2 - 2 * s**3
        p = start + (goal - start) * s
        q = S.solve_tip_ik(nominal_scene(), p, q_seed=q)
        qs.append(q)
        ps.append(p)
    qs = np.array(qs)
    qds = np.gradient(qs, 0.01, axis=0)
    lag = {}
    for ff in (1.0, 0.0):
        drv = SimDriver(hole=np.array([0.3, -0.3, 0.05]))  # block out of the way
        drv.reset(qs[0], np.array([0.3, -0.3, 0.05]))
        errs = []
        for q, qd, p in zip(qs, qds, ps, strict=True):
            drv.servo(q, qd * ff)
            errs.append(np.linalg.norm(drv.peg_tip_true() - p))
            tool0 = pin_tool0_in_base(pin_model(), drv.joint_positions())
            assert np.abs(drv.peg_tip_true() - tool0.act(np.array(scenario.TCP_DEFAULT))).max() < 1e-9
        lag[ff] = max(errs)
        assert not drv.protective_stop
    assert lag[1.0] < 2e-4
    assert lag[0.0] > 5 * lag[1.0]  # the feed-forward is what removes the lag


def test_recording_rates_and_consistency() -> None:
    drv = SimDriver()
    hold = drv.joint_positions()
    drv.start_recording()
    after = {}
    for k in range(100):  # 1 s
        drv.servo(hold + 0.002 * np.sin(0.1 * k), np.zeros(6))
        after[round(drv.time, 6)] = (drv.joint_positions(), drv.wrench_sensor())
    rec = drv.stop_recording().arrays()
    assert rec["q"].shape == (125, 6) and rec["qd"].shape == (125, 6) and rec["wrench"].shape == (100, 6)
    assert np.allclose(rec["t_joint"], np.arange(125) * 0.008, atol=1e-12)
    # an FT300 message exists at the end of its 10 ms period: the first one 10 ms after the start
    assert np.allclose(rec["t_wrench"], (np.arange(100) + 1) * 0.010, atol=1e-12)
    # samples on common ticks (every 40 ms) are what the driver reported at the end of that servo call
    for t, q in zip(rec["t_joint"], rec["q"], strict=True):
        if round(t, 6) in after:
            assert np.array_equal(q, after[round(t, 6)][0])
    # every wrench sample is the message the driver reported at the end of that period
    for t, w in zip(rec["t_wrench"], rec["wrench"], strict=True):
        assert np.array_equal(w, after[round(t, 6)][1])
    with pytest.raises(RuntimeError):
        drv.stop_recording()


def test_stop_close_and_bad_commands() -> None:
    drv = SimDriver()
    assert drv.dt == 0.01 and drv.n_sub == 10
    with pytest.raises(ValueError):
        drv.servo(np.full(6, np.nan), np.zeros(6))
    drv.servo(S.Q_REF + 0.01, np.zeros(6))
    drv.stop()
    drv.stop()
    held = drv.joint_positions()
    assert abs(drv.time - 0.01) < 1e-12
    drv.close()
    drv.close()
    with pytest.raises(RuntimeError):
        drv.servo(held, np.zeros(6))


def test_reset_keeps_the_hole_and_start_unless_told() -> None:
    hole = np.array([0.09, -0.45, 0.05])
    q0 = S.Q_REF + 0.05
    drv = SimDriver(hole=hole, q0=q0)
    assert np.array_equal(drv.hole_rim_true(), hole) and np.array_equal(drv.joint_positions(), q0)
    drv.servo(q0 + 0.01, np.zeros(6))
    drv.reset()
    assert np.array_equal(drv.hole_rim_true(), hole) and np.array_equal(drv.joint_positions(), q0)
    other = np.array([0.0, -0.55, 0.05])
    drv.reset(S.Q_REF, other)
    assert np.array_equal(drv.hole_rim_true(), other) and np.array_equal(drv.joint_positions(), S.Q_REF)
    # the sim truths are measured against the true hole
    tip = drv.peg_tip_true()
    assert np.allclose(drv.peg_tip_world(), [-tip[0], -tip[1], tip[2]], atol=1e-11)
    assert abs(drv.insertion_depth() - (other[2] - tip[2])) < 1e-15
    assert abs(drv.lateral_offset() - np.linalg.norm(tip[:2] - other[:2])) < 1e-15
