"""Orientation generalisation: how well the goal orientation of a hole turned about the vertical reaches the
joint trajectory (the yaw numbers of docs/howto/square-peg.md).

make demo's demonstrations (teacher seed 1, robot seed 0), fitted as the thesis's joint chain (goal by IK
of the turned pose) and in task space (the quaternion DMP rolled out to the turned goal, IK along the path);
the thesis grid with ``--yaw-spread 15 --seed 0``. Per |yaw| bin, the worst hole of:

* **orientation error**: the rotation between the tool at the trajectory's last sample (nominal forward
  kinematics) and the hole's goal orientation Rz(yaw) · R_taught [deg];
* **off-axis**: generate's largest horizontal distance of the tool point from the hole's axis over the last
  30 mm of the approach [mm] (the untilted grid's in the note);
* **still turning**: how far the tool turns during those last 30 mm [deg] — a square peg that is still
  turning as it enters the chamfer meets it askew;
* **on the robot**: the true tool's yaw against the true hole's (the simulated robot's calibration error and
  hole-yaw error included, modulo the square's 90°) [deg].
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from dmpctl import scenario
from dmpctl.robot.model import RobotModel
from dmpctl.sim.errors import SimErrors
from dmpctl.sim.scene import Scene
from dmpctl.stages.convert import convert
from dmpctl.stages.execute import taught_hole_true
from dmpctl.stages.fit import FitOptions, fit
from dmpctl.stages.generate import APPROACH_HEIGHT, GenerateOptions, generate
from dmpctl.stages.record import record_sim

SPACES = (("joint chain (IK of the turned goal)", "joint"), ("task space (quaternion DMP)", "task"))
BINS = ((0.0, 5.0), (5.0, 10.0), (10.0, 15.0))
ROBOT_SEED = 0


def rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def angle_deg(R1: np.ndarray, R2: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R1.T @ R2) - 1.0) / 2.0, -1.0, 1.0))))


def measure(holes_dir: Path, robot: RobotModel, scene: Scene) -> pd.DataFrame:
    """One row per hole: |yaw|, orientation error, off-axis, turn in the final approach, true misalignment."""
    manifest = json.loads((holes_dir / "manifest.json").read_text(encoding="utf-8"))
    R_goal = np.asarray(manifest["goal_rotation"])
    goal = np.asarray(manifest["taught_goal"])
    rim0 = taught_hole_true(SimErrors(seed=ROBOT_SEED))
    rows = []
    for e in manifest["trajectories"]:
        yaw = np.radians(e.get("yaw_deg", 0.0))
        Q = pd.read_csv(holes_dir / e["file"])[list(scenario.UR_JOINTS)].to_numpy()
        P, R = robot.fk_batch(Q)
        above = np.flatnonzero(P[:, 2] > e["z"] + APPROACH_HEIGHT)
        start = above[-1] + 1 if above.size else 0
        scene.set_joints(Q[-1])
        scene.set_hole(rim0 + np.array([e["x"] - goal[0], e["y"] - goal[1], 0.0]), yaw)
        R_true = scene.site_pose_base(scene.ids.tip_site)[1]
        tool_yaw = np.degrees(np.arctan2(R_true[1, 0], R_true[0, 0]))
        rows.append({
            "abs_yaw": abs(np.degrees(yaw)),
            "orientation_error_deg": angle_deg(R[-1], rz(yaw) @ R_goal),
            "off_axis_mm": 1000.0 * e["axis_deviation_m"],
            "turn_in_approach_deg": angle_deg(R[start], R[-1]),
            "true_misalignment_deg": abs((tool_yaw - np.degrees(scene.hole_yaw_true) + 45.0) % 90.0 - 45.0),
        })  # fmt: skip
    return pd.DataFrame(rows)


def run() -> list[dict]:
    robot = RobotModel.load()
    scene = Scene(SimErrors(seed=ROBOT_SEED), peg="square")
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        record_sim(tmp / "bags", demos=6, seed=1, errors=SimErrors(seed=ROBOT_SEED))
        convert(sorted((tmp / "bags").glob("demo_*")), tmp / "task", robot)
        tasks = sorted((tmp / "task").glob("*.csv"))
        for name, space in SPACES:
            model = tmp / f"{space}.json"
            fit(tasks, model, FitOptions(space=space, plots=False), robot=robot)
            generate(model, tmp / f"{space}_flat", GenerateOptions(plots=False))
            generate(model, tmp / f"{space}_yaw", GenerateOptions(plots=False, yaw_spread_deg=15.0, seed=0))
            flat = measure(tmp / f"{space}_flat", robot, scene)
            turned = measure(tmp / f"{space}_yaw", robot, scene)
            for lo, hi in BINS:
                b = turned[(turned.abs_yaw >= lo) & (turned.abs_yaw < hi + 1e-9 * (hi == BINS[-1][1]))]
                n = f"{len(b)} holes, |yaw| {lo:g}–{hi:g}°"
                for col, what, unit, note in (
                    ("orientation_error_deg", "orientation error", "deg", "last sample against the hole's goal"),
                    ("off_axis_mm", "off-axis", "mm", f"untilted grid: {flat.off_axis_mm.max():.3g} mm"),
                    ("turn_in_approach_deg", "turn in the last 30 mm", "deg",
                     f"untilted grid: {flat.turn_in_approach_deg.max():.3g}°"),
                    ("true_misalignment_deg", "true yaw misalignment, robot 0", "deg",
                     f"untilted grid: {flat.true_misalignment_deg.max():.3g}°"),
                ):  # fmt: skip
                    out.append({"name": f"{what}, {name}, |yaw| {lo:g}–{hi:g}°", "value": float(b[col].max()),
                                "unit": unit, "note": f"max of {n}; {note}"})  # fmt: skip
    return out


if __name__ == "__main__":
    for row in run():
        print(row)
