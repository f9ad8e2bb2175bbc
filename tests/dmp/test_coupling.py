"""Coupling terms: phase stopping with a dead-band (Ijspeert et al. 2013) and obstacle avoidance (Hoffmann
et al. 2009)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import dmpctl.dmp as dmp
from dmpctl.dmp import coupling
from dmpctl.dmp.settle import tolerances

START = np.array([0.0, 0.0, 0.0])
GOAL = np.array([0.3, 0.1, 0.0])


def arc_demo(T: float = 2.0):
    """A 0.32 m minimum-jerk reach with a 2 cm upward arc, 100 Hz."""
    t = np.arange(int(round(T * 100)) + 1) / 100.0
    s = t / T
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    return t, START + mj[:, None] * (GOAL - START) + np.sin(np.pi * mj)[:, None] * np.array([0.0, 0.0, 0.02])


def end_tol(model, y0, g, coupled=False):
    """The |y - g| tolerance of a movement of this model from y0 to g (``coupled``: under a coupling term)."""
    fm = model.formulation
    return tolerances(model.settle_tol, fm.settle_rel, y0, g, fm.omega_n, model.tau, coupled=coupled)[0]


@pytest.fixture(scope="module")
def model() -> dmp.DMPModel:
    return dmp.fit(*arc_demo())


# --- phase stopping ---------------------------------------------------------------------------------------


def test_phase_slowdown_has_a_dead_band_and_grows_linearly_beyond_it():
    e = np.array([0.0, 0.5e-3, 1e-3, 1.5e-3, 11e-3])
    assert coupling.phase_slowdown(e, 2000.0, 1e-3).tolist() == pytest.approx([0.0, 0.0, 0.0, 1.0, 20.0])
    assert coupling.phase_slowdown(0.02, 100.0) == pytest.approx(2.0)
    with pytest.raises(ValueError):
        coupling.phase_slowdown(0.1, -1.0)


def test_error_inside_the_dead_band_changes_nothing(model):
    """A robot that lags by 0.5 mm under a 1 mm dead-band: same phase and path as the free rollout."""
    free = dmp.rollout(model)
    r = coupling.rollout_with_feedback(model, lambda t, y: y + 0.5e-3, alpha_px=1e4, deadband=1e-3)
    assert np.all(r.slowdown == 0.0)
    assert len(r.t) == len(free.t)
    assert np.abs(r.x - free.x).max() < 1e-14
    assert np.abs(r.y - free.y).max() < 1e-12


@pytest.mark.parametrize("alpha_py", [0.0, 10.0])
def test_held_robot_stops_the_phase_and_released_it_still_reaches_the_goal(model, alpha_py):
    t_hold, t_release = 0.6, 1.6
    held: dict[str, np.ndarray] = {}

    def robot(t: float, y: np.ndarray) -> np.ndarray:
        if t_hold <= t < t_release:  # someone holds the arm where it was
            return held.setdefault("at", y.copy())
        return y  # perfect tracking otherwise

    r = coupling.rollout_with_feedback(model, robot, alpha_px=1e4, deadband=1e-3, alpha_py=alpha_py)
    i0, i1 = np.searchsorted(r.t, [t_hold, t_release])
    free_drop = r.x[i0] * (1.0 - math.exp(-model.formulation.alpha_x * (t_release - t_hold) / model.tau))
    # The phase nearly stops: measured 3.3 % (alpha_py 0) and 3.8 % (alpha_py 10) of its free progress,
    # almost all of it in the first ticks of the hold, while the error grows through the dead-band.
    assert r.x[i0] - r.x[i1] < 0.06 * free_drop
    # After the release the phase resumes and the movement ends late by about the hold.
    assert r.t_end == pytest.approx(model.tau + (t_release - t_hold), abs=0.1)
    assert r.settled_at is not None
    assert np.all(np.abs(r.y[-1] - GOAL) <= end_tol(model, START, GOAL, coupled=alpha_py > 0))
    if alpha_py > 0:  # Ijspeert's eq. 2.16 keeps the plan near the held arm
        err = np.linalg.norm(r.y[i0:i1] - r.y_actual[i0:i1], axis=1).max()
        assert err < 0.05


def test_phase_stop_pulled_off_a_dof_that_never_moved_still_ends():
    """A line along x (y, z constant: tolerance 0), the robot held 2 mm off in y for a while: the pull to the
    robot (eq. 2.16) moves y, which then ends to the scale of the vector it is coupled into (x's tolerance)."""
    t = np.arange(201) / 100.0
    s = t / 2.0
    line = np.column_stack([10 * s**3 - 15 * s**4 + 6 * s**5, 0 * t, 0 * t])
    m = dmp.fit(t, line)
    assert m.settle_tol[1] == m.settle_tol[2] == 0.0

    def robot(t: float, y: np.ndarray) -> np.ndarray:
        return y + (np.array([0.0, 0.002, 0.0]) if 0.5 <= t < 1.0 else 0.0)

    r = coupling.rollout_with_feedback(m, robot, alpha_px=1e3, deadband=1e-3, alpha_py=10.0)
    assert np.abs(r.y[:, 1]).max() > 1e-4  # y was moved by the coupling
    fm = m.formulation
    tol = tolerances(m.settle_tol, fm.settle_rel, m.y0, m.g, fm.omega_n, m.tau, coupled=True)[0]
    np.testing.assert_array_equal(tol, np.full(3, m.settle_tol[0]))  # x's tolerance, 1e-4 of its 1 m range
    assert r.settled_at is not None and np.all(np.abs(r.y[-1] - m.g) <= tol)


def test_slowdown_hook_drives_the_rollout_with_a_force_rule(model):
    """The force-error rule through dmp.rollout: a 5 N error above a 2 N dead-band for 0.5 s."""

    def force_error(t, y, yd):
        return 5.0 if 0.5 <= t < 1.0 else 0.0

    hook = coupling.slowdown_hook(force_error, alpha_px=100.0, deadband=2.0)
    r = dmp.rollout(model, phase_slowdown=hook)
    i0, i1 = np.searchsorted(r.t, [0.5, 1.0])
    # Slow-down 300 held over 0.5 s: x drops by exactly exp(-alpha_x * 0.5 / (tau * 301)).
    expect = math.exp(-model.formulation.alpha_x * 0.5 / (model.tau * 301.0))
    assert r.x[i1] / r.x[i0] == pytest.approx(expect, rel=1e-9)


# --- obstacle avoidance ------------------------------------------------------------------------------------


def test_coupling_turns_the_velocity_away_from_the_obstacle():
    y, v = np.zeros(3), np.array([1.0, 0.1, 0.0])
    c = coupling.obstacle_coupling(y, v, [[1.0, 0.0, 0.0]], 1000.0, 20 / np.pi)
    assert abs(c @ v) < 1e-12  # perpendicular to the velocity
    assert c[1] > 0 and abs(c[2]) < 1e-15  # in the plane of obstacle and velocity, away from the obstacle
    theta = math.atan2(0.1, 1.0)
    assert np.linalg.norm(c) == pytest.approx(
        1000.0 * np.linalg.norm(v) * theta * math.exp(-20 / np.pi * theta)
    )
    # behind, at rest, or dead ahead: no coupling
    assert not np.any(coupling.obstacle_coupling(y, v, [[-1.0, 0.0, 0.0]], 1000.0, 1.0))
    assert not np.any(coupling.obstacle_coupling(y, np.zeros(3), [[1.0, 0.0, 0.0]], 1000.0, 1.0))
    assert not np.any(coupling.obstacle_coupling(y, v, [[1.0, 0.1, 0.0]], 1000.0, 1.0))


def test_obstacle_between_start_and_goal_is_avoided_from_random_starts(model):
    """γ = 1000, β = 20/π on a 0.32 m, 2 s reach: the obstacle sits on the straight line start→goal.

    Measured over 60 seeded starts: the free paths come as close as 0.06 mm, the coupled ones keep at least
    16 mm. Stated bound: 12 mm."""
    rng = np.random.default_rng(40)
    closest_free, closest = np.inf, np.inf
    for _ in range(12):
        y0 = START + rng.uniform(-0.05, 0.05, 3)
        o = 0.5 * (y0 + GOAL)
        free = dmp.rollout(model, y0=y0)
        r = coupling.rollout_with_obstacles(model, [o], 1000.0, 20 / np.pi, y0=y0)
        closest_free = min(closest_free, np.linalg.norm(free.y - o, axis=1).min())
        closest = min(closest, np.linalg.norm(r.y - o, axis=1).min())
        assert r.settled_at is not None
        assert np.all(np.abs(r.y[-1] - GOAL) <= end_tol(model, y0, GOAL, coupled=True))
    assert closest >= 0.012
    assert closest_free < 0.005  # without the coupling some of these paths would nearly hit it


def test_obstacle_behind_the_start_changes_nothing(model):
    rng = np.random.default_rng(41)
    for _ in range(3):
        y0 = START + rng.uniform(-0.05, 0.05, 3)
        behind = y0 - 0.05 * (GOAL - y0) / np.linalg.norm(GOAL - y0)
        free = dmp.rollout(model, y0=y0)
        r = coupling.rollout_with_obstacles(model, [behind], 1000.0, 20 / np.pi, y0=y0)
        # the same path; it may end a few samples sooner, the coupled DOFs ending to one scale (x's tolerance)
        assert len(free.t) - 5 <= len(r.t) <= len(free.t)
        assert np.abs(r.y - free.y[: len(r.t)]).max() <= 1e-9


def test_several_obstacles_and_bad_input(model):
    obstacles = [0.5 * (START + GOAL) + [0.0, 0.0, 0.01], 0.75 * GOAL]
    r = coupling.rollout_with_obstacles(model, obstacles, 1000.0, 20 / np.pi)
    assert all(np.linalg.norm(r.y - o, axis=1).min() > 0.005 for o in obstacles)
    assert np.all(np.abs(r.y[-1] - GOAL) <= end_tol(model, START, GOAL, coupled=True))
    t, Y = arc_demo()
    with pytest.raises(ValueError, match="3-DOF"):
        coupling.rollout_with_obstacles(dmp.fit(t, Y[:, :2]), [], 1.0, 1.0)
