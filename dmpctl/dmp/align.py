"""Time alignment of demonstrations: cubic stretching to a common length, and dynamic time warping (DTW).

The thesis averages several demonstrations after *stretching* each to a common length on normalised time
``t/tau``: enough when the demonstrations differ in duration but share their pacing. When the pacing differs
(one person pauses longer above the hole, another hurries the transport), stretching averages misaligned
features and blurs them; DTW (Sakoe & Chiba 1978) finds the monotone matching of samples that minimises the
summed distance, so features are averaged with their counterparts.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from dmpctl.dmp.errors import DMPError


def stretch(t: np.ndarray, y: np.ndarray, n: int) -> np.ndarray:
    """Resample ``y`` (T, ...) given at times ``t`` onto ``n`` points equally spaced in normalised time
    ``(t - t0)/tau`` by a cubic spline (not-a-knot), the thesis's stretching to a common length."""
    t = np.asarray(t, dtype=float)
    s = (t - t[0]) / (t[-1] - t[0])
    grid = np.linspace(0.0, 1.0, int(n))
    out = CubicSpline(s, np.asarray(y, dtype=float), axis=0)(grid)
    out[0], out[-1] = y[0], y[-1]  # the ends exactly, not to spline rounding
    return out


def znormalise(ys: list[np.ndarray]) -> list[np.ndarray]:
    """Sequences (T_i, D) to zero mean and unit standard deviation per column, with the statistics *pooled*
    over all sequences, so that DTW weighs DOFs of different units and ranges alike (constant columns
    become 0).

    Pooled, not per sequence: the time average of a movement depends on its pacing (a demonstration that
    lingers near its goal has a mean nearer the goal), so per-sequence statistics would shift the values of
    two time-warped copies of the same movement apart and DTW would match the wrong samples - measured on
    warped copies, 100 samples off.
    """
    ys = [np.asarray(y, dtype=float).reshape(len(y), -1) for y in ys]
    stacked = np.concatenate(ys, axis=0)
    mu = stacked.mean(axis=0)
    sd = stacked.std(axis=0)
    live = sd > 1e-12 * np.maximum(1.0, np.abs(mu))
    out = []
    for y in ys:
        z = np.zeros_like(y)
        z[:, live] = (y[:, live] - mu[live]) / sd[live]
        out.append(z)
    return out


