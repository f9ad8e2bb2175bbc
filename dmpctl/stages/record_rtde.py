"""Record kinesthetic demonstrations from a real UR over RTDE into ROS 2 bags, as the thesis did.

The robot is put in teach mode (free drive) for the whole session. Each demonstration starts when the
operator presses Enter and ends at the next Enter (or Ctrl-C, or after ``max_duration_s``). Written to a
ROS 2 mcap bag per demonstration:

* ``/joint_states`` — ``sensor_msgs/msg/JointState``, **every** controller package (125 Hz CB3, 500 Hz
  e-series), in the UR ROS driver's **alphabetical** joint order (``elbow_joint`` first), so the bag reads like
  one recorded from the driver. Every package, whatever the host's load: they come from an RTDE stream of
  the recorder's own (:mod:`dmpctl.drivers.rtde_stream`), read off TCP in order, not from ur_rtde's latest
  state;
* the wrench, ``geometry_msgs/msg/WrenchStamped``, from the source ``wrench`` names
  (:func:`dmpctl.drivers.wrench.parse_wrench_option`):

  - ``ft300:DEVICE`` (the thesis's set-up): the Robotiq FT300 read over its own USB/RS-485 link at 100 Hz,
    on ``/robotiq_ft_wrench`` in its own frame (``frame_id robotiq_ft_frame_id``; convert rotates it into the
    base frame with the joints). It is tared at the start of each demonstration: the mean of
    :data:`TARE_S` of frames, with the arm held still (a warning says when it was not). A sensor that
    stops sending for longer than the executor's sensor watch allows
    (:data:`dmpctl.control.loop.DEFAULT_MAX_WRENCH_AGE_S`) or vanishes (USB unplugged) ends the
    demonstration and the session with one line naming it; what was recorded is kept;
  - ``rtde``: ``actual_TCP_force`` of each package on ``/force_torque_sensor_broadcaster/wrench``, ``frame_id
    base``. On a CB3 it is the controller's estimate from joint currents — which also sees the operator's
    hands — not a force/torque sensor (a warning says so).

One clock. Joint states are stamped with the controller's clock (each package's ``timestamp``) shifted to
wall-clock time at the demonstration's first package. FT300 frames are stamped on the host's monotonic
clock when read (:meth:`dmpctl.drivers.ft300.FT300.take`) and carried onto the controller's clock with the
offset of the least-delayed package of the demonstration (``min(read time - timestamp)``: the packages are
read late by a busy host, never early).

Everything is kept in memory (a 10 min demonstration at 500 Hz is ~50 MB of package bytes) and the bag is
written when the demonstration ends, so no disk write can hold up the reading; it is finalised whatever ends
the demonstration, Ctrl-C or a lost controller included; teach mode is always ended and the control script
stopped. Enter is read by a background thread, calling ``input_fn`` — by default :func:`prompt_stderr`
(``input`` with the prompt on stderr, so ``--json`` output stays clean); tests inject their own. With stdin
closed (EOF) every prompt counts as Enter.
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from dmpctl.drivers.console import LOG_NAME, LibraryConsole
from dmpctl.drivers.rtde import RobotFault, RTDEDriver, calls_in_flight, one_line
from dmpctl.errors import DmpctlError
from dmpctl.io.robotiq import FT_FRAME_ID, FT_WRENCH_TOPIC
from dmpctl.scenario import UR_JOINTS

#: The UR ROS drivers publish joint states in alphabetical order; bags keep it (readers map by name).
ALPHABETICAL_JOINTS: tuple[str, ...] = tuple(sorted(UR_JOINTS))

JOINT_TOPIC = "/joint_states"
WRENCH_TOPIC = "/force_torque_sensor_broadcaster/wrench"
WRENCH_FRAME = "base"
#: The FT300's topic and frame, as the Robotiq ROS node publishes them (convert knows the frame).
FT300_TOPIC, FT300_FRAME = FT_WRENCH_TOPIC, FT_FRAME_ID
#: How long the FT300 is averaged for its tare at the start of a demonstration [s]: 20 frames, whose mean
#: is within 0.03 N of the offset at the sensor's 0.1 N noise.
TARE_S = 0.2
#: Joint speed [rad/s] above which the arm did not stand still during the tare (a hand still pushing on it).
STILL_RAD_S = 0.02
#: The FT300's stream period [ns] (100 Hz).
FT300_PERIOD_NS = 10_000_000
#: How often the recording loop collects what the streams brought [s] (they keep every sample meanwhile).
COLLECT_S = 0.01

START_PROMPT = "Demonstration {i}/{n}: guide the robot to the start, then press Enter to record. "
STOP_PROMPT = "Recording demonstration {i}/{n}: press Enter (or Ctrl-C) to end it. "
#: Longest demonstration before recording stops by itself [s].
DEFAULT_MAX_DURATION_S = 600.0

Progress = Any  # a rich.progress.Progress, or anything with add_task/update


class _EnterWatcher:
    """Reads lines with ``input_fn`` in a daemon thread; the caller polls or waits for the next Enter.

    A read still pending from an earlier request (a demonstration that ended by time-out) is reused for the
    next request instead of starting a second reader on the same stdin.
    """

    def __init__(self, input_fn: Callable[[str], Any], say: Callable[[str], None]) -> None:
        self._input_fn = input_fn
        self._say = say
        self._event = threading.Event()
        self._thread: threading.Thread | None = None
        self._held = False

    def request(self, prompt: str) -> None:
        self._held = False
        self._event.clear()
        if self._thread is not None and self._thread.is_alive():
            self._say(prompt)
            return
        self._thread = threading.Thread(target=self._read, args=(prompt,), daemon=True, name="dmpctl-enter")
        self._thread.start()

    def _read(self, prompt: str) -> None:
        try:
            self._input_fn(prompt)
        except (EOFError, OSError):
            pass  # stdin closed: treat like Enter, so a piped/non-interactive run still ends
        finally:
            self._event.set()

    def pressed(self) -> bool:
        return self._event.is_set() and not self._held

    def hold(self) -> None:
        """Ignore Enter until the next request (a demonstration that only the clock ends)."""
        self._held = True

    def wait(self) -> None:
        # Short timeouts keep the main thread responsive to Ctrl-C.
        while not self._event.wait(0.05):
            pass


def prompt_stderr(prompt: str) -> str:
    """``input`` with the prompt on stderr, so stdout stays machine-readable (``--json``)."""
    sys.stderr.write(prompt)
    sys.stderr.flush()
    line = sys.stdin.readline()
    if not line:
        raise EOFError
    return line.rstrip("\n")


def _next_bag_path(out_dir: Path, prefix: str) -> Path:
    k = 1
    while (out_dir / f"{prefix}_{k:03d}").exists():
        k += 1
    return out_dir / f"{prefix}_{k:03d}"


def _bag_writer(path: Path, ft300: bool) -> Any:
    from dmpctl.io.bagwrite import DemoBagWriter

    topic, frame = (FT300_TOPIC, FT300_FRAME) if ft300 else (WRENCH_TOPIC, WRENCH_FRAME)
    return DemoBagWriter(
        path, storage="mcap", joint_topic=JOINT_TOPIC, wrench_topic=topic, wrench_frame=frame
    )


def record_rtde(
    host: str,
    out_dir: str | Path,
    demos: int = 1,
    modules: tuple[Any, Any, Any] | None = None,
    input_fn: Callable[[str], Any] | None = None,
    progress: Progress | None = None,
    *,
    max_duration_s: float = DEFAULT_MAX_DURATION_S,
    duration_s: float | None = None,
    prefix: str = "demo",
    wrench: str = "rtde",
    log: Callable[[str], None] | None = None,
    debug: bool = False,
) -> list[Path]:
    """Record ``demos`` demonstrations in a row; return the bag directories written (``OUT/demo_NNN``).

    ``wrench``: ``rtde`` or ``ft300:DEVICE`` (module docstring). Ctrl-C ends the running demonstration (its
    bag is kept and finalised) and the session; the bags written so far are returned. Ctrl-C at a start
    prompt ends the session without a new bag. A lost controller or sensor ends the session with
    :class:`RobotFault` naming it and the bags kept. What ur_rtde prints goes to ``OUT/ur_rtde.log``
    (:mod:`dmpctl.drivers.console`), and with ``debug`` to stderr too.
    """
    from dmpctl.drivers.wrench import parse_wrench_option

    if demos < 1:
        raise DmpctlError(f"--demos must be at least 1, got {demos}")
    if max_duration_s <= 0:
        raise DmpctlError(f"max duration must be positive, got {max_duration_s:g} s")
    if duration_s is not None and duration_s <= 0:
        raise DmpctlError(f"--duration must be positive, got {duration_s:g} s")
    kind, device = parse_wrench_option(wrench)
    say = log or (lambda _msg: None)
    input_fn = input_fn or prompt_stderr
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with LibraryConsole(out_dir / LOG_NAME, echo=debug, in_flight=calls_in_flight) as library:
        try:
            return _record_session(host, out_dir, demos, modules, input_fn, progress, max_duration_s, duration_s,
                                   prefix, device if kind == "ft300" else None, say)  # fmt: skip
        except RobotFault as exc:
            lost, cause = f"lost the connection to the UR controller at {host}", library.cause()
            text = str(exc).replace(lost, f"{lost} (ur_rtde: {cause})", 1) if cause else str(exc)
            raise RobotFault(f"{text}{library.where()}") from None


def _record_session(
    host: str,
    out_dir: Path,
    demos: int,
    modules: Any,
    input_fn: Callable[[str], Any],
    progress: Progress | None,
    max_duration_s: float,
    duration_s: float | None,
    prefix: str,
    device: str | None,
    say: Callable[[str], None],
) -> list[Path]:
    paths: list[Path] = []
    session = _Session.open(host, modules, device, say)
    watcher = _EnterWatcher(input_fn, say)
    path: Path | None = None
    try:
        session.driver.teach_mode()
        for i in range(1, demos + 1):
            watcher.request(START_PROMPT.format(i=i, n=demos))
            try:
                watcher.wait()
            except KeyboardInterrupt:
                say("interrupted before the demonstration started: no bag written")
                break
            path = _next_bag_path(out_dir, prefix)
            if duration_s is None:
                watcher.request(STOP_PROMPT.format(i=i, n=demos))
                limit = max_duration_s
            else:  # scripted: the clock ends it (stdin may be closed), Ctrl-C still does
                say(f"Recording demonstration {i}/{demos} for {duration_s:g} s")
                watcher.hold()
                limit = duration_s
            counts, interrupted = session.record_one(path, watcher, limit, progress, i)
            paths.append(path)
            how = "Ctrl-C" if interrupted else ("Enter" if watcher.pressed() else "time limit")
            say(f"{path}: {counts} (ended by {how})")
            if interrupted:
                break
    except (RuntimeError, RobotFault) as exc:  # the controller or the sensor went away; the bag is finalised
        kept = [p for p in dict.fromkeys([*paths, *([path] if path else [])]) if p.exists()]
        where = f"; kept {', '.join(str(p) for p in kept)}" if kept else ""
        raise RobotFault(f"recording from the UR at {host} stopped: {one_line(exc)}{where}") from None
    finally:
        session.close()
    return paths


class _Session:
    """The connections of a recording session: the robot (ur_rtde: teach mode, health), the recorder's own
    RTDE stream (every package) and the FT300 if there is one."""

    def __init__(self, driver: RTDEDriver, stream: Any, sensor: Any, say: Callable[[str], None]) -> None:
        self.driver, self.stream, self.sensor, self.say = driver, stream, sensor, say

    @classmethod
    def open(cls, host: str, modules: Any, device: str | None, say: Callable[[str], None]) -> _Session:
        """The sensor first (a missing one fails before the robot is touched), then the robot, then the stream."""
        from dmpctl.drivers.ft300 import FT300
        from dmpctl.drivers.rtde_stream import RtdeStream
        from dmpctl.drivers.wrench import FT300Wrench

        sensor = FT300(device) if device is not None else None
        try:
            wrench = None
            if sensor is not None:  # the driver owns (and closes) it; no RTDE-force tare or CB3 warning
                from dmpctl.robot.model import RobotModel

                wrench = FT300Wrench(sensor, RobotModel.load())
            driver = RTDEDriver(host, modules=modules, warn=say, wrench=wrench)
        except BaseException:
            if sensor is not None:
                sensor.close()
            raise
        try:
            stream = RtdeStream(host, 1.0 / driver.period)
        except BaseException:
            driver.close()
            raise
        return cls(driver, stream, sensor, say)

    def close(self) -> None:
        """Cleanup must not mask the original error; stopScript (in close) also ends free drive."""
        self.stream.close()
        with contextlib.suppress(RuntimeError):
            self.driver.end_teach_mode()
        with contextlib.suppress(RuntimeError):
            self.driver.close()

    def _collect(self, packages: list[Any], frames: list[tuple[np.ndarray, np.ndarray]]) -> None:
        """What the streams brought since the last call; RobotFault if the controller or the sensor is gone."""
        from dmpctl.control.loop import DEFAULT_MAX_WRENCH_AGE_S

        self.driver.check()  # connection, a fresh stream, the control script (free drive) running
        if self.stream.error:
            raise RobotFault(self.stream.error)
        got = self.stream.take()
        if len(got):
            packages.append(got)
        if self.sensor is not None:
            frames.append(self.sensor.take())  # RobotFault if the device vanished
            age = self.sensor.age()
            if age > DEFAULT_MAX_WRENCH_AGE_S:
                raise RobotFault(
                    f"the FT300 on {self.sensor.device} sent no frame for {age * 1000:.0f} ms (a cable pulled?)"
                )

    def _tare(self) -> np.ndarray:
        """The FT300's offset: the mean of :data:`TARE_S` of frames, the arm (checked) still."""
        packages: list[Any] = []
        frames: list[tuple[np.ndarray, np.ndarray]] = []
        self.sensor.take()  # only frames from now on
        end = time.monotonic() + TARE_S
        while time.monotonic() < end or not sum(len(t) for t, _ in frames):
            time.sleep(COLLECT_S)
            self._collect(packages, frames)
        qd = np.concatenate([p.fields["actual_qd"] for p in packages]) if packages else np.zeros((1, 6))
        moving = float(np.abs(qd).max())
        if moving > STILL_RAD_S:
            self.say(f"warning: the arm moved during the FT300's tare ({moving:.2f} rad/s): hold it still")
        return np.concatenate([w for _, w in frames]).mean(axis=0)

    def record_one(
        self, path: Path, watcher: _EnterWatcher, max_duration_s: float, progress: Progress | None, index: int
    ) -> tuple[str, bool]:
        """Record until Enter, Ctrl-C, the time limit or a fault; return (what was written, ended by Ctrl-C).

        Whatever ended it, what was taken is written and finalised before the fault goes on.
        """
        task = progress.add_task(f"demo {index}", total=None) if progress is not None else None
        packages: list[Any] = []
        frames: list[tuple[np.ndarray, np.ndarray]] = []
        interrupted = False
        wall0_ns = 0
        tare = None
        try:
            if self.sensor is not None:
                tare = self._tare()
            self.stream.take()  # the demonstration starts now: drop the packages before it
            while True:
                self._collect(packages, frames)
                if packages and not wall0_ns:
                    wall0_ns = time.time_ns()
                n = sum(len(p) for p in packages)
                if task is not None:
                    progress.update(task, completed=n)
                ts = packages[-1].fields["timestamp"] if packages else None
                t0 = packages[0].fields["timestamp"][0] if packages else None
                if watcher.pressed() or (ts is not None and ts[-1] - t0 >= max_duration_s - 1e-9):
                    break
                time.sleep(COLLECT_S)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            counts = self._write(path, packages, frames, tare, wall0_ns or time.time_ns(), max_duration_s)
        return counts, interrupted

    def _write(
        self,
        path: Path,
        packages: list[Any],
        frames: list[tuple[np.ndarray, np.ndarray]],
        tare: Any,
        wall0_ns: int,
        max_duration_s: float,
    ) -> str:
        """The bag of one demonstration, both streams in stamp order, the packages of ``max_duration_s`` at
        most (the last collection may bring a few more) and the FT300's frames within their span; a sentence
        saying what it holds."""
        fields = (
            {k: np.concatenate([p.fields[k] for p in packages]) for k in packages[0].fields}
            if packages
            else {}
        )
        received = np.concatenate([p.received for p in packages]) if packages else np.zeros(0)
        ts = fields.get("timestamp", np.zeros(0))
        if len(ts):
            keep = ts - ts[0] <= max_duration_s + 1e-9
            fields = {k: v[keep] for k, v in fields.items()}
            received, ts = received[keep], ts[keep]
        t0 = float(ts[0]) if len(ts) else 0.0
        joint_ns = wall0_ns + np.round((ts - t0) * 1e9).astype(np.int64)
        if self.sensor is None:
            wrench_ns, wrenches = joint_ns, fields.get("actual_TCP_force", np.zeros((0, 6)))
        else:
            host = np.concatenate([t for t, _ in frames]) if frames else np.zeros(0)
            wrenches = np.concatenate([w for _, w in frames]) - tare if frames else np.zeros((0, 6))
            offset = float(np.min(received - ts)) if len(ts) else 0.0  # host time - controller time
            wrench_ns = wall0_ns + np.round((host - offset - t0) * 1e9).astype(np.int64)
            if len(ts):  # frames read before the first package or after the last: not this demonstration's
                inside = (wrench_ns >= joint_ns[0] - FT300_PERIOD_NS) & (
                    wrench_ns <= joint_ns[-1] + FT300_PERIOD_NS
                )
                wrench_ns, wrenches = wrench_ns[inside], wrenches[inside]
        order = np.argsort(np.concatenate([joint_ns, wrench_ns]), kind="stable")
        n = len(joint_ns)
        with _bag_writer(path, self.sensor is not None) as bag:
            for k in order:
                if k < n:  # DemoBagWriter reorders the joints alphabetically, as the UR drivers publish them
                    bag.write_joint_state(
                        int(joint_ns[k]), UR_JOINTS, fields["actual_q"][k], fields["actual_qd"][k]
                    )
                else:
                    bag.write_wrench(int(wrench_ns[k - n]), wrenches[k - n])
        rate = 1.0 / self.driver.period
        source = f"{len(wrenches)} FT300 samples" if self.sensor is not None else "RTDE force"
        return f"{n} joint samples at {rate:g} Hz, {source}"
