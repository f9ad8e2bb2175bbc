"""How far a generated approach leaves the demonstrated approach carried to its hole, in all three axes.

The thesis saw its generated trajectories "become increasingly warped as the goal position gets further away"
(Fig. 4.7). The reference is the model's own trajectory to the taught hole (the demonstrated approach, as
learned), carried to hole k by translating it with ``target_k - taught hole``. Both share one time base, so
they are compared sample by sample over the window where the reference descends its last
:data:`APPROACH_WINDOW_M` to its goal (the slide over the surface and the insertion of the thesis set-up): the
largest horizontal distance and the signed vertical difference of largest size (negative: below the carried
approach, i.e. pressing into a surface the demonstration only touched).

A chain that keeps the approach's shape relative to the hole gives 0 in both: the task-space chain with
``--scaling none`` at holes of the taught height exactly (the position DMP is linear in its goal). A hole at
another height shows the attractor's lag, ``-dz (1 + w t) e^(-w t)`` at time ``t`` after the start,
``w = alpha_z / (2 tau)`` (the closed form of a critically damped transformation system, docs/design/mathematics.md, for the difference of two rollouts).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The last part of the demonstrated descent compared at every hole [m]: the thesis set-up's 30 mm insertion
#: and the 5 mm above the rim where the demonstrations slide over the surface to the hole.
APPROACH_WINDOW_M = 0.035


@dataclass(frozen=True)
class ApproachReference:
    """The demonstrated approach: the model's tool path ``p`` (T, 3) [m] to the taught ``hole`` (3,), and the
    first sample ``start`` of its last :data:`APPROACH_WINDOW_M` of descent."""

    p: np.ndarray
    hole: np.ndarray
    start: int

    @classmethod
    def from_path(
        cls, p: np.ndarray, hole: np.ndarray, window_m: float = APPROACH_WINDOW_M
    ) -> ApproachReference:
        """The reference of the tool path ``p`` (T, 3) aimed at ``hole``: its window begins after the last
        sample higher than ``window_m`` above the path's end."""
        p = np.asarray(p, dtype=float)
        above = np.flatnonzero(p[:, 2] > p[-1, 2] + window_m)
        start = int(above[-1]) + 1 if above.size else 0
        return cls(p, np.asarray(hole, dtype=float), min(start, len(p) - 1))

    def window(self, n: int) -> slice:
        """The samples of an ``n``-sample path compared with the reference (at least its last one)."""
        return slice(min(self.start, n - 1), n)

    def carried(self, targets: np.ndarray, n: int, width: int) -> np.ndarray:
        """(k, width, 3): the reference's window for ``n``-sample paths carried to each of ``targets`` (k, 3)."""
        ref = self.p[self.window(n)]
        if len(ref) < width:  # a reference shorter than the paths holds its last, settled sample
            ref = np.concatenate([ref, np.repeat(self.p[-1:], width - len(ref), axis=0)])
        return ref[None] + (np.asarray(targets, dtype=float).reshape(-1, 3) - self.hole)[:, None, :]

    def deviation_curve(self, tail: np.ndarray, target: np.ndarray, n: int) -> np.ndarray:
        """(W,) one path's height minus the carried approach over the window [m] (``tail`` (W, 3))."""
        return tail[:, 2] - self.carried(target, n, len(tail))[0, :, 2]

    def deviation(self, tail: np.ndarray, targets: np.ndarray, n: int) -> np.ndarray:
        """(k, 2): largest horizontal distance and signed vertical difference of largest size [m] of each path.

        ``tail`` (k, W, 3): the tool points of samples :meth:`window` ``(n)`` of k paths of ``n`` samples
        each, on the reference's time base; ``targets`` (k, 3): the points the paths aim at.
        """
        d = tail - self.carried(targets, n, tail.shape[1])
        horizontal = np.linalg.norm(d[:, :, :2], axis=2).max(axis=1)
        dz = d[:, :, 2]
        vertical = dz[np.arange(len(dz)), np.abs(dz).argmax(axis=1)]
        return np.column_stack([horizontal, vertical])
