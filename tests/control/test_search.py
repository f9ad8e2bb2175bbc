"""The search strategy on the fake robot of test_loop (no MuJoCo), and its parts against independent truths.

* the DMP without forcing term (:class:`PointAttractor`) against the closed-form critically damped response;
* the spiral against its geometry (r = b phi, the pitch between turns, the speed) and the coverage that
  motivates the pitch: every point of the disc within the capture radius of the path;
* episodes on the fake (a stiff block with a chamfered hole, no friction): a hole 3 mm from where the plan
  goes, beyond clearance + chamfer, is missed by hybrid control and found by the search (spiral and
  random), inserted to depth within the clearance; a hole beyond the search radius ends the search.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from helpers.loop import CLEARANCE, RIM, PointMassTool, descent, run_hybrid

from dmpctl import scenario
from dmpctl.control import strategies
from dmpctl.control.loop import (
    PHASE_APPROACH,
    PHASE_INSERT,
    PHASE_SEARCH,
    PHASE_SETTLE,
    STOP_SEARCH,
    Safety,
    execute,
)
from dmpctl.control.plan import ForceProfile, Plan
from dmpctl.control.strategies.search import (
    ALPHA_Z,
    BETA_Z,
    PointAttractor,
    Search,
    SearchSettings,
    Spiral,
    default_pitch,
)
from dmpctl.robot.model import RobotModel

DT = 0.01


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.load()


@pytest.fixture(scope="module")
def insert(robot):
    return descent(robot, RIM[:2], RIM[2] + 0.03, RIM[2] - 0.02, 2.0)


#: the fake's plans end INSERT_DEPTH below the rim
DEPTH = {"depth_m": scenario.INSERT_DEPTH}


def run_search(driver, traj, robot, settings: SearchSettings | None = None):
    settings = settings or SearchSettings(**DEPTH)
    safety = Safety(freeze_samples=0)  # the fake's sensor is noise-free
    return execute(driver, Plan(0, traj, ForceProfile.zero()), Search(settings), robot, safety)


# ------------------------------------------------------------------------------------------ the parts
def test_point_attractor_is_the_closed_form_critically_damped_response():
    tau, y0, g = 0.5, np.array([0.002, -0.001]), np.array([-0.003, 0.004])
    att = PointAttractor(tau, DT, y0)
    w = math.sqrt(ALPHA_Z * BETA_Z) / tau
    for k in range(1, 200):
        y = att.step(g)
        t = k * DT
        np.testing.assert_allclose(y, g - (g - y0) * (1 + w * t) * math.exp(-w * t), atol=1e-15)


def test_spiral_is_archimedean_with_the_pitch_and_speed_asked():
    st = SearchSettings(radius_m=0.01, pitch_m=0.0019, speed_m_s=0.005, max_turn_hz=1.0)
    sp = Spiral(st)
    pts = [np.zeros(2)]
    while (p := sp.next(DT)) is not None:
        pts.append(p)
    P = np.array(pts)
    # the angle turned since the start (the first step turns less than half a turn): r = b phi throughout
    r, phi = np.hypot(P[1:, 0], P[1:, 1]), np.unwrap(np.arctan2(P[1:, 1], P[1:, 0]))
    b = st.pitch_m / (2 * math.pi)
    np.testing.assert_allclose(r, b * phi, rtol=1e-9, atol=1e-15)
    step = np.hypot(*np.diff(P, axis=0).T) / DT
    assert step.max() <= st.speed_m_s * (1 + 1e-3)  # the rate at each step's midpoint: 2nd order in dt
    assert step[len(step) // 2 :].min() > 0.99 * st.speed_m_s  # away from the centre: the asked speed
    assert r.max() <= st.radius_m
    # one turn apart, the same direction is one pitch further out
    k = np.searchsorted(phi, phi[-1] - 2 * math.pi)
    assert r[-1] - r[k] == pytest.approx(st.pitch_m, rel=0.01)


def test_the_default_pitch_leaves_no_point_of_the_disc_outside_the_capture_radius():
    clearance = (scenario.HOLE_DIAMETER - scenario.PEG_DIAMETER) / 2
    capture = clearance + scenario.HOLE_CHAMFER
    assert default_pitch() <= 2 * capture  # the bound: no larger than the capture width
    st = SearchSettings(radius_m=0.01, speed_m_s=0.002)
    sp, pts = Spiral(st), [np.zeros(2)]
    while (p := sp.next(DT)) is not None:
        pts.append(p)
    P = np.array(pts)
    rng = np.random.default_rng(3)
    a, r = rng.uniform(0, 2 * math.pi, 4000), (st.radius_m - st.pitch_m) * np.sqrt(rng.uniform(size=4000))
    Q = np.column_stack([r * np.cos(a), r * np.sin(a)])
    nearest = np.min(np.linalg.norm(Q[:, None, :] - P[None, ::2, :], axis=2), axis=1)
    # every hole within the searched disc passes within half a pitch: about the clearance, inside the capture
    assert nearest.max() <= 0.5 * st.pitch_m + st.speed_m_s * 2 * DT
    assert nearest.max() < capture


def test_registry_lists_the_strategies_in_order_and_refuses_unknown_names():
    assert strategies.names()[:4] == ("positional", "hybrid", "search", "ilc")
    assert strategies.parse("search, positional") == ("positional", "search")
    assert strategies.parse("all") == strategies.names()
    with pytest.raises(ValueError, match="unknown strategy 'spiral'; known: positional, hybrid, search"):
        strategies.parse("positional,spiral")
    assert strategies.module("search").NEEDS_WRENCH and not strategies.module("positional").NEEDS_WRENCH


# ------------------------------------------------------------------------------------------ episodes
@pytest.mark.parametrize("angle", [0.0, 135.0, 250.0])
def test_search_finds_a_hole_hybrid_control_misses(robot, insert, angle):
    off = 0.003 * np.array([math.cos(math.radians(angle)), math.sin(math.radians(angle)), 0.0])
    rim = RIM + off  # 3 mm: beyond clearance + chamfer (1.9 mm), the peg lands on the flat top
    hyb = PointMassTool(robot, insert.q[0], rim)
    run_hybrid(hyb, insert, ForceProfile.zero(), robot, force_limit_n=200.0)
    assert hyb.insertion_depth() < 0.002  # held up on the top
    drv = PointMassTool(robot, insert.q[0], rim)
    log = run_search(drv, insert, robot)
    assert log.outcome == "completed", log.reason
    assert (
        drv.insertion_depth() > 0.018 and drv.lateral_offset() <= CLEARANCE + 1e-5
    )  # (the wall is a spring)
    # the phases in order: approach, search, insertion, settle
    seen = [p for i, p in enumerate(log.phase) if i == 0 or p != log.phase[i - 1]]
    assert [p for p in seen if p != 0] == [PHASE_APPROACH, PHASE_SEARCH, PHASE_INSERT, PHASE_SETTLE]
    info = log.info
    assert info["outcome"] == "inserted" and info["contact_on"] == "top"
    # where the search found the hole is the hole's offset, to within the clearance
    assert np.hypot(*(np.asarray(info["found_xy_m"]) - off[:2])) < CLEARANCE + 0.0002
    # the time index stood still while searching
    s_search = log.s[log.phase == PHASE_SEARCH]
    assert np.ptp(s_search) == 0.0
    assert log.peak_force < 60.0


def test_random_search_finds_it_too(robot, insert):
    rim = RIM + np.array([-0.0025, 0.0015, 0.0])
    drv = PointMassTool(robot, insert.q[0], rim)
    log = run_search(drv, insert, robot, SearchSettings(pattern="random", seed=1, radius_m=0.004, **DEPTH))
    assert log.outcome == "completed", log.reason
    assert (
        drv.insertion_depth() > 0.018 and drv.lateral_offset() <= CLEARANCE + 1e-5
    )  # (the wall is a spring)


def test_a_hole_beyond_the_search_radius_ends_the_search(robot, insert):
    rim = RIM + np.array([0.015, 0.0, 0.0])
    drv = PointMassTool(robot, insert.q[0], rim)
    st = replace(SearchSettings(**DEPTH), radius_m=0.004, time_limit_s=20.0)
    log = run_search(drv, insert, robot, st)
    assert log.outcome == "stopped" and log.stop == STOP_SEARCH and "within 4 mm" in log.reason
    assert drv.insertion_depth() < 0.001 and drv.stops >= 1
    searched = log.phase == PHASE_SEARCH
    # the search pressed with its force (mean over the search, the fake has no friction or noise)
    assert np.mean(log.wrench[searched, 2][50:]) == pytest.approx(st.press_n, rel=0.1)
    assert np.hypot(log.offset[searched, 0], log.offset[searched, 1]).max() <= st.radius_m + 0.0005


class _BlockedBore(PointMassTool):
    """The fake's chamfered hole with a floor at the bottom of its chamfer: the peg sinks into the chamfer
    but never past it (as a misaligned peg rests on a tight bore's edge)."""

    def contact(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        f = super().contact(p, v)
        pen = -(p[2] - self.rim[2]) - 0.0011  # the floor 1.1 mm below the rim, under the 1 mm chamfer
        if pen > 0:
            f[2] += self.k_env * pen - self.d_env * min(v[2], 0.0)
        return f


def test_a_rejected_candidate_is_not_taken_up_again_at_the_same_spot(robot, insert):
    """A peg that drops into the chamfer but cannot enter the bore is rejected (it never reaches confirm_m);
    the next candidate must lie half a pitch on, so the spiral goes on searching. Before, the peg still
    resting in the chamfer was a new candidate at the next tick: the search cycled at one spot."""
    rim = RIM + np.array([0.0015, 0.0, 0.0])  # the contact lands on the chamfer
    drv = _BlockedBore(robot, insert.q[0], rim)
    st = replace(SearchSettings(**DEPTH), radius_m=0.006, time_limit_s=6.0)
    log = run_search(drv, insert, robot, st)
    assert log.stop == STOP_SEARCH, log.reason
    info = log.info
    assert info["rejected_candidates"] >= 1 and drv.insertion_depth() < 0.0012
    t_search = log.t[log.phase == PHASE_SEARCH][0]
    searching = (log.phase == PHASE_SEARCH) & (log.t > t_search + 0.5 * st.time_limit_s)
    # in the second half of the search the tool still travels the spiral, not held at one spot (measured: it
    # spans 2.0 mm there, after 7 candidates in all; cycling at one spot, 0.02 mm)
    xy = log.offset[searching, :2]
    assert np.hypot(*(xy.max(0) - xy.min(0))) > 0.5 * st.pitch_m
    assert info["rejected_candidates"] >= 3
