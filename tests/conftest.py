"""Shared fixtures: the committed demonstrations run through convert → fit → generate once per session."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest
from click.testing import CliRunner

from dmpctl.cli import cli


def pytest_configure(config: pytest.Config) -> None:
    """Ctrl-C as in a terminal, whoever started the suite: a job started in the background by a
    non-interactive shell (nohup, ``make test &``, some CI runners) inherits SIGINT *ignored*, and so would
    every dmpctl the tests start, which the Ctrl-C tests then could not interrupt. A handler (unlike an ignored
    signal) is reset to the default on exec, so the commands the tests start get Python's own again."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


ROOT = Path(__file__).resolve().parent.parent
DEMOS = sorted((ROOT / "fixtures" / "demos").glob("demo_*.csv"))


def run_cli(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    return result.exit_code, result.stdout, result.stderr


@pytest.fixture(scope="session")
def pipeline(tmp_path_factory) -> dict[str, Path]:
    """convert → fit → generate on the fixtures, through the CLI as a user runs it."""
    base = tmp_path_factory.mktemp("pipeline")
    task, model, holes = base / "task", base / "model.json", base / "holes"
    steps = (
        lambda: ("convert", *DEMOS, "--out", task),
        lambda: ("fit", *sorted(task.glob("*.csv")), "--out", model),
        lambda: ("generate", model, "--out", holes),
    )
    for make_args in steps:  # each step's inputs exist only once the step before has run
        args = make_args()
        code, out, err = run_cli(*[str(a) for a in args])
        assert code == 0, f"{args[0]} failed: {err}"
    return {"base": base, "task": task, "model": model, "holes": holes}


def tiny_plan():
    """The smallest study that still pairs strategies: robot 0, teacher 1, two holes at 30 mm, two demos."""
    from dmpctl.stages.pipeline import StudySettings
    from dmpctl.stages.sweep import SweepPlan

    settings = StudySettings(demos=2, radii_mm=(30.0,), per_circle=2, scaling="none")
    return SweepPlan((0,), (1,), ("positional", "hybrid"), settings)


@pytest.fixture(scope="session")
def tiny_sweep(tmp_path_factory) -> Path:
    """:func:`tiny_plan` swept from scratch in this process (the reference every other run must equal)."""
    from dmpctl.stages.sweep import sweep

    out = tmp_path_factory.mktemp("sweep") / "reference"
    sweep(out, tiny_plan(), workers=1)
    return out


def with_learned_cells(reference: Path, out: Path) -> Path:
    """A new sweep directory holding the reference's learned cells (so a test runs episodes, not learning)."""
    import shutil

    shutil.copytree(reference / "cells", out / "cells")
    return out
