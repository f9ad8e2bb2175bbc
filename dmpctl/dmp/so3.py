"""Orientation DMP on rotation matrices: the quaternion DMP (:mod:`dmpctl.dmp.quaternion`, the discrete
DMP of the rotation vector to the goal, ``R(t) = exp([y(t)]×) R_g``) for data and goals given as matrices.

A matrix does not carry the quaternion's sign, so a demonstration's quaternions are taken with w ≥ 0 and
made continuous; the model then has the demonstration's hemisphere relation like the quaternion DMP (a
demonstration that turns more than π about the goal is represented as such). Matrices and quaternions give
the same trajectories to rounding (tests/dmp/test_so3.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import quaternion as qd
from .errors import DMPError
from .formulation import DMPModel
from .lie import ChartDMP, ManifoldFormulation, matrix_to_quat, qlog, quat_to_matrix, tangent_derivative, vee


def so3_log_fast(R: np.ndarray) -> np.ndarray:
    """Principal rotation vector of R: ``atan2`` form away from π, the quaternion route near it.

    ``vee(R − Rᵀ)/2 = sin θ · axis`` and ``(tr R − 1)/2 = cos θ`` give θ by atan2 to full precision; the
    axis from ``sin θ`` degrades as θ → π, so angles within 1e-3 of π go through Shepperd's quaternion.
    """
    R = np.asarray(R, dtype=float)
    v = vee(R)
    s = np.sqrt(np.einsum("...i,...i->...", v, v))
    c = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    th = np.arctan2(s, c)
    if (th > math.pi - 1e-3).any():
        return 2.0 * qlog(matrix_to_quat(R))
    # θ/sin θ: sin θ ≈ θ keeps full relative precision, so only θ = 0 (then v = 0) is special.
    return v * (th / np.maximum(s, 1e-300))[..., None]


@dataclass(frozen=True)
class SO3DMP(ChartDMP):
    """A learned orientation movement on rotation matrices: the quaternion model of its data."""

    quaternion: qd.QuaternionDMP

    @property
    def R0(self) -> np.ndarray:
        return quat_to_matrix(self.quaternion.q0)

    @property
    def Rg(self) -> np.ndarray:
        return quat_to_matrix(self.quaternion.g)

    @property
    def chart(self) -> DMPModel:
        """The quaternion model's chart DMP: an SO(3) DMP is that model, read and written as matrices."""
        return self.quaternion.chart

    def to_dict(self) -> dict:
        return {**self.quaternion.to_dict(), "kind": "so3"}

    @classmethod
    def from_dict(cls, d: dict) -> SO3DMP:
        return cls(qd.QuaternionDMP.from_dict({**d, "kind": "quaternion"}))


@dataclass(frozen=True)
class RotationTrajectory:
    """A rollout: times, rotation matrices (N × 3 × 3), world angular velocity/acceleration (N × 3), phase."""

    t: np.ndarray
    R: np.ndarray
    omega: np.ndarray
    domega: np.ndarray
    x: np.ndarray
    t_end: float
    settled_at: float | None


def _check_rotations(R: np.ndarray) -> np.ndarray:
    R = np.asarray(R, dtype=float)
    if R.ndim != 3 or R.shape[1:] != (3, 3):
        raise DMPError(f"expected an (N, 3, 3) array of rotation matrices, got shape {R.shape}")
    err = np.abs(R.mT @ R - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(R)
    bad = ~np.isfinite(err) | (err > 1e-6) | (det < 0)
    if bad.any():
        i = int(np.argmax(bad))
        raise DMPError(f"sample {i}: not a rotation matrix (|RᵀR − I| = {err[i]:.3g}, det = {det[i]:.3g})")
    return R


def unforced(
    R0: np.ndarray, Rg: np.ndarray, tau: float, dt: float, formulation: ManifoldFormulation | None = None
) -> SO3DMP:
    """A model with zero forcing: the pure attractor from R0 to Rg (the short way)."""
    q0, g = matrix_to_quat(_check_rotations(np.stack([R0, Rg])))
    return SO3DMP(qd.unforced(q0, g if g @ q0 >= 0 else -g, tau, dt, formulation))


def angular_velocity(t: np.ndarray, R: np.ndarray) -> np.ndarray:
    """World angular velocity at the samples from ``log(R_{i+1} R_iᵀ)/h_i`` (second order)."""
    return tangent_derivative(t, so3_log_fast(R[1:] @ np.swapaxes(R[:-1], 1, 2)))


def fit(t: np.ndarray, R: np.ndarray, formulation: ManifoldFormulation | None = None) -> SO3DMP:
    """Learn an SO(3) DMP from one demonstration (t [s], R (N × 3 × 3))."""
    return SO3DMP(qd.fit(t, matrix_to_quat(_check_rotations(R)), formulation))


def rollout(
    model: SO3DMP,
    R0: np.ndarray | None = None,
    Rg: np.ndarray | None = None,
    tau: float | None = None,
    dt: float | None = None,
    settle: bool = True,
) -> RotationTrajectory:
    """Generate the rotation-matrix trajectory (:func:`dmpctl.dmp.quaternion.rollout`)."""
    q0 = None if R0 is None else matrix_to_quat(_check_rotations(np.asarray(R0, float)[None])[0])
    g = None if Rg is None else matrix_to_quat(_check_rotations(np.asarray(Rg, float)[None])[0])
    r = qd.rollout(model.quaternion, q0, g, tau, dt, settle)
    return RotationTrajectory(r.t, quat_to_matrix(r.q), r.omega, r.domega, r.x, r.t_end, r.settled_at)