def dtw_path(a: np.ndarray, b: np.ndarray, band: float | None = None) -> np.ndarray:
    """Optimal DTW alignment of sequences ``a`` (Ta, F) and ``b`` (Tb, F): the (P, 2) path of index pairs
    ``(i, j)`` from (0, 0) to (Ta-1, Tb-1), steps (1, 0), (0, 1), (1, 1), cost the summed squared distance.

    O(Ta Tb) time, computed one anti-diagonal ``i + j = k`` at a time: every cell of a diagonal depends only
    on the two previous diagonals, so each diagonal is one vectorised update. Memory: O(Ta + Tb) floats for
    the costs, and (Ta + Tb) x Ta bytes of back-pointers. ``band``: Sakoe-Chiba window, a cell is allowed only
    if ``|i/(Ta-1) - j/(Tb-1)| <= band`` (normalised, so it follows the diagonal of unequal lengths). Ties
    prefer the diagonal step.
    """
    a = np.asarray(a, dtype=float).reshape(len(a), -1)
    b = np.asarray(b, dtype=float).reshape(len(b), -1)
    ta, tb = len(a), len(b)
    if ta < 1 or tb < 1:
        raise DMPError("DTW needs two non-empty sequences")
    inf = np.inf
    # accumulated cost on diagonal k, stored at position i + 1 (position 0 is the out-of-grid row i = -1)
    prev2 = np.full(ta + 1, inf)
    prev1 = np.full(ta + 1, inf)
    back = np.zeros((ta + tb - 1, ta), dtype=np.int8)  # 0 diagonal, 1 from (i-1, j), 2 from (i, j-1)
    for k in range(ta + tb - 1):
        lo, hi = max(0, k - tb + 1), min(ta - 1, k)  # i range of the diagonal, j = k - i
        if band is not None and ta > 1 and tb > 1:  # only the cells inside the window are visited
            c = 1.0 / (ta - 1) + 1.0 / (tb - 1)
            lo = max(lo, int(np.ceil((k / (tb - 1) - band) / c - 1e-9)))
            hi = min(hi, int(np.floor((k / (tb - 1) + band) / c + 1e-9)))
        cur = np.full(ta + 1, inf)
        if lo > hi:
            prev2, prev1 = prev1, cur
            continue
        diff = a[lo : hi + 1] - b[k - hi : k - lo + 1][::-1]
        cost = np.einsum("ij,ij->i", diff, diff)
        if band is not None:
            i = np.arange(lo, hi + 1)
            cost[np.abs(i / max(ta - 1, 1) - (k - i) / max(tb - 1, 1)) > band] = inf
        if k == 0:
            cur[1] = cost[0]
        else:
            diag, up, left = prev2[lo : hi + 1], prev1[lo : hi + 1], prev1[lo + 1 : hi + 2]
            best = np.minimum(diag, np.minimum(up, left))
            cur[lo + 1 : hi + 2] = cost + best
            # ties go to the diagonal, then to the step in the first sequence
            back[k, lo : hi + 1] = np.where(diag == best, 0, np.where(up == best, 1, 2))
        prev2, prev1 = prev1, cur
    if not np.isfinite(prev1[ta]):
        raise DMPError(f"no DTW path within band={band}")
    path = [(ta - 1, tb - 1)]
    i, j = ta - 1, tb - 1
    while i > 0 or j > 0:
        c = back[i + j, i]
        if c == 0:
            i, j = i - 1, j - 1
        elif c == 1:
            i -= 1
        else:
            j -= 1
        path.append((i, j))
    return np.asarray(path[::-1], dtype=int)


def matched_index(path: np.ndarray, n_ref: int) -> np.ndarray:
    """For each reference index ``j`` (the path's second column), the mean of the other sequence's indices
    matched to it: a non-decreasing, fractional time map from the reference to the other sequence, pinned to
    the ends (DTW's boundary condition)."""
    ref = path[:, 1]
    other = path[:, 0].astype(float)
    total = np.bincount(ref, weights=other, minlength=n_ref)
    count = np.bincount(ref, minlength=n_ref)
    k = total / count
    k[0], k[-1] = 0.0, float(path[-1, 0])
    return k


def smooth_monotone(k: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing of a non-decreasing time map that keeps it non-decreasing and keeps its ends.

    A DTW time map is a staircase (half-sample jumps), and differentiating a trajectory re-timed by a
    staircase gives spikes. The map is padded by point reflection through its end points (a non-decreasing
    sequence stays non-decreasing) and convolved with a non-negative symmetric kernel (which preserves
    monotonicity, and the end values exactly by the symmetry of the padding).
    """
    from scipy.ndimage import convolve1d  # DTW alignment only (0.03-0.06 s to import for every fit)

    k = np.asarray(k, dtype=float)
    if sigma <= 0 or len(k) < 3:
        return k.copy()
    r = int(np.ceil(3.0 * sigma))
    r = min(r, len(k) - 1)
    x = np.arange(-r, r + 1, dtype=float)
    ker = np.exp(-0.5 * (x / sigma) ** 2)
    ker /= ker.sum()
    left = 2.0 * k[0] - k[1 : r + 1][::-1]
    right = 2.0 * k[-1] - k[-r - 1 : -1][::-1]
    padded = np.concatenate([left, k, right])
    out = convolve1d(padded, ker, mode="nearest")[r:-r]
    out[0], out[-1] = k[0], k[-1]
    return np.maximum.accumulate(out)  # rounding must not break monotonicity
