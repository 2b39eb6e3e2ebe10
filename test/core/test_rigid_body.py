"""Inertia validation, principal frame, spin axis and frame mapping."""

from __future__ import annotations

import math

import numpy as np
import pytest

from attitude_predictor.core.quaternion import multiply, normalize, rotate, to_matrix
from attitude_predictor.core.rigid_body import InertiaError, RigidBody


@pytest.mark.parametrize(("inertia", "condition"), [
    ((100, 120, 0), "positive definite"),
    ((100, -120, 150), "positive definite"),
    ((100, 120, 221), "triangle inequality"),
    ((1, 2), "3 principal moments"),
    ([[1, 0, 0], [0, 1, 0]], "3 principal moments"),
    ((100, math.inf, 150), "finite"),
    ([[100, 1, 0], [0, 120, 0], [0, 0, 150]], "symmetric"),
    ("abc", "numbers"),
    ((0, 0, 0), "positive definite"),
])
def test_invalid_inertia_names_the_condition(inertia: object, condition: str) -> None:
    with pytest.raises(InertiaError, match=condition):
        RigidBody.from_inertia(inertia)  # type: ignore[arg-type]


def test_thin_disc_is_valid() -> None:
    body = RigidBody.from_inertia((100, 100, 200))  # Iz = Ix + Iy exactly
    np.testing.assert_allclose(body.moments, [100, 100, 200])


@pytest.mark.parametrize("form", ["moments", "tensor", "flat"])
def test_integer_inputs_and_forms(form: str) -> None:
    data = {"moments": [100, 120, 150], "tensor": np.diag([100, 120, 150]).tolist(),
            "flat": np.diag([100, 120, 150]).ravel().tolist()}[form]
    body = RigidBody.from_inertia(data)
    np.testing.assert_allclose(body.moments, [100, 120, 150])
    assert np.linalg.det(body.axes) == pytest.approx(1.0)


def test_principal_frame_of_rotated_tensor() -> None:
    c = to_matrix(normalize([0.3, -0.4, 0.1, 0.8]))
    body = RigidBody.from_inertia(c @ np.diag([100.0, 120.0, 150.0]) @ c.T)
    np.testing.assert_allclose(body.moments, [100, 120, 150], rtol=1e-12)
    np.testing.assert_allclose(np.abs(body.axes.T @ c), np.eye(3), atol=1e-10)


@pytest.mark.parametrize(("moments", "spin", "kind"), [
    ((100, 120, 150), (0, 0, 1), "major"),
    ((100, 120, 150), (1, 0, 0), "minor"),
    ((100, 120, 150), (0, 1, 0), "intermediate"),
    ((100, 100, 150), (0, 0, 1), "major"),
    ((100, 150, 150), (0, 0, 1), "degenerate"),
])
def test_spin_kind(moments: tuple[int, int, int], spin: tuple[int, int, int], kind: str) -> None:
    body = RigidBody.from_inertia(moments)
    frame = body.frame_for(np.array(spin, dtype=float))
    assert frame.spin_kind == kind
    assert frame.moments[1] >= frame.moments[0]  # Iy >= Ix


def test_spin_axis_auto_and_named() -> None:
    body = RigidBody.from_inertia((100, 120, 150))
    w = np.array([0.2, 0.1, 1.0])
    assert body.spin_index(w) == 2
    assert body.spin_index(w, "x") == 0
    with pytest.raises(ValueError, match="spin_axis"):
        body.spin_index(w, "q")


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_frame_mapping_round_trip_and_positive_spin(sign: float) -> None:
    c = to_matrix(normalize([0.3, -0.4, 0.1, 0.8]))
    body = RigidBody.from_inertia(c @ np.diag([100.0, 120.0, 150.0]) @ c.T)
    w_body = c @ np.array([0.02, -0.01, sign])
    frame = body.frame_for(w_body)
    w_paper = frame.vector_to_paper(w_body)
    assert w_paper[2] == pytest.approx(1.0)
    np.testing.assert_allclose(frame.vector_from_paper(w_paper), w_body, atol=1e-14)
    assert np.linalg.det(frame.matrix) == pytest.approx(1.0)
    q_body = normalize([0.1, 0.2, 0.3, 0.9])
    q_paper = frame.quaternion_to_paper(q_body)
    np.testing.assert_allclose(frame.quaternion_from_paper(q_paper), q_body, atol=1e-14)
    # the same inertial vector either way: R(q_body) w_body == R(q_paper) w_paper
    np.testing.assert_allclose(rotate(q_body, w_body), rotate(q_paper, w_paper), atol=1e-14)
    np.testing.assert_allclose(multiply(q_paper, [0, 0, 0, 1]), q_paper)


def test_angular_acceleration_euler_equations() -> None:
    body = RigidBody.from_inertia((100.0, 120.0, 150.0))
    w = np.array([0.1, -0.2, 1.0])
    torque = np.array([1.0, 2.0, 3.0])
    expected = np.array([(1.0 - (150 - 120) * w[1] * w[2]) / 100,
                         (2.0 - (100 - 150) * w[2] * w[0]) / 120,
                         (3.0 - (120 - 100) * w[0] * w[1]) / 150])
    np.testing.assert_allclose(body.angular_acceleration(w, torque), expected, rtol=1e-14)


@pytest.mark.parametrize("moments", [(100.0, 150.0, 185.42), (1.2, 1.1, 0.6),
                                     (20.0, 30.0, 30.001)])
def test_the_nutation_ratio_is_eq_3s_k_for_either_transverse_order(
        moments: tuple[float, float, float]) -> None:
    from attitude_predictor.core.dynamics import nutation_period, nutation_ratio
    from attitude_predictor.core.series.perturbation import body_constants

    ix, iy, iz = moments
    low, high = sorted((ix, iy))
    expected = body_constants(low, high, iz).big_k  # the paper's frame: Iy >= Ix
    assert nutation_ratio(ix, iy, iz) == pytest.approx(expected, rel=1e-15)
    assert nutation_ratio(iy, ix, iz) == pytest.approx(expected, rel=1e-15)
    batch = nutation_ratio(np.array([ix, iy]), np.array([iy, ix]), np.array([iz, iz]))
    np.testing.assert_allclose(batch, [expected, expected], rtol=1e-15)
    assert nutation_period(expected, 2.0) == pytest.approx(math.pi / expected, rel=1e-15)
