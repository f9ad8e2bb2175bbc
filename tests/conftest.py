"""Shared fixtures: the committed demonstrations run through convert → fit → generate once per session."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest
from helpers.cli import DEMOS, run_cli, tiny_plan


def pytest_configure(config: pytest.Config) -> None:
    """Ctrl-C as in a terminal, whoever started the suite: a job started in the background by a
    non-interactive shell (nohup, ``make test &``, some CI runners) inherits SIGINT *ignored*, and so would
    every dmpctl the tests start, which the Ctrl-C tests then could not interrupt. A handler (unlike an ignored
    signal) is reset to the default on exec, so the commands the tests start get Python's own again."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def pipeline(tmp_path_factory) -> dict[str, Path]:
    """convert → fit --space joint (the thesis's chain) → generate on the fixtures, through the CLI as a user
    runs it."""
    base = tmp_path_factory.mktemp("pipeline")
    task, model, holes = base / "task", base / "model.json", base / "holes"
    steps = (
        lambda: ("convert", *DEMOS, "--out", task),
        lambda: ("fit", *sorted(task.glob("*.csv")), "--out", model, "--space", "joint"),
        lambda: ("generate", model, "--out", holes),
    )
    for make_args in steps:  # each step's inputs exist only once the step before has run
        args = make_args()
        code, out, err = run_cli(*[str(a) for a in args])
        assert code == 0, f"{args[0]} failed: {err}"
    return {"base": base, "task": task, "model": model, "holes": holes}


@pytest.fixture(scope="session")
def tiny_sweep(tmp_path_factory) -> Path:
    """:func:`tiny_plan` swept from scratch in this process (the reference every other run must equal)."""
    from dmpctl.stages.sweep import sweep

    out = tmp_path_factory.mktemp("sweep") / "reference"
    sweep(out, tiny_plan(), workers=1)
    return out
