"""The weighted measurement update, the error estimate on forecasts, automatic orders."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from onlinetools import add_imu, add_torque

import attitude_predictor as ap
from attitude_predictor.core import online as pr
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.online import OnlinePredictor, PredictorConfig, order
from attitude_predictor.core.simulation import ImuModel, ImuNoise, RigidBodySimulator

INERTIA = (100.0, 150.0, 185.42)  # GEOS-1, major-axis spin about z
W0 = np.array([0.01, -0.02, 1.15])
Q0 = quat.normalize([0.1, -0.2, 0.3, 0.9])
TORQUE = np.array([3.2621471191591866, -3.8876755488288133, 0.0])  # GEOS-1 thruster


def make(**changes: Any) -> OnlinePredictor:
    return OnlinePredictor(PredictorConfig(inertia=INERTIA, spin_axis="z").replace(**changes))


def cov(variance: float) -> list[float]:
    return [variance, 0.0, 0.0, 0.0, variance, 0.0, 0.0, 0.0, variance]


# --- noisy closed run: weighted against reset --------------------------------------------


def noisy_run(mode: str) -> dict[float, tuple[float, float]]:
    """RMS forecast error (rates rad/s, attitude rad) at horizons 1 s and 10 s.

    GEOS-1 body, torque-free, 60 s of a 10 Hz IMU: gyro noise 5e-4 rad/s, bias
    (2e-5, -1e-5, 0) rad/s, orientation noise 1e-3 rad; forecasts from every
    measurement after 10 s (the filter's settling) scored against the simulator.
    """
    dt, duration, horizon = 0.1, 60.0, 10.0
    sim = RigidBodySimulator(INERTIA, initial_rates=W0)
    truth = sim.advance(dt * np.arange(round((duration + horizon) / dt) + 1))
    samples = ImuModel(ImuNoise(angular_velocity_stddev=5e-4, gyro_bias=(2e-5, -1e-5, 0.0),
                                orientation_stddev=1e-3), seed=1).measure(truth)
    p = make(rectification=mode, forecast_horizon=horizon, forecast_step=dt,
             forecast_rate=0.0)
    steps = {1.0: 10, 10.0: 100}
    errors: dict[float, tuple[list[float], list[float]]] = {h: ([], []) for h in steps}
    for k, s in enumerate(samples):
        if s.time > duration:
            break
        assert add_imu(p, stamp=s.time, rates=s.angular_velocity, orientation=s.orientation,
                         now=s.time, angular_velocity_covariance=s.angular_velocity_covariance,
                         orientation_covariance=s.orientation_covariance).accepted
        if s.time < 10.0:
            continue
        f = p.forecast()
        assert f is not None
        for h, (rate_errors, attitude_errors) in errors.items():
            true = truth[k + steps[h]]
            assert f.times[steps[h]] == pytest.approx(h)
            rate_errors.append(float(np.linalg.norm(f.omega[steps[h]] - true.omega)))
            attitude_errors.append(float(quat.angle_between(true.quaternion,
                                                            f.quaternion[steps[h]])))
    return {h: (float(np.sqrt(np.mean(np.square(r)))), float(np.sqrt(np.mean(np.square(a)))))
            for h, (r, a) in errors.items()}


def test_weighted_forecasts_beat_reset_on_a_noisy_gyro() -> None:
    """Measured (seed 1): rates 8.7e-4 -> 6.7e-5 rad/s at 1 s and 9.0e-4 -> 6.7e-5 at 10 s
    (13x: sqrt(3) x 5e-4 of the raw gyro against the filtered rates, which keep the bias);
    attitude 1.9e-3 -> 3.9e-4 rad at 1 s (4.9x) and 5.6e-3 -> 1.9e-3 rad at 10 s (2.9x).
    Asserted with margin: rates 5x, attitude 2x better at both horizons."""
    reset, weighted = noisy_run("reset"), noisy_run("weighted")
    for h in (1.0, 10.0):
        assert weighted[h][0] < reset[h][0] / 5.0, (h, reset[h], weighted[h])
        assert weighted[h][1] < reset[h][1] / 2.0, (h, reset[h], weighted[h])


# --- the update itself -----------------------------------------------------------------------


def test_weighted_update_is_the_scalar_kalman_blend() -> None:
    # numerical method: no truncation estimate; no process noise: P- = the first
    # measurement's variance, so K = R1 / (R1 + R2) per component.
    p = make(method="numerical", rectification="weighted", rate_process_noise=0.0,
             attitude_process_noise=0.0)
    r1 = np.array([1e-6, 2e-6, 3e-6])
    first = [r1[0], 0, 0, 0, r1[1], 0, 0, 0, r1[2]]
    assert add_imu(p, stamp=0.0, rates=W0, orientation=Q0, now=0.0,
                     angular_velocity_covariance=first, orientation_covariance=cov(4e-6)).accepted
    pred = ap.propagate(INERTIA, W0, Q0, np.zeros(3), [0.1], method="numerical",
                        spin_axis="z")
    z = pred.omega[-1] + np.array([1e-3, -2e-3, 3e-3])
    q_meas = quat.multiply(pred.quaternion[-1], quat.from_rotation_vector([2e-3, 0.0, 0.0]))
    assert add_imu(p, stamp=0.1, rates=z, orientation=q_meas, now=0.1,
                     angular_velocity_covariance=cov(2e-6),
                     orientation_covariance=cov(1e-6)).accepted
    state = p.epoch_state()
    assert state is not None
    gain = r1 / (r1 + 2e-6)
    # the same arithmetic on the same propagation: rounding only
    np.testing.assert_allclose(state.omega, pred.omega[-1] + gain * (z - pred.omega[-1]),
                               atol=1e-12)
    expected_q = quat.multiply(pred.quaternion[-1],
                               quat.from_rotation_vector([0.8 * 2e-3, 0.0, 0.0]))  # K = 4/5
    assert float(quat.angle_between(state.quaternion, expected_q)) < 1e-9


@pytest.mark.parametrize("given", [None, [-1.0] + [0.0] * 8, [0.0] * 9,
                                   [math.nan] * 9])
def test_missing_covariance_falls_back_to_the_stddev_parameter(given: Any) -> None:
    p = make(method="numerical", rectification="weighted", rate_process_noise=0.0,
             rate_measurement_stddev=2e-3)  # R = 4e-6 rad^2/s^2
    assert add_imu(p, stamp=0.0, rates=W0, now=0.0, angular_velocity_covariance=given).accepted
    pred = ap.propagate(INERTIA, W0, quat.IDENTITY, np.zeros(3), [0.1], method="numerical",
                        spin_axis="z")
    z = pred.omega[-1] + 1e-3
    assert add_imu(p, stamp=0.1, rates=z, now=0.1,
                     angular_velocity_covariance=cov(12e-6)).accepted
    state = p.epoch_state()
    assert state is not None  # K = 4e-6 / (4e-6 + 12e-6) = 1/4
    np.testing.assert_allclose(state.omega, pred.omega[-1] + 0.25e-3, atol=1e-12)


def test_reset_stays_the_default_and_takes_the_measurement() -> None:
    p = make()
    assert p.config.rectification == "reset"
    assert add_imu(p, stamp=0.0, rates=W0, now=0.0, angular_velocity_covariance=cov(1.0)).accepted
    z = W0 + 1e-3
    assert add_imu(p, stamp=0.1, rates=z, now=0.1, angular_velocity_covariance=cov(1.0)).accepted
    state = p.epoch_state()
    assert state is not None and np.array_equal(state.omega, z)


def test_a_late_command_re_blends_every_weighted_state() -> None:
    late, on_time = make(rectification="weighted"), make(rectification="weighted")
    assert add_torque(on_time, stamp=0.0, torque=TORQUE, now=0.0).accepted
    for k in range(5):
        t = 0.1 * k
        for p in (late, on_time):
            assert add_imu(p, stamp=t, rates=W0, orientation=Q0, now=t).accepted
    outcome = add_torque(late, stamp=0.0, torque=TORQUE, now=0.4)
    assert outcome.accepted and outcome.repropagated == 4  # all, orientation or not
    a, b = late.epoch_state(), on_time.epoch_state()
    assert a is not None and b is not None
    np.testing.assert_allclose(a.omega, b.omega, atol=1e-12)  # same inputs, same arithmetic
    assert float(quat.angle_between(a.quaternion, b.quaternion)) < 1e-9


@pytest.mark.parametrize(("name", "value", "rule"), [
    ("rectification", "kalman", "must be reset, weighted or filter"),
    ("rate_process_noise", -1e-5, ">= 0"),
    ("attitude_process_noise", math.nan, ">= 0"),
    ("rate_measurement_stddev", 0.0, "> 0"),
    ("attitude_measurement_stddev", math.inf, "> 0"),
    ("attitude_tolerance_rad", -1.0, ">= 0"),
    ("rate_tolerance_rad_s", math.inf, ">= 0"),
])
def test_new_parameters_are_refused_with_the_rule(name: str, value: Any, rule: str) -> None:
    with pytest.raises(ValueError, match=rf"^{name}: .*{rule}"):
        PredictorConfig().replace(**{name: value})


# --- error estimate on forecasts and states ---------------------------------------------


def test_forecast_and_state_carry_the_propagation_estimate() -> None:
    p = make(attitude_order=1)
    assert add_torque(p, stamp=0.0, torque=TORQUE, now=0.0).accepted
    assert add_imu(p, stamp=0.0, rates=W0, orientation=Q0, now=0.0).accepted
    f = p.forecast()
    assert f is not None and f.rate_error_estimate is not None
    assert f.attitude_error_estimate is not None
    ref = ap.propagate(INERTIA, W0, Q0, TORQUE, f.times, spin_axis="z", attitude_order=1)
    assert ref.rate_error_estimate is not None and ref.attitude_error_estimate is not None
    np.testing.assert_allclose(f.rate_error_estimate, ref.rate_error_estimate, atol=1e-15)
    np.testing.assert_allclose(f.attitude_error_estimate, ref.attitude_error_estimate,
                               atol=1e-15)
    assert float(np.max(f.attitude_error_estimate)) > 0.0  # first order over 10 s: not 0
    assert (f.rate_order, f.attitude_order) == (2, 1)
    state = p.state_at(5.0)
    assert state is not None
    i = int(np.argmin(np.abs(f.times - 5.0)))
    assert state.attitude_error_estimate == pytest.approx(f.attitude_error_estimate[i],
                                                          rel=1e-6)
    assert state.rate_error_estimate == pytest.approx(f.rate_error_estimate[i], rel=1e-6)


# --- automatic order choice ------------------------------------------------------------------
# Torque-free GEOS-1 over the default 10 s horizon (nutation period 12.2 s > horizon).
# Measured maximum attitude estimates (true errors within 1 %): (1,1) 1.75e-3,
# (2,1) 1.40e-3, (2,2) 1.51e-5 rad. The rate estimate of rate_order 2 is 0: the core has
# no rate order 3 to compare with.


def auto_forecast(**tolerances: float) -> pr.Forecast:
    p = make(**tolerances)
    assert p.automatic_orders
    assert add_imu(p, stamp=0.0, rates=W0, orientation=Q0, now=0.0).accepted
    f = p.forecast()
    assert f is not None and f.attitude_error_estimate is not None
    return f


def max_estimates(orders: tuple[int, int], interval: float | None) -> tuple[float, float]:
    ref = ap.propagate(INERTIA, W0, Q0, np.zeros(3), pr.forecast_times(PredictorConfig()),
                       spin_axis="z", rate_order=orders[0], attitude_order=orders[1],
                       rectify_interval=interval)
    assert ref.rate_error_estimate is not None and ref.attitude_error_estimate is not None
    return float(np.max(ref.rate_error_estimate)), float(np.max(ref.attitude_error_estimate))


def nutation_period() -> float:
    p = make()
    assert add_imu(p, stamp=0.0, rates=W0, now=0.0).accepted
    f = p.forecast()
    assert f is not None
    return f.rectify_interval  # the default interval: one nutation period


@pytest.mark.parametrize("index", [0, 1, 2])
def test_automatic_choice_takes_the_lowest_order_that_meets_the_tolerance(index: int) -> None:
    estimates = [max_estimates(o, None)[1] for o in order.AUTO_ORDERS]
    tolerance = estimates[index] * 1.01  # just above the estimate of that order
    expected = next(i for i, e in enumerate(estimates) if e <= tolerance)
    f = auto_forecast(attitude_tolerance_rad=tolerance)
    assert (f.rate_order, f.attitude_order) == order.AUTO_ORDERS[expected]
    assert f.attitude_error_estimate is not None
    assert float(np.max(f.attitude_error_estimate)) <= tolerance
    assert float(np.max(f.attitude_error_estimate)) == pytest.approx(estimates[expected])


def test_rate_tolerance_alone_chooses_too() -> None:
    first = max_estimates(order.AUTO_ORDERS[0], None)[0]
    assert first > 0.0
    f = auto_forecast(rate_tolerance_rad_s=first * 0.5)
    assert f.rate_order == 2 and f.rate_error_estimate is not None
    assert float(np.max(f.rate_error_estimate)) <= first * 0.5


def test_rectifies_more_often_when_no_order_meets_the_tolerance() -> None:
    top = order.AUTO_ORDERS[-1]
    nutation = nutation_period()
    intervals = [nutation / 2.0 ** k for k in range(1, order.AUTO_HALVINGS + 1)]
    halved = [max_estimates(top, i)[1] for i in intervals]
    assert min(halved) < max_estimates(top, None)[1]  # restarting more often helps here
    tolerance = halved[2] * 1.01  # met at nutation / 8 at the latest
    expected = next(k for k, e in enumerate(halved) if e <= tolerance)
    f = auto_forecast(attitude_tolerance_rad=tolerance)
    assert (f.rate_order, f.attitude_order) == top
    assert f.rectify_interval == pytest.approx(intervals[expected], rel=1e-9)
    assert f.attitude_error_estimate is not None
    assert float(np.max(f.attitude_error_estimate)) <= tolerance


def test_an_unreachable_tolerance_takes_the_smallest_estimate_tried() -> None:
    nutation = nutation_period()
    tried = [(o, None) for o in order.AUTO_ORDERS] + [
        (order.AUTO_ORDERS[-1], nutation / 2.0 ** k) for k in range(1, order.AUTO_HALVINGS + 1)]
    estimates = [max_estimates(o, i)[1] for o, i in tried]
    orders, interval = tried[int(np.argmin(estimates))]
    f = auto_forecast(attitude_tolerance_rad=1e-300)
    assert (f.rate_order, f.attitude_order) == orders
    assert f.rectify_interval == pytest.approx(nutation if interval is None else interval,
                                               rel=1e-9)
    assert f.attitude_error_estimate is not None
    assert float(np.max(f.attitude_error_estimate)) == pytest.approx(min(estimates))


def test_state_at_uses_the_chosen_orders() -> None:
    p = make(attitude_tolerance_rad=1e-300)
    assert add_imu(p, stamp=0.0, rates=W0, orientation=Q0, now=0.0).accepted
    f = p.forecast()
    state = p.state_at(5.0)
    assert f is not None and state is not None
    i = int(np.argmin(np.abs(f.times - 5.0)))
    assert float(quat.angle_between(state.quaternion, f.quaternion[i])) < 1e-9


def test_the_nutation_period_is_the_one_the_propagator_uses() -> None:
    p = make()
    assert add_imu(p, stamp=0.0, rates=W0, now=0.0).accepted
    f = p.forecast()
    ref = ap.propagate(INERTIA, W0, quat.IDENTITY, np.zeros(3), [20.0], spin_axis="z")
    assert f is not None
    first = ref.segments[0]
    assert f.rectify_interval == pytest.approx(first.end - first.start, rel=1e-9)
