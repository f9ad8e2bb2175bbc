"""Generated movements last as long as their demonstrations (issue 8, section 1), on data in the users' own units
(fixtures/dmp/, made by fixtures/make_dmp_fixtures.py): handwriting in millimetres, kinesthetic demonstrations
in metres and newtons that do not end at rest, a 2 s orientation demonstration. Before the settling tolerance
was per DOF these ran 9.2 s (4 s demo), 17.7 s (4.6-7.3 s demos) and 5.6 s (2 s demo)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from dmpctl.cli import cli

FIXTURES = Path(__file__).resolve().parent.parent / "fixtures" / "dmp"


def run(*args) -> None:
    r = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    assert r.exit_code == 0, r.stderr


def durations(paths: list[Path]) -> np.ndarray:
    return np.array([pd.read_csv(p)["t"].iloc[-1] - pd.read_csv(p)["t"].iloc[0] for p in paths])


@pytest.mark.parametrize(
    "pattern", ["handwriting_z_1.csv", "handwriting_z_2.csv", "handwriting_z_3.csv", "handwriting_z_*.csv",
                "kinesthetic_*.csv"],
)  # fmt: skip
def test_raw_movements_last_as_long_as_their_demonstrations(tmp_path, pattern):
    demos = sorted(FIXTURES.glob(pattern))
    run("fit", "--space", "raw", *demos, "--out", tmp_path / "m.json", "--no-plots")
    run("generate", tmp_path / "m.json", "--out", tmp_path / "g", "--no-plots")
    duration = pd.read_csv(tmp_path / "g" / "trajectory.csv")["t"].iloc[-1]
    model = json.loads((tmp_path / "m.json").read_text())["dmps"]["raw"]
    # measured: 1.00 (handwriting) and 1.01 (kinesthetic, still creeping when the recording stopped) of tau
    assert duration <= 1.1 * model["tau"] + 1e-9
    assert duration <= 1.25 * durations(demos).mean()


def test_orientation_movement_lasts_as_long_as_its_demonstration(tmp_path):
    demo = FIXTURES / "orientation_2s.csv"
    run("fit", "--space", "task", demo, "--out", tmp_path / "m.json", "--no-plots")
    end = pd.read_csv(demo).iloc[-1]
    goal = [end.x + 0.05, end.y, end.z, end.qw, end.qx, end.qy, end.qz]
    run(
        "generate",
        tmp_path / "m.json",
        "--goal",
        ",".join(map(str, goal)),
        "--out",
        tmp_path / "g",
        "--no-plots",
    )
    duration = pd.read_csv(tmp_path / "g" / "trajectory.csv")["t"].iloc[-1]
    assert duration <= 1.25 * 2.0  # measured 2.0 s


def test_joint_chain_with_a_still_wrist_lasts_as_long_as_its_demonstration(tmp_path):
    """A kinesthetic UR5 demonstration with the tool held down: wrist 2 hardly moves (its range is the encoder
    noise, 3e-5 rad), the other joints tenths of a radian. The joint DMP's tolerance is in the chain's scale,
    so that joint does not hold the grid back: before, its tolerance was 1e-4 of 3e-5 rad and the generated
    trajectories ran 2.1x the demonstration (13.7 s for a 6.5 s demo), with the tool at the hole by 6.5 s."""
    from dmpctl.robot.ik import ik, ik_path
    from dmpctl.robot.model import RobotModel
    from dmpctl.scenario import TAUGHT_GOAL, TOOL_DOWN, UR_JOINTS

    robot = RobotModel.load()
    t = np.arange(0.0, 6.0, 0.008)  # 125 Hz, cut at the end of the descent (not at rest)
    s = np.clip(t / 6.0, 0.0, 1.0)
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    P = TAUGHT_GOAL + np.outer(1.0 - s, [0.03, 0.015, 0.11])
    q_ref = np.array([1.3258, -1.4773, 2.1684, -2.2619, -1.5708, 2.8966])
    Q = ik_path(robot, P, TOOL_DOWN, ik(robot, P[0], TOOL_DOWN, q_ref))
    Q += np.random.default_rng(3).normal(0.0, 2e-5, Q.shape)  # joint encoder noise
    demo = tmp_path / "demo.csv"
    pd.DataFrame(np.column_stack([t, Q]), columns=["t", *UR_JOINTS]).to_csv(demo, index=False)
    run("convert", demo, "--out", tmp_path / "task")
    run("fit", tmp_path / "task" / "demo.csv", "--out", tmp_path / "m.json", "--no-plots")
    run("generate", tmp_path / "m.json", "--out", tmp_path / "g", "--radii", "30,150", "--per-circle", "4",
        "--format", "npz", "--no-plots")  # fmt: skip
    demo_s = durations([tmp_path / "task" / "demo.csv"])[0]
    with np.load(tmp_path / "g" / "trajectories.npz") as z:
        duration, Y = float(z["t"][-1]), z["trajectory"][:, -1, :6]
    assert duration <= 1.25 * demo_s  # measured 1.04
    holes = pd.read_csv(tmp_path / "g" / "holes.csv")
    p_end, _ = robot.fk_batch(Y)
    assert np.linalg.norm(p_end - holes[["x", "y", "z"]].to_numpy(), axis=1).max() < 1e-4  # 0.1 mm
