"""A Universal Robot over RTDE (ur_rtde 1.6.5) behind the executor's driver interface: servo, read, stop.

The executor ticks at 100 Hz (``dt = 0.01``); the controller wants a servoJ target every one of its own
cycles (8 ms on a CB3, 2 ms on an e-series). :meth:`RTDEDriver.servo` therefore sends, inside each 10 ms
tick, one servoJ per controller cycle, interpolated linearly from the previous command to the new one (a
straight line between two checked waypoints never leaves them: its speed is the checked step's speed), and
returns at the end of the tick: one tick of latency, the price of never extrapolating. servoJ's own
lookahead smooths the corners. A tick that starts more than half a tick late (a busy host) starts its
schedule anew rather than sending its targets in a burst and leaving the next tick no time, and a read
waits up to two controller periods for a package the last read has not seen: the loop does not tick twice
on one measurement, and the robot's time stretches instead.

Every read and every servo call first checks that the robot is still there, and raises
:class:`RobotFault` (after stopping what it can) when it is not:

* both interfaces connected (ur_rtde's receive thread gives up on a closed socket);
* the RTDE stream fresh: the controller's timestamp advanced within :data:`STALL_TIMEOUT_S` (a frozen
  stream leaves ur_rtde's getters returning the last sample, and its servoJ returning True, for seconds);
* the control script running, and servoJ accepted.

A protective stop is reported by :attr:`RTDEDriver.protective_stop` (the executor stops and logs it).

Stopping (``stop``) is ``servoStop`` then ``stopScript`` on every path. ur_rtde waits for the controller to
confirm a non-real-time command for up to 300 s; a stop must not hang on a controller that is gone, so each
call runs on a helper thread for at most :data:`STOP_TIMEOUT_S` (ur_rtde releases the GIL while it waits).

Connecting asks the dashboard server (29999) first, for one clear line instead of a timeout: the
PolyScope version (3.x is a 125 Hz CB3, 5.x a 500 Hz e-series), whether an e-series is in remote control,
and the safety status.

Wrench sources (:mod:`dmpctl.drivers.wrench`): ``rtde`` reads ``getActualTCPForce`` (base frame, at the
TCP): the built-in flange sensor of an e-series, but on a CB3 the controller's estimate from the joint
currents — not a force/torque sensor (a warning says so); ``ft300:/dev/ttyUSB0`` reads the Robotiq FT300
over its own USB link (:mod:`dmpctl.drivers.ft300`).
"""

from __future__ import annotations

import contextlib
import importlib
import threading
import time
import types
import weakref
from collections.abc import Callable
from typing import Any

import numpy as np

from dmpctl.drivers import console
from dmpctl.drivers.base import DriverState
from dmpctl.errors import DmpctlError

#: servoJ argument ranges checked by ur_rtde 1.6.5 (checked here too, so a bad option fails before motion).
LOOKAHEAD_RANGE = (0.03, 0.2)
GAIN_RANGE = (100.0, 2000.0)
#: The executor's tick [s].
LOOP_DT = 0.01
#: A stream whose controller timestamp has not advanced for this long is stalled [s]: 62 CB3 cycles, long
#: beside any scheduling hiccup of a busy host, short beside what a person watching the arm would notice.
STALL_TIMEOUT_S = 0.5
#: The longest a stop command may take before dmpctl gives up waiting for the controller's answer [s].
STOP_TIMEOUT_S = 1.0
#: Joints this close to a target [rad] count as there: a first servo step of this size is 0.1 rad/s and
#: 10 rad/s² at 100 Hz, inside every UR5 limit. Closer to a trajectory's start, the start is taken as it is.
ARRIVAL_TOL_RAD = 1e-3
#: How long the receive stream may take to show a finished moveJ's target, or a tare [s].
ARRIVAL_TIMEOUT_S = 2.0
#: A force offset [N] that zeroFtSensor removes visibly: several times the noise of a CB3's estimate at rest.
TARE_VISIBLE_N = 2.0
#: Leading-axis speed [rad/s] and acceleration [rad/s^2] of moveJ moves (to the start, back out).
MOVE_SPEED = 0.25
MOVE_ACCELERATION = 0.5

