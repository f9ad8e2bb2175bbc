"""The one executor: a tick loop over a :class:`~dmpctl.control.plan.Plan`, a Driver and a Strategy.

Every episode, whatever the strategy and the robot, runs :func:`execute`: the start check, the tare, then
one tick per driver period (read, check, ask the strategy, check the command, log, servo). The strategy
decides each tick's command; the executor owns what must hold whatever it does (the robot's own stops, a
live force sensor, the force guard, the joint limits), and refuses rather than clips. The sequence and the
reasons for each check: docs/design/execution.md, "The executor: what every episode runs".
"""

from __future__ import annotations

import contextlib
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from dmpctl.control.filters import tare
from dmpctl.control.plan import Plan
from dmpctl.drivers.base import Driver, DriverFault, DriverState
from dmpctl.errors import SafetyError
from dmpctl.robot.limits import MARGIN, ForceGuard, check_start

#: Force [N] above which the loop stops the robot (mean over the guard window): several times the sustained
#: forces of a good insertion (< 20 N), well below a UR's 150 N protective stop.
DEFAULT_FORCE_LIMIT_N = 60.0
#: Guard window in ticks (50 ms at 100 Hz): several contact impacts long, short beside a jam.
DEFAULT_GUARD_WINDOW = 5
#: How far the measured joints may be from the trajectory's first waypoint when the loop starts [rad].
DEFAULT_START_TOL_RAD = 0.01
#: Hold after the end of the trajectory [s]: the arm and the admittance settle before the result is read.
DEFAULT_SETTLE_S = 1.5
#: Ticks (at rest at the start) whose wrench mean is the tare.
DEFAULT_TARE_TICKS = 10
#: Oldest wrench sample the loop acts on [s]: five periods of a 100 Hz F/T sensor. A sensor read by a faster
#: loop repeats its last sample up to one sensor period; older than this it has stopped sending.
DEFAULT_MAX_WRENCH_AGE_S = 0.05
#: Fresh samples with identical values that make a frozen sensor (100 ms at 100 Hz). With 0.1 N of noise on
#: six channels two live samples are never bit-identical, let alone ten (the FT300 resolves 0.01 N). An ideal,
#: noise-free sensor (a simulation without noise, a test double) does repeat itself at rest: 0 turns it off.
DEFAULT_FREEZE_SAMPLES = 10

# stop classes recorded in ExecutionLog.stop (ExecutionLog.reason carries the sentence)
STOP_NONE = ""
STOP_START = "start_pose"
STOP_POSITION = "joint_position_limit"
STOP_SPEED = "joint_speed_limit"
STOP_ACCELERATION = "joint_acceleration_limit"
STOP_FORCE = "force_limit"
STOP_PROTECTIVE = "protective_stop"
STOP_TIMEOUT = "timeout"
STOP_DROPOUT = "sensor_dropout"
STOP_FREEZE = "sensor_freeze"
STOP_SERVO_TIMEOUT = "servo_timeout"
STOP_ROBOT = "robot_fault"
STOP_SEARCH = "search_timeout"
STOP_CLASSES = (
    STOP_NONE, STOP_START, STOP_POSITION, STOP_SPEED, STOP_ACCELERATION, STOP_FORCE, STOP_PROTECTIVE,
    STOP_TIMEOUT, STOP_DROPOUT, STOP_FREEZE, STOP_SERVO_TIMEOUT, STOP_ROBOT, STOP_SEARCH,
)  # fmt: skip

#: Phase codes of the log's ``phase`` column (index = code); the last four are the align strategy's.
PHASES = ("tare", "track", "approach", "search", "insert", "settle",
          "max_insert", "align_local_z", "align_global_z", "align_local_y")  # fmt: skip
PHASE_TARE, PHASE_TRACK, PHASE_APPROACH, PHASE_SEARCH, PHASE_INSERT, PHASE_SETTLE = range(6)
PHASE_MAX_INSERT, PHASE_ALIGN_LOCAL_Z, PHASE_ALIGN_GLOBAL_Z, PHASE_ALIGN_LOCAL_Y = range(6, 10)


