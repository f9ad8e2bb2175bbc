"""The CLI as a user runs it (in process), the committed demonstrations, the smallest study."""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner

from dmpctl.cli import cli

ROOT = Path(__file__).resolve().parents[2]  # the repository
DEMOS = sorted((ROOT / "fixtures" / "demos").glob("demo_*.csv"))


def run_cli(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    return result.exit_code, result.stdout, result.stderr


def tiny_plan():
    """The smallest study that still pairs strategies: robot 0, teacher 1, two holes at 30 mm, two demos."""
    from dmpctl.stages.pipeline import StudySettings
    from dmpctl.stages.sweep import SweepPlan

    settings = StudySettings(demos=2, radii_mm=(30.0,), per_circle=2, scaling="none")
    return SweepPlan((0,), (1,), ("positional", "hybrid"), settings)


def with_learned_cells(reference: Path, out: Path) -> Path:
    """A new sweep directory holding the reference's learned cells (so a test runs episodes, not learning)."""
    import shutil

    shutil.copytree(reference / "cells", out / "cells")
    return out
