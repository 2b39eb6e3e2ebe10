"""Message <-> core-type conversions for the nodes (and the replay).

Inputs are raw CDR bytes (the node's ``raw=True`` subscriptions, decoded by
:mod:`attitude_predictor.ros.codec` without building a message object) or messages, read
by attribute only (``msg.header.stamp.sec``, ``msg.angular_velocity.x``,
...), so the same functions take rclpy messages and the ``rosbags`` deserialised ones.
They build the predictor's records (:class:`~attitude_predictor.core.online.intake.
ImuMeasurement`, :class:`~attitude_predictor.core.online.intake.TorqueCommand`) with
the stamp converted once to integer nanoseconds; the rules about what is acceptable
(finite, unit, frame, stamps) live in :mod:`attitude_predictor.core.online`, in one
place. Output stamps are built from integer nanoseconds where the core gives them
(``Forecast.epoch_ns``, ``State.stamp_ns``).

Outputs are built for speed: :class:`ForecastMessages` keeps one preallocated
``MultiDOFJointTrajectory`` and ``JointTrajectory`` per point count and only rewrites
the numbers (a 101-point trajectory built message by message costs ~4 ms of Python,
the reuse ~0.2 ms; serialisation in ``publish`` is on top of that). Messages it returns
are overwritten by its next call: publish (or copy) them first.

Odometry (``~/odometry``): the predictor knows attitude and body rates only. Position and
linear velocity are zero and unknown: their diagonal covariance entries are
:data:`UNKNOWN_VARIANCE` = 1e12 (m^2 and m^2/s^2, a standard deviation of 1000 km and
1000 km/s). Finite, because nav_msgs/Odometry has no "not provided" marker (the -1 of
sensor_msgs/Imu is not a convention there: filters such as robot_localization take
absolute values and would read -1 as known to 1 m); large, so that any filter fusing it
gives it no weight against a real position source (the square of 1000 km outweighs
any orbit-determination error by orders of magnitude, and 1e12 is still far from the
float64 range so products with it stay finite). The
orientation block (``pose.covariance`` rows/columns 3-5) is the forecast covariance of
the attitude at the stamp (rad^2, :mod:`attitude_predictor.core.covariance`: measurement
noise, inertia and torque uncertainty, the truncation-error estimate as a floor), about
the header frame's axes; the angular-rate block (``twist.covariance`` rows/columns 3-5)
that of the rates (rad^2/s^2), body frame. Where no covariance could be computed, their
diagonals are the squares of the truncation-error estimates (0 at the rectification
itself and on numerical segments).
``header.frame_id`` is the inertial frame, ``child_frame_id`` the body
frame, ``twist`` is in the body frame (as nav_msgs/Odometry defines it).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration, Time  # type: ignore[import-untyped, unused-ignore]
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # type: ignore[import-untyped, unused-ignore]
from geometry_msgs.msg import Quaternion, QuaternionStamped, Transform, Twist, Vector3  # type: ignore[import-untyped, unused-ignore]
from nav_msgs.msg import Odometry  # type: ignore[import-untyped, unused-ignore]
from trajectory_msgs.msg import (  # type: ignore[import-untyped, unused-ignore]
    JointTrajectory,
    JointTrajectoryPoint,
    MultiDOFJointTrajectory,
    MultiDOFJointTrajectoryPoint,
)

from attitude_predictor.core.online import (
    REASONS,
    RESET_REASONS,
    Forecast,
    ImuMeasurement,
    OnlinePredictor,
    Outcome,
    State,
    TorqueCommand,
    stamp_ns,
)
from attitude_predictor.ros import codec

__all__ = [
    "PREDICTION_STATUS",
    "SPIN_JOINT",
    "SPIN_STATUS",
    "ForecastMessages",
    "attitude_msg",
    "diagnostic_array",
    "duration_msg",
    "feed_imu",
    "feed_torque",
    "imu_input",
    "ns_to_stamp",
    "odometry_msg",
    "prediction_status",
    "quaternion_msg",
    "seconds_to_stamp",
    "spin_rate_status",
    "stamp_to_ns",
    "stamp_to_seconds",
    "torque_input",
    "vector3",
]

PREDICTION_STATUS = "attitude_predictor: prediction"
SPIN_STATUS = "attitude_predictor: spin rate"
SPIN_JOINT = "spin"
UNKNOWN_VARIANCE = codec.UNKNOWN_VARIANCE


# --- stamps and small types ------------------------------------------------------------------


def stamp_to_seconds(stamp: Any) -> float:
    """``builtin_interfaces/Time`` (or ``Duration``) -> float seconds."""
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def stamp_to_ns(stamp: Any) -> int | None:
    """``builtin_interfaces/Time`` -> integer nanoseconds (None: not a valid stamp; see
    :func:`attitude_predictor.core.online.intake.stamp_ns`)."""
    return stamp_ns(stamp.sec, stamp.nanosec)


def ns_to_stamp(t_ns: int) -> Time:
    """Integer nanoseconds -> ``builtin_interfaces/Time`` (nanosec in [0, 1e9))."""
    sec, nanosec = divmod(int(t_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def seconds_to_stamp(t: float) -> Time:
    """Float seconds -> ``builtin_interfaces/Time`` (nanosec in [0, 1e9))."""
    sec, nanosec = _split(t)
    return Time(sec=sec, nanosec=nanosec)


def duration_msg(t: float) -> Duration:
    """Float seconds -> ``builtin_interfaces/Duration``."""
    sec, nanosec = _split(t)
    return Duration(sec=sec, nanosec=nanosec)


def _split(t: float) -> tuple[int, int]:
    if not math.isfinite(t):
        raise ValueError(f"cannot convert non-finite time {t!r} to a stamp")
    total_ns = round(t * 1e9)
    sec, nanosec = divmod(total_ns, 1_000_000_000)
    return int(sec), int(nanosec)


def vector3(x: Sequence[float] | Any) -> Vector3:
    """3-sequence -> ``geometry_msgs/Vector3``."""
    return Vector3(x=float(x[0]), y=float(x[1]), z=float(x[2]))


def quaternion_msg(q: Sequence[float] | Any) -> Quaternion:
    """(x, y, z, w) -> ``geometry_msgs/Quaternion``."""
    return Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))


# --- inputs ----------------------------------------------------------------------------------


def imu_input(msg: Any) -> ImuMeasurement:
    """The predictor's record of an Imu message or its CDR bytes (no validation beyond
    the stamp's range: the predictor decides)."""
    if isinstance(msg, (bytes, bytearray, memoryview)):
        return codec.decode_imu(msg)
    w, q = msg.angular_velocity, msg.orientation
    return ImuMeasurement(
        stamp_ns=stamp_to_ns(msg.header.stamp), frame_id=str(msg.header.frame_id),
        rates=(float(w.x), float(w.y), float(w.z)),
        orientation=(float(q.x), float(q.y), float(q.z), float(q.w)),
        orientation_known=float(msg.orientation_covariance[0]) != -1.0,
        angular_velocity_covariance=_covariance(msg.angular_velocity_covariance),
        orientation_covariance=_covariance(msg.orientation_covariance))


