"""Tilted holes (issue 20): the one rotation of dmpctl.tilt, holes.csv's tilt columns, generate along the axis,
the simulated block tilted, and the cell's extra tilt unknown to the plan.

Independent truths: the axis in closed form (sin θ cos φ, sin θ sin φ, cos θ); Pinocchio's forward kinematics
of generated trajectories against that axis; MuJoCo's own site pose of the tilted block; a straight descent
along the axis inserting and the same descent upright jamming in the tilted cell.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from helpers.cli import run_cli
from helpers.execute import DT, write_sim_generate_dir

from dmpctl import scenario, tilt
from dmpctl.errors import DataError
from dmpctl.robot.ik import ik, ik_path
from dmpctl.robot.model import RobotModel
from dmpctl.scenario import UR_JOINTS
from dmpctl.sim.errors import SimErrors
from dmpctl.sim.scene import Q_REF, Scene
from dmpctl.stages.execute import execute_sim
from dmpctl.stages.holes import hole_grid, read_holes


@pytest.mark.parametrize(("t", "a"), [(0.0, 0.0), (10.0, 0.0), (5.0, 135.0), (20.0, -60.0)])
def test_the_rotation_tilts_z_towards_the_azimuth_and_keeps_its_normal_level(t, a):
    R = tilt.rotation(t, a)
    th, az = np.radians(t), np.radians(a)
    assert np.allclose(R[:, 2], [np.sin(th) * np.cos(az), np.sin(th) * np.sin(az), np.cos(th)], atol=1e-15)
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-15) and np.linalg.det(R) == pytest.approx(1.0)
    k = np.array([-np.sin(az), np.cos(az), 0.0])  # the face's line perpendicular to the azimuth stays level
    assert np.allclose(R @ k, k, atol=1e-15)
    assert tilt.angle_between(np.eye(3), R) == pytest.approx(t, abs=1e-6)
    assert (tilt.rotation(0.0, a) == np.eye(3)).all()  # exactly: an upright hole's arithmetic is unchanged


def test_grid_tilts_are_seeded_within_the_spread_and_leave_the_yaws_alone():
    a = hole_grid(np.zeros(3), (30, 60), 50, yaw_spread_deg=15.0, seed=3, tilt_spread_deg=10.0)
    b = hole_grid(np.zeros(3), (30, 60), 50, yaw_spread_deg=15.0, seed=3)
    assert np.array_equal(a.yaw_deg, b.yaw_deg) and b.tilt_deg is None
    assert a.tilt_deg.min() >= 0.0 and 9.0 < a.tilt_deg.max() <= 10.0
    assert np.abs(a.tilt_azimuth_deg).max() <= 180.0 and np.ptp(a.tilt_azimuth_deg) > 300.0
    assert a.names[-2:] == ("tilt_deg", "tilt_azimuth_deg")
    frames = a.frames()
    assert np.allclose([tilt.angle_between(np.eye(3), F) for F in frames], a.tilt_deg, atol=1e-6)
    with pytest.raises(ValueError, match="tilt spread"):
        hole_grid(np.zeros(3), tilt_spread_deg=25.0)


def test_bad_tilts_in_a_hole_list_are_refused_with_their_row(pipeline, tmp_path):
    flat = pd.read_csv(pipeline["holes"] / "holes.csv").head(3)[["hole_id", "x", "y", "z"]]
    flat.assign(tilt_deg=[0.0, 25.0, 3.0], tilt_azimuth_deg=0.0).to_csv(tmp_path / "steep.csv", index=False)
    with pytest.raises(DataError, match="within 0 to 20"):
        read_holes(tmp_path / "steep.csv", np.zeros(3))
    code, _, err = run_cli(
        "generate", pipeline["model"], "--out", tmp_path / "x", "--holes", tmp_path / "steep.csv"
    )
    assert code == 1 and "steep.csv:3:tilt_deg" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()
    flat.assign(tilt_deg=[1.0, 2.0, 3.0]).to_csv(tmp_path / "half.csv", index=False)
    code, _, err = run_cli(
        "generate", pipeline["model"], "--out", tmp_path / "y", "--holes", tmp_path / "half.csv"
    )
    assert code == 1 and "tilt_azimuth_deg" in err and len(err.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def task_model(pipeline, tmp_path_factory):
    model = tmp_path_factory.mktemp("tilt") / "task_model.json"
    code, _, err = run_cli("fit", *sorted(pipeline["task"].glob("*.csv")), "--out", model, "--space", "task",
                           "--no-plots")  # fmt: skip
    assert code == 0, err
    return model


def test_generate_approaches_a_tilted_hole_along_its_axis(task_model, tmp_path):
    """The task-space chain: the last 20 mm of the tool's path (Pinocchio FK of the written joints) lie on the
    tilted axis through the goal, and the tool's axis at the goal is the taught one turned with the hole."""
    taught = json.loads(task_model.read_text())
    goal = np.asarray(taught["taught"]["goal_position"], dtype=float)
    holes = pd.DataFrame({"hole_id": [1, 2, 3], "x": goal[0] + np.array([0.0, 0.06, -0.09]),
                          "y": goal[1] + np.array([0.0, 0.03, 0.09]), "z": goal[2],
                          "tilt_deg": [10.0, 0.0, 8.0], "tilt_azimuth_deg": [0.0, 0.0, -120.0]})  # fmt: skip
    holes.to_csv(tmp_path / "holes.csv", index=False)
    out = tmp_path / "out"
    code, _, err = run_cli(
        "generate", task_model, "--out", out, "--holes", tmp_path / "holes.csv", "--no-plots"
    )
    assert code == 0, err
    manifest = json.loads((out / "manifest.json").read_text())
    R_goal = np.asarray(manifest["goal_rotation"])
    robot = RobotModel.load()
    for e, row in zip(manifest["trajectories"], holes.itertuples(), strict=True):
        assert e["tilt_deg"] == row.tilt_deg and e["tilt_azimuth_deg"] == row.tilt_azimuth_deg
        Q = pd.read_csv(out / e["file"])[list(UR_JOINTS)].to_numpy()
        P, R = robot.fk_batch(Q)
        g = np.array([row.x, row.y, row.z])
        F = tilt.rotation(row.tilt_deg, row.tilt_azimuth_deg)
        along = (P - g) @ F[:, 2]  # distance along the axis from the goal
        final = along < 0.020
        final[: np.flatnonzero(~final)[-1] + 1] = False  # the last stretch only
        across = np.linalg.norm((P - g)[final] - along[final, None] * F[:, 2], axis=1)
        assert across.max() < 1e-3, (row.hole_id, across.max())
        assert e["axis_deviation_m"] < 1e-3  # generate's own figure, measured across the axis too
        # the tool at the goal: the taught orientation turned by the tilt (the quaternion DMP's settling, 0.1°)
        assert tilt.angle_between(R[-1], F @ R_goal) < 0.1
        assert e["goal_tilt_error_deg"] < 0.1  # every hole of a tilted list has the figure (0 tilt too)


