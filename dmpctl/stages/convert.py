"""Stage *convert*: demonstrations as recorded → one 100 Hz task-space CSV each.

For every input (demonstration CSV, ROS 1 bag, ROS 2 bag directory, bare .mcap/.db3, UR RTDE CSV log):
validate, align the joint and wrench streams on their stamps, trim idle time, resample onto one 100 Hz grid
(:mod:`dmpctl.io.resample`), compute the tool point and its orientation by forward kinematics, rotate the
forces into the base frame, and write ``OUT/<input stem>.csv`` (``schemas/taskspace.schema.json``).
When the inputs come from a recorder that named its peg (``recording.json``), ``OUT/peg.json`` carries it on
to fit (:mod:`dmpctl.io.pegfile`). All files appear together or not at all.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from dmpctl.errors import DataError
from dmpctl.io.atomic import staged_dir
from dmpctl.io.bags import Recording
from dmpctl.io.tables import csv_bytes
from dmpctl.io.tables import csv_header as header_of
from dmpctl.scenario import RATE_HZ, UR_JOINTS

BAG_SUFFIXES = (".bag", ".mcap", ".db3")


def input_kind(path: Path) -> str:
    """What an input is: 'ros2-bag' (a directory), 'ros1-bag', 'mcap', 'db3', 'rtde-csv' or 'demo-csv'."""
    if path.is_dir():
        return "ros2-bag"
    suffix = path.suffix.lower()
    if suffix == ".bag":
        return "ros1-bag"
    if suffix in (".mcap", ".db3"):
        return suffix[1:]
    header = header_of(path)
    if "timestamp" in header or any(h.startswith("actual_q_0") for h in " ".join(header).split()):
        return "rtde-csv"
    return "demo-csv"


def output_stem(path: Path) -> str:
    return path.name if path.is_dir() else path.stem


def read_demo_csv(path: Path) -> Recording:
    """A demonstration CSV (schemas/demonstration.schema.json) as a recording: one clock, sensor-frame wrench
    (all six wrench columns, or none for a set-up without a force sensor)."""
    from dmpctl.demos.load import wrench_of
    from dmpctl.io.tables import read_table

    df = read_table(path, "demonstration")
    t = df["t"].to_numpy()
    wrench = wrench_of(df, path)
    return Recording(
        source=path,
        t0_ns=0,
        joint_names=UR_JOINTS,
        joint_t=t,
        q=df[list(UR_JOINTS)].to_numpy(),
        qd=None,
        wrench_t=None if wrench is None else t,
        wrench=wrench,
        wrench_frame=None if wrench is None else "sensor",
        wrench_time_source=None if wrench is None else "csv",
        joint_time_source="csv",
        topics={"joints": "CSV joint columns"} | ({"wrench": "CSV fx..tz"} if wrench is not None else {}),
        notes=() if wrench is not None else ("no wrench columns: recorded without a force sensor",),
    )


def read_input(path: Path, kind: str, topics: dict[str, str | None]) -> Recording:
    if kind == "demo-csv":
        return read_demo_csv(path)
    if kind == "rtde-csv":
        from dmpctl.io.rtde_csv import read_rtde_csv

        return read_rtde_csv(path)
    from dmpctl.io.bags import read_recording

    return read_recording(path, **topics)


def pose_columns_of(res) -> dict[str, np.ndarray]:
    """Task-space columns straight from a tool-pose stream (motion capture, teleoperation): no joints."""
    from scipy.spatial.transform import Rotation

    from dmpctl.demos.taskspace import TOOL_FRAMES, pose_columns

    rot = Rotation.from_quat(res.pose[:, 3:], scalar_first=True).as_matrix()
    frame = res.wrench_frame if res.wrench_frame not in TOOL_FRAMES else "tool0"
    return pose_columns(res.t, res.pose[:, :3], rot, res.wrench, frame)


def joint_columns_of(res, robot) -> dict[str, np.ndarray]:
    """Task-space columns of a joint recording by forward kinematics, with the joint columns kept."""
    from dmpctl.demos.taskspace import pose_columns

    p, rot = robot.fk_batch(res.q)
    cols = pose_columns(res.t, p, rot, res.wrench, res.wrench_frame)
    cols.update({n: res.q[:, j] for j, n in enumerate(robot.joint_names)})
    return cols


def convert_one(
    path: Path, robot, topics: dict[str, str | None], wrench_frame: str | None = None, **resample_options: Any
) -> tuple[bytes, dict]:
    """The task-space CSV of one input and its summary row (``wrench_frame`` overrides the recorded one)."""
    from dmpctl.io.resample import resample

    kind = input_kind(path)
    rec = read_input(path, kind, topics)
    res = resample(rec, rate_hz=RATE_HZ, **resample_options)
    if wrench_frame is not None and res.wrench is not None:
        res = dataclasses.replace(res, wrench_frame=wrench_frame)
    try:
        if res.q is not None and len(res.q):
            cols = joint_columns_of(res, robot)
        elif res.pose is not None:
            cols = pose_columns_of(res)
        else:
            raise DataError(path, "no joint states and no tool poses to convert")
    except ValueError as exc:  # an unknown wrench frame
        raise DataError(path, f"{exc}; name it with --wrench-frame") from None
    n = len(res.t)
    if n < 10:
        raise DataError(path, f"too short: {n} samples at {RATE_HZ:g} Hz ({res.t[-1]:.2f} s) after trimming")
    s = res.summary
    warnings = []
    if s["still"]:
        tol = f"{s['idle_tol_rad']:g} rad" if res.q is not None else f"{s['idle_tol_m'] * 1e3:g} mm"
        warnings.append(
            f"nothing moves: no {'joint' if res.q is not None else 'tool pose'} leaves its rest by more than "
            f"{tol} in {float(res.t[-1]):.2f} s; fit refuses demonstrations that are all still"
        )
    row = {
        "input": str(path),
        "kind": kind,
        "output": f"{output_stem(path)}.csv",
        "samples": n,
        "duration_s": float(res.t[-1]),
        "force": res.wrench is not None,
        "joint_rate_hz": s.get("joint_rate_hz"),
        "wrench_rate_hz": s.get("wrench_rate_hz"),
        "gaps": len(s.get("gaps", [])),
        "trimmed_start_s": float(s.get("trimmed_start_s", 0.0)),
        "trimmed_end_s": float(s.get("trimmed_end_s", 0.0)),
        "wrench_frame": res.wrench_frame,
        "time_sources": s.get("time_sources"),
        "notes": list(dict.fromkeys([*rec.notes, *s.get("notes", [])])),  # resample repeats the reader's
        "warnings": warnings,
    }
    return csv_bytes(list(cols), list(cols.values()), "taskspace"), row


def convert(
    inputs: list[Path],
    out_dir: Path,
    robot,
    *,
    joint_topic: str | None = None,
    wrench_topic: str | None = None,
    pose_topic: str | None = None,
    tf_child: str | None = None,
    max_gap_s: float = 0.05,
    allow_gaps: bool = False,
    trim: bool = True,
    wrench_frame: str | None = None,
    progress=None,
) -> list[dict]:
    """Convert every input; write nothing unless all of them convert."""
    stems: dict[str, Path] = {}
    for p in inputs:
        stem = output_stem(Path(p))
        if stem in stems:
            raise DataError(p, f"would overwrite the output of {stems[stem]} ({stem}.csv): rename one input")
        stems[stem] = Path(p)
    topics = {"joint_topic": joint_topic, "wrench_topic": wrench_topic, "pose_topic": pose_topic}
    topics["tf_child"] = tf_child
    options = {"max_gap_s": max_gap_s, "allow_gaps": allow_gaps, "trim": trim}
    task = progress.add_task("convert", total=len(inputs)) if progress is not None else None
    rows = []
    from dmpctl.io.pegfile import agreed_peg, recorded_peg, recording_of, write_peg

    recordings = list(dict.fromkeys(r for r in map(recording_of, map(Path, inputs)) if r is not None))
    peg = agreed_peg((r, recorded_peg(r)) for r in recordings)
    with staged_dir(out_dir) as stage:
        for p in inputs:
            text, row = convert_one(Path(p), robot, topics, wrench_frame, **options)
            (stage / row["output"]).write_bytes(text)
            rows.append({**row, "peg": peg} if peg is not None else row)
            if task is not None:
                progress.advance(task)
        if peg is not None:
            write_peg(stage, peg, recordings)
    return rows
