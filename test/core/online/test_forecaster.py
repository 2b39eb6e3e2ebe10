"""The Forecaster (the node's forecast thread) against the predictor's own forecast and
states: the same numbers from the same request, whatever the predictor did since; and
the reset update's per-message step without the error estimate, the same state."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from onlinetools import add_imu, add_torque

from attitude_predictor.core.online import Forecast, OnlinePredictor, PredictorConfig, State
from attitude_predictor.core.propagation import Propagator

W = (0.01, -0.02, 1.15)


def _predictor(**overrides: object) -> OnlinePredictor:
    return OnlinePredictor(PredictorConfig.from_mapping(
        {"inertia": [100.0, 150.0, 185.42], **overrides}))


def _arrays(x: Forecast | State) -> dict[str, object]:
    return {k: v for k, v in dataclasses.asdict(x).items()}


def _same(a: Forecast | State | None, b: Forecast | State | None) -> None:
    assert a is not None and b is not None
    left, right = _arrays(a), _arrays(b)
    assert left.keys() == right.keys()
    for key, value in left.items():
        other = right[key]
        if isinstance(value, np.ndarray):  # the same computation: equal to the bit
            np.testing.assert_array_equal(value, other, err_msg=key)
        else:
            assert value == other, key


@pytest.mark.parametrize("rectification", ["reset", "weighted", "filter"])
def test_a_forecaster_gives_the_predictors_forecast_and_states(rectification: str) -> None:
    p = _predictor(rectification=rectification)
    for k in range(5):
        add_imu(p, stamp=1.0 + 0.01 * k, rates=W, now=1.0 + 0.01 * k)
    add_torque(p, stamp=1.02, torque=(0.01, 0.0, 0.002), now=1.045)
    request = p.forecast_request()
    assert request is not None and p.forecast_request() is request  # until a change
    forecaster = p.forecaster()
    _same(forecaster.compute(request), p.forecast())
    now = round(1.5e9)
    _same(forecaster.state_at_ns(request, now), p.state_at_ns(now))
    _same(forecaster.state_at_ns(request, request.last.stamp_ns),
          p.state_at_ns(request.last.stamp_ns))
    assert forecaster.state_at_ns(request, now + 20 * 10**9) is None  # beyond the horizon
    # the request stays what it was while the predictor goes on
    expected = p.forecast()
    assert add_imu(p, stamp=1.05, rates=W, now=1.05).accepted
    assert p.forecast_request() is not request
    _same(forecaster.compute(request), expected)


def test_a_forecaster_follows_a_reconfiguration() -> None:
    p = _predictor()
    add_imu(p, stamp=1.0, rates=W, now=1.0)
    forecaster = p.forecaster()
    first = forecaster.compute(p.forecast_request())  # type: ignore[arg-type]
    p.reconfigure(p.config.replace(forecast_step=0.5))
    add_imu(p, stamp=1.1, rates=W, now=1.1)
    second = forecaster.compute(p.forecast_request())  # type: ignore[arg-type]
    assert first is not None and second is not None
    assert len(first.times) == 101 and len(second.times) == 21  # 10 s at 0.1 s, at 0.5 s
    _same(second, p.forecast())


def test_the_step_without_the_error_estimate_is_the_same_state() -> None:
    """The reset update propagates each step without the estimate: the estimate is a
    companion computed beside the solution, so the state is identical."""
    inertia = (100.0, 150.0, 185.42)
    with_estimate = Propagator(inertia)
    without = Propagator(inertia, error_estimate=False)
    w, q = np.array(W), np.array([0.1, 0.0, 0.0, 1.0]) / np.sqrt(1.01)
    schedule = [(0.0, np.array([0.01, 0.0, 0.002])), (0.4, np.zeros(3))]
    for dt in (0.001, 0.5, 7.3):
        a = with_estimate.propagate(w, q, schedule, np.array([dt]))
        b = without.propagate(w, q, schedule, np.array([dt]))
        np.testing.assert_array_equal(a.quaternion, b.quaternion)
        np.testing.assert_array_equal(a.omega, b.omega)
        assert b.attitude_error_estimate is None and a.attitude_error_estimate is not None


@pytest.mark.parametrize("rectification", ["reset", "filter"])
def test_states_from_one_propagation_are_the_single_states(rectification: str) -> None:
    """The node's published states (now, now + 1 s, now + 10 s) come from one propagation
    through all three: each the same, to the bit, as the state computed alone; outside
    the span None, before the epoch (within future_tolerance) the rectified state."""
    p = _predictor(rectification=rectification)
    for k in range(4):
        add_imu(p, stamp=1.0 + 0.01 * k, rates=W, now=1.0 + 0.01 * k)
    add_torque(p, stamp=1.5, torque=(0.01, 0.0, 0.002), now=1.04)
    request = p.forecast_request()
    assert request is not None
    epoch = request.last.stamp_ns
    times = [epoch + 7_000_000, epoch + 1_007_000_000, epoch + 10_007_000_000,
             epoch - 1_000_000, epoch + 10_000_000_000]
    together = p.forecaster().states_at_ns(request, times)
    assert together[2] is None  # beyond the 10 s horizon
    for k, (t, state) in enumerate(zip(times, together, strict=True)):
        if k != 2:
            _same(state, p.forecaster().state_at_ns(request, t))
            _same(state, p.state_at_ns(t))


@pytest.mark.parametrize("rectification", ["reset", "filter"])
def test_a_horizon_only_forecaster_gives_the_last_row_of_the_covariance(
        rectification: str) -> None:
    """The node's forecaster (covariance at the horizon alone) gives the same forecast
    and, at the last time, the same covariances as the full one, to the bit: a point of
    the covariance does not depend on the other output times."""
    p = _predictor(rectification=rectification, inertia_stddev=[0.02],
                   torque_magnitude_stddev=0.03, torque_direction_stddev=0.0175)
    for k in range(5):
        add_imu(p, stamp=1.0 + 0.01 * k, rates=W, now=1.0 + 0.01 * k)
    add_torque(p, stamp=1.02, torque=(0.01, 0.0, 0.002), now=1.045)
    request = p.forecast_request()
    assert request is not None
    full = p.forecaster().compute(request)
    horizon = p.forecaster(horizon_covariance_only=True).compute(request)
    assert full is not None and horizon is not None
    assert full.rate_covariance is not None and full.attitude_covariance is not None
    assert full.covariance_valid is not None
    assert horizon.rate_covariance is not None and horizon.attitude_covariance is not None
    assert horizon.covariance_valid is not None
    assert horizon.rate_covariance.shape == (1, 3, 3) and horizon.covariance_valid.shape == (1,)
    np.testing.assert_array_equal(horizon.rate_covariance[0], full.rate_covariance[-1])
    np.testing.assert_array_equal(horizon.attitude_covariance[0], full.attitude_covariance[-1])
    assert horizon.covariance_valid[0] == full.covariance_valid[-1]
    _same(dataclasses.replace(horizon, rate_covariance=None, attitude_covariance=None,
                              covariance_valid=None),
          dataclasses.replace(full, rate_covariance=None, attitude_covariance=None,
                              covariance_valid=None))
