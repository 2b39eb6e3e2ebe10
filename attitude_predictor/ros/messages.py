"""The messages the simulator and the torque profile publish, built once for two message sets.

``simulator_node`` and ``torque_profile_node`` publish rclpy message objects; ``record``
writes the same messages into a bag through the ``rosbags`` typestore. Each builder
here takes ``types``, a function from a type name (``"sensor_msgs/msg/Imu"``) to its
message class, and fills the message by keyword, which both message sets accept:
:func:`rclpy_types` for the nodes, ``bag.messages.typestore_types`` for bags. So a
recorded bag and a live run carry the same field contents by construction.

Stamps are integer nanoseconds (:func:`stamp_ns_of`: float seconds rounded to the
nearest nanosecond, as ``conversions.seconds_to_stamp`` rounds them).

This module imports no message package itself: the node processes import rclpy's,
``record`` the typestore, and neither pulls in the other.
"""

from __future__ import annotations

import functools
import importlib
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from attitude_predictor.core.simulation import ImuSample, TorqueCommand, TruthSample

__all__ = [
    "MessageTypes",
    "header",
    "imu_message",
    "quaternion",
    "rclpy_types",
    "stamp_ns_of",
    "tf_message",
    "torque_message",
    "truth_message",
    "vector3",
]

MessageTypes = Callable[[str], Any]
_NS = 1_000_000_000


@functools.cache
def _rclpy_class(name: str) -> Any:
    package, kind, type_name = name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), type_name)


def rclpy_types(name: str) -> Any:
    """The rclpy message class of ``name`` (``"pkg/msg/Type"``)."""
    return _rclpy_class(name)


def stamp_ns_of(t: float) -> int:
    """Float seconds -> integer nanoseconds (nearest); ValueError if not finite."""
    if not math.isfinite(t):
        raise ValueError(f"cannot convert non-finite time {t!r} to a stamp")
    return round(t * 1e9)


def header(types: MessageTypes, stamp_ns: int, frame_id: str) -> Any:
    """``std_msgs/Header`` stamped ``stamp_ns`` (integer ns)."""
    sec, nanosec = divmod(int(stamp_ns), _NS)
    return types("std_msgs/msg/Header")(
        stamp=types("builtin_interfaces/msg/Time")(sec=int(sec), nanosec=int(nanosec)),
        frame_id=frame_id)


def vector3(types: MessageTypes, v: Sequence[float] | Any) -> Any:
    """``geometry_msgs/Vector3`` from a 3-sequence."""
    return types("geometry_msgs/msg/Vector3")(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def quaternion(types: MessageTypes, q: Sequence[float] | Any) -> Any:
    """``geometry_msgs/Quaternion`` from (x, y, z, w)."""
    return types("geometry_msgs/msg/Quaternion")(x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                                w=float(q[3]))


def _array(values: Sequence[float] | Any, size: int) -> np.ndarray[Any, np.dtype[np.float64]]:
    arr = np.asarray(values, dtype=np.float64).reshape(-1)
    if arr.shape != (size,):
        raise ValueError(f"expected {size} numbers, got {arr.shape}")
    return arr


def torque_message(types: MessageTypes, command: TorqueCommand, *, frame_id: str) -> Any:
    """``geometry_msgs/WrenchStamped``: the torque (N m, body frame), zero force, stamped
    with the time it takes effect."""
    wrench = types("geometry_msgs/msg/Wrench")(force=vector3(types, (0.0, 0.0, 0.0)),
                                               torque=vector3(types, command.torque))
    return types("geometry_msgs/msg/WrenchStamped")(
        header=header(types, stamp_ns_of(command.time), frame_id), wrench=wrench)


def imu_message(types: MessageTypes, sample: ImuSample, *, frame_id: str) -> Any:
    """``sensor_msgs/Imu`` of one sample: identity orientation when the IMU gives none
    (then ``orientation_covariance[0] = -1``, REP-145)."""
    orientation = sample.orientation if sample.orientation is not None else (0.0, 0.0, 0.0, 1.0)
    return types("sensor_msgs/msg/Imu")(
        header=header(types, stamp_ns_of(sample.time), frame_id),
        orientation=quaternion(types, orientation),
        orientation_covariance=_array(sample.orientation_covariance, 9),
        angular_velocity=vector3(types, sample.angular_velocity),
        angular_velocity_covariance=_array(sample.angular_velocity_covariance, 9),
        linear_acceleration=vector3(types, sample.linear_acceleration),
        linear_acceleration_covariance=_array(sample.linear_acceleration_covariance, 9))


def truth_message(types: MessageTypes, sample: TruthSample, *, frame_id: str,
                  child_frame_id: str) -> Any:
    """``nav_msgs/Odometry`` of the true state: attitude and body rates; position and linear
    velocity zero; covariances zero (exact)."""
    zero = (0.0, 0.0, 0.0)
    pose = types("geometry_msgs/msg/PoseWithCovariance")(
        pose=types("geometry_msgs/msg/Pose")(
            position=types("geometry_msgs/msg/Point")(x=0.0, y=0.0, z=0.0),
            orientation=quaternion(types, sample.quaternion)),
        covariance=np.zeros(36))
    twist = types("geometry_msgs/msg/TwistWithCovariance")(
        twist=types("geometry_msgs/msg/Twist")(linear=vector3(types, zero),
                                               angular=vector3(types, sample.omega)),
        covariance=np.zeros(36))
    return types("nav_msgs/msg/Odometry")(
        header=header(types, stamp_ns_of(sample.time), frame_id),
        child_frame_id=child_frame_id, pose=pose, twist=twist)


def tf_message(types: MessageTypes, stamp_ns: int, q: Sequence[float] | Any, *,
               frame_id: str, child_frame_id: str) -> Any:
    """``tf2_msgs/TFMessage`` with one transform ``frame_id -> child_frame_id``: the
    attitude (body-to-inertial quaternion, x y z w) as rotation, zero translation."""
    transform = types("geometry_msgs/msg/TransformStamped")(
        header=header(types, stamp_ns, frame_id), child_frame_id=child_frame_id,
        transform=types("geometry_msgs/msg/Transform")(
            translation=vector3(types, (0.0, 0.0, 0.0)), rotation=quaternion(types, q)))
    return types("tf2_msgs/msg/TFMessage")(transforms=[transform])
