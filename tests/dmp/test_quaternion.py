"""Quaternion DMP (the discrete DMP of the rotation vector to the goal): maps, sign handling, the geodesic
oracle, reproduction of several profiles, several demos, online steps."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.rotations import demo, random_quats, random_rotvec

from dmpctl.dmp import NotSettledError
from dmpctl.dmp import quaternion as qd
from dmpctl.dmp.lie import (
    ManifoldFormulation,
    left_jacobian,
    left_jacobian_inv,
    make_continuous,
    markley_mean,
    qangle,
    qconj,
    qexp,
    qlog,
    qmul,
    qnormalize,
    quat_to_matrix,
    rotvec_between,
    slerp,
    so3_exp,
)

# --- maps ---------------------------------------------------------------------------------------------------


def test_exp_matches_rodrigues_and_log_inverts_it():
    rng = np.random.default_rng(1)
    angles = np.concatenate(([0.0, 1e-9, 1e-5], rng.uniform(0, np.pi - 1e-6, 200)))
    r = np.array([random_rotvec(rng, a) for a in angles])
    # exp(r/2) as a rotation is Rodrigues' formula of the rotation vector r (an independent construction).
    assert np.abs(quat_to_matrix(qexp(0.5 * r)) - so3_exp(r)).max() < 1e-14
    assert np.abs(2.0 * qlog(qexp(0.5 * r)) - r).max() < 1e-13
    assert np.abs(np.linalg.norm(qexp(0.5 * r), axis=1) - 1.0).max() < 1e-15


def test_rotvec_between_composes_back():
    rng = np.random.default_rng(2)
    p, q = random_quats(rng, 50), random_quats(rng, 50)
    r = rotvec_between(p, q)
    back = qmul(qexp(0.5 * r), p)
    assert np.abs(back - q).max() < 1e-14  # no hemisphere flip: q itself, not -q
    assert np.allclose(
        qangle(p, q), np.minimum(np.linalg.norm(r, axis=1), 2 * np.pi - np.linalg.norm(r, axis=1))
    )


def test_make_continuous_undoes_random_sign_flips():
    t, Q = demo(flip=False)
    rng = np.random.default_rng(3)
    signs = np.where(rng.random(len(Q)) < 0.5, -1.0, 1.0)
    C = make_continuous(Q * signs[:, None])
    assert np.abs(C - Q * signs[0]).max() == 0.0


def test_markley_mean_of_symmetric_spread_is_the_centre_and_sign_blind():
    rng = np.random.default_rng(4)
    centre = random_quats(rng, 1)[0]
    d = np.array([random_rotvec(rng, 0.3) for _ in range(5)])
    Q = np.concatenate([qmul(qexp(0.5 * d), centre), qmul(qexp(-0.5 * d), centre)])
    Q *= np.where(rng.random(len(Q)) < 0.5, -1.0, 1.0)[:, None]
    m = markley_mean(Q)
    # Pairs exp(±d/2) ∗ c: the cross terms of Σ q qᵀ cancel, so its top eigenvector is exactly c.
    assert qangle(m, centre) < 1e-7
    assert abs(abs(m @ centre) - 1.0) < 1e-12


def test_left_jacobian_inverse_against_finite_differences():
    rng = np.random.default_rng(5)
    for angle in (1e-4, 0.3, 2.0):
        u, w = random_rotvec(rng, angle), rng.normal(size=3)
        du = left_jacobian_inv(u) @ w
        h = 1e-6
        W = (so3_exp(u + h * du) - so3_exp(u - h * du)) / (2 * h) @ so3_exp(u).T
        assert np.abs(np.array([W[2, 1], W[0, 2], W[1, 0]]) - w).max() < 1e-8


def test_left_jacobian_is_the_inverse_of_the_inverse():
    rng = np.random.default_rng(5)
    for angle in (0.0, 1e-6, 0.05, 0.3, 2.0, 3.1):
        u = random_rotvec(rng, angle)
        assert np.abs(left_jacobian(u) @ left_jacobian_inv(u) - np.eye(3)).max() < 1e-13


def test_angular_velocity_of_constant_rotation_is_exact():
    rng = np.random.default_rng(6)
    w = rng.normal(size=3)
    t = np.cumsum(rng.uniform(0.005, 0.02, 40))  # non-uniform sampling
    Q = qmul(qexp(0.5 * t[:, None] * w), random_quats(rng, 1)[0])
    # Exact up to rounding amplified by 1/h (h >= 5 ms).
    assert np.abs(qd.angular_velocity(t, Q) - w).max() < 1e-11


# --- the geodesic oracle ------------------------------------------------------------------------------------


def end_angle(m: qd.QuaternionDMP) -> float:
    """The settling tolerance of an orientation model, as an angle (the norm of its per-component tolerance)."""
    return float(np.linalg.norm(m.chart.settle_tol))


def geodesic_distance(Q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angle from each of Q to the geodesic through a and b: that geodesic is the great circle
    span(a, b) on S³, and a point at S³-angle φ from it is a rotation of 2φ away (independent of the DMP)."""
    B = np.linalg.qr(np.column_stack([a, b]))[0]
    P = Q @ B
    return 2.0 * np.arctan2(np.linalg.norm(Q - P @ B.T, axis=1), np.linalg.norm(P, axis=1))


