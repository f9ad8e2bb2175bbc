"""The formulation and the model (dmp/formulation.py): per-DOF scaling and its degenerate cases, the JSON round trip, validation."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from helpers.dmp_demos import (
    bump_demo,
    realistic_model,
    unforced_model,
)

from dmpctl.dmp import (
    DMPError,
    DMPModel,
    Formulation,
    batch_rollout,
    choose_scaling,
    fit,
    forcing_scale,
    noise_level,
    rollout,
)


@pytest.fixture(scope="module")
def model():
    return realistic_model()


def test_start_equals_goal_falls_back_to_unscaled_and_is_reproduced():
    t, y = bump_demo()
    assert y[0, 1] == 0.0 and y[-1, 1] == 0.0
    m = fit(t, y)
    assert m.dof_scaling == ["g-y0", "none", "none"]
    np.testing.assert_array_equal(m.g, y[-1])  # never nudged
    r = rollout(m, settle=False)
    err = np.sqrt(np.mean((r.y - y) ** 2, axis=0))
    assert err[1] <= 1e-3  # N, of an 8 N bump (measured 1.2e-4)
    assert err[2] <= 1e-12  # the constant DOF stays put
    assert np.all(np.abs(m.weights[2]) <= 1e-12)
    # moderate weights: what the bump needs unscaled, not a division by ~0
    assert np.max(np.abs(m.weights[1])) < 1e5
    # at a new goal of the moving DOF the bump keeps its absolute size
    r2 = rollout(m, g=m.g + np.array([0.2, 0.0, 0.0]), settle=False)
    np.testing.assert_allclose(r2.y[:, 1], r.y[:, 1], atol=1e-12)


def test_noisy_zero_force_is_degenerate_within_its_noise():
    """0.2 N noise on a force that starts and ends at 0 N: |g - y0| can be ~20 % of the range by chance; the
    noise bound catches it, and the noise estimate recovers sigma."""
    rng = np.random.default_rng(0)
    t, y = bump_demo()
    force = y[:, 1] / 8.0 * 1.5 + rng.normal(0, 0.2, len(t))
    force[0], force[-1] = -0.15, 0.2  # an unlucky pair of samples: 0.35 N apart
    assert abs(force[-1] - force[0]) > 0.1 * np.ptp(force)
    sigma = noise_level(force[:, None])[0]
    assert sigma == pytest.approx(0.2, rel=0.15)
    assert choose_scaling(force[:1], force[-1:], np.ptp(force, keepdims=True), Formulation(), [sigma]) == [
        "none"
    ]


def test_amplitude_scaling_is_the_demo_range_and_never_divides_by_zero():
    t, y = bump_demo()
    m = fit(t, y, Formulation(scaling="amplitude"))
    assert m.dof_scaling == ["amplitude", "amplitude", "none"]
    np.testing.assert_array_equal(m.amplitude, np.ptp(y, axis=0))
    np.testing.assert_array_equal(
        forcing_scale(m.dof_scaling, m.y0, m.g, m.amplitude), [0.3, np.ptp(y[:, 1]), 1.0]
    )
    r = rollout(m, settle=False)
    assert np.max(np.sqrt(np.mean((r.y - y) ** 2, axis=0)) / np.maximum(np.ptp(y, axis=0), 1)) <= 1e-3


def test_none_scaling_matches_amplitude_scaling_up_to_the_weights():
    """'amplitude' is 'none' with dimensionless weights: the same trajectories at any goal."""
    t, y = bump_demo()
    a = fit(t, y, Formulation(scaling="none"))
    b = fit(t, y, Formulation(scaling="amplitude"))
    g = a.g + np.array([0.1, 1.0, -0.2])
    np.testing.assert_allclose(rollout(a, g=g, settle=False).y, rollout(b, g=g, settle=False).y, atol=1e-9)


def test_json_round_trip_regenerates_bit_for_bit(model):
    text = json.dumps(model.to_dict())
    back = DMPModel.from_dict(json.loads(text))
    assert back.formulation == model.formulation
    for name in ("y0", "g", "weights", "centres", "widths", "amplitude", "settle_tol", "yd0"):
        np.testing.assert_array_equal(getattr(back, name), getattr(model, name))
    a, b = rollout(model), rollout(back)
    assert np.array_equal(a.y, b.y) and np.array_equal(a.yd, b.yd) and a.settled_at == b.settled_at
    goals = model.g + np.linspace(-0.1, 0.1, 6)[:, None]
    ya = batch_rollout(model, np.repeat(model.y0[None], 6, 0), goals)[1]
    yb = batch_rollout(back, np.repeat(model.y0[None], 6, 0), goals)[1]
    assert np.array_equal(ya, yb)


def test_a_model_from_before_per_dof_tolerances_is_refused_clearly(model):
    old = model.to_dict()
    del old["settle_tol"]
    old["formulation"] = {k: v for k, v in old["formulation"].items() if not k.startswith("settle")}
    old["formulation"].update(settle_tol=1e-5, settle_vel_tol=1e-4, settle_max_tail=2.0)
    with pytest.raises(DMPError, match="older dmpctl.*fit it again"):
        DMPModel.from_dict(old)


def test_formulation_defaults_validation_and_round_trip():
    fm = Formulation()
    assert fm.beta_z == fm.alpha_z / 4
    assert Formulation.from_dict(json.loads(json.dumps(fm.to_dict()))) == fm
    assert Formulation(alpha_z=40.0).beta_z == 10.0
    for bad in (
        {"scaling": "goal"},
        {"fit_method": "svm"},
        {"n_basis": 1},
        {"alpha_x": 0.0},
        {"settle_rel": -1},
        {"settle_noise": -1},
    ):
        with pytest.raises(ValueError):
            Formulation(**bad)
    with pytest.raises(ValueError):
        Formulation.from_dict({**fm.to_dict(), "surprise": 1})
    with pytest.raises(ValueError):
        dataclasses.replace(unforced_model(), y0=np.zeros(2))
