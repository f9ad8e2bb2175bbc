"""A rich progress bar for long work, silent when the output is machine-readable (--json) or not a terminal
(:func:`dmpctl.output.on_terminal`: then no rich is imported)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

from dmpctl.output import on_terminal


class HiddenProgress:
    """What :func:`progress_bar` yields where rich would draw nothing: the calls the stages make, doing nothing
    (so that a command piped or run by a script imports no rich.progress and starts no refresh thread)."""

    def add_task(self, description: str, total: float | None = None, **fields: Any) -> int:
        return 0

    def advance(self, task_id: int, advance: float = 1) -> None:
        pass

    def update(self, task_id: int, **fields: Any) -> None:
        pass


@contextlib.contextmanager
def progress_bar(quiet: bool = False) -> Iterator[Any]:
    """A Progress on stderr; ``quiet`` or a stderr that is not a terminal (where rich's transient bar shows
    nothing) yields a :class:`HiddenProgress` with the same calls."""
    if quiet or not on_terminal():
        yield HiddenProgress()
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    columns = (
        TextColumn("{task.description}", style="bold", markup=False),  # no markup: no emoji table
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("eta", markup=False),
        TimeRemainingColumn(),  # from the rate since the start (a resumed sweep starts at what was done)
    )
    console = Console(stderr=True, emoji=False)  # no :emoji: codes: rich would load its emoji table
    with Progress(*columns, console=console, transient=True) as progress:
        yield progress
