"""The hole's diameter as a parameter of the simulated cell (issue 20, item 1): the polygon built within 5 % of
the radial clearance, the criterion on the cell's own clearance, bad diameters refused, the default cell
untouched, and the peg's peak penetration into the block under a 60 N press at 1.8 and 0.6 mm clearance."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from helpers.sim import nominal_scene, vertical_path

from dmpctl import pegs, scenario
from dmpctl.drivers.sim import SimDriver
from dmpctl.sim import insertion
from dmpctl.sim import scene as S

#: Diametral clearances [mm] whose holes are built here: the issue's study values and the tightest one.
CLEARANCES_MM = (0.6, 0.2, 0.1, 0.062)


def _diameter(clearance_mm: float) -> float:
    return (scenario.PEG_DIAMETER * 1000.0 + clearance_mm) / 1000.0


def _free_radius(sc: S.Scene, depth: float, n_rays: int = 1441) -> np.ndarray:
    """The wall's distance from the hole's axis at ``depth`` below the rim, by ray casting (block geoms only)."""
    geomgroup = np.zeros(6, dtype=np.uint8)
    geomgroup[0] = 1
    gid = np.zeros(1, dtype=np.int32)
    centre = sc.base_to_world(sc.hole_true - [0, 0, depth])
    out = []
    for phi in np.linspace(0, 2 * np.pi, n_rays, endpoint=False) + 1e-4:
        u = sc.R_wb @ np.array([np.cos(phi), np.sin(phi), 0.0])
        out.append(mujoco.mj_ray(sc.model, sc.data, centre, u, geomgroup, 1, -1, gid))
    return np.array(out)


@pytest.mark.parametrize("clearance_mm", CLEARANCES_MM)
def test_hole_polygon_is_within_five_percent_of_the_radial_clearance(clearance_mm: float) -> None:
    """Measured by rays: in the bore the free radius is never below the hole's and never above it by more than
    5 % of the radial clearance; on the chamfer (1 mm wider at the rim) the same polygon, its error growing
    with the radius."""
    d = _diameter(clearance_mm)
    sc = S.Scene(hole_diameter=d)
    n = pegs.hole_sectors(d)
    assert n % 8 == 0 and 24 <= n <= pegs.MAX_SECTORS
    radial = (d - scenario.PEG_DIAMETER) / 2
    for depth in (0.010, 0.025):
        free = _free_radius(sc, depth)
        assert free.min() >= d / 2 - 1e-9, (depth, free.min())
        assert free.max() - d / 2 <= pegs.MAX_POLYGON_ERROR * radial, (depth, (free.max() - d / 2) / radial)
    r = d / 2 + scenario.HOLE_CHAMFER - 0.0003
    free = _free_radius(sc, 0.0003)
    assert r - 1e-9 <= free.min() and free.max() <= r / math.cos(math.pi / n) + 1e-9
    assert pegs.polygon_error_m(d, n) <= pegs.MAX_POLYGON_ERROR * radial < pegs.polygon_error_m(d, n - 8)


def test_thesis_hole_is_todays_cell() -> None:
    """No diameter, or 12 mm: the 24 sectors of before (5.75 % of its clearance, kept so make demo does not
    move), the same vertices, the same criterion."""
    assert pegs.hole_sectors(scenario.HOLE_DIAMETER) == S.N_SECTORS == 24
    assert pegs.polygon_error_m(scenario.HOLE_DIAMETER, 24) / pegs.ROUND.clearance_m == pytest.approx(
        0.0575, abs=1e-4
    )
    a, b = S.Scene(), S.Scene(hole_diameter=0.012)
    sectors = [k for k in range(a.model.nmesh) if a.model.mesh(k).name.startswith("hole_sector_")]
    assert len(sectors) == 24 and a.model.ngeom == b.model.ngeom and a.model.nmesh == b.model.nmesh
    assert np.array_equal(a.model.mesh_vert, b.model.mesh_vert)
    assert np.array_equal(a.model.geom_size, b.model.geom_size)
    assert a.cell is b.cell is pegs.ROUND
    assert insertion.lateral_tol(a.cell) == insertion.LATERAL_TOL_M == pytest.approx(0.95e-3, abs=1e-15)
    assert insertion.criteria(a.cell) == insertion.criteria(None)


def test_criterion_uses_the_cells_clearance() -> None:
    """A tip 0.5 mm off the axis, 15 mm deep: inserted in the thesis's hole (0.9 mm radial), impossible in a
    0.6 mm-clearance one (0.3 mm radial): missed there. The tolerance is the radial clearance + 5.6 % of it."""
    tight = pegs.round_cell(_diameter(0.6))
    assert tight.name == "round" and tight.diametral_clearance_m == pytest.approx(0.6e-3, abs=1e-12)
    assert insertion.lateral_tol(tight) == pytest.approx(0.3e-3 * (1 + 0.05 / 0.9), rel=1e-9)
    assert insertion.judge(0.015, 0.5e-3) == insertion.INSERTED
    assert insertion.judge(0.015, 0.5e-3, tight) == insertion.MISSED
    assert insertion.judge(0.015, 0.3e-3, tight) == insertion.INSERTED
    assert insertion.min_depth(tight) == insertion.MIN_DEPTH_M
    assert tight.capture_m == pytest.approx(0.3e-3 + scenario.HOLE_CHAMFER, abs=1e-12)
    drv = SimDriver(hole_diameter=_diameter(0.6))
    assert drv.cell == tight and drv.peg == "round"
    drv.close()


@pytest.mark.parametrize(
    ("diameter_mm", "peg", "match"),
    [
        (10.2, "round", "larger than the 10.2 mm peg"),
        (10.0, "round", "larger than the 10.2 mm peg"),
        (-12.0, "round", "larger than the 10.2 mm peg"),
        (31.0, "round", "more than 3 x the 10.2 mm peg"),
        (float("nan"), "round", "not a diameter"),
        (10.25, "round", "more than 128 sectors"),
        (12.0, "square", "10.8 mm square"),
    ],
)
def test_holes_the_cell_cannot_build_are_refused(diameter_mm: float, peg: str, match: str) -> None:
    with pytest.raises(ValueError, match=match) as err:
        pegs.check_hole_diameter(diameter_mm / 1000.0, peg)
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match=match):
        S.build_spec(peg=peg, hole_diameter=diameter_mm / 1000.0)


def test_tightest_hole_is_the_one_the_sector_limit_allows() -> None:
    d = pegs.min_hole_diameter_m()
    assert d == pytest.approx(0.010262, abs=1e-9)
    assert pegs.hole_sectors(d) <= pegs.MAX_SECTORS
    with pytest.raises(ValueError, match="sectors"):
        pegs.hole_sectors(d - 2e-6)


# --- contact: the peak penetration under the 60 N guard -----------------------------------------------------------
#: The loop's force guard in the simulation [N] (dmpctl.episodes.sim_cell.SIM_FORCE_LIMIT_N).
PRESS_N = 60.0
#: The issue's bound: peak interpenetration at most this fraction of the radial clearance.
MAX_PENETRATION = 0.20


def _penetration(drv: SimDriver) -> float:
    """The deepest contact between the tool and the block now [m] (MuJoCo's contact distance, > 0 = overlap)."""
    d, ids = drv.scene.data, drv.scene.ids
    deepest = 0.0
    for i in range(d.ncon):
        c = d.contact[i]
        if (int(c.geom1) in ids.tool_geoms) != (int(c.geom2) in ids.tool_geoms):
            deepest = max(deepest, -float(c.dist))
    return deepest


def _normals(drv: SimDriver) -> np.ndarray:
    """The normals (world axes) of the tool's contacts with the block now, (n, 3)."""
    d, ids = drv.scene.data, drv.scene.ids
    tool = [(int(d.contact[i].geom1) in ids.tool_geoms) != (int(d.contact[i].geom2) in ids.tool_geoms)
            for i in range(d.ncon)]  # fmt: skip
    return np.array([d.contact[i].frame[:3] for i in range(d.ncon) if tool[i]])


def _press(
    drv: SimDriver, q: np.ndarray, p: np.ndarray, direction: np.ndarray, step: float
) -> tuple[float, float]:
    """Move the commanded tip from ``p`` along ``direction`` by ``step`` per 10 ms until the contact force reaches
    :data:`PRESS_N`, then hold 0.3 s stepping 1 ms; (peak penetration [m], mean force of the hold [N])."""
    scene = nominal_scene()
    peak, off = 0.0, 0.0
    while drv.contact_force() < PRESS_N:
        off += step
        assert off < 0.02, "never reached the press"
        q = S.solve_tip_ik(scene, p + off * direction, q_seed=q)
        drv.servo(q, np.zeros(6))
        peak = max(peak, _penetration(drv))
    m, d = drv.scene.model, drv.scene.data
    forces = []
    for _ in range(300):
        mujoco.mj_step(m, d)
        peak = max(peak, _penetration(drv))
        forces.append(float(np.linalg.norm(drv.sensor.true_sensor()[:3])))
    return peak, float(np.mean(forces))


@pytest.mark.parametrize("clearance_mm", [1.8, 0.6])
def test_peak_penetration_under_the_60_n_press(clearance_mm: float) -> None:
    """The peg pressed with 60 N on the block's top beside the hole (axial) and against the bore's wall 15 mm
    down (lateral): its deepest contact stays within 20 % of the radial clearance.

    Measured (MuJoCo 4.2, the contact parameters of dmpctl.sim.scene; the command ramped 4 µm (axial) and
    8 µm (lateral) per 10 ms, sampled every 10 ms while the press builds, every 1 ms in the 0.3 s hold):
    1.8 mm: axial 6.3 µm, lateral 4.8 µm (0.7 % and 0.5 % of 0.9 mm); 0.6 mm: 7.6 and 4.2 µm (2.5 %, 1.4 %);
    also 0.2 mm: 7.4 and 2.1 µm (7.4 %, 2.1 %) and 0.1 mm: 5.2 and 4.8 µm (10.5 %, 9.5 %). A ramp four times
    slower sinks less (1.7 µm axial at 1.8 mm, 2.7 % at 0.1 mm): the faster one is the harder case, and a
    quarter of the time. Under the press the peg tilts ~0.4° on the stiff arm, so its tip's centre stands
    ~34 µm *above* the top while its edge sinks: the tip height is not a penetration.
    """
    d = None if clearance_mm == 1.8 else _diameter(clearance_mm)
    radial = clearance_mm / 2000.0
    drv = SimDriver(force_limit_n=1e9, hole_diameter=d)
    assert drv.cell.diametral_clearance_m == pytest.approx(clearance_mm / 1000.0, abs=1e-12)
    rim = np.asarray(scenario.TAUGHT_HOLE_TOP, dtype=float)
    results = {}
    for name, (xy, z_to, direction, step) in {
        "axial": ((0.015, 0.0), 0.0002, np.array([0.0, 0.0, -1.0]), 4e-6),
        "lateral": ((0.0, 0.0), -0.015, np.array([1.0, 0.0, 0.0]), 8e-6),
    }.items():
        qs, qds = vertical_path(xy, 0.005, z_to, speed=0.01)
        drv.reset(qs[0])
        for q, qd in zip(qs, qds, strict=True):
            drv.servo(q, qd)
        assert _penetration(drv) < 1e-6  # not touching (axial) or free in the bore (lateral) before the press
        results[name] = _press(drv, qs[-1], rim + [xy[0], xy[1], z_to], direction, step)
        # what the press touches: the top (normals straight down into the block) or the bore's wall (sideways)
        normals = _normals(drv)
        assert len(normals) > 0
        if name == "axial":
            assert np.all(np.abs(normals[:, 2]) > 0.999), normals
        else:
            assert np.all(np.abs(normals[:, 2]) < 0.2), normals
    drv.close()
    for name, (peak, force) in results.items():
        assert force == pytest.approx(PRESS_N, abs=2.0), (name, force)
        assert 0.0 < peak <= MAX_PENETRATION * radial, (name, peak, peak / radial)
