"""Injected faults in the simulation: the executor stops the robot, logs why, keeps what it logged, goes on.

Two holes (the ideal robot, straight 4 s descents into the taught hole); the fault is injected into hole 1
only, 2 s into the episode. Checked against a run without the fault: the faulted log is the clean log up to
the fault, row for row (nothing logged before it is lost or changed), it ends within the detection time
the executor promises with the fault as the reason and a "hold" as the last command, and hole 2 runs as if
nothing had happened.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from helpers.execute import descent, write_sim_generate_dir

from dmpctl import scenario
from dmpctl.control.loop import DEFAULT_FREEZE_SAMPLES, DEFAULT_MAX_WRENCH_AGE_S
from dmpctl.robot.model import RobotModel
from dmpctl.sim.errors import SimErrors
from dmpctl.sim.scene import Q_REF
from dmpctl.stages.execute import Injection, execute_sim

AT_S = 2.0
ERRORS = SimErrors.none().with_(force_noise_n=0.1, torque_noise_nm=0.005)


@pytest.fixture(scope="module")
def holes(tmp_path_factory):
    robot = RobotModel.load()
    goal = np.asarray(scenario.TAUGHT_GOAL)
    df = descent(robot, goal, scenario.TOOL_DOWN, Q_REF)
    entries = [
        {"hole_id": k, "radius_mm": 0.0, "angle_deg": 0.0, "x": float(goal[0]), "y": float(goal[1]),
         "z": float(goal[2]), "file": "taught.csv", "samples": len(df), "duration_s": 4.0}
        for k in (1, 2)
    ]  # fmt: skip
    base = tmp_path_factory.mktemp("faults")
    return write_sim_generate_dir(base / "holes", entries, {"taught.csv": df}, goal, scenario.TOOL_DOWN)


@pytest.fixture(scope="module")
def clean(holes, tmp_path_factory):
    out = tmp_path_factory.mktemp("clean") / "runs"
    rows = execute_sim(holes, out, strategy="hybrid", workers=1, errors=ERRORS)
    assert [r["reason"] for r in rows] == ["success", "success"]
    return out


# fault → (reason logged, latest tick after the fault at which the executor must have stopped [s])
EXPECTED = {
    "sensor-dropout": ("sensor_dropout", DEFAULT_MAX_WRENCH_AGE_S + 0.02),
    "sensor-freeze": ("sensor_freeze", 0.01 * DEFAULT_FREEZE_SAMPLES + 0.02),
    "servo-timeout": ("servo_timeout", 0.02),
    "protective-stop": ("protective_stop", 0.02),
}


@pytest.mark.parametrize("kind", sorted(EXPECTED))
def test_fault_stops_the_robot_logs_the_reason_and_the_next_hole_runs(kind, holes, clean, tmp_path):
    reason, latency = EXPECTED[kind]
    out = tmp_path / "runs"
    rows = execute_sim(
        holes, out, strategy="hybrid", workers=1, errors=ERRORS, inject=[Injection(kind, AT_S, (1,))]
    )
    assert [r["hole_id"] for r in rows] == [1, 2]
    faulted, other = rows
    assert not faulted["success"] and faulted["reason"] == reason
    doc = json.loads((out / "hybrid" / "hole_1.json").read_text())
    assert doc["outcome"] == "stopped" and doc["stop"] == reason
    assert doc["injected"] == {"kind": kind, "at_s": AT_S}
    assert "\n" not in doc["detail"] and doc["detail"]

    got = pd.read_csv(out / "hybrid" / "hole_1.csv")
    ref = pd.read_csv(clean / "hybrid" / "hole_1.csv")
    t_end = float(got["t"].iloc[-1])
    assert AT_S - 0.011 <= t_end <= AT_S + latency  # stopped within the promised detection time
    # every row before the fault is the clean run's row: nothing logged is lost or changed
    before = got["t"] < AT_S - 1e-9
    pd.testing.assert_frame_equal(got[before], ref[ref["t"] < AT_S - 1e-9])
    if kind != "servo-timeout":  # a stop detected on reading: the last row commands "hold here"
        q_cmd = got[[c for c in got.columns if c.startswith("q_cmd_")]].to_numpy()[-1]
        q_meas = got[[c for c in got.columns if c.startswith("q_meas_")]].to_numpy()[-1]
        np.testing.assert_array_equal(q_cmd, q_meas)

    # the next hole starts from a reset cell and runs exactly as without the fault
    assert other["success"] and other["reason"] == "success"
    pd.testing.assert_frame_equal(
        pd.read_csv(out / "hybrid" / "hole_2.csv"), pd.read_csv(clean / "hybrid" / "hole_2.csv")
    )


def test_a_fault_stops_position_control_too(holes, tmp_path):
    # the force guard is blind without the sensor: even the open-loop strategy stops
    rows = execute_sim(
        holes, tmp_path / "runs", strategy="positional", workers=1, errors=ERRORS,
        inject=[Injection("sensor-dropout", AT_S, None)],
    )  # fmt: skip
    assert [r["reason"] for r in rows] == ["sensor_dropout", "sensor_dropout"]


def test_a_noise_free_sensor_is_not_taken_for_a_frozen_one(holes, tmp_path):
    # an ideal simulated sensor repeats itself at rest; the freeze check needs a live sensor and is off
    rows = execute_sim(
        holes, tmp_path / "runs", strategy="hybrid", workers=1, errors=SimErrors.none(), holes=[1]
    )
    assert rows[0]["reason"] == "success"
