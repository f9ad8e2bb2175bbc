"""The robot cell: a real UR over RTDE, where the tip is known by forward kinematics and the hole only by
estimate.

* *The start*: the robot must stand within ``start_tol_rad`` of the plan's first waypoint — the loop's own
  start check (:func:`dmpctl.control.loop.execute`). ``approach=True`` first moves there with a slow moveJ;
  a start inside the tolerance but more than :data:`START_SNAP_RAD` away is closed with the same slow moveJ,
  so the first servo step is not a jump the loop's limits would refuse.
* *Success*: the hole's rim is estimated ``task_depth_m`` above the trajectory's goal (how far below the
  rim the demonstrations ended: the job's ``rim_nominal``), and an episode counts as inserted when it
  completed and the tip ended at least :data:`dmpctl.sim.insertion.MIN_DEPTH_M` below that estimate: the
  simulation's depth criterion against the estimated rim instead of the true one (a tip that far below a
  rigid surface can only be in a hole). The offset from the planned axis is reported, not judged (a search
  that found a displaced hole ends off the plan on purpose).
* *After*: an episode that did not complete stops the run (:class:`~dmpctl.drivers.rtde.RobotFault`, its log
  already kept); else the peg leaves the hole straight up to the start's height (positional, force
  guarded), then a slow moveJ to the start: it leaves the bore along its axis wherever the strategy found
  the hole.

The driver connects at the first episode that moves, so a run of refused or already-logged jobs connects
to nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from dmpctl.control.loop import DEFAULT_FORCE_LIMIT_N, DEFAULT_START_TOL_RAD, ExecutionLog, Safety, execute
from dmpctl.control.plan import JointTrajectory, Plan
from dmpctl.control.strategies.positional import Positional
from dmpctl.drivers.base import DriverState
from dmpctl.drivers.rtde import ARRIVAL_TOL_RAD, RobotFault, RTDEDriver
from dmpctl.episodes.layer import Job, Verdict, classify, describe
from dmpctl.sim import insertion

#: Closer than this to the start [rad], the first servo step is taken as it is; farther, a slow moveJ closes it.
START_SNAP_RAD = ARRIVAL_TOL_RAD


def robot_criteria(task_depth_m: float) -> dict[str, Any]:
    """The numbers a robot's log is judged by (the execution log's ``criteria``; module docstring)."""
    return {
        "min_depth_m": insertion.MIN_DEPTH_M, "max_lateral_m": None, "demonstrated_depth_m": float(task_depth_m),
        "rim": "estimated: the trajectory's goal height + the task's insertion depth (forward kinematics)",
    }  # fmt: skip


class RobotCell:
    """A UR at ``host`` as a :class:`~.layer.Cell` (module docstring).

    ``wrench``: the force source (``rtde`` or ``ft300:DEVICE``); ``modules``: ur_rtde's modules (tests);
    ``say``: where progress messages go; ``attempts``: attempts per job's strategy, for the messages.
    """

    def __init__(
        self,
        host: str,
        robot: Any,
        *,
        task_depth_m: float,
        force_limit_n: float = DEFAULT_FORCE_LIMIT_N,
        start_tol_rad: float = DEFAULT_START_TOL_RAD,
        approach: bool = False,
        wrench: str = "rtde",
        modules: Any = None,
        say: Callable[[str], None] = lambda _m: None,
        attempts: Callable[[str], int] = lambda _s: 1,
    ) -> None:
        self.host, self.robot, self.task_depth_m = host, robot, float(task_depth_m)
        self.force_limit_n, self.start_tol_rad, self.approach = (
            float(force_limit_n),
            float(start_tol_rad),
            approach,
        )
        self.safety = Safety(force_limit_n=self.force_limit_n, start_tol_rad=self.start_tol_rad)
        self.wrench, self.modules, self.say, self.attempts = wrench, modules, say, attempts
        self.criteria = robot_criteria(task_depth_m)
        self._driver: RTDEDriver | None = None
        self._job: Job | None = None
        self._verdict: Verdict | None = None
        #: the episode running, as messages name it ("" between episodes)
        self.current = ""

    # ------------------------------------------------------------------------------------------ the driver
    @property
    def driver(self) -> RTDEDriver:
        if self._driver is None:
            self._driver = _connect(self.host, self.wrench, self.robot, self.modules, self.say)
        return self._driver

    @property
    def connected(self) -> bool:
        return self._driver is not None

    def controller(self) -> dict[str, Any]:
        """What the log's settings say of the controller (nothing before the first connection)."""
        if self._driver is None:
            return {}
        info = self._driver.info
        return {"controller": info.version if info else "unknown", "controller_period_s": self._driver.period}

    def stop(self) -> None:
        if self._driver is not None:
            self._driver.stop()

    def close(self) -> None:
        if self._driver is not None:
            self._driver.close()

    # ------------------------------------------------------------------------------------------ the cell
    def start(self, job: Job, iteration: int) -> None:
        """moveJ to the start when asked (approach) or when a small gap would make the first step a jump."""
        driver = self.driver  # connects on the first episode that moves
        n = self.attempts(job.strategy)
        self.current = f"hole {job.hole_id} ({job.strategy}" + (
            f", attempt {iteration}/{n})" if n > 1 else ")"
        )
        self._job, self._verdict = job, None
        q0 = job.plan.trajectory.q[0]
        gap = float(np.abs(driver.joint_positions() - q0).max())
        if (gap > self.start_tol_rad and self.approach) or START_SNAP_RAD < gap <= self.start_tol_rad:
            self.say(f"{self.current}: moving to the start ({gap:.3f} rad away) with moveJ")
            driver.move_to(q0)

    def observe(self, state: DriverState) -> tuple[float, float, float]:
        """The tip by forward kinematics against the estimated rim."""
        assert self._job is not None, "observe before start"
        rim = np.asarray(self._job.rim_nominal, dtype=float)
        tip = self.robot.fk(np.asarray(state.q, dtype=float))[0]
        return float(rim[2] - tip[2]), float(tip[0] - rim[0]), float(tip[1] - rim[1])

    def judge(self, log: ExecutionLog) -> Verdict:
        """The simulation's depth criterion against the estimated rim; inside is not judged (lateral 0)."""
        assert self._job is not None, "judge before start"
        rim = self._job.rim_nominal
        tip = self.robot.fk(log.q_meas[-1])[0] if len(log.t) else np.array(rim)
        depth = float(rim[2] - tip[2])
        lateral = float(np.hypot(tip[0] - rim[0], tip[1] - rim[1]))
        success, reason = classify(log, depth, 0.0)
        detail = describe(reason, log, depth, lateral).replace(
            "off the hole axis", "off the planned hole axis"
        )
        detail += " (forward kinematics against the estimated rim: no ground truth on a robot)"
        self._verdict = Verdict(bool(success), reason, detail, depth, lateral, self.criteria)
        return self._verdict

    def refuse(self, job: Job, detail: str) -> Verdict:
        """Nothing was sent and nothing measured."""
        return Verdict(False, "refused", detail, 0.0, 0.0, self.criteria)

    def finish(self, log: ExecutionLog) -> None:
        """Stop the run after an episode that did not complete; else leave the hole and go back to the start."""
        if log.outcome != "completed":
            raise RobotFault(f"{self.current} stopped: {log.reason}; robot stopped")
        assert self._job is not None and self._verdict is not None
        _retract(self.driver, log, self._job.plan.trajectory, self.robot, self.force_limit_n)
        self.say(f"{self.current}: {self._verdict.reason}, peak force {log.peak_force:.1f} N")
        self.current = ""


