"""An emulator of a UR controller's network side, for running the real ur_rtde against it on loopback.

``python -m dmpctl.testing.ur_emulator --host 127.0.0.5`` listens on the ports ur_rtde 1.6.5 uses (they are
fixed: neither interface takes a port argument) and prints one line containing ``ready`` when it does:

* **29999** the dashboard server (line protocol: ``PolyscopeVersion``, ``is in remote control``,
  ``robotmode``, ``safetystatus``, ``programState``, ``stop``, ``play``, ``unlock protective stop``, …);
* **30004** RTDE (:mod:`dmpctl.drivers.rtde_wire`): protocol version, controller version, output and input
  recipes, start/pause, output packages at each recipe's rate (the controller's 125 / 500 Hz at most),
  input packages written into the registers;
* **30001–30003** the script ports: a program sent there replaces the running one; ur_rtde uploads its
  control script to 30003, which :class:`dmpctl.testing.ur_controller.Controller` runs as a register machine.

The controller behind it is :mod:`dmpctl.testing.ur_controller` (a kinematic UR5 with dmpctl's own
:class:`~dmpctl.robot.model.RobotModel` for the TCP, a contact model for the wrench). Its clock runs in real
time, one cycle per 8 ms (CB3, the default) or 2 ms (``--eseries``).

Faults for the tests, counted from the first servoJ: ``--stall-after S`` (the controller's network side
freezes: no more packages, no input read; the sockets stay open), ``--protective-stop-after S`` (the
controller raises a protective stop), ``--receive-lag S`` (the packages of every RTDE client that reads
no output registers — ur_rtde's receive interface — arrive S s late: a busy host that serves that
interface's thread late, so it sees what the control interface already saw). ``--local-control``: the dashboard reports that the robot is not in
remote control (asked by ur_rtde on PolyScope ≥ 5.6, so use it with ``--eseries``).

Bounded: it binds loopback addresses only, exits after ``--idle-timeout`` seconds without a client, when
its parent process dies, and after ``--max-lifetime`` seconds in any case. Events go to stdout, one line each.
"""

from __future__ import annotations

import argparse
import contextlib
import ipaddress
import os
import socket
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from dmpctl.drivers import rtde_wire as wire
from dmpctl.testing.ur_controller import Block, Controller, ScriptError

DASHBOARD_PORT = 29999
RTDE_PORT = 30004
SCRIPT_PORTS = (30001, 30002, 30003)
#: A UR5 pose with the tool pointing down, clear of singularities.
HOME_Q = (0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0)


@dataclass
class _RtdeClient:
    sock: socket.socket
    outputs: list[str] = field(default_factory=list)
    output_types: list[str] = field(default_factory=list)
    every: int = 1  # send an output package every this many controller cycles
    inputs: dict[int, tuple[list[str], list[str]]] = field(default_factory=dict)
    started: bool = False
    closed: bool = False
    delayed: deque[tuple[float, bytes]] = field(default_factory=deque)  # (send time, package) under a lag
    send_lock: threading.Lock = field(default_factory=threading.Lock)

    def send(self, data: bytes) -> None:
        with self.send_lock:
            self.sock.sendall(data)

    def send_package(self, data: bytes) -> None:
        """An output package: only while started, never between a start/pause and its reply."""
        with self.send_lock:
            if self.started:
                self.sock.sendall(data)

    def reply_start_pause(self, reply: bytes, started: bool) -> None:
        """The reply to start (packages follow it) or pause (none follow it), in stream order."""
        with self.send_lock:
            if not started:
                self.started = False
            self.sock.sendall(reply)
            self.started = started


