"""Helpers of the simulation tests: Pinocchio's nominal FK (the independent truth) and joint paths.

A plain module (not a conftest.py): ``tests/conftest.py`` is imported by name elsewhere, and a second
``conftest`` module would shadow it.
"""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin

from dmpctl import scenario
from dmpctl.sim.scene import Q_REF, Scene, solve_tip_ik, ur5_urdf_path


@functools.cache
def pin_model() -> pin.Model:
    """The nominal UR5 in Pinocchio, straight from the URDF."""
    return pin.buildModelFromUrdf(str(ur5_urdf_path()))


def pin_tool0_in_base(model: pin.Model, q: np.ndarray) -> pin.SE3:
    """tool0 in the URDF ``base`` frame by Pinocchio."""
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.asarray(q, dtype=float))
    base = data.oMf[model.getFrameId("base")]
    tool0 = data.oMf[model.getFrameId("tool0")]
    return base.actInv(tool0)


@functools.cache
def nominal_scene() -> Scene:
    """A scene without errors, used for IK only (tests that step a scene build their own)."""
    return Scene()


def vertical_path(
    xy_offset: tuple[float, float], z_from: float, z_to: float, speed: float = 0.02
) -> tuple[np.ndarray, np.ndarray]:
    """Joint waypoints at 100 Hz moving the peg tip straight down over (taught rim + offset), smoothstep.

    Nominal IK, tool down; z values relative to the taught rim. Returns (q, qd), qd by central differences.
    """
    scene = nominal_scene()
    rim = np.asarray(scenario.TAUGHT_HOLE_TOP, dtype=float)
    p0 = rim + np.array([xy_offset[0], xy_offset[1], z_from])
    p1 = rim + np.array([xy_offset[0], xy_offset[1], z_to])
    n = max(2, int(np.ceil(abs(z_to - z_from) / speed / 0.01)))
    q = solve_tip_ik(scene, p0, q_seed=Q_REF)
    qs = []
    for k in range(n + 1):
        s = k / n
        s = 3 * s**2 - 2 * s**3
        q = solve_tip_ik(scene, p0 + (p1 - p0) * s, q_seed=q)
        qs.append(q)
    qs = np.array(qs)
    return qs, np.gradient(qs, 0.01, axis=0)
