"""Rolling out a discrete DMP: one trajectory from a start to a goal at a given speed (Ijspeert et al. 2013,
eqs. 2.1-2.3), integrated exactly (:mod:`dmpctl.dmp.integrate`), ending at its goal (:mod:`dmpctl.dmp.settle`).

Without hooks the phase of every step is known in advance and the whole trajectory is one vectorised
integration; with hooks (phase stopping, coupling terms) it is the online loop of :mod:`dmpctl.dmp.online`,
tick by tick.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dmpctl.dmp.canonical import phase_grid
from dmpctl.dmp.errors import DMPError
from dmpctl.dmp.formulation import DMPModel, Formulation, forcing, forcing_scale
from dmpctl.dmp.integrate import StepMatrices, propagate, step_matrices
from dmpctl.dmp.online import DMPState, advance_state
from dmpctl.dmp.settle import (
    NotSettledError,
    describe,
    first_settled,
    n_nominal_steps,
    settle_tail,
    tolerances,
)

#: ``phase_slowdown(t, y, yd) -> float >= 0`` and ``coupling(t, y, yd) -> (D,)``: rollout hooks, evaluated at
#: the start of each step and held over it (the future of a coupling signal is unknown to an online loop).
PhaseSlowdown = Callable[[float, np.ndarray, np.ndarray], float]
Coupling = Callable[[float, np.ndarray, np.ndarray], np.ndarray]


@dataclass
class Rollout:
    """A generated trajectory: ``t`` (T,), ``y``, ``yd``, ``ydd`` (T, D), phase ``x`` (T,).

    ``t_end`` is when the phase reached its nominal end (``tau`` without slowdown); ``settled_at`` is the time
    the settling criterion was met (the trajectory's last sample), or None when ``settle=False``.
    """

    t: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    ydd: np.ndarray
    x: np.ndarray
    t_end: float
    settled_at: float | None


def rollout(
    model: DMPModel,
    y0: np.ndarray | None = None,
    g: np.ndarray | None = None,
    tau: float | None = None,
    dt: float | None = None,
    settle: bool = True,
    *,
    yd0: np.ndarray | None = None,
    n_steps: int | None = None,
    phase_slowdown: PhaseSlowdown | None = None,
    coupling: Coupling | None = None,
    max_duration: float | None = None,
) -> Rollout:
    """Generate a trajectory from ``y0`` to ``g`` with duration ``tau`` on a grid of ``dt`` (defaults: the
    model's), integrating eq. 2.1 exactly with a first-order hold on the forcing term and the canonical
    system (eq. 2.2) as a state.

    Temporal scaling: a new ``tau`` traverses the same path at a new speed. Ending: the phase reaches its
    nominal end after ``tau`` (``round(tau/dt)`` steps); with ``settle=True`` the rollout continues until the
    settling criterion of the formulation holds (``rollout.settled_at``), raising :class:`NotSettledError`
    after ``settle_max_tail * tau`` more. ``n_steps`` fixes the number of steps instead (no criterion).

    Hooks, evaluated at the start of every step with ``(t, y, yd)`` and held over it:
    ``phase_slowdown`` (>= 0) slows the canonical system as in phase stopping (eq. 2.15 form,
    ``tau dx/dt = -alpha_x x/(1 + slowdown)``); ``coupling`` (D,) is added to ``tau dz/dt``. With a hook
    the nominal end is when the phase reaches ``x(tau)``, within ``max_duration`` (default ``10 tau``).
    """
    y0, g, tau, dt = model.movement(y0, g, tau, dt)
    fm = model.formulation
    yd0 = np.zeros(model.n_dof) if yd0 is None else np.asarray(yd0, dtype=float).reshape(model.n_dof)
    m = step_matrices(dt, tau, fm.alpha_z, fm.beta_z)
    n_tau = n_nominal_steps(tau, dt)
    if phase_slowdown is None and coupling is None:
        return _rollout_plain(model, y0, g, yd0, tau, dt, m, n_tau, settle, n_steps)
    state = DMPState(0.0, 1.0, y0.copy(), tau * yd0, y0, g, tau)
    return _rollout_hooked(
        model, state, dt, m, n_tau, settle, n_steps, phase_slowdown, coupling, max_duration
    )


def _accel(model: DMPModel, e: np.ndarray, z: np.ndarray, u: np.ndarray, tau: float) -> np.ndarray:
    """``d^2y/dt^2 = (alpha_z (beta_z (g - y) - z) + u)/tau^2`` from eq. 2.1, with ``e = y - g``."""
    fm = model.formulation
    return (fm.alpha_z * (-fm.beta_z * e - z) + u) / tau**2


def _n_tail(fm: Formulation, tau: float, dt: float) -> int:
    return int(math.ceil(fm.settle_max_tail * tau / dt))


def _criterion(
    model: DMPModel, y0: np.ndarray, g: np.ndarray, tau: float, coupled: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    fm = model.formulation
    return tolerances(model.settle_tol, fm.settle_rel, y0, g, fm.omega_n, tau, coupled=coupled)


def _not_settled(model: DMPModel, e, yd, tol, vel_tol, tau: float) -> str:
    what = f"not at its goal {model.formulation.settle_max_tail:g} tau ({model.formulation.settle_max_tail * tau:.3g} s) after its nominal end"
    return describe(what, model.dof_names, e, yd, tol, vel_tol)


def _rollout_plain(model, y0, g, yd0, tau, dt, m: StepMatrices, n_tau, settle, n_steps) -> Rollout:
    """No hooks: the phase is known in advance, so the forcing of every step is formed at once, and the
    settling tail is integrated a quarter of ``tau`` at a time."""
    fm = model.formulation
    n = n_tau if n_steps is None else int(n_steps)
    if n < 1:
        raise DMPError(f"n_steps must be >= 1, got {n}")
    scale = forcing_scale(model.dof_scaling, y0, g, model.amplitude)
    x = phase_grid(n, dt, tau, fm.alpha_x)
    u = forcing(model, x, scale)
    s = propagate(np.stack([y0 - g, tau * yd0]), u, m)
    end: int | None = None
    if settle and n_steps is None:
        tol, vtol = _criterion(model, y0, g, tau)

        def extend(k0: int, k1: int) -> None:
            nonlocal x, u, s
            x_new = phase_grid(k1, dt, tau, fm.alpha_x)[k0:]
            u_new = forcing(model, x_new, scale)
            s_new = propagate(s[-1], u_new, m)
            x, u, s = (np.concatenate([a, b[1:]]) for a, b in ((x, x_new), (u, u_new), (s, s_new)))

        end = settle_tail(
            lambda k0: first_settled(s[:, 0], s[:, 1] / tau, tol, vtol, k0),
            extend,
            n_tau,
            _n_tail(fm, tau, dt),
            max(1, int(math.ceil(0.25 * tau / dt))),
            lambda: _not_settled(model, s[-1, 0], s[-1, 1] / tau, tol, vtol, tau),
        )
        x, u, s = x[: end + 1], u[: end + 1], s[: end + 1]
    e, z = s[:, 0], s[:, 1]
    t = dt * np.arange(len(x))
    y = e + g
    y[0] = y0  # exactly the start, not (y0 - g) + g
    return Rollout(
        t=t,
        y=y,
        yd=z / tau,
        ydd=_accel(model, e, z, u, tau),
        x=x,
        t_end=float(t[min(n_tau, len(t) - 1)]),
        settled_at=None if end is None else float(t[end]),
    )


def _rollout_hooked(
    model, state, dt, m, n_tau, settle, n_steps, phase_slowdown, coupling, max_duration
) -> Rollout:
    """With hooks: one online step per tick, exactly as a controller would run it."""
    fm = model.formulation
    tau = state.tau
    x_end = math.exp(-fm.alpha_x * n_tau * dt / tau) * (1.0 + 1e-9)
    max_main = int(math.ceil((10.0 * tau if max_duration is None else float(max_duration)) / dt))
    ts, xs, ys, zs, us = [], [], [], [], []
    current: list = []  # [state, slowdown, coupling] of the last recorded sample

    def record(s: DMPState) -> None:
        """Append a sample with the hooks evaluated at it (they are held over the step that follows)."""
        yd = s.yd
        slow = 0.0 if phase_slowdown is None else float(phase_slowdown(s.t, s.y, yd))
        c = np.zeros(model.n_dof) if coupling is None else np.asarray(coupling(s.t, s.y, yd), float)
        scale = forcing_scale(model.dof_scaling, s.y0, s.g, model.amplitude)
        ts.append(s.t)
        xs.append(s.x)
        ys.append(s.y)
        zs.append(s.z)
        us.append(forcing(model, np.array([s.x]), scale)[0] + c)
        current[:] = [s, slow, c]

    def tick() -> None:
        s, slow, c = current
        record(advance_state(model, s, dt, m, slow, c))

    record(state)
    end_main: int | None = None
    end: int | None = None
    if n_steps is not None:
        for _ in range(int(n_steps)):
            tick()
    else:
        while current[0].x > x_end:
            if len(ts) - 1 >= max_main:
                raise NotSettledError(
                    f"phase did not reach its end within {max_main * dt:g} s (slowdown too strong)"
                )
            tick()
        end_main = len(ts) - 1
        if settle:
            # a coupling term moves the DOFs as one vector; a slowdown alone moves no DOF off its path
            tol, vtol = _criterion(model, state.y0, state.g, tau, coupled=coupling is not None)

            def first(k0: int) -> int | None:
                e = np.asarray(ys[k0:]) - current[0].g
                hit = first_settled(e, np.asarray(zs[k0:]) / tau, tol, vtol)
                return None if hit is None else k0 + hit

            def extend(k0: int, k1: int) -> None:
                for _ in range(k1 - k0):
                    tick()

            end = settle_tail(
                first,
                extend,
                end_main,
                _n_tail(fm, tau, dt),
                1,
                lambda: _not_settled(model, current[0].y - current[0].g, current[0].yd, tol, vtol, tau),
            )
    t = np.asarray(ts)
    y = np.asarray(ys)
    z = np.asarray(zs)
    e = y - current[0].g
    return Rollout(
        t=t,
        y=y,
        yd=z / tau,
        ydd=_accel(model, e, z, np.asarray(us), tau),
        x=np.asarray(xs),
        t_end=float(t[end_main]) if end_main is not None else float(t[-1]),
        settled_at=None if end is None else float(t[end]),
    )
