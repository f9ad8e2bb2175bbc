"""Quaternion DMP for orientations, as the discrete DMP of the rotation vector to the goal (Koutras & Doulgeri
2020, "A correct formulation for the orientation dynamic movement primitives for robot control in the
Cartesian space", CoRL 2019, PMLR 100; the orientation DMP of Ude, Nemec, Petrič, Morimoto 2014, ICRA,
written in the goal's logarithmic chart).

State: ``y = 2 log(ḡ ∗ q)``, the rotation vector that takes the goal g to the orientation q, in the goal's
frame, and the transformation system of Ijspeert et al. 2013 (eq. 2.1) with goal ``y = 0``:

    τ ż = αz (βz (0 − y) − z) + f(x),        τ ẏ = z,        τ ẋ = −αx x,        q = g ∗ exp(y/2)

with ``f(x) = D · Σ ψ_i(x) w_i / Σ ψ_i(x) · x`` and D either I ("none") or ``diag(−y0)`` ("diagonal", Ude
et al. 2014's ``diag(2 log(g ∗ q̄0))`` in the goal's frame; see :data:`dmpctl.dmp.lie.SCALINGS`). The
world angular velocity is ``ω = R_g J_l(y) ẏ`` (:func:`dmpctl.dmp.lie.left_jacobian`).

Why the goal's frame: demonstrations that differ by a rotation of the world (the same turn made at another
place) have the same chart, so they average exactly, and a movement to a turned goal turns with it.

Why this chart rather than Ude's ``τ η̇ = αz(βz 2 log(g ∗ q̄) − η) + f`` integrated on S³: in ``y`` the
system is linear, so it is integrated exactly (:mod:`dmpctl.dmp.integrate`) and fitted by least squares of
its own rollout (:func:`dmpctl.dmp.fitting.fit_trajectory`) like the position DMP - no numerical
derivatives, a demonstration the unforced DMP can produce is learned with zero forcing, and an unforced
movement to any goal is exactly the geodesic (``y(t)`` stays a multiple of ``y0``) with the critically
damped angle θ(t) = θ0 (1 + ω_n t) e^(−ω_n t), ω_n = √(αz βz)/τ.

Sign of recorded data (q ≡ −q): a demonstration is made continuous on S³ (:func:`make_continuous`), and a
new start/goal pair is given the same hemisphere relation as the demonstration: the new movement takes the
short way round if the demonstration did, and the long way (> π) only if the demonstration did
(:func:`resolve`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import DMPError
from .formulation import DMPModel
from .lie import (
    ChartDMP,
    ManifoldFormulation,
    fit_chart,
    left_jacobian,
    left_jacobian_inv,
    make_continuous,
    markley_mean,
    qconj,
    qexp,
    qlog,
    qmul,
    qnormalize,
    quat_to_matrix,
    rotvec_between,
    tangent_derivative,
    unforced_chart,
)
from .online import DMPState
from .online import step as chart_step
from .rollouts import rollout as chart_rollout

#: The chart's coordinates: the rotation vector from the goal, world frame [rad].
NAMES = ("rx", "ry", "rz")


@dataclass(frozen=True)
class QuaternionDMP(ChartDMP):
    """A learned orientation movement: everything needed to regenerate it bit for bit.

    ``q0``/``g`` are the demonstrated start and goal (scalar first, same hemisphere relation as in the
    demonstration); ``chart`` is the discrete DMP of ``y = 2 log(ḡ ∗ q)`` (goal 0, its ``y0`` the start's
    rotation vector, its weights (3 × n_basis), its ``dof_scaling`` the per-component scaling, its
    ``settle_tol`` the angle tolerances).
    """

    q0: np.ndarray
    g: np.ndarray
    chart: DMPModel

    def to_dict(self) -> dict:
        return {
            "kind": "quaternion",
            "q0": self.q0.tolist(),
            "g": self.g.tolist(),
            "chart": self.chart.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> QuaternionDMP:
        if "chart" not in d:
            raise DMPError(
                "orientation model from an older dmpctl (integrated on S³, fitted by derivatives); fit it again"
            )
        return cls(np.asarray(d["q0"], float), np.asarray(d["g"], float), DMPModel.from_dict(d["chart"]))


@dataclass(frozen=True)
class OrientationTrajectory:
    """A rollout: times, unit quaternions (N × 4), world angular velocity and acceleration (N × 3), phase.

    ``t_end`` is the nominal end (τ), ``settled_at`` the time the settling criterion was met (the last
    sample), None when ``settle=False`` (as :class:`dmpctl.dmp.rollouts.Rollout`).
    """

    t: np.ndarray
    q: np.ndarray
    omega: np.ndarray
    domega: np.ndarray
    x: np.ndarray
    t_end: float
    settled_at: float | None


def chart(q: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``y = 2 log(ḡ ∗ q)``: the chart coordinates of orientations q at the goal g (no hemisphere flip)."""
    return 2.0 * qlog(qmul(qconj(g), q))


