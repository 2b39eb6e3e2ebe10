"""The on-line predictor's forecast uncertainty: the measurement covariances (REP-145, in
the body frame), the uncertainty parameters, forecast and state covariances.

Where two paths compute the same covariance (the forecast at a point, the state at
that time) they run the same propagation and sigma points: agreement to rounding."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from onlinetools import add_imu, add_torque, ns

import attitude_predictor as ap
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.online import OnlinePredictor, PredictorConfig
from attitude_predictor.core.online.config import ConfigError
from attitude_predictor.core.online.intake import measurement_noise

INERTIA = (100.0, 150.0, 185.42)
W0 = np.array([0.01, -0.02, 1.15])
Q0 = quat.normalize([0.1, -0.2, 0.3, 0.9])
RATE_COV = np.array([[4e-8, 1e-8, 0.0], [1e-8, 9e-8, 0.0], [0.0, 0.0, 1e-8]])
ATT_COV = np.array([[1e-6, 0.0, 2e-7], [0.0, 4e-6, 0.0], [2e-7, 0.0, 9e-6]])
T0 = 1_700_000_000.0


def make(**changes: Any) -> OnlinePredictor:
    return OnlinePredictor(PredictorConfig(inertia=INERTIA, spin_axis="z").replace(**changes))


def feed(p: OnlinePredictor, **kw: Any) -> None:
    kw.setdefault("angular_velocity_covariance", RATE_COV.ravel().tolist())
    kw.setdefault("orientation_covariance", ATT_COV.ravel().tolist())
    assert add_imu(p, stamp=T0, rates=kw.pop("rates", W0), orientation=kw.pop("q", Q0),
                   now=T0, **kw).accepted


def test_covariance_matrix_rules() -> None:
    assert np.array_equal(measurement_noise(RATE_COV.ravel(), 1e-3)[1], RATE_COV)
    # not provided (REP-145: [0] = -1, or all zero): the parameter on the diagonal
    assert np.array_equal(measurement_noise([-1.0] + [0.0] * 8, 1e-3)[1], np.eye(3) * 1e-6)
    assert np.array_equal(measurement_noise([0.0] * 9, 2e-3)[1], np.eye(3) * 4e-6)
    # not symmetric positive semi-definite: its diagonal
    bad = np.array([[1e-6, 5e-6, 0.0], [5e-6, 1e-6, 0.0], [0.0, 0.0, 1e-6]])
    assert np.array_equal(measurement_noise(bad.ravel(), 1e-3)[1], np.eye(3) * 1e-6)


def test_epoch_covariances_are_the_measurement_rotated_into_the_body_frame() -> None:
    """A mounted IMU: both covariances are about its axes (REP-145), M P M^T in the body
    frame, M the imu_to_body rotation."""
    mount = quat.from_rotation_vector([0.0, 0.0, math.pi / 2])
    p = make(imu_frame_id="imu", imu_to_body=tuple(mount))
    rates_imu = quat.rotate(quat.conjugate(mount), W0)
    q_imu = quat.multiply(Q0, mount)
    feed(p, rates=rates_imu, q=q_imu, frame_id="imu")
    m = quat.to_matrix(mount)
    f = p.forecast()
    assert f is not None and f.rate_covariance is not None and f.attitude_covariance is not None
    # (to rounding of the sigma-point sums: 1e-12 of the largest entry)
    assert np.allclose(f.rate_covariance[0], m @ RATE_COV @ m.T, rtol=0, atol=1e-19)
    assert np.allclose(f.attitude_covariance[0], m @ ATT_COV @ m.T, rtol=0, atol=1e-17)
    state = p.state_at_ns(ns(T0))
    assert state is not None and state.rate_covariance is not None
    assert np.allclose(state.rate_covariance, m @ RATE_COV @ m.T, rtol=0, atol=1e-19)


def test_forecast_covariance_is_propagate_with_the_same_inputs() -> None:
    p = make(inertia_stddev=(0.01,), torque_magnitude_stddev=0.03,
             torque_direction_stddev=0.01)
    torque = (0.5, -0.3, 0.0)
    assert add_torque(p, stamp=T0 - 1.0, torque=torque, now=T0 - 1.0).accepted
    feed(p)
    f = p.forecast()
    assert f is not None and f.attitude_covariance is not None
    assert f.rate_covariance is not None and f.covariance_valid is not None
    direct = ap.propagate(INERTIA, W0, Q0, torque, f.times, spin_axis="z",
                          omega0_covariance=RATE_COV, q0_covariance=ATT_COV,
                          inertia_stddev=0.01, torque_stddev=(0.03, 0.01))
    assert direct.attitude_covariance is not None and direct.rate_covariance is not None
    scale = float(np.max(np.abs(direct.attitude_covariance)))
    assert np.max(np.abs(f.attitude_covariance - direct.attitude_covariance)) <= 1e-9 * scale
    scale = float(np.max(np.abs(direct.rate_covariance)))
    assert np.max(np.abs(f.rate_covariance - direct.rate_covariance)) <= 1e-9 * scale
    # the state at a forecast point has the forecast's covariance there
    k = 20
    state = p.state_at_ns(ns(T0) + round(f.times[k] * 1e9))
    assert state is not None and state.attitude_covariance is not None
    assert np.allclose(state.attitude_covariance, f.attitude_covariance[k], rtol=1e-9,
                       atol=1e-20)


def test_inertia_and_torque_uncertainty_widen_the_forecast() -> None:
    plain, uncertain = make(), make(inertia_stddev=(0.02,), torque_magnitude_stddev=0.05)
    for p in (plain, uncertain):
        assert add_torque(p, stamp=T0 - 1.0, torque=(0.5, -0.3, 0.2), now=T0 - 1.0).accepted
        feed(p)
    a, b = plain.forecast(), uncertain.forecast()
    assert a is not None and b is not None
    assert a.attitude_covariance is not None and b.attitude_covariance is not None
    # same measurement covariances at the epoch; more spread at the horizon
    assert np.allclose(a.attitude_covariance[0], b.attitude_covariance[0])
    assert np.trace(b.attitude_covariance[-1]) > 1.5 * np.trace(a.attitude_covariance[-1])


@pytest.mark.parametrize(("value", "words"), [((0.1, 0.2), "1 or 3 numbers"),
                                              ((-0.1,), ">= 0")])
def test_bad_inertia_stddev_is_refused(value: Any, words: str) -> None:
    with pytest.raises(ConfigError, match=f"inertia_stddev: must be .*{words}"):
        PredictorConfig(inertia_stddev=value)
