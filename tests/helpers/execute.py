"""Trajectories and generate directories made by the test, for the execute tests: execution alone is
tested, not generate."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from dmpctl import scenario
from dmpctl.io.tables import table_to_csv
from dmpctl.robot.ik import ik, ik_path
from dmpctl.robot.model import RobotModel

DT = 0.01


def descent(robot: RobotModel, goal: np.ndarray, R: np.ndarray, q_ref: np.ndarray, T: float = 4.0):
    """A straight minimum-jerk descent of ``T`` s from 120 mm above ``goal`` to it, tool ``R``, as a trajectory
    table (nominal IK from ``q_ref``)."""
    n = int(round(T / DT)) + 1
    t = DT * np.arange(n)
    u = t / T
    s = u**3 * (10 - 15 * u + 6 * u**2)
    start = goal + np.array([0.0, 0.0, 0.12])
    P = start + (goal - start) * s[:, None]
    Q = ik_path(robot, P, R, ik(robot, P[0], R, q_ref))
    Qd = np.gradient(Q, DT, axis=0)
    Qd[0] = Qd[-1] = 0.0
    cols = {"t": t} | {j: Q[:, i] for i, j in enumerate(scenario.UR_JOINTS)}
    cols |= {f"{j}_vel": Qd[:, i] for i, j in enumerate(scenario.UR_JOINTS)}
    return pd.DataFrame(cols)


def write_sim_generate_dir(
    out: Path, holes: list[dict], trajectories: dict[str, pd.DataFrame], goal, R
) -> Path:
    """A minimal generate output: manifest.json, the trajectory CSVs, a zero force profile."""
    out.mkdir(parents=True, exist_ok=True)
    for name, df in trajectories.items():
        (out / name).write_text(table_to_csv(df, "trajectory"))
    t = next(iter(trajectories.values()))["t"].to_numpy()
    force = pd.DataFrame({"t": t, "fx": 0.0 * t, "fy": 0.0 * t, "fz": 0.0 * t})
    (out / "force.csv").write_text(table_to_csv(force, "force"))
    manifest = {
        "format": "dmpctl.manifest", "version": 1, "model": {"path": "test", "sha256": "0" * 64}, "space": "joint",
        "joint_names": list(scenario.UR_JOINTS), "dt": DT, "taught_goal": [float(v) for v in goal],
        "goal_rotation": np.asarray(R).tolist(), "force_profile": "force.csv", "trajectories": holes,
        "refused": [], "unreachable": [], "provenance": {"tool": "test", "command": "test"},
    }  # fmt: skip
    (out / "manifest.json").write_text(json.dumps(manifest))
    return out
