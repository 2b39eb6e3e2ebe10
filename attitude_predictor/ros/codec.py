"""CDR codec for the node's fixed-layout messages: Imu and WrenchStamped in, forecasts out.

The predictor node takes its inputs as raw CDR bytes (``raw=True`` subscriptions) and
publishes its trajectories as bytes, so no Python message object is built or walked on
the hot path. The layout is XCDR1 (the encapsulation ROS 2 middlewares use for these
types): a 4-byte encapsulation header (``00 01 00 00`` little endian, ``00 00 00 00`` big
endian), then the fields in declaration order, each primitive aligned to its size
counted from the end of the header, strings as a uint32 length (terminating NUL
included), the bytes and the NUL, sequences as a uint32 count and the elements.

* :func:`decode_imu` / :func:`decode_wrench` read the predictor's records
  (:class:`~attitude_predictor.core.online.intake.ImuMeasurement`,
  :class:`~attitude_predictor.core.online.intake.TorqueCommand`) straight from the bytes,
  the same records :func:`attitude_predictor.ros.conversions.imu_input` and
  ``torque_input`` build from message objects (tested against rclpy's own
  serialisation).
* :class:`StateEncoder` writes ``~/odometry`` (``nav_msgs/Odometry``) and ``~/attitude``
  (``geometry_msgs/QuaternionStamped``) of a predicted state into a template kept per
  frame ids; :func:`odometry_covariances` is the one definition of the odometry's
  covariance blocks (:func:`attitude_predictor.ros.conversions.odometry_msg` uses it).
* :class:`ForecastEncoder` lays out ``~/forecast`` (``MultiDOFJointTrajectory``) and
  ``~/spin_rate_forecast`` (``JointTrajectory``) once per point count and frame ids (a
  template) and then writes a forecast's numbers into it with one numpy assignment per
  field; the bytes are what rclpy's ``serialize_message`` gives for the same messages.

Needs no ROS: only ``struct`` and numpy.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.online import (
    Forecast,
    ImuMeasurement,
    State,
    TorqueCommand,
    stamp_ns,
)

__all__ = ["UNKNOWN_VARIANCE", "CodecError", "ForecastEncoder", "StateEncoder", "decode_imu",
           "decode_wrench", "header_stamp_ns", "odometry_covariances"]

#: Variance of the unknown position (m^2) and linear velocity (m^2/s^2) in ``~/odometry``.
UNKNOWN_VARIANCE = 1.0e12

_LE = b"\x00\x01"  # CDR_LE encapsulation id
_BE = b"\x00\x00"  # CDR_BE
_ORIGIN = 4  # alignment counts from the end of the encapsulation header


class CodecError(ValueError):
    """Bytes that are not a CDR message of the expected type (the message says where)."""


def _endian(data: bytes | bytearray | memoryview, what: str) -> str:
    if len(data) < _ORIGIN + 12:
        raise CodecError(f"{what}: {len(data)} bytes is shorter than a header")
    kind = bytes(data[0:2])
    if kind == _LE:
        return "<"
    if kind == _BE:
        return ">"
    raise CodecError(f"{what}: encapsulation {kind.hex()} is not plain CDR (0001 or 0000)")


def _header(data: Any, order: str, what: str) -> tuple[int, int, str, int]:
    """(sec, nanosec, frame_id, offset after the header, relative to the origin)."""
    sec, nanosec, length = struct.unpack_from(order + "iII", data, _ORIGIN)
    start = _ORIGIN + 12
    end = start + length
    if length == 0 or end > len(data):
        raise CodecError(f"{what}: frame_id length {length} does not fit {len(data)} bytes")
    frame = bytes(data[start:end - 1]).decode("utf-8", errors="replace")
    offset = end - _ORIGIN
    return sec, nanosec, frame, offset + (-offset % 8)


def header_stamp_ns(data: bytes | bytearray | memoryview) -> int | None:
    """The header stamp of a serialised stamped message, integer ns (None: invalid)."""
    order = _endian(data, "stamped message")
    sec, nanosec = struct.unpack_from(order + "iI", data, _ORIGIN)
    return stamp_ns(sec, nanosec)


_IMU_DOUBLES = 4 + 9 + 3 + 9 + 3 + 9  # orientation, its covariance, rates, ..., lin. acc.
_IMU_STRUCTS = {order: struct.Struct(order + f"{_IMU_DOUBLES}d") for order in "<>"}
_WRENCH_STRUCTS = {order: struct.Struct(order + "6d") for order in "<>"}


def decode_imu(data: bytes | bytearray | memoryview) -> ImuMeasurement:
    """``sensor_msgs/Imu`` CDR bytes -> the predictor's record (as ``imu_input``)."""
    order = _endian(data, "sensor_msgs/Imu")
    sec, nanosec, frame, offset = _header(data, order, "sensor_msgs/Imu")
    layout = _IMU_STRUCTS[order]
    if _ORIGIN + offset + layout.size > len(data):
        raise CodecError(f"sensor_msgs/Imu: {len(data)} bytes, the fields need "
                         f"{_ORIGIN + offset + layout.size}")
    v = layout.unpack_from(data, _ORIGIN + offset)
    return ImuMeasurement(
        stamp_ns=stamp_ns(sec, nanosec), frame_id=frame, rates=v[13:16],
        orientation=v[0:4], orientation_known=v[4] != -1.0,
        angular_velocity_covariance=v[16:25], orientation_covariance=v[4:13])


