"""execute --driver sim (and record --sim) in a hole of another diameter (issue 20, item 1): the cell built with it,
the criterion on its clearance, clearance_mm in the logs and in evaluate's results.csv; bad diameters refused in
one line before anything is written."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from helpers.cli import run_cli
from helpers.execute import descent, write_sim_generate_dir

from dmpctl import pegs, scenario
from dmpctl.io.schema import read_json
from dmpctl.robot.model import RobotModel
from dmpctl.sim import insertion
from dmpctl.sim.errors import SimErrors
from dmpctl.sim.scene import Q_REF, Scene, solve_tip_ik
from dmpctl.stages.evaluate import evaluate
from dmpctl.stages.execute import execute_sim

TIGHT_MM = 10.8  # 0.6 mm diametral clearance


@pytest.fixture(scope="module")
def hole(tmp_path_factory):
    """One hole 30 mm from the taught one on the default robot, taught on that robot (a descent to its goal)."""
    robot = RobotModel.load()
    errors = SimErrors(seed=0)
    q_taught = solve_tip_ik(Scene(errors), scenario.TAUGHT_GOAL, scenario.TOOL_DOWN, Q_REF)
    goal, R = robot.fk(q_taught)
    g = goal + np.array([0.030, 0.0, 0.0])
    holes = [{"hole_id": 1, "radius_mm": 30.0, "angle_deg": 0.0, "x": float(g[0]), "y": float(g[1]),
              "z": float(g[2]), "file": "hole_1.csv", "samples": 401, "duration_s": 4.0}]  # fmt: skip
    base = tmp_path_factory.mktemp("tight")
    return {"dir": write_sim_generate_dir(base / "holes", holes, {"hole_1.csv": descent(robot, g, R, q_taught)},
                                          goal, R), "errors": errors}  # fmt: skip


def test_tight_hole_is_run_and_judged_on_its_clearance(hole, tmp_path):
    cell = pegs.round_cell(TIGHT_MM / 1000.0)
    rows = {}
    for name, d in (("thesis", None), ("tight", TIGHT_MM / 1000.0)):
        out = tmp_path / name
        (row,) = execute_sim(hole["dir"], out, strategy="positional", workers=1, errors=hole["errors"],
                             hole_diameter=d)  # fmt: skip
        doc = read_json(out / "positional" / "hole_1.json", "execlog")
        rows[name] = (row, doc)
        evaluate([out], tmp_path / f"report_{name}", plots=False)
        df = pd.read_csv(tmp_path / f"report_{name}" / "results.csv", keep_default_na=False, dtype=str)
        assert list(df["clearance_mm"]) == ["1.8" if d is None else "0.6"]
    _, thesis = rows["thesis"]
    _, tight = rows["tight"]
    assert thesis["clearance_mm"] == 1.8 and tight["clearance_mm"] == 0.6
    assert (
        thesis["settings"]["hole_diameter_mm"] is None and tight["settings"]["hole_diameter_mm"] == TIGHT_MM
    )
    assert thesis["criteria"] == insertion.criteria(None)
    assert tight["criteria"]["max_lateral_m"] == pytest.approx(insertion.lateral_tol(cell), abs=1e-15)
    assert tight["criteria"]["max_lateral_m"] < 0.35e-3
    # the verdict is the cell's criterion on where the tip ended, and an inserted tip is inside the tight bore
    inside = (
        tight["final_lateral_m"] <= cell.lateral_tol_m and tight["final_depth_m"] >= insertion.MIN_DEPTH_M
    )
    assert tight["success"] == (inside and tight["outcome"] == "completed" and not tight["protective_stop"])
    if tight["success"]:
        assert tight["final_lateral_m"] <= cell.clearance_m * 1.06
    # the same trajectory, only the hole differs: the episode starts from the same joints at the same true rim
    assert tight["true_hole_rim"] == thesis["true_hole_rim"]


def test_bad_diameters_are_refused_in_one_line_before_anything_is_written(hole, tmp_path):
    out = tmp_path / "x"
    for args, code, match in (
        (("--hole-diameter", "10.2"), 1, "larger than the 10.2 mm peg"),
        (("--hole-diameter", "-5"), 1, "larger than the 10.2 mm peg"),
        (("--hole-diameter", "31"), 1, "more than 3 x the 10.2 mm peg"),
        (("--hole-diameter", "10.25"), 1, "more than 128 sectors"),
    ):
        for cmd in (("record", "--sim", "--demos", "1"), ("execute", hole["dir"], "--driver", "sim")):
            c, _, err = run_cli(*cmd, *args, "--out", out)
            assert c == code and match in err, (cmd, args, err)
            assert len(err.strip().splitlines()) == 1, err
            assert not out.exists()
    # the square cell's hole is the lecture's square: a usage error
    c, _, err = run_cli("record", "--sim", "--peg", "square", "--hole-diameter", "11", "--out", out)
    assert c == 2 and "the square peg's hole is the lecture's 10.8 mm square" in err
    c, _, err = run_cli("execute", hole["dir"], "--driver", "ros", "--hole-diameter", "11", "--out", out)
    assert c == 2 and "--hole-diameter is the simulated cell's hole (--driver sim)" in err
    c, _, err = run_cli("sweep", "--hole-diameter", "10.1", "--out", out)
    assert c == 2 and "larger than the 10.2 mm peg" in err
    c, _, err = run_cli("sweep", "--peg", "square", "--hole-diameter", "11", "--out", out)
    assert c == 2 and "10.8 mm square" in err
    assert not out.exists()
