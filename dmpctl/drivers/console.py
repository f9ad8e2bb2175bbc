"""What ur_rtde prints, kept off the user's console: its C++ lines go to a log file, dmpctl's own stay.

ur_rtde reports a vanished controller on the process's own file descriptors, from C++ (``std::cerr`` and
``std::cout``: "RTDEControlInterface: Could not receive data from robot...", "Reconnecting...", "boost
system Exception: (asio.misc:2) End of file", six lines or more), before dmpctl's one line naming the
cause. :class:`LibraryConsole` takes file descriptors 1 and 2 over while a robot is connected: each is
pointed at a pipe whose reader thread writes the library's lines, stamped, to ``log_path`` (and, with
``echo``, to the real stderr, prefixed ``ur_rtde:``: ``dmpctl --debug``). Python's own ``sys.stdout`` and
``sys.stderr`` (the commands' output, the progress bar, the error line) are pointed at copies of the
original descriptors, so they reach the terminal as before; a stream that does not write to that
descriptor (click's test runner) is left alone, and so is faulthandler, pointed at the copy of stderr.

A ur_rtde call abandoned after its timeout may still print after the run (its thread waits in C++ until
the process ends, :func:`dmpctl.drivers.rtde.calls_in_flight`): then the descriptors stay pointed at the
log when the capture ends, and Python's streams at the copies, for the short rest of the process.
"""

from __future__ import annotations

import contextlib
import faulthandler
import io
import os
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

#: The log file a run's library lines go to, in its output directory.
LOG_NAME = "ur_rtde.log"
#: What ur_rtde (boost.asio) says when a connection ends, the first of which :meth:`LibraryConsole.cause` reports.
CAUSES = ("End of file", "Connection reset by peer", "Connection refused", "Broken pipe", "No route to host",
          "Network is unreachable", "Connection timed out")  # fmt: skip
_ACTIVE: list[LibraryConsole] = []


class LibraryConsole:
    """Capture file descriptors 1 and 2 (module docstring); ``lines``: what the library printed, in order."""

    def __init__(
        self, log_path: Path | None, echo: bool = False, in_flight: Callable[[], bool] = lambda: False
    ):
        self.log_path = Path(log_path) if log_path is not None else None
        self.echo = bool(echo)
        self.in_flight = in_flight
        self.lines: list[str] = []
        self._lock = threading.Lock()
        self._log: Any = None
        self._saved: dict[int, int] = {}
        self._streams: dict[str, TextIO] = {}
        self._readers: list[threading.Thread] = []
        self._stderr: TextIO | None = None
        self._closed = False

    # --- the library's lines ---------------------------------------------------------------------------
    def _write(self, line: str, shown: str) -> None:
        with self._lock:
            self.lines.append(line)
            if self._log is None and self.log_path is not None and not self._closed:  # made by the first line
                self.log_path.parent.mkdir(parents=True, exist_ok=True)
                self._log = open(self.log_path, "a", encoding="utf-8")  # noqa: SIM115 - closed in __exit__
                self._log.write(f"--- {time.strftime('%Y-%m-%d %H:%M:%S')} {' '.join(sys.argv)}\n")
            if self._log is not None:
                self._log.write(f"{time.strftime('%H:%M:%S')} {line}\n")
                self._log.flush()
            if self.echo and self._stderr is not None:
                with contextlib.suppress(OSError, ValueError):
                    self._stderr.write(f"{shown}\n")
                    self._stderr.flush()

    def note(self, line: str) -> None:
        """A line of dmpctl's that belongs beside the library's (a consequence of what they report)."""
        self._write(f"[dmpctl] {line}", line)

    def _library(self, line: str) -> None:
        self._write(line, f"ur_rtde: {line}")

    def _read(self, fd: int) -> None:
        with open(fd, "rb", buffering=0, closefd=True) as pipe:
            buf = b""
            while chunk := pipe.read(4096):
                buf += chunk
                *whole, buf = buf.split(b"\n")
                for raw in whole:
                    if raw.strip():
                        self._library(raw.decode("utf-8", "replace").rstrip())
            if buf.strip():
                self._library(buf.decode("utf-8", "replace").rstrip())

    def cause(self) -> str:
        """The library's own reason for a lost connection, the first it printed (:data:`CAUSES`: ``End of
        file``, ``Connection reset by peer``...), or ``""``. Its threads write at once, so their lines may be
        interleaved mid-word; the phrases are looked for in what the library printed, joined."""
        text = " ".join(line for line in self.lines if not line.startswith("[dmpctl]"))
        found = [(text.find(c), c) for c in CAUSES if c in text]
        return min(found)[1] if found else ""

    def where(self) -> str:
        """Where the library's lines are, for the user's one line: ``"; ur_rtde's messages in PATH"``, or ``""``."""
        if not self.lines or self.log_path is None:
            return ""
        return f"; ur_rtde's messages in {self.log_path}"

    # --- the descriptors -------------------------------------------------------------------------------
    def __enter__(self) -> LibraryConsole:
        for name in ("stdout", "stderr"):
            with contextlib.suppress(Exception):
                getattr(sys, name).flush()
        for fd, name in ((1, "stdout"), (2, "stderr")):
            saved = os.dup(fd)
            self._saved[fd] = saved
            stream = getattr(sys, name)
            if _writes_to(stream, fd):
                copy = io.TextIOWrapper(
                    open(saved, "wb", buffering=0, closefd=False),  # noqa: SIM115 - the wrapper owns it
                    encoding=stream.encoding, errors=stream.errors, line_buffering=True, write_through=True,
                )  # fmt: skip
                self._streams[name] = stream
                setattr(sys, name, copy)
            r, w = os.pipe()
            os.dup2(w, fd)
            os.close(w)
            th = threading.Thread(target=self._read, args=(r,), daemon=True, name=f"dmpctl-capture-fd{fd}")
            th.start()
            self._readers.append(th)
        self._stderr = open(self._saved[2], "w", encoding="utf-8", closefd=False)  # noqa: SIM115
        if faulthandler.is_enabled():
            faulthandler.enable(self._stderr)
        _ACTIVE.append(self)
        return self

    def __exit__(self, *exc: object) -> None:
        _ACTIVE.remove(self)
        late = self.in_flight()
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
        if late:
            # a C++ call still running may print: keep it in the log, and Python's streams on the copies
            if self.log_path is not None:
                self.log_path.parent.mkdir(parents=True, exist_ok=True)
            target = os.open(self.log_path or os.devnull, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            for fd in (1, 2):
                os.dup2(target, fd)
            os.close(target)
        else:
            for fd, saved in self._saved.items():
                os.dup2(saved, fd)
        for th in self._readers:  # the pipes' last write ends are gone: the readers see their end
            th.join(1.0)
        if not late:
            for name, stream in self._streams.items():
                getattr(sys, name).flush()
                setattr(sys, name, stream)
            if faulthandler.is_enabled():
                with contextlib.suppress(Exception):
                    faulthandler.enable(sys.__stderr__)
            self._stderr.close()
            for saved in self._saved.values():
                os.close(saved)
        with self._lock:
            self._closed = True
            if self._log is not None:
                self._log.close()
                self._log = None


def _writes_to(stream: Any, fd: int) -> bool:
    try:
        return stream.fileno() == fd
    except (AttributeError, OSError, ValueError, io.UnsupportedOperation):
        return False


def note(line: str, otherwise: Callable[[str], None]) -> None:
    """``line`` into the active capture's log (a consequence the user's one line already covers), else
    ``otherwise(line)``."""
    if _ACTIVE:
        _ACTIVE[-1].note(line)
    else:
        otherwise(line)
