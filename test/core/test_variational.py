"""The variational equations (core/variational.py): the Jacobians against finite
differences of Euler's equations, the compiled linearised responses against central
differences of the numerical reference, and the step bound of its integrator."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from attitude_predictor.core import dop853_coefficients as coef
from attitude_predictor.core import dynamics, reference, variational
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core import uncertainty as unc
from attitude_predictor.core.covariance import error_rotation_vector

TENSOR = np.array([[110.0, 4.0, -2.0], [4.0, 95.0, 3.0], [-2.0, 3.0, 140.0]])
INVERSE = np.linalg.inv(TENSOR)
W0 = np.array([0.03, -0.02, 0.9])
Q0 = quat.normalize(np.array([0.1, -0.2, 0.3, 0.9]))
SCHEDULE = [(0.0, np.array([0.02, -0.01, 0.05])), (7.0, np.zeros(3)),
            (15.0, np.array([-0.01, 0.03, -0.02]))]
TIMES = np.array([0.0, 0.4, 3.0, 7.0, 11.5, 20.0, 30.0])


def _acceleration(w: np.ndarray, torque: np.ndarray) -> np.ndarray:
    return np.array(dynamics.angular_acceleration(TENSOR, INVERSE, *torque, *w))


def test_rate_jacobian_is_eq2_differentiated() -> None:
    """A(w) against central differences of eq. 2 at 1e-6 rad/s: truncation ~h^2 |w|
    (eq. 2 is quadratic: exact), rounding ~1e-16 |w|^2 / 1e-6, so 1e-8 relative."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        w, torque = rng.normal(0.0, 1.0, 3), rng.normal(0.0, 0.1, 3)
        a = np.empty((3, 3))
        variational.rate_jacobian(TENSOR, INVERSE, *w, a)
        h = 1e-6
        numeric = np.column_stack([
            (_acceleration(w + h * e, torque) - _acceleration(w - h * e, torque)) / (2 * h)
            for e in np.eye(3)])
        assert np.max(np.abs(a - numeric)) <= 1e-8 * np.max(np.abs(numeric))
        f = variational.error_matrix(w, 6, TENSOR, INVERSE)
        assert np.array_equal(f[:3, :3], a)
        assert np.array_equal(f[3:, :3], np.eye(3))
        assert np.allclose(f[3:, 3:] @ np.array([1.0, 2.0, 3.0]),
                           -np.cross(w, [1.0, 2.0, 3.0]), rtol=0, atol=1e-15)


