"""What `generate` writes and how every driver reads it back: the manifest and the per-hole joint trajectories.

Two layouts of the trajectories, named by the manifest's ``trajectory_format``:

* ``csv`` (default): one ``hole_<id>.csv`` per hole (``schemas/trajectory.schema.json``): ``t``, the joints,
  ``<joint>_vel``.
* ``npz``: one ``trajectories.npz`` for the whole grid (``schemas/trajectories.schema.json``), uncompressed:
  ``t`` (T,), ``hole_id`` (K,), ``columns`` (2n,) and ``trajectory`` (K, T, 2n) float64 with the same
  columns as a CSV (joints, then their velocities). Written hole chunk by hole chunk (bounded memory) and read
  through a memory map, so a 10,000-hole grid is never held in memory at once.

Every robot path (simulation, RTDE streaming, ROS export) reads its trajectories through here, and every
reader checks them against the manifest (time step, hole ids, columns).
"""

from __future__ import annotations

import functools
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

import numpy as np

from dmpctl.errors import DataError
from dmpctl.io.schema import load_schema, read_json
from dmpctl.scenario import UR_JOINTS

if TYPE_CHECKING:
    import zipfile  # imported where an NPZ is written or read: CSV grids do without it

FORMATS = ("csv", "npz")
NPZ_FILE = "trajectories.npz"


@dataclass
class HolePlan:
    """One hole's trajectory as read, and (once the rate is known) as it will be streamed."""

    hole_id: int
    path: Path
    t: np.ndarray
    Q: np.ndarray
    Qd: np.ndarray
    problems: list[str] = field(default_factory=list)
    t_s: np.ndarray | None = None
    Q_s: np.ndarray | None = None
    Qd_s: np.ndarray | None = None


def trajectory_columns(names: Iterable[str]) -> list[str]:
    """The columns after ``t``: the joints, then their velocities (CSV and NPZ alike)."""
    names = list(names)
    return names + [f"{n}_vel" for n in names]


# ---------------------------------------------------------------------------------------------- writing
def hole_csv(t: np.ndarray, Q: np.ndarray, Qd: np.ndarray, names: list[str]) -> bytes:
    """One hole's ``hole_<id>.csv`` (schemas/trajectory.schema.json): t, joints, joint velocities."""
    from dmpctl.io.tables import csv_bytes

    return csv_bytes(["t", *trajectory_columns(names)], [t, *Q.T, *Qd.T], "trajectory")


class NpzTrajectoryWriter:
    """Streams (k, T, 2n) chunks of trajectories into ``trajectories.npz`` without holding the grid.

    The chunks go to a raw scratch file first (the .npy header needs the final hole count, known only once
    every hole has passed its limit checks); :meth:`close` writes the archive and removes the scratch file.
    """

    def __init__(self, directory: Path, t: np.ndarray, names: list[str]) -> None:
        self.path = Path(directory) / NPZ_FILE
        self.t = np.asarray(t, dtype=np.float64)
        self.columns = trajectory_columns(names)
        self.hole_ids: list[int] = []
        self._raw_path = Path(directory) / f".{NPZ_FILE}.raw"
        self._raw: BinaryIO = self._raw_path.open("wb")

    def add(self, hole_ids: Iterable[int], Q: np.ndarray, Qd: np.ndarray) -> None:
        """Holes ``hole_ids`` with positions and velocities (k, T, n)."""
        block = np.ascontiguousarray(np.concatenate([Q, Qd], axis=2), dtype="<f8")
        if block.shape[1:] != (len(self.t), len(self.columns)):
            raise ValueError(f"chunk of shape {block.shape} for {len(self.t)} samples x {len(self.columns)}")
        self._raw.write(block.tobytes())
        self.hole_ids += [int(h) for h in hole_ids]

    def close(self) -> Path:
        import zipfile

        self._raw.close()
        shape = (len(self.hole_ids), len(self.t), len(self.columns))
        try:
            with zipfile.ZipFile(self.path, "w", zipfile.ZIP_STORED, allowZip64=True) as zf:
                _write_member(zf, "t", self.t)
                _write_member(zf, "hole_id", np.asarray(self.hole_ids, dtype="<i8"))
                _write_member(zf, "columns", np.asarray(self.columns, dtype=str))
                with zf.open("trajectory.npy", "w", force_zip64=True) as fh, self._raw_path.open("rb") as raw:
                    header = {"descr": "<f8", "fortran_order": False, "shape": shape}
                    np.lib.format.write_array_header_2_0(fh, header)
                    while block := raw.read(1 << 24):
                        fh.write(block)
        finally:
            self._raw_path.unlink(missing_ok=True)
        return self.path


