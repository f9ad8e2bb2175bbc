"""SO(3) DMP (Ude et al. 2014, rotation matrices) against the quaternion DMP and the geodesic oracle."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.rotations import demo, random_quats, random_rotvec

from dmpctl.dmp import quaternion as qd
from dmpctl.dmp import so3
from dmpctl.dmp.lie import (
    ManifoldFormulation,
    matrix_to_quat,
    qangle,
    qexp,
    qmul,
    quat_to_matrix,
    so3_exp,
    so3_log,
)


def rot_angle(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Angle of A Bᵀ, from the trace (independent of the logs under test)."""
    c = 0.5 * (np.trace(A @ np.swapaxes(B, -1, -2), axis1=-2, axis2=-1) - 1.0)
    return np.arccos(np.clip(c, -1.0, 1.0))


def test_log_inverts_exp_at_every_angle():
    rng = np.random.default_rng(20)
    angles = np.concatenate(([0.0, 1e-10, 1e-4, np.pi - 1e-4, np.pi - 1e-9], rng.uniform(0, np.pi, 200)))
    w = np.array([random_rotvec(rng, a) for a in angles])
    R = so3_exp(w)
    for log in (so3_log, so3.so3_log_fast):
        v = log(R)
        # Near π the axis sign is ambiguous (w and -w give the same R): compare as rotations there too.
        assert np.abs(so3_exp(v) - R).max() < 1e-12
        far = angles < np.pi - 1e-3
        assert np.abs(v[far] - w[far]).max() < 1e-12


def test_matrix_quaternion_round_trip():
    rng = np.random.default_rng(21)
    q = random_quats(rng, 300)
    back = matrix_to_quat(quat_to_matrix(q))
    assert np.abs(np.abs(np.einsum("ij,ij->i", q, back)) - 1.0).max() < 1e-14


@pytest.mark.parametrize("scaling", ["none", "diagonal"])
def test_agrees_with_quaternion_dmp_on_the_same_demonstration(scaling):
    t, Q = demo(seed=22)
    fm = ManifoldFormulation(scaling=scaling)
    mq = qd.fit(t, Q, fm)
    ms = so3.fit(t, quat_to_matrix(Q), fm)
    for g in (None, qmul(qexp(np.array([0.15, -0.25, 0.1])), mq.g)):
        a = qd.rollout(mq, g=g)
        b = so3.rollout(ms, Rg=None if g is None else quat_to_matrix(g))
        assert len(a.t) == len(b.t)
        assert rot_angle(quat_to_matrix(a.q), b.R).max() <= 1e-6  # measured 3e-14
        assert np.abs(a.omega - b.omega).max() < 1e-9


def test_rotations_stay_orthonormal_and_reach_the_goal():
    t, Q = demo(seed=23, T=1.0)
    m = so3.fit(t, quat_to_matrix(Q))
    Rg = so3_exp(np.array([0.3, 0.1, -0.2])) @ m.Rg
    tr = so3.rollout(m, Rg=Rg)
    err = np.abs(np.swapaxes(tr.R, 1, 2) @ tr.R - np.eye(3)).max()
    assert err < 1e-12
    assert np.abs(np.linalg.det(tr.R) - 1.0).max() < 1e-12
    assert rot_angle(tr.R[-1], Rg) <= np.linalg.norm(m.quaternion.chart.settle_tol)


def test_zero_forcing_follows_the_geodesic():
    rng = np.random.default_rng(24)
    R0 = so3_exp(random_rotvec(rng, 1.0))
    axis_angle = random_rotvec(rng, 2.5)
    Rg = so3_exp(axis_angle) @ R0
    tr = so3.rollout(so3.unforced(R0, Rg, 1.0, 0.01))
    wn = ManifoldFormulation().omega_n
    theta = rot_angle(Rg, tr.R)
    assert np.abs(theta - 2.5 * (1 + wn * tr.t) * np.exp(-wn * tr.t)).max() <= 1e-6
    on_curve = so3_exp((1.0 - theta / 2.5)[:, None] * axis_angle) @ R0
    assert rot_angle(tr.R, on_curve).max() <= 1e-6


def test_quaternion_and_matrix_models_store_the_same_weights():
    t, Q = demo(seed=25, T=1.0)
    mq = qd.fit(t, Q)
    ms = so3.fit(t, quat_to_matrix(Q))
    assert np.abs(mq.weights - ms.weights).max() <= 1e-8 * np.abs(mq.weights).max()
    assert qangle(matrix_to_quat(ms.R0), mq.q0) < 1e-14
    m2 = so3.SO3DMP.from_dict(ms.to_dict())
    assert np.array_equal(so3.rollout(m2, settle=False).R, so3.rollout(ms, settle=False).R)
