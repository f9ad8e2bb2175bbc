"""Put a :class:`~dmpctl.io.bags.Recording`'s streams on one common grid (100 Hz by default).

Steps, in order:

1. **Span.** The grid covers only the time all streams overlap (joints, wrench and pose if present), so
   nothing is extrapolated.
2. **Gaps.** Any interval between two samples of a stream longer than ``max_gap_s`` that lies in the span is
   a gap: a :class:`DataError` naming the topic and the time, unless ``allow_gaps`` (then the gap is bridged
   by the interpolants below and listed in the summary).
3. **Idle trimming.** A demonstration starts and ends at rest, usually with idle time around it. The motion
   starts at the first joint sample that is more than ``idle_tol_rad`` (any joint, ∞-norm) away from the pose
   at the start of the span, and ends at the last sample more than ``idle_tol_rad`` away from the final pose.
   A task-space recording (pose, no joints) is trimmed the same way on its pose (``idle_tol_m`` on the
   position, ``idle_tol_rad`` on the rotation angle). ``trim_margin_s`` of rest is kept on either side, so
   the trimmed demo still starts and ends at rest (what a DMP fit expects). Contact counts as activity too:
   the span is widened to include every moment the force (moving average over 50 ms, against the force at
   the start / at the end) differs by more than ``idle_tol_n`` — a person who stops moving at the bottom of the
   hole and then releases the push has not finished the demonstration, and the force profile needs the
   release. 1.5 N is about 7x the FT300's noise (0.2 N) after the average. A displacement test is used
   rather than a speed threshold because the insertion at the end of a peg-in-hole demo can be very slow:
   a speed threshold would cut it off as idle, a displacement from the final rest pose keeps it until it is
   within ``idle_tol_rad`` of where it stops.
4. **Interpolation.**
   - joints: a not-a-knot cubic spline (de Boor 1978, *A Practical Guide to Splines*, ch. IV). It is C²,
     so the resampled motion has continuous accelerations — the DMP fit needs ÿ for its target forcing
     term f = τ²ÿ − αz(βz(g − y) − τẏ) (Ijspeert et al. 2013) — and its error is O(h⁴): 4e-8 rad at
     125 Hz on the test motion (0.2–1.2 Hz, 0.4 rad), and accelerations taken from its 100 Hz samples are
     within 0.011 rad/s² of the truth (the finite-difference error itself; peak |q̈| 22.7 rad/s²).
     PCHIP was the alternative: shape-preserving, but only C¹ (a kink in ÿ at every 8 ms sample) and it
     flattens every local extremum, O(h²) there: 1.2e-4 rad and 2.2 rad/s² on the same test.
     A spline can ring around a step, but robot joints do not step: the controller limits acceleration.
   - joint velocities (if recorded), wrench: linear. These are measured, noisy signals; a higher-order
     interpolant would amplify the noise and overshoot contact transients, linear stays within the samples.
     When the wrench is sampled faster than 1.5x the grid rate it is first averaged over one grid period
     (a box filter, centred in time) so that downsampling does not alias sensor noise into the result.
   - pose: positions by the same cubic spline; quaternions are first made sign-continuous (q ≡ −q: flip every
     sample whose dot product with its predecessor is negative), then splined componentwise and
     renormalised (within 1e-8 rad of the true rotation at 125 Hz on the test motion).
The wrench is left in its own frame (``wrench_frame``), untouched: rotating and taring it is another stage's job.
A recording without a force sensor (no wrench) is resampled the same way, without the contact widening, and
has ``wrench`` None.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from dmpctl.dmp.lie import make_continuous as continuous_quaternions
from dmpctl.errors import DataError
from dmpctl.io.bags import Recording
from dmpctl.scenario import DEGREES_HINT, MAX_DEMO_SECONDS, RATE_HZ, beyond_joint_range

#: A joint more than this far from its rest pose [rad] means the robot is moving: 0.011°, ≈0.1 mm at the
#: UR5's 0.5 m reach — small, so a slow final insertion is not cut short, and 20x the encoder noise.
IDLE_TOL_RAD = 2e-4
#: The same for a task-space recording's tool position [m] (its rotation uses ``IDLE_TOL_RAD``).
IDLE_TOL_M = 1e-4
#: Rest kept before the motion starts and after it ends [s].
IDLE_TOL_N = 1.5  # N, see "Idle trimming" above
TRIM_MARGIN_S = 0.2
#: Longest median sample interval of a robot's demonstration [s] (a UR driver 125 Hz, motion capture 100+ Hz).
MAX_ROBOT_SAMPLE_S = 0.5


@dataclass(frozen=True, eq=False)
class Resampled:
    """A demonstration on one uniform grid: ``t`` from 0, every array sampled at ``t``."""

    t: np.ndarray  # (T,) s, from 0
    q: np.ndarray | None  # (T, 6) rad, chain order; None for a task-space recording (pose, no joints)
    qd: np.ndarray | None  # (T, 6) rad/s if the recording had joint velocities
    wrench: np.ndarray | None  # (T, 6) in wrench_frame, as recorded; None without a force sensor
    wrench_frame: str | None
    joint_names: tuple[str, ...]
    pose: np.ndarray | None  # (T, 7) x y z qw qx qy qz, unit quaternions
    pose_frame: str | None
    #: duration_s, rate_hz, joint_rate_hz, wrench_rate_hz, (pose_rate_hz), gaps, trimmed_start_s, trimmed_end_s,
    #: time_sources, start_s (grid t=0 in recording time), t0_ns, topics, ... (JSON-serialisable)
    summary: dict[str, Any]


def _unit_hint(step: float) -> str:
    """What a sample interval of ``step`` "seconds" says about the time column's real unit (a recorder samples
    at 0.1 Hz to 100 kHz: in ms that is at most 1e4, in ns at least 1e4)."""
    if step > 1e4:
        return " (nanoseconds? divide by 1e9)"
    return " (milliseconds? divide by 1e3)" if step > MAX_ROBOT_SAMPLE_S else ""


def check_seconds(
    path: Path,
    t: np.ndarray,
    robot: bool = True,
    *,
    stream: str | None = None,
    max_step_s: float | None = None,
) -> None:
    """Refuse times that cannot be seconds of one demonstration: the one check of every reader of samples.

    A robot's demonstration, recorded at tens of Hz or more, has a median sample interval of at most
    ``max_step_s`` (default :data:`MAX_ROBOT_SAMPLE_S`); a bag's ``stream`` is held to its ``--max-gap`` and
    its length is judged after idle trimming (:func:`resample`). A table's ``t`` (``robot`` False: any series,
    a slow one may well be in seconds) spans at most ``MAX_DEMO_SECONDS``. Either way the error says which
    unit the numbers look like.
    """
    step = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    limit = MAX_ROBOT_SAMPLE_S if max_step_s is None else max_step_s
    if stream is not None:
        if step > limit:
            raise DataError(
                path,
                f"{stream}: median sample interval {step:g} s ({1 / step:.3g} Hz) is longer than max_gap "
                f"{limit:g} s: times not in seconds?{_unit_hint(step)} (else raise --max-gap)",
            )
        return
    if robot and step > limit:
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


def _rate(t: np.ndarray) -> float:
    """Sample rate [Hz]: mean over the regular intervals (dropouts, > 1.5x the median, left out)."""
    d = np.diff(t)
    regular = d[d < 1.5 * np.median(d)]
    return float(len(regular) / regular.sum())


def _finite(rec: Recording, role: str, values: np.ndarray, t: np.ndarray) -> None:
    bad = ~np.isfinite(values).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise DataError(rec.source, f"{rec.topics.get(role, role)}: non-finite value at t={t[i]:.3f} s")


def _radians(rec: Recording, q: np.ndarray, t: np.ndarray) -> None:
    """UR joints turn at most ±2π: a larger value is degrees, or another robot's (the demonstration CSV's
    rule, schemas/demonstration.schema.json, checked here on every recording so the bag is the one named)."""
    big = beyond_joint_range(q)
    if big is not None:
        i, k = big
        raise DataError(
            rec.source,
            f"{rec.topics.get('joints', 'joints')}: {rec.joint_names[k]} at {q[i, k]:g} rad at t={t[i]:.3f} s "
            f"{DEGREES_HINT}",
        )


def _gaps(
    streams: dict[str, np.ndarray], topics: dict[str, str], lo: float, hi: float, max_gap_s: float
) -> list:
    gaps = []
    for role, t in streams.items():
        d = np.diff(t)
        for k in np.flatnonzero(d > max_gap_s):
            if t[k + 1] > lo and t[k] < hi:  # only gaps inside the span that is kept
                gaps.append(
                    {
                        "role": role,
                        "topic": topics.get(role, role),
                        "t_s": float(t[k]),
                        "length_s": float(d[k]),
                    }
                )
    return sorted(gaps, key=lambda g: g["t_s"])


def _joint_moves(q: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Per sample: farther than ``tol`` (any joint) from the first / from the last sample?"""
    return np.abs(q - q[0]).max(axis=1) > tol, np.abs(q - q[-1]).max(axis=1) > tol