def decode_wrench(data: bytes | bytearray | memoryview, *,
                  late_joiner: bool = False) -> TorqueCommand:
    """``geometry_msgs/WrenchStamped`` CDR bytes -> the predictor's record (force ignored;
    as ``torque_input``)."""
    order = _endian(data, "geometry_msgs/WrenchStamped")
    sec, nanosec, frame, offset = _header(data, order, "geometry_msgs/WrenchStamped")
    layout = _WRENCH_STRUCTS[order]
    if _ORIGIN + offset + layout.size > len(data):
        raise CodecError(f"geometry_msgs/WrenchStamped: {len(data)} bytes, the fields need "
                         f"{_ORIGIN + offset + layout.size}")
    v = layout.unpack_from(data, _ORIGIN + offset)
    return TorqueCommand(stamp_ns=stamp_ns(sec, nanosec), frame_id=frame, torque=v[3:6],
                         late_joiner=late_joiner)


class _Writer:
    """Builds a little-endian CDR template and records where the doubles go."""

    def __init__(self) -> None:
        self.buf = bytearray(b"\x00\x01\x00\x00")

    def _align(self, size: int) -> None:
        self.buf.extend(b"\x00" * (-(len(self.buf) - _ORIGIN) % size))

    def u32(self, value: int) -> None:
        self._align(4)
        self.buf.extend(struct.pack("<I", value))

    def i32(self, value: int) -> None:
        self._align(4)
        self.buf.extend(struct.pack("<i", value))

    def header(self, frame: str) -> None:
        """``std_msgs/Header``: a zero stamp (:meth:`_Template.stamp` writes it) and
        ``frame``."""
        self.i32(0)
        self.u32(0)
        self.string(frame)

    def string(self, text: str) -> None:
        raw = text.encode("utf-8") + b"\x00"
        self.u32(len(raw))
        self.buf.extend(raw)

    def doubles(self, count: int) -> int:
        """``count`` zero doubles; returns the index of the first in 8-byte units from
        the origin."""
        self._align(8)
        index = (len(self.buf) - _ORIGIN) // 8
        self.buf.extend(b"\x00" * (8 * count))
        return index

    def duration(self, t: float) -> None:
        sec, nanosec = divmod(round(t * 1e9), 1_000_000_000)
        self.i32(int(sec))
        self.u32(int(nanosec))


