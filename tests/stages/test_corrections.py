"""The correction field of ``generate --corrections``: the fit against known fields, its uncertainty, its
refusals, and the corrected trajectories checked by forward kinematics (a second method)."""

from __future__ import annotations

import numpy as np
import pytest

from dmpctl import scenario
from dmpctl.errors import DataError
from dmpctl.robot.ik import ik, ik_path
from dmpctl.robot.model import RobotModel
from dmpctl.sim.scene import Q_REF
from dmpctl.stages.corrections import Measurement, corrected_chunks, fit

T = np.linspace(0.0, 2.0, 201)


def circle(radius_m: float, n: int = 8) -> np.ndarray:
    a = 2 * np.pi * np.arange(n) / n
    return np.asarray(scenario.TAUGHT_GOAL[:2]) + radius_m * np.column_stack([np.cos(a), np.sin(a)])


def truth(xy: np.ndarray) -> np.ndarray:
    """A known affine field c(s; x, y), growing along the time index like a correction does."""
    d = np.asarray(xy) - np.asarray(scenario.TAUGHT_GOAL[:2])
    ramp = np.clip(T / 1.5, 0, 1)[:, None]
    A = np.array([[0.02, -0.01], [0.005, 0.03], [-0.01, 0.0]])  # 2 mm at 100 mm, ...
    return ramp * (A @ d + np.array([0.0003, -0.0002, 0.0001]))[None, :]


def test_an_affine_field_is_recovered_exactly_from_one_circle():
    ms = [Measurement(k, xy, T, truth(xy), "test") for k, xy in enumerate(circle(0.15))]
    field = fit(ms)
    assert field.sigma.max() < 1e-12
    for xy in [*circle(0.03), *circle(0.09), np.asarray(scenario.TAUGHT_GOAL[:2])]:  # inside, never measured
        c, _ = field.predict(xy)
        np.testing.assert_allclose(c, truth(xy), atol=1e-12)


def test_the_uncertainty_is_the_scatter_and_grows_away_from_the_measured_holes():
    rng = np.random.default_rng(7)
    sd = 0.0004
    holes = np.concatenate([circle(0.15), circle(0.15) + 1e-4])  # 16 holes, 13 degrees of freedom
    ms = [
        Measurement(k, xy, T, truth(xy) + rng.normal(0, sd, size=(1, 3)), "t") for k, xy in enumerate(holes)
    ]
    field = fit(ms)
    # the residual sd estimates the scatter (one draw per hole and axis: within sampling error)
    assert field.sigma[-1] == pytest.approx(np.full(3, sd), rel=0.45)
    _, sd_on = field.predict(circle(0.15)[0])
    _, sd_far = field.predict(np.asarray(scenario.TAUGHT_GOAL[:2]) + np.array([0.4, 0.0]))
    assert (sd_far[-1] > 1.2 * sd_on[-1]).all()  # extrapolation (0.4 m out, 0.15 m measured) is less certain
    # prediction interval: sigma * sqrt(1 + x~^T (X^T X)^-1 x~), from the design matrix
    X = np.array([[x, y, 1.0] for x, y in holes])
    x = np.array([*circle(0.15)[0], 1.0])
    np.testing.assert_allclose(sd_on, field.sigma * np.sqrt(1 + x @ np.linalg.inv(X.T @ X) @ x), rtol=1e-12)


def test_too_few_holes_or_holes_on_a_line_are_refused_in_one_line():
    ms = [Measurement(k, xy, T, truth(xy), "t") for k, xy in enumerate(circle(0.15)[:3])]
    with pytest.raises(DataError, match="at least 4 holes"):
        fit(ms, "runs")
    line = [np.array([0.01 * k, -0.45]) for k in range(5)]
    with pytest.raises(DataError, match="on a line"):
        fit([Measurement(k, xy, T, truth(xy), "t") for k, xy in enumerate(line)], "runs")


def test_corrected_trajectories_move_the_tool_point_by_the_field():
    robot = RobotModel.load()
    goal = np.asarray(scenario.TAUGHT_GOAL)
    P = goal + np.outer(1 - np.clip(T / 1.8, 0, 1), [0.0, 0.0, 0.05])
    Q = ik_path(robot, P, scenario.TOOL_DOWN, ik(robot, P[0], scenario.TOOL_DOWN, Q_REF))
    Qd = np.gradient(Q, T, axis=0)
    ms = [Measurement(k, xy, T, truth(xy), "t") for k, xy in enumerate(circle(0.15))]
    field = fit(ms)

    class Plan:  # what generate's GridPlan offers: the time base and its chunks
        t = T

        @staticmethod
        def chunks():
            yield np.array([0]), Q[None], Qd[None]

    class Holes:
        positions = goal[None, :]

    report: dict[int, dict] = {}
    (idx, Qc, Qdc), = list(corrected_chunks(Plan, Holes, robot, field, report)())  # fmt: skip
    want = truth(goal[:2])
    moved = robot.fk_batch(Qc[0])[0] - robot.fk_batch(Q)[0]
    np.testing.assert_allclose(moved, want, atol=2e-6)  # DLS step + one Newton correction: micrometres
    np.testing.assert_allclose(robot.fk_batch(Qc[0])[1], robot.fk_batch(Q)[1], atol=1e-5)  # tool still down
    assert report[0]["correction_mm"] == pytest.approx(list(1000 * want[-1]), abs=1e-9)
    assert Qdc[0, 0] == pytest.approx(np.zeros(6)) and Qdc[0, -1] == pytest.approx(np.zeros(6))