def _pose_moves(pose: np.ndarray, tol_m: float, tol_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """The same for a pose stream: position (any axis) beyond ``tol_m`` or rotation beyond ``tol_rad``."""
    p, quat = pose[:, :3], pose[:, 3:]

    def away(k: int) -> np.ndarray:
        angle = 2 * np.arccos(np.clip(np.abs(quat @ quat[k]), 0.0, 1.0))
        return (np.abs(p - p[k]).max(axis=1) > tol_m) | (angle > tol_rad)

    return away(0), away(-1)


def is_still(
    q: np.ndarray | None, pose: np.ndarray | None, tol_rad: float = IDLE_TOL_RAD, tol_m: float = IDLE_TOL_M
) -> bool:
    """Nothing moves: every joint (without joints: the tool pose) stays within the idle tolerances of its
    first and its last sample, as idle trimming sees it — noise only, nothing to learn."""
    moves = _joint_moves(q, tol_rad) if q is not None else _pose_moves(pose, tol_m, tol_rad)  # type: ignore[arg-type]
    return not (moves[0].any() or moves[1].any())


def _motion_span(t: np.ndarray, from_start: np.ndarray, from_end: np.ndarray) -> tuple[float, float] | None:
    """(first, last) sample time of the motion: away from the start rest pose / from the end rest pose."""
    if not from_start.any() and not from_end.any():
        return None
    first = t[np.argmax(from_start)] if from_start.any() else t[0]
    last = t[len(t) - 1 - np.argmax(from_end[::-1])] if from_end.any() else t[-1]
    return float(first), float(last)


def _widen_by_contact(
    motion: tuple[float, float] | None, t: np.ndarray, wrench: np.ndarray, lo: float, hi: float, tol_n: float
) -> tuple[float, float] | None:
    """The motion span, widened to every time the (50 ms averaged) force departs from its resting value."""
    inside = (t >= lo) & (t <= hi)
    t, f = t[inside], wrench[inside, :3]
    if len(t) < 3:
        return motion
    k = max(1, int(round(0.05 / np.median(np.diff(t)))))
    if len(t) > k:
        t, f = _box_average(t, f, k)
    from_start = np.linalg.norm(f - f[0], axis=1) > tol_n
    from_end = np.linalg.norm(f - f[-1], axis=1) > tol_n
    contact = _motion_span(t, from_start, from_end)
    if contact is None:
        return motion
    if motion is None:
        return contact
    return min(motion[0], contact[0]), max(motion[1], contact[1])


def _box_average(t: np.ndarray, x: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Moving average over ``k`` samples of values and times alike (so the result is not shifted)."""
    kernel = np.ones(k) / k
    tt = np.convolve(t, kernel, mode="valid")
    xx = np.stack([np.convolve(x[:, i], kernel, mode="valid") for i in range(x.shape[1])], axis=1)
    return tt, xx


def to_grid(t: np.ndarray, x: np.ndarray, grid: np.ndarray, kind: str) -> np.ndarray:
    """Samples ``x`` (n, k) taken at ``t`` interpolated at ``grid``: the one interpolation of every resampler.

    ``kind`` ``"motion"`` (joints, positions, quaternion components, any trajectory a DMP learns): the
    not-a-knot cubic spline, C² with O(h⁴) error, so the fit's accelerations are continuous and close to the
    truth; ``"force"`` (wrench, joint velocities, measured signals, SPD matrices): linear, which stays within
    the samples (no overshoot at a contact edge, and a convex combination of SPD matrices is SPD). PCHIP
    was measured against both and dropped (BENCHMARKS.md, ``bench/bench_resample.py``).
    """
    if kind == "motion":
        return CubicSpline(t, x, axis=0, bc_type="not-a-knot")(grid)
    if kind != "force":
        raise ValueError(f"interpolation kind must be 'motion' or 'force', not {kind!r}")
    return np.stack([np.interp(grid, t, x[:, i]) for i in range(x.shape[1])], axis=1)


def resample(
    recording: Recording,
    rate_hz: float = RATE_HZ,
    max_gap_s: float = 0.05,
    allow_gaps: bool = False,
    trim: bool = True,
    *,
    idle_tol_rad: float = IDLE_TOL_RAD,
    idle_tol_m: float = IDLE_TOL_M,
    idle_tol_n: float = IDLE_TOL_N,
    trim_margin_s: float = TRIM_MARGIN_S,
) -> Resampled:
    """Resample joints, wrench (and pose) of ``recording`` onto one ``rate_hz`` grid; see the module doc."""
    rec = recording
    streams: dict[str, np.ndarray] = {}
    if rec.wrench is not None and rec.wrench_t is not None:
        streams["wrench"] = rec.wrench_t
    if rec.q is not None and rec.joint_t is not None:
        streams["joints"] = rec.joint_t
    if rec.pose is not None and rec.pose_t is not None:
        streams["pose"] = rec.pose_t
    if "joints" not in streams and "pose" not in streams:
        raise DataError(rec.source, "neither joint states nor tool poses to resample")
    for role, t in streams.items():
        if len(t) < 2:
            raise DataError(rec.source, f"{rec.topics.get(role, role)}: only {len(t)} sample(s)")
    if "joints" in streams:
        _finite(rec, "joints", rec.q, rec.joint_t)  # type: ignore[arg-type]
        _radians(rec, rec.q, rec.joint_t)  # type: ignore[arg-type]
    if "wrench" in streams:
        _finite(rec, "wrench", rec.wrench, rec.wrench_t)  # type: ignore[arg-type]
    if "pose" in streams:
        _finite(rec, "pose", rec.pose, rec.pose_t)  # type: ignore[arg-type]

    for role, t in streams.items():
        # a stream slower than max_gap everywhere is no recording to bridge: time in other units (RTDE
        # timestamps in ms or ns read as s), which --allow-gaps would stretch to years of 100 Hz samples
        check_seconds(rec.source, t, stream=rec.topics.get(role, role), max_step_s=max_gap_s)
    lo = max(float(t[0]) for t in streams.values())
    hi = min(float(t[-1]) for t in streams.values())
    if hi - lo < 1.0 / rate_hz:
        for role, t in streams.items():
            if t[-1] - t[0] < 1.0 / rate_hz:  # not one grid step long by itself: overlap is not the problem
                raise DataError(
                    rec.source,
                    f"too short: {rec.topics.get(role, role)} lasts {t[-1] - t[0]:.3f} s ({len(t)} samples), "
                    f"less than one {rate_hz:g} Hz step",
                )
        spans = ", ".join(f"{r} {t[0]:.3f}-{t[-1]:.3f} s" for r, t in streams.items())
        raise DataError(rec.source, f"the streams do not overlap in time ({spans})")

    gaps = _gaps(streams, rec.topics, lo, hi, max_gap_s)
    if gaps and not allow_gaps:
        g = gaps[0]
        more = f" (and {len(gaps) - 1} more)" if len(gaps) > 1 else ""
        raise DataError(
            rec.source,
            f"{g['topic']}: gap of {g['length_s']:.3f} s at t={g['t_s']:.3f} s{more}, longer than "
            f"max_gap {max_gap_s:g} s; use --allow-gaps or a larger --max-gap",
        )

    # joints decide when they exist; a task-space recording is trimmed on its pose
    t_m = rec.joint_t if "joints" in streams else rec.pose_t
    inside = (t_m >= lo) & (t_m <= hi)  # type: ignore[operator]
    if "joints" in streams:
        moves = _joint_moves(rec.q[inside], idle_tol_rad)  # type: ignore[index]
    else:
        moves = _pose_moves(np.asarray(rec.pose)[inside], idle_tol_m, idle_tol_rad)
    still = not (moves[0].any() or moves[1].any())
    keep_lo, keep_hi, motion = lo, hi, None
    if trim:
        motion = _motion_span(t_m[inside], *moves)  # type: ignore[index]
        if "wrench" in streams:
            motion = _widen_by_contact(motion, rec.wrench_t, rec.wrench, lo, hi, idle_tol_n)  # type: ignore[arg-type]
        if motion is not None:
            keep_lo = max(lo, motion[0] - trim_margin_s)
            keep_hi = min(hi, motion[1] + trim_margin_s)

    if keep_hi - keep_lo > MAX_DEMO_SECONDS:
        inside_gaps = [g for g in gaps if g["t_s"] < keep_hi and g["t_s"] + g["length_s"] > keep_lo]
        longest = max(inside_gaps, key=lambda g: g["length_s"], default=None)
        cause = (
            f"{longest['topic']}: gap of {longest['length_s']:.3f} s at t={longest['t_s']:.3f} s, so the "
            if longest is not None
            else ""
        )
        raise DataError(
            rec.source,
            f"{cause}recording would last {(keep_hi - keep_lo) / 3600:.1f} h at {rate_hz:g} Hz, longer than the "
            f"{MAX_DEMO_SECONDS / 3600:g} h a demonstration may last: times wrong, or cut the recording",
        )
    n = int(np.floor((keep_hi - keep_lo) * rate_hz + 1e-9)) + 1
    t = np.arange(n) / rate_hz
    tg = keep_lo + t

    q = qd = None
    if "joints" in streams:
        q = to_grid(rec.joint_t, rec.q, tg, "motion")  # type: ignore[arg-type]
        qd = None if rec.qd is None else to_grid(rec.joint_t, rec.qd, tg, "force")  # type: ignore[arg-type]
    wrench = wrench_rate = window = None
    if "wrench" in streams:
        wrench_rate = _rate(rec.wrench_t)  # type: ignore[arg-type]
        window = int(round(wrench_rate / rate_hz)) if wrench_rate > 1.5 * rate_hz else 1
        wt, wx = (rec.wrench_t, rec.wrench) if window == 1 else _box_average(rec.wrench_t, rec.wrench, window)
        wrench = to_grid(wt, wx, tg, "force")  # type: ignore[arg-type]

    pose = None
    if "pose" in streams:
        p = np.asarray(rec.pose, float)
        quat = continuous_quaternions(p[:, 3:])
        pos = to_grid(rec.pose_t, p[:, :3], tg, "motion")  # type: ignore[arg-type]
        qi = to_grid(rec.pose_t, quat, tg, "motion")  # type: ignore[arg-type]
        pose = np.hstack([pos, qi / np.linalg.norm(qi, axis=1, keepdims=True)])

    summary: dict[str, Any] = {
        "source": str(rec.source),
        "duration_s": float(t[-1]),
        "n_samples": n,
        "rate_hz": float(rate_hz),
        "joint_rate_hz": _rate(rec.joint_t) if "joints" in streams else None,  # type: ignore[arg-type]
        "wrench_rate_hz": wrench_rate,
        "gaps": gaps,
        "max_gap_s": float(max_gap_s),
        "trimmed_start_s": float(keep_lo - lo),
        "trimmed_end_s": float(hi - keep_hi),
        "motion_found": motion is not None if trim else None,
        "still": still,  # no joint (or pose) ever leaves the idle tolerances
        "idle_tol_rad": float(idle_tol_rad),
        "idle_tol_m": float(idle_tol_m),
        "trim_margin_s": float(trim_margin_s),
        "overlap_s": [lo, hi],
        "start_s": float(keep_lo),
        "t0_ns": int(rec.t0_ns),
        "time_sources": {"joints": rec.joint_time_source, "wrench": rec.wrench_time_source},
        "topics": dict(rec.topics),
        "wrench_frame": rec.wrench_frame,
        "interpolation": {"joints": "cubic spline", "joint_velocities": "linear"}
        | ({"wrench": "linear"} if wrench is not None else {}),
        "wrench_box_window": window,
        "receive_latency_s": {},
        "notes": list(rec.notes),
    }
    for role, t_stamp, t_recv, source in (
        ("joints", rec.joint_t, rec.joint_receive_t, rec.joint_time_source),
        ("wrench", rec.wrench_t, rec.wrench_receive_t, rec.wrench_time_source),
        ("pose", rec.pose_t, rec.pose_receive_t, rec.pose_time_source),
    ):
        if source == "header" and t_recv is not None and t_stamp is not None:
            summary["receive_latency_s"][role] = float(np.median(t_recv - t_stamp))
    if "pose" in streams:
        summary["pose_rate_hz"] = _rate(rec.pose_t)  # type: ignore[arg-type]
        summary["time_sources"]["pose"] = rec.pose_time_source
        summary["interpolation"]["pose"] = "cubic spline; quaternions sign-continuous, splined, renormalised"
    return Resampled(
        t=t,
        q=q,
        qd=qd,
        wrench=wrench,
        wrench_frame=rec.wrench_frame,
        joint_names=tuple(rec.joint_names),
        pose=pose,
        pose_frame=rec.pose_frame,
        summary=summary,
    )