def test_the_simulated_block_tilts_about_the_hole_bottom():
    scene = Scene(SimErrors.none())
    rim = np.asarray(scenario.TAUGHT_HOLE_TOP, dtype=float)
    F = tilt.rotation(10.0, 45.0)
    true_rim = scene.set_hole(rim, 0.0, F)
    bottom = rim - np.array([0.0, 0.0, scenario.HOLE_DEPTH])
    assert np.allclose(true_rim, bottom + scenario.HOLE_DEPTH * F[:, 2], atol=1e-12)
    site = scene.world_to_base(scene.data.site_xpos[scene.model.site("hole_rim").id])
    assert np.allclose(site, true_rim, atol=1e-9)  # MuJoCo put the block's rim where dmpctl says
    R_site = scene.R_wb.T @ scene.data.site_xmat[scene.model.site("hole_rim").id].reshape(3, 3)
    assert tilt.angle_between(np.eye(3), R_site) == pytest.approx(10.0, abs=1e-6)
    p = true_rim - 0.015 * F[:, 2] + 0.0004 * F[:, 0]
    assert scene.hole_coordinates(p) == pytest.approx([0.0004, 0.0, -0.015], abs=1e-12)


def _axis_descent(robot, seat: np.ndarray, F: np.ndarray, T: float = 4.0) -> pd.DataFrame:
    """A straight minimum-jerk descent along the axis F[:, 2] from 120 mm out to ``seat``, the tool along it."""
    n = int(round(T / DT)) + 1
    t = DT * np.arange(n)
    u = t / T
    s = u**3 * (10 - 15 * u + 6 * u**2)
    start = seat + 0.12 * F[:, 2]
    P = start + (seat - start) * s[:, None]
    R = F @ scenario.TOOL_DOWN
    Q = ik_path(robot, P, R, ik(robot, P[0], R, Q_REF))
    Qd = np.gradient(Q, DT, axis=0)
    Qd[0] = Qd[-1] = 0.0
    cols = {"t": t} | {j: Q[:, i] for i, j in enumerate(UR_JOINTS)}
    return pd.DataFrame(cols | {f"{j}_vel": Qd[:, i] for i, j in enumerate(UR_JOINTS)})


