"""The closed-form step of dmp/integrate.py against a 50-digit reference, scipy's expm, and the rollouts it
replaced.

The reference is the matrix exponential of the augmented 4x4 generator (Van Loan) summed as a Taylor series in
exact decimal arithmetic from the same float parameters: independent of both the closed form and scipy.
"""

from __future__ import annotations

import decimal
import itertools
import subprocess
import sys

import numpy as np
from helpers.dmp_demos import peg_demo
from scipy.linalg import expm

from dmpctl.dmp import Formulation, fit, rollout
from dmpctl.dmp.integrate import StepMatrices, step_matrices

#: (dt, tau, alpha_z, beta_z/alpha_z): 100 Hz and faster loops, short to long movements, the thesis' gains and
#: others; beta_z = alpha_z/4 is critically damped, below over-, above underdamped.
GRID = list(
    itertools.product(
        (0.001, 0.002, 0.008, 0.01, 0.02),
        (0.5, 1.0, 2.0, 9.03, 60.0),
        (5.0, 25.0, 48.0),
        (0.05, 0.2, 0.25, 0.3, 1.0),
    )
)
#: Steps the thesis never takes (alpha_z 100, 20 steps per tau, an oscillating system): still to rounding.
HARD = list(itertools.product((0.01, 0.05), (0.3, 1.0), (100.0,), (0.05, 0.25, 0.5, 2.0)))


def _generator(dt: float, tau: float, az: float, bz: float, num=float) -> list[list]:
    g = [[num(0)] * 4 for _ in range(4)]
    g[0][1] = num(1) / num(tau)
    g[1][0] = -num(az) * num(bz) / num(tau)
    g[1][1] = -num(az) / num(tau)
    g[1][2] = num(1) / num(tau)
    g[2][3] = num(1)
    return [[v * num(dt) for v in row] for row in g]


def _split(ex: list[list[decimal.Decimal]], dt: float) -> StepMatrices:
    """A, b0 = (constant-input column) - b1, b1 = (ramp column)/dt, rounded to float at the end."""
    b1 = [ex[i][3] / decimal.Decimal(dt) for i in range(2)]
    a = np.array([[float(ex[i][j]) for j in range(2)] for i in range(2)])
    return StepMatrices(
        a, np.array([float(ex[i][2] - b1[i]) for i in range(2)]), np.array([float(v) for v in b1])
    )


def reference(dt: float, tau: float, az: float, bz: float) -> StepMatrices:
    """exp of the augmented generator in 50-digit decimal arithmetic: Taylor series of X/2^s, squared s times."""
    D = decimal.Decimal
    with decimal.localcontext() as ctx:
        ctx.prec = 50
        x = _generator(dt, tau, az, bz, num=D)
        norm = max(sum(abs(v) for v in row) for row in x)
        s = max(0, int(norm).bit_length() + 1)
        x = [[v / D(2) ** s for v in row] for row in x]

        def matmul(p, q):
            return [[sum(p[i][k] * q[k][j] for k in range(4)) for j in range(4)] for i in range(4)]

        ex = [[D(int(i == j)) for j in range(4)] for i in range(4)]
        term = [row[:] for row in ex]
        for n in range(1, 60):
            term = [[v / D(n) for v in row] for row in matmul(term, x)]
            ex = [[ex[i][j] + term[i][j] for j in range(4)] for i in range(4)]
        for _ in range(s):
            ex = matmul(ex, ex)
        return _split(ex, dt)


def scipy_step(dt: float, tau: float, az: float, bz: float) -> StepMatrices:
    """What integrate.py computed before the closed form: scipy.linalg.expm of the augmented generator."""
    ex = expm(np.array(_generator(dt, tau, az, bz)))
    b1 = ex[:2, 3] / dt
    return StepMatrices(np.ascontiguousarray(ex[:2, :2]), ex[:2, 2] - b1, b1)


