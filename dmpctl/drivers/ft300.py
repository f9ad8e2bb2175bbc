"""The Robotiq FT300 force/torque sensor read directly over its USB/RS-485 link, as the thesis did.

The protocol (Robotiq FT 150/300 instruction manual, "Modbus RTU" and "Data stream"): 19200 bit/s, 8 data
bits, no parity, 1 stop bit, slave id 9. Writing 0x0200 to holding register 410 (Modbus function 16) starts
the data stream: from then on the sensor sends, at 100 Hz, 16-byte frames

    0x20 0x4E  Fx Fy Fz Mx My Mz  CRC

each value a little-endian int16 (forces in 1/100 N, moments in 1/1000 N·m), the CRC the Modbus CRC-16 of
the 14 bytes before it, low byte first. A series of 0xFF bytes (about 0.5 s) stops the stream.

Reading. :meth:`FT300.latest` is called once per control tick: it takes every byte that has arrived (a
non-blocking read), decodes the complete frames and returns the newest one, so the caller always sees the
sensor's latest sample without a reader thread; :meth:`FT300.age` is how long ago that frame was read
(the host's monotonic clock, or the ``clock`` given). Frames whose CRC fails are dropped and counted; after
garbage (a frame cut by a reconnect, line noise) the decoder resynchronises on the next header whose frame
checks. A USB adapter unplugged makes the read fail at once: :class:`~dmpctl.drivers.rtde.RobotFault`,
which stops the robot within the tick. A stream that merely stops (the RS-485 cable pulled) leaves the
last reading ageing: the executor's sensor watch stops the robot when it is older than its
``max_wrench_age_s`` (:data:`dmpctl.control.loop.DEFAULT_MAX_WRENCH_AGE_S`, five periods of a 100 Hz
sensor: one place for that limit, whatever the sensor); :data:`STALE_S` is this driver's own backstop
for a reading that nobody checks (a second).

The register write is six bytes and a CRC; it is written here rather than with a Modbus library because
the sensor's answer is followed immediately by the stream on the same line, which a request/response
library would take for a malformed reply.
"""

from __future__ import annotations

import contextlib
import struct
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from dmpctl.drivers.rtde import RobotFault
from dmpctl.errors import DmpctlError

BAUDRATE = 19200
SLAVE_ID = 9
STREAM_REGISTER = 410
STREAM_START = 0x0200
HEADER = b"\x20\x4e"
FRAME_SIZE = 16
#: int16 counts → N (forces) and N·m (moments).
SCALE = np.array([1 / 100, 1 / 100, 1 / 100, 1 / 1000, 1 / 1000, 1 / 1000])
#: No valid frame for this long and :meth:`FT300.latest` raises [s]: a backstop (the executor acts on the
#: reading's age long before; module docstring).
STALE_S = 1.0
#: The sensor's stream period [s] (100 Hz).
PERIOD_S = 0.01
#: How long one frame takes on the line [s]: 16 bytes of 10 bits at 19200 bit/s. A frame was measured at
#: least this long before its last byte arrives (the USB adapter adds its own latency, not modelled).
TRANSMIT_S = FRAME_SIZE * 10 / BAUDRATE
_VALUES = struct.Struct("<6h")


def crc16_modbus(data: bytes) -> int:
    """Modbus CRC-16 (polynomial 0xA001 reflected, initial value 0xFFFF)."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return crc


def start_stream_request(slave: int = SLAVE_ID) -> bytes:
    """Function 16 (write multiple registers): 0x0200 into register 410."""
    body = struct.pack(">BBHHBH", slave, 16, STREAM_REGISTER, 1, 2, STREAM_START)
    return body + struct.pack("<H", crc16_modbus(body))


def encode_frame(wrench: np.ndarray) -> bytes:
    """One stream frame for ``wrench`` (N, N·m), as the sensor sends it (values rounded to its resolution)."""
    counts = np.clip(np.round(np.asarray(wrench, dtype=float) / SCALE), -32768, 32767).astype(int)
    body = HEADER + _VALUES.pack(*(int(c) for c in counts))
    return body + struct.pack("<H", crc16_modbus(body))


class FrameDecoder:
    """Bytes in, wrenches out: header search, CRC check, resynchronisation after garbage."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.frames = 0
        self.rejected = 0  # frames with a valid header and a bad CRC
        self.skipped_bytes = 0

    def feed(self, data: bytes) -> list[np.ndarray]:
        self._buf += data
        out = []
        while True:
            i = self._buf.find(HEADER)
            if i < 0:
                keep = 1 if self._buf.endswith(HEADER[:1]) else 0
                self.skipped_bytes += len(self._buf) - keep
                del self._buf[: len(self._buf) - keep]
                return out
            if i:
                self.skipped_bytes += i
                del self._buf[:i]
            if len(self._buf) < FRAME_SIZE:
                return out
            frame = bytes(self._buf[:FRAME_SIZE])
            (crc,) = struct.unpack_from("<H", frame, 14)
            if crc == crc16_modbus(frame[:14]):
                out.append(np.array(_VALUES.unpack_from(frame, 2), dtype=float) * SCALE)
                self.frames += 1
                del self._buf[:FRAME_SIZE]
            else:  # a header inside garbage, or a corrupted frame: look for the next header
                self.rejected += 1
                self.skipped_bytes += 1
                del self._buf[:1]