def _truth(w0: np.ndarray, q0: np.ndarray, schedule: list[tuple[float, np.ndarray]]
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    out = reference.integrate(TENSOR, w0, q0, schedule, TIMES, rtol=1e-12, atol=1e-15)
    return out.omega, out.quaternion, out.rate_integral


def _column(initial: np.ndarray, forcing: np.ndarray, piece: int
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One column's linearised response: its rate and attitude outer products and its
    spin-angle variance at TIMES."""
    n = len(TIMES)
    covariances, extra = np.zeros((2, n, 3, 3)), np.zeros((2, n))
    axes = np.linalg.eigh(TENSOR)[1]
    spin_axis = axes[:, 2]  # the major axis: the spin here
    variational.linear_response(
        TIMES, np.array([s for s, _ in SCHEDULE]), np.array([v for _, v in SCHEDULE]),
        TENSOR, INVERSE, axes, np.array([0.5, 0.4, 0.3]), spin_axis, W0,
        initial[None], forcing[None], np.array([piece]), covariances, extra)
    return covariances[0], covariances[1], extra[0]


def _check(column: tuple[np.ndarray, np.ndarray, np.ndarray], plus: Any, minus: Any,
           h: float) -> None:
    """The column's outer products against the central difference of two true runs: 1e-5
    of their largest value over the horizon (the linearised integration's bound is 1e-5
    in a column, measured 1e-8; the differences' noise at small deviations, early on, is
    under that), plus 1e-16 for the truth's own noise (its integration's ~1e-15 over a
    1e-6 step: ~1e-9 in a column, squared; measured up to 6e-18)."""
    axis = np.linalg.eigh(TENSOR)[1][:, 2]
    dw = (plus[0] - minus[0]) / (2 * h)
    dtheta = error_rotation_vector(minus[1], plus[1]) / (2 * h)
    dpsi = (plus[2] - minus[2]) @ axis / (2 * h)
    rate, attitude, psi = column
    for got, d in ((rate, dw), (attitude, dtheta)):
        want = np.einsum("ni,nj->nij", d, d)
        assert np.all(np.abs(got - want) <= 1e-5 * np.max(np.abs(want)) + 1e-16)
    assert np.all(np.abs(psi - dpsi**2) <= 1e-5 * np.max(dpsi**2) + 1e-16)


def test_initial_rate_column_is_the_model_jacobian() -> None:
    """A rate error along (1, -2, 0.5) (1e-6 rad/s steps of the truth: rounding 1e-12 /
    1e-6)."""
    v = np.array([1.0, -2.0, 0.5])
    h = 1e-6
    initial = np.zeros(7)
    initial[:3] = v
    column = _column(initial, np.zeros(3), -1)
    _check(column, _truth(W0 + h * v, Q0, SCHEDULE), _truth(W0 - h * v, Q0, SCHEDULE), h)


def test_initial_attitude_column_follows_the_kinematics() -> None:
    """An attitude error: q_true = q0 (x) Exp(dtheta) (the sign of -[w]x dtheta)."""
    v = np.array([0.3, 0.1, -0.2])
    h = 1e-6
    initial = np.zeros(7)
    initial[3:6] = v
    column = _column(initial, np.zeros(3), -1)
    plus = _truth(W0, unc.apply_attitude(Q0, h * v[None])[0], SCHEDULE)
    minus = _truth(W0, unc.apply_attitude(Q0, -h * v[None])[0], SCHEDULE)
    _check(column, plus, minus, h)


@pytest.mark.parametrize("piece", [0, 2])
def test_torque_column_acts_during_its_piece(piece: int) -> None:
    """A torque error dT on one schedule entry forces I^-1 dT while that entry acts."""
    d_torque = np.array([0.004, -0.002, 0.003])
    h = 1e-4

    def shifted(sign: float) -> list[tuple[float, np.ndarray]]:
        return [(s, v + sign * h * d_torque if k == piece else v)
                for k, (s, v) in enumerate(SCHEDULE)]

    column = _column(np.zeros(7), INVERSE @ d_torque, piece)
    _check(column, _truth(W0, Q0, shifted(1.0)), _truth(W0, Q0, shifted(-1.0)), h)


def test_step_bound_of_the_tableau() -> None:
    """|R(iz) - e^(iz)| <= STEP_ERROR_CONSTANT z^9 for the DOP853 tableau on
    y' = i y, z up to MAX_STEP_PHASE, and the constant is tight (within a factor 1.3 at
    z = 1)."""
    a, b = coef.A[:coef.N_STAGES, :coef.N_STAGES], coef.B

    def error(z: float) -> float:
        k = np.zeros(coef.N_STAGES, dtype=complex)
        for s in range(coef.N_STAGES):
            k[s] = 1j * (1.0 + z * np.dot(a[s, :s], k[:s]))
        return float(abs(1.0 + z * np.dot(b, k) - np.exp(1j * z)))

    for z in np.linspace(0.25, variational.MAX_STEP_PHASE, 14):
        assert error(z) <= variational.STEP_ERROR_CONSTANT * z**9
    assert error(1.0) >= variational.STEP_ERROR_CONSTANT / 1.3
    # the step: a phase error of C z^8 per radian, PHASE_TOLERANCE at STEP_PHASE
    z = variational.STEP_PHASE
    assert z <= variational.MAX_STEP_PHASE
    assert variational.STEP_ERROR_CONSTANT * z**8 == pytest.approx(
        variational.PHASE_TOLERANCE)


def test_responses_do_not_depend_on_the_output_times() -> None:
    """The step sequence depends on the nominal and the schedule only: the responses at
    a time are the same, to rounding, whatever other output times are asked for."""
    initial = np.zeros(7)
    initial[:3] = (1.0, -2.0, 0.5)
    forcing = INVERSE @ np.array([0.004, -0.002, 0.003])
    full = _column(initial, forcing, 0)
    for k in (2, 4):
        n = len(TIMES)
        covariances, extra = np.zeros((2, 1, 3, 3)), np.zeros((2, 1))
        axes = np.linalg.eigh(TENSOR)[1]
        variational.linear_response(
            TIMES[k:k + 1], np.array([s for s, _ in SCHEDULE]),
            np.array([v for _, v in SCHEDULE]), TENSOR, INVERSE, axes,
            np.array([0.5, 0.4, 0.3]), axes[:, 2], W0, initial[None], forcing[None],
            np.array([0]), covariances, extra)
        assert n == len(full[0])
        assert np.allclose(covariances[0, 0], full[0][k], rtol=1e-13, atol=0)
        assert np.allclose(covariances[1, 0], full[1][k], rtol=1e-13, atol=0)
