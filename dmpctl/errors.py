"""Error types every stage raises for bad input; the CLI turns them into one line and exit code 1."""

from __future__ import annotations

from pathlib import Path


class DmpctlError(Exception):
    """Base class: a problem the user can fix (bad data, unreachable goal, unsafe command)."""


class DataError(DmpctlError):
    """Bad input data, located as FILE[:ROW[:COLUMN]].

    ``row`` is the 1-based line number in the file (the header is line 1), so an editor jumps to it.
    """

    def __init__(
        self, path: str | Path | None, message: str, row: int | None = None, column: str | None = None
    ) -> None:
        self.path = str(path) if path is not None else None
        self.message = message
        self.row = row
        self.column = column
        super().__init__(str(self))

    def __str__(self) -> str:
        where = [p for p in (self.path, self.row, self.column) if p is not None]
        prefix = ":".join(str(p) for p in where)
        return f"{prefix}: {self.message}" if prefix else self.message


class Interrupted(DmpctlError):
    """Ctrl-C (or SIGTERM) stopped the command after keeping what had finished; the message says what."""


class UnreachableError(DmpctlError):
    """A pose the robot cannot reach (IK has no solution within the joint limits)."""


class SafetyError(DmpctlError):
    """A robot command refused by the safety checks (limits, start pose, force)."""