def _covariance(values: Any) -> tuple[float, ...]:
    """A covariance field as floats; () if it is not numbers (the predictor falls back)."""
    try:
        return tuple(float(v) for v in values)
    except (TypeError, ValueError):
        return ()


def torque_input(msg: Any, *, late_joiner: bool = False) -> TorqueCommand:
    """The predictor's record of a WrenchStamped message (force ignored);
    ``late_joiner``: delivered by transient-local durability after the node started.
    ``msg`` may be the message's CDR bytes."""
    if isinstance(msg, (bytes, bytearray, memoryview)):
        return codec.decode_wrench(msg, late_joiner=late_joiner)
    t = msg.wrench.torque
    return TorqueCommand(stamp_ns=stamp_to_ns(msg.header.stamp),
                         frame_id=str(msg.header.frame_id),
                         torque=(float(t.x), float(t.y), float(t.z)), late_joiner=late_joiner)


def feed_imu(predictor: OnlinePredictor, msg: Any, *, now_ns: int) -> Outcome:
    """Give an Imu message to the predictor; ``now_ns``: the node clock or the record time."""
    return predictor.add_imu(imu_input(msg), now_ns=now_ns)


def feed_torque(predictor: OnlinePredictor, msg: Any, *, now_ns: int,
                late_joiner: bool = False) -> Outcome:
    """Give a WrenchStamped torque command to the predictor; ``late_joiner``: it came by
    the transient-local route (kept by its publisher for nodes that start later)."""
    return predictor.add_torque_command(torque_input(msg, late_joiner=late_joiner),
                                        now_ns=now_ns)


