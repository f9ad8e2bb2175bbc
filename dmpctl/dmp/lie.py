"""Geometry and learning helpers shared by the manifold DMPs (quaternion, SO(3), SPD).

Two parts: the log/exp maps of the rotation groups, and what every manifold DMP shares: it is the discrete
DMP of its logarithm at the goal (:class:`ManifoldFormulation`, :func:`fit_chart`), so it is learned and
integrated exactly like the positional DMP.

Conventions (Ude, Nemec, Petrič, Morimoto 2014, ICRA, "Orientation in Cartesian space dynamic movement
primitives", sec. III):

- quaternions are stored scalar first, ``q = (w, x, y, z)``, as arrays of shape ``(..., 4)``;
- ``log(q) = arccos(w) · v/‖v‖`` is *half* the rotation vector and ``exp(r) = (cos‖r‖, sin‖r‖ · r/‖r‖)``,
  so ``2 log(g ∗ q̄)`` is the rotation vector (axis · angle) of the rotation that takes q to g, expressed in
  the base (world) frame, and a world-frame angular velocity ω integrates as ``q ← exp(Δt ω / 2) ∗ q``;
- rotation vectors and angular velocities are world-frame (left multiplication).

The maps broadcast over leading dimensions so that batches of rollouts share one Python loop.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .basis import centres, widths
from .errors import DMPError
from .fitting import fit
from .formulation import DMPModel, Formulation

# --- quaternion algebra ------------------------------------------------------------------------------


def _hamilton_tensor() -> np.ndarray:
    """T with (p ∗ q)_i = Σ_jk T_ijk p_j q_k: one einsum call instead of 28 small array operations."""
    T = np.zeros((4, 4, 4))
    # (i, j, k, sign): w = pw qw - pv·qv ; v = pw qv + qw pv + pv × qv
    terms = [
        (0, 0, 0, 1), (0, 1, 1, -1), (0, 2, 2, -1), (0, 3, 3, -1),
        (1, 0, 1, 1), (1, 1, 0, 1), (1, 2, 3, 1), (1, 3, 2, -1),
        (2, 0, 2, 1), (2, 2, 0, 1), (2, 3, 1, 1), (2, 1, 3, -1),
        (3, 0, 3, 1), (3, 3, 0, 1), (3, 1, 2, 1), (3, 2, 1, -1),
    ]  # fmt: skip
    for i, j, k, sgn in terms:
        T[i, j, k] = sgn
    return T


_HAMILTON = _hamilton_tensor()
_LEVI_CIVITA = np.zeros((3, 3, 3))
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _LEVI_CIVITA[_i, _j, _k], _LEVI_CIVITA[_i, _k, _j] = 1.0, -1.0


def qmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p ∗ q`` (scalar first)."""
    return np.einsum("ijk,...j,...k->...i", _HAMILTON, p, q)


def qconj(q: np.ndarray) -> np.ndarray:
    """Conjugate ``q̄`` (the inverse of a unit quaternion)."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def qnormalize(q: np.ndarray) -> np.ndarray:
    """Scale to unit norm (rounding drift of repeated products is removed after every step)."""
    q = np.asarray(q, dtype=float)
    return q / np.sqrt(np.einsum("...i,...i->...", q, q))[..., None]


def qlog(q: np.ndarray) -> np.ndarray:
    """Quaternion logarithm ``log(q) = arccos(w) v/‖v‖`` (Ude et al. 2014), shape (..., 3).

    ``atan2(‖v‖, w)`` replaces ``arccos(w)``: same value for a unit quaternion, but accurate near the
    identity where ``arccos`` loses half the digits. ``log(-1)`` is singular (any axis); 0 is returned.
    """
    q = np.asarray(q, dtype=float)
    w = q[..., 0]
    v = q[..., 1:]
    n = np.sqrt(np.einsum("...i,...i->...", v, v))
    # atan2(n, w)/n is accurate down to the smallest n; below 1e-150 n² underflows and 1/w is exact.
    k = np.where(n > 1e-150, np.arctan2(n, w) / np.maximum(n, 1e-300), 1.0 / np.where(w == 0.0, 1.0, w))
    return v * k[..., None]


def qexp(r: np.ndarray) -> np.ndarray:
    """Quaternion exponential ``exp(r) = (cos‖r‖, sin‖r‖ r/‖r‖)`` (Ude et al. 2014), shape (..., 4)."""
    r = np.asarray(r, dtype=float)
    n = np.sqrt(np.einsum("...i,...i->...", r, r))
    out = np.empty(r.shape[:-1] + (4,))
    out[..., 0] = np.cos(n)
    # sin(n)/n keeps full relative precision for small n; at n = 0, r = 0 anyway.
    out[..., 1:] = r * (np.sin(n) / np.maximum(n, 1e-300))[..., None]
    return out


def rotvec_between(q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
    """``2 log(q_to ∗ q̄_from)``: world-frame rotation vector taking q_from to q_to (no hemisphere flip)."""
    return 2.0 * qlog(qmul(q_to, qconj(q_from)))


def qangle(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Angle [rad, 0..π] of the rotation between two orientations; sign-invariant (q ≡ -q)."""
    d = qmul(q, qconj(p))
    return 2.0 * np.arctan2(np.linalg.norm(d[..., 1:], axis=-1), np.abs(d[..., 0]))