class _Template:
    """One serialised message with index arrays of its number fields."""

    def __init__(self, writer: _Writer, fields: dict[str, NDArray[np.intp]]) -> None:
        self.size = len(writer.buf)
        padded = writer.buf + b"\x00" * (-(self.size - _ORIGIN) % 8)
        self.buf = padded
        self.doubles = np.frombuffer(self.buf, dtype="<f8", offset=_ORIGIN)
        self.fields = fields

    def stamp(self, epoch_ns: int) -> None:
        sec, nanosec = divmod(int(epoch_ns), 1_000_000_000)
        struct.pack_into("<iI", self.buf, _ORIGIN, sec, nanosec)

    def bytes(self) -> bytes:
        return bytes(memoryview(self.buf)[:self.size])


def _multi_template(times: Sequence[float], frame: str, joint: str) -> _Template:
    w = _Writer()
    w.header(frame)
    w.u32(1)
    w.string(joint)
    w.u32(len(times))
    rotation: list[int] = []
    rate: list[int] = []
    acceleration: list[int] = []
    for t in times:
        w.u32(1)  # transforms
        rotation.append(w.doubles(7) + 3)  # translation, rotation (x y z w)
        w.u32(1)  # velocities
        rate.append(w.doubles(6) + 3)  # linear, angular
        w.u32(1)  # accelerations
        acceleration.append(w.doubles(6) + 3)
        w.duration(t)
    def spread(starts: list[int], width: int) -> NDArray[np.intp]:
        return (np.asarray(starts, dtype=np.intp)[:, None] + np.arange(width)).ravel()
    return _Template(w, {"quaternion": spread(rotation, 4), "omega": spread(rate, 3),
                         "angular_acceleration": spread(acceleration, 3)})


def _spin_template(times: Sequence[float], frame: str, joint: str) -> _Template:
    w = _Writer()
    w.header(frame)
    w.u32(1)
    w.string(joint)
    w.u32(len(times))
    angle: list[int] = []
    rate: list[int] = []
    acceleration: list[int] = []
    for t in times:
        for column in (angle, rate, acceleration):
            w.u32(1)
            column.append(w.doubles(1))
        w.u32(0)  # effort
        w.duration(t)
    return _Template(w, {"spin_angle": np.asarray(angle, dtype=np.intp),
                         "spin_rate": np.asarray(rate, dtype=np.intp),
                         "spin_acceleration": np.asarray(acceleration, dtype=np.intp)})


class ForecastEncoder:
    """``~/forecast`` and ``~/spin_rate_forecast`` of a forecast as CDR bytes.

    The same messages as :class:`attitude_predictor.ros.conversions.ForecastMessages`
    (header stamp = the forecast epoch, frame = ``inertial_frame_id``, joint =
    ``body_frame_id`` / ``spin``, ``time_from_start`` from the forecast times), written
    into a template kept per point times.
    """

    def __init__(self, *, body_frame_id: str, inertial_frame_id: str,
                 spin_joint: str = "spin") -> None:
        self.body_frame_id = body_frame_id
        self.inertial_frame_id = inertial_frame_id
        self.spin_joint = spin_joint
        self._times: NDArray[np.float64] | None = None
        self._multi: _Template | None = None
        self._spin: _Template | None = None

    def _templates(self, times: NDArray[np.float64]) -> tuple[_Template, _Template]:
        if (self._multi is None or self._spin is None or self._times is None
                or self._times.shape != times.shape or not np.array_equal(self._times, times)):
            listed = times.tolist()
            self._multi = _multi_template(listed, self.inertial_frame_id, self.body_frame_id)
            self._spin = _spin_template(listed, self.inertial_frame_id, self.spin_joint)
            self._times = np.array(times, dtype=np.float64)
        return self._multi, self._spin

    def encode(self, forecast: Forecast) -> tuple[bytes, bytes]:
        """(``MultiDOFJointTrajectory`` bytes, ``JointTrajectory`` bytes)."""
        multi, spin = self._templates(np.asarray(forecast.times, dtype=np.float64))
        multi.stamp(forecast.epoch_ns)
        spin.stamp(forecast.epoch_ns)
        fields = multi.fields
        values = multi.doubles
        values[fields["quaternion"]] = np.asarray(forecast.quaternion).ravel()
        values[fields["omega"]] = np.asarray(forecast.omega).ravel()
        values[fields["angular_acceleration"]] = np.asarray(
            forecast.angular_acceleration).ravel()
        fields, values = spin.fields, spin.doubles
        values[fields["spin_angle"]] = forecast.spin_angle
        values[fields["spin_rate"]] = forecast.spin_rate
        values[fields["spin_acceleration"]] = forecast.spin_acceleration
        return multi.bytes(), spin.bytes()