#: ``runtime_state`` of a running program (UR's RTDE guide).
RUNTIME_PLAYING = 2

INSTALL_HINT = "ur_rtde is not installed: pip install 'dmpctl[ur]'"
#: What dmpctl reads from the receive interface (the smaller the recipe, the less the controller sends).
RECEIVE_VARIABLES = (
    "timestamp", "actual_q", "actual_qd", "actual_TCP_force", "safety_status_bits", "runtime_state",
)  # fmt: skip


class RobotConnectionError(DmpctlError):
    """The robot could not be reached, refused the connection, or ur_rtde is missing."""


class RobotFault(DmpctlError):
    """The robot went away or stopped by itself during a run (it has been stopped as far as possible)."""


def load_rtde_modules() -> tuple[types.ModuleType, types.ModuleType, types.ModuleType]:
    """ur_rtde's ``rtde_control``, ``rtde_receive`` and ``dashboard_client`` bindings."""
    try:
        return tuple(importlib.import_module(m) for m in ("rtde_control", "rtde_receive", "dashboard_client"))
    except ImportError:
        raise RobotConnectionError(INSTALL_HINT) from None


def one_line(exc: BaseException) -> str:
    """The first line of an exception's message (ur_rtde's can span several)."""
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _quietly(call: Callable[[], Any]) -> None:
    with contextlib.suppress(Exception):
        call()


#: Helper threads making a ur_rtde call, which a timeout may abandon inside ur_rtde's C++ (GIL released).
_NATIVE_CALLS: weakref.WeakSet[threading.Thread] = weakref.WeakSet()


def native_call_thread(target: Callable[[], Any], name: str) -> threading.Thread:
    """A daemon thread for one ur_rtde call, counted by :func:`calls_in_flight` while it runs."""
    th = threading.Thread(target=target, daemon=True, name=name)
    _NATIVE_CALLS.add(th)
    return th


def calls_in_flight() -> bool:
    """Whether a ur_rtde call abandoned on a helper thread still runs. The process must then end without
    finalizing the interpreter (:func:`dmpctl.cli.main`): tearing down the interfaces under a C++ call that
    is still using them crashes the process (a fresh-clone CI run saw exit -11, SIGSEGV, after the
    controller was killed mid-run and servoStop was left waiting for it)."""
    return any(th.is_alive() for th in list(_NATIVE_CALLS))


def _bounded(call: Callable[[], Any], timeout: float) -> tuple[bool, Any]:
    """(finished, result) of ``call`` run on a daemon thread for at most ``timeout`` seconds."""
    out: list[Any] = []

    def run() -> None:
        with contextlib.suppress(Exception):
            out.append(call())

    th = native_call_thread(run, "dmpctl-rtde-stop")
    th.start()
    th.join(timeout)
    return (not th.is_alive()), (out[0] if out else None)


class ControllerInfo:
    """What the dashboard server says before anything moves."""

    def __init__(self, version: str, remote: bool | None, safety: str) -> None:
        self.version = version
        self.major = int(version.split(".")[0]) if version[:1].isdigit() else 0
        self.remote = remote
        self.safety = safety

    @property
    def eseries(self) -> bool:
        return self.major >= 5

    @property
    def period(self) -> float:
        """The controller cycle [s]: 2 ms e-series, 8 ms CB3."""
        return 0.002 if self.eseries else 0.008


def ask_dashboard(dash_mod: Any, host: str) -> ControllerInfo:
    """Connect to the dashboard server; refuse a robot that is not ready for remote commands."""
    try:
        dash = dash_mod.DashboardClient(host)
        dash.connect()
        if not dash.isConnected():
            raise RuntimeError("no answer on the dashboard port 29999")
        version = dash.polyscopeVersion().strip()
        info = ControllerInfo(version, None, "")
        if info.major == 5 and int((version.split(".") + ["0"])[1]) >= 6:
            info.remote = bool(dash.isInRemoteControl())
        info.safety = dash.safetystatus().strip()
        dash.disconnect()
    except RuntimeError as exc:
        raise RobotConnectionError(
            f"cannot reach the UR dashboard server at {host}: {one_line(exc)}"
        ) from None
    if info.remote is False:
        raise RobotConnectionError(
            f"the UR at {host} is not in remote control: switch it to Remote Control on the teach pendant"
        )
    if "NORMAL" not in info.safety.upper():
        raise RobotConnectionError(f"the UR at {host} is not ready: {info.safety}")
    return info