def make_continuous(Q: np.ndarray) -> np.ndarray:
    """Flip signs along a recorded series so consecutive quaternions lie in the same hemisphere.

    Sensors and IK return either of q and -q for the same rotation; the DMP needs a continuous curve on
    S³. The first sample's sign is kept; each later one is flipped if its dot product with its
    predecessor (after flipping) is negative.
    """
    Q = np.array(Q, dtype=float, copy=True)
    if Q.ndim != 2 or Q.shape[1] != 4:
        raise DMPError("expected an (N, 4) array of quaternions")
    dots = np.einsum("ij,ij->i", Q[1:], Q[:-1])
    # A flip at sample i flips every later comparison too: the sign of sample i is the product of the
    # signs of all comparisons up to it.
    signs = np.concatenate(([1.0], np.cumprod(np.where(dots < 0.0, -1.0, 1.0))))
    return Q * signs[:, None]


def slerp(q0: np.ndarray, q1: np.ndarray, s: np.ndarray | float) -> np.ndarray:
    """Point at fraction s of the geodesic q0 → q1 on S³ (no hemisphere flip): ``exp(s log(q1 q̄0)) q0``."""
    s = np.asarray(s, dtype=float)
    r = qlog(qmul(q1, qconj(q0)))
    return qmul(qexp(s[..., None] * r), q0)


