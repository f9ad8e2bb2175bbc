"""Coupling terms for the discrete DMP (:mod:`dmpctl.dmp.rollouts`): phase stopping with a dead-band, and
obstacle avoidance by a steering term.

Phase stopping (Ijspeert, Nakanishi, Hoffmann, Pastor, Schaal 2013, Neural Computation 25(2), sec. 2.2,
eq. 2.15; the lecture's force-error rule adds a dead-band):

    τ ẋ = −αx x / (1 + αpx · max(0, ‖e‖ − d)),         optionally  τ ẏ = z + αpy (ỹ − y),

where e is the tracking error ỹ − y of the actual robot ỹ against the DMP's y (or a force error ‖F − F_ref‖)
and d the dead-band: errors below d (sensor noise, the normal lag of a servo) leave the phase untouched.
The second equation (Ijspeert et al. 2013, sec. 2.2; off by default, αpy = 0) also pulls the planned
position towards the held robot, so the plan does not run ahead while the phase is stopped.

Obstacle avoidance (Hoffmann, Pastor, Park, Schaal 2009, ICRA, "Biologically-inspired dynamical systems for
movement generation: automatic real-time goal adaptation and obstacle avoidance", sec. III; the lecture's
form): for each point obstacle o,

    C_t = γ R ẏ θ exp(−β θ),      θ = ∠(ẏ, o − y),      R = rotation by +90° about r = (o − y) × ẏ,

added to τż. R ẏ is ẏ turned within the plane of (o − y, ẏ) away from the obstacle; θ exp(−βθ) is largest
for an obstacle about 1/β rad off the heading. Deviation from Hoffmann et al.: the term is set to exactly zero
when the obstacle is not ahead (θ ≥ π/2, i.e. (o − y)·ẏ ≤ 0). Their formula leaves γ(π/2)e^(−βπ/2)|ẏ| there
(7e-5·γ|ẏ| for β = 20/π), so an obstacle behind the movement still bends it slightly; the cut makes a
passed (or behind-the-start) obstacle have no effect at all, at the price of a jump of that size in the
coupling when θ crosses π/2.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .errors import DMPError
from .formulation import DMPModel
from .online import initial_state, step
from .rollouts import PhaseSlowdown, Rollout, rollout
from .settle import NotSettledError, describe, first_settled, n_nominal_steps, settle_tail, tolerances

# --- phase stopping ---------------------------------------------------------------------------------------


def phase_slowdown(
    error_norm: float | np.ndarray, alpha_px: float, deadband: float = 0.0
) -> float | np.ndarray:
    """Slow-down factor ``αpx · max(0, ‖e‖ − deadband)`` (≥ 0) for ``τẋ = −αx x/(1 + factor)``.

    Ijspeert et al. 2013, eq. 2.15 with the lecture's dead-band: an error at or below ``deadband`` gives 0,
    above it the slow-down grows linearly with the excess (continuous at the dead-band edge).
    """
    if alpha_px < 0 or deadband < 0:
        raise DMPError("alpha_px and deadband must be >= 0")
    out = alpha_px * np.maximum(0.0, np.asarray(error_norm, dtype=float) - deadband)
    return float(out) if np.ndim(out) == 0 else out


def slowdown_hook(
    error: Callable[[float, np.ndarray, np.ndarray], float], alpha_px: float, deadband: float = 0.0
) -> PhaseSlowdown:
    """A ``phase_slowdown`` hook for :func:`dmpctl.dmp.rollouts.rollout` from any error signal.

    ``error(t, y, yd)`` returns the error norm, e.g. ``‖F_measured(t) − F_ref(t)‖`` for the force rule.
    """
    return lambda t, y, yd: phase_slowdown(error(t, y, yd), alpha_px, deadband)


@dataclass
class FeedbackRollout:
    """A rollout coupled to the actual robot: desired ``y``/``yd`` (T, D), ``y_actual`` (T, D) as reported
    by the callback, phase ``x`` and ``slowdown`` (T,) per tick; ``t_end`` when the phase reached its nominal
    end, ``settled_at`` when the settling criterion was met (None with ``settle=False``)."""

    t: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    y_actual: np.ndarray
    x: np.ndarray
    slowdown: np.ndarray
    t_end: float
    settled_at: float | None


def rollout_with_feedback(
    model: DMPModel,
    actual: Callable[[float, np.ndarray], np.ndarray],
    alpha_px: float,
    deadband: float = 0.0,
    *,
    alpha_py: float = 0.0,
    y0: np.ndarray | None = None,
    g: np.ndarray | None = None,
    tau: float | None = None,
    dt: float | None = None,
    settle: bool = True,
    max_duration: float | None = None,
) -> FeedbackRollout:
    """Run the DMP tick by tick against a robot: ``actual(t, y_desired)`` returns the robot's position.

    Each tick the tracking error ‖ỹ − y‖ sets the phase slow-down (:func:`phase_slowdown`), held over the
    tick by :func:`dmpctl.dmp.online.step`; with ``alpha_py > 0`` the planned position is also pulled to
    the robot, ``Δy = dt/τ · αpy (ỹ − y)`` per tick (explicit Euler; Ijspeert et al. 2013, sec. 2.2).
    The movement ends when the phase has reached its nominal end x(τ) and the plan meets the formulation's
    settling criterion; :class:`NotSettledError` if that takes longer than ``max_duration`` (default 10 τ)
    plus the settling tail.
    """
    if alpha_py < 0:
        raise DMPError("alpha_py must be >= 0")
    state = initial_state(model, y0, g, tau)
    fm = model.formulation
    dt = model.dt if dt is None else float(dt)
    tau = state.tau
    n_tau = n_nominal_steps(tau, dt)
    x_end = math.exp(-fm.alpha_x * n_tau * dt / tau) * (1.0 + 1e-9)
    max_main = int(math.ceil((10.0 * tau if max_duration is None else float(max_duration)) / dt))
    rows: list[tuple] = []
    current: list = []  # [state, slowdown, robot position] of the last recorded tick

    def record(s) -> None:
        ya = np.asarray(actual(s.t, s.y.copy()), dtype=float).reshape(model.n_dof)
        slow = phase_slowdown(float(np.linalg.norm(ya - s.y)), alpha_px, deadband)
        rows.append((s.t, s.y, s.yd, ya, s.x, slow))
        current[:] = [s, slow, ya]

    def tick() -> None:
        s, slow, ya = current
        nxt = step(model, s, dt, slowdown=slow)
        if alpha_py > 0:
            nxt = dataclasses.replace(nxt, y=nxt.y + dt / tau * alpha_py * (ya - s.y))
        record(nxt)

    record(state)
    while current[0].x > x_end:
        if len(rows) - 1 >= max_main:
            raise NotSettledError(f"phase did not reach its end within {max_main * dt:g} s (robot held?)")
        tick()
    end_main = len(rows) - 1
    settled_at: int | None = None
    if settle:
        # the pull to the robot moves the DOFs as one vector; the slowdown alone moves none off its path
        coupled = alpha_py > 0
        tol, vtol = tolerances(
            model.settle_tol, fm.settle_rel, state.y0, state.g, fm.omega_n, tau, coupled=coupled
        )

        def first(k0: int) -> int | None:
            e = np.array([r[1] for r in rows[k0:]]) - current[0].g
            hit = first_settled(e, np.array([r[2] for r in rows[k0:]]), tol, vtol)
            return None if hit is None else k0 + hit

        def extend(k0: int, k1: int) -> None:
            for _ in range(k1 - k0):
                tick()

        def message() -> str:
            s = current[0]
            what = f"coupled rollout not at its goal {fm.settle_max_tail:g} tau after the phase ended"
            return describe(what, model.dof_names, s.y - s.g, s.yd, tol, vtol)

        n_tail = int(math.ceil(fm.settle_max_tail * tau / dt))
        settled_at = settle_tail(first, extend, end_main, n_tail, 1, message)
    t, y, yd, ya, x, sl = (np.array(c) for c in zip(*rows, strict=True))
    return FeedbackRollout(
        t=t,
        y=y,
        yd=yd,
        y_actual=ya,
        x=x,
        slowdown=sl,
        t_end=float(t[end_main]),
        settled_at=None if settled_at is None else float(t[settled_at]),
    )


# --- obstacle avoidance -----------------------------------------------------------------------------------


def obstacle_coupling(
    y: np.ndarray,
    yd: np.ndarray,
    obstacles: np.ndarray | Sequence[Sequence[float]],
    gamma: float,
    beta: float,
) -> np.ndarray:
    """Hoffmann et al. 2009 steering term ``Σ_o γ R ẏ θ e^(−βθ)`` for 3D position y, velocity yd (module doc).

    Zero when the DMP is at rest, and zero for every obstacle that is not ahead ((o − y)·ẏ ≤ 0). When the
    obstacle lies exactly on the heading (θ = 0) the rotation axis is undefined but the term is 0 anyway.
    """
    y = np.asarray(y, dtype=float).reshape(3)
    v = np.asarray(yd, dtype=float).reshape(3)
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    out = np.zeros(3)
    vn = float(np.linalg.norm(v))
    if vn == 0.0 or len(obs) == 0:
        return out
    for o in obs:
        d = o - y
        along = float(d @ v)
        if along <= 0.0:
            continue
        r = np.cross(d, v)
        rn = float(np.linalg.norm(r))
        if rn == 0.0:
            continue
        # θ from atan2 (accurate at small angles, unlike arccos of the normalised dot product).
        theta = math.atan2(rn, along)
        # R ẏ = r̂ × ẏ: ẏ ⟂ r̂, so the cross product is ẏ rotated by +90° about r̂.
        out += gamma * np.cross(r / rn, v) * theta * math.exp(-beta * theta)
    return out


def rollout_with_obstacles(
    model: DMPModel,
    obstacles: np.ndarray | Sequence[Sequence[float]],
    gamma: float,
    beta: float,
    y0: np.ndarray | None = None,
    g: np.ndarray | None = None,
    tau: float | None = None,
    dt: float | None = None,
    settle: bool = True,
    *,
    yd0: np.ndarray | None = None,
) -> Rollout:
    """A 3D position DMP rollout steered around point obstacles (:func:`obstacle_coupling` added to τż).

    The coupling is evaluated at the start of every tick and held over it (:func:`dmpctl.dmp.rollouts.rollout`
    hooks). Hoffmann et al. 2009 used γ = 1000, β = 20/π; γ is in the units of τż per unit velocity, so its
    effect grows with τ² at equal path (tests/dmp/test_coupling.py measures clearances).
    """
    if model.n_dof != 3:
        raise DMPError(f"obstacle avoidance needs a 3-DOF position model, this one has {model.n_dof} DOFs")
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    if not np.all(np.isfinite(obs)):
        raise DMPError("obstacle positions must be finite")
    if gamma < 0 or beta < 0:
        raise DMPError("gamma and beta must be >= 0")

    def hook(t: float, y: np.ndarray, yd: np.ndarray) -> np.ndarray:
        return obstacle_coupling(y, yd, obs, gamma, beta)

    return rollout(model, y0, g, tau, dt, settle, coupling=hook, yd0=yd0)
