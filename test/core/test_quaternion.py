"""Hamilton quaternion helpers, (x, y, z, w)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from attitude_predictor.core import quaternion as q


def _random(n: int, seed: int = 0) -> np.ndarray:
    return q.normalize(np.random.default_rng(seed).normal(size=(n, 4)))


def test_product_matches_matrix_composition() -> None:
    a, b = _random(2)
    np.testing.assert_allclose(q.to_matrix(q.multiply(a, b)), q.to_matrix(a) @ q.to_matrix(b),
                               atol=1e-14)


def test_rotation_about_z() -> None:
    r = q.from_rotation_vector([0, 0, math.pi / 2])
    np.testing.assert_allclose(q.rotate(r, [1, 0, 0]), [0, 1, 0], atol=1e-15)


@pytest.mark.parametrize("seed", range(4))
def test_matrix_round_trip(seed: int) -> None:
    a = _random(1, seed)[0]
    b = q.from_matrix(q.to_matrix(a))
    assert q.angle_between(a, b) < 1e-7  # angle via arctan2: exact to ~1e-8 near 0


def test_angle_between_and_slerp() -> None:
    a = np.array([0, 0, 0, 1.0])
    b = q.from_rotation_vector([0.3, 0, 0])
    assert q.angle_between(a, b) == pytest.approx(0.3)
    mid = q.slerp(a, b, 0.5)
    assert q.angle_between(a, mid) == pytest.approx(0.15)
    np.testing.assert_allclose(q.slerp(a, b, 1.0), b, atol=1e-15)


@pytest.mark.parametrize(("value", "match"), [
    ((0, 0, 0, 0), "unit quaternion"),
    ((0, 0, 1), "4 components"),
    ((0, 0, math.nan, 1), "non-finite"),
])
def test_as_unit_errors(value: tuple[float, ...], match: str) -> None:
    with pytest.raises(q.QuaternionError, match=match):
        q.as_unit(value)


def test_normalize_zero_raises() -> None:
    with pytest.raises(q.QuaternionError):
        q.normalize([0, 0, 0, 0])