# --- forecasts -------------------------------------------------------------------------------


class ForecastMessages:
    """Builds ``~/forecast`` and ``~/spin_rate_forecast`` into reused message objects."""

    def __init__(self, *, body_frame_id: str, inertial_frame_id: str) -> None:
        self.body_frame_id = body_frame_id
        self.inertial_frame_id = inertial_frame_id
        self._times: list[float] = []
        self._multi = MultiDOFJointTrajectory()
        self._spin = JointTrajectory()
        self._rotations: list[Any] = []
        self._rates: list[Any] = []
        self._accelerations: list[Any] = []
        self._spin_points: list[Any] = []

    def _allocate(self, times: list[float]) -> None:
        self._times = times
        multi = MultiDOFJointTrajectory()
        multi.header.frame_id = self.inertial_frame_id
        multi.joint_names = [self.body_frame_id]
        spin = JointTrajectory()
        spin.header.frame_id = self.inertial_frame_id
        spin.joint_names = [SPIN_JOINT]
        points, spin_points = [], []
        for t in times:
            point = MultiDOFJointTrajectoryPoint(
                transforms=[Transform()], velocities=[Twist()], accelerations=[Twist()],
                time_from_start=duration_msg(t))
            points.append(point)
            spin_points.append(JointTrajectoryPoint(time_from_start=duration_msg(t)))
        multi.points = points
        spin.points = spin_points
        self._multi, self._spin = multi, spin
        self._rotations = [p.transforms[0].rotation for p in points]
        self._rates = [p.velocities[0].angular for p in points]
        self._accelerations = [p.accelerations[0].angular for p in points]
        self._spin_points = spin_points

    def build(self, forecast: Forecast) -> tuple[MultiDOFJointTrajectory, JointTrajectory]:
        """Both trajectories for ``forecast`` (header stamp = its epoch)."""
        times = forecast.times.tolist()
        if times != self._times:
            self._allocate(times)
        stamp = ns_to_stamp(forecast.epoch_ns)
        self._multi.header.stamp = stamp
        self._spin.header.stamp = stamp
        for r, (x, y, z, w) in zip(self._rotations, forecast.quaternion.tolist(), strict=True):
            r.x, r.y, r.z, r.w = x, y, z, w
        for v, (x, y, z) in zip(self._rates, forecast.omega.tolist(), strict=True):
            v.x, v.y, v.z = x, y, z
        for v, (x, y, z) in zip(self._accelerations, forecast.angular_acceleration.tolist(),
                                strict=True):
            v.x, v.y, v.z = x, y, z
        for p, angle, rate, acc in zip(self._spin_points, forecast.spin_angle.tolist(),
                                       forecast.spin_rate.tolist(),
                                       forecast.spin_acceleration.tolist(), strict=True):
            p.positions = [angle]
            p.velocities = [rate]
            p.accelerations = [acc]
        return self._multi, self._spin


# --- states ----------------------------------------------------------------------------------


def attitude_msg(state: State, *, inertial_frame_id: str) -> QuaternionStamped:
    """``~/attitude``: the predicted attitude at ``state.stamp``."""
    msg = QuaternionStamped()
    msg.header.stamp = ns_to_stamp(state.stamp_ns)
    msg.header.frame_id = inertial_frame_id
    msg.quaternion = quaternion_msg(state.quaternion)
    return msg


def odometry_msg(state: State, *, inertial_frame_id: str, body_frame_id: str) -> Odometry:
    """``~/odometry``: attitude and body rates; position unknown (see the module doc)."""
    msg = Odometry()
    msg.header.stamp = ns_to_stamp(state.stamp_ns)
    msg.header.frame_id = inertial_frame_id
    msg.child_frame_id = body_frame_id
    msg.pose.pose.orientation = quaternion_msg(state.quaternion)
    msg.twist.twist.angular = vector3(state.omega)
    pose_cov, twist_cov = codec.odometry_covariances(state)
    msg.pose.covariance = pose_cov
    msg.twist.covariance = twist_cov
    return msg


# --- diagnostics -----------------------------------------------------------------------------


def _number(value: float) -> str:
    return f"{value:.9g}" if math.isfinite(value) else ("inf" if value > 0 else "-inf")