# --- predicted states --------------------------------------------------------------------------


def _finite_square(value: float) -> float:
    """``value**2`` for the covariance diagonal; 0 (unknown) if it is not finite."""
    square = float(value) ** 2
    return square if math.isfinite(square) else 0.0


def odometry_covariances(state: State) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``~/odometry``'s ``pose.covariance`` and ``twist.covariance`` (36 each, row-major
    6x6: x, y, z, rotation about x, y, z) of a predicted state.

    Position and linear velocity are unknown (:data:`UNKNOWN_VARIANCE`). The rotation
    blocks: the forecast covariance where the state has one, the attitude about the header
    frame's axes (``dtheta_I = C dtheta_body``), the rates in the body frame (the twist's,
    ``child_frame_id``); else the squared truncation-error estimates on the diagonal."""
    pose = np.zeros((6, 6))
    twist = np.zeros((6, 6))
    for i in range(3):
        pose[i, i] = twist[i, i] = UNKNOWN_VARIANCE
    if state.attitude_covariance is not None and state.rate_covariance is not None:
        c = quat.to_matrix(state.quaternion)
        pose[3:, 3:] = c @ state.attitude_covariance @ c.T
        twist[3:, 3:] = state.rate_covariance
    else:
        attitude_var = _finite_square(state.attitude_error_estimate)
        rate_var = _finite_square(state.rate_error_estimate)
        for i in range(3, 6):
            pose[i, i] = attitude_var
            twist[i, i] = rate_var
    return pose.reshape(36), twist.reshape(36)


def _odometry_template(frame: str, child: str) -> _Template:
    w = _Writer()
    w.header(frame)
    w.string(child)
    first = w.doubles(3 + 4 + 36 + 3 + 3 + 36)  # position, orientation, covariance, twist
    def span(start: int, width: int) -> NDArray[np.intp]:
        return np.arange(first + start, first + start + width, dtype=np.intp)
    return _Template(w, {"quaternion": span(3, 4), "pose_covariance": span(7, 36),
                         "omega": span(46, 3), "twist_covariance": span(49, 36)})


def _attitude_template(frame: str) -> _Template:
    w = _Writer()
    w.header(frame)
    first = w.doubles(4)
    return _Template(w, {"quaternion": np.arange(first, first + 4, dtype=np.intp)})


class StateEncoder:
    """``~/odometry`` and ``~/attitude`` of a predicted state as CDR bytes: the messages
    of :func:`attitude_predictor.ros.conversions.odometry_msg` and ``attitude_msg`` (header
    stamp = the state's, frame = ``inertial_frame_id``, child frame = ``body_frame_id``)."""

    def __init__(self, *, body_frame_id: str, inertial_frame_id: str) -> None:
        self._odometry = _odometry_template(inertial_frame_id, body_frame_id)
        self._attitude = _attitude_template(inertial_frame_id)

    def odometry(self, state: State) -> bytes:
        template = self._odometry
        template.stamp(state.stamp_ns)
        fields, values = template.fields, template.doubles
        pose, twist = odometry_covariances(state)
        values[fields["quaternion"]] = state.quaternion
        values[fields["omega"]] = state.omega
        values[fields["pose_covariance"]] = pose
        values[fields["twist_covariance"]] = twist
        return template.bytes()

    def attitude(self, state: State) -> bytes:
        template = self._attitude
        template.stamp(state.stamp_ns)
        template.doubles[template.fields["quaternion"]] = state.quaternion
        return template.bytes()
