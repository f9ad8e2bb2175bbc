"""What a kinematic model keeps of its fit: the taught poses and joints, the robot it was fitted with and the
demonstrations it learned from (``taught``, ``robot`` and ``demos`` of ``model.json``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dmpctl.errors import DataError


@dataclass(frozen=True)
class Taught:
    """The taught movement's poses (tool point in the base frame) and its joints at the start and the goal:
    joint models, the equivalent trajectory's ends; task models, IK of the start and goal poses on the
    demonstrations' branch (None for pose-only demonstrations)."""

    start_position: np.ndarray
    start_rotation: np.ndarray
    goal_position: np.ndarray
    goal_rotation: np.ndarray
    demo_goal_z: np.ndarray
    q_start: np.ndarray | None = None
    q_goal: np.ndarray | None = None

    @property
    def hole(self) -> np.ndarray:
        """The taught hole: the goal position at the mean demonstrated goal height."""
        p = self.goal_position.copy()
        if self.demo_goal_z.size:
            p[2] = float(np.mean(self.demo_goal_z))
        return p

    def to_dict(self) -> dict[str, Any]:
        d = {
            "start_position": self.start_position.tolist(),
            "start_rotation": self.start_rotation.tolist(),
            "goal_position": self.goal_position.tolist(),
            "goal_rotation": self.goal_rotation.tolist(),
            "demo_goal_z": self.demo_goal_z.tolist(),
        }
        if self.q_start is not None and self.q_goal is not None:
            d.update(q_start=self.q_start.tolist(), q_goal=self.q_goal.tolist())
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Taught:
        def arr(key: str, shape: tuple[int, ...] | None = None) -> np.ndarray | None:
            if key not in d:
                return None
            a = np.asarray(d[key], dtype=float)
            if shape is not None and a.shape != shape:
                raise ValueError(f"taught/{key} has shape {a.shape}, expected {shape}")
            return a

        return cls(
            arr("start_position", (3,)), arr("start_rotation", (3, 3)), arr("goal_position", (3,)),
            arr("goal_rotation", (3, 3)), np.asarray(d.get("demo_goal_z", []), dtype=float),
            arr("q_start"), arr("q_goal"),
        )  # fmt: skip


@dataclass(frozen=True)
class RobotRef:
    """The robot a model was fitted with (``robot`` in the JSON, :meth:`RobotModel.describe`)."""

    urdf: str
    urdf_sha256: str | None
    base_frame: str
    tip_frame: str
    tcp: tuple[float, float, float]
    description: dict[str, Any]

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RobotRef:
        return cls(str(d["urdf"]), d.get("urdf_sha256"), str(d["base_frame"]), str(d["tip_frame"]),
                   tuple(float(v) for v in d["tcp"]), dict(d))  # fmt: skip

    def load(self, model_path: Path):
        """The robot model; the default UR5 is found again on a machine with another venv (same sha256). The
        chain recorded at fit time is used when the URDF is unchanged (no Pinocchio: RobotModel.load)."""
        from dmpctl.io.files import sha256_file
        from dmpctl.robot.model import RobotModel

        urdf = Path(self.urdf)
        if not urdf.exists():
            from dmpctl.robot.urdf import ur5_urdf_path  # importlib.metadata: only when it is needed

            default = ur5_urdf_path()
            if sha256_file(default) != self.urdf_sha256:
                raise DataError(model_path, f"robot URDF {urdf} not found (and not the bundled UR5)")
            urdf = default
        try:
            return RobotModel.load(
                urdf=urdf, base_frame=self.base_frame, tip_frame=self.tip_frame, tcp=self.tcp,
                recorded=self.description,
            )  # fmt: skip
        except ValueError as exc:
            raise DataError(model_path, str(exc)) from None


@dataclass(frozen=True)
class DemoInfo:
    path: str
    duration_s: float
    samples: int