@pytest.mark.parametrize("seed,theta0", [(10, 0.4), (11, 1.7), (12, 3.0)])
def test_zero_forcing_follows_geodesic_with_critically_damped_angle(seed, theta0):
    rng = np.random.default_rng(seed)
    q0 = random_quats(rng, 1)[0]
    g = qmul(qexp(0.5 * random_rotvec(rng, theta0)), q0)
    tau, dt = 1.0, 0.01
    tr = qd.rollout(qd.unforced(q0, g, tau, dt))
    wn = ManifoldFormulation().omega_n / tau
    theta = np.linalg.norm(rotvec_between(tr.q, g), axis=1)
    oracle = theta0 * (1.0 + wn * tr.t) * np.exp(-wn * tr.t)
    assert np.abs(theta - oracle).max() <= 1e-12  # exact integration (the old RKMK4 step: 5e-7)
    on_curve = slerp(q0, g, 1.0 - theta / theta0)
    assert qangle(tr.q, on_curve).max() <= 1e-12
    assert np.abs(np.linalg.norm(tr.q, axis=1) - 1.0).max() <= 1e-15
    assert theta[-1] <= 1e-4 * theta0 + 1e-14 and tr.settled_at == pytest.approx(tr.t[-1])


def test_angular_velocity_and_acceleration_against_differences():
    """ω = J_l(y) ẏ and ω̇ against central differences of the generated orientations themselves (on a
    1 ms grid, where a difference is accurate to ~h²; the first samples, where the acceleration jumps from
    rest and the jerk is large, are left out)."""
    t, Q = demo(seed=16)
    tr = qd.rollout(qd.fit(t, Q), dt=0.001, settle=False)
    h = tr.t[1] - tr.t[0]
    w_fd = rotvec_between(tr.q[:-2], tr.q[2:]) / (2 * h)
    assert np.abs(w_fd - tr.omega[1:-1])[5:].max() < 1e-5 * np.abs(tr.omega).max()
    dw_fd = (tr.omega[2:] - tr.omega[:-2]) / (2 * h)
    assert np.abs(dw_fd - tr.domega[1:-1])[50:].max() < 1e-4 * np.abs(tr.domega).max()


# --- reproduction (issue 8, section 3): fitted like position, by least squares of the rollout ----------------


def profile_demo(name: str, theta: float = 1.2, tau: float = 2.0, seed: int = 0):
    """A geodesic demonstration q(t) = exp(θ p(t) a/2) ∗ q0 with profile p: the unforced DMP's own
    critically damped response from rest (its start acceleration is not 0), minimum jerk, or a start that
    is already moving (p'(0) = 2/τ, ending at rest)."""
    rng = np.random.default_rng(seed)
    q0 = random_quats(rng, 1)[0]
    axis = random_rotvec(rng, 1.0)
    t = np.arange(0.0, tau + 1e-9, 0.01)
    s = t / tau
    w = ManifoldFormulation().omega_n / tau
    p = {
        "unforced": 1.0 - (1.0 + w * t) * np.exp(-w * t),
        "minjerk": 10 * s**3 - 15 * s**4 + 6 * s**5,
        "moving": 1.0 - (1.0 - s) ** 3 * (1.0 + s),
    }[name]
    return t, qmul(qexp(0.5 * theta * p[:, None] * axis), q0)