def test_a_descent_along_the_axis_inserts_and_an_upright_one_jams_in_the_tilted_cell(tmp_path):
    """Position control, ideal robot: the planned tilt (manifest) and the cell's tilt (--hole-tilt) build the
    same hole; a vertical descent into that hole does not go in (10° over 30 mm is 5 mm: past the clearance)."""
    robot = RobotModel.load()
    seat = np.asarray(scenario.TAUGHT_HOLE_TOP, dtype=float) - np.array([0.0, 0.0, scenario.HOLE_DEPTH])
    F = tilt.rotation(10.0, 45.0)
    hole = {"hole_id": 1, "radius_mm": 0.0, "angle_deg": 0.0, "x": seat[0], "y": seat[1], "z": seat[2],
            "file": "h.csv", "samples": 401, "duration_s": 4.0}  # fmt: skip
    tilted = {**hole, "tilt_deg": 10.0, "tilt_azimuth_deg": 45.0}
    plans = {
        "planned": ([tilted], _axis_descent(robot, seat, F), None),
        "cell": ([hole], _axis_descent(robot, seat, F), (10.0, 45.0)),
        "upright": ([hole], _axis_descent(robot, seat, np.eye(3)), (10.0, 45.0)),
    }
    rows = {}
    for name, (entries, df, cell_tilt) in plans.items():
        d = write_sim_generate_dir(tmp_path / name, entries, {"h.csv": df}, seat, scenario.TOOL_DOWN)
        (r,) = execute_sim(d, tmp_path / f"{name}_runs", "positional", errors=SimErrors.none(), workers=1,
                           hole_tilt=cell_tilt)  # fmt: skip
        rows[name] = r
        log = json.loads((tmp_path / f"{name}_runs" / "positional" / "hole_1.json").read_text())
        assert log["true_hole_tilt_deg"] == pytest.approx(10.0, abs=1e-9)
    for name in ("planned", "cell"):
        assert rows[name]["success"], rows[name]
        assert rows[name]["depth_mm"] == pytest.approx(30.0, abs=0.3) and rows[name]["lateral_mm"] < 0.3
    assert not rows["upright"]["success"] and rows["upright"]["depth_mm"] < 15.0


def test_bad_tilts_are_refused_in_one_line_before_anything_is_written(pipeline, tmp_path):
    out = tmp_path / "x"
    gen = pipeline["holes"]
    for args, code, match in (
        (("--hole-tilt", "25"), 1, "within 0 to 20 degrees"),
        (("--hole-tilt", "-2"), 1, "within 0 to 20 degrees"),
        (("--hole-tilt", "nan"), 1, "within 0 to 20 degrees"),
        (("--hole-tilt", "5", "--tilt-azimuth", "400"), 1, "within ±360"),
        (("--tilt-azimuth", "30"), 2, "give --hole-tilt too"),
    ):
        for cmd in (("record", "--sim", "--demos", "1"), ("execute", gen, "--driver", "sim")):
            c, _, err = run_cli(*cmd, *args, "--out", out)
            assert c == code and match in err, (cmd, args, err)
            assert len(err.strip().splitlines()) == 1 or code == 2, err
            assert not out.exists()
    c, _, err = run_cli("record", "--sim", "--peg", "square", "--hole-tilt", "5", "--out", out)
    assert c == 2 and "the square peg's cell is upright" in err
    c, _, err = run_cli("execute", gen, "--driver", "ros", "--hole-tilt", "5", "--out", out)
    assert c == 2 and "--hole-tilt is the simulated cell's hole (--driver sim)" in err
    c, _, err = run_cli("record", "--rtde", "127.0.0.1", "--hole-tilt", "5", "--out", out)
    assert c == 2 and "--hole-tilt applies to --sim" in err
    c, _, err = run_cli("sweep", "--hole-tilt", "30", "--out", out)
    assert c == 2 and "--hole-tilt" in err
    c, _, err = run_cli("generate", pipeline["model"], "--tilt-spread", "30", "--out", out)
    assert c == 2 and "--tilt-spread" in err
    assert not out.exists()


