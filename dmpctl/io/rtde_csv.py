"""Read a UR RTDE CSV recording into a :class:`~dmpctl.io.bags.Recording`.

Two writers produce these files, and both are accepted:

- UR's RTDE client library, ``examples/record.py`` with ``rtde/csv_writer.py``: a header line of the recipe's
  field names, vector fields expanded to ``name_0 … name_5``, **space**-separated by default
  (``CSVWriter(..., delimiter=" ")``); the default recipe starts with ``timestamp``. Its ``--binary`` output
  is not CSV and is refused.
- ur_rtde's ``RTDEReceiveInterface.startFileRecording(filename, variables)``: the same column naming,
  **comma**-separated. (Its source was not available to check; the naming follows the RTDE field names.)

The delimiter is taken from the header line: commas if it has any, otherwise runs of whitespace.

Columns used: ``timestamp`` (the controller's time since it started [s]: the sample time, so it plays the
role of ``header.stamp``; time source "controller"), ``actual_q_0..5`` [rad] in chain order (RTDE joint
arrays are base → wrist 3) and, if present, ``actual_TCP_force_0..5``, ``actual_qd_0..5`` and
``actual_TCP_pose_0..5`` (x y z [m] and a rotation vector [rad], converted to x y z qw qx qy qz). A recipe
without the TCP force gives a recording without a wrench (no force columns after convert).

Frame of ``actual_TCP_force``: UR's RTDE guide only calls it "generalized forces in the TCP". The URScript
manual's ``get_tcp_force()``, the same controller quantity, describes the forces as "in the axes of the robot
base coordinate system" and the torques about those axes (quoted from memory of the manual; it was not in
the searchable corpus), and a third-party RTDE wrapper's documentation (docs.telekinesis.ai,
"Get Actual TCP Force") states outright that ``actual_TCP_force`` is "expressed in the robot base frame".
So ``wrench_frame`` is ``"base"`` (the robot's DH base, not URDF ``base_link``). On a CB3 the value is
estimated from joint currents, not measured by the FT300 (docs/design/learning-chain.md; UR forum thread 4481).

A last line cut short (a recording stopped with Ctrl-C) is dropped with a note; a short or non-numeric line
anywhere else is a :class:`DataError` with its line number and column. A row repeating the previous one
exactly (same timestamp, same fields: one controller cycle logged twice) is dropped with a note; a repeated
timestamp with other values is an error.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from dmpctl.errors import DataError
from dmpctl.io.bags import Recording
from dmpctl.scenario import DEGREES_HINT, UR_JOINTS, beyond_joint_range

TIME = "timestamp"
Q = [f"actual_q_{i}" for i in range(6)]
QD = [f"actual_qd_{i}" for i in range(6)]
FORCE = [f"actual_TCP_force_{i}" for i in range(6)]
POSE = [f"actual_TCP_pose_{i}" for i in range(6)]


def _split(line: str, comma: bool) -> list[str]:
    cells = [c.strip() for c in line.split(",")] if comma else line.split()
    while cells and cells[-1] == "":  # tolerate a trailing delimiter
        cells.pop()
    return cells


def _parse_fast(rows: list[tuple[int, str]], comma: bool, idx: list[int], width: int) -> np.ndarray | None:
    """All rows at C speed with pandas; None if any row is malformed (the slow path then locates it)."""
    text = "\n".join(line for _, line in rows)
    try:
        frame = pd.read_csv(
            io.StringIO(text), sep="," if comma else r"\s+", header=None, dtype=float, engine="c"
        )
    except (ValueError, pd.errors.ParserError):
        return None
    if comma and frame.shape[1] == width + 1 and frame.iloc[:, -1].isna().all():
        frame = frame.iloc[:, :-1]  # a trailing delimiter on every line
    if frame.shape != (len(rows), width):
        return None
    data = frame.to_numpy()[:, idx]
    return None if np.isnan(data).any() else data


def _parse_slow(
    path: Path, rows: list[tuple[int, str]], comma: bool, idx: list[int], header: list[str], wanted: list[str]
) -> np.ndarray:
    data = np.empty((len(rows), len(wanted)))
    for r, (line_no, line) in enumerate(rows):
        cells = _split(line, comma)
        if len(cells) != len(header):
            raise DataError(path, f"{len(cells)} fields, header has {len(header)}", row=line_no)
        for k, i in enumerate(idx):
            try:
                data[r, k] = float(cells[i])
            except ValueError:
                raise DataError(path, f"not a number: {cells[i]!r}", row=line_no, column=wanted[k]) from None
    return data


def _drop_repeated_rows(
    path: Path, data: np.ndarray, rows: list[tuple[int, str]], comma: bool, notes: list[str]
) -> tuple[np.ndarray, list[tuple[int, str]]]:
    """Drop rows that repeat the previous one field for field (a logger that polled the same controller
    cycle twice), as bags drop repeated messages; a repeated timestamp with other values is left to fail."""
    same = np.flatnonzero(np.diff(data[:, 0]) == 0) + 1
    dup = [int(r) for r in same if _split(rows[r][1], comma) == _split(rows[r - 1][1], comma)]
    if not dup:
        return data, rows
    notes.append(
        f"dropped {len(dup)} row(s) repeating the previous row exactly (first: line {rows[dup[0]][0]})"
    )
    keep = np.setdiff1d(np.arange(len(rows)), dup)
    return data[keep], [rows[k] for k in keep]


def read_rtde_csv(path: Path | str) -> Recording:
    """Read joints, joint velocities, TCP wrench (base frame) and TCP pose from an RTDE CSV recording."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise DataError(path, f"cannot read: {err.strerror or err}") from err
    if b"\0" in raw[:4096]:
        raise DataError(path, "not a text CSV (binary RTDE recording? record without --binary)")
    lines = raw.decode("utf-8-sig", "replace").splitlines()  # -sig: a BOM from Excel
    numbered = [(i + 1, ln) for i, ln in enumerate(lines) if ln.strip()]
    if not numbered:
        raise DataError(path, "empty file")
    header_no, header_line = numbered[0]
    comma = "," in header_line
    header = _split(header_line, comma)
    col = {name: i for i, name in enumerate(header)}
    missing = [c for c in [TIME, *Q] if c not in col]
    has_force = all(c in col for c in FORCE)
    if not has_force and any(c in col for c in FORCE):  # part of the force: a damaged file, not a choice
        missing += [c for c in FORCE if c not in col]
    if missing:
        raise DataError(path, f"missing column(s): {', '.join(missing)}", row=header_no)

    rows = numbered[1:]
    notes: list[str] = []
    if rows and len(_split(rows[-1][1], comma)) < len(header):
        notes.append(f"line {rows[-1][0]}: last line cut short (recording interrupted); dropped")
        rows = rows[:-1]
    if len(rows) < 2:
        raise DataError(path, f"only {len(rows)} data row(s)")
    wanted = [TIME, *Q, *(FORCE if has_force else [])]
    has_qd = all(c in col for c in QD)
    has_pose = all(c in col for c in POSE)
    wanted += (QD if has_qd else []) + (POSE if has_pose else [])
    idx = [col[c] for c in wanted]
    data = _parse_fast(rows, comma, idx, len(header))
    if data is None:  # something is wrong: walk the rows to say where
        data = _parse_slow(path, rows, comma, idx, header, wanted)
    bad = ~np.isfinite(data)
    if bad.any():
        r, k = map(int, np.argwhere(bad)[0])
        raise DataError(path, "non-finite value", row=rows[r][0], column=wanted[k])
    big = beyond_joint_range(data[:, 1:7])  # RTDE writes radians
    if big is not None:
        r, k = big
        raise DataError(path, f"joint value {data[r, 1 + k]:g} {DEGREES_HINT}", row=rows[r][0], column=Q[k])

    data, rows = _drop_repeated_rows(path, data, rows, comma, notes)
    if len(rows) < 2:
        raise DataError(path, f"only {len(rows)} distinct data row(s)")
    stamp = data[:, 0]
    back = np.flatnonzero(np.diff(stamp) <= 0)
    if len(back):
        r = int(back[0]) + 1
        other = "; the rows differ" if stamp[r] == stamp[r - 1] else ""  # an exact repeat was dropped above
        raise DataError(
            path, f"timestamp does not increase ({stamp[r - 1]} -> {stamp[r]}{other})", row=rows[r][0]
        )
    t0 = stamp[0]
    t = stamp - t0
    q = data[:, 1:7]
    force = data[:, 7:13] if has_force else None
    k = 13 if has_force else 7
    qd = data[:, k : k + 6] if has_qd else None
    k += 6 if has_qd else 0
    pose = None
    if has_pose:
        p = data[:, k : k + 6]
        xyzw = Rotation.from_rotvec(p[:, 3:]).as_quat()
        pose = np.hstack([p[:, :3], xyzw[:, 3:], xyzw[:, :3]])
    topics = {"joints": "actual_q"} | ({"wrench": "actual_TCP_force"} if has_force else {})
    if not has_force:
        notes.append("no actual_TCP_force columns: recorded without the TCP force, so no force columns")
    if has_pose:
        topics["pose"] = "actual_TCP_pose"
    return Recording(
        source=path,
        t0_ns=int(round(t0 * 1e9)),
        joint_names=UR_JOINTS,
        joint_t=t,
        q=q,
        qd=qd,
        wrench_t=t.copy() if has_force else None,
        wrench=force,
        wrench_frame="base" if has_force else None,
        wrench_time_source="controller" if has_force else None,
        joint_time_source="controller",
        pose_t=t.copy() if has_pose else None,
        pose=pose,
        pose_frame="base" if has_pose else None,
        pose_time_source="controller" if has_pose else None,
        topics=topics,
        message_counts={"rows": len(rows)},
        notes=tuple(notes),
    )