def markley_mean(Q: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Average rotation (Markley, Cheng, Crassidis, Oshman 2007, "Averaging quaternions", J. Guidance 30(4)).

    The eigenvector of ``M = Σ w_i q_i q_iᵀ`` with the largest eigenvalue: it minimises the weighted sum of
    squared chordal distances and does not depend on the sign of any q_i. The returned sign is the one in
    the hemisphere of the first quaternion.
    """
    Q = np.asarray(Q, dtype=float)
    w = np.ones(len(Q)) if weights is None else np.asarray(weights, dtype=float)
    M = np.einsum("i,ij,ik->jk", w, Q, Q)
    _, V = np.linalg.eigh(M)
    q = V[:, -1]
    return q if q @ Q[0] >= 0.0 else -q


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a × b`` over the last axis (np.cross costs ~10 µs of overhead per call in the step loops)."""
    return np.einsum("ijk,...j,...k->...i", _LEVI_CIVITA, a, b)


# --- SO(3) -----------------------------------------------------------------------------------------------


def hat(w: np.ndarray) -> np.ndarray:
    """Skew matrix ``[w]×`` with ``[w]× v = w × v``, shape (..., 3, 3): ``[w]×_ij = −ε_ijk w_k``."""
    return -np.einsum("ijk,...k->...ij", _LEVI_CIVITA, np.asarray(w, dtype=float))


def vee(A: np.ndarray) -> np.ndarray:
    """The vector of the skew part of A: ``vee([w]×) = w``, i.e. ``½ (A32 − A23, A13 − A31, A21 − A12)``."""
    return -0.5 * np.einsum("ijk,...jk->...i", _LEVI_CIVITA, np.asarray(A, dtype=float))


def so3_exp(w: np.ndarray) -> np.ndarray:
    """Rodrigues' formula ``exp([w]×) = cos θ I + sin θ/θ [w]× + (1 − cos θ)/θ² w wᵀ``, θ = ‖w‖."""
    w = np.asarray(w, dtype=float)
    th = np.sqrt(np.einsum("...i,...i->...", w, w))
    ts = np.maximum(th, 1e-300)
    c = np.cos(th)
    # sin θ/θ keeps full precision for small θ; (1 − cos θ)/θ² = 2 sin²(θ/2)/θ² without cancellation.
    a = np.sin(th) / ts
    b = np.where(th > 1e-150, 2.0 * (np.sin(0.5 * th) / ts) ** 2, 0.5)
    return (
        c[..., None, None] * np.eye(3)
        + a[..., None, None] * hat(w)
        + b[..., None, None] * (w[..., :, None] * w[..., None, :])
    )


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Rotation matrix → unit quaternion with w ≥ 0 (Shepperd 1978: pivot on the largest diagonal term)."""
    R = np.asarray(R, dtype=float)
    shape = R.shape[:-2]
    m = R.reshape(-1, 3, 3)
    r00, r01, r02 = m[:, 0, 0], m[:, 0, 1], m[:, 0, 2]
    r10, r11, r12 = m[:, 1, 0], m[:, 1, 1], m[:, 1, 2]
    r20, r21, r22 = m[:, 2, 0], m[:, 2, 1], m[:, 2, 2]
    # Four candidate formulas, each well conditioned when its pivot (4 w², 4 x², 4 y², 4 z²) is largest.
    piv = np.stack((1 + r00 + r11 + r22, 1 + r00 - r11 - r22, 1 - r00 + r11 - r22, 1 - r00 - r11 + r22), 1)
    k = np.argmax(piv, axis=1)
    s = 2.0 * np.sqrt(np.maximum(piv[np.arange(len(m)), k], 1e-300))
    cand = np.stack(
        (
            np.stack((0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s), 1),
            np.stack(((r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s), 1),
            np.stack(((r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s), 1),
            np.stack(((r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s), 1),
        ),
        axis=1,
    )
    q = cand[np.arange(len(m)), k]
    q = np.where(q[:, :1] < 0.0, -q, q)
    return qnormalize(q).reshape(*shape, 4)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Unit quaternion → rotation matrix, shape (..., 3, 3)."""
    q = qnormalize(q)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        (
            np.stack((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)), -1),
            np.stack((2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)), -1),
            np.stack((2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)), -1),
        ),
        axis=-2,
    )


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R (angle in [0, π]), robust at every angle.

    Goes through the quaternion (Shepperd's pivoting) rather than ``arccos((tr R − 1)/2)``, whose
    derivative is infinite at 0 and π and which loses the axis near π.
    """
    return 2.0 * qlog(matrix_to_quat(R))


def left_jacobian_inv(u: np.ndarray) -> np.ndarray:
    """Inverse left Jacobian of SO(3): ``u̇ = J_l(u)⁻¹ ω`` for ``R = exp([u]×) R0`` with ``Ṙ Rᵀ = [ω]×``.

    ``J_l⁻¹(u) = I − ½[u]× + (1/θ² − (1 + cos θ)/(2θ sin θ)) [u]×²`` (e.g. Barfoot 2017, "State estimation
    for robotics", ch. 7); this is the ``dexp⁻¹`` of the Runge–Kutta–Munthe-Kaas method.
    """
    u = np.asarray(u, dtype=float)
    c = _jl_inv_coeff(np.einsum("...i,...i->...", u, u))
    K = hat(u)
    return np.eye(3) - 0.5 * K + c[..., None, None] * (K @ K)


def _jl_inv_coeff(th2: np.ndarray) -> np.ndarray:
    """``1/θ² − (1 + cos θ)/(2θ sin θ)`` from θ²; the Taylor series (cot expansion) below θ = 0.5.

    Series ``1/12 + θ²/720 + θ⁴/30240 + θ⁶/1209600 + θ⁸/47900160``: truncation error < 1e-12 at θ = 0.5,
    while the closed form cancels catastrophically for small θ. The step increments of the RKMK stages
    are always in the series range, which saves the trigonometry there.
    """
    series = 1.0 / 12.0 + th2 * (
        1.0 / 720.0 + th2 * (1.0 / 30240.0 + th2 * (1.0 / 1209600.0 + th2 / 47900160.0))
    )
    if (th2 < 0.25).all():
        return series
    th = np.sqrt(np.maximum(th2, 0.25))
    return np.where(th2 < 0.25, series, 1.0 / th**2 - (1.0 + np.cos(th)) / (2.0 * th * np.sin(th)))


def left_jacobian(u: np.ndarray) -> np.ndarray:
    """Left Jacobian of SO(3): ``ω = J_l(u) u̇`` for ``R = exp([u]×) R0`` with ``Ṙ Rᵀ = [ω]×``.

    ``J_l(u) = I + (1 − cos θ)/θ² [u]× + (θ − sin θ)/θ³ [u]×²`` (Barfoot 2017, ch. 7); Taylor series below
    θ = 0.1, where the closed forms cancel.
    """
    u = np.asarray(u, dtype=float)
    th2 = np.einsum("...i,...i->...", u, u)
    th = np.sqrt(th2)
    small = th < 0.1
    ts = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th2 / 24.0 + th2**2 / 720.0 - th2**3 / 40320.0, (1.0 - np.cos(ts)) / ts**2)
    b = np.where(
        small, 1.0 / 6.0 - th2 / 120.0 + th2**2 / 5040.0 - th2**3 / 362880.0, (ts - np.sin(ts)) / ts**3
    )
    K = hat(u)
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


# --- the manifold DMPs: a discrete DMP in the chart of the goal ---------------------------------------
#
# Orientation (Koutras & Doulgeri 2020, "A correct formulation for the orientation dynamic movement
# primitives for robot control in the Cartesian space", CoRL 2019 / PMLR 100) and SPD profiles are learned
# as the discrete DMP of their logarithm at the goal: y = 2 log(q ∗ ḡ) (the rotation vector from the goal),
# y = vec(logm(Xg^-½ X Xg^-½)) (the affine-invariant log of the goal's whitened matrix). In that chart the
# transformation system is linear (eq. 2.1 with goal y = 0), so it is integrated exactly and fitted by least
# squares of its own rollout (:func:`dmpctl.dmp.fitting.fit_trajectory`), and with zero forcing y(t) stays a
# multiple of y0: the movement runs along the geodesic to the goal with the critically damped profile.

#: Forcing-term scalings of the manifold DMPs. "none": f is learned and replayed as is (rotation/congruence
#: invariant). "diagonal": f is multiplied per chart component by the start's log, ``diag(y0)``, the
#: scaling of Ude et al. 2014 and Abu-Dakka & Kyrki 2020 - in the chart exactly the discrete DMP's ``"g-y0"``
#: (a component that hardly moves falls back to unscaled, :func:`dmpctl.dmp.formulation.choose_scaling`).
SCALINGS = ("none", "diagonal")


@dataclass(frozen=True)
class ManifoldFormulation(Formulation):
    """The choices of a manifold DMP: those of the discrete DMP in its chart
    (:class:`dmpctl.dmp.formulation.Formulation`, the same fields and defaults, so a position DMP and an
    orientation DMP of one Cartesian movement share one canonical system), except that the scaling is named
    ``"none"`` (the default) or ``"diagonal"`` (:data:`SCALINGS`), the chart DMP's ``"none"`` or ``"g-y0"``."""

    scaling: str = "none"
    scalings: ClassVar[tuple[str, ...]] = SCALINGS

    def discrete(self) -> Formulation:
        """The formulation of the discrete DMP in the chart."""
        kw = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        kw["scaling"] = "g-y0" if self.scaling == "diagonal" else "none"
        return Formulation(**kw)

    @classmethod
    def of(cls, fm: Formulation) -> ManifoldFormulation:
        """The manifold formulation whose chart DMP has formulation ``fm`` (its ``"amplitude"``: none)."""
        kw = {f.name: getattr(fm, f.name) for f in dataclasses.fields(cls)}
        kw["scaling"] = "diagonal" if fm.scaling == "g-y0" else "none"
        return cls(**kw)


class ChartDMP:
    """What every manifold DMP (orientation, SPD) is: the discrete DMP ``chart`` of its logarithm at the goal,
    and the properties that follow from it. A subclass is a frozen dataclass with a ``chart`` field (or
    property) and its own start, goal and (de)serialisation."""

    chart: DMPModel

    @property
    def formulation(self) -> ManifoldFormulation:
        return ManifoldFormulation.of(self.chart.formulation)

    @property
    def tau(self) -> float:
        return self.chart.tau

    @property
    def dt(self) -> float:
        return self.chart.dt

    @property
    def weights(self) -> np.ndarray:
        """Forcing weights, (chart dimension × n_basis)."""
        return self.chart.weights

    @property
    def scaled(self) -> np.ndarray:
        """Which chart components are scaled by the start's log ("diagonal")."""
        return np.asarray(self.chart.dof_scaling) == "g-y0"


def fit_chart(
    series: Sequence[tuple[np.ndarray, np.ndarray]], formulation: ManifoldFormulation, names: Sequence[str]
) -> DMPModel:
    """The discrete DMP of one or several demonstrations given in their own goals' charts (goal y = 0):
    :func:`dmpctl.dmp.fitting.fit`, or :func:`dmpctl.dmp.multi.fit_multi` (mean start, duration, stretched
    mean demonstration) for several."""
    # here, not at the top: multi imports scipy.interpolate and scipy.ndimage, which make_continuous's users skip
    from .multi import fit_multi

    fm = formulation.discrete()
    if len(series) == 1:
        return fit(*series[0], fm, dof_names=names)
    return fit_multi(series, fm, dof_names=names)


def unforced_chart(
    y0: np.ndarray, tau: float, dt: float, formulation: ManifoldFormulation, names: Sequence[str]
) -> DMPModel:
    """A chart DMP with zero forcing from ``y0`` to the goal 0: the geodesic oracle."""
    fm = formulation.discrete()
    y0 = np.asarray(y0, dtype=float)
    c = centres(fm.n_basis, fm.alpha_x)
    d = len(y0)
    return DMPModel(fm, tau, dt, y0, np.zeros(d), np.zeros((d, fm.n_basis)), c, widths(c), list(names),
                    ["none"] * d, np.abs(y0))  # fmt: skip


def tangent_derivative(t: np.ndarray, increments: np.ndarray) -> np.ndarray:
    """Velocity at the samples from the tangent increments between them, second order (as ``np.gradient``).

    ``increments[i]`` is the tangent vector from sample i to sample i+1 (e.g. ``2 log(q_{i+1} ∗ q̄_i)``);
    ``v_i = increments[i]/h_i`` is the velocity at the midpoint. Interior samples weight the two adjacent
    midpoint velocities by the opposite spacing; the two ends extrapolate linearly (edge order 2).
    """
    t = np.asarray(t, dtype=float)
    h = np.diff(t)
    v = increments / h[:, None]
    out = np.empty((len(t), increments.shape[1]))
    if len(t) == 2:
        out[:] = v[0]
        return out
    out[1:-1] = (h[:-1, None] * v[1:] + h[1:, None] * v[:-1]) / (h[:-1] + h[1:])[:, None]
    out[0] = v[0] - (v[1] - v[0]) * h[0] / (h[0] + h[1])
    out[-1] = v[-1] + (v[-1] - v[-2]) * h[-1] / (h[-2] + h[-1])
    return out


def check_time(t: np.ndarray, n: int) -> np.ndarray:
    """A strictly increasing time vector of length n (≥ 3); DMPError otherwise."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or len(t) != n:
        raise DMPError(f"time vector has {t.size} samples, data has {n}")
    if n < 3:
        raise DMPError("need at least 3 samples")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise DMPError("time must be finite and strictly increasing")
    return t
