"""A rich progress bar for long work, silent when the output is machine-readable (--json)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)


@contextlib.contextmanager
def progress_bar(quiet: bool = False) -> Iterator[Progress]:
    """A Progress on stderr; ``quiet`` (or a non-terminal stderr) hides it but keeps the same API."""
    console = Console(stderr=True, quiet=quiet, emoji=False)
    columns = (
        TextColumn("{task.description}", style="bold", markup=False),  # no markup: no emoji table (cli.py)
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("eta", markup=False),
        TimeRemainingColumn(),  # from the rate since the start (a resumed sweep starts at what was done)
    )
    with Progress(*columns, console=console, transient=True) as progress:
        yield progress
