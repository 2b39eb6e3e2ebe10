"""The CDR codec against rclpy's own serialisation (``serialize_message`` /
``deserialize_message``): decoded records equal what ``conversions`` builds from the message
objects; encoded forecasts deserialise to messages equal, field by field and number by
number, to the ones ``ForecastMessages`` builds. (Not byte for byte: rclpy leaves the
alignment padding uninitialised and may append slack; the codec writes zeros.)"""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from attitude_predictor.core.online import OnlinePredictor, PredictorConfig
from attitude_predictor.ros import codec
from attitude_predictor.ros import conversions as conv


def _imu(frame: str, *, orientation: bool) -> Imu:
    msg = Imu()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_765_000_000, 123_456_789
    msg.header.frame_id = frame
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = 0.01, -0.02, 1.15
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = 0.1, 0.2, 0.3, 0.9
    msg.orientation_covariance = [float(i) for i in range(9)]
    if not orientation:
        msg.orientation_covariance[0] = -1.0
    msg.angular_velocity_covariance = [1e-6 * (i + 1) for i in range(9)]
    msg.linear_acceleration_covariance = [7.0] * 9
    return msg


@pytest.mark.parametrize("frame", ["", "b", "base_link", "imu_frame_7", "ünï"])
@pytest.mark.parametrize("orientation", [True, False])
def test_decode_imu_equals_the_record_of_the_message(frame: str, orientation: bool) -> None:
    msg = _imu(frame, orientation=orientation)
    data = serialize_message(msg)
    assert codec.decode_imu(data) == _as_tuples(conv.imu_input(msg))
    assert codec.header_stamp_ns(data) == 1_765_000_000_123_456_789


def _as_tuples(record: object) -> object:
    from dataclasses import fields, replace

    return replace(record, **{f.name: tuple(getattr(record, f.name))  # type: ignore[type-var]
                              for f in fields(record)  # type: ignore[arg-type]
                              if isinstance(getattr(record, f.name), (tuple, list))})


@pytest.mark.parametrize("frame", ["", "base_link", "xyz"])
def test_decode_wrench_equals_the_record_of_the_message(frame: str) -> None:
    msg = WrenchStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_765_000_001, 5
    msg.header.frame_id = frame
    msg.wrench.force.x = 9.0
    msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = 0.5, -0.25, 1e-3
    data = serialize_message(msg)
    for late in (False, True):
        assert codec.decode_wrench(data, late_joiner=late) == _as_tuples(
            conv.torque_input(msg, late_joiner=late))


def test_decode_refuses_what_is_not_a_message() -> None:
    with pytest.raises(codec.CodecError, match="shorter than a header"):
        codec.decode_imu(b"\x00\x01\x00\x00")
    data = serialize_message(_imu("base_link", orientation=True))
    with pytest.raises(codec.CodecError, match="bytes, the fields need"):
        codec.decode_imu(data[:-8])
    with pytest.raises(codec.CodecError, match="encapsulation"):
        codec.decode_imu(b"\x07\x07" + data[2:])


def _forecast(points: int) -> object:
    config = PredictorConfig.from_mapping({"forecast_step": 10.0 / (points - 1)})
    predictor = OnlinePredictor(config)
    from attitude_predictor.core.online import ImuMeasurement

    predictor.add_imu(ImuMeasurement(stamp_ns=1_765_000_000_250_000_001,
                                     rates=(0.01, 0.02, 1.15), orientation_known=False),
                      now_ns=1_765_000_000_250_000_001)
    forecast = predictor.forecast()
    assert forecast is not None
    return forecast


@pytest.mark.parametrize("points", [2, 11, 101])
@pytest.mark.parametrize("frames", [("base_link", "inertial"), ("b", ""), ("body_7", "eci")])
def test_encoded_forecast_is_what_rclpy_serialises(points: int,
                                                   frames: tuple[str, str]) -> None:
    forecast = _forecast(points)
    body, inertial = frames
    messages = conv.ForecastMessages(body_frame_id=body, inertial_frame_id=inertial)
    encoder = codec.ForecastEncoder(body_frame_id=body, inertial_frame_id=inertial)
    multi, spin = messages.build(forecast)  # type: ignore[arg-type]
    multi_bytes, spin_bytes = encoder.encode(forecast)  # type: ignore[arg-type]
    assert deserialize_message(multi_bytes, MultiDOFJointTrajectory) == multi
    assert deserialize_message(spin_bytes, JointTrajectory) == spin
    assert len(multi_bytes) <= len(serialize_message(multi))
    back = deserialize_message(multi_bytes, MultiDOFJointTrajectory)
    assert len(back.points) == points
    assert back.points[-1].transforms[0].rotation.w == forecast.quaternion[-1][3]  # type: ignore[attr-defined]


def test_encoder_template_follows_the_forecast_times() -> None:
    encoder = codec.ForecastEncoder(body_frame_id="base_link", inertial_frame_id="inertial")
    messages = conv.ForecastMessages(body_frame_id="base_link", inertial_frame_id="inertial")
    for points in (101, 11, 101):  # a new template when the times change, and back
        forecast = _forecast(points)
        multi, _ = messages.build(forecast)  # type: ignore[arg-type]
        encoded = encoder.encode(forecast)[0]  # type: ignore[arg-type]
        assert deserialize_message(encoded, MultiDOFJointTrajectory) == multi


def _states() -> list[object]:
    from attitude_predictor.core.online import State

    q = np.array([0.1, -0.2, 0.3, 0.9273618495495704])
    base = {"stamp": 1765000000.25, "stamp_ns": 1_765_000_000_250_000_001, "quaternion": q,
            "omega": np.array([0.01, -0.02, 1.15]), "angular_acceleration": np.zeros(3)}
    a = np.array([[4e-6, 1e-7, 0.0], [1e-7, 3e-6, -2e-7], [0.0, -2e-7, 5e-6]])
    return [State(**base, rate_error_estimate=1e-5, attitude_error_estimate=2e-4),
            State(**base, rate_error_estimate=float("inf")),
            State(**base, rate_covariance=a * 1e-2, attitude_covariance=a)]


@pytest.mark.parametrize("frames", [("base_link", "inertial"), ("b", "eci_j2000")])
@pytest.mark.parametrize("index", [0, 1, 2])
def test_encoded_states_are_what_rclpy_serialises(index: int,
                                                  frames: tuple[str, str]) -> None:
    from geometry_msgs.msg import QuaternionStamped
    from nav_msgs.msg import Odometry

    state = _states()[index]
    body, inertial = frames
    encoder = codec.StateEncoder(body_frame_id=body, inertial_frame_id=inertial)
    odometry = conv.odometry_msg(state, inertial_frame_id=inertial,  # type: ignore[arg-type]
                                 body_frame_id=body)
    attitude = conv.attitude_msg(state, inertial_frame_id=inertial)  # type: ignore[arg-type]
    for _ in range(2):  # the template is reused
        assert deserialize_message(encoder.odometry(state), Odometry) == odometry  # type: ignore[arg-type]
        assert deserialize_message(encoder.attitude(state), QuaternionStamped) == attitude  # type: ignore[arg-type]
    assert len(encoder.odometry(state)) <= len(serialize_message(odometry))
