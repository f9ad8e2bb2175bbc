"""Joining discrete DMPs into one movement (e.g. approach, then insertion).

Style of Nemec & Ude 2012 (Robotica 30(5), "Action sequencing using dynamic movement primitives"): each DMP
of the sequence runs for its nominal duration τ_i (or a given fraction of it), and the next one starts from
the current state — position y and velocity ẏ (z(0) = τ_{i+1} ẏ) — instead of from rest at its own
demonstrated start, so position and velocity are continuous at every switch. The acceleration is not: it
jumps by the difference of the two transformation systems' right-hand sides at the switch (Nemec & Ude also
blend that; Kulvicius et al. 2012 instead move one goal along the sequence). Every DMP except the last
generalises to its segment's start and goal as usual (its forcing is scaled by its own formulation); the
last one settles at the final goal.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import DMPError
from .formulation import DMPModel
from .rollouts import rollout


@dataclass
class SequenceRollout:
    """The joined trajectory: ``t`` (T,), ``y``, ``yd``, ``ydd`` (T, D), ``segment`` (T,) index of the DMP
    that produced each sample, ``switch_times`` (one per switch), ``settled_at`` of the last DMP."""

    t: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    ydd: np.ndarray
    segment: np.ndarray
    switch_times: list[float]
    settled_at: float | None


def sequence_rollout(
    models: Sequence[DMPModel],
    goals: Sequence[np.ndarray | None],
    y0: np.ndarray | None = None,
    taus: Sequence[float | None] | None = None,
    dt: float | None = None,
    switch_at: Sequence[float] | None = None,
    settle: bool = True,
    yd0: np.ndarray | None = None,
) -> SequenceRollout:
    """Run ``models[i]`` towards ``goals[i]`` (None: its own goal) one after the other (module docstring).

    ``y0`` is the start of the first DMP (default its own), ``taus[i]`` the duration of each (default the
    model's), ``dt`` the common sample time (default the first model's). ``switch_at[i]`` (default 1) is
    the fraction of τ_i after which DMP i hands over (one entry per switch, 0 < f). All models must have the
    same DOFs. The sample at a switch belongs to the DMP that starts there (its ``ydd`` is the new one).
    """
    models = list(models)
    if not models:
        raise DMPError("need at least one DMP")
    if len(goals) != len(models):
        raise DMPError(f"{len(goals)} goals for {len(models)} DMPs")
    n_dof = models[0].n_dof
    if any(m.n_dof != n_dof for m in models):
        raise DMPError("all DMPs of a sequence must have the same DOFs")
    taus = [None] * len(models) if taus is None else list(taus)
    fractions = [1.0] * (len(models) - 1) if switch_at is None else [float(f) for f in switch_at]
    if len(taus) != len(models) or len(fractions) != len(models) - 1:
        raise DMPError("need one tau per DMP and one switch_at per switch")
    if any(not f > 0 for f in fractions):
        raise DMPError("switch_at fractions must be > 0")
    dt = models[0].dt if dt is None else float(dt)
    y = models[0].y0.copy() if y0 is None else np.asarray(y0, dtype=float).reshape(n_dof)
    yd = np.zeros(n_dof) if yd0 is None else np.asarray(yd0, dtype=float).reshape(n_dof)
    parts: list[tuple[np.ndarray, ...]] = []
    switches: list[float] = []
    t0 = 0.0
    settled_at = None
    for i, (m, g) in enumerate(zip(models, goals, strict=True)):
        tau = m.tau if taus[i] is None else float(taus[i])
        last = i == len(models) - 1
        if last:
            r = rollout(m, y, g, tau, dt, settle, yd0=yd)
            settled_at = None if r.settled_at is None else t0 + r.settled_at
        else:
            n = max(1, int(round(fractions[i] * tau / dt)))
            r = rollout(m, y, g, tau, dt, False, yd0=yd, n_steps=n)
        # The switch sample is shared: same y and yd in both DMPs. It is given to the DMP that starts there,
        # whose acceleration is the one acting from that tick on.
        k = len(r.t) if last else len(r.t) - 1
        parts.append((t0 + r.t[:k], r.y[:k], r.yd[:k], r.ydd[:k], np.full(k, i)))
        y, yd = r.y[-1].copy(), r.yd[-1].copy()
        t0 += float(r.t[-1])
        if not last:
            switches.append(t0)
    t, Y, YD, YDD, seg = (np.concatenate(p) for p in zip(*parts, strict=True))
    return SequenceRollout(t, Y, YD, YDD, seg, switches, settled_at)
