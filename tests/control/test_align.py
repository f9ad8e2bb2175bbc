"""execute --strategy align on the simulated square peg: a hole turned beyond what the bore takes.

A straight-down trajectory with the tool's taught yaw into a square hole turned by 10° (the bore takes
±5.39° centred): position control stops on the chamfer; align finds the point of maximum insertion, turns
the peg about its axis by what the chamfer's torque says, and inserts. Judged by the simulation's truth —
the tip's depth and the true tool yaw against the true hole yaw (MuJoCo's site orientation) — not by what
the strategy reports.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers.sim import vertical_path

from dmpctl import pegs, scenario
from dmpctl.control.loop import PHASES, Safety, execute
from dmpctl.control.plan import JointTrajectory, Plan
from dmpctl.control.strategies.align import Align, AlignSettings
from dmpctl.control.strategies.positional import Positional
from dmpctl.drivers.sim import SimDriver
from dmpctl.robot.model import RobotModel
from dmpctl.sim import insertion
from dmpctl.sim.errors import SimErrors

YAW = np.radians(10.0)


@pytest.fixture(scope="module")
def cell():
    robot = RobotModel.load()
    errors = SimErrors.none().with_(force_noise_n=0.1, torque_noise_nm=0.005)  # the FT300's noise
    driver = SimDriver(errors, seed=3, peg="square")
    q, qd = vertical_path((0.0, 0.0), 0.03, -scenario.INSERT_DEPTH, speed=0.02)
    traj = JointTrajectory(np.arange(len(q)) * 0.01, q, qd)
    return robot, driver, traj


def _run(cell, strategy):
    robot, driver, traj = cell
    driver.reset(traj.q[0], np.asarray(scenario.TAUGHT_HOLE_TOP), YAW)
    log = execute(driver, Plan(0, traj), strategy, robot, Safety())
    _, R = driver.scene.site_pose_base(driver.scene.ids.tip_site)
    tool_yaw = np.arctan2(R[1, 0], R[0, 0])
    misalignment = abs((tool_yaw - driver.hole_yaw_true() + np.pi / 4) % (np.pi / 2) - np.pi / 4)
    verdict = insertion.judge(driver.insertion_depth(), driver.lateral_offset(), "square")
    return log, verdict, misalignment


def test_position_control_stops_on_the_chamfer_of_a_turned_hole(cell):
    log, verdict, misalignment = _run(cell, Positional())
    assert verdict != insertion.INSERTED
    assert misalignment == pytest.approx(YAW, abs=np.radians(0.1))


def test_align_turns_the_peg_into_the_hole(cell):
    strategy = Align(AlignSettings.for_peg("square"))
    log, verdict, misalignment = _run(cell, strategy)
    info = log.info
    assert log.outcome == "completed" and verdict == insertion.INSERTED, (log.reason, info)
    # it turned the peg to within what the bore takes, about the peg's axis, the way the chamfer pushed it
    assert misalignment < pegs.square_yaw_tolerance_rad()
    assert info["turned_deg"] > 10.0 - np.degrees(pegs.square_yaw_tolerance_rad())
    phases = [p["name"] for p in info["align_phases"]]
    assert phases[:2] == ["max_insert", "align_local_z"] and phases[-1] == "align_local_y"
    local_z = info["align_phases"][1]
    assert local_z["ended"] == "dropped into the bore" and local_z["turned_deg"] > 4.0
    # every phase of the log is accounted for: the times add up to the episode
    seen = {PHASES[k] for k in set(log.phase.tolist()) if k > 0}
    assert seen == set(info["phase_time_s"]) and sum(info["phase_time_s"].values()) == pytest.approx(
        len(log.t) * 0.01 - 0.1, abs=0.02
    )  # the tare (10 ticks) is the executor's