def orientation(y: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``q = g ∗ exp(y/2)``: the orientations of chart coordinates y at the goal g."""
    return qnormalize(qmul(g, qexp(0.5 * np.asarray(y, dtype=float))))


def unforced(
    q0: np.ndarray, g: np.ndarray, tau: float, dt: float, formulation: ManifoldFormulation | None = None
) -> QuaternionDMP:
    """A model with zero forcing: the pure attractor from q0 to g (the geodesic oracle)."""
    q0, g = qnormalize(q0), qnormalize(g)
    fm = formulation or ManifoldFormulation()
    return QuaternionDMP(q0, g, unforced_chart(chart(q0, g), tau, dt, fm, NAMES))


def _check_quats(Q: np.ndarray) -> np.ndarray:
    Q = np.asarray(Q, dtype=float)
    if Q.ndim != 2 or Q.shape[1] != 4:
        raise DMPError(f"expected an (N, 4) array of quaternions (w, x, y, z), got shape {Q.shape}")
    n = np.linalg.norm(Q, axis=1)
    if not np.all(np.isfinite(Q)) or np.any(np.abs(n - 1.0) > 1e-3):
        bad = int(np.argmax(~np.isfinite(n) | (np.abs(n - 1.0) > 1e-3)))
        raise DMPError(f"sample {bad}: quaternion norm {n[bad]:.6g} is not 1")
    return make_continuous(Q / n[:, None])


def angular_velocity(t: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """World-frame angular velocity at the samples from the logs of successive relative rotations
    (``2 log(q_{i+1} ∗ q̄_i) / h_i`` at the interval midpoints, combined to second order,
    :func:`dmpctl.dmp.lie.tangent_derivative`)."""
    return tangent_derivative(t, rotvec_between(Q[:-1], Q[1:]))


def fit(t: np.ndarray, Q: np.ndarray, formulation: ManifoldFormulation | None = None) -> QuaternionDMP:
    """Learn a quaternion DMP from one demonstration (t [s], Q (N × 4), scalar first, any signs)."""
    return fit_multi([(t, Q)], formulation)


def fit_multi(
    demos: Sequence[tuple[np.ndarray, np.ndarray]], formulation: ManifoldFormulation | None = None
) -> QuaternionDMP:
    """Learn one quaternion DMP from one or several demonstrations (t_j, Q_j).

    Each demonstration is made continuous, flipped as a whole into the first one's hemisphere and written in
    its own goal's chart; the goal is the Markley mean of the demonstrated goals, and the discrete DMP of the
    charts is learned like position (:func:`dmpctl.dmp.lie.fit_chart`: mean start, duration and stretched
    mean demonstration). The start is the mean chart start seen from the mean goal.
    """
    fm = formulation or ManifoldFormulation()
    if len(demos) == 0:
        raise DMPError("need at least one demonstration")
    series, goals = [], []
    for j, (t, Q) in enumerate(demos):
        try:
            Q = _check_quats(Q)
        except DMPError as exc:
            raise DMPError(f"demonstration {j}: {exc}") from None
        if series and Q[0] @ series[0][2] < 0.0:
            Q = -Q
        series.append((np.asarray(t, float), chart(Q, Q[-1]), Q[0]))
        goals.append(Q[-1])
    g = goals[0] if len(goals) == 1 else markley_mean(np.array(goals))
    if g @ goals[0] < 0.0:
        g = -g
    model = fit_chart([(t, y) for t, y, _ in series], fm, NAMES)
    return QuaternionDMP(orientation(model.y0, g), g, model)


def resolve(
    model: QuaternionDMP, q0: np.ndarray | None, g: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """Concrete unit start and goal for a rollout, with the demonstration's hemisphere relation.

    q and −q are the same rotation, but 2 log(q ∗ ḡ) is not: it is the short rotation if g·q ≥ 0 and the
    long one (> π) otherwise. The goal's sign is chosen so that g·q0 has the sign it had in the
    demonstration; q0 is put in the demonstrated start's hemisphere.
    """
    q0 = model.q0 if q0 is None else qnormalize(q0)
    g = model.g if g is None else qnormalize(g)
    if q0 @ model.q0 < 0.0:
        q0 = -q0
    want = 1.0 if model.g @ model.q0 >= 0.0 else -1.0
    if (1.0 if g @ q0 >= 0.0 else -1.0) != want:
        g = -g
    return q0, g


def rollout(
    model: QuaternionDMP,
    q0: np.ndarray | None = None,
    g: np.ndarray | None = None,
    tau: float | None = None,
    dt: float | None = None,
    settle: bool = True,
    start_velocity: bool = False,
) -> OrientationTrajectory:
    """Generate the orientation trajectory from q0 to g (defaults: the demonstration's), exactly.

    Runs round(τ/dt) steps; with ``settle`` it continues until every chart component is within its tolerance
    of the goal and at rest (:mod:`dmpctl.dmp.settle`), or raises :class:`dmpctl.dmp.errors.NotSettledError`
    after ``settle_max_tail``·τ more. ``start_velocity`` starts it moving like the demonstration started
    (:meth:`dmpctl.dmp.formulation.DMPModel.start_velocity`) instead of at rest.
    """
    q0, g = resolve(model, q0, g)
    y0 = chart(q0, g)
    yd0 = model.chart.start_velocity(y0, np.zeros(3), tau) if start_velocity else None
    r = chart_rollout(model.chart, y0, np.zeros(3), tau, dt, settle, yd0=yd0)
    q = orientation(r.y, g)
    q[0] = q0
    omega, domega = _world_rates(r.y, r.yd, r.ydd, quat_to_matrix(g))
    return OrientationTrajectory(r.t, q, omega, domega, r.x, r.t_end, r.settled_at)


def _world_rates(
    y: np.ndarray, yd: np.ndarray, ydd: np.ndarray, Rg: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """ω = R_g J_l(y) ẏ and ω̇ = R_g (J_l(y) ÿ + (d/dt J_l(y)) ẏ) (the last term by a central difference of
    J_l along ẏ, accurate to ~1e-10 relative)."""
    J = Rg @ left_jacobian(y)
    omega = np.einsum("...ij,...j->...i", J, yd)
    h = 1e-5 / np.maximum(np.linalg.norm(yd, axis=-1), 1e-300)[..., None]
    dJ = Rg @ (left_jacobian(y + h * yd) - left_jacobian(y - h * yd)) / (2.0 * h[..., None])
    domega = np.einsum("...ij,...j->...i", J, ydd) + np.einsum("...ij,...j->...i", dJ, yd)
    return omega, domega


def initial_state(
    model: QuaternionDMP, q0: np.ndarray | None = None, g: np.ndarray | None = None, tau: float | None = None
) -> DMPState:
    """The online state at the start of a movement from q0 to g (at rest), in chart coordinates
    (:func:`orientation_of` turns it into a quaternion and an angular velocity)."""
    q0, g = resolve(model, q0, g)
    y0 = chart(q0, g)
    tau = model.tau if tau is None else float(tau)
    return DMPState(0.0, 1.0, y0.copy(), np.zeros(3), y0, np.zeros(3), tau)


def step(
    model: QuaternionDMP,
    state: DMPState,
    dt: float | None = None,
    slowdown: float = 0.0,
    coupling: np.ndarray | None = None,
) -> DMPState:
    """Advance an online orientation state by one tick (:func:`dmpctl.dmp.online.step` in the chart).

    ``slowdown`` (≥ 0) divides the phase rate, τẋ = −αx x/(1 + slowdown) (Ijspeert et al. 2013, eq. 2.15);
    ``coupling`` is added to τż of the chart system (a world angular coupling ``c_ω`` enters as
    ``J_l(y)⁻¹ R_gᵀ c_ω``, :func:`world_coupling`); both are held over the tick.
    """
    return chart_step(model.chart, state, dt, slowdown, coupling)


def orientation_of(state: DMPState, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The quaternion and world angular velocity of an online state whose movement ends at g."""
    return orientation(state.y, g), quat_to_matrix(g) @ left_jacobian(state.y) @ state.yd


def world_coupling(state: DMPState, g: np.ndarray, c_omega: np.ndarray) -> np.ndarray:
    """A world-frame angular coupling term as the chart's coupling (for :func:`step`) of a movement ending at g."""
    return left_jacobian_inv(state.y) @ quat_to_matrix(g).T @ np.asarray(c_omega, dtype=float)


__all__ = [
    "NAMES",
    "OrientationTrajectory",
    "QuaternionDMP",
    "angular_velocity",
    "chart",
    "fit",
    "fit_multi",
    "initial_state",
    "orientation",
    "orientation_of",
    "resolve",
    "rollout",
    "step",
    "unforced",
    "world_coupling",
]