@pytest.mark.parametrize("scaling", ["none", "diagonal"])
@pytest.mark.parametrize("name", ["unforced", "minjerk", "moving"])
def test_reproduces_smooth_profiles_to_1e4_rad(name, scaling):
    """Measured 2.2e-6 / 1.4e-5 / 2.1e-5 rad; the fit of the target forcing term on S³ it replaces missed the
    unforced profile by 1.2e-2 rad (at t = 0.17 s) and the moving start by 2.9e-2 rad."""
    t, Q = profile_demo(name)
    m = qd.fit(t, Q, ManifoldFormulation(scaling=scaling))
    tr = qd.rollout(m, settle=False, start_velocity=True)
    assert qangle(tr.q[: len(Q)], Q).max() <= 1e-4
    assert (np.abs(m.chart.yd0).max() > 0) == (name == "moving")  # only the moving start is not at rest
    r = qd.rollout(m)
    assert r.t[-1] <= 1.1 * m.tau  # and it has come to rest at about tau


@pytest.mark.parametrize("scaling", ["none", "diagonal"])
def test_zero_forcing_equivalent_demo_needs_no_forcing_and_stays_on_the_new_geodesic(scaling):
    """The unforced profile is learned with (almost) no forcing - it only corrects the 6e-5 rad the
    demonstration ends short of the attractor's goal - and a new goal gives the new geodesic (measured
    1.7e-5 rad with "none"; the old fit's ±100 weights left it by 3.3e-3)."""
    t, Q = profile_demo("unforced")
    m = qd.fit(t, Q, ManifoldFormulation(scaling=scaling))
    assert np.abs(m.weights).max() < 20.0
    for turn in ([0.0, 0.3, 0.4], [0.6, -0.2, 0.7]):
        g = qmul(qexp(0.5 * np.array(turn)), m.g)
        tr = qd.rollout(m, g=g)
        assert geodesic_distance(tr.q, tr.q[0], g).max() <= 1e-4
        assert qangle(tr.q[-1], g) <= end_angle(m)


@pytest.mark.parametrize("scaling", ["none", "diagonal"])
def test_reproduces_demonstration_with_sign_flips(scaling):
    t, Q = demo(seed=0)
    m = qd.fit(t, Q, ManifoldFormulation(scaling=scaling))
    tr = qd.rollout(m)
    C = make_continuous(Q)
    err = qangle(tr.q[: len(C)], C)
    assert err.max() < 1e-4
    assert qangle(tr.q[-1], C[-1]) <= end_angle(m)
    assert np.abs(np.linalg.norm(tr.q, axis=1) - 1.0).max() <= 1e-15


def test_new_goal_is_reached_and_sign_of_goal_does_not_matter():
    t, Q = demo(seed=1)
    m = qd.fit(t, Q)
    g = qmul(qexp(np.array([0.2, -0.3, 0.1])), m.g)
    a = qd.rollout(m, g=g)
    b = qd.rollout(m, q0=-m.q0, g=-g)
    assert qangle(a.q[-1], g) <= end_angle(m)
    assert qangle(a.q, b.q).max() < 1e-12


def test_fit_multi_on_time_warped_copies_reproduces_the_shape():
    demos = [demo(seed=2, T=T) for T in (1.6, 2.0, 2.6)]
    m = qd.fit_multi(demos)
    assert m.tau == pytest.approx(np.mean([1.6, 2.0, 2.6]))
    t, Q = demos[1]
    tr = qd.rollout(m, tau=2.0, dt=0.01, settle=False)
    assert qangle(tr.q[: len(Q)], make_continuous(Q)).max() < 1e-3


def test_fit_multi_start_and_goal_are_the_rotation_means():
    rng = np.random.default_rng(7)
    t, Q = demo(seed=3, flip=False)
    d = random_rotvec(rng, 0.1)
    # Two copies rotated by ±d in the world: the mean start/goal are those of the original.
    demos = [(t, qmul(qexp(0.5 * d), Q)), (t, -qmul(qexp(-0.5 * d), Q))]
    m = qd.fit_multi(demos)
    assert qangle(m.q0, Q[0]) < 2e-3 and qangle(m.g, Q[-1]) < 2e-3  # chordal vs geodesic mean: O(|d|^3)


def test_degenerate_component_is_left_unscaled():
    """A turn about z only: the x and y components of the start's rotation vector are 0 and must not be
    scaled."""
    t = np.linspace(0, 1, 101)
    s = 10 * t**3 - 15 * t**4 + 6 * t**5
    r = np.stack([0.05 * np.sin(np.pi * s), 0.0 * s, 1.0 * s], axis=1)
    Q = qexp(0.5 * r)
    m = qd.fit(t, Q, ManifoldFormulation(scaling="diagonal"))
    assert m.scaled.tolist() == [False, False, True]
    assert np.all(np.isfinite(m.weights)) and np.abs(m.weights).max() < 1e4
    tr = qd.rollout(m)
    assert qangle(tr.q[: len(Q)], Q).max() < 1e-4


