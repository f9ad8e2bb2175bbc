"""A fake robot for the executor tests, independent of MuJoCo (:class:`PointMassTool`), straight descents
and the one-episode runners."""

from __future__ import annotations

import numpy as np

from dmpctl import scenario
from dmpctl.control.loop import (
    Safety,
    execute,
)
from dmpctl.control.plan import JointTrajectory, Plan
from dmpctl.control.strategies.hybrid import Hybrid, HybridSettings
from dmpctl.control.strategies.positional import Positional
from dmpctl.drivers.base import DriverState
from dmpctl.robot.ik import ik, ik_path
from dmpctl.robot.model import RobotModel
from dmpctl.sim.scene import Q_REF

DT = 0.01
CLEARANCE = 0.0009
CHAMFER = 0.001


def run_positional(driver, traj, robot, *, settle_s=1.5, tare_ticks=10, freeze_samples=0, **safety):
    """One positional episode through the executor (the keyword names of the safety limits; the fake's sensor
    is noise-free unless told, so the freeze detector is off unless asked for)."""
    safety = Safety(tare_ticks=tare_ticks, freeze_samples=freeze_samples, **safety)
    return execute(driver, Plan(0, traj), Positional(settle_s), robot, safety)


def run_hybrid(driver, traj, profile, robot, settings=None, *, phase_stop=False, settle_s=1.5, tare_ticks=10,
               freeze_samples=0, **safety):  # fmt: skip
    """One hybrid episode through the executor."""
    from dataclasses import replace

    st = replace(settings or HybridSettings(), phase_stop=phase_stop, settle_s=settle_s)
    safety = Safety(tare_ticks=tare_ticks, freeze_samples=freeze_samples, **safety)
    return execute(driver, Plan(0, traj, profile), Hybrid(st), robot, safety)