class Emulator:
    """The servers and the clock around one :class:`Controller`."""

    def __init__(
        self,
        host: str,
        controller: Controller,
        *,
        remote_control: bool = True,
        stall_after: float | None = None,
        protective_stop_after: float | None = None,
        receive_lag: float = 0.0,
        say: Callable[[str], None] = print,
    ) -> None:
        if not ipaddress.ip_address(host).is_loopback:
            raise ValueError(f"the emulator binds loopback addresses only, not {host}")
        self.host = host
        self.ctl = controller
        self.remote_control = remote_control
        self.stall_after = stall_after
        self.receive_lag = float(receive_lag)
        self.protective_stop_after = protective_stop_after
        self.say = say
        self.lock = threading.RLock()
        self.stalled = False
        self.stop_event = threading.Event()
        self.clients: list[_RtdeClient] = []
        self.connections = 0
        self.last_activity = time.monotonic()
        self._servers: list[socket.socket] = []
        self._said = 0
        self.dump_script: str | None = None

    # --- lifecycle -------------------------------------------------------------------------------------
    def listen(self) -> None:
        """Bind every port (raises OSError if one is taken)."""
        for port, handler in [
            (DASHBOARD_PORT, self._dashboard),
            (RTDE_PORT, self._rtde),
            *[(p, self._script) for p in SCRIPT_PORTS],
        ]:
            srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            srv.bind((self.host, port))
            srv.listen(8)
            srv.settimeout(0.2)
            self._servers.append(srv)
            threading.Thread(target=self._accept, args=(srv, handler), daemon=True).start()
        threading.Thread(target=self._clock, daemon=True).start()

    def close(self) -> None:
        self.stop_event.set()
        for srv in self._servers:
            with contextlib.suppress(OSError):
                srv.close()
        for c in list(self.clients):
            with contextlib.suppress(OSError):
                c.sock.close()

    def _accept(self, srv: socket.socket, handler: Callable[[socket.socket], None]) -> None:
        while not self.stop_event.is_set():
            try:
                conn, _ = srv.accept()
            except (TimeoutError, OSError):
                continue
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            threading.Thread(target=self._serve, args=(conn, handler), daemon=True).start()

    def _serve(self, conn: socket.socket, handler: Callable[[socket.socket], None]) -> None:
        with self.lock:
            self.connections += 1
            self.last_activity = time.monotonic()
        try:
            handler(conn)
        except (wire.ConnectionClosed, OSError):
            pass
        finally:
            with contextlib.suppress(OSError):
                conn.close()
            with self.lock:
                self.connections -= 1
                self.last_activity = time.monotonic()

    # --- the controller's clock ------------------------------------------------------------------------
    def _clock(self) -> None:
        dt = self.ctl.dt
        next_t = time.monotonic()
        cycle = 0
        while not self.stop_event.is_set():
            next_t += dt
            with self.lock:
                self.ctl.tick()
                self._faults()
                self._flush_messages()
                packages = [] if self.stalled else self._packages(cycle)
            now = time.monotonic()
            for client, data in packages:
                if self.receive_lag > 0 and not any(n.startswith("output_") for n in client.outputs):
                    client.delayed.append((now + self.receive_lag, data))
                else:
                    self._send(client, data)
            for client in list(self.clients):
                while client.delayed and client.delayed[0][0] <= now:
                    self._send(client, client.delayed.popleft()[1])
            cycle += 1
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.5:  # far behind (machine suspended): do not race to catch up
                next_t = time.monotonic()

    @staticmethod
    def _send(client: _RtdeClient, data: bytes) -> None:
        try:
            client.send_package(data)
        except OSError:
            client.closed = True

    def _faults(self) -> None:
        started = self.ctl.servo_started_at
        if started is None:
            return
        t = self.ctl.time - started
        if self.stall_after is not None and not self.stalled and t >= self.stall_after:
            self.stalled = True
            self.say("event stall: the RTDE stream stops")
        if self.protective_stop_after is not None and t >= self.protective_stop_after:
            self.protective_stop_after = None
            self.ctl.raise_protective_stop("fault injection")

    def _flush_messages(self) -> None:
        for text in self.ctl.messages[self._said :]:
            self.say(f"event {text}")
        self._said = len(self.ctl.messages)

    def _packages(self, cycle: int) -> list[tuple[_RtdeClient, bytes]]:
        out = []
        self.clients = [c for c in self.clients if not c.closed]
        for c in self.clients:
            if c.started and cycle % c.every == 0:
                values = [self.ctl.output(n) for n in c.outputs]
                out.append((c, wire.pack_fields(1, c.output_types, values)))
        return out

    # --- RTDE ------------------------------------------------------------------------------------------
    def _rtde(self, conn: socket.socket) -> None:
        client = _RtdeClient(conn)
        with self.lock:
            self.clients.append(client)
        try:
            while not self.stop_event.is_set():
                kind, payload = wire.read_message(conn)
                while self.stalled and not self.stop_event.is_set():
                    time.sleep(0.05)  # frozen: nothing is read or answered any more
                with self.lock:
                    self.last_activity = time.monotonic()
                    reply = self._rtde_message(client, kind, payload)
                if kind == wire.START:  # packages begin after the reply (the client waits for it first)
                    client.reply_start_pause(reply, bool(client.outputs) or bool(client.inputs))
                elif kind == wire.PAUSE:  # and none may follow the pause's reply
                    client.reply_start_pause(reply, False)
                elif reply:
                    client.send(reply)
        finally:
            client.closed = True

    def _rtde_message(self, client: _RtdeClient, kind: int, payload: bytes) -> bytes:
        if kind == wire.REQUEST_PROTOCOL_VERSION:
            (version,) = wire.struct.unpack(">H", payload[:2])
            return wire.message(kind, bytes([1 if version <= wire.PROTOCOL_VERSION else 0]))
        if kind == wire.GET_URCONTROL_VERSION:
            return wire.message(kind, wire.struct.pack(">IIII", *self.ctl.version))
        if kind == wire.SETUP_OUTPUTS:
            (freq,) = wire.struct.unpack(">d", payload[:8])
            names = wire.names_of(payload[8:])
            types = [wire.OUTPUT_TYPES.get(n, "NOT_FOUND") for n in names]
            if "NOT_FOUND" not in types:
                client.outputs, client.output_types = names, types
                rate = 1.0 / self.ctl.dt
                client.every = max(1, round(rate / freq)) if freq > 0 else 1
            return wire.message(kind, bytes([1]) + ",".join(types).encode())
        if kind == wire.SETUP_INPUTS:
            names = wire.names_of(payload)
            types = [wire.INPUT_TYPES.get(n, "NOT_FOUND") for n in names]
            types = [
                "IN_USE" if t != "NOT_FOUND" and self._in_use(client, n) else t
                for n, t in zip(names, types, strict=True)
            ]
            recipe = 0
            if all(t in wire.TYPE_FORMAT for t in types):
                recipe = len(client.inputs) + 1
                client.inputs[recipe] = (names, types)
            return wire.message(kind, bytes([recipe]) + ",".join(types).encode())
        if kind == wire.START:  # started once the reply is on its way (_rtde)
            return wire.message(kind, bytes([1 if client.outputs or client.inputs else 0]))
        if kind == wire.PAUSE:
            return wire.message(kind, bytes([1]))
        if kind == wire.DATA_PACKAGE:
            recipe = payload[0]
            if recipe in client.inputs:
                names, types = client.inputs[recipe]
                for name, value in zip(names, wire.unpack_fields(types, payload), strict=True):
                    self._write_input(name, value)
            return b""
        return wire.text_message(f"unknown RTDE message type {kind}", level=1)

    def _in_use(self, client: _RtdeClient, name: str) -> bool:
        # an input register belongs to the first client that set it up, until that client leaves
        return any(
            name in names
            for c in self.clients
            if c is not client and not c.closed
            for names, _ in c.inputs.values()
        )

    def _write_input(self, name: str, value: object) -> None:
        if name.startswith("input_int_register_"):
            self.ctl.in_int[int(name.rsplit("_", 1)[1])] = int(value)
        elif name.startswith("input_double_register_"):
            self.ctl.in_double[int(name.rsplit("_", 1)[1])] = float(value)

    # --- script ports ----------------------------------------------------------------------------------
    def _script(self, conn: socket.socket) -> None:
        buf = ""
        conn.settimeout(0.2)
        while not self.stop_event.is_set():
            try:
                chunk = conn.recv(65536)
            except TimeoutError:
                continue
            if not chunk:
                return
            buf += chunk.decode("utf-8", "replace")
            # a program is complete at its top-level "end" (ur_rtde keeps the connection open)
            while buf.lstrip().startswith("def ") and "\nend" in buf:
                i = buf.index("\nend") + len("\nend")
                program, buf = buf[:i], buf[i:].lstrip("\n")
                with self.lock:
                    self.last_activity = time.monotonic()
                    if self.dump_script:
                        with open(self.dump_script, "w") as f:
                            f.write(program)
                    try:
                        self.ctl.load(program)
                    except ScriptError as exc:
                        self.ctl.stop_program(str(exc))

    # --- dashboard -------------------------------------------------------------------------------------
    def _dashboard(self, conn: socket.socket) -> None:
        conn.sendall(b"Connected: Universal Robots Dashboard Server\n")
        f = conn.makefile("rb")
        for raw in f:
            line = raw.decode("utf-8", "replace").strip()
            with self.lock:
                self.last_activity = time.monotonic()
                reply = self._dashboard_reply(line)
            if reply is None:  # quit
                conn.sendall(b"Disconnected\n")
                return
            conn.sendall((reply + "\n").encode())

    def _dashboard_reply(self, cmd: str) -> str | None:
        ctl = self.ctl
        major, minor, bugfix, build = ctl.version
        low = cmd.lower()
        if low == "polyscopeversion":
            return f"URSoftware {major}.{minor}.{bugfix}.{build} (emulated)"
        if low == "get serial number":
            return "20195599999"
        if low == "get robot model":
            return "UR5"
        if low == "is in remote control":
            return "true" if self.remote_control else "false"
        if low == "robotmode":
            return "Robotmode: RUNNING"
        if low == "safetymode":
            return "Safetymode: PROTECTIVE_STOP" if ctl.protective_stop else "Safetymode: NORMAL"
        if low == "safetystatus":
            return "Safetystatus: PROTECTIVE_STOP" if ctl.protective_stop else "Safetystatus: NORMAL"
        if low == "programstate":
            return "PLAYING rtde_control" if ctl.running else "STOPPED <unnamed>"
        if low == "running":
            return f"Program running: {'true' if ctl.running else 'false'}"
        if low == "stop":
            ctl.stop_program("dashboard stop")
            return "Stopped"
        if low == "play":
            return "Failed to execute: play"  # no .urp program is loaded; scripts arrive on the script ports
        if low == "unlock protective stop":
            ctl.protective_stop = False
            return "Protective stop releasing"
        if low == "close safety popup":
            return "closing safety popup"
        if low == "quit":
            return None
        return f"could not understand: '{cmd}'"