class FT300:
    """An FT300 streaming over a serial device (``/dev/ttyUSB0``); :meth:`latest` gives its newest reading.

    ``serial_factory`` opens the port (default ``serial.Serial``; pyserial is part of ``dmpctl[ur]``).
    The reading is in the sensor frame (see :mod:`dmpctl.robot.sensor` for its mount on tool0).
    """

    def __init__(
        self,
        device: str,
        *,
        stale_s: float = STALE_S,
        start_timeout_s: float = 1.0,
        serial_factory: Callable[..., Any] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if serial_factory is None:
            try:
                import serial
            except ImportError:
                raise DmpctlError("pyserial is not installed: pip install 'dmpctl[ur]'") from None
            serial_factory = serial.Serial
        self.device = device
        self.stale_s = float(stale_s)
        self.clock = clock
        self.decoder = FrameDecoder()
        try:
            self.port = serial_factory(
                device, baudrate=BAUDRATE, bytesize=8, parity="N", stopbits=1, timeout=0
            )
        except (OSError, ValueError) as exc:
            raise DmpctlError(f"{device}: cannot open the FT300's serial port: {exc}") from None
        self._last: np.ndarray | None = None
        self._last_t = 0.0
        self._kept: list[tuple[float, np.ndarray]] | None = None  # every frame, for take() (record)
        self.port.reset_input_buffer()
        self.port.write(start_stream_request())
        end = time.monotonic() + start_timeout_s
        while self._last is None:  # the reply, then frames: wait for the first valid one
            self._poll()
            if self._last is None:
                if time.monotonic() > end:
                    self.close()
                    raise DmpctlError(
                        f"{device}: no FT300 data stream within {start_timeout_s:g} s of asking"
                    )
                time.sleep(0.002)

    def _poll(self) -> None:
        try:
            data = self.port.read(4096)
        except Exception as exc:  # pyserial's SerialException on a vanished device
            raise RobotFault(
                f"the FT300 on {self.device} stopped answering: {str(exc).splitlines()[0]}"
            ) from None
        frames = self.decoder.feed(data) if data else []
        if frames:
            self._last, self._last_t = frames[-1], self.clock()
            if self._kept is not None:  # frames read together were sent one period apart, the last one first
                n = len(frames)
                for j, w in enumerate(frames):
                    self._kept.append((self._last_t - TRANSMIT_S - (n - 1 - j) * PERIOD_S, w))

    def latest(self) -> np.ndarray:
        """The newest reading (fx fy fz [N], mx my mz [N·m]); RobotFault if the sensor went away."""
        self._poll()
        age = self.age()
        if age > self.stale_s:
            raise RobotFault(
                f"the FT300 on {self.device} sent no valid frame for {age * 1000:.0f} ms (unplugged?)"
            )
        return self._last.copy()

    def take(self) -> tuple[np.ndarray, np.ndarray]:
        """Every valid frame read since the last call (the first call starts keeping them): when each was
        measured on the host's clock (``clock``) [s], (N,), and its reading (N, 6), sensor frame.

        A read that brings several frames (a host that read the port late) stamps them one stream period
        apart before the last one's arrival, less its time on the line (:data:`TRANSMIT_S`). RobotFault if
        the sensor went away, as :meth:`latest`.
        """
        if self._kept is None:
            self._kept = []
        self._poll()
        kept, self._kept = self._kept, []
        stamps = np.array([t for t, _ in kept], dtype=float)
        return stamps, (np.array([w for _, w in kept], dtype=float) if kept else np.zeros((0, 6)))

    def age(self) -> float:
        """How long ago the newest valid frame was read [s] (as of the last :meth:`latest`)."""
        return self.clock() - self._last_t

    def close(self) -> None:
        """Stop the stream (0xFF bytes, as the manual says) and close the port."""
        with contextlib.suppress(Exception):  # a vanished device cannot be told to stop
            self.port.write(b"\xff" * 50)
        with contextlib.suppress(Exception):
            self.port.close()
