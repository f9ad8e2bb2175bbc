"""``--space raw``: one DMP per CSV column, no kinematics (any signal: a position, a force, a stiffness).

Generate: one movement to ``--goal`` from ``--start`` (defaults: the demonstrated ones), around point
obstacles (``--obstacle``, 3-D ``x, y, z`` models; Hoffmann et al. 2009) or followed by further raw models
(``--then``, continuous in position and velocity: :mod:`dmpctl.dmp.sequence`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dmpctl.errors import DataError
from dmpctl.models.base import (
    DT,
    FitSettings,
    Fitted,
    GenerateOptions,
    Model,
    Provenance,
    Trajectory,
    dmp_row,
    vector,
)
from dmpctl.models.taskfit import reproduction_rmse


def rollout_with_obstacles(model, y0, g, options: GenerateOptions, path: Path):
    """The model's rollout from y0 to g, around ``options.obstacles`` if there are any, starting as the
    demonstrations started (:func:`start_velocity`)."""
    from dmpctl.dmp import rollout

    yd0 = start_velocity(model, y0, g, options)
    if not options.obstacles:
        return rollout(model, y0=y0, g=g, tau=options.tau, dt=DT, yd0=yd0)
    from dmpctl.dmp.coupling import rollout_with_obstacles as avoid

    if list(model.dof_names) != ["x", "y", "z"]:
        raise DataError(
            path, f"--obstacle needs a 3D position model with DOFs x, y, z (this one has {model.dof_names})"
        )
    obstacles = np.asarray(options.obstacles, dtype=float)
    return avoid(
        model, obstacles, options.avoid_gamma, options.avoid_beta, y0=y0, g=g, tau=options.tau, dt=DT, yd0=yd0
    )


def start_velocity(model, y0, g, options: GenerateOptions):
    """The velocity a single movement starts with: the demonstrations' (the model's ``yd0``, zero where they
    started at rest), scaled to the new start, goal and duration, so a demonstration that was already moving
    when the recording began is reproduced from its first sample; zero with ``--from-rest``."""
    return None if options.from_rest else model.start_velocity(y0, g, options.tau)


@dataclass
class RawModel(Model):
    space = "raw"

    dmp: Any  # DMPModel, one DOF per column

    @classmethod
    def fit(cls, inputs, options, robot, step) -> Fitted:
        from dmpctl.demos.load import load_raw_series
        from dmpctl.dmp.multi import fit_multi

        names, series = load_raw_series(inputs)
        step()
        model = fit_multi(series, options.formulation(), align=options.align, dof_names=names)
        rmse = reproduction_rmse(model, series)
        return Fitted(cls(options.settings(), None, model), [dmp_row("raw", names, model.tau, f"{rmse:.4g}")])

    def body(self) -> dict[str, Any]:
        return {"dmps": {"raw": self.dmp.to_dict()}}

    @classmethod
    def from_doc(cls, doc: dict[str, Any], path: Path) -> RawModel:
        from dmpctl.dmp import DMPModel

        return cls(FitSettings.from_dict(doc.get("settings", {})), Provenance.from_dict(doc["provenance"]),
                   DMPModel.from_dict(doc["dmps"]["raw"]))  # fmt: skip

    def makes_holes(self, options: GenerateOptions, path: Path) -> bool:
        return False

    def trajectory(self, options: GenerateOptions, path: Path) -> Trajectory:
        m = self.dmp
        y0 = m.y0 if options.start is None else vector(options.start, m.n_dof, "--start", path)
        if options.then:
            return self._sequence(y0, options, path)
        g = m.g if options.goal is None else vector(options.goal, m.n_dof, "--goal", path)
        r = rollout_with_obstacles(m, y0, g, options, path)
        return Trajectory(r.t, r.y, list(m.dof_names), {"space": "raw"})

    def _sequence(self, y0: np.ndarray, options: GenerateOptions, path: Path) -> Trajectory:
        """Raw DMPs one after the other with continuous position and velocity; every DMP but the last runs to
        its own goal, ``--goal`` is the goal of the last one."""
        from dmpctl.dmp.sequence import sequence_rollout
        from dmpctl.models.file import load_model

        models = [self.dmp]
        for p in options.then:
            other = load_model(p)
            if not isinstance(other, RawModel):
                raise DataError(p, f"--then needs raw models, this one is a {other.space} model")
            if other.dmp.dof_names != self.dmp.dof_names:
                raise DataError(p, f"DOFs {other.dmp.dof_names} differ from {self.dmp.dof_names} of {path}")
            models.append(other.dmp)
        last = models[-1]
        g_last = None if options.goal is None else vector(options.goal, last.n_dof, "--goal", path)
        yd0 = start_velocity(models[0], y0, models[0].g, options)  # the first DMP runs to its own goal
        r = sequence_rollout(models, [None] * (len(models) - 1) + [g_last], y0=y0, dt=DT, yd0=yd0)
        values = np.column_stack([r.y, r.segment.astype(float)])
        meta = {"space": "raw", "segments": len(models), "switch_times_s": [float(t) for t in r.switch_times]}
        return Trajectory(r.t, values, [*self.dmp.dof_names, "segment"], meta)


MODEL = RawModel
