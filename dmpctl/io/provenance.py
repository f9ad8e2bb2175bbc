"""Provenance, the record of what made an output: the tool and its version, the command line, when, and the
files it was made from with their sha256. The one builder every stage writes it with (the model's typed
:class:`~dmpctl.models.base.Provenance` takes its parts from here too)."""

from __future__ import annotations

import datetime as dt
import shlex
import sys
from pathlib import Path
from typing import Any

from dmpctl import __version__
from dmpctl.io.files import sha256_file

#: The ``tool`` of every provenance record.
TOOL = f"dmpctl {__version__}"


def command_line() -> str:
    """The command as a user would type it again: ``dmpctl`` and the arguments, quoted by the shell's rules."""
    return shlex.join(["dmpctl", *sys.argv[1:]])


def utc_now() -> str:
    """The current time in UTC, ISO 8601 to the second (``created``)."""
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def make_provenance(
    manifest: str | Path | None = None, *, command: str | bool = True, created: bool = False, **more: Any
) -> dict[str, Any]:
    """A provenance record: ``tool``; the ``manifest`` it ran from and its ``manifest_sha256`` (when given);
    ``command`` (this process's :func:`command_line`, a given string, or none with False); ``created`` (when
    asked); then ``more`` fields, in that order."""
    doc: dict[str, Any] = {"tool": TOOL}
    if manifest is not None:
        doc["manifest"] = str(manifest)
        doc["manifest_sha256"] = sha256_file(manifest)
    if command is not False:
        doc["command"] = command_line() if command is True else command
    if created:
        doc["created"] = utc_now()
    doc.update(more)
    return doc
