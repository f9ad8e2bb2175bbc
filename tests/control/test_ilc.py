"""ILC: its Q filter against the Butterworth response, its error profile, and learning on the fake robot.

On the fake of test_loop (no MuJoCo, no friction), a hole 3 mm from where the plan goes: the first attempt
has to search; the learned coupling term converges on the hole's offset; later attempts need no search, with
less force and in less time; the learned trajectory inserts with position control alone.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers.loop import CLEARANCE, RIM, PointMassTool, descent, run_positional

from dmpctl import scenario
from dmpctl.control.loop import PHASE_SEARCH, PHASE_TARE, ExecutionLog, Safety, execute
from dmpctl.control.plan import ForceProfile, Plan
from dmpctl.control.strategies.ilc import (
    Ilc,
    IlcSettings,
    anticipate,
    correction_profile,
    learnable,
    q_filter,
)
from dmpctl.control.strategies.search import SearchSettings
from dmpctl.robot.model import RobotModel

DT = 0.01


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.load()


def test_q_filter_is_zero_phase_with_the_butterworth_magnitude_squared():
    t = DT * np.arange(4000)
    for f in (0.2, 1.0, 3.0):
        x = np.sin(2 * np.pi * f * t)[:, None]
        y = q_filter(x, DT, 1.0, 2)[:, 0]
        mid = slice(1000, 3000)  # away from the ends
        # forwards and backwards: |H|^2 of the 2nd-order Butterworth, 1 / (1 + (f/fc)^4), and no delay
        gain = 1.0 / (1.0 + (f / 1.0) ** 4)
        ref = gain * x[mid, 0]
        assert np.max(np.abs(y[mid] - ref)) < 0.02
        lags = np.arange(-20, 21)
        xc = [np.dot(np.roll(y, k)[mid], x[mid, 0]) for k in lags]
        assert lags[int(np.argmax(xc))] == 0


def _log(s, offset, phase):
    n = len(s)
    z = np.zeros((n, 6))
    return ExecutionLog("ilc", DT * np.arange(n), np.asarray(s, float), np.ones(n), np.asarray(phase), z, z,
                        np.zeros((n, 6)), np.zeros(n), np.zeros((n, 2)), np.asarray(offset, float), np.zeros(n),
                        "completed", "", "", False)  # fmt: skip


def test_correction_profile_takes_the_last_tick_where_the_time_index_stood_still():
    t = np.array([0.0, 0.1, 0.2, 0.3])
    s = [0.0, 0.0, 0.1, 0.2, 0.2, 0.2, 0.3]
    off = [[9, 9, 9], [0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [4, 1, 0], [5, 1, 0]]
    phase = [PHASE_TARE, 2, 2, PHASE_SEARCH, PHASE_SEARCH, PHASE_SEARCH, 4]
    c = np.full((4, 3), 0.5)
    dx, _ = correction_profile(_log(s, off, phase), t, c)
    np.testing.assert_allclose(
        dx, [[-0.5, -0.5, -0.5], [0.5, -0.5, -0.5], [3.5, 0.5, -0.5], [4.5, 0.5, -0.5]]
    )


def test_ilc_learns_the_hole_offset_and_stops_searching(robot):
    traj = descent(robot, RIM[:2], RIM[2] + 0.03, RIM[2] - 0.02, 2.0)
    off = np.array([0.0021, -0.0021, 0.0])  # 3 mm: the first attempt lands on the top
    plan = Plan(0, traj, ForceProfile.zero())
    ilc = Ilc(IlcSettings(search=SearchSettings(depth_m=scenario.INSERT_DEPTH)))  # the plan ends 20 mm deep
    logs = []
    for _ in range(5):
        drv = PointMassTool(robot, traj.q[0], RIM + off)
        log = execute(drv, plan, ilc, robot, Safety(freeze_samples=0))
        ok = (
            log.outcome == "completed"
            and drv.insertion_depth() > 0.018
            and drv.lateral_offset() <= CLEARANCE + 1e-5
        )
        ilc.learn(log, ok)
        logs.append((log, ok))
    assert all(ok for _, ok in logs)
    searched = [bool((log.phase == PHASE_SEARCH).any()) for log, _ in logs]
    assert searched[0] and not any(searched[3:])  # after learning the peg goes straight in (no contact dwell)
    err = [h["error_end_mm"] for h in ilc.history]
    assert err[-1] < 0.5 * err[0]  # convergence, measured on what the controller had to correct
    # the learned term at the goal points at the hole, within the clearance
    assert np.hypot(*(ilc.c[-1, :2] - off[:2])) < CLEARANCE
    duration = [len(log.t) for log, _ in logs]
    peak = [log.peak_force for log, _ in logs]
    assert duration[-1] < duration[0] and peak[-1] < peak[0]
    # the learned trajectory, replayed open loop, inserts
    learned = ilc.learned()
    drv = PointMassTool(robot, learned.q[0], RIM + off)
    log = run_positional(drv, learned, robot)
    assert log.outcome == "completed" and drv.insertion_depth() > 0.018


def test_learnable_keeps_z_only_inside_the_bore_and_only_upwards():
    """Before the entry a z correction is the surface press (not learned); inside the bore an upward one is
    the seat holding the peg above the plan (learned as it is), a downward one is the admittance tracking a
    press (not learned); x and y follow anticipate()."""
    t = DT * np.arange(500)
    dx = np.zeros((len(t), 3))
    dx[100:300, 2] = 0.0025  # pressing on the surface while searching (s 1-3)
    dx[300:400, 2] = -0.0004  # in the bore, pulled down by a learned press
    dx[400:, 2] = 0.0018  # on the seat, held 1.8 mm above the plan
    dx[300:, :2] = [0.001, 0.0]
    st = IlcSettings()
    e = learnable(t, dx, dx, 1.0, 3.0, st)
    assert np.all(e[:300, 2] == 0.0) and np.all(e[300:400, 2] == 0.0)
    np.testing.assert_array_equal(e[400:, 2], 0.0018)
    np.testing.assert_array_equal(e[:, :2], anticipate(t, dx, dx, 1.0, 3.0, st)[:, :2])
    lateral_only = learnable(t, dx, dx, 1.0, 3.0, IlcSettings(axial=False))
    assert np.all(lateral_only[:, 2] == 0.0)
    assert np.all(learnable(t, dx, dx, None, None, st)[:, 2] == 0.0)  # never entered: nothing in z