def test_model_dict_round_trip_regenerates_bit_for_bit():
    import json

    t, Q = demo(seed=4)
    m = qd.fit(t, Q, ManifoldFormulation(scaling="diagonal", n_basis=20))
    m2 = qd.QuaternionDMP.from_dict(json.loads(json.dumps(m.to_dict())))
    a, b = qd.rollout(m, settle=False), qd.rollout(m2, settle=False)
    assert np.array_equal(a.q, b.q)
    assert m2.formulation == m.formulation
    with pytest.raises(ValueError, match="older dmpctl"):
        qd.QuaternionDMP.from_dict(
            {"kind": "quaternion", "q0": [1, 0, 0, 0], "g": [1, 0, 0, 0], "weights": []}
        )


def test_not_settled_is_an_error():
    t, Q = demo(seed=5)
    # a tolerance of 1e-12 of the range cannot be met within 0.01 tau
    m = qd.fit(t, Q, ManifoldFormulation(settle_rel=1e-12, settle_max_tail=0.01))
    with pytest.raises(NotSettledError, match="DOF"):
        qd.rollout(m)


def test_bad_input_is_refused():
    t, Q = demo(seed=6)
    with pytest.raises(ValueError, match="norm"):
        qd.fit(t, Q * 1.1)
    with pytest.raises(ValueError, match="increase"):
        qd.fit(t[::-1], Q)
    assert qconj(np.array([1.0, 2.0, 3.0, 4.0])).tolist() == [1.0, -2.0, -3.0, -4.0]


def test_online_steps_equal_the_rollout():
    t, Q = demo(seed=8, T=1.0)
    m = qd.fit(t, Q, ManifoldFormulation(scaling="diagonal"))
    g = qmul(qexp(np.array([0.1, 0.0, -0.2])), m.g)
    tr = qd.rollout(m, g=g, settle=False)
    s = qd.initial_state(m, g=g)
    out, omega = [], []
    for _ in range(len(tr.t)):
        q, w = qd.orientation_of(s, g)
        out.append(q)
        omega.append(w)
        s = qd.step(m, s)
    assert qangle(np.array(out), tr.q).max() < 1e-12
    assert np.abs(np.array(omega) - tr.omega).max() < 1e-12


def test_slowdown_freezes_the_phase_and_a_world_coupling_turns_the_tool():
    t, Q = demo(seed=9, T=1.0)
    m = qd.fit(t, Q)
    s = qd.initial_state(m)
    for _ in range(20):
        s = qd.step(m, s, slowdown=1e6)
    # 0.2 s at a million-fold slowdown: x moves by alpha_x * 0.2 / 1e6
    assert 1.0 - s.x == pytest.approx(m.formulation.alpha_x * 0.2 / (m.tau * (1 + 1e6)), rel=1e-6)
    # A constant world-frame coupling c_ω held at the goal moves the rest point until the attractor balances
    # it: the chart's equilibrium, the rotation R_gᵀ c/(αz βz) in the goal's frame.
    c = np.array([0.0, 0.0, 5.0])
    s = qd.initial_state(m, q0=m.g)
    for _ in range(2000):
        s = qd.step(m, s, coupling=qd.world_coupling(s, m.g, c))
    fm = m.formulation
    np.testing.assert_allclose(
        qd.left_jacobian(s.y) @ s.y, quat_to_matrix(m.g).T @ c / (fm.alpha_z * fm.beta_z), atol=1e-9
    )


def test_constant_orientation_stays_constant():
    """The thesis's tool points straight down throughout: a still orientation must be reproduced exactly."""
    t = np.linspace(0.0, 1.0, 101)
    q = np.array([0.0, 1.0, 0.0, 0.0])  # rotation pi about base x (scenario.TOOL_DOWN)
    noise = np.random.default_rng(15).normal(0.0, 1e-5, (101, 4))  # max 7e-5 rad
    m = qd.fit(t, qnormalize(q + noise), ManifoldFormulation(scaling="diagonal"))
    assert not m.scaled.any()
    tr = qd.rollout(m, q0=q, g=q)
    # the fitted forcing reproduces the recorded noise (the trajectory fit follows it to within its size)
    assert qangle(tr.q, q).max() < 1e-4
    assert qangle(tr.q[-1], q) <= end_angle(m)
