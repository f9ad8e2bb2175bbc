"""Fixtures shared by the discrete-DMP tests."""

from __future__ import annotations

import pytest
from dmp_demos import realistic_model


@pytest.fixture(scope="module")
def model():
    """The DMP fitted to a realistic peg-in-hole demonstration (``dmp_demos.realistic_model``, cached)."""
    return realistic_model()
