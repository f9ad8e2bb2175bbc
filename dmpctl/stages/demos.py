"""Load demonstrations for fitting: task-space CSVs (convert's output) or demonstration CSVs (joints + wrench),
and the raw CSVs of ``--space raw``/``spd``.

Whatever the input, a demonstration becomes a uniform 100 Hz task-space table from t = 0 (with joint columns
where the source had joints, and force columns where it had a force sensor), so every fit sees the same thing.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from dmpctl.dmp.lie import make_continuous
from dmpctl.errors import DataError
from dmpctl.io.tables import csv_header as header_of
from dmpctl.io.tables import read_table
from dmpctl.scenario import MAX_DEMO_SECONDS, RATE_HZ
from dmpctl.stages.taskspace import task_table

QUAT = ("qw", "qx", "qy", "qz")
EULER = ("rx", "ry", "rz")
WRENCH = ("fx", "fy", "fz", "tx", "ty", "tz")
#: Longest median sample interval of a robot's demonstration [s] (a UR driver 125 Hz, motion capture 100+ Hz).
MAX_ROBOT_SAMPLE_S = 0.5


@dataclass
class Demo:
    """One demonstration on a uniform 100 Hz grid."""

    path: Path
    table: pd.DataFrame

    @property
    def t(self) -> np.ndarray:
        return self.table["t"].to_numpy()

    def values(self, columns: tuple[str, ...] | list[str]) -> np.ndarray:
        return self.table[list(columns)].to_numpy()

    def has(self, columns: tuple[str, ...] | list[str]) -> bool:
        return all(c in self.table.columns for c in columns)


def is_uniform(t: np.ndarray, rate_hz: float = RATE_HZ) -> bool:
    dt = 1.0 / rate_hz
    return abs(t[0]) < 1e-9 and np.allclose(np.diff(t), dt, rtol=0, atol=1e-6)


def _unit_hint(step: float) -> str:
    """What a sample interval of ``step`` "seconds" says about the time column's real unit (a recorder samples
    at 0.1 Hz to 100 kHz: in ms that is at most 1e4, in ns at least 1e4)."""
    if step > 1e4:
        return " (nanoseconds? divide by 1e9)"
    return " (milliseconds? divide by 1e3)" if step > MAX_ROBOT_SAMPLE_S else ""


def check_seconds(path: Path, t: np.ndarray, robot: bool = True) -> None:
    """Refuse a time column that cannot be seconds of one demonstration: it spans more than an hour, or (a
    robot's demonstration, recorded at tens of Hz or more) it has fewer than 1 / MAX_ROBOT_SAMPLE_S samples
    a second."""
    step = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    if robot and step > MAX_ROBOT_SAMPLE_S:
        raise DataError(
            path,
            f"one sample every {step:.3g} s: a robot's demonstration is recorded at tens of Hz or more, t must "
            f"be in seconds{_unit_hint(step)}",
            column="t",
        )
    span = float(t[-1] - t[0])
    if span > MAX_DEMO_SECONDS:
        mean_step = span / (len(t) - 1)
        raise DataError(
            path,
            f"t spans {span:.4g} s over {len(t)} samples (one every {mean_step:.3g} s), longer than the "
            f"{MAX_DEMO_SECONDS:g} s a demonstration may last: t must be in seconds{_unit_hint(mean_step)}",
            column="t",
        )


def resample_uniform(df: pd.DataFrame, rate_hz: float = RATE_HZ) -> pd.DataFrame:
    """All columns onto t = 0, 1/rate, ... by shape-preserving cubic (PCHIP) interpolation.

    PCHIP does not overshoot at the corners a resting hand makes (a cubic spline would ring), and it is
    C1, so velocities stay continuous. Quaternion columns are made sign-continuous first and renormalised.
    """
    from scipy.interpolate import PchipInterpolator

    t = df["t"].to_numpy() - df["t"].iloc[0]
    grid = np.arange(0.0, t[-1] + 1e-9, 1.0 / rate_hz)
    cols = [c for c in df.columns if c != "t"]
    values = df[cols].to_numpy(dtype=float, copy=True)  # pandas >= 3 hands out read-only views
    if all(q in cols for q in QUAT):
        idx = [cols.index(q) for q in QUAT]
        values[:, idx] = make_continuous(values[:, idx])
    out = PchipInterpolator(t, values, axis=0)(grid)
    if all(q in cols for q in QUAT):
        idx = [cols.index(q) for q in QUAT]
        out[:, idx] /= np.linalg.norm(out[:, idx], axis=1, keepdims=True)
    res = pd.DataFrame(out, columns=cols)
    res.insert(0, "t", grid)
    return res


def load_demo(path: Path, robot=None) -> Demo:
    """A task-space CSV as it is, or a demonstration CSV turned into one by forward kinematics."""
    path = Path(path)
    cols = header_of(path)
    if "x" in cols:
        df = with_both_orientations(path, read_table(path, "taskspace"))
        check_seconds(path, df["t"].to_numpy())
        if not is_uniform(df["t"].to_numpy()):
            df = resample_uniform(df)
    elif any(c in cols for c in ("shoulder_pan_joint", "fx")) or robot is not None:
        if robot is None:
            raise DataError(path, "a joint-space demonstration needs a robot model")
        df = read_table(path, "demonstration")
        check_seconds(path, df["t"].to_numpy())
        if not is_uniform(df["t"].to_numpy()):
            df = resample_uniform(df)
        q = df[list(robot.joint_names)].to_numpy()
        df = task_table(robot, df["t"].to_numpy(), q, wrench_of(df, path), "sensor")
    else:
        raise DataError(
            path, "neither a task-space CSV (x, y, z, ...) nor a demonstration CSV (joints, wrench)"
        )
    return Demo(path=path, table=df)


def with_both_orientations(path: Path, df: pd.DataFrame) -> pd.DataFrame:
    """A task-space table that gives its orientation one way (quaternion or XYZ Euler angles, the schema's
    ``anyOf``) gets the other, computed as convert computes it (:func:`dmpctl.stages.taskspace.rotation_features`);
    the given columns are kept as they are. Quaternions must be unit quaternions (to 1e-3, as the fit's)."""
    from scipy.spatial.transform import Rotation

    from dmpctl.stages.taskspace import rotation_features

    has_quat, has_euler = all(c in df for c in QUAT), all(c in df for c in EULER)
    if has_quat:
        norm = np.linalg.norm(df[list(QUAT)].to_numpy(), axis=1)
        bad = np.flatnonzero(np.abs(norm - 1.0) > 1e-3)
        if len(bad):
            raise DataError(
                path, f"quaternion norm {norm[bad[0]]:.6g} is not 1", row=int(bad[0]) + 2, column="qw"
            )
    if has_quat and has_euler:
        return df
    if has_quat:
        rot = Rotation.from_quat(df[list(QUAT)].to_numpy(), scalar_first=True)
    else:
        rot = Rotation.from_euler("xyz", df[list(EULER)].to_numpy())
    quat, euler = rotation_features(rot.as_matrix())
    df = df.copy()
    for names, values in ((QUAT, quat), (EULER, euler)):
        if not all(c in df for c in names):
            at = df.columns.get_loc("z") + 1 if names == QUAT else df.columns.get_loc("qz") + 1
            for k, c in enumerate(names):
                df.insert(at + k, c, values[:, k])
    return df


def load_raw_series(inputs: list[Path]) -> tuple[list[str], list[tuple[np.ndarray, np.ndarray]]]:
    """Raw CSVs (schemas/raw.schema.json) with the same columns: their names and (t from 0, values) each."""
    tables = []
    for p in inputs:
        df = read_table(p, "raw")
        check_seconds(p, df["t"].to_numpy(), robot=False)  # any series: a slow one may be in seconds
        if not is_uniform(df["t"].to_numpy() - df["t"].iloc[0]):
            df = resample_uniform(df)
        tables.append((p, df))
    names = [c for c in tables[0][1].columns if c != "t"]
    for p, df in tables[1:]:
        other = [c for c in df.columns if c != "t"]
        if other != names:
            raise DataError(p, f"columns {other} differ from {names} of {tables[0][0]}")
    return names, [(df["t"].to_numpy() - df["t"].iloc[0], df[names].to_numpy()) for _, df in tables]


def wrench_of(df: pd.DataFrame, path: Path) -> np.ndarray | None:
    """The six wrench columns of a demonstration CSV, or None when it has none (no force sensor)."""
    have = [c for c in WRENCH if c in df]
    if not have:
        return None
    if len(have) < len(WRENCH):
        missing = ", ".join(c for c in WRENCH if c not in df)
        raise DataError(path, f"missing wrench column(s) {missing}: a demonstration has all six or none")
    return df[list(WRENCH)].to_numpy()
