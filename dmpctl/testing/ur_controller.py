"""The controller behind the UR emulator: a kinematic UR5, its safety state, and ur_rtde's control script.

Modelled per controller cycle (8 ms CB3, 2 ms e-series): ur_rtde's register protocol (not URScript), servoj,
movej, stops and teach mode, a contact model for the wrench, the protective stop. What is modelled and why:
docs/design/real-robot.md, "The controller behind the emulator".
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from dmpctl.robot.model import RobotModel

# runtime_state (UR RTDE guide)
RUNTIME_STOPPED = 1
RUNTIME_PLAYING = 2
# robot_mode / safety_mode
ROBOT_MODE_RUNNING = 7
SAFETY_MODE_NORMAL = 1
SAFETY_MODE_PROTECTIVE_STOP = 3
# safety_status_bits
SAFETY_BIT_NORMAL = 1 << 0
SAFETY_BIT_PROTECTIVE_STOP = 1 << 2
# robot_status_bits: power on, program running
ROBOT_BIT_POWER_ON = 1 << 0
ROBOT_BIT_PROGRAM_RUNNING = 1 << 1

SCRIPT_READY = 1
SCRIPT_DONE = 2
#: Commands that the script processes every cycle and answers with "ready" (ur_rtde's real-time set).
REALTIME_COMMANDS = frozenset({6, 9, 10, 11, 24, 25, 26, 27, 38, 58})
#: Command numbers of ur_rtde's control script that this controller models.
CMD_MOVEJ, CMD_ZERO_FT, CMD_SERVOJ, CMD_SPEED_STOP, CMD_SERVO_STOP = 1, 8, 11, 15, 16
CMD_TEACH, CMD_END_TEACH, CMD_STEPTIME, CMD_PROTECTIVE_STOP, CMD_STOPJ = 18, 19, 26, 31, 34
CMD_IS_STEADY, CMD_STOP_SCRIPT = 47, 255
#: What each command's handler in the script must contain for this controller to model it.
HANDLER_MARKERS = {
    CMD_MOVEJ: "movej(", CMD_ZERO_FT: "zero_ftsensor()", CMD_SERVOJ: "servo_target", CMD_SPEED_STOP: "speed",
    CMD_SERVO_STOP: "is_servoing = 0", CMD_TEACH: "teach_mode()", CMD_END_TEACH: "end_teach_mode()",
    CMD_STEPTIME: "get_steptime()", CMD_PROTECTIVE_STOP: "protective_stop()", CMD_STOPJ: "stopj",
    CMD_IS_STEADY: "is_steady()",
}  # fmt: skip

JOINT_SPEED_MAX = math.pi
PROTECTIVE_STOP_FORCE_N = 150.0
CONTACT_STIFFNESS = 20000.0
#: The raw wrench's offset before zero_ftsensor [N, N·m] (the CB3 estimate is never zero at rest).
WRENCH_BIAS = np.array([1.2, -0.8, -3.5, 0.05, -0.03, 0.02])


class ScriptError(Exception):
    """The uploaded program cannot run (not ur_rtde's control script, or a command not modelled)."""


class ControlScript:
    """What this controller reads from the uploaded control script: register offset and handled commands."""

    def __init__(self, text: str) -> None:
        if "rtde_cmd()" not in text or "process_cmd" not in text:
            raise ScriptError("the uploaded program is not ur_rtde's control script")
        m = re.search(r"reg_offset_int\s*=\s*(?:#[^\n]*\n)?\s*(\d+)", text)
        self.offset = int(m.group(1)) if m else 0
        self.handlers: dict[int, str] = {}
        parts = re.split(r"\n\s*(?:el)?if cmd == (\d+):", text)
        for num, body in zip(parts[1::2], parts[2::2], strict=False):
            self.handlers.setdefault(int(num), body)

    def handles(self, cmd: int) -> bool:
        body = self.handlers.get(cmd)
        marker = HANDLER_MARKERS.get(cmd)
        return body is not None and (marker is None or marker in body)


@dataclass
class Block:
    """A flat block whose top surface is at ``rim[2]``, with a hole centred at ``rim`` (base frame, m)."""

    rim: np.ndarray
    hole_radius: float = 0.006
    peg_radius: float = 0.0051
    chamfer: float = 0.001
    depth: float = 0.030
    stiffness: float = CONTACT_STIFFNESS
    entered: bool = field(default=False, init=False)

    def force(self, tip: np.ndarray) -> np.ndarray:
        """Contact force on the peg (its tip is the TCP), base frame [N].

        ``e`` is how far the peg's edge lies outside the hole's wall (r − clearance). e ≤ 0: the peg fits
        and, once below the rim, is in the hole (the wall pushes back to the axis when e > 0 again, the
        bottom pushes up). 0 < e < chamfer: on the 45° chamfer, whose surface lies (chamfer − e) below the
        rim; the force is along its normal (up and towards the axis, equal parts). Farther out: the flat top.
        """
        d = tip[:2] - self.rim[:2]
        r = float(np.hypot(*d))
        radial = d / r if r > 1e-12 else np.zeros(2)
        e = r - (self.hole_radius - self.peg_radius)
        below = self.rim[2] - tip[2]
        f = np.zeros(3)
        if below <= 0.0:
            self.entered = False
            return f
        if e <= 0.0:
            self.entered = True
        if self.entered:
            if e > 0.0:
                f[:2] = -self.stiffness * e * radial
            if below > self.depth:
                f[2] = self.stiffness * (below - self.depth)
            return f
        if e < self.chamfer:
            pen = below - (self.chamfer - e)  # below the chamfer's surface at this radius
            if pen > 0.0:
                f[2] = 0.5 * self.stiffness * pen
                f[:2] = -0.5 * self.stiffness * pen * radial
            return f
        f[2] = self.stiffness * below
        return f


class Controller:
    """One UR controller: state, registers, the running program, advanced by :meth:`tick`."""

    def __init__(
        self,
        model: RobotModel,
        q0: np.ndarray,
        *,
        eseries: bool = False,
        block: Block | None = None,
        force_noise_n: float = 0.1,
        seed: int = 0,
        hand_amplitude: float = 0.2,
        hand_period: float = 4.0,
        protective_stop_force_n: float = PROTECTIVE_STOP_FORCE_N,
    ) -> None:
        self.model = model
        self.eseries = eseries
        self.dt = 0.002 if eseries else 0.008
        self.version = (5, 11, 6, 108949) if eseries else (3, 15, 7, 106331)
        self.q = np.asarray(q0, dtype=float).copy()
        self.qd = np.zeros(6)
        self.time = 0.0
        self.block = block
        self.rng = np.random.default_rng(seed)
        self.force_noise_n = float(force_noise_n)
        self.hand_amplitude, self.hand_period = float(hand_amplitude), float(hand_period)
        self.protective_stop_force_n = float(protective_stop_force_n)
        self.in_int = [0] * 48
        self.in_double = [0.0] * 48
        self.out_int = [0] * 48
        self.out_double = [0.0] * 48
        self.script: ControlScript | None = None
        self.running = False
        self.protective_stop = False
        self.messages: list[str] = []
        self.tare = np.zeros(6)  # what zero_ftsensor subtracts
        self._wrench_mean = WRENCH_BIAS.copy()  # contact + bias, noise-free
        self.wrench = WRENCH_BIAS.copy()  # the raw reading of this cycle
        self.servo_started_at: float | None = None
        self._executing = False
        self._mode = "idle"  # idle | servo | move | teach | stopping
        self._servo = (self.q.copy(), 0.1)  # target, lookahead
        self._decel = 10.0
        self._move: tuple[np.ndarray, np.ndarray, float, float, float, float] | None = None
        self._teach: tuple[float, np.ndarray] | None = None
        self._pending_done = False

    # --- the program -----------------------------------------------------------------------------------
    def load(self, text: str) -> None:
        """A program arrived on the script port: replace the running one (as the controller does)."""
        self.script = ControlScript(text)
        self.running = not self.protective_stop
        self._executing = False
        self._mode = "idle"
        self.out_int[self.script.offset] = SCRIPT_READY
        self.say("program started: ur_rtde control script")

    def stop_program(self, why: str) -> None:
        if self.running:
            self.say(f"program stopped: {why}")
        self.running = False
        self._executing = False
        if self._mode in ("servo", "move"):
            self._mode = "stopping"
        if self._mode == "teach":
            self._mode = "idle"

    def raise_protective_stop(self, why: str) -> None:
        if not self.protective_stop:
            self.say(f"protective stop: {why}")
        self.protective_stop = True
        self.qd = np.zeros(6)
        self._mode = "idle"
        self.stop_program("protective stop")

    def say(self, text: str) -> None:
        self.messages.append(f"{self.time:.3f} {text}")

    def _in_d(self, i: int) -> float:
        return float(self.in_double[self.script.offset + i])

    def _script_step(self) -> None:
        """One iteration of the script's main loop (it runs once per cycle, ``sync()``)."""
        if not self.running or self.script is None:
            return
        off = self.script.offset
        if self._pending_done:  # a blocking command (movej) is still executing
            if self._mode != "move":
                self._pending_done = False
                self.out_int[off] = SCRIPT_DONE
            return
        cmd = self.in_int[off]
        if cmd in REALTIME_COMMANDS:
            self._process(cmd)
            if self.running:
                self.out_int[off] = SCRIPT_READY
        elif cmd == 0:
            self._executing = False
            self.out_int[off] = SCRIPT_READY
        elif not self._executing:
            self._executing = True
            self._process(cmd)
            if self.running and not self._pending_done:
                self.out_int[off] = SCRIPT_DONE

    def _process(self, cmd: int) -> None:
        if cmd == CMD_STOP_SCRIPT:
            self.stop_program("stopScript (command 255)")
            return
        if not self.script.handles(cmd):
            if cmd in self.script.handlers and cmd in HANDLER_MARKERS:
                return  # the version filter removed its body: the real script does nothing either
            self.stop_program(f"command {cmd} is not modelled by this emulator")
            return
        if cmd == CMD_SERVOJ:
            target = np.array([self._in_d(i) for i in range(6)])
            self._servo = (target, min(max(self._in_d(9), 0.03), 0.2))
            if self._mode != "servo":
                self._mode = "servo"
                if self.servo_started_at is None:
                    self.servo_started_at = self.time
                self.say("servoj streaming")
        elif cmd in (CMD_SERVO_STOP, CMD_SPEED_STOP, CMD_STOPJ):
            self._decel = max(self._in_d(0), 0.1)
            if self._mode in ("servo", "move"):
                self._mode = "stopping"
        elif cmd == CMD_MOVEJ:
            self._start_move(np.array([self._in_d(i) for i in range(6)]), self._in_d(6), self._in_d(7))
        elif cmd == CMD_TEACH:
            self._mode = "teach"
            self._teach = (self.time, self.q.copy())
        elif cmd == CMD_END_TEACH:
            if self._mode == "teach":
                self._mode = "idle"
                self.qd = np.zeros(6)
        elif cmd == CMD_ZERO_FT:
            self.tare = self._wrench_mean.copy()
        elif cmd == CMD_STEPTIME:
            self.out_double[self.script.offset] = self.dt
        elif cmd == CMD_IS_STEADY:
            self.out_int[self.script.offset + 1] = int(bool(np.all(np.abs(self.qd) < 1e-6)))
        elif cmd == CMD_PROTECTIVE_STOP:
            self.raise_protective_stop("requested by the client (triggerProtectiveStop)")

    # --- motion ----------------------------------------------------------------------------------------
    def _start_move(self, q: np.ndarray, speed: float, acc: float) -> None:
        dist = float(np.max(np.abs(q - self.q)))
        if dist < 1e-12 or speed <= 0 or acc <= 0:
            return
        t_acc = speed / acc
        if acc * t_acc**2 >= dist:  # triangle: never reaches the speed
            t_acc = math.sqrt(dist / acc)
            total, v_peak = 2 * t_acc, acc * t_acc
        else:
            total, v_peak = 2 * t_acc + (dist - acc * t_acc**2) / speed, speed
        self._move = (self.q.copy(), q, self.time, total, acc, v_peak)
        self._mode = "move"
        self._pending_done = True

    def _move_step(self) -> None:
        q0, q1, t0, total, acc, v_peak = self._move
        t = self.time - t0
        dist = float(np.max(np.abs(q1 - q0)))
        t_acc = v_peak / acc
        if t >= total:
            s = dist
        elif t < t_acc:
            s = 0.5 * acc * t * t
        elif t > total - t_acc:
            s = dist - 0.5 * acc * (total - t) ** 2
        else:
            s = 0.5 * acc * t_acc * t_acc + v_peak * (t - t_acc)
        self.q = q0 + (q1 - q0) * (s / dist)
        if t >= total:
            self.q = q1.copy()
            self._mode = "idle"

    def _motion_step(self) -> None:
        dt = self.dt
        q_old = self.q.copy()
        if self.protective_stop:
            self.qd = np.zeros(6)
            return
        if self._mode == "servo":
            target, lookahead = self._servo
            alpha = 1.0 - math.exp(-dt / (0.5 * lookahead))
            step = np.clip(alpha * (target - self.q), -JOINT_SPEED_MAX * dt, JOINT_SPEED_MAX * dt)
            self.q = self.q + step
        elif self._mode == "move":
            self._move_step()
        elif self._mode == "teach":
            t0, q0 = self._teach
            phase = 2 * math.pi * (self.time + dt - t0) / self.hand_period
            self.q = q0.copy()
            self.q[0] += 0.5 * self.hand_amplitude * (1.0 - math.cos(phase))
        elif self._mode == "stopping":
            speed = np.abs(self.qd)
            slower = np.maximum(speed - self._decel * dt, 0.0)
            self.qd = np.sign(self.qd) * slower
            self.q = self.q + self.qd * dt
            if not slower.any():
                self._mode = "idle"
            return
        self.qd = (self.q - q_old) / dt

    def tcp(self) -> tuple[np.ndarray, np.ndarray]:
        """TCP position [m] and rotation of the current joints (the model's tool point)."""
        return self.model.fk(self.q)

    def _wrench_step(self) -> None:
        contact = np.zeros(6)
        if self.block is not None:
            contact[:3] = self.block.force(self.tcp()[0])
        self._wrench_mean = contact + WRENCH_BIAS
        sigma = self.force_noise_n * np.array([1.0, 1.0, 1.0, 0.05, 0.05, 0.05])  # N, N·m
        self.wrench = self._wrench_mean + self.rng.normal(0.0, 1.0, 6) * sigma
        if np.linalg.norm(contact[:3]) > self.protective_stop_force_n:
            self.raise_protective_stop(f"tool force {np.linalg.norm(contact[:3]):.0f} N")

    def tick(self) -> None:
        """One controller cycle: the program, then the arm, then the sensors."""
        self._script_step()
        self._motion_step()
        self.time += self.dt
        self._wrench_step()

    # --- what RTDE reports -------------------------------------------------------------------------------
    def output(self, name: str) -> object:
        if name.startswith("output_int_register_"):
            return int(self.out_int[int(name.rsplit("_", 1)[1])])
        if name.startswith("output_double_register_"):
            return float(self.out_double[int(name.rsplit("_", 1)[1])])
        if name == "timestamp":
            return self.time
        if name in ("actual_q", "target_q"):
            return list(self.q)
        if name in ("actual_qd", "target_qd"):
            return list(self.qd)
        if name in ("actual_TCP_pose", "target_TCP_pose"):
            p, R = self.tcp()
            return [*p, *_rotation_vector(R)]
        if name == "actual_TCP_force":
            return list(self.wrench - self.tare)
        if name == "runtime_state":
            return RUNTIME_PLAYING if self.running else RUNTIME_STOPPED
        if name == "robot_mode":
            return ROBOT_MODE_RUNNING
        if name in ("safety_mode", "safety_status"):
            return SAFETY_MODE_PROTECTIVE_STOP if self.protective_stop else SAFETY_MODE_NORMAL
        if name == "safety_status_bits":
            return SAFETY_BIT_PROTECTIVE_STOP if self.protective_stop else SAFETY_BIT_NORMAL
        if name == "robot_status_bits":
            return ROBOT_BIT_POWER_ON | (ROBOT_BIT_PROGRAM_RUNNING if self.running else 0)
        if name in ("speed_scaling", "target_speed_fraction"):
            return 1.0
        raise KeyError(name)


def _rotation_vector(R: np.ndarray) -> np.ndarray:
    """Axis-angle vector of a rotation matrix (UR's pose convention)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_rotvec()
