"""How a movement ends (dmp/settle.py): the per-DOF criterion in each DOF's own units and noise, the tail, the error."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.dmp_demos import (
    criterion,
    min_jerk,
    peg_demo,
    realistic_model,
)

from dmpctl.dmp import (
    Formulation,
    NotSettledError,
    batch_rollout,
    fit,
    rollout,
)


@pytest.fixture(scope="module")
def model():
    return realistic_model()


def test_settling_criterion(model):
    r = rollout(model, g=model.g + 0.1)
    assert r.settled_at is not None and r.settled_at >= r.t_end == pytest.approx(model.tau)
    g = model.g + 0.1
    tol, vtol = criterion(model, model.y0, g)
    assert np.all(np.abs(r.y[-1] - g) <= tol)
    assert np.all(np.abs(r.yd[-1]) <= vtol)
    if len(r.t) - 1 > round(model.tau / model.dt):  # the sample before did not qualify
        prev = np.all(np.abs(r.y[-2] - g) <= tol) and np.all(np.abs(r.yd[-2]) <= vtol)
        assert not prev


def test_settling_raises_when_the_tail_is_too_short():
    t, y = peg_demo(3, cut=1.03)
    m = fit(t, y, Formulation(settle_max_tail=0.01))
    with pytest.raises(NotSettledError):
        rollout(m, g=m.g + 0.5)
    with pytest.raises(NotSettledError):
        batch_rollout(m, m.y0[None], (m.g + 0.5)[None])


def test_the_end_of_a_movement_does_not_depend_on_the_units():
    """The same demonstration in metres and in millimetres ends at the same sample (the old criterion,
    1e-5 of any unit, let the millimetre version run on for 2 tau and then fail)."""
    t, y = peg_demo(0)
    a, b = fit(t, y), fit(t, 1000.0 * y)
    ra, rb = rollout(a, g=a.g + 0.01), rollout(b, g=b.g + 10.0)
    assert len(ra.t) == len(rb.t) and ra.settled_at <= 1.1 * a.tau
    np.testing.assert_allclose(rb.y, 1000.0 * ra.y, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(b.settle_tol, 1000.0 * a.settle_tol, rtol=1e-9)


def test_a_noisy_force_ends_within_its_noise():
    """A contact force with 0.4 N noise: the tolerance is 3 sigma (sigma recovered by the fourth-difference
    estimate), and the movement ends at tau (the old criterion, 1e-5 N, ran on for 2 tau and failed)."""
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 6.0 + 1e-9, 0.01)
    s = t / 6.0
    f = -10.0 * min_jerk((s - 0.7) / 0.25) + rng.normal(0.0, 0.4, len(t))
    m = fit(t, f[:, None])
    assert m.settle_tol[0] == pytest.approx(3 * 0.4, rel=0.15)
    r = rollout(m)
    assert r.settled_at <= 1.1 * m.tau
