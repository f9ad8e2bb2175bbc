"""Exact integration of the DMP transformation system (Ijspeert et al. 2013, eq. 2.1).

Given its input the system is linear, so a step with the input held first-order (linearly interpolated) is
solved exactly by the matrix exponential of the system augmented by the ramp; the only approximation left in
a rollout is that interpolation of the forcing term. Why it is computed in closed form by power series, and
how exact it is: docs/design/mathematics.md, "Exact integration".
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from dmpctl.dmp.errors import DMPError


class StepMatrices(NamedTuple):
    """Exact one-step map ``s1 = A s0 + b0 u0 + b1 u1`` of the error state ``s = (e, z)`` over one step."""

    a: np.ndarray  # (2, 2)
    b0: np.ndarray  # (2,) weight of the input at the start of the step
    b1: np.ndarray  # (2,) weight of the input at the end of the step


@lru_cache(maxsize=256)
def step_matrices(dt: float, tau: float, alpha_z: float, beta_z: float) -> StepMatrices:
    """Discretise eq. 2.1 exactly for one step ``dt`` with a first-order-hold input (cached: a 100 Hz loop
    asks for the same step every tick), in closed form (module docstring).

    ``A = exp(M dt)``; ``b0``, ``b1`` weigh the input at the start and the end of the step: the response to
    a constant input is ``dt phi1(M dt) B``, to a unit-slope ramp ``dt^2 phi2(M dt) B``.
    """
    if not (dt > 0.0 and tau > 0.0):
        raise DMPError(f"dt and tau must be > 0 (got dt={dt}, tau={tau})")
    h = dt / tau
    a = -0.5 * alpha_z * h
    d = 0.25 * alpha_z * (alpha_z - 4.0 * beta_z) * h * h  # exactly 0 when critically damped
    k = np.array([[-a, h], [-alpha_z * beta_z * h, a]])  # X - a I, K @ K = d I
    p_e, q_e = _exp_pq(a, d)
    (p0, q0), (p2, q2) = _phi_pq(a, d)
    mat = p_e * np.eye(2) + q_e * k
    # B = (0, 1/tau), so dt f(X) B = h (second column of p I + q K) = h (q K01, p + q K11)
    b0 = h * np.array([q0 * k[0, 1], p0 + q0 * k[1, 1]])
    b1 = h * np.array([q2 * k[0, 1], p2 + q2 * k[1, 1]])
    for arr in (mat, b0, b1):
        arr.setflags(write=False)  # cached and shared between callers
    return StepMatrices(mat, b0, b1)


def _mul(x: tuple[float, float], y: tuple[float, float], d: float) -> tuple[float, float]:
    """``(p I + q K)(r I + s K)`` with ``K^2 = d I``."""
    return x[0] * y[0] + d * x[1] * y[1], x[0] * y[1] + x[1] * y[0]


def _exp_pq(a: float, d: float) -> tuple[float, float]:
    """``exp(a I + K) = p I + q K``: ``e^a (cosh c, sinh(c)/c)``, ``c = sqrt(d)`` (cos, sin for d < 0)."""
    if d < 0.0:
        c = math.sqrt(-d)
        ea = math.exp(a)
        return ea * math.cos(c), ea * math.sin(c) / c
    c = math.sqrt(d)
    if c < 1.0:  # sinh(c)/c without cancellation (1 when critically damped)
        ea = math.exp(a)
        return ea * math.cosh(c), ea * (math.sinh(c) / c if c > 0.0 else 1.0)
    e1, e2 = math.exp(a + c), math.exp(a - c)  # e^a cosh c would overflow for large steps
    return 0.5 * (e1 + e2), 0.5 * (e1 - e2) / c


#: Terms of the series once the eigenvalues are at most 1/2 in modulus (the next term < 1e-21).
_SERIES_TERMS = 18


def _phi_pq(a: float, d: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """``(phi1 - phi2)(a I + K)`` and ``phi2(a I + K)`` as ``(p, q)`` pairs (the input weights of b0 and b1).

    Summed as power series of ``Y = X / 2^s``, then doubled s times. ``psi = phi1 - phi2`` is carried itself,
    not as a difference (phi1 and phi2 are close for large steps): with ``E = e^Y``,
    ``psi(2Y) = ((2E + I) psi(Y) + E phi2(Y))/4`` and ``phi2(2Y) = ((E + 2I) phi2(Y) + psi(Y))/4``, sums of
    positive terms for real eigenvalues.
    """
    radius = abs(a) + math.sqrt(abs(d))  # bounds the eigenvalues' modulus
    s = max(0, math.ceil(math.log2(radius / 0.5))) if radius > 0.5 else 0
    a_s, d_s = a / 2.0**s, d / 4.0**s
    # Y^n = E_n I + O_n K' (K' = K / 2^s, K'^2 = d_s I), by the recurrence Y^(n+1) = Y Y^n;
    # psi(Y) = sum_n Y^n (n+1)/(n+2)!, phi2(Y) = sum_n Y^n/(n+2)!
    e_n, o_n = 1.0, 0.0
    p0 = q0 = p2 = q2 = 0.0
    inv = 0.5  # 1/(n+2)!
    for n in range(_SERIES_TERMS):
        p0, q0 = p0 + (n + 1) * inv * e_n, q0 + (n + 1) * inv * o_n
        p2, q2 = p2 + inv * e_n, q2 + inv * o_n
        e_n, o_n = a_s * e_n + d_s * o_n, e_n + a_s * o_n
        inv /= n + 3
    psi, phi2 = (p0, q0 * 2.0**-s), (p2, q2 * 2.0**-s)  # in terms of K = 2^s K'
    for j in range(s, 0, -1):  # from Y = X/2^j to 2Y
        p_e, q_e = _exp_pq(a / 2.0**j, d / 4.0**j)
        q_e *= 2.0**-j  # in terms of K
        m_psi = _mul((2.0 * p_e + 1.0, 2.0 * q_e), psi, d)
        m_e = _mul((p_e, q_e), phi2, d)
        m_phi = _mul((p_e + 2.0, q_e), phi2, d)
        psi, phi2 = (
            (0.25 * (m_psi[0] + m_e[0]), 0.25 * (m_psi[1] + m_e[1])),
            (0.25 * (m_phi[0] + psi[0]), 0.25 * (m_phi[1] + psi[1])),
        )
    return psi, phi2


def step_input(u0: np.ndarray, u1: np.ndarray, m: StepMatrices) -> np.ndarray:
    """The input part ``b0 u0 + b1 u1`` of one step, shape (2, *u0.shape)."""
    u0 = np.asarray(u0, dtype=float)
    u1 = np.asarray(u1, dtype=float)
    ex = (slice(None),) + (None,) * u0.ndim
    return m.b0[ex] * u0[None] + m.b1[ex] * u1[None]


def advance(s: np.ndarray, u0: np.ndarray, u1: np.ndarray, m: StepMatrices) -> np.ndarray:
    """One exact step of the error state ``s = (e, z)`` of shape (2, ...) under the inputs ``u0 -> u1``.

    The step :func:`propagate` takes in blocks: an online loop and a precomputed rollout agree to rounding
    (~1e-15; tests/dmp check 1e-12) where their inputs do."""
    return _matvec(m.a, s) + step_input(u0, u1, m)


#: Steps per block of :func:`propagate` (see there).
BLOCK = 32


def propagate(s0: np.ndarray, u: np.ndarray, m: StepMatrices) -> np.ndarray:
    """Integrate from the error state ``s0`` (2, ...) through input samples ``u`` of shape (n+1, ...).

    Returns the states, shape (n+1, 2, ...), row k at time k*dt. The recursion ``s[k+1] = A s[k] + v[k]``
    (``v`` the input part of each step) runs in blocks of :data:`BLOCK` steps: within a block every state is
    ``A^(i+1) s[b] + sum_{j<=i} A^(i-j) v[b+j]``, one product with precomputed powers of ``A``, so Python
    loops once per block instead of once per step (the same arithmetic up to rounding, ~1e-16 per term).
    """
    u = np.asarray(u, dtype=float)
    v = np.moveaxis(step_input(u[:-1], u[1:], m), 0, 1)  # (n, 2, ...)
    s0 = np.asarray(s0, dtype=float)
    n = len(v)
    out = np.empty((n + 1,) + s0.shape, dtype=float)
    out[0] = s0
    if n == 0:
        return out
    size = min(BLOCK, n)
    powers = _powers(m.a, size)  # A^0 .. A^size
    i, j = np.indices((size, size))
    toeplitz = np.where((j <= i)[..., None, None], powers[np.clip(i - j, 0, size)], 0.0)  # (B, B, 2, 2)
    flat_v = v.reshape(n, 2, -1)
    s = s0.reshape(2, -1)
    flat_out = out.reshape(n + 1, 2, -1)
    for b in range(0, n, size):
        k = min(size, n - b)
        block = np.einsum("ijab,jbc->iac", toeplitz[:k, :k], flat_v[b : b + k])
        block += np.einsum("iab,bc->iac", powers[1 : k + 1], s)
        flat_out[b + 1 : b + 1 + k] = block
        s = block[-1]
    return out


def _powers(a: np.ndarray, n: int) -> np.ndarray:
    """A^0, A^1, ..., A^n, shape (n+1, 2, 2)."""
    p = np.empty((n + 1, 2, 2))
    p[0] = np.eye(2)
    for k in range(n):
        p[k + 1] = a @ p[k]
    return p


def _matvec(a: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``A s`` over the leading axis of ``s`` (2, ...), for any trailing shape."""
    if s.ndim == 1:
        return a @ s
    return (a @ s.reshape(2, -1)).reshape(s.shape)
