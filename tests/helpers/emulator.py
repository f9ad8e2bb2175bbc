"""Start ``python -m dmpctl.testing.ur_emulator`` for a test, on a loopback address of its own.

ur_rtde's ports are fixed, so every emulator gets its own 127.x.y.z (drawn at random from 127.64.0.0/10, so
that two test runs on one machine do not meet; an address that is taken is skipped). The emulator is a child
process: it ends with the test (terminate, then kill), and by itself if the test process dies.
"""

from __future__ import annotations

import queue
import random
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

START_TIMEOUT_S = 30.0


class Emulator:
    """A running emulator process; ``lines`` collects its stdout (events), ``wait_for`` blocks on one."""

    def __init__(self, proc: subprocess.Popen, host: str) -> None:
        self.proc, self.host = proc, host
        self.lines: list[str] = []
        self._queue: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))
            self._queue.put(line.rstrip("\n"))
        self._queue.put("")  # EOF

    def wait_for(self, text: str, timeout: float = 20.0) -> str:
        """The first new stdout line containing ``text``; AssertionError on timeout or exit."""
        end = time.monotonic() + timeout
        while (left := end - time.monotonic()) > 0:
            try:
                line = self._queue.get(timeout=left)
            except queue.Empty:
                break
            if line == "" and self.proc.poll() is not None:
                raise AssertionError(f"emulator exited waiting for {text!r}: {self.lines}")
            if text in line:
                return line
        raise AssertionError(f"no {text!r} from the emulator within {timeout} s: {self.lines}")

    def kill(self) -> None:
        self.proc.kill()
        self.proc.wait(timeout=10)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.kill()


def random_loopback() -> str:
    return f"127.{random.randint(64, 127)}.{random.randint(0, 255)}.{random.randint(2, 254)}"


@contextmanager
def emulator(*args: str, host: str | None = None) -> Iterator[Emulator]:
    """A started emulator (``ready`` seen) with extra command-line ``args``."""
    for _attempt in range(5):
        addr = host or random_loopback()
        proc = subprocess.Popen(
            [sys.executable, "-m", "dmpctl.testing.ur_emulator", "--host", addr, "--idle-timeout", "20", *args],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1,
        )  # fmt: skip
        emu = Emulator(proc, addr)
        try:
            emu.wait_for("ready", START_TIMEOUT_S)
        except AssertionError:
            emu.stop()
            if host is None and any("cannot listen" in line for line in emu.lines):
                continue  # address taken by another run: draw another
            raise
        try:
            yield emu
        finally:
            emu.stop()
        return
    raise AssertionError("no free loopback address for the emulator")


def opt(name: str, values: Sequence[float]) -> str:
    """``--name=v1,v2,…`` (one token: argparse would take a leading minus for an option)."""
    return f"--{name}=" + ",".join(f"{v:.12g}" for v in values)


#: How long a test waits for the client's view of the controller to show something [s]: generous (a loaded
#: 2-core machine delays the client's receive thread by tens of cycles), bounded.
WAIT_S = 20.0


def consistent(rcv, *getters, timeout: float = WAIT_S) -> tuple:
    """(controller timestamp, *values) read from one RTDE package of ``rcv``.

    ur_rtde updates its state one whole package at a time, but two getter calls may straddle an update: a
    read counts only if the timestamp is the same before and after it.
    """
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        ts = rcv.getTimestamp()
        values = [g() for g in getters]
        if rcv.getTimestamp() == ts:
            return (ts, *values)
    raise AssertionError(f"no consistent RTDE sample within {timeout} s")


def until(probe, what: str, timeout: float = WAIT_S, period: float = 0.002):
    """Poll ``probe()`` until it returns something other than None (returned); AssertionError after
    ``timeout`` naming ``what``. For conditions the client sees only once its stream has caught up."""
    end = time.monotonic() + timeout
    while True:
        out = probe()
        if out is not None:
            return out
        if time.monotonic() > end:
            raise AssertionError(f"{what}: not seen within {timeout} s")
        time.sleep(period)