def _status(name: str, level: bytes, message: str, hardware_id: str,
            values: Iterable[tuple[str, str]]) -> DiagnosticStatus:
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                            values=[KeyValue(key=k, value=v) for k, v in values])


def prediction_status(predictor: OnlinePredictor, forecast: Forecast | None, *,
                      now: float, hardware_id: str) -> DiagnosticStatus:
    """``attitude_predictor: prediction``: quality of the last forecast, inputs, counters.

    Counter keys: ``accepted`` (and ``accepted.<input>``), ``rejected.<reason>`` for every
    reason in :data:`REASONS`, ``lost`` (best estimate of messages that never arrived:
    the largest of the three counts below, which overlap), ``lost.gaps`` (inferred from
    IMU stamp gaps), ``lost.sequence`` (jumps in the publishers' sequence numbers),
    ``lost.qos`` (middleware message-lost events), ``dropouts`` (IMU pauses longer than
    ``stale_warn_after``), ``imu_period_s`` (running median IMU spacing), ``resets``,
    ``resets.<reason>`` (``time_jump``, ``gap``), ``reinitialisations``,
    ``propagation_failures``, ``renormalized``, ``history_truncated``,
    ``duplicates`` (identical repeats of a kept command), ``work_limited`` (forecasts
    whose rectify interval was lengthened to stay within ``max_propagation_segments``),
    ``attitude_known`` (false after a gap too long to bridge until a measurement carries
    an orientation: ``~/attitude``, ``~/odometry`` and ``~/forecast`` are withheld).
    Forecast keys: ``attitude_error_estimate_rad`` and
    ``rate_error_estimate_rad_s`` (the largest truncation-error estimate over the last
    forecast), ``order_used`` ("rate_order,attitude_order") and
    ``rectify_interval_used`` (s) it was computed with (the automatic choice when
    tolerances are set), ``rectification`` (reset, weighted or filter),
    ``attitude_sigma_at_horizon_rad`` and ``rate_sigma_at_horizon_rad_s`` (the largest
    predicted 1-sigma at the forecast horizon, from the forecast covariance) and
    ``covariance_valid_at_horizon``.

    Level: ERROR when the last measurement is older than ``stale_error_after``; WARN when
    older than ``stale_warn_after``, before the first measurement, while the attitude
    is unknown, or when the last forecast fell back to the numerical propagator
    (``valid`` false); OK otherwise.
    """
    cfg = predictor.config
    counters = predictor.counters()
    status = predictor.measurement_status(now)
    age = predictor.last_measurement_age(now)
    level, message = DiagnosticStatus.OK, "predicting"
    if status == "none":
        level, message = DiagnosticStatus.WARN, "no measurement yet"
    elif status == "lost":
        level, message = DiagnosticStatus.ERROR, (
            f"no measurement for {age:.3g} s (> stale_error_after {cfg.stale_error_after:g} s)")
    elif status == "stale":
        level, message = DiagnosticStatus.WARN, (
            f"no measurement for {age:.3g} s (> stale_warn_after {cfg.stale_warn_after:g} s)")
    elif not predictor.attitude_known:
        level, message = DiagnosticStatus.WARN, (
            "attitude unknown (a gap too long to bridge, no orientation since): "
            "~/attitude, ~/odometry and ~/forecast withheld; rates still forecast")
    elif forecast is not None and not forecast.valid:
        level, message = DiagnosticStatus.WARN, "outside validity: numerical fallback in use"
    values: list[tuple[str, str]] = [
        ("eps", _number(forecast.eps) if forecast else "none"),
        ("valid", str(forecast.valid).lower() if forecast else "none"),
        ("method", forecast.method_used if forecast else "none"),
        ("last_measurement_age_s", _number(age) if age is not None else "none"),
        ("measurement_status", status),
        ("accepted", str(counters.accepted)),
    ]
    values.extend((f"accepted.{name}", str(c.accepted)) for name, c in counters.inputs.items())
    rejected = counters.rejected
    values.extend((f"rejected.{reason}", str(rejected.get(reason, 0))) for reason in REASONS)
    period = predictor.imu_period
    values.extend([
        ("lost", str(counters.lost)),
        ("lost.gaps", str(counters.lost_gaps)),
        ("lost.sequence", str(counters.lost_sequence)),
        ("lost.qos", str(counters.lost_qos)),
        ("dropouts", str(counters.dropouts)),
        ("imu_period_s", _number(period) if period is not None else "none"),
        ("resets", str(counters.resets)),
        *((f"resets.{reason}", str(counters.resets_by_reason.get(reason, 0)))
          for reason in RESET_REASONS),
        ("reinitialisations", str(counters.reinitialisations)),
        ("propagation_failures", str(counters.propagation_failures)),
        ("renormalized", str(counters.renormalized)),
        ("history_truncated", str(counters.history_truncated)),
        ("duplicates", str(counters.duplicates)),
        ("work_limited", str(counters.work_limited)),
        ("attitude_known", str(predictor.attitude_known).lower()),
        ("forecast_epoch", _number(forecast.epoch) if forecast else "none"),
        ("attitude_error_estimate_rad", _estimate(forecast.attitude_error_estimate)
         if forecast else "none"),
        ("rate_error_estimate_rad_s", _estimate(forecast.rate_error_estimate)
         if forecast else "none"),
        ("order_used", f"{forecast.rate_order},{forecast.attitude_order}"
         if forecast else "none"),
        ("rectify_interval_used", _number(forecast.rectify_interval) if forecast else "none"),
        ("rectification", cfg.rectification),
        ("attitude_sigma_at_horizon_rad", _sigma(forecast.attitude_covariance)
         if forecast else "none"),
        ("rate_sigma_at_horizon_rad_s", _sigma(forecast.rate_covariance)
         if forecast else "none"),
        ("covariance_valid_at_horizon", str(bool(forecast.covariance_valid[-1])).lower()
         if forecast is not None and forecast.covariance_valid is not None else "none"),
    ])
    return _status(PREDICTION_STATUS, level, message, hardware_id, values)


