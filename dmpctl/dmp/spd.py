"""DMP for symmetric positive definite matrices (Abu-Dakka & Kyrki 2020, ICRA, "Geometry-aware dynamic
movement primitives"), e.g. a stiffness or damping profile of any size n ≥ 2.

Geometry: the affine-invariant metric ⟨U, V⟩_X = tr(X⁻¹U X⁻¹V) (Pennec, Fillard, Ayache 2006), with

    Log_X(Y) = X^½ logm(X^-½ Y X^-½) X^½,        Exp_X(W) = X^½ expm(X^-½ W X^-½) X^½,
    Γ_{X→Y}(W) = E W Eᵀ,  E = (Y X⁻¹)^½      (parallel transport along the geodesic X→Y),

and the Mandel vector of a symmetric matrix (diagonal, then the upper off-diagonals times √2, row by row),
which makes the Frobenius inner product a plain dot product.

The DMP (the construction of :mod:`dmpctl.dmp.quaternion`, see :mod:`dmpctl.dmp.lie`): the discrete DMP of
the goal's whitened logarithm ``y = vec(logm(Xg^-½ X Xg^-½))`` (Mandel) with goal ``y = 0``, and
``X = Xg^½ expm(mat(y)) Xg^½``. ``‖y‖`` is the affine-invariant distance to the goal, every chart point is an
SPD matrix (so every generated matrix is SPD by construction), the system is linear in ``y`` (integrated
exactly and fitted by least squares of its own rollout), and with zero forcing ``y(t)`` stays a multiple of
``y0``: the geodesic X0 → Xg with the critically damped distance profile. Forcing scaled per component by
the start's log ("diagonal", the paper's choice) or not ("none", congruence invariant).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .errors import DMPError
from .formulation import DMPModel
from .lie import ChartDMP, ManifoldFormulation, check_time, fit_chart, unforced_chart
from .online import DMPState
from .online import step as chart_step
from .rollouts import rollout as chart_rollout

# --- SPD geometry -----------------------------------------------------------------------------------------


def sym(A: np.ndarray) -> np.ndarray:
    """Symmetric part (A + Aᵀ)/2."""
    return 0.5 * (A + A.mT)


def _fun(S: np.ndarray, fn) -> np.ndarray:
    """fn applied to the eigenvalues of the symmetric matrix S."""
    lam, Q = np.linalg.eigh(S)
    return sym((Q * fn(lam)[..., None, :]) @ Q.mT)


def sqrtm(X: np.ndarray) -> np.ndarray:
    """Principal square root of an SPD matrix."""
    return _fun(X, np.sqrt)


def invsqrtm(X: np.ndarray) -> np.ndarray:
    """X^-½ of an SPD matrix."""
    return _fun(X, lambda v: 1.0 / np.sqrt(v))


def logm(X: np.ndarray) -> np.ndarray:
    """Matrix logarithm of an SPD matrix (symmetric)."""
    return _fun(X, np.log)


def expm(S: np.ndarray) -> np.ndarray:
    """Matrix exponential of a symmetric matrix (SPD)."""
    return _fun(S, np.exp)


def spd_log(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Riemannian logarithm Log_X(Y) ∈ T_X (affine-invariant metric)."""
    Xs, Xis = sqrtm(X), invsqrtm(X)
    return sym(Xs @ logm(sym(Xis @ Y @ Xis)) @ Xs)


