"""Online stepping (dmp/online.py): tick by tick equals the rollout, with and without hooks."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.dmp_demos import (
    closed_form,
    realistic_model,
    unforced_model,
)

from dmpctl.dmp import (
    initial_state,
    rollout,
    step,
)


@pytest.fixture(scope="module")
def model():
    return realistic_model()


def test_unforced_rollout_with_hooks_and_online_steps_is_the_closed_form():
    m = unforced_model(tau=3.0, dt=0.01)
    y0, g = np.array([0.3, -1.0, 2.0]), np.array([1.0, 0.5, -0.5])
    y, _ = closed_form(0.01 * np.arange(601), y0, g, 3.0, m.formulation)
    r = rollout(m, y0, g, n_steps=600, phase_slowdown=lambda t, y, yd: 0.0)
    assert np.max(np.abs(r.y - y)) <= 1e-12
    s = initial_state(m, y0, g)
    for _ in range(600):
        s = step(m, s)
    assert np.max(np.abs(s.y - y[-1])) <= 1e-12


def test_online_steps_equal_the_rollout(model):
    r = rollout(model, g=model.g + 0.05, settle=False)
    s = initial_state(model, g=model.g + 0.05)
    ys = [s.y]
    for _ in range(len(r.t) - 1):
        s = step(model, s)
        ys.append(s.y)
    assert np.max(np.abs(np.array(ys) - r.y)) <= 1e-12
    assert s.t == pytest.approx(model.tau)
    assert s.x == pytest.approx(np.exp(-model.formulation.alpha_x), rel=1e-12)


def test_rollout_hooks_match_online_steps_with_a_slowdown(model):
    """A slowdown that depends on the state: the rollout's hook path is the online loop, tick for tick."""

    def slow(t, y, yd):
        return 2.0 if 2.0 < t < 3.0 else 0.0

    r = rollout(model, phase_slowdown=slow, settle=False)
    # ~100 ticks (2 < t < 3, up to rounding of t) advance the phase at a third of its rate: 2/3 s lost
    assert r.t_end == pytest.approx(model.tau + 0.67, abs=0.011)
    s = initial_state(model)
    for k in range(len(r.t) - 1):
        s = step(model, s, slowdown=slow(s.t, s.y, s.yd))
        assert np.array_equal(s.y, r.y[k + 1])
