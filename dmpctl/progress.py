"""A rich progress bar for long work, silent when the output is machine-readable (--json) or not a terminal
(:func:`dmpctl.output.on_terminal`: then no rich is imported).

The bar appears only once the work has lasted :data:`SHOW_AFTER_S`: a bar that flashes for a fraction of a
second tells nobody anything, and drawing it (importing rich.progress, its refresh thread) was a fifth of a
sub-second ``generate``. Until then the stages' calls are recorded, so the bar starts where the work is.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Iterator
from typing import Any

from dmpctl.output import on_terminal

#: Work shorter than this shows no bar [s].
SHOW_AFTER_S = 0.5


class HiddenProgress:
    """What :func:`progress_bar` yields where rich would draw nothing: the calls the stages make, doing nothing
    (so that a command piped or run by a script imports no rich.progress and starts no refresh thread)."""

    def add_task(self, description: str, total: float | None = None, **fields: Any) -> int:
        return 0

    def advance(self, task_id: int, advance: float = 1) -> None:
        pass

    def update(self, task_id: int, **fields: Any) -> None:
        pass


class DeferredProgress:
    """The calls of rich's ``Progress`` that the stages make, recorded until :meth:`show` (a timer calls it
    after ``show_after`` seconds, so a long first step still shows its bar at 0 of N); from then on they go
    to the bar that ``make_bar`` returns, started with every task where it stands. The bar's clock starts
    when it appears."""

    def __init__(self, make_bar: Callable[[], Any], show_after: float = SHOW_AFTER_S) -> None:
        self._make_bar = make_bar
        self._lock = threading.Lock()  # the timer thread and the stages' thread
        self._tasks: list[dict[str, Any]] = []
        self._ids: list[Any] = []
        self._bar: Any = None
        self._closed = False
        self._timer = threading.Timer(show_after, self.show)
        self._timer.daemon = True
        self._timer.start()

    def add_task(self, description: str, total: float | None = None, **fields: Any) -> int:
        with self._lock:
            self._tasks.append({"description": description, "total": total, "completed": 0, **fields})
            if self._bar is not None:
                self._ids.append(self._bar.add_task(**self._tasks[-1]))
            return len(self._tasks) - 1

    def advance(self, task_id: int, advance: float = 1) -> None:
        with self._lock:
            self._tasks[task_id]["completed"] += advance
            if self._bar is not None:
                self._bar.advance(self._ids[task_id], advance)

    def update(self, task_id: int, **fields: Any) -> None:
        with self._lock:
            self._tasks[task_id].update(fields)
            if self._bar is not None:
                self._bar.update(self._ids[task_id], **fields)

    def show(self) -> None:
        """Start the bar now (once; not after :meth:`close`)."""
        with self._lock:
            if self._bar is not None or self._closed:
                return
            bar = self._make_bar()
            bar.start()
            self._ids = [bar.add_task(**task) for task in self._tasks]
            self._bar = bar

    def close(self) -> None:
        self._timer.cancel()
        with self._lock:
            self._closed = True
            if self._bar is not None:
                self._bar.stop()


def rich_bar() -> Any:
    """rich's transient Progress on stderr, with the columns of every dmpctl bar."""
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
    return Progress(*columns, console=console, transient=True)


@contextlib.contextmanager
def progress_bar(quiet: bool = False) -> Iterator[Any]:
    """A progress bar on stderr that appears after :data:`SHOW_AFTER_S`; ``quiet`` or a stderr that is not a
    terminal (where rich's transient bar shows nothing) yields a :class:`HiddenProgress` with the same calls."""
    if quiet or not on_terminal():
        yield HiddenProgress()
        return
    progress = DeferredProgress(rich_bar)
    try:
        yield progress
    finally:
        progress.close()
