"""Ending a movement: the nominal end, the settling criterion and the one tail loop every rollout shares.

A DMP converges to its goal only asymptotically. A movement that must end *at* its goal therefore runs past its
nominal end (``tau``) until a criterion holds (close enough to the goal, slow enough), and a model that cannot
meet its own criterion within the allowed tail is an error, never a silent result (:class:`NotSettledError`).

Every rollout (plain, with hooks, batched, coupled to a robot, on a manifold) extends its trajectory the same
way, through :func:`settle_tail`: it only says how to integrate more steps and how to find the first settled
sample.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from dmpctl.dmp.errors import NotSettledError

__all__ = ["NotSettledError", "describe", "first_settled", "n_nominal_steps", "settle_tail", "tolerances"]


def n_nominal_steps(tau: float, dt: float) -> int:
    """Steps of ``dt`` that cover the nominal duration ``tau`` (rounded; at least 1)."""
    return max(1, int(round(tau / dt)))


def tolerances(
    settle_tol: np.ndarray,
    settle_rel: float,
    y0: np.ndarray,
    g: np.ndarray,
    omega_n: float,
    tau: float,
    *,
    coupled: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """The ``|y - g|`` and ``|dy/dt|`` tolerances per DOF of one movement from ``y0`` to ``g`` of duration ``tau``.

    Position: the model's tolerance (fitted from the DOF's range and noise), but never tighter than
    ``settle_rel`` of this movement's own extent ``|g - y0|``, so a DOF that did not move in the demonstration
    and is asked to move now still has a scale to end in. Velocity: ``omega_n tol / tau``
    (``omega_n = sqrt(alpha_z beta_z)``), the speed at which the critically damped attractor closes a residual
    of size ``tol`` - slower than that, the movement has no more than its tolerance left to travel.

    ``coupled``: a coupling term moves the DOFs together (obstacle avoidance turns the velocity of the 3-D
    position, phase stopping and the pull to the robot act on the tracking error of the whole vector), so they
    share one unit and one scale, and each ends to the largest tolerance among them. Without it, a DOF the
    demonstrations never moved (a straight line along x: y and z constant, tolerance 0) could never end once
    the coupling had moved it by a rounding error.
    """
    extent = np.abs(np.asarray(g, dtype=float) - np.asarray(y0, dtype=float))
    tol = np.maximum(np.asarray(settle_tol, dtype=float), settle_rel * extent)
    if coupled and tol.size:
        tol = np.full_like(tol, tol.max())
    return tol, omega_n * tol / tau


def describe(
    what: str, names: Sequence[str], e: np.ndarray, yd: np.ndarray, tol: np.ndarray, vel_tol: np.ndarray
) -> str:
    """One line naming the DOF furthest from meeting the criterion, with its numbers (``e = y - g``)."""
    e, yd = np.abs(np.asarray(e, dtype=float)), np.abs(np.asarray(yd, dtype=float))
    tiny = np.finfo(float).tiny
    worst = int(np.argmax(np.maximum(e / np.maximum(tol, tiny), yd / np.maximum(vel_tol, tiny))))
    return (
        f"{what}: DOF {names[worst]!r} is {e[worst]:.3g} from its goal (tolerance {tol[worst]:.3g}) and moves "
        f"at {yd[worst]:.3g}/s (tolerance {vel_tol[worst]:.3g}/s)"
    )


def first_settled(
    e: np.ndarray, yd: np.ndarray, tol: np.ndarray | float, vel_tol: np.ndarray | float, start: int = 0
) -> int | None:
    """First row k >= ``start`` of ``e = y - g`` and ``yd`` (T, D) where every DOF is within ``tol`` of its
    goal and slower than ``vel_tol`` (scalars or (D,)); None if no row qualifies."""
    ok = np.all(np.abs(e[start:]) <= tol, axis=1) & np.all(np.abs(yd[start:]) <= vel_tol, axis=1)
    hit = np.flatnonzero(ok)
    return start + int(hit[0]) if hit.size else None


def settle_tail(
    first: Callable[[int], int | None],
    extend: Callable[[int, int], None],
    n_nominal: int,
    n_tail: int,
    chunk: int,
    describe: Callable[[], str],
) -> int:
    """Index of the first settled sample at or after the nominal end ``n_nominal``.

    The caller holds a trajectory of samples ``0..n_nominal``; ``first(k0)`` returns the first settled sample
    at or after ``k0`` (or None), ``extend(k0, k1)`` integrates the samples ``k0 + 1..k1`` onto it. The tail
    grows by ``chunk`` steps at a time (vectorised rollouts integrate a chunk at once, online loops one step)
    up to ``n_tail`` steps beyond the nominal end; then :class:`NotSettledError` with ``describe()``.
    """
    end = first(n_nominal)
    last = n_nominal
    while end is None:
        if last >= n_nominal + n_tail:
            raise NotSettledError(describe())
        k1 = min(last + max(1, chunk), n_nominal + n_tail)
        extend(last, k1)
        end = first(last + 1)
        last = k1
    return end
