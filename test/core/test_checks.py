"""The small arrays' checks in plain floats (core/checks.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from attitude_predictor.core.checks import all_finite, largest_asymmetry


@pytest.mark.parametrize("points", [1, 101])
def test_all_finite_finds_a_non_finite_number_in_few_and_many(points: int) -> None:
    """Both ways of the check (plain floats for a few numbers, one numpy reduction for
    many) find one NaN or inf anywhere, and pass finite numbers."""
    arrays = [np.ones((points, 3)), np.ones((points, 4)), np.ones(points), np.ones(3)]
    assert all_finite(arrays)
    for k in range(len(arrays)):
        for bad in (math.nan, math.inf, -math.inf):
            broken = [a.copy() for a in arrays]
            broken[k].reshape(-1)[-1] = bad
            assert not all_finite(broken)


def test_largest_asymmetry_is_the_largest_entry_of_m_minus_its_transpose() -> None:
    rng = np.random.default_rng(3)
    for _ in range(100):
        m = rng.normal(size=(3, 3))
        assert largest_asymmetry(m.ravel().tolist()) == float(np.max(np.abs(m - m.T)))