def _floats(text: str, n: int, name: str) -> np.ndarray:
    vals = [float(v) for v in text.split(",")]
    if len(vals) != n:
        raise SystemExit(f"--{name} needs {n} comma-separated numbers")
    return np.array(vals)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m dmpctl.testing.ur_emulator", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--host", default="127.0.0.1", help="loopback address to bind (127.0.0.x)")
    ap.add_argument(
        "--eseries", action="store_true", help="a 500 Hz e-series controller (default: CB3, 125 Hz)"
    )
    ap.add_argument("--q0", default=",".join(str(v) for v in HOME_Q), help="initial joints [rad]")
    ap.add_argument(
        "--hole", default=None, help="x,y,z of a hole's rim centre [m, base frame]: adds the block"
    )
    ap.add_argument("--force-noise", type=float, default=0.1, help="wrench noise [N] per sample")
    ap.add_argument(
        "--hand-amplitude",
        type=float,
        default=0.2,
        help="free drive: how far the hand swings the pan joint [rad]",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--local-control", action="store_true", help="the robot is not in remote control")
    ap.add_argument("--stall-after", type=float, default=None, help="freeze the RTDE stream S s after servoJ")
    ap.add_argument(
        "--protective-stop-after", type=float, default=None, help="protective stop S s after servoJ"
    )
    ap.add_argument(
        "--receive-lag", type=float, default=0.0, help="send the receive interface's packages S s late"
    )
    ap.add_argument("--dump-script", default=None, help="write the uploaded program to this file")
    ap.add_argument("--idle-timeout", type=float, default=30.0, help="exit after S s without a client")
    ap.add_argument("--max-lifetime", type=float, default=600.0, help="exit after S s in any case")
    args = ap.parse_args(argv)

    from dmpctl.robot.model import RobotModel

    block = Block(_floats(args.hole, 3, "hole")) if args.hole else None
    ctl = Controller(
        RobotModel.load(), _floats(args.q0, 6, "q0"), eseries=args.eseries, block=block,
        force_noise_n=args.force_noise, seed=args.seed, hand_amplitude=args.hand_amplitude,
    )  # fmt: skip

    def say(text: str) -> None:
        sys.stdout.write(text + "\n")
        sys.stdout.flush()

    emu = Emulator(
        args.host, ctl, remote_control=not args.local_control, stall_after=args.stall_after,
        protective_stop_after=args.protective_stop_after, receive_lag=args.receive_lag, say=say,
    )  # fmt: skip
    emu.dump_script = args.dump_script
    try:
        emu.listen()
    except OSError as exc:
        say(f"error: cannot listen on {args.host}: {exc}")
        return 3
    parent = os.getppid()
    say(f"ur_emulator ready on {args.host} ({'e-series 500' if args.eseries else 'CB3 125'} Hz; ports "
        f"{DASHBOARD_PORT} dashboard, {RTDE_PORT} RTDE, {'/'.join(map(str, SCRIPT_PORTS))} script)")  # fmt: skip
    born = time.monotonic()
    try:
        while True:
            time.sleep(0.1)
            now = time.monotonic()
            with emu.lock:
                idle = emu.connections == 0 and now - emu.last_activity > args.idle_timeout
            if idle:
                say(f"exit: no client for {args.idle_timeout:g} s")
                break
            if os.getppid() != parent:
                say("exit: parent process gone")
                break
            if now - born > args.max_lifetime:
                say(f"exit: lifetime of {args.max_lifetime:g} s reached")
                break
    except KeyboardInterrupt:
        pass
    finally:
        emu.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
