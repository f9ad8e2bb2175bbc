"""Stage *fit*: learn DMPs from all demonstrations and write ``model.json`` and its figures.

The fit itself belongs to the model space (``--space``, :mod:`dmpctl.models`): ``joint`` (default, the
thesis's chain: task-space fit → IK of the equivalent trajectory → joint-space fit), ``task`` (stop after the
task-space phase), ``raw`` (any CSV columns) or ``spd`` (a profile of SPD matrices). The base-frame force
profile is learned with the kinematic spaces when the demonstrations have one; without a force sensor the
model has none, and the summary says so.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from dmpctl.models.base import FitOptions, Provenance, model_class
from dmpctl.models.file import write_model

__all__ = ["FitOptions", "fit"]


def fit(inputs: list[Path], out_path: Path, options: FitOptions, robot=None, progress=None) -> dict[str, Any]:
    """Fit the model of ``options.space`` and write it (atomically) with its figures; return the summary."""
    inputs = [Path(p) for p in inputs]
    task = progress.add_task("fit", total=4) if progress is not None else None

    def step() -> None:
        if task is not None:
            progress.advance(task)

    cls = model_class(options.space)
    peg = _peg(inputs, options.peg) if cls.needs_robot else "round"
    fitted = cls.fit(inputs, options, robot, step)
    model = dataclasses.replace(fitted.model, provenance=Provenance.of(inputs, options.command), peg=peg)
    write_model(out_path, model)
    step()
    figures = _figures(Path(out_path), fitted.figures) if options.plots and fitted.figures is not None else []
    return {
        "models": fitted.rows,
        "figures": [str(f) for f in figures],
        "notes": fitted.notes,
        "force_model": any(r["name"] == "force" for r in fitted.rows) if cls.needs_robot else None,
        **model.settings.to_dict(),
        "out": str(out_path),
        "space": options.space,
        "demos": len(inputs),
        **({"peg": peg} if cls.needs_robot else {}),
    }


def _figures(out_path: Path, plot) -> list[Path]:
    """The fit's figures beside the model (matplotlib is imported only when they are drawn)."""
    from dmpctl.report.fit_figures import fit_figures

    return fit_figures(out_path, plot.demos, plot.tf, plot.q_eq, plot.forces, plot.joint_names)


def _peg(inputs: list[Path], asked: str | None) -> str:
    """The peg of the demonstrations: their ``peg.json`` (convert), which ``--peg`` must not contradict."""
    from dmpctl.errors import DataError
    from dmpctl.io.pegfile import demo_peg
    from dmpctl.pegs import DEFAULT_PEG

    found = demo_peg(inputs)
    if found is None:
        return asked or DEFAULT_PEG
    recorded, cell = found
    if asked is not None and asked != recorded:
        raise DataError(cell, f"the demonstrations were recorded with the {recorded} peg, not --peg {asked}")
    return recorded