def _write_member(zf: zipfile.ZipFile, name: str, array: np.ndarray) -> None:
    with zf.open(f"{name}.npy", "w", force_zip64=True) as fh:
        np.lib.format.write_array(fh, array, allow_pickle=False)


# ---------------------------------------------------------------------------------------------- reading
def read_manifest(traj_dir: Path) -> dict[str, Any]:
    """The generate manifest, validated against ``schemas/manifest.schema.json``."""
    path = traj_dir / "manifest.json"
    manifest = read_json(path, "manifest")
    names = manifest.get("joint_names", list(UR_JOINTS))
    if list(names) != list(UR_JOINTS):
        raise DataError(path, f"joint_names {names} are not the UR joints in chain order {list(UR_JOINTS)}")
    if not manifest["trajectories"]:
        raise DataError(path, "lists no trajectories (every hole was refused or unreachable?)")
    return manifest


def approach(entry: dict[str, Any]) -> tuple[float, float] | None:
    """A manifest entry's approach deviation (horizontal, vertical) [m] from the demonstrated approach carried
    to its hole (``generate``'s, :mod:`dmpctl.models.approach`); None for a manifest written before it."""
    if "approach_horizontal_m" not in entry or "approach_vertical_m" not in entry:
        return None
    return float(entry["approach_horizontal_m"]), float(entry["approach_vertical_m"])


def select_holes(
    traj_dir: Path, manifest: dict[str, Any], holes: Iterable[int] | None
) -> list[dict[str, Any]]:
    """The manifest entries of the selected holes, in the order asked (all generated ones if ``holes`` is None)."""
    entries = {int(e["hole_id"]): e for e in manifest["trajectories"]}
    if holes is None:
        return list(entries.values())
    selected = [int(h) for h in holes]
    unknown = [h for h in selected if h not in entries]
    if unknown:
        raise DataError(
            traj_dir / "manifest.json", f"hole(s) {unknown} not generated; available: {sorted(entries)}"
        )
    return [entries[h] for h in selected]


def read_trajectory(
    traj_dir: str | Path, entry: dict[str, Any], dt: float
) -> tuple[Path, np.ndarray, np.ndarray, np.ndarray]:
    """One manifest entry's trajectory: (file, t from 0, Q, Qd), checked against the manifest's ``dt``."""
    path = Path(traj_dir) / entry["file"]
    t, Q, Qd = read_hole(path, int(entry["hole_id"]))
    row = None if path.suffix == ".npz" else 3  # CSV: the header is line 1, step i ends on line i + 3
    steps = np.diff(t)
    if np.abs(steps - dt).max() > 1e-6:
        i = int(np.argmax(np.abs(steps - dt)))
        raise DataError(path, f"time step {steps[i]:g} s, manifest says dt = {dt:g} s",
                        row=None if row is None else i + row, column="t")  # fmt: skip
    return path, t, Q, Qd


