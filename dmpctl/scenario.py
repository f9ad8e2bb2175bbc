"""The thesis experiment's physical set-up, shared by the fixtures, the kinematics and the simulation.

All lengths in metres, in the robot's ``base`` frame (UR DH base) unless said otherwise.
"""

from __future__ import annotations

import numpy as np

#: UR joint names in chain order (the order of every joint array in dmpctl).
UR_JOINTS: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)

#: UR joints turn at most ±2π [rad]: a larger value in a recording is degrees (or another robot's).
JOINT_RANGE_RAD = 2 * np.pi
#: What a joint value beyond JOINT_RANGE_RAD is called, by every reader.
DEGREES_HINT = "exceeds 2*pi: looks like degrees, expected radians"


def beyond_joint_range(q: np.ndarray) -> tuple[int, ...] | None:
    """Index of the first joint value beyond ±JOINT_RANGE_RAD (row, or row and column), or None."""
    big = np.abs(q) > JOINT_RANGE_RAD
    return tuple(int(i) for i in np.argwhere(big)[0]) if big.any() else None


# --- tool: FT300 on the flange, a gripper below it, the peg in the gripper ----------------------
#: FT300 sensor frame relative to tool0: 41.5 mm along tool0 z, rotated +90 deg about z (Robotiq manual).
FT_OFFSET_Z = 0.0415
FT_YAW = np.pi / 2
#: Peg tip in tool0 (the default ``--tcp``): sensor 41.5 mm + gripper 58.5 mm + peg 50 mm.
TCP_DEFAULT = (0.0, 0.0, 0.150)
PEG_DIAMETER = 0.0102
PEG_LENGTH = 0.050
#: Mass of everything below the sensor (gripper + peg) [kg]; the sensor is tared for it.
TOOL_MASS = 0.35

# --- workpiece -----------------------------------------------------------------------------------
HOLE_DIAMETER = 0.012
HOLE_CHAMFER = 0.001  # 1 mm x 45 deg at the hole's rim
HOLE_DEPTH = 0.030
#: How deep the synthetic fixture demonstrations insert the peg tip below the hole's rim (the simulated
#: teacher, dmpctl.control.teacher, seats it on the bottom of the blind hole: HOLE_DEPTH).
INSERT_DEPTH = 0.020
#: The task's insertion depth when ``execute --insert-depth`` is not given: how far below the hole's rim the
#: demonstrations, and so the generated trajectories, end. Here the bottom of the thesis set-up's blind hole,
#: where the simulated teacher seats the peg; on a robot it is the user's knowledge of the task. The rim is
#: estimated this far above a trajectory's goal (the search's surface height, a robot's depth criterion).
DEFAULT_TASK_DEPTH = HOLE_DEPTH
#: Centre of the taught hole's rim (top surface of the block).
TAUGHT_HOLE_TOP = np.array([0.0, -0.45, 0.05])
#: The peg tip at the end of a fixture demonstration, INSERT_DEPTH into the taught hole.
TAUGHT_GOAL = TAUGHT_HOLE_TOP - np.array([0.0, 0.0, INSERT_DEPTH])
#: Tool pointing straight down: rotation pi about base x (tool z = -base z). XYZ Euler (pi, 0, 0).
TOOL_DOWN = np.diag([1.0, -1.0, -1.0])

# --- the thesis's generalisation grid --------------------------------------------------------------
GRID_RADII_MM = (30.0, 60.0, 90.0, 120.0, 150.0)
GRID_PER_CIRCLE = 8

#: Rate of every resampled time series [Hz].
RATE_HZ = 100.0
#: Longest demonstration [s], convert's resampled span and fit's time column alike: demonstrations last seconds
#: to minutes; a longer span is a clock jump bridged by --allow-gaps or times in another unit (ns, ms), which
#: the 100 Hz grid would fill with 1e8 samples or more (4.5 GB per 6-column array).
MAX_DEMO_SECONDS = 3600.0
