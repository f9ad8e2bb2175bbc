"""Robot model (URDF via example-robot-data or a user file), FK, IK, Jacobian, F/T frames and safety checks.

The single-pose IK function is not re-exported here: ``dmpctl.robot.ik`` must stay the module, so import
it as ``from dmpctl.robot.ik import ik``. Loaded lazily (as :mod:`dmpctl.dmp`): ``import dmpctl.robot.limits``
does not import the sensor frames (Pinocchio), and a name below imports its module on first use.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

#: public name -> the module that defines it
_EXPORTS = {
    "branch_of": "ik",
    "ik_all": "ik",
    "ik_batch": "ik",
    "ik_numerical": "ik",
    "ik_path": "ik",
    "ForceGuard": "limits",
    "check_start": "limits",
    "check_trajectory": "limits",
    "require_safe_trajectory": "limits",
    "ACCELERATION_LIMIT": "model",
    "RobotModel": "model",
    "UrGeometry": "model",
    "sensor_pose": "sensor",
    "shift_torque_point": "sensor",
    "tool0_rotation": "sensor",
    "wrench_base_to_sensor": "sensor",
    "wrench_sensor_to_base": "sensor",
    "mesh_dir": "urdf",
    "resolve_uri": "urdf",
    "ur5_urdf_path": "urdf",
}
__all__ = [
    "ACCELERATION_LIMIT",
    "ForceGuard",
    "RobotModel",
    "UrGeometry",
    "branch_of",
    "check_start",
    "check_trajectory",
    "ik_all",
    "ik_batch",
    "ik_numerical",
    "ik_path",
    "mesh_dir",
    "require_safe_trajectory",
    "resolve_uri",
    "sensor_pose",
    "shift_torque_point",
    "tool0_rotation",
    "ur5_urdf_path",
    "wrench_base_to_sensor",
    "wrench_sensor_to_base",
]

if TYPE_CHECKING:  # for type checkers and IDEs; at run time __getattr__ imports on first use
    from dmpctl.robot.ik import branch_of, ik_all, ik_batch, ik_numerical, ik_path
    from dmpctl.robot.limits import ForceGuard, check_start, check_trajectory, require_safe_trajectory
    from dmpctl.robot.model import ACCELERATION_LIMIT, RobotModel, UrGeometry
    from dmpctl.robot.sensor import (
        sensor_pose,
        shift_torque_point,
        tool0_rotation,
        wrench_base_to_sensor,
        wrench_sensor_to_base,
    )
    from dmpctl.robot.urdf import mesh_dir, resolve_uri, ur5_urdf_path


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'dmpctl.robot' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"dmpctl.robot.{_EXPORTS[name]}"), name)
    globals()[name] = value  # once
    return value


def __dir__() -> list[str]:
    return __all__