def read_hole(path: str | Path, hole_id: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hole ``hole_id``'s trajectory from its file (a hole CSV or trajectories.npz): t from 0, Q, Qd (T, 6)."""
    path = Path(path)
    names = list(UR_JOINTS)
    if path.suffix == ".npz":
        t, Q, Qd = _npz(path).hole(int(hole_id), names)
    else:
        from dmpctl.io.tables import read_table

        df = read_table(path, "trajectory")
        t = df["t"].to_numpy()
        Q, Qd = df[names].to_numpy(), df[[f"{j}_vel" for j in names]].to_numpy()
    return t - t[0], Q, Qd


def read_force(traj_dir: Path, manifest: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """The force profile the manifest names: (t from 0, F (T, 3) base-frame fx, fy, fz [N])."""
    name = manifest.get("force_profile")
    if not name:
        raise DataError(
            traj_dir / "manifest.json",
            "no force profile (a model learned without a force sensor): force control needs one; "
            "use --strategy positional",
        )
    from dmpctl.io.tables import read_table

    df = read_table(traj_dir / name, "force")
    t = df["t"].to_numpy()
    return t - t[0], df[["fx", "fy", "fz"]].to_numpy()


def read_plans(traj_dir: str | Path, holes: Iterable[int] | None = None) -> list[HolePlan]:
    """Read the selected holes' trajectories (all holes of the manifest if ``holes`` is None)."""
    traj_dir = Path(traj_dir)
    manifest = read_manifest(traj_dir)
    plans = []
    for entry in select_holes(traj_dir, manifest, holes):
        path, t, Q, Qd = read_trajectory(traj_dir, entry, float(manifest["dt"]))
        plans.append(HolePlan(int(entry["hole_id"]), path, t, Q, Qd))
    return plans


@dataclass
class _Npz:
    """``trajectories.npz`` checked against its schema, the trajectories memory-mapped (no copy of the grid)."""

    path: Path
    t: np.ndarray
    index: dict[int, int]
    columns: list[str]
    trajectory: np.ndarray  # (K, T, 2n) memmap

    def hole(self, hole_id: int, names: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if hole_id not in self.index:
            raise DataError(self.path, f"has no trajectory of hole {hole_id} (the manifest lists it)")
        want = trajectory_columns(names)
        if self.columns != want:
            raise DataError(self.path, f"columns {self.columns} are not {want}")
        block = np.array(self.trajectory[self.index[hole_id]])
        if not np.isfinite(block).all():
            raise DataError(self.path, f"hole {hole_id}: non-finite value")
        n = len(names)
        return self.t.copy(), block[:, :n], block[:, n:]


@functools.lru_cache(maxsize=4)
def _npz_cached(path: str, mtime_ns: int, size: int) -> _Npz:
    return _open_npz(Path(path))


def _npz(path: Path) -> _Npz:
    try:
        st = path.stat()
    except FileNotFoundError:
        raise DataError(path, "trajectory file listed in manifest.json is missing") from None
    return _npz_cached(str(path), st.st_mtime_ns, st.st_size)


def _open_npz(path: Path) -> _Npz:
    """Open and check ``trajectories.npz`` (schemas/trajectories.schema.json)."""
    import zipfile

    rules = load_schema("trajectories")["x-dmpctl"]["arrays"]
    try:
        with zipfile.ZipFile(path) as zf:
            infos = {i.filename.removesuffix(".npy"): i for i in zf.infolist()}
            missing = [n for n in rules if n not in infos]
            if missing:
                raise DataError(path, f"missing array(s): {', '.join(missing)}")
            small = {n: np.load(zf.open(infos[n]), allow_pickle=False) for n in rules if n != "trajectory"}
            with zf.open(infos["trajectory"]) as fh:
                version = np.lib.format.read_magic(fh)
                read_header = (
                    np.lib.format.read_array_header_1_0
                    if version == (1, 0)
                    else np.lib.format.read_array_header_2_0
                )
                shape, fortran, dtype = read_header(fh)
                header_len = fh.tell()
            info = infos["trajectory"]
        if info.compress_type != zipfile.ZIP_STORED or fortran:
            raise DataError(path, "trajectory must be stored uncompressed in C order")
        with path.open("rb") as raw:  # where the member's bytes start: after its local file header
            raw.seek(info.header_offset + 26)
            name_len, extra_len = np.frombuffer(raw.read(4), "<u2")
        offset = info.header_offset + 30 + int(name_len) + int(extra_len) + header_len
    except (zipfile.BadZipFile, ValueError, OSError, KeyError, EOFError) as exc:
        raise DataError(path, f"not a readable trajectories.npz ({type(exc).__name__}: {exc})") from None
    for name, rule in rules.items():
        a_dtype, a_ndim = (
            (dtype, len(shape)) if name == "trajectory" else (small[name].dtype, small[name].ndim)
        )
        if a_dtype.kind not in rule["kind"] or a_ndim != rule["ndim"]:
            raise DataError(path, f"{name}: dtype {a_dtype}, {a_ndim}-D; expected {rule['description']}")
    t, ids, columns = small["t"], small["hole_id"], [str(c) for c in small["columns"]]
    if shape != (len(ids), len(t), len(columns)) or dtype != np.dtype("<f8"):
        raise DataError(
            path, f"trajectory has shape {shape} {dtype}, expected ({len(ids)}, {len(t)}, {len(columns)}) <f8"
        )
    if len(t) < 2 or not np.all(np.diff(t) > 0):
        raise DataError(path, "t must have >= 2 strictly increasing samples")
    if len(np.unique(ids)) != len(ids):
        raise DataError(path, "hole_id has duplicates")
    memmap = (
        np.memmap(path, dtype="<f8", mode="r", offset=offset, shape=shape) if len(ids) else np.zeros(shape)
    )
    return _Npz(path, t, {int(h): k for k, h in enumerate(ids)}, columns, memmap)
