"""The uncertainty input model: conventions and draw statistics.

Statistical tolerances: with n draws, a sample variance has relative standard error
sqrt(2/n); tests allow 5 standard errors (a false failure ~ 1e-6 per check) and use
fixed seeds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core import uncertainty as unc

N = 20_000
REL = 5.0 * math.sqrt(2.0 / N)  # 5 standard errors of a variance


def _log(q: np.ndarray) -> np.ndarray:
    """Rotation vector of unit quaternions (small angles, w > 0)."""
    q = np.where(q[:, 3:4] < 0, -q, q)
    s = np.linalg.norm(q[:, :3], axis=1)
    angle = 2.0 * np.arctan2(s, q[:, 3])
    return q[:, :3] * (angle / np.where(s > 0, s, 1.0))[:, None]


def test_attitude_error_is_body_frame_right_multiplied() -> None:
    q0 = quat.normalize(np.array([0.3, -0.2, 0.5, 0.8]))
    dtheta = np.array([[0.01, -0.02, 0.03]])
    q = unc.apply_attitude(q0, dtheta)[0]
    # q_true = q0 (x) Exp(dtheta): C_true = C0 @ C(Exp(dtheta)), a body-frame error
    expected = quat.to_matrix(q0) @ quat.to_matrix(quat.from_rotation_vector(dtheta[0]))
    assert np.allclose(quat.to_matrix(q), expected, atol=1e-14)


def test_attitude_draws_have_the_covariance() -> None:
    rng = np.random.default_rng(1)
    a = np.array([[1.0, 0.3, 0.0], [0.3, 2.0, -0.4], [0.0, -0.4, 0.5]]) * 1e-4
    q0 = quat.normalize(np.array([0.1, 0.2, -0.3, 0.9]))
    q = unc.draw_attitude(rng, q0, a, N)
    d = _log(quat.multiply(quat.conjugate(q0), q))
    cov = np.cov(d.T)
    scale = np.sqrt(np.outer(np.diag(a), np.diag(a)))
    assert np.all(np.abs(cov - a) <= REL * scale)


def test_rate_draws_have_the_covariance_and_mean() -> None:
    rng = np.random.default_rng(2)
    c = np.diag([1e-6, 4e-6, 9e-6])
    w = unc.draw_rates(rng, [0.0, 0.0, 1.0], c, N)
    assert np.all(np.abs(np.cov(w.T) - c) <= REL * np.sqrt(np.outer(np.diag(c), np.diag(c))))
    assert np.all(np.abs(w.mean(axis=0) - [0, 0, 1]) <= 5 * np.sqrt(np.diag(c) / N))


def test_torque_magnitude_and_direction() -> None:
    rng = np.random.default_rng(3)
    nominal = np.array([3.0, -4.0, 1.0])
    stddev = unc.TorqueStddev(magnitude=0.03, direction=0.02)
    t = unc.draw_torque(rng, nominal, stddev, N)
    e = np.linalg.norm(t, axis=1) / np.linalg.norm(nominal) - 1.0
    assert abs(np.std(e) / 0.03 - 1.0) <= REL
    angle = np.arccos(np.clip(t @ nominal / (np.linalg.norm(t, axis=1)
                                             * np.linalg.norm(nominal)), -1, 1))
    # two independent perpendicular components, each 1-sigma 0.02: E[angle^2] = 2 sigma^2
    assert abs(np.mean(angle**2) / (2 * 0.02**2) - 1.0) <= REL
    u1, u2 = unc.perpendicular_basis(nominal)
    assert abs(u1 @ nominal) < 1e-12 and abs(u2 @ nominal) < 1e-12 and abs(u1 @ u2) < 1e-12


def test_zero_torque_stays_zero() -> None:
    out = unc.apply_torque([0.0, 0.0, 0.0], magnitude=np.array([0.5, -0.2]),
                           direction=np.array([[0.1, 0.2], [0.3, -0.1]]))
    assert np.all(out == 0.0)


def test_inertia_relative_keeps_principal_axes() -> None:
    axes = quat.to_matrix(quat.normalize(np.array([0.2, 0.1, -0.3, 0.9])))
    tensor = axes @ np.diag([100.0, 150.0, 185.0]) @ axes.T
    e = np.array([[0.01, -0.02, 0.03]])
    out = unc.apply_inertia(tensor, relative=e)[0]
    moments, _ = unc.principal_decomposition(tensor)
    assert np.allclose(np.linalg.eigvalsh(out), np.sort(moments * (1 + e[0])), rtol=1e-12)
    assert np.allclose(out @ axes[:, 2], axes[:, 2] * 185.0 * 1.03, rtol=1e-10)


def test_inertia_absolute_as_given_order() -> None:
    out = unc.draw_inertia(np.random.default_rng(4), [185.0, 100.0, 150.0], [1.0, 2.0, 3.0],
                           N, relative=False)
    assert out.shape == (N, 3)
    assert np.all(np.abs(out.std(axis=0) / [1.0, 2.0, 3.0] - 1.0) <= REL)
    assert np.all(np.abs(out.mean(axis=0) - [185.0, 100.0, 150.0]) <= 5 * np.array(
        [1.0, 2.0, 3.0]) / math.sqrt(N))


@pytest.mark.parametrize("kwargs, words", [
    ({"inertia_stddev": [-1.0, 1.0, 1.0]}, "inertia_stddev"),
    ({"inertia_stddev": [1.0, 1.0]}, "inertia_stddev"),
    ({"omega0_covariance": [[1, 2, 0], [0, 1, 0], [0, 0, 1]]}, "symmetric"),
    ({"q0_covariance": -np.eye(3)}, "semi-definite"),
    # positive leading minors but indefinite (det < 0), and a negative last eigenvalue
    ({"omega0_covariance": [[1.0, 0.0, 0.0], [0.0, 1.0, 2.0], [0.0, 2.0, 1.0]]},
     "semi-definite"),
    ({"q0_covariance": np.diag([1.0, 1.0, -1e-6])}, "semi-definite"),
    ({"q0_covariance": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, math.nan]]}, "finite"),
    ({"torque_stddev": (-0.1, 0.0)}, "torque_stddev.magnitude"),
    ({"torque_stddev": 0.1}, "pair"),
])
def test_bad_inputs_name_the_argument(kwargs: dict[str, object], words: str) -> None:
    with pytest.raises(unc.UncertaintyError, match=words):
        unc.UncertaintyModel.build(**kwargs)  # type: ignore[arg-type]


def test_semi_definite_and_definite_covariances_are_taken() -> None:
    """Positive definite (decided by the leading minors), semi-definite and within the
    tolerance of it (decided by the eigenvalues): accepted, symmetrised."""
    for matrix in (np.diag([1e-8, 2e-8, 3e-8]), np.diag([1e-8, 0.0, 2e-8]),
                   np.diag([1.0, 1.0, -1e-12]), np.zeros((3, 3)),
                   [[2.0, 1.0, 0.0], [1.0, 2.0, 1.0], [0.0, 1.0, 2.0]]):
        model = unc.UncertaintyModel.build(omega0_covariance=matrix)
        assert model.omega0_covariance is not None
        np.testing.assert_array_equal(model.omega0_covariance, np.asarray(matrix))


def test_build_single_number_is_relative() -> None:
    model = unc.UncertaintyModel.build(inertia_stddev=0.02, torque_stddev=(0.03, 0.0175))
    assert model.inertia_relative and model.torque_stddev == unc.TorqueStddev(0.03, 0.0175)


def test_torque_columns_are_apply_torque_linearised() -> None:
    """torque_columns: the first-order change of apply_torque per 1-sigma (central
    differences at 1e-6: truncation ~1e-12 relative), none for a zero torque."""
    torque = np.array([0.02, -0.05, 0.01])
    stddev = unc.TorqueStddev(0.03, 0.02)
    columns = unc.torque_columns(torque, stddev)
    h = 1e-6
    for column, (magnitude, direction, sigma) in zip(columns, (
            ([h], None, 0.03), (None, [[h, 0.0]], 0.02), (None, [[0.0, h]], 0.02)),
            strict=True):
        plus = unc.apply_torque(torque, magnitude=None if magnitude is None else magnitude,
                                direction=None if direction is None else direction)[0]
        minus = unc.apply_torque(
            torque, magnitude=None if magnitude is None else -np.asarray(magnitude),
            direction=None if direction is None else -np.asarray(direction))[0]
        assert np.allclose(column, sigma * (plus - minus) / (2 * h), rtol=1e-8, atol=0)
    assert unc.torque_columns(np.zeros(3), stddev).shape == (0, 3)
    assert unc.torque_columns(torque, unc.TorqueStddev(0.03, 0.0)).shape == (1, 3)