class PointMassTool:
    """A fake :class:`dmpctl.drivers.base.Driver` (see module docstring); 1 ms semi-implicit Euler substeps."""

    dt = DT

    def __init__(
        self,
        robot: RobotModel,
        q0: np.ndarray,
        rim: np.ndarray,
        k_arm: float = 2e5,
        k_env: float = 5e5,
        mass: float = 2.0,
        bias: np.ndarray | None = None,
        held: bool = False,
    ) -> None:
        self.robot, self.rim = robot, np.asarray(rim, dtype=float)
        self.k_arm, self.k_env, self.m = k_arm, k_env, mass
        self.d_arm = 2.0 * np.sqrt(k_arm * mass)
        self.d_env = 2.0 * np.sqrt(k_env * mass)
        self.bias = np.zeros(6) if bias is None else np.asarray(bias, dtype=float)
        self.held = held
        self.q_cmd = np.asarray(q0, dtype=float).copy()
        self.p_cmd = robot.fk(self.q_cmd)[0]
        self.p, self.v = self.p_cmd.copy(), np.zeros(3)
        self.force = np.zeros(3)
        self.sent: list[np.ndarray] = []
        self.stops = 0
        self.protective_stop = False
        self.extra_force: dict[int, np.ndarray] = {}  # tick -> force added to the reading (spikes, pushes)
        self.tick = 0
        self.rng = np.random.default_rng(0)
        self.noise_n = 0.0  # white noise on every reading [N, N·m/20] (a live sensor never repeats itself)

    def noise(self) -> np.ndarray:
        if self.noise_n == 0.0:
            return np.zeros(6)
        return self.rng.normal(size=6) * self.noise_n * np.array([1, 1, 1, 0.05, 0.05, 0.05])

    # --- contact: the block's top at rim z, a chamfered hole on the rim's axis --------------------------
    def contact(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        d = p[:2] - self.rim[:2]
        rho = float(np.hypot(*d))
        u = d / rho if rho > 1e-12 else np.zeros(2)
        z = p[2] - self.rim[2]  # height above the rim
        f = np.zeros(3)
        if rho >= CLEARANCE + CHAMFER:  # flat top
            pen = -z
            if pen > 0:
                f[2] = self.k_env * pen - self.d_env * min(v[2], 0.0)
        elif z > -CHAMFER:  # over the chamfer cone: height -(clearance + chamfer - rho)
            pen = -(CLEARANCE + CHAMFER - rho) - z
            if pen > 0 and rho > CLEARANCE:
                n = np.array([-u[0], -u[1], 1.0]) / np.sqrt(2.0)
                f = self.k_env * pen / np.sqrt(2.0) * n
        elif rho > CLEARANCE:  # inside the hole, against the wall
            f[:2] = -self.k_env * (rho - CLEARANCE) * u
        return f

    # --- Driver ---------------------------------------------------------------------------------------
    has_wrench = True

    def read(self) -> DriverState:
        t = self.tick * self.dt
        return DriverState(t, self.joint_positions(), self.wrench_base(), t, self.protective_stop)

    def joint_positions(self) -> np.ndarray:
        if self.held:
            return self.q_cmd_held.copy() if hasattr(self, "q_cmd_held") else self.q_cmd.copy()
        dp = np.concatenate([self.p - self.p_cmd, np.zeros(3)])
        return self.q_cmd + dls_inverse(self.robot.jacobian(self.q_cmd), 1e-6) @ dp

    def wrench_base(self) -> np.ndarray:
        w = np.concatenate([self.force, np.zeros(3)]) + self.bias + self.noise()
        if self.tick in self.extra_force:
            w[:3] += self.extra_force[self.tick]
        return w

    def servo(self, q: np.ndarray, qd: np.ndarray) -> None:
        q = np.asarray(q, dtype=float)
        self.sent.append(q.copy())
        if self.held:
            self.q_cmd_held = getattr(self, "q_cmd_held", self.q_cmd.copy())
        p_from, p_to = self.p_cmd, self.robot.fk(q)[0]
        v_cmd = (p_to - p_from) / self.dt
        for i in range(1, 11):
            pc = p_from + (p_to - p_from) * i / 10
            f = self.contact(self.p, self.v)
            a = (self.k_arm * (pc - self.p) + self.d_arm * (v_cmd - self.v) + f) / self.m
            self.v = self.v + a * 0.001
            self.p = self.p + self.v * 0.001
        self.force = self.contact(self.p, self.v)
        self.q_cmd, self.p_cmd = q, p_to
        self.tick += 1

    def stop(self) -> None:
        self.stops += 1

    def close(self) -> None:
        self.stop()

    # --- truths ---------------------------------------------------------------------------------------
    def insertion_depth(self) -> float:
        return float(self.rim[2] - self.p[2])

    def lateral_offset(self) -> float:
        return float(np.hypot(*(self.p[:2] - self.rim[:2])))


def descent(
    robot: RobotModel, xy: np.ndarray, z_from: float, z_to: float, duration: float
) -> JointTrajectory:
    """Straight down over ``xy`` (base frame) from ``z_from`` to ``z_to`` [m], minimum jerk, tool down."""
    n = int(round(duration / DT)) + 1
    t = DT * np.arange(n)
    u = t / duration
    s = u**3 * (10 - 15 * u + 6 * u**2)
    P = np.column_stack([np.full(n, xy[0]), np.full(n, xy[1]), z_from + (z_to - z_from) * s])
    q0 = ik(robot, P[0], scenario.TOOL_DOWN, Q_REF)
    Q = ik_path(robot, P, scenario.TOOL_DOWN, q0)
    Qd = np.gradient(Q, DT, axis=0)
    Qd[0] = Qd[-1] = 0.0
    return JointTrajectory(t, Q, Qd)


RIM = np.asarray(scenario.TAUGHT_HOLE_TOP, dtype=float)


def dls_inverse(J: np.ndarray, damping: float) -> np.ndarray:
    """Damped least-squares inverse ``J^T (J J^T + lambda^2 I)^-1``."""
    return J.T @ np.linalg.inv(J @ J.T + damping**2 * np.eye(J.shape[0]))
