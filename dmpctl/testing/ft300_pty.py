"""A pseudo-terminal that behaves like a Robotiq FT300 on its USB link, for testing :mod:`dmpctl.drivers.ft300`.

:class:`FakeFT300` opens a pty pair and plays the sensor on the master side: it waits for the Modbus
request that starts the data stream (slave 9, function 16, 0x0200 into register 410, CRC checked), answers
it, then sends a 16-byte frame every 10 ms of ``wrench(t)``. Faults on demand: ``corrupt(n)`` sends the next
n frames with a wrong CRC, ``garbage(data)`` writes raw bytes into the stream, ``pause()`` stops sending
(a cable pulled, the port still there; it returns once no further frame will be sent), ``unplug()``
closes the master (the device vanishes: reads on the slave fail). ``sent`` counts the frames sent. The
slave's path (``/dev/pts/N``) is what the driver opens.
"""

from __future__ import annotations

import contextlib
import os
import struct
import threading
import time
import tty
from collections.abc import Callable

import numpy as np

from dmpctl.drivers.ft300 import SLAVE_ID, STREAM_REGISTER, STREAM_START, crc16_modbus, encode_frame


class FakeFT300:
    """The sensor side of a pty; ``path`` is the device to open. Use as a context manager."""

    def __init__(self, wrench: Callable[[float], np.ndarray] | None = None, period: float = 0.01) -> None:
        self.wrench = wrench or (lambda t: np.array([1.0, -2.0, 3.0, 0.1, -0.2, 0.3]))
        self.period = period
        self.master, slave = os.openpty()
        tty.setraw(slave)
        self.path = os.ttyname(slave)
        os.close(slave)  # the driver opens it by name
        self.requests: list[bytes] = []
        self.sent = 0
        self._corrupt = 0
        self._garbage = b""
        self._paused = False
        self._quiet = threading.Event()  # set by the sender once it has seen the pause
        self._stop = threading.Event()
        self._io = threading.Lock()  # the master is closed (unplug) only between two iterations of the sender
        self._closed = False
        self._thread = threading.Thread(target=self._run, daemon=True, name="fake-ft300")
        self._thread.start()

    def _run(self) -> None:
        buf = b""
        streaming = False
        t0 = time.monotonic()
        next_t = t0
        while not self._stop.is_set():
            with self._io:
                if self._closed:
                    return
                buf, streaming, next_t = self._iteration(buf, streaming, t0, next_t)
            time.sleep(0.0005)

    def _iteration(self, buf: bytes, streaming: bool, t0: float, next_t: float) -> tuple[bytes, bool, float]:
        """Read what the driver wrote, answer the start request, send a frame when one is due."""
        if self._paused:
            self._quiet.set()
        with contextlib.suppress(OSError):
            import select

            if select.select([self.master], [], [], 0)[0]:
                buf += os.read(self.master, 1024)
        if not streaming and len(buf) >= 11:
            i = buf.find(bytes([SLAVE_ID, 16]))
            req = buf[i : i + 11] if i >= 0 else b""
            if len(req) == 11 and struct.unpack("<H", req[9:])[0] == crc16_modbus(req[:9]):
                slave, fc, reg, n, nbytes, value = struct.unpack(">BBHHBH", req[:9])
                if (reg, n, nbytes, value) == (STREAM_REGISTER, 1, 2, STREAM_START):
                    self.requests.append(req)
                    reply = req[:6]
                    self._write(reply + struct.pack("<H", crc16_modbus(reply)))
                    streaming = True
            buf = b""
        now = time.monotonic()
        if streaming and now >= next_t:
            next_t += self.period
            if self._garbage:
                self._write(self._garbage)
                self._garbage = b""
            if not self._paused:
                frame = bytearray(encode_frame(self.wrench(now - t0)))
                if self._corrupt:
                    frame[-1] ^= 0x5A
                    self._corrupt -= 1
                self._write(bytes(frame))
                self.sent += 1
        return buf, streaming, next_t

    def _write(self, data: bytes) -> None:
        with contextlib.suppress(OSError):
            os.write(self.master, data)

    def corrupt(self, n: int = 1) -> None:
        self._corrupt += n

    def garbage(self, data: bytes) -> None:
        self._garbage += data

    def pause(self) -> None:
        """Stop sending; returns once the sender has seen it (no frame is sent after this returns)."""
        self._paused = True
        self._quiet.wait(5.0)

    def unplug(self) -> None:
        """The device vanishes at once: the next read of the slave fails (the sender stops with it)."""
        with self._io:
            if not self._closed:
                self._closed = True
                with contextlib.suppress(OSError):
                    os.close(self.master)
        self._stop.set()
        self._thread.join(5.0)

    def close(self) -> None:
        if not self._stop.is_set():
            self.unplug()

    def __enter__(self) -> FakeFT300:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
