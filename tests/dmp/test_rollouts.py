"""Rollouts (dmp/rollouts.py, dmp/integrate.py) against analytic solutions, an ODE solver and invariants: the closed form, exact steps, coupling hooks, spatial and temporal scaling."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.dmp_demos import (
    closed_form,
    peg_demo,
    realistic_model,
    unforced_model,
)
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from dmpctl.dmp import (
    Formulation,
    fit,
    rollout,
)
from dmpctl.dmp.integrate import advance, propagate, step_matrices


@pytest.fixture(scope="module")
def model():
    return realistic_model()


@settings(max_examples=25, derandomize=True, deadline=None)
@given(
    st.floats(0.5, 15.0),
    st.floats(5.0, 60.0),
    st.sampled_from([0.002, 0.008, 0.01, 0.05]),
    st.lists(st.floats(-3, 3), min_size=3, max_size=3),
    st.lists(st.floats(-3, 3), min_size=3, max_size=3),
)
def test_unforced_rollout_is_the_closed_form(tau, alpha_z, dt, y0, g):
    """f = 0: y(t) = g - (g - y0)(1 + w t) e^(-w t), w = sqrt(alpha_z beta_z)/tau, to <= 1e-12."""
    fm = Formulation(alpha_z=alpha_z, n_basis=10)
    m = unforced_model(tau=tau, dt=dt, fm=fm)
    y0, g = np.array(y0), np.array(g)
    r = rollout(m, y0, g, n_steps=int(round(3 * tau / dt)))
    y, yd = closed_form(r.t, y0, g, tau, fm)
    assert np.max(np.abs(r.y - y)) <= 1e-12
    assert np.max(np.abs(r.yd - yd)) <= 1e-12 * max(1.0, np.max(np.abs(yd)) * tau)


def test_step_matrices_against_an_ode_solver():
    """One exact first-order-hold step against a tight RK45 solution of eq. 2.1 with a ramp input."""
    tau, az, bz, h = 1.7, 25.0, 6.25, 0.05
    m = step_matrices(h, tau, az, bz)
    e0, z0, u0, u1 = 0.4, -0.3, 2.0, -5.0

    def rhs(t, s):
        u = u0 + (u1 - u0) * t / h
        return [s[1] / tau, (-az * bz * s[0] - az * s[1] + u) / tau]

    sol = solve_ivp(rhs, (0, h), [e0, z0], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(advance(np.array([e0, z0]), u0, u1, m), sol.y[:, -1], rtol=1e-9, atol=1e-12)


def test_constant_input_holds_its_equilibrium_exactly():
    """u constant: e* = u/(alpha_z beta_z), z* = 0 is a fixed point of every step."""
    m = step_matrices(0.01, 2.0, 25.0, 6.25)
    u = 3.7
    s = propagate(np.array([u / 156.25, 0.0]), np.full(101, u), m)
    np.testing.assert_allclose(s[-1], [u / 156.25, 0.0], atol=1e-15)


def test_constant_coupling_shifts_the_equilibrium_and_slowdown_stretches_the_phase():
    """An additive coupling c on tau dz moves the rest point to g + c/(alpha_z beta_z); a constant slowdown k
    makes the phase x = exp(-alpha_x t/(tau (1 + k)))."""
    m = unforced_model(tau=1.0, dt=0.01)
    c = np.array([1.0, -2.0, 0.5])
    r = rollout(m, m.g, m.g, n_steps=1000, coupling=lambda t, y, yd: c, phase_slowdown=lambda t, y, yd: 1.0)
    np.testing.assert_allclose(r.y[-1], m.g + c / (25.0 * 6.25), atol=1e-12)
    np.testing.assert_allclose(r.x, np.exp(-4.6 * r.t / 2.0), rtol=1e-12)


SCALING_MODEL = fit(*peg_demo(2, duration=4.0), Formulation(n_basis=30))


def test_scaling_model_is_fully_scaled():
    assert SCALING_MODEL.dof_scaling == ["g-y0"] * 6


@settings(max_examples=20, derandomize=True, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=12, max_size=12))
def test_spatial_scaling_is_exact_for_g_minus_y0(model_offsets):
    """y' - y0' = (y - y0)(g' - y0')/(g - y0) per DOF, exactly (to rounding)."""
    m = SCALING_MODEL
    off = np.array(model_offsets)
    y0n, gn = m.y0 + off[:6], m.g + off[6:] + 0.05
    a = rollout(m, settle=False)
    b = rollout(m, y0n, gn, settle=False)
    pred = y0n + (a.y - m.y0) * (gn - y0n) / (m.g - m.y0)
    assert np.max(np.abs(b.y - pred)) <= 1e-11 * (1 + np.max(np.abs(b.y)))


def test_temporal_scaling_gives_the_same_path(model):
    """tau' = 2 tau with dt' = 2 dt is the same discrete system: identical path. With the same dt, the path at
    t' = 2t matches up to the forcing term's interpolation within a step (measured 5.5e-6 of the range)."""
    a = rollout(model, settle=False)
    b = rollout(model, tau=2 * model.tau, dt=2 * model.dt, settle=False)
    np.testing.assert_allclose(b.y, a.y, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.yd, a.yd / 2, rtol=0, atol=1e-12)
    c = rollout(model, tau=2 * model.tau, settle=False)
    assert len(c.t) == 2 * len(a.t) - 1
    assert np.max(np.abs(c.y[::2] - a.y) / np.ptp(a.y, axis=0)) <= 2e-5
    np.testing.assert_allclose(c.yd[::2], a.yd / 2, atol=2e-5 * np.max(np.abs(a.yd)))