class Kinematics(Protocol):
    """What the executor and the strategies need of :class:`dmpctl.robot.model.RobotModel`."""

    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity_limits: np.ndarray
    acceleration_limits: np.ndarray

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def jacobian(self, q: np.ndarray) -> np.ndarray: ...

    def fk_batch(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def jacobian_batch(self, Q: np.ndarray) -> np.ndarray: ...


# ------------------------------------------------------------------------------------------ strategy
@dataclass(frozen=True)
class Tick:
    """What a strategy sees each tick: ``k`` ticks and ``t`` [s] since the motion began (after the tare),
    the measured joints ``q`` [rad] and the tared base-frame ``wrench`` [N, N·m] (zeros without a sensor)."""

    k: int
    t: float
    q: np.ndarray
    wrench: np.ndarray


@dataclass
class Command:
    """A strategy's command for one tick: joints ``q`` [rad] and feed-forward ``qd`` [rad/s], plus what the
    log records about it: the plan's time index ``s`` [s], its rate ds/dt, the Cartesian ``offset`` of the
    command from the plan [m] and the ``phase`` (:data:`PHASES`)."""

    q: np.ndarray
    qd: np.ndarray
    s: float = 0.0
    rate: float = 1.0
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    phase: int = PHASE_TRACK


@dataclass(frozen=True)
class End:
    """The strategy ends the episode: ``stop`` "" = completed, else a stop class (``STOP_*``) and ``reason``."""

    stop: str = STOP_NONE
    reason: str = ""


class Strategy(Protocol):
    """Decides each tick's command and when the episode ends (one module each in ``control/strategies``).

    ``name`` is what ``--strategy`` calls it; ``needs_wrench``: the strategy feeds the force back (a driver
    without a sensor cannot run it). :meth:`begin` is called once per episode, before the tare, with
    everything per-trajectory; :meth:`step` once per tick after the tare; :meth:`result` after the episode
    (a JSON-able record of what the strategy did: search time and displacement, …).
    """

    name: str
    needs_wrench: bool

    def begin(self, plan: Plan, robot: Kinematics | None, dt: float) -> None: ...

    def step(self, tick: Tick) -> Command | End: ...

    def result(self) -> dict[str, Any]: ...


#: ``observe(state)`` → (depth of the tip below the rim [m], tip − hole axis in x, y [m]), logged per tick
#: (NaN in the log without one): the simulation's truth, or on a robot an estimate from the measured joints.
Observe = Callable[[DriverState], tuple[float, float, float]]


# ------------------------------------------------------------------------------------------ output
@dataclass
class ExecutionLog:
    """One execution, one row per control tick.

    ``t`` (T,) [s] since the start; ``s`` (T,) trajectory time index of the command; ``rate`` (T,) ds/dt;
    ``phase`` (T,) :data:`PHASES` code; ``q_cmd``, ``q_meas`` (T, n) [rad] (measured *before* the command of
    the same tick); ``wrench`` (T, 6) tared base-frame wrench [N, N·m]; ``depth`` (T,) peg tip below the
    true rim [m], ``hole_dxy`` (T, 2) tip − true hole axis [m] (the stage's ``observe``, else NaN);
    ``offset`` (T, 3) the command's Cartesian offset from the plan [m]; ``compute_s`` (T,) controller time
    per tick, driver calls excluded. ``outcome`` is "completed" (the strategy ended it) or "stopped"; ``stop``
    the class (``STOP_*``) and ``reason`` a sentence; ``protective_stop`` whether the robot reported one;
    ``duration_s`` robot time of the episode (ticks × dt), ``wall_s`` wall time; ``info`` the strategy's
    :meth:`Strategy.result`.
    """

    strategy: str
    t: np.ndarray
    s: np.ndarray
    rate: np.ndarray
    phase: np.ndarray
    q_cmd: np.ndarray
    q_meas: np.ndarray
    wrench: np.ndarray
    depth: np.ndarray
    hole_dxy: np.ndarray
    offset: np.ndarray
    compute_s: np.ndarray
    outcome: str
    stop: str
    reason: str
    protective_stop: bool
    duration_s: float = 0.0
    wall_s: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def lateral(self) -> np.ndarray:
        """(T,) distance of the tip from the true hole axis [m] (NaN without a truth)."""
        return np.hypot(self.hole_dxy[:, 0], self.hole_dxy[:, 1])

    @property
    def peak_force(self) -> float:
        """Largest tared force magnitude of any logged sample [N] (0 for an empty log)."""
        return float(np.linalg.norm(self.wrench[:, :3], axis=1).max()) if len(self.t) else 0.0


class _Recorder:
    """Rows appended per tick, turned into arrays once."""

    FIELDS = (
        "t",
        "s",
        "rate",
        "phase",
        "q_cmd",
        "q_meas",
        "wrench",
        "depth",
        "hole_dxy",
        "offset",
        "compute_s",
    )
    WIDTH = {"wrench": 6, "hole_dxy": 2, "offset": 3}

    def __init__(self) -> None:
        self.rows: dict[str, list] = {k: [] for k in self.FIELDS}

    def add(self, **values: Any) -> None:
        for k in self.FIELDS:
            self.rows[k].append(values[k])

    def arrays(self, n: int) -> dict[str, np.ndarray]:
        out = {}
        for k in self.FIELDS:
            a = np.asarray(self.rows[k], dtype=float)
            width = n if k in ("q_cmd", "q_meas") else self.WIDTH.get(k)
            out[k] = a.reshape(-1, width) if width else a.reshape(-1)
        out["phase"] = out["phase"].astype(int)
        return out


# ------------------------------------------------------------------------------------------ checks
class TickLimits:
    """Per-tick checks of one command: joint position, speed and acceleration limits, with a margin.

    The per-tick form of :func:`dmpctl.robot.limits.check_trajectory` (same ``margin``: positions within the
    limit interval shrunk by margin × half-width, speeds and accelerations within (1 − margin) × limit).
    Speed is checked on the velocity feed-forward *and* on the position step; acceleration on the change of
    both (a position-controlled robot follows the positions, whatever the feed-forward says), so a waypoint
    that jumps is caught whatever velocity comes with it.
    """

    def __init__(
        self,
        names: tuple[str, ...],
        lower: np.ndarray,
        upper: np.ndarray,
        vmax: np.ndarray,
        amax: np.ndarray,
        margin: float = MARGIN,
    ) -> None:
        half = 0.5 * (np.asarray(upper, dtype=float) - np.asarray(lower, dtype=float))
        finite = np.isfinite(half)
        self.names = tuple(names)
        self.lower = np.where(finite, np.asarray(lower) + margin * np.where(finite, half, 0), -np.inf)
        self.upper = np.where(finite, np.asarray(upper) - margin * np.where(finite, half, 0), np.inf)
        self.vmax = (1.0 - margin) * np.asarray(vmax, dtype=float)
        self.amax = (1.0 - margin) * np.asarray(amax, dtype=float)

    @classmethod
    def of(cls, robot: Kinematics, margin: float = MARGIN) -> TickLimits:
        return cls(
            tuple(robot.joint_names), robot.lower, robot.upper, robot.velocity_limits,
            robot.acceleration_limits, margin,
        )  # fmt: skip

    def check(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        q_prev: np.ndarray,
        qd_prev: np.ndarray,
        v_prev: np.ndarray,
        dt: float,
    ) -> tuple[str, str] | None:
        """(stop class, reason) of the first violated limit, or None.

        ``v_prev`` is the previous position step / dt (the speed the robot was last asked to move at).
        """
        out = (q < self.lower) | (q > self.upper)
        if out.any():
            j = int(np.argmax(out))
            return STOP_POSITION, (
                f"{self.names[j]} commanded to {q[j]:.4f} rad, outside [{self.lower[j]:.4f}, "
                f"{self.upper[j]:.4f}] (limits less margin)"
            )
        v = (q - q_prev) / dt
        speed = np.maximum(np.abs(v), np.abs(qd))
        if np.any(speed > self.vmax):
            j = int(np.argmax(speed / self.vmax))
            return (
                STOP_SPEED,
                f"{self.names[j]} commanded at {speed[j]:.3f} rad/s, allowed {self.vmax[j]:.3f} rad/s",
            )
        acc = np.maximum(np.abs(v - v_prev), np.abs(qd - qd_prev)) / dt
        if np.any(acc > self.amax):
            j = int(np.argmax(acc / self.amax))
            return STOP_ACCELERATION, (
                f"{self.names[j]} commanded at {acc[j]:.2f} rad/s², allowed {self.amax[j]:.2f} rad/s²"
            )
        return None


@dataclass(frozen=True)
class Safety:
    """The executor's limits (defaults and their reasons at the top of this module)."""

    force_limit_n: float = DEFAULT_FORCE_LIMIT_N
    guard_window: int = DEFAULT_GUARD_WINDOW
    start_tol_rad: float = DEFAULT_START_TOL_RAD
    tare_ticks: int = DEFAULT_TARE_TICKS
    max_wrench_age_s: float = DEFAULT_MAX_WRENCH_AGE_S
    freeze_samples: int = DEFAULT_FREEZE_SAMPLES
    #: joint limits checked every tick (None: from the robot model given to :func:`execute`)
    limits: TickLimits | None = None


class SensorWatch:
    """Is the force sensor alive? Dropout (no fresh sample) and freeze (fresh samples, identical values)."""

    def __init__(self, max_age_s: float, freeze_samples: int) -> None:
        self.max_age_s, self.freeze_samples = float(max_age_s), int(freeze_samples)
        self._stamp: float | None = None
        self._value: np.ndarray | None = None
        self._same = 0

    def check(self, state: DriverState) -> tuple[str, str] | None:
        """(stop class, reason) if the sensor failed, else None."""
        w = state.wrench
        if w is None or not np.all(np.isfinite(w)):
            return (
                STOP_DROPOUT,
                f"no valid wrench sample at t = {state.t:.2f} s ({'none' if w is None else 'NaN'})",
            )
        age = state.t - state.wrench_t
        if age > self.max_age_s + 1e-9:
            return STOP_DROPOUT, (
                f"the force sensor stopped sending: last sample {1000 * age:.0f} ms old at t = {state.t:.2f} s "
                f"(allowed {1000 * self.max_age_s:.0f} ms)"
            )
        if self._stamp is None or state.wrench_t != self._stamp:  # a fresh sample
            same = self._value is not None and np.array_equal(w, self._value)
            self._same = self._same + 1 if same else 0
            self._stamp, self._value = state.wrench_t, np.array(w, dtype=float)
            if 0 < self.freeze_samples <= self._same + 1:
                return STOP_FREEZE, (
                    f"the force sensor is frozen: {self.freeze_samples} fresh samples with identical values "
                    f"up to t = {state.t:.2f} s"
                )
        return None


# ------------------------------------------------------------------------------------------ the loop
def execute(
    driver: Driver,
    plan: Plan,
    strategy: Strategy,
    robot: Kinematics | None = None,
    safety: Safety | None = None,
    observe: Observe | None = None,
) -> ExecutionLog:
    """Run one episode of ``strategy`` on ``plan`` with ``driver`` (see the module docstring).

    ``robot`` gives the joint limits checked every tick (unless ``safety.limits``) and the kinematics the
    strategy needs. A strategy that needs force on a driver without a sensor is refused (SafetyError),
    before anything moves.
    """
    safety = safety or Safety()
    traj = plan.trajectory
    dt = float(driver.dt)
    n = traj.q.shape[1]
    has_wrench = bool(getattr(driver, "has_wrench", True))
    if strategy.needs_wrench and not has_wrench:
        raise SafetyError(f"strategy {strategy.name} needs a force sensor; this driver has none")
    rec = _Recorder()
    limits = safety.limits if safety.limits is not None else (TickLimits.of(robot) if robot else None)
    guard = ForceGuard(safety.force_limit_n)
    watch = SensorWatch(safety.max_wrench_age_s, safety.freeze_samples) if has_wrench else None
    window: deque[np.ndarray] = deque(maxlen=max(1, safety.guard_window))
    wall0 = time.perf_counter()
    last_pstop = [False]

    def finish(outcome: str, stop: str = STOP_NONE, reason: str = "") -> ExecutionLog:
        if stop:
            driver.stop()  # a stopped robot is not read again (a real one may refuse: its script has ended)
        else:
            with contextlib.suppress(DriverFault):  # a protective stop during the last period counts too
                last_pstop[0] = last_pstop[0] or driver.read().protective_stop
        arrays = rec.arrays(n)
        return ExecutionLog(
            strategy=strategy.name, **arrays, outcome=outcome, stop=stop, reason=reason,
            protective_stop=last_pstop[0], duration_s=len(arrays["t"]) * dt, wall_s=time.perf_counter() - wall0,
            info=strategy.result(),
        )  # fmt: skip

    try:
        state = driver.read()
    except DriverFault as exc:
        return finish("stopped", exc.kind, str(exc))
    try:
        check_start(state.q, traj.q[0], safety.start_tol_rad, tuple(robot.joint_names) if robot else None)
    except SafetyError as exc:
        return finish("stopped", STOP_START, str(exc))
    strategy.begin(plan, robot, dt)

    tare_ticks = int(safety.tare_ticks)
    bias = np.zeros(6)
    tare_buf: list[np.ndarray] = []
    q_prev, qd_prev, v_prev = np.asarray(state.q, dtype=float).copy(), np.zeros(n), np.zeros(n)
    last = Command(traj.q[0], np.zeros(n), phase=PHASE_TARE)
    limit_n = safety.force_limit_n
    nan2 = np.full(2, np.nan)
    k = 0
    while True:
        try:
            state = driver.read()
        except DriverFault as exc:
            return finish("stopped", exc.kind, str(exc))
        q_meas = np.asarray(state.q, dtype=float)
        w_raw = np.asarray(state.wrench, dtype=float) if state.wrench is not None else np.zeros(6)
        truth = observe(state) if observe is not None else None
        c0 = time.perf_counter()  # controller time from here: the driver's own calls are not ours
        last_pstop[0] = last_pstop[0] or state.protective_stop

        if k < tare_ticks:
            tare_buf.append(w_raw)
        elif k == tare_ticks and tare_buf:
            bias = tare(np.asarray(tare_buf))
        w = w_raw - bias
        depth, dxy = (truth[0], np.array(truth[1:3])) if truth is not None else (np.nan, nan2)

        # a stop's last row shows what was measured when the loop stopped; its command is "hold here"
        row = {"t": k * dt, "q_meas": q_meas, "wrench": w, "depth": depth, "hole_dxy": dxy}
        hold = {**row, "s": last.s, "rate": 0.0, "phase": last.phase, "q_cmd": q_meas, "offset": last.offset}

        def halt(stop: str, reason: str) -> ExecutionLog:
            rec.add(**hold, compute_s=time.perf_counter() - c0)  # noqa: B023 (called in this iteration)
            return finish("stopped", stop, reason)

        if state.protective_stop:
            return halt(STOP_PROTECTIVE, "the robot's protective stop triggered")
        if state.fault:
            return halt(STOP_ROBOT, state.fault)
        if watch is not None:
            bad = watch.check(state)
            if bad is not None:
                return halt(*bad)
        # the guard sees the mean wrench of the window: an impact spike of a few milliseconds cannot trip it,
        # a push (or a train of impacts) that averages over the limit does (ForceGuard is asked only when it
        # would object, so the usual tick costs one mean)
        window.append(w)
        mean = np.mean(window, axis=0) if len(window) > 1 else w
        fx, fy, fz = mean[0], mean[1], mean[2]
        if not math.sqrt(fx * fx + fy * fy + fz * fz) <= limit_n:  # also catches NaN
            try:
                guard.check(mean)
            except SafetyError as exc:
                return halt(STOP_FORCE, f"{exc} (mean of the last {len(window)} samples)")

        if k < tare_ticks:  # taring: hold the start
            cmd = Command(traj.q[0], np.zeros(n), 0.0, 0.0, np.zeros(3), PHASE_TARE)
        else:
            out = strategy.step(Tick(k - tare_ticks, (k - tare_ticks) * dt, q_meas, w))
            if isinstance(out, End):
                return finish("completed" if not out.stop else "stopped", out.stop, out.reason)
            cmd = out

        if limits is not None:
            bad = limits.check(cmd.q, cmd.qd, q_prev, qd_prev, v_prev, dt)
            if bad is not None:
                return halt(bad[0], f"refused the command at t = {k * dt:.2f} s: {bad[1]}")
        rec.add(**row, s=cmd.s, rate=cmd.rate, phase=cmd.phase, q_cmd=cmd.q, offset=np.array(cmd.offset, dtype=float),
                compute_s=time.perf_counter() - c0)  # fmt: skip
        try:
            driver.servo(cmd.q, cmd.qd)
        except DriverFault as exc:
            return finish("stopped", exc.kind, str(exc))
        v_prev = (cmd.q - q_prev) / dt
        q_prev, qd_prev = cmd.q, cmd.qd
        last = cmd
        k += 1
