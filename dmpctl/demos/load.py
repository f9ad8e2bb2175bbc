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

from dmpctl.demos import EULER, FORCES, POSITION, QUAT, WRENCH
from dmpctl.demos.taskspace import task_table
from dmpctl.dmp.lie import make_continuous
from dmpctl.errors import DataError
from dmpctl.io.resample import IDLE_TOL_M, IDLE_TOL_RAD, check_seconds, is_still, to_grid
from dmpctl.io.tables import csv_header as header_of
from dmpctl.io.tables import read_table
from dmpctl.scenario import RATE_HZ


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


def resample_uniform(df: pd.DataFrame, rate_hz: float = RATE_HZ, kind: str = "motion") -> pd.DataFrame:
    """All columns onto t = 0, 1/rate, ... by :func:`dmpctl.io.resample.to_grid`: the motion (and quaternion)
    columns by the cubic spline, the wrench columns linearly (``kind="force"``: every column so).

    Quaternion columns are made sign-continuous first and renormalised after.
    """
    t = df["t"].to_numpy() - df["t"].iloc[0]
    grid = np.arange(0.0, t[-1] + 1e-9, 1.0 / rate_hz)
    cols = [c for c in df.columns if c != "t"]
    values = df[cols].to_numpy(dtype=float, copy=True)  # pandas >= 3 hands out read-only views
    quat = [cols.index(q) for q in QUAT] if all(q in cols for q in QUAT) else []
    if quat:
        values[:, quat] = make_continuous(values[:, quat])
    measured = [k for k, c in enumerate(cols) if c in WRENCH or kind == "force"]
    moving = [k for k in range(len(cols)) if k not in measured]
    out = np.empty((len(grid), len(cols)))
    for part, how in ((moving, "motion"), (measured, "force")):
        if part:
            out[:, part] = to_grid(t, values[:, part], grid, how)
    if quat:
        out[:, quat] /= np.linalg.norm(out[:, quat], axis=1, keepdims=True)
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
    ``anyOf``) gets the other, computed as convert computes it (:func:`dmpctl.demos.taskspace.rotation_features`);
    the given columns are kept as they are. Quaternions must be unit quaternions (to 1e-3, as the fit's)."""
    from scipy.spatial.transform import Rotation

    from dmpctl.demos.taskspace import rotation_features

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


def load_raw_series(
    inputs: list[Path], kind: str = "motion"
) -> tuple[list[str], list[tuple[np.ndarray, np.ndarray]]]:
    """Raw CSVs (schemas/raw.schema.json) with the same columns: their names and (t from 0, values) each.

    A series not on the 100 Hz grid is put there as a ``kind`` signal (:func:`dmpctl.io.resample.to_grid`):
    ``"motion"`` for a trajectory, ``"force"`` (linear) for SPD matrices, which stay SPD.
    """
    tables = []
    for p in inputs:
        df = read_table(p, "raw")
        check_seconds(p, df["t"].to_numpy(), robot=False)  # any series: a slow one may be in seconds
        if not is_uniform(df["t"].to_numpy() - df["t"].iloc[0]):
            df = resample_uniform(df, kind=kind)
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


def load_kinematic_demos(inputs: list[Path], robot) -> list:
    """Task-space demonstrations with the same columns (forces in all of them or in none)."""
    demos = [load_demo(p, robot) for p in inputs]
    need = list(POSITION + QUAT + EULER)
    for d in demos:
        missing = [c for c in need if not d.has((c,))]
        if missing:
            raise DataError(d.path, f"missing column(s) {', '.join(missing)}")
    with_force = [d for d in demos if d.has(FORCES)]
    if with_force and len(with_force) < len(demos):
        without = next(d for d in demos if not d.has(FORCES))
        raise DataError(
            without.path, f"has no force columns (fx, fy, fz) but {with_force[0].path} has: record all "
            "demonstrations with the force sensor or none",
        )  # fmt: skip
    _refuse_all_still(demos, list(robot.joint_names))
    return demos


def _refuse_all_still(demos: list, joints: list[str]) -> None:
    """Demonstrations in which nothing moves (a recording started and stopped at rest) teach no motion."""

    def still(d) -> bool:
        q = d.values(joints) if d.has(joints) else None
        return is_still(q, None if q is not None else d.values(POSITION + QUAT))

    if demos and all(map(still, demos)):
        names = ", ".join(str(d.path) for d in demos[:4]) + (
            f" and {len(demos) - 4} more" if len(demos) > 4 else ""
        )
        raise DataError(
            demos[0].path,
            f"nothing moves in any demonstration ({names}): every joint (or the tool, without joints) stays "
            f"within {IDLE_TOL_RAD:g} rad ({IDLE_TOL_M * 1e3:g} mm) of its rest; nothing to learn",
        )


def branch_reference(demos, joint_names: list[str]) -> np.ndarray:
    """The demonstrations' configuration at their goals: its IK branch is the one every pose is solved on."""
    for d in demos:
        if not d.has(joint_names):
            raise DataError(
                d.path, "has no joint columns: --space joint needs joint positions (use --space task)"
            )
    return np.mean([d.values(joint_names)[-1] for d in demos], axis=0)
