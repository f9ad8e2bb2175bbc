"""Demonstrations and helpers shared by the discrete-DMP tests (a peg-in-hole-like movement, a force bump, the
unforced closed form)."""

from __future__ import annotations

import functools

import numpy as np

from dmpctl.dmp import (
    DMPModel,
    Formulation,
    fit,
)
from dmpctl.dmp.settle import tolerances

RATE = 100.0


def min_jerk(s):
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


def peg_demo(seed: int = 0, duration: float = 8.0, cut: float = 1.0, tremor: bool = False):
    """A peg-in-hole-like demonstration at 100 Hz: skewed bell-shaped transport along a curved path, a pause
    above the hole, a slow insertion ending at rest (``cut`` > 1 ends it while still moving), six joint-like
    DOFs (a smooth nonlinear map of the tool pose, standing in for IK). Returns t, Y (T, 6)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration + 1e-9, 1.0 / RATE)
    s = t / duration
    goal = np.array([0.0, -0.45, 0.03])
    start = goal + np.array([0.2 * np.cos(rng.uniform(0, 6.3)), 0.2 * np.sin(rng.uniform(0, 6.3)), 0.17])
    pre = goal + np.array([0.0, 0.0, 0.04])
    ctrl = 0.5 * (start + pre) + 0.25 * np.cross([0, 0, 1.0], pre - start) + np.array([0, 0, 0.05])
    u = min_jerk(np.clip(s / 0.58, 0, 1) ** rng.uniform(0.75, 1.3))[:, None]
    transport = (1 - u) ** 2 * start + 2 * (1 - u) * u * ctrl + u**2 * pre
    s2 = rng.uniform(0.62, 0.66)
    insert = pre + min_jerk((s - s2) / (cut - s2))[:, None] * (goal - pre)
    p = np.where((s < s2)[:, None], transport, insert)
    ang = np.outer(1 - min_jerk(s / 0.58), rng.uniform(-0.1, 0.1, 3))
    m = rng.normal(0, 3.0, (6, 6))
    if tremor:  # 8-11 Hz, 0.05 mm per axis, in free motion; its own generator keeps the movement the same
        tr = np.random.default_rng(seed + 1000)
        wave = sum(
            np.sin(2 * np.pi * tr.uniform(8, 11) * t[:, None] + tr.uniform(0, 6.3, 3)) for _ in range(3)
        )
        p = p + 5e-5 * wave * (s < s2)[:, None]
    feat = np.column_stack([p, ang])
    q = np.array([-1.57, -1.9, 1.9, -1.57, -1.57, 0.0]) + feat @ m.T + 0.5 * np.sin(feat @ m.T)
    return t, q


def criterion(model, y0, g):
    """The |y - g| and |yd| tolerances of a movement of this model from y0 to g."""
    fm = model.formulation
    return tolerances(model.settle_tol, fm.settle_rel, y0, g, fm.omega_n, model.tau)


def relative_rmse(a, b, ref):
    return np.sqrt(np.mean((a - b) ** 2, axis=0)) / np.ptp(ref, axis=0)


def unforced_model(d: int = 3, tau: float = 2.0, dt: float = 0.01, fm: Formulation | None = None) -> DMPModel:
    fm = fm or Formulation(n_basis=10)
    from dmpctl.dmp.basis import centres, widths

    c = centres(fm.n_basis, fm.alpha_x)
    return DMPModel(
        formulation=fm,
        tau=tau,
        dt=dt,
        y0=np.zeros(d),
        g=np.ones(d),
        weights=np.zeros((d, fm.n_basis)),
        centres=c,
        widths=widths(c),
        dof_names=[f"d{i}" for i in range(d)],
        dof_scaling=["g-y0"] * d,
        amplitude=np.ones(d),
    )


def closed_form(t, y0, g, tau, fm):
    w = np.sqrt(fm.alpha_z * fm.beta_z) / tau
    y = g - (g - y0) * ((1 + w * t) * np.exp(-w * t))[:, None]
    yd = (g - y0) * (w * w * t * np.exp(-w * t))[:, None]
    return y, yd


def bump_demo():
    """DOF 0 moves; DOF 1 is a force that starts and ends at 0 N with a bump; DOF 2 never moves."""
    t = np.arange(0.0, 5.0 + 1e-9, 0.01)
    s = t / 5.0
    moving = 0.3 * min_jerk(s)
    bump = 8.0 * (4 * s * (1 - s)) ** 3 * (1 + 0.5 * s)  # exactly 0 N at both ends
    return t, np.column_stack([moving, bump, np.full_like(s, 1.234)])


@functools.cache
def realistic_demo():
    """One realistic demonstration (cached: several test modules share it)."""
    return peg_demo(0)


@functools.cache
def realistic_model():
    """Its default fit."""
    return fit(*realistic_demo())
