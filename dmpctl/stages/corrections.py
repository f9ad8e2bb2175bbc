"""A correction field over the workspace from what search and ILC found: ``generate --corrections RUNS``.

Every successful search or ILC episode measured where its hole really is relative to its plan: the command's
offset from the plan along the time index (the search displacement, the admittance's lateral and depth
corrections, ILC's learned term). That is the local position error of the cell — the calibration error of
the arm, the demonstration's own off-axis descent, the hole-position estimate — and it is smooth over the
workspace. Each episode's correction profile ``c(s)`` is shaped as ILC shapes what it learns
(:func:`dmpctl.control.strategies.ilc.anticipate`: centred in the bore, in place before the contact, Q
low-passed, lateral, and in z the seat's height inside the bore); of an ILC run, the term it learned last is taken as it is. A field is fitted over
the holes' positions.

Model: affine in the hole's position, per time sample and axis, by least squares,

    c(s; x, y) = a(s) x + b(s) y + d(s).

Why affine: a kinematic calibration error shifts the tool by an amount that changes smoothly with the
configuration, to first order linearly in the displacement from the taught hole (where it vanishes: the
demonstrations were made there); the constant ``d`` carries what every hole shares (the demonstration's
off-axis descent, the sensor's mounting). Eight holes on one circle give 8 equations for 3 unknowns per
axis and time: 5 left to estimate the scatter. A quadratic model would leave 2, and a Gaussian process's
length scale cannot be learned from one circle; both would follow the per-hole noise (where inside the
0.9 mm clearance an episode ended, the 0.2 mm hole-estimate error), which no field can predict.

Uncertainty: the residual standard deviation ``sigma(s)`` per axis, and for a new hole the prediction
interval ``sigma sqrt(1 + x~^T (X^T X)^-1 x~)`` (``x~ = (x, y, 1)``), which grows away from the measured
holes (extrapolation). generate records both per hole in the manifest.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dmpctl.errors import DataError

#: Strategies whose episodes measure the hole's position (the others do not touch it deliberately).
MEASURING = ("search", "ilc")
#: Fewest measured holes of a fit: 3 parameters per axis and at least one more to see the scatter.
MIN_HOLES = 4


@dataclass(frozen=True)
class Measurement:
    """One episode's correction profile: hole id and position (base x, y [m]), time index grid and c (T, 3)."""

    hole_id: int
    xy: np.ndarray
    t: np.ndarray
    c: np.ndarray
    source: str


