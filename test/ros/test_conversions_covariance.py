"""Forecast covariance in the node's messages: ~/odometry (and the previews, built by the
same function) and /diagnostics."""

from __future__ import annotations

import math

import numpy as np

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.online import OnlinePredictor, PredictorConfig, State
from attitude_predictor.ros import conversions as conv

Q = quat.normalize(np.array([0.3, -0.1, 0.4, 0.85]))
RATE = np.array([[4e-8, 1e-8, 0.0], [1e-8, 9e-8, 0.0], [0.0, 0.0, 1e-8]])
ATT = np.array([[1e-6, 0.0, 2e-7], [0.0, 4e-6, 0.0], [2e-7, 0.0, 9e-6]])


def block(values: list[float]) -> np.ndarray:
    """Rows/columns 3-5 (rotation about x, y, z) of a 6x6 row-major covariance."""
    return np.array(values).reshape(6, 6)[3:, 3:]


def test_odometry_blocks_are_the_state_covariances() -> None:
    state = State(stamp=1.7e9, quaternion=Q, omega=np.array([0.0, 0.0, 1.0]),
                  angular_acceleration=np.zeros(3), stamp_ns=1_700_000_000_000_000_000,
                  rate_covariance=RATE, attitude_covariance=ATT)
    odo = conv.odometry_msg(state, inertial_frame_id="inertial", body_frame_id="base_link")
    c = quat.to_matrix(Q)
    # pose.covariance is about the header (inertial) frame's axes: dtheta_I = C dtheta_body
    assert np.allclose(block(list(odo.pose.covariance)), c @ ATT @ c.T, rtol=1e-12, atol=0)
    # twist is in child_frame_id, the body frame
    assert np.array_equal(block(list(odo.twist.covariance)), RATE)
    assert odo.pose.covariance[0] == conv.UNKNOWN_VARIANCE  # position still unknown
    # without a covariance: the truncation-error estimate squared on the diagonal
    bare = State(stamp=1.7e9, quaternion=Q, omega=np.zeros(3),
                 angular_acceleration=np.zeros(3), attitude_error_estimate=1e-4,
                 rate_error_estimate=2e-6, stamp_ns=1_700_000_000_000_000_000)
    odo = conv.odometry_msg(bare, inertial_frame_id="inertial", body_frame_id="base_link")
    assert np.allclose(block(list(odo.pose.covariance)), np.eye(3) * 1e-8, rtol=1e-12, atol=0)


def test_diagnostics_give_the_largest_one_sigma_at_the_horizon() -> None:
    p = OnlinePredictor(PredictorConfig(inertia=(100.0, 150.0, 185.42), spin_axis="z",
                                        inertia_stddev=(0.01,)))
    from attitude_predictor.core.online import ImuMeasurement

    assert p.add_imu(ImuMeasurement(stamp_ns=1_700_000_000_000_000_000, rates=[0.01, 0.0, 1.1],
                                    orientation=list(Q),
                                    angular_velocity_covariance=RATE.ravel().tolist(),
                                    orientation_covariance=ATT.ravel().tolist()),
                     now_ns=1_700_000_000_000_000_000).accepted
    forecast = p.forecast()
    assert forecast is not None and forecast.attitude_covariance is not None
    assert forecast.rate_covariance is not None
    status = conv.prediction_status(p, forecast, now=1.7e9, hardware_id="test")
    values = {kv.key: kv.value for kv in status.values}
    want_att = math.sqrt(np.max(np.linalg.eigvalsh(forecast.attitude_covariance[-1])))
    want_rate = math.sqrt(np.max(np.linalg.eigvalsh(forecast.rate_covariance[-1])))
    assert math.isclose(float(values["attitude_sigma_at_horizon_rad"]), want_att, rel_tol=1e-8)
    assert math.isclose(float(values["rate_sigma_at_horizon_rad_s"]), want_rate, rel_tol=1e-8)
    assert values["covariance_valid_at_horizon"] in ("true", "false")
