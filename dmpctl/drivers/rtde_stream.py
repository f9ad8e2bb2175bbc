"""Every output package of a UR controller, in order, on an RTDE connection of its own.

ur_rtde's receive interface keeps the *latest* package: a reader that polls it from Python takes each new one
once, and misses those that arrive while the host serves other threads. Its C++ recorder
(``RTDEReceiveInterface.startFileRecording``, ur_rtde 1.6.5) does no better: it samples that same latest state on a thread of its own every period, so it repeats some packages and skips
others (against the emulator, two spinning processes on a 2-core host, 2 s: 41 of 250 CB3 packages and 451 of
1001 e-series packages missing from its file; polling from Python: 14 of 250 and 420 of 999). Nothing in
ur_rtde 1.6.5 hands out every package.

The controller does send every package, over TCP, which loses nothing: what the host reads late waits in the
socket's buffer (a package of this recipe is 153 bytes, 77 kB/s at 500 Hz). So this reader subscribes to the
fields a demonstration needs at the controller's rate (RTDE protocol 2: negotiate, set up outputs, start) and a
thread keeps every package's bytes, with the host's monotonic time at which they were read; :meth:`take`
decodes them all at once (numpy, big-endian fields). A busy host delays the reading, never the packages'
own stamps: the controller's ``timestamp``. The connection's end (the controller gone) is reported by
:attr:`RtdeStream.error`; a frozen stream, whose socket stays open, is the driver's health check's.
"""

from __future__ import annotations

import contextlib
import socket
import struct
import threading
import time
from dataclasses import dataclass

import numpy as np

from dmpctl.drivers import rtde_wire as wire
from dmpctl.errors import DmpctlError

RTDE_PORT = 30004
#: The fields a demonstration records, in the recipe's order.
STREAM_VARIABLES = ("timestamp", "actual_q", "actual_qd", "actual_TCP_force")
#: How long connecting and each setup answer may take [s].
CONNECT_TIMEOUT_S = 5.0
#: numpy field per RTDE type (big-endian, as on the wire).
_NUMPY = {"DOUBLE": (">f8", ()), "VECTOR6D": (">f8", (6,)), "VECTOR3D": (">f8", (3,)), "UINT32": (">u4", ()),
          "INT32": (">i4", ()), "UINT64": (">u8", ()), "UINT8": ("u1", ()), "BOOL": ("?", ())}  # fmt: skip


class StreamError(DmpctlError):
    """The controller refused the subscription or the connection broke."""


@dataclass(frozen=True)
class Packages:
    """Packages decoded from the stream: ``received`` (N,) host monotonic time of the read that brought each
    [s]; ``fields`` the recipe's fields by name, each (N, ...) as float arrays (``timestamp`` the controller's
    clock [s])."""

    received: np.ndarray
    fields: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.received)


class RtdeStream:
    """A subscription to ``variables`` at ``frequency`` [Hz] (the controller's own rate: 125 CB3, 500 e-series)."""

    def __init__(
        self,
        host: str,
        frequency: float,
        variables: tuple[str, ...] = STREAM_VARIABLES,
        port: int = RTDE_PORT,
    ) -> None:
        self.host = host
        self.error = ""
        self._chunks: list[bytes] = []
        self._times: list[float] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        try:
            self._sock = socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S)
        except OSError as exc:
            raise StreamError(f"cannot open an RTDE stream to {host}:{port}: {exc.strerror or exc}") from None
        try:
            self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._subscribe(frequency, variables)
        except (OSError, wire.ConnectionClosed, StreamError) as exc:
            self._sock.close()
            if isinstance(exc, StreamError):
                raise
            raise StreamError(f"the RTDE stream from {host} broke while subscribing: {exc}") from None
        self._sock.settimeout(0.2)  # the reader thread looks at its stop flag this often
        self._thread = threading.Thread(target=self._read, daemon=True, name="dmpctl-rtde-stream")
        self._thread.start()

    # --- subscription ----------------------------------------------------------------------------------
    def _ask(self, kind: int, payload: bytes = b"") -> bytes:
        """Send a request and return the payload of its answer (text messages on the way are skipped)."""
        self._sock.sendall(wire.message(kind, payload))
        while True:
            got, answer = wire.read_message(self._sock)
            if got == kind:
                return answer

    def _subscribe(self, frequency: float, variables: tuple[str, ...]) -> None:
        if (
            not self._ask(wire.REQUEST_PROTOCOL_VERSION, struct.pack(">H", wire.PROTOCOL_VERSION))[:1]
            == b"\x01"
        ):
            raise StreamError(f"the controller at {self.host} does not speak RTDE protocol version 2")
        answer = self._ask(
            wire.SETUP_OUTPUTS, struct.pack(">d", float(frequency)) + ",".join(variables).encode()
        )
        types = answer[1:].decode("ascii", "replace").split(",")
        missing = [v for v, t in zip(variables, types, strict=False) if t not in _NUMPY]
        if len(types) != len(variables) or missing:
            raise StreamError(
                f"the controller at {self.host} does not send {', '.join(missing) or variables}"
            )
        self._recipe = answer[0]
        self.dtype = np.dtype(
            [("recipe", "u1"), *((name, *_NUMPY[t]) for name, t in zip(variables, types, strict=True))]
        )
        if self._ask(wire.START)[:1] != b"\x01":
            raise StreamError(f"the controller at {self.host} refused to start the RTDE stream")

    # --- the reader thread -----------------------------------------------------------------------------
    def _read(self) -> None:
        """Split the byte stream into messages; keep every data package of the recipe with its read time."""
        buf = bytearray()
        size = wire.HEADER.size
        while not self._stop.is_set():
            try:
                data = self._sock.recv(1 << 16)
            except TimeoutError:
                continue
            except OSError as exc:
                self.error = f"the RTDE stream from {self.host} broke: {exc.strerror or exc}"
                return
            if not data:
                self.error = f"the controller at {self.host} closed the RTDE stream"
                return
            now = time.monotonic()
            buf += data
            packages, times = [], []
            while len(buf) >= size:
                n, kind = wire.HEADER.unpack_from(buf)
                if n < size:
                    self.error = f"the RTDE stream from {self.host} is corrupt (a message of {n} bytes)"
                    return
                if len(buf) < n:
                    break
                if (
                    kind == wire.DATA_PACKAGE
                    and n - size == self.dtype.itemsize
                    and buf[size] == self._recipe
                ):
                    packages.append(bytes(buf[size:n]))
                    times.append(now)
                del buf[:n]
            if packages:
                with self._lock:
                    self._chunks.extend(packages)
                    self._times.extend(times)

    # --- for the recorder ------------------------------------------------------------------------------
    def take(self) -> Packages:
        """Every package read since the last call, decoded, in the order the controller sent them."""
        with self._lock:
            chunks, times = self._chunks, self._times
            self._chunks, self._times = [], []
        rows = np.frombuffer(b"".join(chunks), dtype=self.dtype)
        fields = {n: rows[n].astype(float) for n in self.dtype.names if n != "recipe"}
        return Packages(np.asarray(times, dtype=float), fields)

    def close(self) -> None:
        """Pause the stream (best effort) and close the connection."""
        self._stop.set()
        with contextlib.suppress(OSError):
            self._sock.sendall(wire.message(wire.PAUSE))
        self._thread.join(1.0)
        with contextlib.suppress(OSError):
            self._sock.close()