@dataclass(frozen=True)
class CorrectionField:
    """The fitted field (module docstring): ``coef`` (T, 3 params, 3 axes), ``sigma`` (T, 3) [m],
    ``cov`` = (X^T X)^-1 (3, 3), on the time index grid ``t``, from ``holes`` (id, x, y)."""

    t: np.ndarray
    coef: np.ndarray
    sigma: np.ndarray
    cov: np.ndarray
    holes: tuple[tuple[int, float, float], ...]

    def predict(self, xy: np.ndarray, t: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(c (T, 3), prediction standard deviation (T, 3)) [m] at hole position ``xy``, on ``t`` (default:
        the field's grid; beyond its end the last value holds)."""
        x = np.array([float(xy[0]), float(xy[1]), 1.0])
        c = np.einsum("p,tpa->ta", x, self.coef)
        sd = self.sigma * np.sqrt(1.0 + x @ self.cov @ x)
        if t is None:
            return c, sd
        return _on(t, self.t, c), _on(t, self.t, sd)

    def summary(self) -> dict[str, Any]:
        return {
            "model": "affine in the hole position (x, y, 1) per time sample and axis, least squares",
            "holes": [{"hole_id": h, "x": x, "y": y} for h, x, y in self.holes],
            "residual_sd_mm": [1000.0 * float(v) for v in self.sigma.max(axis=0)],
        }


def _on(t: np.ndarray, grid: np.ndarray, values: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(t, grid, values[:, k]) for k in range(values.shape[1])])


def measurements(run_dirs: Sequence[str | Path]) -> list[Measurement]:
    """The correction profile of every hole whose last search/ILC episode in ``run_dirs`` succeeded."""
    from dmpctl.control.loop import PHASE_INSERT, PHASE_SEARCH
    from dmpctl.control.strategies.ilc import IlcSettings, fade_in, learnable, q_filter
    from dmpctl.io.execlog import ExecLog, find_execlogs, read_execlog

    last: dict[tuple[str, int], ExecLog] = {}
    for path in find_execlogs(run_dirs):
        log = read_execlog(path)
        if log.strategy not in MEASURING:
            continue
        key = (log.strategy, log.hole.hole_id)
        if key not in last or log.iteration > last[key].iteration:
            last[key] = log
    settings = IlcSettings()
    out: dict[int, Measurement] = {}
    for (_strategy, hole), log in sorted(last.items(), key=lambda kv: (kv[0][1], kv[0][0] != "ilc")):
        if not log.success or log.tick_log is None or hole in out:  # ILC's last attempt first, then search
            continue
        xy = np.array([log.hole.x, log.hole.y])
        learned = (log.strategy_result.get("learning") or {}).get("c_profile")
        if learned is not None:  # ILC: its own learned term (shaped like below, and averaged over attempts)
            t_l, c_l = np.asarray(learned["t"], dtype=float), np.asarray(learned["c_m"], dtype=float)
            out[hole] = Measurement(hole, xy, t_l, c_l, str(log.path))
            continue
        df = log.ticks()
        phase, s = df["phase"].to_numpy(), df["s"].to_numpy()
        offset = df[["offset_x", "offset_y", "offset_z"]].to_numpy()
        moving = phase > 0
        dt = float(np.median(np.diff(df["t"].to_numpy())))
        t = np.arange(0.0, float(s[moving].max()) + 0.5 * dt, dt)
        # the last tick at every time index (the search held the index: where the hole was found counts)
        rev = s[moving][::-1]
        _, first = np.unique(rev, return_index=True)
        idx = np.sort(len(rev) - 1 - first)
        dx = _on(t, s[moving][idx], offset[moving][idx])
        s_contact = float(s[phase == PHASE_SEARCH][0]) if (phase == PHASE_SEARCH).any() else None
        s_entry = float(s[phase == PHASE_INSERT][0]) if (phase == PHASE_INSERT).any() else None
        push = log.strategy_result.get("entry_push_xy_m")
        # what ILC learns (see there): lateral, and upwards in z inside the bore (the seat's height)
        e = learnable(t, dx, dx, s_contact, s_entry, settings, None if push is None else np.asarray(push))
        c = fade_in(
            t, q_filter(e, dt, settings.q_cutoff_hz, settings.q_order), min(settings.fade_s, 0.25 * t[-1])
        )
        out[hole] = Measurement(hole, xy, t, c, str(log.path))
    return list(out.values())


def fit(found: Sequence[Measurement], where: Path | str = "") -> CorrectionField:
    """The affine field through the measurements (DataError naming ``where`` with fewer than MIN_HOLES)."""
    if len(found) < MIN_HOLES:
        raise DataError(
            Path(where) if where else Path("."),
            f"{len(found)} successful search/ILC episode(s); a correction field needs at least {MIN_HOLES} holes",
        )
    T = max(len(m.t) for m in found)
    grid = next(m.t for m in found if len(m.t) == T)
    X = np.array([[m.xy[0], m.xy[1], 1.0] for m in found])
    if np.linalg.matrix_rank(X) < 3:
        raise DataError(
            Path(where) if where else Path("."), "the measured holes lie on a line: no field in x and y"
        )
    Y = np.stack([_on(grid, m.t, m.c) for m in found])  # (H, T, 3)
    cov = np.linalg.inv(X.T @ X)
    coef = np.einsum("pq,hq,hta->tpa", cov, X, Y)  # least squares per time sample and axis
    resid = Y - np.einsum("hp,tpa->hta", X, coef)
    dof = max(1, len(found) - 3)
    sigma = np.sqrt((resid**2).sum(axis=0) / dof)
    holes = tuple((m.hole_id, float(m.xy[0]), float(m.xy[1])) for m in found)
    return CorrectionField(grid, coef, sigma, cov, holes)


def load(run_dirs: Sequence[str | Path]) -> CorrectionField:
    """The field of ``run_dirs`` (what ``generate --corrections`` calls)."""
    return fit(measurements(run_dirs), run_dirs[0] if run_dirs else "")


def corrected_chunks(
    plan: Any, holes: Any, robot: Any, field: CorrectionField, report: dict[int, dict]
) -> Any:
    """``plan.chunks`` with every hole's trajectory moved by the field's correction at its position; the
    correction and its uncertainty at the goal go into ``report[hole index]``."""
    from dmpctl.control.plan import JointTrajectory
    from dmpctl.control.strategies.hybrid import CartesianMap, HybridSettings

    st = HybridSettings()
    positions = holes.positions

    def chunks():
        for idx, Q, Qd in plan.chunks():
            Q, Qd = Q.copy(), Qd.copy()
            for k, i in enumerate(idx):
                c, sd = field.predict(positions[i][:2], plan.t)
                cmap = CartesianMap(robot, JointTrajectory(plan.t, Q[k], Qd[k]), st.dls_damping, st.refine)
                Q[k], Qd[k] = cmap.moved(c)
                report[int(i)] = {
                    "correction_mm": [1000.0 * float(v) for v in c[-1]],
                    "correction_sd_mm": [1000.0 * float(v) for v in sd[-1]],
                }
            yield idx, Q, Qd

    return chunks
