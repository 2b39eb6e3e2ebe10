"""The compiled Dormand-Prince 8(5,3) integrator against SciPy's DOP853.

The compiled integrator runs the same method, step control and dense output as SciPy's,
so on the same problem it takes the same steps and its states differ only by the
rounding of a different summation order. Measured on these cases: <= 5e-13 in rates
(rad/s, |omega| ~ 1-10), <= 4e-14 in quaternion components, step counts equal. The
tolerance 1e-10 leaves room for other platforms while any error in a coefficient, the
step control or the dense output (each a change at the rtol = 1e-11 level or above,
or a different step count) fails.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate._ivp import dop853_coefficients as scipy_coefficients

import attitude_predictor as ap
from attitude_predictor.core import budget as work
from attitude_predictor.core import dop853, dop853_coefficients, dynamics, reference
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.reference import StepBudgetExceeded
from attitude_predictor.core.rigid_body import RigidBody

TOLERANCE = 1e-10


def _cases() -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(7)
    cases = []
    for k in range(6):
        a = rng.normal(size=(3, 3))
        tensor = (np.diag([2.0, 3.0, 4.0]) if k % 2 == 0
                  else np.diag([1.0, 2.0, 2.5]) + 0.1 * (a + a.T))  # full tensor
        omega = rng.normal(size=3) * (10.0 if k == 4 else 1.0)  # k = 4: a tumble
        q = rng.normal(size=4)
        cases.append((tensor, omega, q / np.linalg.norm(q), rng.normal(size=3) * 0.1))
    return cases


def test_coefficients_are_scipys() -> None:
    for name in ("A", "B", "C", "D", "E3", "E5"):
        np.testing.assert_array_equal(getattr(dop853_coefficients, name),
                                      getattr(scipy_coefficients, name), err_msg=name)


def test_right_hand_side_is_the_rigid_body_equations() -> None:
    body = RigidBody.from_inertia([[2.0, 0.1, 0.0], [0.1, 3.0, 0.2], [0.0, 0.2, 4.0]])
    w, torque = np.array([0.3, -1.2, 2.0]), np.array([0.01, -0.02, 0.03])
    expected = np.linalg.solve(body.tensor, torque - np.cross(w, body.tensor @ w))
    got = dynamics.angular_acceleration(body.tensor, body.inverse_tensor, *torque, *w)
    np.testing.assert_allclose(got, expected, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(body.angular_acceleration(w, torque), expected, rtol=1e-14,
                               atol=1e-15)
    q = np.array([0.1, -0.5, 0.3, 0.8])
    expected_q = 0.5 * quat.multiply(q, np.array([*w, 0.0]))
    np.testing.assert_allclose(dynamics.quaternion_rate(*q, *w), expected_q, atol=1e-15)


@pytest.mark.parametrize("case", range(6))
def test_segment_equals_scipy_dop853(case: int) -> None:
    tensor, omega, q, torque = _cases()[case]
    times = np.concatenate([[0.0, 0.0], np.linspace(0.0, 7.5, 61), [7.5]])
    times.sort()
    ref = reference.integrate_segment(tensor, omega, q, torque, 7.5, times)
    got = dop853.integrate_segment(tensor, omega, q, torque, 7.5, times)
    assert got.steps == ref.steps
    for field in ("omega", "quaternion", "rate_integral", "end_omega", "end_quaternion",
                  "end_rate_integral"):
        np.testing.assert_allclose(getattr(got, field), getattr(ref, field), rtol=0,
                                   atol=TOLERANCE * max(1.0, np.abs(omega).max() * 7.5),
                                   err_msg=field)
    np.testing.assert_array_equal(got.omega[:2], np.tile(omega, (2, 1)))  # times at 0


def test_schedule_equals_scipy_dop853() -> None:
    tensor, omega, q, _ = _cases()[1]
    schedule = [(0.0, np.array([0.0, 0.0, 0.1])), (2.0, np.array([0.05, 0.0, 0.0])),
                (2.0001, np.zeros(3)), (6.0, np.array([0.0, -0.1, 0.0]))]
    times = np.linspace(0.0, 9.0, 37)
    ref = reference.integrate(tensor, omega, q, schedule, times)
    got = dop853.integrate(tensor, omega, q, schedule, times)
    assert got.steps == ref.steps
    for field in ("omega", "quaternion", "rate_integral", "end_omega", "end_quaternion",
                  "end_rate_integral"):
        np.testing.assert_allclose(getattr(got, field), getattr(ref, field), rtol=0,
                                   atol=TOLERANCE * 10, err_msg=field)


def test_zero_duration_and_budget() -> None:
    tensor, omega, q, torque = _cases()[0]
    sol = dop853.integrate_segment(tensor, omega, q, torque, 0.0, np.array([0.0]))
    assert sol.steps == 0
    np.testing.assert_array_equal(sol.omega[0], omega)
    with pytest.raises(StepBudgetExceeded, match="more than 5 steps"):
        dop853.integrate_segment(tensor, omega, q, torque, 100.0, np.array([100.0]),
                                 max_steps=5)


def test_numerical_method_runs_the_compiled_integrator() -> None:
    """propagate(method="numerical") agrees with SciPy's DOP853 on the same problem
    (through the paper frame: a rotation of the state, so rounding only)."""
    inertia = np.array([3.0, 4.0, 5.0])
    omega, q = np.array([2.0, 7.0, -6.0]), np.array([0.0, 0.0, 0.0, 1.0])
    torque = np.array([0.1, 0.0, -0.2])
    times = np.linspace(0.0, 4.0, 41)
    result = ap.propagate(inertia, omega, q, torque, times, method="numerical")
    ref = reference.integrate(np.diag(inertia), omega, q, [(0.0, torque)], times)
    np.testing.assert_allclose(result.omega, ref.omega, rtol=0, atol=1e-9)
    angle = 2 * np.arcsin(np.minimum(1.0, np.linalg.norm(
        quat.multiply(quat.conjugate(ref.quaternion), result.quaternion)[
            :, :3], axis=1)))
    assert angle.max() < 1e-9


def test_overflowing_state_fails_instead_of_looping() -> None:
    """A state that overflows (absurd rates) ends in StepBudgetExceeded, as SciPy's
    solver fails, never in an endless step-size loop on NaN."""
    tensor = np.diag([1.0, 2.0, 3.0])
    with pytest.raises(StepBudgetExceeded):
        dop853.integrate_segment(tensor, np.array([1e154, -1e154, 1e154]),
                                 np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), 10.0,
                                 np.array([10.0]), max_steps=10_000)
    with pytest.raises(StepBudgetExceeded):
        dop853.integrate_segment(tensor, np.array([np.nan, 0.0, 1.0]),
                                 np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), 1.0,
                                 np.array([1.0]))


def test_absurd_body_fails_with_the_budget_error() -> None:
    """An inertia of 1e-300 kg m^2 (accelerations ~1e299): the initial step underflows to
    zero; IEEE arithmetic then fails the integration, never a ZeroDivisionError."""
    tensor = np.diag([1e-300, 1e-300, 1e-300])
    with pytest.raises(StepBudgetExceeded):
        dop853.integrate_segment(tensor, np.array([0.1, 0.0, 1.0]),
                                 np.array([0.0, 0.0, 0.0, 1.0]), np.array([0.1, 0.0, 0.0]),
                                 0.01, np.array([0.01]), max_steps=800)
    # with the work budget's probe, a failure inside its window is the probe's, whose
    # message names the estimate and what to check
    with pytest.raises(StepBudgetExceeded, match="would need more than 200000 steps"):
        dop853.integrate_segment(tensor, np.array([0.1, 0.0, 1.0]),
                                 np.array([0.0, 0.0, 0.0, 1.0]), np.array([0.1, 0.0, 0.0]),
                                 0.01, np.array([0.01]), max_steps=200_000,
                                 probe=work.probe_of(0.01, 200_000))


def test_the_probe_stops_the_integration_where_its_window_needs_more_steps() -> None:
    """The work budget's probe is checked by the integration itself: with the probe of
    budget.probe_of, an integration whose first 1/1000 needs more steps than its share
    stops there, with the error naming the estimate; a window that needs fewer goes on,
    to the same states as with no probe."""
    tensor, omega, q, torque = _cases()[4]  # the tumble
    times = np.linspace(0.0, 50.0, 11)
    free = dop853.integrate_segment(tensor, omega, q, torque, 50.0, times)
    window = dop853.integrate_segment(tensor, omega, q, torque, 0.05, np.array([0.05]))
    assert window.steps > 2  # (the first 0.05 s take this many steps alone)
    with pytest.raises(StepBudgetExceeded, match=r"first 0.05 s already need more than 2 "):
        dop853.integrate_segment(tensor, omega, q, torque, 50.0, times, probe=(0.05, 2))
    probe = work.probe_of(50.0, free.steps)
    assert probe is not None and probe[1] >= window.steps
    probed = dop853.integrate_segment(tensor, omega, q, torque, 50.0, times, probe=probe)
    assert probed.steps == free.steps
    np.testing.assert_array_equal(probed.quaternion, free.quaternion)
    # the quaternions come out unit (scaled in the compiled loop, as quaternion.normalize)
    np.testing.assert_allclose(np.linalg.norm(free.quaternion, axis=1), 1.0, rtol=0,
                               atol=4e-16)


def test_a_zero_quaternion_is_a_clear_error() -> None:
    tensor, omega, _, torque = _cases()[0]
    with pytest.raises(quat.QuaternionError, match="zero or non-finite"):
        dop853.integrate_segment(tensor, omega, np.zeros(4), torque, 1.0, np.array([1.0]))