def test_the_teacher_inserts_along_a_tilted_axis(tmp_path):
    """record --sim --hole-tilt: every demonstration ends seated in the tilted bore, its tool along the axis,
    and recording.json says how the hole was tilted."""
    from dmpctl.stages.record import record_sim

    rows = record_sim(tmp_path / "bags", demos=2, seed=3, hole_tilt=(8.0, -40.0))
    assert all(r["inserted"] and r["seated"] for r in rows), rows
    doc = json.loads((tmp_path / "bags" / "recording.json").read_text())
    assert doc["hole_tilt_deg"] == 8.0 and doc["tilt_azimuth_deg"] == -40.0
    F = tilt.rotation(8.0, -40.0)
    for d in doc["demos"]:
        assert d["lateral_mm"] < 0.6  # across the tilted axis
        rim = np.asarray(d["hole_true"])
        upright_rim = np.asarray(scenario.TAUGHT_HOLE_TOP) + SimErrors().hole_offset(scenario.TAUGHT_HOLE_TOP)
        bottom = upright_rim - np.array([0.0, 0.0, scenario.HOLE_DEPTH])
        assert np.allclose(rim, bottom + scenario.HOLE_DEPTH * F[:, 2], atol=1e-9)  # pivoted about the bottom
    # the last joints of the first bag: the tool's axis is the hole's (nominal FK; calibration error < 1°)
    code, _, err = run_cli("convert", *sorted((tmp_path / "bags").glob("demo_*")), "--out", tmp_path / "task")
    assert code == 0, err
    df = pd.read_csv(sorted((tmp_path / "task").glob("*.csv"))[0])
    q_end = (
        df[[f"q{i}" for i in range(1, 7)]].to_numpy()[-1]
        if "q1" in df
        else df[list(UR_JOINTS)].to_numpy()[-1]
    )
    R = RobotModel.load().fk(q_end)[1]
    assert tilt.angle_between(R, F @ scenario.TOOL_DOWN) < 1.5


def test_summary_rows_carry_the_holes_clearance_and_largest_tilt():
    from dmpctl.report.rates import rate_table

    rows = [
        {"strategy": "search", "radius_mm": 30.0, "success": True, "clearance_mm": 0.2, "tilt_deg": 3.0},
        {"strategy": "search", "radius_mm": 30.0, "success": False, "clearance_mm": 0.2, "tilt_deg": 9.5},
        {"strategy": "search", "radius_mm": 60.0, "success": True, "clearance_mm": 0.6, "tilt_deg": 0.0},
    ]
    table = {r["radius_mm"]: r for r in rate_table(rows, ["search"])}
    assert table[30.0]["clearance_mm"] == 0.2 and table[30.0]["tilt_deg"] == 9.5
    assert table[60.0]["clearance_mm"] == 0.6 and table[60.0]["tilt_deg"] == 0.0
    assert table["all"]["clearance_mm"] is None and table["all"]["tilt_deg"] == 9.5  # two clearances: none
    assert (table[30.0]["n"], table[30.0]["successes"]) == (2, 1)


def test_the_rotational_admittance_frees_a_peg_that_jams_in_a_misaligned_tight_bore(tmp_path):
    """Search, ideal robot, a vertical descent into a 0.2 mm hole tilted 3° more than the plan knows: the peg
    enters the bore during the approach and jams in two-point contact (Whitney: 0.2 mm / 3° ≈ 4 mm down),
    which the search takes for a surface. Without the rotational admittance it never gets deeper; with it the
    walls' torque turns the peg and it inserts."""
    from dmpctl.episodes.settings import strategy_settings

    robot = RobotModel.load()
    seat = np.asarray(scenario.TAUGHT_HOLE_TOP, dtype=float) - np.array([0.0, 0.0, scenario.HOLE_DEPTH])
    hole = {"hole_id": 1, "radius_mm": 0.0, "angle_deg": 0.0, "x": seat[0], "y": seat[1], "z": seat[2],
            "file": "h.csv", "samples": 1201, "duration_s": 12.0}  # fmt: skip
    d = write_sim_generate_dir(tmp_path / "g", [hole], {"h.csv": _axis_descent(robot, seat, np.eye(3), 12.0)}, seat,
                               scenario.TOOL_DOWN)  # fmt: skip
    rows = {}
    for on in (False, True):
        settings = strategy_settings(rotational=on, phase_stop=True, hole_diameter_m=0.0104)
        (rows[on],) = execute_sim(d, tmp_path / f"runs_{on}", "search", errors=SimErrors.none(), workers=1,
                                  settings=settings, hole_diameter=0.0104, hole_tilt=(3.0, 30.0))  # fmt: skip
    assert not rows[False]["success"] and rows[False]["depth_mm"] < 8.0, rows[False]
    assert rows[True]["success"] and rows[True]["depth_mm"] > 20.0, rows[True]
