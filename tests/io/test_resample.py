"""Resampling onto the common grid: interpolation error, gaps, idle trimming, overlap, quaternions."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from dmpctl.errors import DataError
from dmpctl.io.bags import Recording, read_recording
from dmpctl.io.resample import IDLE_TOL_M, IDLE_TOL_RAD, TRIM_MARGIN_S, continuous_quaternions, resample
from dmpctl.scenario import MAX_DEMO_SECONDS, UR_JOINTS

FIXTURES = Path(__file__).resolve().parents[2] / "fixtures" / "bags"
K = np.arange(1, 7)


def smooth_q(t: np.ndarray) -> np.ndarray:
    """A smooth 6-joint motion (0.2-1.2 Hz sinusoids), analytic at any time."""
    return 0.4 * np.sin(2 * np.pi * 0.2 * K * t[:, None] + K)


def _recording(tj: np.ndarray, q: np.ndarray, tw: np.ndarray, w: np.ndarray, **kw: object) -> Recording:
    base = dict(
        source=Path("synthetic.bag"), t0_ns=0, joint_names=UR_JOINTS, joint_t=tj, q=q, qd=None,
        wrench_t=tw, wrench=w, wrench_frame="tool0", wrench_time_source="header",
        topics={"joints": "/joint_states", "wrench": "/wrench"},
    )  # fmt: skip
    base.update(kw)
    return Recording(**base)  # type: ignore[arg-type]


def _jittered(rate: float, duration: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    n = int(duration * rate) + 1
    return np.arange(n) / rate + rng.uniform(-0.1, 0.1, n) / rate * (np.arange(n) > 0)


def test_joint_interpolation_error_and_fourth_order_convergence() -> None:
    """Cubic spline on jittered stamps: error against the analytic motion, O(h^4) (halving h -> ~1/16)."""
    errors = []
    for rate in (125.0, 250.0, 500.0):
        tj = _jittered(rate, 4.0, 1)
        tw = np.arange(0, 4.0, 0.01)
        res = resample(_recording(tj, smooth_q(tj), tw, np.zeros((len(tw), 6))), trim=False)
        t_abs = res.summary["start_s"] + res.t
        errors.append(np.abs(res.q - smooth_q(t_abs)).max())
        if rate == 125.0:
            # accelerations from the grid (what a DMP fit differentiates) match the analytic ones; the 100 Hz
            # second difference itself is off by h^2/12 * q'''' = 0.011 rad/s^2 (the peak |q''| is 22.7)
            w = 2 * np.pi * 0.2 * K
            qdd_true = -0.4 * w**2 * np.sin(w * t_abs[1:-1, None] + K)
            qdd = (res.q[2:] - 2 * res.q[1:-1] + res.q[:-2]) / 0.01**2
            assert np.abs(qdd - qdd_true).max() < 0.02
    assert errors[0] < 1e-7  # at the UR rate of 125 Hz
    order = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(order > 3.5), (errors, order)


def test_linear_signals_are_reproduced_exactly_with_and_without_box_filter() -> None:
    """Linear interpolation and a centred box average are both exact for a signal linear in time."""
    tj = np.arange(0, 3.0, 0.008)
    for rate in (100.0, 500.0):  # 500 Hz triggers the anti-alias average over one grid period
        tw = _jittered(rate, 3.0, 2)
        slope, offset = np.array([1.0, -2, 3, 0.1, -0.2, 0.3]), np.arange(6.0)
        res = resample(_recording(tj, smooth_q(tj), tw, offset + np.outer(tw, slope)), trim=False)
        expected = offset + np.outer(res.summary["start_s"] + res.t, slope)
        interior = slice(3, -3)  # the box-averaged series is half a window shorter at each end
        np.testing.assert_allclose(res.wrench[interior], expected[interior], atol=1e-12)
        assert res.summary["wrench_box_window"] == (5 if rate == 500.0 else 1)


def test_grid_rate_overlap_and_measured_rates() -> None:
    tj = _jittered(125.0, 5.0, 3)
    tw = 0.5 + _jittered(100.0, 4.0, 4)  # the wrench starts 0.5 s late and ends 0.5 s early
    res = resample(_recording(tj, smooth_q(tj), tw, np.zeros((len(tw), 6))), trim=False)
    np.testing.assert_allclose(np.diff(res.t), 0.01, atol=1e-15)
    assert res.t[0] == 0.0 and res.summary["start_s"] == pytest.approx(tw[0])
    assert res.summary["overlap_s"] == [pytest.approx(tw[0]), pytest.approx(min(tj[-1], tw[-1]))]
    np.testing.assert_allclose(res.q[0], smooth_q(np.array([tw[0]]))[0], atol=2e-6)
    assert res.summary["joint_rate_hz"] == pytest.approx(125.0, rel=2e-3)
    assert res.summary["wrench_rate_hz"] == pytest.approx(100.0, rel=2e-3)
    json.dumps(res.summary)  # the summary goes into a JSON report as it is


def test_gap_is_refused_with_topic_and_time_unless_allowed() -> None:
    tj = np.arange(0, 4.0, 0.008)
    tw = np.arange(0, 4.0, 0.01)
    tw = tw[(tw < 1.5) | (tw > 1.7)]  # 1.49 -> 1.71: a 0.22 s hole in the wrench stream
    rec = _recording(tj, smooth_q(tj), tw, np.zeros((len(tw), 6)))
    with pytest.raises(DataError, match=r"/wrench: gap of 0\.220 s at t=1\.490 s") as info:
        resample(rec)
    assert info.value.path == "synthetic.bag"
    res = resample(rec, allow_gaps=True)
    (gap,) = res.summary["gaps"]
    assert (
        gap["topic"] == "/wrench"
        and gap["length_s"] == pytest.approx(0.22)
        and gap["t_s"] == pytest.approx(1.49)
    )
    assert resample(rec, max_gap_s=0.25).summary["gaps"] == []
    # a gap outside the overlapping span does not matter
    tj_late = tj[tj > 0.3]
    tw2 = np.concatenate([[0.0], np.arange(0.25, 4.0, 0.01)])
    assert (
        resample(_recording(tj_late, smooth_q(tj_late), tw2, np.zeros((len(tw2), 6)))).summary["gaps"] == []
    )


def _min_jerk(t: np.ndarray, t0: float, T: float) -> np.ndarray:
    s = np.clip((t - t0) / T, 0, 1)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def test_idle_trimming_against_known_idle() -> None:
    idle0, move, idle1 = 1.5, 2.0, 1.0
    tj = np.arange(0, idle0 + move + idle1, 0.008)
    amp = np.array([0.5, -0.3, 0.2, 0.1, 0.4, -0.6])
    q = 0.1 + np.outer(_min_jerk(tj, idle0, move), amp)
    tw = np.arange(0, tj[-1], 0.01)
    res = resample(_recording(tj, q, tw, np.zeros((len(tw), 6))))
    # analytic crossing of the tolerance by the largest joint (|amp| = 0.6): 0.6 s(t) = tol
    tt = np.linspace(0, 1, 2_000_001)
    s = 10 * tt**3 - 15 * tt**4 + 6 * tt**5
    t_start = idle0 + move * tt[np.argmax(0.6 * s > IDLE_TOL_RAD)]
    t_end = idle0 + move * tt[np.argmax(0.6 * (1 - s) <= IDLE_TOL_RAD)]
    # trimming starts at the first joint sample past the crossing, margin kept: exact within one sample
    assert t_start - TRIM_MARGIN_S <= res.summary["trimmed_start_s"] < t_start - TRIM_MARGIN_S + 0.008
    span_end = min(tj[-1], tw[-1])
    expected_end = span_end - (t_end + TRIM_MARGIN_S)
    assert expected_end <= res.summary["trimmed_end_s"] < expected_end + 0.008
    assert res.summary["motion_found"] is True
    # the kept part starts and ends at rest, and contains the whole motion
    np.testing.assert_allclose(res.q[0], q[0], atol=IDLE_TOL_RAD)
    np.testing.assert_allclose(res.q[-1], q[-1], atol=IDLE_TOL_RAD)
    untrimmed = resample(_recording(tj, q, tw, np.zeros((len(tw), 6))), trim=False)
    assert untrimmed.summary["trimmed_start_s"] == 0.0 and untrimmed.summary["trimmed_end_s"] == 0.0
    assert len(untrimmed.t) == int(np.floor(span_end * 100 + 1e-9)) + 1


def test_slow_final_insertion_is_not_trimmed() -> None:
    """A last phase slower than any usable speed threshold is kept until it is within tol of its end."""
    tj = np.arange(0, 10.0, 0.008)
    fast, slow = 0.3, 0.004
    q = np.outer(_min_jerk(tj, 1.0, 3.0), np.full(6, fast)) + np.outer(
        _min_jerk(tj, 4.0, 5.0), np.full(6, slow)
    )
    assert np.abs(np.diff(q[tj > 4.0], axis=0)).max() / 0.008 < 0.0016  # peak speed of the slow phase [rad/s]
    tw = np.arange(0, 10.0, 0.01)
    res = resample(_recording(tj, q, tw, np.zeros((len(tw), 6))))
    tt = np.linspace(0, 1, 1_000_001)
    s = 10 * tt**3 - 15 * tt**4 + 6 * tt**5
    t_last = 4.0 + 5.0 * tt[np.argmax(slow * (1 - s) <= IDLE_TOL_RAD)]  # analytic: within tol of the end
    kept_end = res.summary["start_s"] + res.t[-1]
    assert t_last + TRIM_MARGIN_S - 0.018 <= kept_end <= t_last + TRIM_MARGIN_S  # one joint + one grid sample
    np.testing.assert_allclose(res.q[-1], q[-1], atol=IDLE_TOL_RAD)


def test_no_motion_keeps_everything() -> None:
    tj = np.arange(0, 2.0, 0.008)
    q = np.ones((len(tj), 6)) + 1e-5 * np.sin(50 * tj)[:, None]  # encoder noise only
    tw = np.arange(0, 2.0, 0.01)
    res = resample(_recording(tj, q, tw, np.zeros((len(tw), 6))))
    assert res.summary["motion_found"] is False and res.summary["trimmed_start_s"] == 0.0


def test_quaternions_sign_continuous_and_close_to_slerp() -> None:
    tp = np.arange(0, 2.0, 0.008)
    rot = Rotation.from_rotvec(np.outer(np.sin(tp), [0.3, -0.5, 1.2]) + [0.1, 2.9, 0.0])  # passes near pi
    xyzw = rot.as_quat()
    wxyz = np.hstack([xyzw[:, 3:], xyzw[:, :3]])
    flipped = wxyz * np.where(np.arange(len(tp)) % 3 == 0, -1.0, 1.0)[:, None]  # q == -q scattered around
    pose = np.hstack([np.outer(tp, [0.1, 0.2, 0.3]), flipped])
    tw = np.arange(0, 2.0, 0.01)
    rec = _recording(tp, smooth_q(tp), tw, np.zeros((len(tw), 6)), pose_t=tp, pose=pose, pose_frame="base",
                     pose_time_source="header")  # fmt: skip
    res = resample(rec, trim=False)
    assert res.pose is not None
    np.testing.assert_allclose(np.linalg.norm(res.pose[:, 3:], axis=1), 1.0, atol=1e-15)
    cont = continuous_quaternions(flipped)
    assert np.all(np.einsum("ij,ij->i", cont[1:], cont[:-1]) > 0)
    t_abs = res.summary["start_s"] + res.t
    truth = Rotation.from_rotvec(np.outer(np.sin(t_abs), [0.3, -0.5, 1.2]) + [0.1, 2.9, 0.0])
    got = Rotation.from_quat(np.hstack([res.pose[:, 4:], res.pose[:, 3:4]]))
    angle = (truth.inv() * got).magnitude()
    assert angle.max() < 1e-8, angle.max()  # componentwise spline + renormalise vs the analytic rotation
    slerp = (truth.inv() * Slerp(tp, rot)(t_abs)).magnitude()
    assert angle.max() < slerp.max() / 100  # and far closer than slerp between the samples
    np.testing.assert_allclose(res.pose[:, :3], np.outer(t_abs, [0.1, 0.2, 0.3]), atol=1e-12)


def test_bad_recordings() -> None:
    tj = np.arange(0, 1.0, 0.008)
    tw = np.arange(2.0, 3.0, 0.01)
    with pytest.raises(DataError, match="do not overlap"):
        resample(_recording(tj, smooth_q(tj), tw, np.zeros((len(tw), 6))))
    # two wrench samples inside the joints' span: the wrench is too short, overlap is not the problem
    with pytest.raises(DataError, match=r"too short: /wrench lasts 0\.008 s \(2 samples\)"):
        resample(_recording(tj, smooth_q(tj), tj[[5, 6]], np.zeros((2, 6))))
    q = smooth_q(tj)
    q[10, 2] = np.nan
    with pytest.raises(DataError, match=r"/joint_states: non-finite value at t=0\.080 s"):
        resample(_recording(tj, q, tj, np.zeros((len(tj), 6))))
    with pytest.raises(DataError, match="only 1 sample"):
        resample(_recording(tj, smooth_q(tj), tj[:1], np.zeros((1, 6))))


def test_fixtures_resample_to_the_generated_demo() -> None:
    """Every fixture: 100 Hz, idle trimmed to the margin, the gap bag refused until allowed."""
    for name in ("demo_ros1.bag", "demo_humble_sqlite3", "demo_mcap"):
        res = resample(read_recording(FIXTURES / name))
        assert res.summary["gaps"] == []
        # the generator rests until 1 s and from 4 s on; detection is a little inside, the margin outside
        kept_start, kept_end = res.summary["start_s"], res.summary["start_s"] + res.t[-1]
        assert 1.0 - TRIM_MARGIN_S < kept_start < 1.0 - TRIM_MARGIN_S + 0.15
        assert 4.0 + TRIM_MARGIN_S - 0.15 < kept_end <= 4.0 + TRIM_MARGIN_S
        assert res.summary["time_sources"]["wrench"] == "header"
        assert 0.004 < res.summary["receive_latency_s"]["wrench"] < 0.006
    gap = read_recording(FIXTURES / "demo_gap.mcap")
    with pytest.raises(DataError, match="gap of 0.26"):
        resample(gap)
    assert len(resample(gap, max_gap_s=0.27).t) == len(resample(gap, allow_gaps=True).t)


@pytest.mark.parametrize("scale", [1e3, 1e9])
def test_times_in_other_units_are_refused_even_with_allow_gaps(scale: float) -> None:
    """RTDE timestamps in ms or ns read as seconds: every interval is a "gap", and bridging them would ask
    for 2838 s (ms) or 2 TiB of grid (ns); the median interval tells, whatever --allow-gaps says."""
    tj = np.arange(0, 2.0, 0.002)
    q = np.ones((len(tj), 6)) + 0.1 * np.sin(tj)[:, None]
    rec = _recording(tj * scale, q, tj * scale, np.zeros((len(tj), 6)))
    with pytest.raises(DataError, match="median sample interval .* longer than max_gap .* not in seconds"):
        resample(rec, allow_gaps=True)
    assert resample(_recording(tj, q, tj, np.zeros((len(tj), 6)))).summary["gaps"] == []


def test_a_still_recording_is_flagged_and_a_slight_motion_is_not() -> None:
    """Joints at rest with encoder-like noise (and a 1.5 N wrench wobble): still, whatever the trimming; the
    same rest with one joint moving 3 idle tolerances is not; a pose-only recording is judged on its pose."""
    rng = np.random.default_rng(8)
    tj = np.arange(0, 3.0, 1 / 125)
    tw = np.arange(0, 3.0, 0.01)
    rest = np.tile(np.linspace(-1.0, 1.0, 6), (len(tj), 1)) + rng.normal(0, IDLE_TOL_RAD / 10, (len(tj), 6))
    w = rng.normal(0, 0.5, (len(tw), 6))
    for trim in (True, False):
        res = resample(_recording(tj, rest, tw, w), trim=trim)
        assert res.summary["still"] is True and res.t[-1] > 2.9  # converted whole: nothing to trim away
    moved = rest.copy()
    moved[:, 2] += 3 * IDLE_TOL_RAD * np.clip(tj - 1.0, 0, 1)
    assert resample(_recording(tj, moved, tw, w)).summary["still"] is False
    pose = np.tile([0.1, -0.4, 0.2, 1.0, 0.0, 0.0, 0.0], (len(tj), 1))
    pose[:, :3] += rng.normal(0, IDLE_TOL_M / 10, (len(tj), 3))
    kw = dict(joint_t=None, q=None, pose_t=tj, pose=pose, wrench_t=None, wrench=None, topics={"pose": "/p"})
    assert resample(dataclasses.replace(_recording(tj, rest, tw, w), **kw)).summary["still"] is True
    pose[:, 1] += 0.01 * np.clip(tj - 1.0, 0, 1)  # 1 cm along y
    assert resample(dataclasses.replace(_recording(tj, rest, tw, w), **kw)).summary["still"] is False


def test_a_clock_jump_bridged_by_allow_gaps_is_refused_beyond_the_longest_demonstration() -> None:
    """A 125 Hz recording whose clock jumps forward mid-motion: --allow-gaps would fill the jump with 100 Hz
    samples (1e6 s: 1e8 rows, 4.5 GB an array). Past MAX_DEMO_SECONDS it is one line naming the gap; below it
    (a 600 s jump) it is bridged as before. The 2 h jump here would have allocated 35 MB on the old code."""
    tj = np.arange(0, 4.0, 1 / 125)
    tw = np.arange(0, 4.0, 0.01)
    for jump, refused in ((2 * 3600.0, True), (600.0, False)):
        tjj, tww = tj + jump * (tj >= 2.0), tw + jump * (tw >= 2.0)
        rec = _recording(tjj, smooth_q(tj), tww, np.zeros((len(tw), 6)))
        for trim in (True, False):
            if not refused:
                res = resample(rec, allow_gaps=True, trim=trim)
                assert res.t[-1] > jump and len(res.summary["gaps"]) == 2
                continue
            with pytest.raises(
                DataError, match=r"gap of 7200\.0\d\d s at t=1\.99\d s, so the recording would last 2\.0 h"
            ) as info:
                resample(rec, allow_gaps=True, trim=trim)
            assert f"longer than the {MAX_DEMO_SECONDS / 3600:g} h" in str(info.value)