def relative_errors(m: StepMatrices, ref: StepMatrices) -> np.ndarray:
    """Largest error of A, b0 and b1, each relative to its own largest entry."""
    return np.array([np.abs(x - r).max() / np.abs(r).max() for x, r in zip(m, ref, strict=True)])


def test_closed_form_is_exact_to_rounding():
    """Critically damped, over- and underdamped: within 3e-15 of the 50-digit exponential (measured <= 2.3e-15;
    scipy's expm is up to 6e-14 off on this grid), and never further from it than scipy is (+1e-15)."""
    worse = []
    for dt, tau, az, ratio in GRID:
        ref = reference(dt, tau, az, az * ratio)
        ours = relative_errors(step_matrices(dt, tau, az, az * ratio), ref)
        theirs = relative_errors(scipy_step(dt, tau, az, az * ratio), ref)
        if ours.max() > 3e-15 or np.any(ours > theirs + 1e-15):
            worse.append(((dt, tau, az, ratio), ours, theirs))
    assert not worse, worse


def test_closed_form_on_large_stiff_steps():
    """|X| up to ~20 (the series is halved and doubled back): within 5e-14 of the reference, as scipy's expm."""
    for dt, tau, az, ratio in HARD:
        ref = reference(dt, tau, az, az * ratio)
        ours = relative_errors(step_matrices(dt, tau, az, az * ratio), ref)
        theirs = relative_errors(scipy_step(dt, tau, az, az * ratio), ref)
        assert ours.max() <= max(5e-14, 2 * theirs.max()), ((dt, tau, az, ratio), ours, theirs)


def test_closed_form_agrees_with_scipy_on_the_thesis_gains():
    """The thesis' alpha_z = 25, beta_z = 6.25 (critical) and a non-critical beta_z, at 100 Hz: ~1e-16 from expm."""
    for tau, bz in itertools.product((0.5, 2.0, 9.03, 30.0), (6.25, 3.0, 10.0)):
        err = relative_errors(step_matrices(0.01, tau, 25.0, bz), scipy_step(0.01, tau, 25.0, bz))
        assert err.max() <= 1e-15, (tau, bz, err)


def test_rollouts_are_the_scipy_rollouts_to_rounding(monkeypatch):
    """A fitted 6-DOF model rolled out at new goals with the closed form and with the old expm step matrices:
    the same trajectories within 1e-13 of each DOF's range (900 steps of rounding), at the thesis gains and at
    an underdamped one."""
    import dmpctl.dmp.rollouts as rollouts

    rng = np.random.default_rng(3)
    for fm in (Formulation(), Formulation(alpha_z=30.0, beta_z=15.0)):
        model = fit(*peg_demo(1), fm)
        goals = model.g + rng.normal(0, 0.05, (3, model.g.size))
        ours = [rollout(model, model.y0, g, settle=False) for g in goals]
        with monkeypatch.context() as mp:
            mp.setattr(rollouts, "step_matrices", scipy_step)
            theirs = [rollout(model, model.y0, g, settle=False) for g in goals]
        for a, b in zip(ours, theirs, strict=True):
            span = np.ptp(b.y, axis=0) + 1e-300
            assert np.max(np.abs(a.y - b.y) / span) <= 1e-13
            assert np.max(np.abs(a.yd - b.yd) / (np.ptp(b.yd, axis=0) + 1e-300)) <= 1e-13


def test_rolling_out_does_not_import_scipy_linalg():
    """The point of the closed form: a rollout needs numpy only (scipy.linalg costs 0.15-0.8 s to import)."""
    code = (
        "import sys; import numpy as np; from dmpctl.dmp import Formulation, rollout, fit\n"
        "t = np.linspace(0, 1, 101); y = np.column_stack([t**2 * (3 - 2 * t), np.sin(t)])\n"
        "m = fit(t, y, Formulation(n_basis=10)); rollout(m)\n"
        "print('scipy.linalg' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False", out.stderr
