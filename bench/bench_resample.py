"""Benchmark: which interpolant puts a demonstration on the 100 Hz grid (issue 19: one resampler, decided once).

Three candidates, on the two kinds of signal a demonstration carries:

- **motion**: an analytic joint motion (three sines, 0.2–1.2 Hz, 0.4 rad) stamped as a UR driver stamps it,
  125 Hz with ±1 ms jitter, resampled to 100 Hz. Rows: the largest position error against the analytic motion,
  and the largest error of the acceleration the DMP fit takes from the 100 Hz samples (second differences of
  the resampled motion against second differences of the exact motion at the same times, so the finite
  difference's own error cancels);
- **force at a contact edge**: a force that steps from 0 to 10 N between two samples (the peg touching the
  surface), sampled at 125 Hz, resampled to 100 Hz. Row: the overshoot beyond [0, 10] N;
- **cost**: a 10-minute demonstration (75,000 samples of 7 columns) onto the grid, best of 5.

The not-a-knot cubic spline (scipy ``CubicSpline``), PCHIP (``PchipInterpolator``) and linear (``np.interp``).
Run: ``.venv/bin/python bench/bench_resample.py``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline, PchipInterpolator

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dmpctl.io.resample import to_grid  # noqa: E402

RATE_IN_HZ = 125.0
RATE_OUT_HZ = 100.0
JITTER_S = 0.001
FREQS_HZ = (0.2, 0.7, 1.2)
AMPLITUDE_RAD = 0.4 / 3


def motion(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """q(t) and its second derivative, analytic."""
    w = 2 * np.pi * np.array(FREQS_HZ)
    q = AMPLITUDE_RAD * np.sin(np.outer(t, w) + 0.3).sum(axis=1)
    qdd = -(AMPLITUDE_RAD * w**2 * np.sin(np.outer(t, w) + 0.3)).sum(axis=1)
    return q, qdd


def candidates() -> dict:
    return {
        "cubic spline": lambda t, x, g: CubicSpline(t, x, axis=0, bc_type="not-a-knot")(g),
        "PCHIP": lambda t, x, g: PchipInterpolator(t, x, axis=0)(g),
        "linear": lambda t, x, g: np.stack([np.interp(g, t, x[:, i]) for i in range(x.shape[1])], axis=1),
    }


def jittered(duration: float, rng: np.random.Generator) -> np.ndarray:
    t = np.arange(0.0, duration + 1e-9, 1 / RATE_IN_HZ)
    t[1:-1] += rng.uniform(-JITTER_S, JITTER_S, len(t) - 2)
    return t


def run() -> list[dict]:
    rng = np.random.default_rng(0)
    t_in = jittered(10.0, rng)
    grid = np.arange(0.0, t_in[-1] + 1e-9, 1 / RATE_OUT_HZ)
    q_in = motion(t_in)[0][:, None]
    q_true = motion(grid)[0]
    dt = 1 / RATE_OUT_HZ
    second = lambda y: (y[2:] - 2 * y[1:-1] + y[:-2]) / dt**2  # noqa: E731

    t_f = np.arange(0.0, 2.0 + 1e-9, 1 / RATE_IN_HZ)
    f_in = np.where(t_f >= 1.0 + 0.3 / RATE_IN_HZ, 10.0, 0.0)[:, None]
    grid_f = np.arange(0.0, t_f[-1] + 1e-9, 1 / RATE_OUT_HZ)

    t_long = jittered(600.0, rng)
    x_long = np.column_stack([motion(t_long + k)[0] for k in range(7)])
    grid_long = np.arange(0.0, t_long[-1] + 1e-9, 1 / RATE_OUT_HZ)

    rows = []
    for name, interp in candidates().items():
        q = interp(t_in, q_in, grid)[:, 0]
        f = interp(t_f, f_in, grid_f)[:, 0]
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            interp(t_long, x_long, grid_long)
            times.append(time.perf_counter() - t0)
        rows += [
            {"name": f"{name}: motion, max position error", "value": float(np.abs(q - q_true).max()),
             "unit": "rad", "note": "125 Hz ±1 ms jitter -> 100 Hz; three sines 0.2-1.2 Hz, 0.4 rad"},
            {"name": f"{name}: motion, max acceleration error", "value":
             float(np.abs(second(q) - second(q_true)).max()), "unit": "rad/s²",
             "note": f"second differences at 100 Hz; peak q'' {np.abs(motion(grid)[1]).max():.3g} rad/s²"},
            {"name": f"{name}: force step, overshoot", "value": float(max(f.max() - 10.0, -f.min(), 0.0)),
             "unit": "N", "note": "0 -> 10 N between two 125 Hz samples, resampled to 100 Hz"},
            {"name": f"{name}: 10 min x 7 columns", "value": 1e3 * min(times), "unit": "ms",
             "note": "75,000 jittered 125 Hz samples onto the 100 Hz grid, best of 5"},
        ]  # fmt: skip
    # the function dmpctl uses: the spline for motion, linear for forces (io.resample.to_grid)
    chosen_q = to_grid(t_in, q_in, grid, "motion")[:, 0]
    chosen_f = to_grid(t_f, f_in, grid_f, "force")[:, 0]
    rows.append({"name": "dmpctl to_grid: motion error / force overshoot", "value":
                 float(np.abs(chosen_q - q_true).max()), "unit": "rad",
                 "note": f"force overshoot {max(chosen_f.max() - 10.0, -chosen_f.min(), 0.0):.3g} N"})  # fmt: skip
    return rows


if __name__ == "__main__":
    for r in run():
        print(f"{r['name']:<48} {r['value']:>11.4g} {r['unit']:<7} {r['note']}")