class RTDEDriver:
    """A UR arm streamed with interpolated servoJ at its controller rate under a 100 Hz executor.

    ``wrench``: a wrench source (``read(q) -> base-frame wrench``, ``age()`` of that reading [s], ``close()``),
    default the RTDE TCP force.
    ``lookahead`` [s] and ``gain`` of servoJ; ``speed``/``acceleration`` are passed to servoJ as ur_rtde
    requires, though URScript's servoj ignores them. ``modules``: ``(rtde_control, rtde_receive,
    dashboard_client)`` (default ur_rtde's; ``dashboard_client`` may be None to skip the dashboard checks,
    the controller period then comes from ``period``).
    """

    dt = LOOP_DT

    def __init__(
        self,
        host: str,
        *,
        wrench: Any = None,
        lookahead: float = 0.1,
        gain: float = 300.0,
        speed: float = 0.5,
        acceleration: float = 0.5,
        modules: tuple[Any, Any, Any] | None = None,
        period: float | None = None,
        stall_timeout_s: float = STALL_TIMEOUT_S,
        warn: Callable[[str], None] | None = None,
    ) -> None:
        if not LOOKAHEAD_RANGE[0] <= lookahead <= LOOKAHEAD_RANGE[1]:
            raise DmpctlError(f"servoJ lookahead {lookahead:g} s outside ur_rtde's range {LOOKAHEAD_RANGE}")
        if not GAIN_RANGE[0] <= gain <= GAIN_RANGE[1]:
            raise DmpctlError(f"servoJ gain {gain:g} outside ur_rtde's range {GAIN_RANGE}")
        self.host = host
        self.lookahead, self.gain = float(lookahead), float(gain)
        self.speed, self.acceleration = float(speed), float(acceleration)
        self.stall_timeout_s = float(stall_timeout_s)
        self._say = warn or (lambda _m: None)
        self._stopped = self._closed = False
        self._ctl = self._rcv = None
        self.ft_zeroed = False
        ctl_mod, rcv_mod, dash_mod = modules if modules is not None else load_rtde_modules()
        self.info = ask_dashboard(dash_mod, host) if dash_mod is not None else None
        self.period = period or (self.info.period if self.info else 0.008)
        rate = 1.0 / self.period
        try:
            self._rcv = rcv_mod.RTDEReceiveInterface(host, rate, list(RECEIVE_VARIABLES))
            self._ctl = ctl_mod.RTDEControlInterface(host, rate)
        except RuntimeError as exc:
            self._disconnect()
            raise RobotConnectionError(
                f"cannot connect to the UR controller at {host}: {one_line(exc)}"
            ) from None
        if wrench is None:
            from dmpctl.drivers.wrench import RtdeWrench

            wrench = RtdeWrench(self._rcv, eseries=bool(self.info and self.info.eseries), warn=self._say)
            # tare the controller's reading now, at rest with the tool free (the loop tares again per run)
            self._last_ts, self._last_fresh = float(self._rcv.getTimestamp()), time.monotonic()
            self.ft_zeroed = self.zero_ft()
        self.wrench = wrench
        self._last_ts = float(self._rcv.getTimestamp())
        self._last_fresh = time.monotonic()
        self._read_ts: float | None = None  # the controller time of the package the last read saw
        self._q_cmd: np.ndarray | None = None
        self._tick_start: float | None = None
        self._next_cycle = 0.0

    # --- health ----------------------------------------------------------------------------------------
    def _fault(self, message: str) -> RobotFault:
        """Stop, and the fault's one line; a stop the controller did not confirm is said in that line."""
        unconfirmed = self.stop(quiet=True)
        if unconfirmed:
            message += (
                f" ({' and '.join(unconfirmed)} not confirmed by the controller within {STOP_TIMEOUT_S:g} s)"
            )
        return RobotFault(message)

    def _connected(self) -> bool:
        with contextlib.suppress(Exception):
            return bool(self._rcv.isConnected() and self._ctl.isConnected())
        return False

    def check(self) -> None:
        """Raise RobotFault if the connection is gone, the stream stalled or the control script stopped."""
        if not (self._rcv.isConnected() and self._ctl.isConnected()):
            raise self._fault(f"lost the connection to the UR controller at {self.host}")
        ts, now = float(self._rcv.getTimestamp()), time.monotonic()
        if ts != self._last_ts:
            self._last_ts, self._last_fresh = ts, now
        elif now - self._last_fresh > self.stall_timeout_s:
            raise self._fault(
                f"the RTDE stream from {self.host} stalled: no new data for {now - self._last_fresh:.2f} s"
            )
        if not self.protective_stop and not self._ctl.isProgramRunning() and not self._stopped_by_safety():
            raise self._fault(f"the control script stopped running on the UR controller at {self.host}")

    def _stopped_by_safety(self) -> bool:
        """Whether a protective stop stopped the script, read from the receive stream once it shows the stop.

        The two interfaces have a connection each: the control interface may see its script stopped some
        packages before the receive interface sees the protective stop that stopped it (a busy host
        serves their threads at different times). The cause is read from one package: the first in which
        the receive stream, too, shows the program not playing (a protective stop and the program's stop
        come together), waited for at most the stall timeout.
        """
        end = time.monotonic() + self.stall_timeout_s
        while not self.protective_stop:
            if self._rcv.getRuntimeState() != RUNTIME_PLAYING or time.monotonic() > end:
                return self.protective_stop
            time.sleep(self.period)
        return True

    @property
    def protective_stop(self) -> bool:
        """The controller reports a protective stop (or an emergency stop)."""
        return bool(self._rcv.isProtectiveStopped() or self._rcv.isEmergencyStopped())

    # --- the Driver interface --------------------------------------------------------------------------
    has_wrench = True

    def read(self) -> DriverState:
        """The executor's read (:class:`~dmpctl.drivers.base.DriverState`): joints, wrench, stop flags.

        The wrench is stamped with the controller time of the joints less the wrench source's age: the
        executor's sensor watch then sees an FT300 whose stream stopped age (the RTDE wrench comes with the
        joints, whose stream ``check`` watches).
        """
        self.check()
        self._await_package()
        t = self.timestamp()
        q = np.asarray(self._rcv.getActualQ(), dtype=float)
        w = self.wrench_base()
        return DriverState(t, q, w, t - float(self.wrench.age()), self.protective_stop)

    def _await_package(self) -> None:
        """Wait, at most two controller periods, for a package newer than the one the last read saw.

        The controller sends one every 8 ms (2 ms) and the loop reads every 10 ms, so there always is one,
        unless the host serves ur_rtde's receive thread late: then the loop would act twice on the same
        measurement (the force loops integrate a stale error twice). A stalled stream is ``check``'s.
        """
        end = time.monotonic() + 2 * self.period
        while self._rcv.getTimestamp() == self._read_ts and time.monotonic() < end:
            time.sleep(self.period / 8)
        self._read_ts = self._rcv.getTimestamp()

    def joint_positions(self) -> np.ndarray:
        """``getActualQ()`` [rad], chain order (after the health check)."""
        self.check()
        return np.asarray(self._rcv.getActualQ(), dtype=float)

    def joint_velocities(self) -> np.ndarray:
        return np.asarray(self._rcv.getActualQd(), dtype=float)

    def timestamp(self) -> float:
        """Controller time [s] of the latest RTDE sample."""
        return float(self._rcv.getTimestamp())

    def wrench_base(self) -> np.ndarray:
        """The wrench source's reading: (fx fy fz tx ty tz), base axes [N, N·m]."""
        return np.asarray(self.wrench.read(np.asarray(self._rcv.getActualQ(), dtype=float)), dtype=float)

    def servo(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """Stream the tick from the previous command to ``q``: one servoJ per controller cycle, then return."""
        q = np.asarray(q, dtype=float)
        if q.shape != (6,) or not np.isfinite(q).all():
            raise self._fault(f"servo target must be 6 finite joint values, got {q!r}")
        self.check()
        now = time.monotonic()
        if self._tick_start is None or now - self._tick_start > 0.5 * self.dt:  # first tick, or late
            self._tick_start, self._next_cycle = now, now
        if self._q_cmd is None:
            self._q_cmd = np.asarray(self._rcv.getActualQ(), dtype=float)
        q0, end = self._q_cmd, self._tick_start + self.dt
        while self._next_cycle < end - 1e-6:
            _sleep_until(self._next_cycle)
            w = min(1.0, (self._next_cycle + self.period - self._tick_start) / self.dt)
            target = [float(v) for v in q0 + w * (q - q0)]
            try:  # ur_rtde's binding takes these positionally only
                ok = self._ctl.servoJ(
                    target, self.speed, self.acceleration, self.period, self.lookahead, self.gain
                )
            except RuntimeError as exc:  # its reconnect attempt failed: the controller is gone
                raise self._fault(
                    f"lost the connection to the UR controller at {self.host}: {one_line(exc)}"
                ) from None
            if not ok:
                if self.protective_stop or self._stopped_by_safety():  # the executor's next read logs it
                    self._tick_start = None
                    return
                raise self._fault(f"the UR controller at {self.host} refused servoJ")
            self._next_cycle += self.period
        self._q_cmd = q
        _sleep_until(end)
        self._tick_start = end

    def stop(self, quiet: bool = False) -> list[str]:
        """``servoStop`` then ``stopScript``, each bounded in time; safe to call more than once. Returns the
        commands the controller did not confirm, each also a warning unless ``quiet`` or the connection is
        gone (then no answer is what the fault's own line already says: the warning goes to the library's
        log, :mod:`dmpctl.drivers.console`)."""
        if self._stopped or self._ctl is None:
            return []
        self._stopped = True
        self._q_cmd = None
        ctl = self._ctl
        lost = not self._connected()
        unconfirmed = []
        for name, call in (("servoStop", ctl.servoStop), ("stopScript", ctl.stopScript)):
            done, _ = _bounded(call, STOP_TIMEOUT_S)
            if not done:
                unconfirmed.append(name)
                warning = f"warning: {name} not confirmed by the controller within {STOP_TIMEOUT_S:g} s"
                if lost:
                    console.note(warning, self._say)
                elif not quiet:
                    self._say(warning)
        return [] if lost else unconfirmed

    def close(self) -> None:
        """Stop (if not yet), then disconnect everything (bounded in time)."""
        if self._closed:
            return
        try:
            self.stop()
        finally:
            self._closed = True
            with contextlib.suppress(Exception):
                self.wrench.close()
            self._disconnect()

    def _disconnect(self) -> None:
        """Both interfaces at once: ur_rtde's disconnect waits half a second inside each (bounded)."""
        calls = [iface.disconnect for iface in (self._ctl, self._rcv) if iface is not None]
        threads = [native_call_thread(lambda c=c: _quietly(c), "dmpctl-rtde-disconnect") for c in calls]
        for th in threads:
            th.start()
        end = time.monotonic() + STOP_TIMEOUT_S
        for th in threads:
            th.join(max(0.0, end - time.monotonic()))

    # --- beyond the Driver interface -------------------------------------------------------------------
    def end_servo(self) -> None:
        """Leave servo mode after a finished stream (servoStop; the control script keeps running)."""
        if not self._stopped:
            done, ok = _bounded(self._ctl.servoStop, STOP_TIMEOUT_S)
            if not (done and ok):
                raise self._fault(f"the UR controller at {self.host} did not confirm servoStop")
        self._q_cmd = None
        self._tick_start = None

    def _blocking(self, name: str, call: Callable[[], Any], timeout: float) -> Any:
        """A blocking ur_rtde command on a helper thread, with the health check every tick meanwhile.

        ur_rtde waits up to 300 s for a controller that no longer answers; here a lost connection, a stalled
        stream or ``timeout`` ends the wait (RobotFault; the helper thread is abandoned inside ur_rtde).
        """
        box: list[Any] = []
        th = native_call_thread(lambda: box.append(call()), f"dmpctl-{name}")
        th.start()
        end = time.monotonic() + timeout
        while th.is_alive():
            th.join(self.dt)
            if th.is_alive():
                self.check()
                if time.monotonic() > end:
                    raise self._fault(
                        f"{name} did not finish within {timeout:.0f} s on the UR at {self.host}"
                    )
        if not box or not box[0]:
            why = (
                "protective stop"
                if self.protective_stop or self._stopped_by_safety()
                else "control script stopped?"
            )
            raise self._fault(f"the UR controller at {self.host} refused {name} ({why})")
        return box[0]

    def move_to(
        self, q: np.ndarray, speed: float = MOVE_SPEED, acceleration: float = MOVE_ACCELERATION
    ) -> None:
        """Joint move (``moveJ``) to ``q``, watched every tick; RobotFault if refused or the robot goes away."""
        self.check()
        self.end_servo()
        target = [float(v) for v in np.asarray(q, dtype=float)]
        gap = float(np.abs(np.asarray(target) - self._rcv.getActualQ()).max())
        timeout = 2.0 * (gap / speed + speed / acceleration) + 5.0  # the trapezoid's time, with margin
        self._blocking("moveJ", lambda: self._ctl.moveJ(target, float(speed), float(acceleration)), timeout)
        self._await_arrival(np.asarray(target))

    def _await_arrival(self, q: np.ndarray) -> None:
        """moveJ returned, so the controller is there; wait (bounded) until the receive stream shows it too.

        The receive interface has a connection and a thread of its own, which a busy host may serve some
        packages later than the control interface's: read at once, the joints could still be those of the
        move's end, and a loop starting from them would command a step it never meant (refused by its
        acceleration check, at best). Within :data:`ARRIVAL_TOL_RAD` the first servo step is taken as it is.
        """
        end = time.monotonic() + ARRIVAL_TIMEOUT_S
        while np.abs(np.asarray(self._rcv.getActualQ()) - q).max() > ARRIVAL_TOL_RAD:
            if time.monotonic() > end:
                return  # the caller's start check decides, with the joints as they are read
            self.check()
            time.sleep(self.period)

    def teach_mode(self) -> None:
        """Free drive on (``teachMode()``)."""
        self._blocking("teachMode", self._ctl.teachMode, 5.0)

    def end_teach_mode(self) -> None:
        """Free drive off (``endTeachMode()``)."""
        if not self._stopped:
            _bounded(self._ctl.endTeachMode, STOP_TIMEOUT_S)

    def zero_ft(self) -> bool:
        """Tare the controller's force/torque reading (``zeroFtSensor()``) with the tool at rest and free.

        As after moveJ, the receive stream may show the tare some packages after the controller confirmed
        it: until then its readings still carry the offset just removed, and a loop taring on them would
        subtract an offset that is no longer there. So this waits (bounded) until the receive stream's force
        is within half the removed offset of zero, when that offset is large enough to tell
        (:data:`TARE_VISIBLE_N`; a smaller one is within the noise either way).
        """
        before = float(np.linalg.norm(np.asarray(self._rcv.getActualTCPForce(), dtype=float)[:3]))
        ok = bool(self._blocking("zeroFtSensor", self._ctl.zeroFtSensor, 5.0))
        if ok and before > TARE_VISIBLE_N:
            end = time.monotonic() + ARRIVAL_TIMEOUT_S
            while np.linalg.norm(np.asarray(self._rcv.getActualTCPForce())[:3]) > 0.5 * before:
                if time.monotonic() > end:
                    break
                self.check()
                time.sleep(self.period)
        return ok

    def __enter__(self) -> RTDEDriver:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _sleep_until(t: float) -> None:
    delay = t - time.monotonic()
    if delay > 0:
        time.sleep(delay)
