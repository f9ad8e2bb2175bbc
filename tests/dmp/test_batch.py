"""Batch generation (dmp/batch.py): one integration for many goals equals single rollouts, and its memory options agree."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.dmp_demos import (
    bump_demo,
    criterion,
    peg_demo,
    realistic_model,
)

from dmpctl.dmp import (
    Formulation,
    batch_rollout,
    fit,
    iter_batch_rollout,
    linear_response,
    rollout,
)


@pytest.fixture(scope="module")
def model():
    return realistic_model()


def test_batch_equals_single_rollouts():
    t, y = bump_demo()
    y = np.column_stack([y, peg_demo(4, duration=5.0)[1][:, :2]])
    m = fit(t, y, Formulation(scaling="g-y0"))
    assert m.dof_scaling == ["g-y0", "none", "none", "g-y0", "g-y0"]
    rng = np.random.default_rng(7)
    y0s = m.y0 + rng.normal(0, 0.1, (6, 5))
    gs = m.g + rng.normal(0, 0.3, (6, 5))
    tb, yb, ydb = batch_rollout(m, y0s, gs)
    assert yb.shape == (6, len(tb), 5)
    for k in range(6):
        single = rollout(m, y0s[k], gs[k], n_steps=len(tb) - 1)
        assert np.max(np.abs(yb[k] - single.y)) <= 1e-12
        assert np.max(np.abs(ydb[k] - single.yd)) <= 1e-12
        own = rollout(m, y0s[k], gs[k])  # settles on its own no later than the batch's worst case
        assert own.settled_at <= tb[-1] + 1e-12
        tol, vtol = criterion(m, y0s[k], gs[k])
        assert np.all(np.abs(yb[k, -1] - gs[k]) <= tol)
        assert np.all(np.abs(ydb[k, -1]) <= vtol)


def test_batch_memory_options_agree(model):
    rng = np.random.default_rng(1)
    gs = model.g + rng.normal(0, 0.05, (7, 6))
    y0s = np.repeat(model.y0[None], 7, 0)
    t, y64, yd64 = batch_rollout(model, y0s, gs)
    _, y32, _ = batch_rollout(model, y0s, gs, dtype=np.float32)
    assert y32.dtype == np.float32
    np.testing.assert_allclose(y32, y64, rtol=1e-6, atol=1e-6)
    t2, chunks = iter_batch_rollout(model, y0s, gs, chunk=3)
    np.testing.assert_array_equal(t2, t)
    parts = list(chunks)
    assert [p[0] for p in parts] == [slice(0, 3), slice(3, 6), slice(6, 7)]
    np.testing.assert_array_equal(np.concatenate([p[1] for p in parts]), y64)
    resp = linear_response(model, settle_for=np.max(np.abs(gs - y0s), axis=0))
    np.testing.assert_array_equal(resp.t, t)
    y1, _ = resp.evaluate(y0s[2:3], gs[2:3])
    np.testing.assert_array_equal(y1[0], y64[2])
