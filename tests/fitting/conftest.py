"""Fixtures of the fitting tests: a small procedural light field."""

from __future__ import annotations

import pytest

from lift_nb.testing import small_procedural_lightfield


@pytest.fixture(scope="module")
def small_lf():
    """The procedural box, 48×36 pixels, 5×5 views, default pose (built once per test module)."""
    return small_procedural_lightfield(size=(48, 36), views=(5, 5))
