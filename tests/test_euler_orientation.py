"""``fit --space task --orientation euler`` (the thesis's XYZ Euler angles) failed on every input with
"settle_tol has shape (6,), expected (3,) like the weights": the position part of the position + Euler model
was cut out without its settling tolerances. Checked against the second orientation representation: both
models of the same demonstrations end each hole at the same pose, so at the same joints."""

from __future__ import annotations

import numpy as np
import pandas as pd
from click.testing import CliRunner
from helpers.cli import DEMOS

from dmpctl.cli import cli
from dmpctl.scenario import UR_JOINTS


def run(*args) -> None:
    r = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    assert r.exit_code == 0, r.stderr


def test_euler_orientation_model_ends_where_the_quaternion_model_ends(tmp_path):
    run("convert", *DEMOS[:3], "--out", tmp_path / "task")
    demos = sorted((tmp_path / "task").glob("*.csv"))
    ends = {}
    for orientation in ("euler", "quaternion"):
        model, out = tmp_path / f"{orientation}.json", tmp_path / orientation
        run("fit", "--space", "task", "--orientation", orientation, *demos, "--out", model, "--no-plots")
        run("generate", model, "--radii", "30", "--per-circle", "2", "--out", out, "--no-plots")
        holes = sorted(out.glob("hole_*.csv"))
        assert len(holes) == 2
        ends[orientation] = np.array([pd.read_csv(h)[list(UR_JOINTS)].iloc[-1] for h in holes])
    assert np.abs(ends["euler"] - ends["quaternion"]).max() <= 1e-6  # rad; measured 9.7e-8
