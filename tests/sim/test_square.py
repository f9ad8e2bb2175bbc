"""The square peg and hole (dmpctl.sim.square) against their analytic geometry, seen by MuJoCo's collider.

Independent truths: the hole's wall distance from its axis is b / max(|cos φ|, |sin φ|) for a square of half
side b (ray casting), the peg's free travel in the bore is the clearance (collision distance), and a centred
peg pushed straight down goes in while it is turned by less than :func:`dmpctl.pegs.square_yaw_tolerance_rad`
and stops on the chamfer, as deep as the geometry says, when turned by more (contact physics).
(``mj_geomDistance`` of the two meshes is right while they touch or overlap, but with libccd it reports
overlaps for a turned peg 0.25 mm from the walls: it is not used for the yaw.)
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from helpers.sim import vertical_path

from dmpctl import pegs, scenario
from dmpctl.drivers.sim import SimDriver
from dmpctl.sim import scene as S
from dmpctl.sim.errors import SimErrors

B = pegs.SQUARE_HOLE_SIDE / 2
CH = pegs.SQUARE_HOLE_CHAMFER


@pytest.fixture(scope="module")
def square() -> S.Scene:
    return S.Scene(peg="square")


def _ray(sc: S.Scene, origin_base: np.ndarray, u_base: np.ndarray) -> float:
    group = np.zeros(6, dtype=np.uint8)
    group[0] = 1  # the block (the arm's render meshes are group 1)
    gid = np.zeros(1, dtype=np.int32)
    return mujoco.mj_ray(
        sc.model, sc.data, sc.base_to_world(origin_base), sc.R_wb @ u_base, group, 1, -1, gid
    )


@pytest.mark.parametrize("yaw_deg", [0.0, 12.5, -30.0])
def test_hole_walls_are_a_square_with_its_chamfer_turned_by_the_yaw(square: S.Scene, yaw_deg: float) -> None:
    sc = square
    sc.set_hole(np.asarray(scenario.TAUGHT_HOLE_TOP), np.radians(yaw_deg))
    assert sc.hole_yaw_true == pytest.approx(np.radians(yaw_deg), abs=1e-15)  # no errors: as told
    for depth, half in ((0.010, B), (0.025, B), (0.0003, B + CH - 0.0003)):
        centre = sc.hole_true - [0, 0, depth]
        for phi in np.linspace(0, 2 * np.pi, 73)[:-1] + 1e-3:  # not exactly along a seam
            rel = phi - np.radians(yaw_deg)
            u = np.array([np.cos(phi), np.sin(phi), 0.0])
            expect = half / max(abs(np.cos(rel)), abs(np.sin(rel)))
            assert _ray(sc, centre, u) == pytest.approx(expect, abs=1e-9), (depth, phi)
    # the round block is not turned: a round hole has no yaw
    rnd = S.Scene()
    rnd.set_hole(np.asarray(scenario.TAUGHT_HOLE_TOP), 0.3)
    q = rnd.data.mocap_quat[rnd.ids.block_mocap]
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, q)
    assert np.abs(rnd.R_wb.T @ R.reshape(3, 3) - np.eye(3)).max() < 1e-12


def _peg_distance(sc: S.Scene, shift: np.ndarray, yaw: float) -> float:
    """Smallest collision distance between the peg (tip 12 mm down the bore) and the walls, the hole shifted by
    ``shift`` (base frame) and turned by ``yaw`` against the peg."""
    peg = mujoco.mj_name2id(sc.model, mujoco.mjtObj.mjOBJ_GEOM, "peg")
    sc.set_hole(np.asarray(scenario.TAUGHT_HOLE_TOP), yaw)
    sc.data.mocap_pos[sc.ids.block_mocap] = sc.base_to_world(sc.hole_true - shift)
    mujoco.mj_kinematics(sc.model, sc.data)
    fromto = np.zeros(6)
    return min(mujoco.mj_geomDistance(sc.model, sc.data, peg, g, 0.01, fromto) for g in sc.ids.block_geoms)


def _bisect(inside, lo: float, hi: float) -> float:
    assert inside(lo) and not inside(hi)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if inside(mid) else (lo, mid)
    return lo


def test_peg_free_travel_in_the_bore_is_the_clearance(square: S.Scene) -> None:
    sc = square
    q = S.solve_tip_ik(S.Scene(), scenario.TAUGHT_HOLE_TOP - [0, 0, 0.012])
    sc.set_joints(q)
    clearance = pegs.SQUARE.clearance_m
    for u in (np.array([1.0, 0, 0]), np.array([0, -1.0, 0])):  # towards a face: exactly the clearance
        travel = _bisect(lambda d, u=u: _peg_distance(sc, d * u, 0.0) > 0, 0.0, 0.002)
        assert travel == pytest.approx(clearance, abs=2e-7)
    sc.set_hole(np.asarray(scenario.TAUGHT_HOLE_TOP))


def test_a_turned_peg_stops_on_the_chamfer_where_geometry_says() -> None:
    """Position control straight down: turned by less than the bore's 5.39° it goes in; by more it stops on
    the chamfer at 6.4 mm − (a cos θ + (a − e) sin θ) + c_end below the rim (a = 5, e = c_end = 0.5 mm)."""
    drv = SimDriver(SimErrors.none(), force_limit_n=1e9, peg="square")
    qs, qds = vertical_path((0.0, 0.0), 0.005, -0.004, speed=0.01)
    a, e, c = pegs.SQUARE_PEG_SIDE / 2, pegs.SQUARE_PEG_EDGE_CHAMFER, pegs.SQUARE_PEG_END_CHAMFER
    tol = np.degrees(pegs.square_yaw_tolerance_rad())
    assert tol == pytest.approx(5.39, abs=0.01)
    for yaw_deg in (0.0, tol - 0.3, -(tol - 0.3), tol + 0.4, 8.0, -15.0):
        th = np.radians(yaw_deg)
        drv.reset(qs[0], np.asarray(scenario.TAUGHT_HOLE_TOP), -th)  # the hole turned against the peg
        for q, qd in zip(qs, qds, strict=True):
            drv.servo(q, qd)
        for _ in range(30):
            drv.servo(qs[-1], np.zeros(6))
        th = abs(th)
        if abs(yaw_deg) < tol:
            assert drv.insertion_depth() == pytest.approx(0.004, abs=2e-4)
        else:
            stop = B + CH - (a * np.cos(th) + (a - e) * np.sin(th)) + c
            # pressed by the stiff arm, the contact gives a little (well below a tenth of a millimetre)
            assert drv.insertion_depth() == pytest.approx(stop, abs=8e-5), yaw_deg


def test_hole_yaw_error_is_bounded_seeded_and_per_hole() -> None:
    e = SimErrors(3)
    rims = [np.array([0.01 * k, -0.45, 0.05]) for k in range(200)]
    yaw = np.array([e.hole_yaw_offset(r) for r in rims])
    bound = np.radians(e.hole_yaw_deg)
    assert np.all(np.abs(yaw) <= bound) and np.abs(yaw).max() > 0.9 * bound  # uniform in ±bound
    assert e.hole_yaw_offset(rims[5]) == SimErrors(3).hole_yaw_offset(rims[5])
    assert SimErrors(4).hole_yaw_offset(rims[5]) != yaw[5]
    assert e.with_(hole_yaw_deg=0.0).hole_yaw_offset(rims[5]) == 0.0
    assert e.scaled(2.0).hole_yaw_offset(rims[5]) == pytest.approx(2 * yaw[5])
    # the 0.38° of two touch-ups 60 mm apart, each 0.2 mm off
    assert e.hole_yaw_deg == pytest.approx(np.degrees(np.arctan(0.4 / 60)))
    sc = S.Scene(e, peg="square")
    sc.set_hole(rims[5], 0.1)
    assert sc.hole_yaw_true == pytest.approx(0.1 + yaw[5])
