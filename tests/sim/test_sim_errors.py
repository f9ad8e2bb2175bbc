"""Error sources: seeded and reproducible, zero when disabled, and the kinematics they build is right."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers.sim import nominal_scene, pin_model, pin_tool0_in_base

from dmpctl import scenario
from dmpctl.sim import scene as S
from dmpctl.sim.errors import CHAIN_BODIES, SimErrors

#: Joint axes of the UR5 URDF (``<axis xyz>``), chain order.
_AXES = ("z", "y", "y", "y", "z", "y")


def _perturbed_pinocchio(model: pin.Model, errors: SimErrors) -> pin.Model:
    """A second construction of the true robot: the nominal Pinocchio model with the joint origins moved
    by the body offsets and turned about the joint axes by the zero offsets."""
    true = model.copy()
    offsets = errors.body_offsets() if errors.link_mm > 0 else {}
    zeros = errors.joint_offsets() if errors.joint_offset_deg > 0 else np.zeros(6)
    for i, jname in enumerate(scenario.UR_JOINTS):
        jid = true.getJointId(jname)
        placement = true.jointPlacements[jid]
        child = CHAIN_BODIES[i]
        if child in offsets:
            placement.translation = placement.translation + offsets[child]
        placement.rotation = placement.rotation @ pin.utils.rotate(_AXES[i], zeros[i])
        true.jointPlacements[jid] = placement
    if "tool0" in offsets:
        fid = true.getFrameId("tool0")
        frame = true.frames[fid]
        frame.placement.translation = frame.placement.translation + offsets["tool0"]
        true.frames[fid] = frame
    return true


def test_true_kinematics_equals_a_perturbed_pinocchio_model() -> None:
    errors = SimErrors(5)
    sc = S.Scene(errors)
    true_pin = _perturbed_pinocchio(pin_model(), errors)
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, 6)
        sc.set_joints(q)
        p, R = sc.tool0_pose_base()
        ref = pin_tool0_in_base(true_pin, q)
        assert np.abs(p - ref.translation).max() < 1e-9
        assert np.abs(R - ref.rotation).max() < 1e-9
        nominal = pin_tool0_in_base(pin_model(), q)
        assert np.linalg.norm(p - nominal.translation) > 1e-3  # and it is not the nominal robot


def test_joint_zero_offset_reads_q_while_standing_at_q_plus_delta() -> None:
    errors = SimErrors(2, link_mm=0.0, joint_offset_deg=0.3)
    sc = S.Scene(errors)
    delta = errors.joint_offsets()
    q = S.Q_REF + 0.1
    sc.set_joints(q)
    p, R = sc.tool0_pose_base()
    ref = pin_tool0_in_base(pin_model(), q + delta)
    assert np.abs(p - ref.translation).max() < 1e-9 and np.abs(R - ref.rotation).max() < 1e-9


def test_magnitudes_and_reproducibility() -> None:
    e = SimErrors(9, link_mm=1.5, joint_offset_deg=0.25, hole_estimate_mm=0.3)
    offsets = e.body_offsets()
    assert set(offsets) == set(CHAIN_BODIES)
    for v in offsets.values():
        assert abs(np.linalg.norm(v) - 1.5e-3) < 1e-15
    assert 0.0 < np.abs(e.joint_offsets()).max() < 4 * np.deg2rad(0.25)
    hole = np.array([0.03, -0.45, 0.05])
    h = e.hole_offset(hole)
    assert h[2] == 0.0 and abs(np.linalg.norm(h) - 0.3e-3) < 1e-15
    # same seed, same robot — whatever was asked before; another seed, another robot
    again = SimErrors(9, link_mm=1.5, joint_offset_deg=0.25, hole_estimate_mm=0.3)
    other_hole = again.hole_offset(np.array([0.1, -0.4, 0.05]))
    assert np.array_equal(again.hole_offset(hole), h)
    assert not np.allclose(other_hole, h)
    assert all(np.array_equal(again.body_offsets()[k], v) for k, v in offsets.items())
    assert np.array_equal(again.joint_offsets(), e.joint_offsets())
    s1, s2 = S.Scene(e), S.Scene(again)
    assert np.array_equal(s1.model.body_pos, s2.model.body_pos)
    assert np.array_equal(s1.model.body_quat, s2.model.body_quat)
    s3 = S.Scene(SimErrors(10, link_mm=1.5, joint_offset_deg=0.25))
    assert not np.allclose(s1.model.body_pos, s3.model.body_pos)
    # the true hole sits at the offset
    assert np.array_equal(s1.set_hole(hole), hole + h)


def test_joint_zeros_are_drawn_so_robots_differ_in_the_size_of_their_error() -> None:
    """Gaussian joint-zero offsets (σ = joint_offset_deg), not ±σ: over 10 robots the tool's orientation
    error at the reference pose takes 10 different sizes (with ±0.7°, 9 of 10 robots shared 0.99°)."""
    angles = []
    for seed in range(10):
        sc = S.Scene(SimErrors(seed))
        sc.set_joints(S.Q_REF)
        _, R_true = sc.tool0_pose_base()
        R_nom = pin_tool0_in_base(pin_model(), S.Q_REF).rotation
        angles.append(np.degrees(np.arccos(np.clip((np.trace(R_nom.T @ R_true) - 1) / 2, -1, 1))))
    assert len(set(np.round(angles, 2))) == 10 and np.ptp(angles) > 0.3, angles
    pooled = np.concatenate([np.degrees(SimErrors(seed).joint_offsets()) for seed in range(300)])
    assert abs(pooled.std() - 0.7) < 0.05 and abs(pooled.mean()) < 0.06  # σ 0.7°, n = 1800


def test_scaled_errors_keep_the_directions() -> None:
    e = SimErrors(7)
    twice, none = e.scaled(2.0), e.scaled(0.0)
    assert all(np.allclose(twice.body_offsets()[k], 2 * v, rtol=1e-15) for k, v in e.body_offsets().items())
    assert np.allclose(twice.joint_offsets(), 2 * e.joint_offsets(), rtol=1e-15)
    hole = np.array([0.03, -0.45, 0.05])
    assert np.allclose(twice.hole_offset(hole), 2 * e.hole_offset(hole), rtol=1e-15)
    assert twice.force_noise_n == e.force_noise_n  # the sensor is not part of the calibration
    assert not none.kinematic and not none.hole_offset(hole).any()
    with pytest.raises(ValueError, match="scale"):
        e.scaled(-1.0)


def test_disabled_errors_are_exactly_zero() -> None:
    none = SimErrors.none(seed=4)
    assert not none.kinematic
    assert all(np.array_equal(v, np.zeros(3)) for v in none.body_offsets().values())
    assert np.array_equal(none.joint_offsets(), np.zeros(6))
    assert np.array_equal(none.hole_offset(np.array([0.1, -0.5, 0.05])), np.zeros(3))
    ideal, default = S.Scene(none), S.Scene()
    assert np.array_equal(ideal.model.body_pos, default.model.body_pos)
    assert np.array_equal(ideal.model.body_quat, default.model.body_quat)


def test_invalid_magnitudes_are_refused() -> None:
    with pytest.raises(ValueError, match="link_mm"):
        SimErrors(link_mm=-1.0)
    with pytest.raises(ValueError, match="force_noise_n"):
        SimErrors(force_noise_n=float("nan"))
    with pytest.raises(ValueError, match="seed"):
        SimErrors(seed=-3)


def test_generalisation_error_grows_with_distance_from_the_taught_hole() -> None:
    """The thesis's mechanism with the default errors (seed 0).

    The demonstration ends in the true hole (true IK); converted with the nominal model, its goal is off by
    millimetres, yet replaying it is exact. Nominal IK for holes Δ away lands off by an error that grows with
    |Δ|: below the 0.9 mm clearance at 30 mm, in the jamming range (> 1.5 mm) somewhere at 150 mm.
    """
    true = S.Scene(SimErrors(0, hole_estimate_mm=0.0))
    goal_true = scenario.TAUGHT_GOAL
    q_demo = S.solve_tip_ik(true, goal_true)
    nominal_scene().set_joints(q_demo)
    goal_nom, R_nom = nominal_scene().site_pose_base(nominal_scene().ids.tip_site)
    assert np.linalg.norm(goal_nom - goal_true) > 3e-3  # the absolute error is large …
    lateral = {}
    for radius in (0.0, 0.03, 0.09, 0.15):
        errs = []
        for a in np.arange(8) * np.pi / 4:
            d = radius * np.array([np.cos(a), np.sin(a), 0.0])
            q = S.solve_tip_ik(nominal_scene(), goal_nom + d, R_nom, q_seed=q_demo)
            true.set_joints(q)
            errs.append(np.linalg.norm((true.peg_tip_base() - (goal_true + d))[:2]))
        lateral[radius] = np.array(errs)
    assert lateral[0.0].max() < 1e-9  # … but cancels at the taught hole
    assert lateral[0.03].max() < 0.9e-3
    assert lateral[0.15].max() > 1.5e-3
    means = [lateral[r].mean() for r in (0.03, 0.09, 0.15)]
    assert means[0] < means[1] < means[2] and means[2] > 3.5 * means[0]  # roughly linear growth
