"""The discrete DMP (Ijspeert, Nakanishi, Hoffmann, Pastor & Schaal 2013, Neural Computation 25(2)): its
formulation, the learned model, and the forcing term with its per-DOF scaling. Fitting, rollouts, batch
generation and online stepping are in :mod:`~dmpctl.dmp.fitting`, :mod:`~dmpctl.dmp.rollouts`,
:mod:`~dmpctl.dmp.batch` and :mod:`~dmpctl.dmp.online`.

``tau z' = alpha_z (beta_z (g - y) - z) + f(x)``, ``tau y' = z``, ``tau x' = -alpha_x x`` (eqs. 2.1-2.3); the
forcing term's scale ``s`` is an explicit, recorded choice per DOF (``g-y0``, ``none``, ``amplitude``), and a
DOF whose start equals its goal falls back to ``none`` instead of nudging the goal. The equations and the
choice: docs/design/mathematics.md, "The formulation and its per-DOF scaling".
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from dmpctl.dmp.basis import features
from dmpctl.dmp.errors import DMPError

SCALINGS = ("g-y0", "none", "amplitude")
FIT_METHODS = ("trajectory", "ridge", "lwr")


# ------------------------------------------------------------------------------------------------ formulation
@dataclass(frozen=True)
class Formulation:
    """Every choice that defines a DMP, recorded in the model so a trajectory can be regenerated.

    Defaults were chosen by measurement (settling tails below were measured with the absolute tolerance of
    1e-5 that ``settle_rel`` replaced; with it they are shorter).

    alpha_z, beta_z
        Gains of eq. 2.1; ``beta_z = alpha_z/4`` (the default) makes the unforced system critically damped.
    alpha_x
        Canonical-system gain (eq. 2.2); the phase at the end of the demonstration is
        ``x(tau) = exp(-alpha_x)``. The forcing term is gated by ``x`` and must have died when the movement is
        over, but the last basis functions sit at ``x ~ exp(-alpha_x)``, so a large ``alpha_x`` makes the end
        of a movement expensive to represent: the weights grow like ``exp(alpha_x)``. Default 4.6, i.e.
        ``x(tau) = 0.010``: the forcing term has 1 % of its authority left at ``tau``. Measured (trajectory
        fit, N = 60): reproduction and settling are equally good for alpha_x in [2, 6], worse from 8 on
        (settling tail 0.17 tau at 8, 0.8 tau at 10), and the largest weight grows 8e2 (2), 6e3 (4.6),
        2.4e4 (6), 4e5 (10). 4.6 is the smallest value for which the forcing term has died to 1 %.
    n_basis
        Number of Gaussian basis functions, spaced equally in time (``dmpctl.dmp.basis``). Default 60: on the
        measured 6-12 s demonstrations the worst-DOF error is <= 7e-5 of the range (10x below a person's
        tremor) and the settling tail <= 0.08 tau (<= 0.22 tau for demonstrations cut while still moving); 45
        leaves tails of 0.2 tau, 100 halves the error for 40 % more weights.
    scaling
        ``"g-y0"``, ``"none"`` or ``"amplitude"`` (module docstring).
    fit_method
        ``"trajectory"`` (default): least squares of the rollout itself against the demonstration, no
        numerical derivatives (:func:`dmpctl.dmp.fitting.fit_trajectory`). ``"ridge"``: the paper's route, target forcing term
        from finite differences, regularised least squares over all basis functions at once. ``"lwr"``: the
        same target, locally weighted regression, one weighted least-squares problem per basis function
        (Ijspeert 2013, eq. 2.10). Measured against each other in :func:`dmpctl.dmp.fitting.fit`.
    ridge_lambda
        Relative ridge penalty of every least-squares fit: ``lambda_eff = ridge_lambda * trace(A^T A)/N``
        for the design matrix ``A``, so one value means the same for any sampling rate, duration and unit.
        1e-8 changes the reproduction by < 1e-5 of the range against none at all and keeps the weights
        bounded; 1e-6 already costs 3x in error.
    degenerate_tol
        A ``"g-y0"`` DOF whose ``|g - y0|`` is at most this fraction of its range (or within its noise, see
        :func:`choose_scaling`) is treated as unscaled (``"none"``). At 1 % the weights of a scaled DOF stay
        within ~100x of what the same shape needs unscaled.
    settle_rel, settle_noise, settle_max_tail
        When a movement has ended at its goal (:mod:`dmpctl.dmp.settle`): a rollout continues past ``tau``
        until every DOF is within its tolerance of the goal and slower than ``sqrt(alpha_z beta_z) tol/tau``,
        for at most ``settle_max_tail * tau`` beyond the nominal end, else :class:`NotSettledError`. The
        tolerance is the DOF's own (:func:`settle_tolerance`, recorded per DOF in ``DMPModel.settle_tol``):
        ``settle_rel`` of its demonstrated range or ``settle_noise`` times its measurement noise, whichever is
        larger, so millimetres, newtons and radians end alike. 1e-4 of the range keeps a joint of the thesis's
        chain within 3e-5 rad of its goal; 3 sigma is the noise band of the demonstrated goal itself.
    fit_tail
        The trajectory fit also asks the movement to rest at its goal for ``fit_tail * tau`` after the
        demonstration ends (:func:`dmpctl.dmp.fitting.fit_trajectory`). 0.25 and above give the same result; 0.1 left one
        demonstration a 0.9 tau settling tail; 0 (no rest) left tails of 1.3-1.4 tau.
    """

    alpha_z: float = 25.0
    beta_z: float | None = None
    alpha_x: float = 4.6
    n_basis: int = 60
    scaling: str = "g-y0"
    fit_method: str = "trajectory"
    ridge_lambda: float = 1e-8
    degenerate_tol: float = 0.01
    settle_rel: float = 1e-4
    settle_noise: float = 3.0
    settle_max_tail: float = 2.0
    fit_tail: float = 0.5
    #: the values ``scaling`` may take (a manifold DMP names them its own way: dmpctl.dmp.lie)
    scalings: ClassVar[tuple[str, ...]] = SCALINGS

    def __post_init__(self) -> None:
        if self.beta_z is None:
            object.__setattr__(self, "beta_z", self.alpha_z / 4.0)
        positive = ("alpha_z", "beta_z", "alpha_x", "settle_rel", "settle_max_tail")
        for name in positive:
            value = getattr(self, name)
            if isinstance(value, bool) or not (
                isinstance(value, int | float) and math.isfinite(value) and value > 0
            ):
                raise DMPError(f"Formulation.{name} must be a finite number > 0, got {value!r}")
        for name in ("ridge_lambda", "degenerate_tol", "fit_tail", "settle_noise"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (
                isinstance(value, int | float) and math.isfinite(value) and value >= 0
            ):
                raise DMPError(f"Formulation.{name} must be a finite number >= 0, got {value!r}")
        if isinstance(self.n_basis, bool) or not isinstance(self.n_basis, int) or self.n_basis < 2:
            raise DMPError(f"Formulation.n_basis must be an integer >= 2, got {self.n_basis!r}")
        if self.scaling not in self.scalings:
            raise DMPError(
                f"{type(self).__name__}.scaling must be one of {self.scalings}, got {self.scaling!r}"
            )
        if self.fit_method not in FIT_METHODS:
            raise DMPError(f"Formulation.fit_method must be one of {FIT_METHODS}, got {self.fit_method!r}")

    @property
    def omega_n(self) -> float:
        """``sqrt(alpha_z beta_z)``: the attractor's natural frequency times ``tau``."""
        return math.sqrt(self.alpha_z * self.beta_z)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able values (``beta_z`` resolved to its number)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Formulation:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise DMPError(f"unknown formulation keys: {sorted(unknown)}")
        return cls(**d)