def _search_log(run, hole: dict, field_mm: np.ndarray, t: np.ndarray) -> None:
    """A successful search episode as execute writes it, whose commands carry the correction ``field_mm``."""
    import json

    from helpers.execlogs import write_log

    from dmpctl.stages.execute import LOG_COLUMNS

    path = write_log(run, "search", hole["hole_id"], hole["radius_mm"], hole["angle_deg"], True,
                     hole={**{k: hole[k] for k in ("hole_id", "radius_mm", "angle_deg", "x", "y", "z")}},
                     strategy_result={"contact_t_s": None})  # fmt: skip
    table = np.zeros((len(t), len(LOG_COLUMNS)))
    table[:, LOG_COLUMNS.index("t")] = 0.1 + t
    table[:, LOG_COLUMNS.index("s")] = t
    table[:, LOG_COLUMNS.index("phase")] = 2
    for k, axis in enumerate("xyz"):
        table[:, LOG_COLUMNS.index(f"offset_{axis}")] = field_mm[k] / 1000.0
    import pandas as pd

    pd.DataFrame(table, columns=LOG_COLUMNS).to_csv(path.with_suffix(".csv"), index=False)
    doc = json.loads(path.read_text())
    doc["duration_s"] = float(t[-1] + 0.1)
    path.write_text(json.dumps(doc))


def test_generate_with_corrections_moves_every_hole_by_the_field(pipeline, tmp_path):
    """Search logs at the 8 outer holes carrying a known affine correction: every corrected trajectory of the
    40-hole grid ends at its hole moved by that field (forward kinematics of the written joints)."""
    import json

    from helpers.cli import run_cli

    from dmpctl.io.tables import read_table

    manifest = json.loads((pipeline["holes"] / "manifest.json").read_text())
    goal = np.asarray(manifest["taught_goal"])
    A = np.array([[0.02, -0.01], [0.005, 0.03], [-0.01, 0.0]])  # mm per mm of displacement

    def field(e):  # the lateral correction the logs carry; z is not taken (ILC and the field are lateral)
        return (A @ (1000 * (np.array([e["x"], e["y"]]) - goal[:2])) + np.array([0.3, -0.2, 0.1])) * [1, 1, 0]

    t = 0.01 * np.arange(int(round(manifest["trajectories"][0]["duration_s"] / 0.01)) + 1)
    outer = [e for e in manifest["trajectories"] if e["radius_mm"] == 150]
    for e in outer:
        _search_log(tmp_path / "runs", e, field(e) + [0, 0, 0.4], t)  # a z offset in the logs is left out
    code, out, err = run_cli("generate", str(pipeline["model"]), "--out", str(tmp_path / "corrected"),
                             "--corrections", str(tmp_path / "runs"), "--no-plots")  # fmt: skip
    assert code == 0, err
    corrected = json.loads((tmp_path / "corrected" / "manifest.json").read_text())
    assert corrected["corrections"]["residual_sd_mm"] == pytest.approx([0, 0, 0], abs=1e-9)
    robot = RobotModel.load()
    for e in corrected["trajectories"]:
        names = list(scenario.UR_JOINTS)
        q = read_table(tmp_path / "corrected" / e["file"], "trajectory")[names].to_numpy()
        q0 = read_table(pipeline["holes"] / e["file"], "trajectory")[names].to_numpy()
        moved = 1000 * (robot.fk(q[-1])[0] - robot.fk(q0[-1])[0])
        np.testing.assert_allclose(moved, field(e), atol=2e-3)  # within 2 µm
        np.testing.assert_allclose(e["correction_mm"], field(e), atol=1e-6)
        np.testing.assert_allclose(q[0], q0[0], atol=1e-12)  # faded in: it starts where the robot stands
    # fewer than four measured holes: one line, exit 1, nothing written
    import shutil

    for e in outer[3:]:
        for f in (tmp_path / "runs" / "search").glob(f"hole_{e['hole_id']}.*"):
            f.unlink()
    code, out, err = run_cli("generate", str(pipeline["model"]), "--out", str(tmp_path / "c2"),
                             "--corrections", str(tmp_path / "runs"))  # fmt: skip
    assert code == 1 and len(err.strip().splitlines()) == 1 and "at least 4 holes" in err
    assert not (tmp_path / "c2").exists()
    shutil.rmtree(tmp_path / "runs")