def _retract(
    driver: RTDEDriver, log: ExecutionLog, traj: JointTrajectory, robot: Any, force_limit_n: float
) -> None:
    """Leave the hole straight up to the start's height (positional, force guarded), then moveJ to the start.

    Straight up, because a compliant or searching strategy ended wherever the hole was: replaying its path
    backwards would drag the peg sideways inside the bore. At the start's height the tool is clear of the
    block, so the joint move back to the start cannot touch it.
    """
    from dmpctl.robot.ik import ik_path

    q_end = np.asarray(log.q_meas[-1], dtype=float)
    p_end, R_end = robot.fk(q_end)
    z_up = max(float(robot.fk(traj.q[0])[0][2]), float(p_end[2]) + 0.01)
    T = max(0.5, (z_up - p_end[2]) / 0.02)  # 20 mm/s
    t = np.arange(int(np.ceil(T / driver.dt)) + 1) * driver.dt
    s = np.minimum(t / T, 1.0)
    s = 3 * s**2 - 2 * s**3
    P = p_end + np.outer(s * (z_up - p_end[2]), [0.0, 0.0, 1.0])
    Q = ik_path(robot, P, R_end, q_end)
    up = execute(
        driver, Plan(0, JointTrajectory(t, Q, np.gradient(Q, t, axis=0))), Positional(settle_s=0.2), robot,
        Safety(force_limit_n=force_limit_n, tare_ticks=1),
    )  # fmt: skip
    if up.outcome != "completed":
        raise RobotFault(f"leaving the hole stopped: {up.reason}")
    driver.move_to(traj.q[0])


def _connect(host: str, wrench: str, robot: Any, modules: Any, say: Callable[[str], None]) -> RTDEDriver:
    from dmpctl.drivers.wrench import FT300Wrench, parse_wrench_option

    kind, device = parse_wrench_option(wrench)
    source = None
    if kind == "ft300":
        from dmpctl.drivers.ft300 import FT300

        source = FT300Wrench(FT300(device), robot)
    try:
        return RTDEDriver(host, wrench=source, modules=modules, warn=say)
    except BaseException:
        if source is not None:
            source.close()
        raise
