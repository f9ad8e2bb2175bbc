"""The scripted teacher: the human-like path (pure numpy) and the demonstration on the simulated arm."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.signal import butter, sosfiltfilt

from dmpctl.control.teacher import (
    PRE_INSERT_HEIGHT,
    S_INSERT_END,
    S_RELEASE_END,
    S_SEAT_END,
    S_TRANSPORT_END,
    SEAT_RAMP,
    TOUCH_DISTANCE,
    TOUCH_HEIGHT,
    UNPRESS,
    Hand,
    TrueTipIK,
    demonstration_path,
    hand_press,
    hand_target,
    min_jerk,
    teach,
    touch_phases,
)
from dmpctl.drivers.sim import SimDriver
from dmpctl.robot.model import RobotModel
from dmpctl.scenario import HOLE_DEPTH, INSERT_DEPTH, TAUGHT_HOLE_TOP, UR_JOINTS
from dmpctl.sim.errors import SimErrors
from dmpctl.sim.scene import Q_REF, Scene

ROOT = Path(__file__).resolve().parents[2]
HOLE = np.array([0.012, -0.43, 0.05])  # any hole: the path is defined relative to it


def _paths(n: int = 6, seed: int = 3, **kw):
    rng = np.random.default_rng(seed)
    if kw.get("descent") == "touch":
        kw.setdefault("insert_depth", HOLE_DEPTH)
    return [demonstration_path(k, n, rng, hole_top=HOLE, **kw) for k in range(n)]


# ---------------------------------------------------------------------------------------------- the path
def test_min_jerk_is_the_quintic_with_zero_end_velocity_and_acceleration():
    s = np.linspace(0, 1, 2001)
    y = min_jerk(s)
    assert y[0] == 0.0 and y[-1] == 1.0 and min_jerk(np.array(0.5)) == pytest.approx(0.5, abs=1e-15)
    # its derivatives are 30 s²(1 − s)² and 60 s(1 − s)(1 − 2s): both vanish at the ends
    h = s[1]
    v = np.diff(y) / h
    mid = s[:-1] + h / 2
    np.testing.assert_allclose(v, 30 * mid**2 * (1 - mid) ** 2, atol=1e-5)
    a = np.diff(y, 2) / h**2
    np.testing.assert_allclose(a, 60 * s[1:-1] * (1 - s[1:-1]) * (1 - 2 * s[1:-1]), atol=1e-4)
    assert np.all(min_jerk(np.array([-1.0, 2.0])) == [0.0, 1.0])


@pytest.mark.parametrize("descent", ["direct", "touch"])
def test_path_starts_beside_and_above_the_hole_and_ends_inserted(descent):
    for p in _paths(descent=descent):
        assert np.allclose(np.diff(p.t), 1 / 125.0) and p.t[0] == 0.0
        idle0 = p.t[np.argmax(p.s > 0)]
        idle1 = p.t[-1] - p.t[np.flatnonzero(p.s < 1)[-1]]
        assert 0.29 <= idle0 <= 0.61 and 0.29 <= idle1 <= 0.61
        # at rest in both idles (no tremor there): the hand waits, then lets go of the arm
        assert np.ptp(p.P[p.s == 0], axis=0).max() == 0.0 and np.ptp(p.P[p.s == 1], axis=0).max() == 0.0
        start = p.P[0] - HOLE
        depth = HOLE_DEPTH if descent == "touch" else INSERT_DEPTH
        assert 0.15 <= np.hypot(*start[:2]) <= 0.26 and 0.12 <= start[2] <= 0.20
        np.testing.assert_allclose(p.P[-1], HOLE - [0, 0, depth], atol=1e-15)
        # tool tilted a few degrees at the start, straight down (up to a small yaw) from the transport's end
        tilt0 = np.degrees(np.arccos(-p.R[0][2, 2]))
        assert 0.0 < tilt0 < 6.0
        np.testing.assert_allclose(p.R[-1][:, 2], [0, 0, -1], atol=1e-12)


def test_durations_spread_over_six_to_twelve_seconds():
    motion = [p.t[p.s < 1][-1] - p.t[p.s > 0][0] for p in _paths(8)]
    assert min(motion) >= 6.1 and max(motion) <= 11.9
    assert np.all(np.diff(motion) > 0)  # spread evenly, ±0.3 s, so still ordered
    assert max(motion) - min(motion) > 4.0


def test_transport_bulges_to_one_preferred_side_and_pauses_above_the_hole():
    for p in _paths(8, seed=11):
        pre = HOLE + [0, 0, PRE_INSERT_HEIGHT]
        move = (p.s > 0) & (p.s < S_TRANSPORT_END)
        chord = pre - p.P[0]
        mid = p.P[move][len(p.P[move]) // 2] - p.P[0]
        # left of the direction of travel (seen from above), well off the straight line, for every demo
        side = np.cross([*chord[:2], 0.0], [*mid[:2], 0.0])[2]
        assert side > 0 and side / np.linalg.norm(chord[:2]) > 0.01  # > 10 mm off the chord
        pause = (p.s >= S_TRANSPORT_END) & (p.s < p.s_descent)
        assert pause.sum() > 0.03 * len(p.s)
        assert np.abs(p.P[pause] - pre).max() <= 3 * 0.05e-3 + 1e-12  # only the tremor moves it


def test_tremor_is_physiological_8_to_11_hz_and_a_tenth_of_a_millimetre():
    p = _paths(1, seed=5)[0]
    free = (p.s > 0.05) & (p.s < S_TRANSPORT_END - 0.05)
    sos = butter(4, 5.0, "highpass", fs=125.0, output="sos")
    hp = sosfiltfilt(sos, p.P[free], axis=0)[100:-100]
    spec = np.abs(np.fft.rfft(hp, axis=0)).sum(axis=1)
    f = np.fft.rfftfreq(len(hp), 1 / 125.0)
    assert 8.0 <= f[np.argmax(spec)] <= 11.0
    assert 0.01e-3 < hp.std() < 0.15e-3


def test_touch_descent_comes_down_beside_the_hole_slides_in_and_goes_straight_down():
    for p in _paths(6, seed=4, descent="touch"):
        s_touch, s_slide, s_in = touch_phases(p.s_descent)
        i_touch, i_slide, i_in = (int(np.argmax(p.s >= v)) for v in (s_touch, s_slide, s_in))
        touch = p.P[i_touch] - HOLE
        start = p.P[0] - HOLE
        # on the surface, 3.5–5.5 mm from the axis, on the side the teacher came from, arriving at rest
        assert touch[2] == pytest.approx(0.0, abs=1e-12)
        assert TOUCH_DISTANCE[0] - 1e-9 <= np.hypot(*touch[:2]) <= TOUCH_DISTANCE[1] + 1e-9
        cos = touch[:2] @ start[:2] / (np.hypot(*touch[:2]) * np.hypot(*start[:2]))
        assert cos > np.cos(np.radians(1.0))
        assert np.linalg.norm(p.P[i_touch + 1] - p.P[i_touch - 1]) * 100 / 2 < 1e-3  # < 1 mm/s
        pause = (p.s >= S_TRANSPORT_END) & (p.s < p.s_descent)
        assert np.abs(p.P[pause, 2] - (HOLE[2] + TOUCH_HEIGHT)).max() <= 3 * 0.05e-3 + 1e-12  # tremor only
        # it rests there while the hand presses, then slides at the rim's height over to the axis
        np.testing.assert_allclose(
            p.P[i_touch:i_slide], np.tile(p.P[i_touch], (i_slide - i_touch, 1)), atol=1e-12
        )
        slide = p.P[i_slide:i_in]
        np.testing.assert_allclose(slide[:, 2], HOLE[2], atol=1e-12)
        assert np.all(np.diff(np.hypot(*(slide[:, :2] - HOLE[:2]).T)) <= 1e-15)
        # then straight down the axis to the bottom
        below = p.P[i_in:]
        np.testing.assert_allclose(below[:, :2], np.tile(HOLE[:2], (len(below), 1)), atol=1e-12)
        assert np.all(np.diff(below[:, 2]) <= 1e-15)
    with pytest.raises(ValueError, match="descent"):
        demonstration_path(0, 1, np.random.default_rng(0), descent="sideways")


def test_fixture_demonstration_is_this_path_through_the_nominal_kinematics():
    """fixtures/demos/demo_01.csv was made by make_fixtures with demonstration_path: FK of its joints is it."""
    spec = importlib.util.spec_from_file_location("make_fixtures", ROOT / "fixtures" / "make_fixtures.py")
    mf = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mf)
    path = demonstration_path(0, mf.N_DEMOS, np.random.default_rng(mf.SEED), rate_hz=mf.RATE)
    df = pd.read_csv(ROOT / "fixtures" / "demos" / "demo_01.csv")
    p, rot = RobotModel.load().fk_batch(df[list(UR_JOINTS)].to_numpy())
    np.testing.assert_allclose(df["t"], path.t, atol=1e-9)
    assert np.abs(p - path.P).max() < 1e-6  # the CSV keeps 9 significant digits
    assert np.abs(rot - path.R).max() < 1e-6


# ------------------------------------------------------------------------------------------------ the hand
def test_hand_presses_only_at_rest_on_a_contact_and_lets_go():
    rng = np.random.default_rng(8)
    path = demonstration_path(
        0, 1, rng, rate_hz=100.0, hole_top=HOLE, insert_depth=HOLE_DEPTH, descent="touch"
    )
    hand = Hand.draw(rng)
    press = hand_press(path, hand)
    s = path.s
    s_touch, s_slide, s_in = touch_phases(path.s_descent)
    assert 3.0 <= hand.touch <= 6.0 and 6.0 <= hand.seat <= 9.0
    assert np.all(press[s < s_touch] == 0.0)  # nothing while moving down onto the surface: no impact
    np.testing.assert_allclose(press[(s >= s_slide) & (s < s_in)], hand.touch, rtol=1e-12)  # sliding
    free = (s >= s_in + UNPRESS * (S_INSERT_END - s_in)) & (s <= S_INSERT_END)
    assert np.all(press[free] == 0.0)  # down the bore: the peg slides freely
    np.testing.assert_allclose(
        press[(s >= S_INSERT_END + SEAT_RAMP) & (s <= S_SEAT_END)], hand.seat, rtol=1e-12
    )
    assert np.all(press[s >= S_RELEASE_END] == 0.0)
    off = hand_target(path, hand) - path.P
    assert np.all(off[:, :2] == 0.0)
    np.testing.assert_allclose(off[:, 2], -press / hand.stiffness[2], rtol=0, atol=1e-15)


# ------------------------------------------------------------------------------------- on the simulated arm
def test_true_tip_ik_solves_the_simulated_arm_not_the_nominal_one():
    scene = Scene(SimErrors(seed=4))
    ik = TrueTipIK(scene)
    target = np.array([0.03, -0.47, 0.09])
    R = np.diag([1.0, -1.0, -1.0])
    q = ik.solve(target, R, Q_REF)
    scene.set_joints(q)
    np.testing.assert_allclose(scene.peg_tip_base(), target, atol=1e-9)
    _, R_site = scene.site_pose_base(scene.ids.tip_site)
    np.testing.assert_allclose(R_site, R, atol=1e-9)
    p_nominal, _ = RobotModel.load().fk_batch(q[None])
    assert np.linalg.norm(p_nominal[0] - target) > 1e-3  # the calibration error the teacher does not see


@pytest.fixture(scope="module")
def demo():
    """One demonstration on a robot whose hole is 1.5 mm from where the pipeline thinks (> the clearance)."""
    driver = SimDriver(SimErrors(seed=2, hole_estimate_mm=1.5), seed=7)
    d = teach(driver, 0, 1, np.random.default_rng(12))
    return d


def test_teacher_seats_the_peg_in_the_true_hole(demo):
    assert not demo.protective_stop and demo.inserted and demo.seated
    assert demo.final_depth == pytest.approx(HOLE_DEPTH, abs=0.3e-3)
    assert demo.final_lateral < 0.1e-3  # centred in the true hole at the end
    # ... which is 1.5 mm from the nominal one: the teacher saw the true hole
    assert np.linalg.norm(demo.hole_true[:2] - TAUGHT_HOLE_TOP[:2]) == pytest.approx(1.5e-3, rel=1e-6)
    assert np.linalg.norm(demo.tip_true[-1, :2] - TAUGHT_HOLE_TOP[:2]) > 1.3e-3
    # first contact: on the surface beside the hole (touch-down), not in it
    first = np.argmax(demo.in_contact)
    assert demo.in_contact.any() and abs(demo.depth[first]) < 0.1e-3
    assert np.linalg.norm(demo.tip_true[first, :2] - demo.hole_true[:2]) > 3e-3


def test_recorded_streams_are_125_hz_joints_and_100_hz_wrench_on_the_physics_clock(demo):
    np.testing.assert_allclose(np.diff(demo.t_joint), 0.008, atol=1e-12)
    np.testing.assert_allclose(np.diff(demo.t_wrench), 0.010, atol=1e-12)
    assert demo.q.shape == (len(demo.t_joint), 6) and demo.wrench.shape == (len(demo.t_wrench), 6)
    # continuous motion within the UR5's joint speed limit (pi rad/s)
    assert np.abs(np.diff(demo.q, axis=0)).max() < np.pi * 0.008
    # the recorded joints are the arm's: at rest at the end they are the last command
    np.testing.assert_allclose(demo.q[-1], demo.q_cmd[-1], atol=1e-4)


def test_the_demonstrated_forces_are_the_press_the_slide_and_the_seat(demo):
    """The FT300 record carries what the hand did: ~touch N while sliding on the surface, ~seat N on the
    bottom (hand and arm in series: a little less than meant), nothing in the bore and after letting go."""
    R = demo.path.R[-1] @ np.array(
        [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    )  # sensor axes, tool down
    fz = (demo.wrench[:, :3] @ R.T)[:, 2]  # base z: the surface pushes the tool up
    s = np.interp(demo.t_wrench, demo.path.t, demo.path.s)
    _, s_slide, s_in = touch_phases(demo.path.s_descent)
    sliding = (s > s_slide + 0.01) & (s < s_in - 0.01)
    assert np.median(fz[sliding]) == pytest.approx(demo.hand.touch, rel=0.3)
    seat = (s > S_INSERT_END + SEAT_RAMP) & (s < S_SEAT_END)
    assert np.median(fz[seat]) == pytest.approx(demo.hand.seat, rel=0.3)
    bore = (s > s_in + 0.4 * (S_INSERT_END - s_in)) & (s < S_INSERT_END - 0.01)
    assert np.abs(fz[bore]).max() < 1.0
    assert np.linalg.norm(demo.wrench[demo.t_wrench > demo.t_wrench[-1] - 0.2, :3], axis=1).max() < 0.6
