"""Fitting (dmp/fitting.py): reproduction of realistic demonstrations by the three methods, tremor, cut ends, non-uniform sampling, derivatives, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.dmp_demos import peg_demo, realistic_demo, realistic_model, relative_rmse

from dmpctl.dmp import (
    Formulation,
    derivatives,
    fit,
    rollout,
)


@pytest.fixture(scope="module")
def demo():
    return realistic_demo()


@pytest.fixture(scope="module")
def model():
    return realistic_model()


def test_reproduces_a_realistic_demonstration(demo, model):
    """Default fit at its own start, goal, duration: worst DOF <= 2e-4 of its range (measured 1.4e-5)."""
    t, y = demo
    r = rollout(model, settle=False)
    assert r.y.shape == y.shape
    np.testing.assert_array_equal(r.t, t)
    assert np.max(relative_rmse(r.y, y, y)) <= 2e-4
    assert np.max(np.abs(r.y[0] - y[0])) == 0.0  # starts exactly at y0


def test_fit_keeps_start_goal_and_duration_exactly(demo, model):
    t, y = demo
    np.testing.assert_array_equal(model.y0, y[0])
    np.testing.assert_array_equal(model.g, y[-1])
    assert model.tau == t[-1] and model.dt == pytest.approx(0.01, rel=1e-12)
    assert model.dof_scaling == ["g-y0"] * 6


def test_trajectory_fit_copes_with_tremor_and_a_cut_end():
    """Tremor: error against the clean movement stays at the tremor's size; cut while still moving: the
    rollout still settles quickly (measured 0.02-0.08 tau over three seeds; the ridge route, whose fit does not
    ask the movement to rest, needs 1.6-1.8 tau)."""
    t, clean = peg_demo(3, cut=1.02)
    _, noisy = peg_demo(3, cut=1.02, tremor=True)
    m = fit(t, noisy)
    r = rollout(m)
    n = len(t)
    assert np.max(relative_rmse(r.y[:n], clean, clean)) <= 5e-4  # measured 4.5e-5
    assert r.settled_at - r.t_end <= 0.3 * m.tau
    ridge = rollout(fit(t, clean, Formulation(fit_method="ridge")))
    assert ridge.settled_at - ridge.t_end > 1.5 * m.tau


@pytest.mark.parametrize("method,bound", [("ridge", 1e-4), ("lwr", 1e-2), ("trajectory", 1e-4)])
def test_ridge_and_lwr_both_reproduce_a_smooth_demo(method, bound):
    """A smooth movement ending at rest; bounds from measurement (ridge 3.8e-5, lwr 1.1e-3, trajectory
    8.8e-6)."""
    t, y = peg_demo(1)
    m = fit(t, y, Formulation(fit_method=method))
    assert np.max(relative_rmse(rollout(m, settle=False).y, y, y)) <= bound


def test_nonuniform_sampling_is_resampled(demo):
    t, y = demo
    rng = np.random.default_rng(5)
    tj = t + np.concatenate([[0.0], rng.uniform(-0.002, 0.002, len(t) - 2), [0.0]])
    m = fit(tj, y)
    assert m.dt == pytest.approx(0.01, rel=1e-12)
    r = rollout(m, settle=False)
    assert np.max(relative_rmse(np.array([np.interp(tj, r.t, r.y[:, d]) for d in range(6)]).T, y, y)) <= 1e-3


def test_bad_demonstrations_are_refused():
    t = np.arange(10) * 0.01
    with pytest.raises(ValueError, match="increase"):
        fit(t[::-1], np.zeros((10, 2)))
    with pytest.raises(ValueError, match="non-finite"):
        fit(t, np.full((10, 2), np.nan))
    with pytest.raises(ValueError, match="shapes"):
        fit(t, np.zeros((9, 2)))


def test_derivatives_are_exact_for_a_quadratic_inside():
    t = np.linspace(0, 1, 101)
    yd, ydd = derivatives(t, (3 * t**2 - t)[:, None])
    np.testing.assert_allclose(yd[2:-2, 0], 6 * t[2:-2] - 1, atol=1e-12)
    np.testing.assert_allclose(ydd[3:-3, 0], 6.0, atol=1e-9)