def _sigma(covariance: Any) -> str:
    """The largest 1-sigma (square root of the largest eigenvalue) of a forecast's
    covariance at its last point ("none" without a covariance)."""
    if covariance is None or len(covariance) == 0:
        return "none"
    return _number(math.sqrt(max(0.0, float(np.max(np.linalg.eigvalsh(covariance[-1]))))))


def _estimate(values: Any) -> str:
    """The largest value of a forecast's error estimate ("none" when it has none)."""
    if values is None or len(values) == 0:
        return "none"
    return _number(float(max(values)))


def spin_rate_status(predictor: OnlinePredictor, forecast: Forecast | None, *,
                     hardware_id: str) -> DiagnosticStatus:
    """``attitude_predictor: spin rate``: WARN with ``predicted_crossing_s`` (s after the
    forecast epoch) when the forecast spin rate leaves [spin_rate_min, spin_rate_max]."""
    cfg = predictor.config
    values: list[tuple[str, str]] = [("spin_rate_min", _number(cfg.spin_rate_min)),
                                     ("spin_rate_max", _number(cfg.spin_rate_max))]
    if forecast is None:
        return _status(SPIN_STATUS, DiagnosticStatus.OK, "no forecast yet", hardware_id,
                       [*values, ("predicted_crossing_s", "none")])
    values.append(("spin_rate", _number(float(forecast.spin_rate[0]))))
    values.append(("spin_rate_at_horizon", _number(float(forecast.spin_rate[-1]))))
    crossing = forecast.spin_rate_crossing
    if crossing is None:
        return _status(SPIN_STATUS, DiagnosticStatus.OK,
                       "spin rate stays within limits over the horizon", hardware_id,
                       [*values, ("predicted_crossing_s", "none")])
    bound = forecast.crossing_bound or "min"
    values.extend([("predicted_crossing_s", _number(crossing)), ("crossing_bound", bound),
                   ("predicted_crossing_stamp", _number(forecast.epoch + crossing))])
    word = "below spin_rate_min" if bound == "min" else "above spin_rate_max"
    return _status(SPIN_STATUS, DiagnosticStatus.WARN,
                   f"spin rate predicted {word} in {crossing:.3g} s", hardware_id, values)


def diagnostic_array(now: float, statuses: Sequence[DiagnosticStatus]) -> DiagnosticArray:
    """``/diagnostics`` message stamped ``now``."""
    msg = DiagnosticArray()
    msg.header.stamp = seconds_to_stamp(now)
    msg.status = list(statuses)
    return msg
