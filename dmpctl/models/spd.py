"""``--space spd``: a profile of symmetric positive definite matrices (stiffness, damping, covariance),
given as upper-triangle columns ``<name>_<i><j>`` row by row (Abu-Dakka & Kyrki 2020, :mod:`dmpctl.dmp.spd`).

Generate: one profile from ``--start`` to ``--goal`` (upper-triangle values; defaults: the demonstrated ones);
every generated matrix is SPD by construction.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dmpctl.errors import DataError
from dmpctl.models.base import DT, FitSettings, Fitted, GenerateOptions, Model, Provenance, Trajectory, vector


def spd_columns(names: list[str], path: Path) -> tuple[str, int]:
    """Check ``<name>_<i><j>`` upper-triangle columns (row by row) and return the name and the size n."""
    prefix = names[0].rsplit("_", 1)[0] if "_" in names[0] else ""
    n = int(round((np.sqrt(8 * len(names) + 1) - 1) / 2))
    expected = [f"{prefix}_{i}{j}" for i in range(1, n + 1) for j in range(i, n + 1)]
    if n < 2 or names != expected:
        raise DataError(
            path,
            f"SPD columns must be the upper triangle <name>_<i><j> row by row, e.g. {', '.join(expected)}",
        )
    return prefix, n


def upper_to_matrices(values: np.ndarray, n: int) -> np.ndarray:
    iu = np.triu_indices(n)
    X = np.zeros((len(values), n, n))
    X[:, iu[0], iu[1]] = values
    X[:, iu[1], iu[0]] = values
    return X


@dataclass
class SPDModel(Model):
    space = "spd"

    dmp: Any  # SPDDMP
    name: str
    n: int
    columns: list[str]

    @classmethod
    def fit(cls, inputs, options, robot, step) -> Fitted:
        from dmpctl.demos.load import load_raw_series
        from dmpctl.dmp import spd as spddmp

        names, series = load_raw_series(inputs, kind="force")  # linear in time: SPD between SPD samples
        prefix, n = spd_columns(names, inputs[0])
        step()
        mats = []
        for (t, v), p in zip(series, inputs, strict=True):
            X = upper_to_matrices(v, n)
            eig = np.linalg.eigvalsh(X)
            bad = np.flatnonzero(eig[:, 0] <= 0)
            if bad.size:
                k = int(bad[0])
                raise DataError(p, f"matrix at t={t[k]:g} s is not positive definite (eigenvalue {eig[k, 0]:.3g})",
                                row=k + 2)  # fmt: skip
            mats.append((t, X))
        model = spddmp.fit_multi(mats, options.manifold_formulation())
        row = {"name": "spd", "dofs": names, "tau": float(model.tau), "rmse": "–"}
        return Fitted(cls(options.settings(), None, model, prefix, n, names), [row])

    def body(self) -> dict[str, Any]:
        return {
            "dmps": {"spd": self.dmp.to_dict()},
            "spd": {"name": self.name, "n": self.n, "columns": self.columns},
        }

    @classmethod
    def from_doc(cls, doc: dict[str, Any], path: Path) -> SPDModel:
        from dmpctl.dmp import spd as spddmp

        s = doc["spd"]
        return cls(FitSettings.from_dict(doc.get("settings", {})), Provenance.from_dict(doc["provenance"]),
                   spddmp.SPDDMP.from_dict(doc["dmps"]["spd"]), str(s["name"]), int(s["n"]),
                   [str(c) for c in s["columns"]])  # fmt: skip

    def makes_holes(self, options: GenerateOptions, path: Path) -> bool:
        super().makes_holes(options, path)
        if options.obstacles:
            raise DataError(path, "--obstacle needs a 3D position model, not an SPD profile")
        return False

    def trajectory(self, options: GenerateOptions, path: Path) -> Trajectory:
        from dmpctl.dmp import spd as spddmp

        def matrix(v, what):
            if v is None:
                return None
            X = upper_to_matrices(vector(v, len(self.columns), what, path)[None], self.n)[0]
            if np.linalg.eigvalsh(X)[0] <= 0:
                raise DataError(path, f"{what} is not a positive definite matrix")
            return X

        r = spddmp.rollout(self.dmp, X0=matrix(options.start, "--start"), Xg=matrix(options.goal, "--goal"),
                           tau=options.tau, dt=DT, start_velocity=not options.from_rest)  # fmt: skip
        iu = np.triu_indices(self.n)
        return Trajectory(r.t, r.X[:, iu[0], iu[1]], list(self.columns), {"space": "spd"})


MODEL = SPDModel