# ------------------------------------------------------------------------------------------------------ model
@dataclass
class DMPModel:
    """A learned discrete DMP: everything needed to regenerate its trajectories bit for bit.

    ``weights`` (D, N) are the basis weights per DOF; ``centres``/``widths`` (N,) the basis functions (stored,
    not recomputed, so a model file is self-contained); ``amplitude`` (D,) the demonstration's range per DOF
    (the scale of ``"amplitude"`` DOFs, and the reference of the degenerate-DOF test); ``dof_scaling`` the
    scaling actually used per DOF (``"g-y0"`` may have fallen back to ``"none"``); ``settle_tol`` (D,) how
    close to its goal each DOF must come for a movement to have ended (:func:`settle_tolerance`, from the
    demonstrations' range and noise; by default from the range alone); ``yd0`` (D,) the velocity the
    demonstration started with (fitted; rollouts start at rest unless asked to start like the
    demonstration).
    """

    formulation: Formulation
    tau: float
    dt: float
    y0: np.ndarray
    g: np.ndarray
    weights: np.ndarray
    centres: np.ndarray
    widths: np.ndarray
    dof_names: list[str]
    dof_scaling: list[str]
    amplitude: np.ndarray
    settle_tol: np.ndarray | None = None
    yd0: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.tau = float(self.tau)
        self.dt = float(self.dt)
        self.y0 = np.asarray(self.y0, dtype=float).reshape(-1)
        self.g = np.asarray(self.g, dtype=float).reshape(-1)
        self.amplitude = np.asarray(self.amplitude, dtype=float).reshape(-1)
        self.weights = np.atleast_2d(np.asarray(self.weights, dtype=float))
        self.centres = np.asarray(self.centres, dtype=float).reshape(-1)
        self.widths = np.asarray(self.widths, dtype=float).reshape(-1)
        self.dof_names = [str(n) for n in self.dof_names]
        self.dof_scaling = [str(s) for s in self.dof_scaling]
        if self.settle_tol is None:
            zero = np.zeros_like(self.amplitude)
            self.settle_tol = settle_tolerance(self.amplitude, zero, self.y0, self.g, self.formulation)
        self.settle_tol = np.asarray(self.settle_tol, dtype=float).reshape(-1)
        yd0 = np.zeros_like(self.amplitude) if self.yd0 is None else self.yd0
        self.yd0 = np.asarray(yd0, dtype=float).reshape(-1)
        d, n = self.weights.shape
        if not (self.tau > 0 and self.dt > 0):
            raise DMPError(f"tau and dt must be > 0 (got {self.tau}, {self.dt})")
        for name, arr in (
            ("y0", self.y0),
            ("g", self.g),
            ("amplitude", self.amplitude),
            ("settle_tol", self.settle_tol),
            ("yd0", self.yd0),
        ):
            if arr.shape != (d,):
                raise DMPError(f"{name} has shape {arr.shape}, expected ({d},) like the weights")
        if self.centres.shape != (n,) or self.widths.shape != (n,):
            raise DMPError(f"centres/widths must have shape ({n},) like the weights' columns")
        if len(self.dof_names) != d or len(self.dof_scaling) != d:
            raise DMPError(f"dof_names and dof_scaling need {d} entries")
        bad = [s for s in self.dof_scaling if s not in SCALINGS]
        if bad:
            raise DMPError(f"unknown dof_scaling {bad}")
        for name in ("y0", "g", "amplitude", "weights", "centres", "widths", "settle_tol", "yd0"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise DMPError(f"model {name} contains non-finite values")
        if np.any(self.settle_tol < 0):
            raise DMPError(f"settle_tol must be >= 0, got {self.settle_tol.tolist()}")

    @property
    def n_dof(self) -> int:
        return self.weights.shape[0]

    @property
    def n_basis(self) -> int:
        return self.weights.shape[1]

    def movement(
        self, y0: np.ndarray | None, g: np.ndarray | None, tau: float | None, dt: float | None
    ) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Start, goal, duration and sample time of one movement (None: the model's own), checked."""
        y0 = self.y0.copy() if y0 is None else np.asarray(y0, dtype=float).reshape(-1)
        g = self.g.copy() if g is None else np.asarray(g, dtype=float).reshape(-1)
        tau = self.tau if tau is None else float(tau)
        dt = self.dt if dt is None else float(dt)
        for name, arr in (("y0", y0), ("g", g)):
            if arr.shape != (self.n_dof,):
                raise DMPError(f"{name} has shape {arr.shape}, the model has {self.n_dof} DOFs")
            if not np.all(np.isfinite(arr)):
                raise DMPError(f"{name} contains non-finite values")
        if not (tau > 0 and dt > 0 and math.isfinite(tau) and math.isfinite(dt)):
            raise DMPError(f"tau and dt must be finite and > 0 (got {tau}, {dt})")
        return y0, g, tau, dt

    def start_velocity(self, y0: np.ndarray, g: np.ndarray, tau: float | None = None) -> np.ndarray:
        """The demonstrated start velocity ``yd0`` for a movement from ``y0`` to ``g`` lasting ``tau`` (default
        the model's), scaled like the forcing term (exact spatial scaling for ``"g-y0"`` DOFs) and in time
        (the same ``τ·ẏ`` at the start); for ``rollout(..., yd0=...)`` to start a movement like the
        demonstration started."""
        own = forcing_scale(self.dof_scaling, self.y0, self.g, self.amplitude)
        new = forcing_scale(self.dof_scaling, y0, g, self.amplitude)
        slower = 1.0 if tau is None else self.tau / float(tau)
        return self.yd0 * np.divide(new, own, out=np.ones_like(new), where=own != 0) * slower

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types. Floats go through ``float`` -> ``repr``, which round-trips exactly in JSON."""
        return {
            "kind": "discrete_dmp",
            "formulation": self.formulation.to_dict(),
            "tau": self.tau,
            "dt": self.dt,
            "dof_names": list(self.dof_names),
            "dof_scaling": list(self.dof_scaling),
            "y0": self.y0.tolist(),
            "g": self.g.tolist(),
            "amplitude": self.amplitude.tolist(),
            "centres": self.centres.tolist(),
            "widths": self.widths.tolist(),
            "weights": self.weights.tolist(),
            "settle_tol": self.settle_tol.tolist(),
            "yd0": self.yd0.tolist(),
            "meta": dict(self.meta),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DMPModel:
        if d.get("kind", "discrete_dmp") != "discrete_dmp":
            raise DMPError(f"not a discrete DMP model (kind={d.get('kind')!r})")
        if "settle_tol" not in d:
            raise DMPError(
                "model from an older dmpctl: its settling tolerance is in absolute units (1e-5 of any unit, "
                "which millimetres or newtons never meet); fit it again"
            )
        return cls(
            formulation=Formulation.from_dict(d["formulation"]),
            tau=d["tau"],
            dt=d["dt"],
            y0=d["y0"],
            g=d["g"],
            weights=d["weights"],
            centres=d["centres"],
            widths=d["widths"],
            dof_names=d["dof_names"],
            dof_scaling=d["dof_scaling"],
            amplitude=d["amplitude"],
            settle_tol=d["settle_tol"],
            yd0=d.get("yd0"),
            meta=dict(d.get("meta", {})),
        )


# ------------------------------------------------------------------------------------- scaling and forcing
def noise_level(y: np.ndarray) -> np.ndarray:
    """Robust estimate of white measurement noise per column of uniformly sampled data ``y`` (T, D).

    The fourth difference of white noise of std ``sigma`` has std ``sqrt(70) sigma``, while that of a smooth
    movement is ``~ h^4 d^4y/dt^4``, negligible at any usual rate (a second difference would leave
    ``h^2 ydd``: 5e-5 rad for a joint accelerating at 0.5 rad/s^2 at 100 Hz, mistaken for noise); the median
    absolute deviation ignores the few samples where the movement itself is abrupt. Zeros for fewer than 5
    samples.
    """
    y = np.asarray(y, dtype=float)
    if len(y) < 5:
        return np.zeros(y.shape[1:])
    d4 = np.diff(y, n=4, axis=0)
    mad = np.median(np.abs(d4 - np.median(d4, axis=0)), axis=0)
    return mad / (0.6744897501960817 * math.sqrt(70.0))


def settle_tolerance(
    amplitude: np.ndarray, noise: np.ndarray, y0: np.ndarray, g: np.ndarray, formulation: Formulation
) -> np.ndarray:
    """How close to its goal each DOF must come for a movement to have ended, in the DOF's own units:
    ``max(settle_rel * range, settle_noise * sigma)`` (``sigma`` from :func:`noise_level`), and never below
    the rounding of ``y = (y - g) + g`` (a few ulps of ``|g|``)."""
    amplitude, noise = np.asarray(amplitude, dtype=float), np.asarray(noise, dtype=float)
    rounding = 1e-14 * np.maximum(np.abs(np.asarray(y0, dtype=float)), np.abs(np.asarray(g, dtype=float)))
    fm = formulation
    return np.maximum(np.maximum(fm.settle_rel * amplitude, fm.settle_noise * noise), rounding)


def choose_scaling(
    y0: np.ndarray,
    g: np.ndarray,
    amplitude: np.ndarray,
    formulation: Formulation,
    noise: np.ndarray | None = None,
) -> list[str]:
    """The scaling each DOF actually gets (module docstring).

    Under ``"g-y0"`` a DOF is degenerate, and falls back to ``"none"``, when its start equals its goal
    relative to its range or within its measurement noise:
    ``|g - y0| <= degenerate_tol * range + 3 sqrt(2) sigma`` (``sigma`` from :func:`noise_level`: ``g - y0``
    of a noisy signal that starts and ends at the same value is a difference of two noisy samples, std
    ``sqrt(2) sigma``). This catches a force that starts and ends at 0 N under 0.2 N sensor noise, whose
    ``|g - y0|`` can be 20 % of its range by chance. Under ``"amplitude"`` a DOF falls back where its range
    is ~0. Constant up to rounding means ``1e-12 * max(1, |y0|, |g|)``.
    """
    y0, g, amplitude = (np.asarray(a, dtype=float) for a in (y0, g, amplitude))
    noise = np.zeros_like(y0) if noise is None else np.asarray(noise, dtype=float)
    floor = 1e-12 * np.maximum(1.0, np.maximum(np.abs(y0), np.abs(g)))
    out = []
    for d in range(len(y0)):
        if formulation.scaling == "g-y0":
            bound = formulation.degenerate_tol * amplitude[d] + 3.0 * math.sqrt(2.0) * noise[d] + floor[d]
            out.append("none" if abs(g[d] - y0[d]) <= bound else "g-y0")
        elif formulation.scaling == "amplitude":
            out.append("none" if amplitude[d] <= floor[d] else "amplitude")
        else:
            out.append("none")
    return out


def forcing_scale(
    dof_scaling: Sequence[str], y0: np.ndarray, g: np.ndarray, amplitude: np.ndarray
) -> np.ndarray:
    """``s`` of eq. 2.3 per DOF for a movement from ``y0`` to ``g`` (any leading batch shape)."""
    y0 = np.asarray(y0, dtype=float)
    g = np.asarray(g, dtype=float)
    modes = np.asarray(dof_scaling)
    s = np.where(modes == "g-y0", g - y0, 1.0)
    return np.where(modes == "amplitude", np.asarray(amplitude, dtype=float), s)


def forcing(model: DMPModel, x: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """``f(x)`` of eq. 2.3 for phase values ``x`` (T,) and per-DOF scale ``s`` (D,): shape (T, D)."""
    return (features(x, model.centres, model.widths) @ model.weights.T) * scale