def spd_exp(X: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Riemannian exponential Exp_X(W) (affine-invariant metric)."""
    Xs, Xis = sqrtm(X), invsqrtm(X)
    return sym(Xs @ expm(sym(Xis @ W @ Xis)) @ Xs)


def transport(W: np.ndarray, X_from: np.ndarray, X_to: np.ndarray) -> np.ndarray:
    """Parallel transport of W ∈ T_{X_from} to T_{X_to} along their geodesic: E W Eᵀ, E = (X_to X_from⁻¹)^½.

    E is computed as X_from^½ (X_from^-½ X_to X_from^-½)^½ X_from^-½, the principal root of the
    (non-symmetric) product, from symmetric factorisations only.
    """
    Fs, Fis = sqrtm(X_from), invsqrtm(X_from)
    E = Fs @ sqrtm(sym(Fis @ X_to @ Fis)) @ Fis
    return sym(E @ W @ E.mT)


def distance(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Affine-invariant distance ‖logm(X^-½ Y X^-½)‖_F."""
    Xis = invsqrtm(X)
    lam = np.linalg.eigvalsh(sym(Xis @ Y @ Xis))
    return np.sqrt(np.sum(np.log(lam) ** 2, axis=-1))


def geodesic(X: np.ndarray, Y: np.ndarray, s: np.ndarray | float) -> np.ndarray:
    """Point(s) at fraction s of the geodesic from X to Y: X^½ (X^-½ Y X^-½)^s X^½."""
    s = np.asarray(s, dtype=float)
    Xs, Xis = sqrtm(X), invsqrtm(X)
    L = logm(sym(Xis @ Y @ Xis))
    return sym(Xs @ expm(s[..., None, None] * L) @ Xs)


@lru_cache(maxsize=32)
def _mandel_index(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    iu, ju = np.triu_indices(n, 1)
    i = np.concatenate((np.arange(n), iu))
    j = np.concatenate((np.arange(n), ju))
    w = np.concatenate((np.ones(n), np.full(len(iu), math.sqrt(2.0))))
    return i, j, w


def mandel(S: np.ndarray) -> np.ndarray:
    """Mandel vector of symmetric matrices (..., n, n) → (..., n(n+1)/2): diagonal, then √2·S_ij for i < j."""
    S = np.asarray(S, dtype=float)
    i, j, w = _mandel_index(S.shape[-1])
    return S[..., i, j] * w


def unmandel(v: np.ndarray, n: int | None = None) -> np.ndarray:
    """Inverse of :func:`mandel`; n is inferred from the length m = n(n+1)/2 when not given."""
    v = np.asarray(v, dtype=float)
    m = v.shape[-1]
    if n is None:
        n = int(round((math.sqrt(8 * m + 1) - 1) / 2))
    if n * (n + 1) // 2 != m:
        raise DMPError(f"a Mandel vector of length {m} is not from a symmetric matrix")
    i, j, w = _mandel_index(n)
    S = np.zeros(v.shape[:-1] + (n, n))
    S[..., i, j] = v / w
    S[..., j, i] = v / w
    return S


def karcher_mean(Xs: Sequence[np.ndarray], tol: float = 1e-13, max_iter: int = 100) -> np.ndarray:
    """Fréchet (Karcher) mean, affine-invariant metric: M ← Exp_M(mean_i Log_M(X_i)) until converged."""
    Xs = np.asarray(Xs, dtype=float)
    M = Xs[0]
    for _ in range(max_iter):
        Ms, Mis = sqrtm(M), invsqrtm(M)
        T = np.mean(logm(sym(Mis @ Xs @ Mis)), axis=0)
        M = sym(Ms @ expm(T) @ Ms)
        if np.linalg.norm(T) < tol:
            break
    return M


def check_spd(X: np.ndarray, what: str = "matrix") -> np.ndarray:
    """Validate a stack (N, n, n) of SPD matrices: finite, symmetric (relative 1e-9), positive definite."""
    X = np.asarray(X, dtype=float)
    if X.ndim != 3 or X.shape[1] != X.shape[2] or X.shape[1] < 2:
        raise DMPError(f"expected an (N, n, n) stack of {what}s with n >= 2, got shape {X.shape}")
    scale = np.abs(X).max(axis=(1, 2))
    asym = np.abs(X - X.mT).max(axis=(1, 2))
    bad = ~np.isfinite(scale) | (asym > 1e-9 * np.maximum(scale, 1e-300))
    if bad.any():
        i = int(np.argmax(bad))
        raise DMPError(f"sample {i}: {what} is not symmetric")
    lam = np.linalg.eigvalsh(sym(X))
    if (lam[:, 0] <= 0).any():
        i = int(np.argmax(lam[:, 0] <= 0))
        raise DMPError(f"sample {i}: {what} is not positive definite (min eigenvalue {lam[i, 0]:.3g})")
    return sym(X)


# --- the DMP ------------------------------------------------------------------------------------------------


def names(n: int) -> list[str]:
    """Names of the Mandel components of an n × n matrix's chart: ``l11 .. lnn``, then ``l12 ..``."""
    i, j, _ = _mandel_index(n)
    return [f"l{a + 1}{b + 1}" for a, b in zip(i, j, strict=True)]


def chart(X: np.ndarray, Xg: np.ndarray) -> np.ndarray:
    """``y = vec(logm(Xg^-½ X Xg^-½))`` (Mandel): the chart coordinates of matrices X at the goal Xg."""
    Gis = invsqrtm(Xg)
    return mandel(logm(sym(Gis @ X @ Gis)))


def matrix(y: np.ndarray, Xg: np.ndarray) -> np.ndarray:
    """``X = Xg^½ expm(mat(y)) Xg^½``: the SPD matrices of chart coordinates y at the goal Xg."""
    Gs = sqrtm(Xg)
    return sym(Gs @ expm(unmandel(y, Xg.shape[-1])) @ Gs)


@dataclass(frozen=True)
class SPDDMP(ChartDMP):
    """A learned SPD profile: start X0, goal Xg, and ``chart``, the discrete DMP of the goal's whitened log
    (goal 0; weights (n(n+1)/2 × n_basis); ``settle_tol`` the distance tolerance per component)."""

    X0: np.ndarray
    Xg: np.ndarray
    chart: DMPModel

    def to_dict(self) -> dict:
        return {"kind": "spd", "X0": self.X0.tolist(), "Xg": self.Xg.tolist(), "chart": self.chart.to_dict()}

    @classmethod
    def from_dict(cls, d: dict) -> SPDDMP:
        if "chart" not in d:
            raise DMPError("SPD model from an older dmpctl (fitted by derivatives); fit it again")
        return cls(np.asarray(d["X0"], float), np.asarray(d["Xg"], float), DMPModel.from_dict(d["chart"]))


@dataclass(frozen=True)
class SPDTrajectory:
    """A rollout: times, SPD matrices (N × n × n), the chart velocity ẏ (Mandel, N × m), phase."""

    t: np.ndarray
    X: np.ndarray
    nu: np.ndarray
    x: np.ndarray
    t_end: float
    settled_at: float | None


def unforced(
    X0: np.ndarray, Xg: np.ndarray, tau: float, dt: float, formulation: ManifoldFormulation | None = None
) -> SPDDMP:
    """A model with zero forcing: the pure attractor from X0 to Xg."""
    fm = formulation or ManifoldFormulation()
    X0 = check_spd(np.asarray(X0)[None], "start")[0]
    Xg = check_spd(np.asarray(Xg)[None], "goal")[0]
    return SPDDMP(X0, Xg, unforced_chart(chart(X0, Xg), tau, dt, fm, names(X0.shape[0])))


def fit(t: np.ndarray, X: np.ndarray, formulation: ManifoldFormulation | None = None) -> SPDDMP:
    """Learn an SPD DMP from one demonstration X (N × n × n) at times t."""
    return fit_multi([(t, X)], formulation)


def fit_multi(
    demos: Sequence[tuple[np.ndarray, np.ndarray]], formulation: ManifoldFormulation | None = None
) -> SPDDMP:
    """Learn one SPD DMP from one or several demonstrations (t_j, X_j).

    Each demonstration is written in its own goal's chart; the goal is the Karcher mean of the demonstrated
    goals, and the discrete DMP of the charts is learned like position (:func:`dmpctl.dmp.lie.fit_chart`:
    mean start, duration and stretched mean demonstration). The start is the mean chart start at the mean
    goal.
    """
    fm = formulation or ManifoldFormulation()
    if len(demos) == 0:
        raise DMPError("need at least one demonstration")
    series, goals = [], []
    for j, (t, X) in enumerate(demos):
        try:
            X = check_spd(X, "demonstrated matrix")
            t = check_time(t, len(X))
        except DMPError as exc:
            raise DMPError(f"demonstration {j}: {exc}") from None
        series.append((t, chart(X, X[-1])))
        goals.append(X[-1])
    Xg = goals[0] if len(goals) == 1 else karcher_mean(goals)
    model = fit_chart(series, fm, names(Xg.shape[0]))
    return SPDDMP(matrix(model.y0, Xg), Xg, model)


def rollout(
    model: SPDDMP,
    X0: np.ndarray | None = None,
    Xg: np.ndarray | None = None,
    tau: float | None = None,
    dt: float | None = None,
    settle: bool = True,
    start_velocity: bool = False,
) -> SPDTrajectory:
    """Generate the SPD profile from X0 to Xg (defaults: the demonstration's), exactly in the chart.

    With ``settle`` the rollout continues after τ until every chart component is within its tolerance of the
    goal and at rest (:mod:`dmpctl.dmp.settle`), or raises :class:`dmpctl.dmp.errors.NotSettledError` after
    ``settle_max_tail``·τ more. ``start_velocity`` starts it moving like the demonstration started
    (:meth:`dmpctl.dmp.formulation.DMPModel.start_velocity`) instead of at rest.
    """
    X0 = model.X0 if X0 is None else check_spd(np.asarray(X0)[None], "start")[0]
    Xg = model.Xg if Xg is None else check_spd(np.asarray(Xg)[None], "goal")[0]
    if X0.shape != model.X0.shape or Xg.shape != model.X0.shape:
        raise DMPError(f"model is for {model.X0.shape} matrices, got {X0.shape} and {Xg.shape}")
    y0 = chart(X0, Xg)
    yd0 = model.chart.start_velocity(y0, np.zeros_like(y0), tau) if start_velocity else None
    r = chart_rollout(model.chart, y0, np.zeros_like(y0), tau, dt, settle, yd0=yd0)
    X = matrix(r.y, Xg)
    X[0] = X0
    return SPDTrajectory(r.t, X, r.yd, r.x, r.t_end, r.settled_at)


def initial_state(
    model: SPDDMP, X0: np.ndarray | None = None, Xg: np.ndarray | None = None, tau: float | None = None
) -> DMPState:
    """The online state at the start of a movement from X0 to Xg (at rest), in chart coordinates
    (:func:`matrix` turns its ``y`` into the matrix)."""
    X0 = model.X0 if X0 is None else X0
    Xg = model.Xg if Xg is None else Xg
    y0 = chart(X0, Xg)
    tau = model.tau if tau is None else float(tau)
    return DMPState(0.0, 1.0, y0.copy(), np.zeros_like(y0), y0, np.zeros_like(y0), tau)


def step(
    model: SPDDMP,
    state: DMPState,
    dt: float | None = None,
    slowdown: float = 0.0,
    coupling: np.ndarray | None = None,
) -> DMPState:
    """Advance an online SPD state by one tick (:func:`dmpctl.dmp.online.step` in the chart; ``coupling``
    in chart coordinates, added to τż)."""
    return chart_step(model.chart, state, dt, slowdown, coupling)
