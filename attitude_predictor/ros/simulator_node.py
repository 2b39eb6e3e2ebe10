# rclpy is partly annotated and the message packages not at all:
# mypy: disable-error-code="import-untyped,no-untyped-call"
"""``simulator_node`` (node ``attitude_simulator``): the true rigid body, its IMU and truth.

A thin adapter over :mod:`attitude_predictor.core.simulation`.

* Subscribes ``torque_cmd`` (``geometry_msgs/WrenchStamped``, reliable): body torque
  (N m) taking effect at ``header.stamp`` (zero-order hold; force ignored). A command
  stamped before the simulation's time takes effect at once and is logged as late.
  Empty ``frame_id`` counts as the body frame; another frame is rejected.
* Publishes ``imu`` (``sensor_msgs/Imu``, sensor-data QoS) at ``imu_rate`` Hz: true body
  rates + ``gyro_bias`` + white noise, orientation with ``orientation_stddev`` noise (or
  none, ``orientation_covariance[0] = -1``), covariances per REP-145, no linear
  acceleration (``linear_acceleration_covariance[0] = -1``).
* Publishes ``truth`` (``nav_msgs/Odometry``, reliable) at ``truth_rate`` Hz: header in
  the inertial frame, ``child_frame_id`` the body frame, ``pose.pose.orientation`` the
  true attitude, ``twist.twist.angular`` the true body rates; position and linear
  velocity are zero (the inertial frame is centred on the body); covariances zero
  (exact).
* Time: with ``publish_clock`` the node owns simulation time. It starts at
  ``start_time``, advances at ``real_time_factor`` times wall time and is published on
  ``/clock`` at least ``clock_rate`` Hz of simulation time and before every message
  stamped at that time; the other nodes run with ``use_sim_time``. It steps every 20 ms
  of wall time, so messages come in bursts of ``rate * real_time_factor * 0.02``; when
  the executor cannot keep up it slows down rather than burst more. Without
  ``publish_clock`` the simulation follows the node clock (wall or an external
  ``/clock``) from its first reading, and ``start_time`` / ``real_time_factor`` are
  not used.

Runtime parameter changes: the noise settings, rates, ``real_time_factor`` and
``inertia`` (the state is kept) take effect at once; the others are start-up
settings and a change is refused with the reason.
"""

from __future__ import annotations

import math
import sys
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import rclpy
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from numpy.typing import NDArray
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.utilities import try_shutdown
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.reference import StepBudgetExceeded
from attitude_predictor.core.rigid_body import InertiaError, RigidBody
from attitude_predictor.core.simulation import (
    ImuModel,
    ImuNoise,
    ImuSample,
    RateGrid,
    RigidBodySimulator,
    SimulationError,
    TruthSample,
)
from attitude_predictor.ros.conversions import (
    quaternion_msg,
    seconds_to_stamp,
    stamp_to_seconds,
    vector3,
)

__all__ = [
    "NODE_NAME",
    "ParameterError",
    "SimulatorNode",
    "SimulatorSettings",
    "declare_parameters",
    "imu_message",
    "main",
    "run_node",
    "truth_message",
]

NODE_NAME = "attitude_simulator"
FloatArray = NDArray[np.float64]

_WALL_TICK = 0.02  # s of wall time between steps with publish_clock
_MAX_LAG_TICKS = 5  # more behind than this many ticks: slow down instead of bursting
_LAG_WARN_AFTER = 2.0  # s of wall time behind before saying so
_MAX_TIME = 2.0**31 - 1.0  # builtin_interfaces/Time.sec is int32
_TORQUE_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
_TRUTH_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
_CLOCK_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

# Settings read only at start-up: a runtime change is refused with this reason.
_STARTUP_ONLY = ("initial_rates", "initial_attitude", "seed", "publish_clock", "start_time")


class ParameterError(ValueError):
    """A parameter value the simulator cannot use; the message names the parameter."""


def _plain(value: Any) -> Any:
    """Parameter arrays (list, tuple, array.array, numpy) as a list; other values as they are."""
    if isinstance(value, (str, bytes)):
        return value
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return list(value)
    return value


def _numbers(value: Any, name: str, sizes: tuple[int, ...]) -> tuple[float, ...]:
    want = " or ".join(map(str, sizes))
    items = _plain(value)
    if not isinstance(items, list):
        raise ParameterError(f"parameter {name} must be a list of {want} numbers, got {value!r}")
    if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in items):
        raise ParameterError(f"parameter {name} must hold numbers only, got {items!r}")
    if len(items) not in sizes:
        raise ParameterError(f"parameter {name} must be a list of {want} numbers, "
                             f"got {len(items)}: {items!r}")
    out = tuple(float(v) for v in items)
    if not all(math.isfinite(v) for v in out):
        raise ParameterError(f"parameter {name} must be finite, got {list(out)!r}")
    return out


def _number(value: Any, name: str, *, low: float = -math.inf, high: float = math.inf,
            low_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"parameter {name} must be a number, got {value!r}")
    x = float(value)
    below = x <= low if low_open else x < low
    if not math.isfinite(x) or below or x > high:
        bracket = "(" if low_open else "["
        raise ParameterError(f"parameter {name} must be in {bracket}{low:g}, {high:g}], got {x}")
    return x


@dataclass(frozen=True)
class SimulatorSettings:
    """The validated parameters of the simulator node."""

    inertia: tuple[float, ...]
    initial_rates: tuple[float, ...]
    initial_attitude: tuple[float, ...]
    body_frame_id: str
    inertial_frame_id: str
    imu_rate: float
    truth_rate: float
    clock_rate: float
    angular_velocity_stddev: float
    gyro_bias: tuple[float, ...]
    orientation_stddev: float
    seed: int
    publish_clock: bool
    real_time_factor: float
    start_time: float

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> SimulatorSettings:
        """Validate parameter values (a name -> value mapping); raises :class:`ParameterError`."""
        inertia = _numbers(values["inertia"], "inertia", (3, 9))
        try:
            RigidBody.from_inertia(inertia)
        except InertiaError as exc:
            raise ParameterError(f"parameter inertia: {exc}") from exc
        attitude = _numbers(values["initial_attitude"], "initial_attitude", (4,))
        try:
            quat.as_unit(attitude, name="initial_attitude")
        except quat.QuaternionError as exc:
            raise ParameterError(f"parameter {exc}") from exc
        frames = {}
        for key in ("body_frame_id", "inertial_frame_id"):
            frame = values[key]
            if not isinstance(frame, str) or not frame.strip() or frame != frame.strip():
                raise ParameterError(f"parameter {key} must be a non-empty frame name without "
                                     f"spaces around it, got {frame!r}")
            frames[key] = frame
        if frames["body_frame_id"] == frames["inertial_frame_id"]:
            raise ParameterError("parameters body_frame_id and inertial_frame_id must differ, "
                                 f"both are {frames['body_frame_id']!r}")
        seed = values["seed"]
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ParameterError(f"parameter seed must be an integer >= 0, got {seed!r}")
        publish_clock = values["publish_clock"]
        if not isinstance(publish_clock, bool):
            raise ParameterError(f"parameter publish_clock must be true or false, "
                                 f"got {publish_clock!r}")
        settings = cls(
            inertia=inertia,
            initial_rates=_numbers(values["initial_rates"], "initial_rates", (3,)),
            initial_attitude=attitude,
            body_frame_id=frames["body_frame_id"],
            inertial_frame_id=frames["inertial_frame_id"],
            imu_rate=_number(values["imu_rate"], "imu_rate", low=0.0, high=10_000.0),
            truth_rate=_number(values["truth_rate"], "truth_rate", low=0.0, high=10_000.0),
            clock_rate=_number(values["clock_rate"], "clock_rate", low=0.0, high=10_000.0,
                               low_open=True),
            angular_velocity_stddev=_number(values["angular_velocity_stddev"],
                                            "angular_velocity_stddev", low=0.0, high=10.0),
            gyro_bias=_numbers(values["gyro_bias"], "gyro_bias", (3,)),
            orientation_stddev=_number(values["orientation_stddev"], "orientation_stddev",
                                       low=-1.0, high=math.pi),
            seed=seed,
            publish_clock=publish_clock,
            real_time_factor=_number(values["real_time_factor"], "real_time_factor", low=0.0,
                                     high=10_000.0, low_open=True),
            start_time=_number(values["start_time"], "start_time", low=0.0, high=_MAX_TIME),
        )
        if settings.imu_rate == 0.0 and settings.truth_rate == 0.0:
            raise ParameterError("parameters imu_rate and truth_rate are both 0: "
                                 "the simulator would publish nothing")
        return settings

    @property
    def noise(self) -> ImuNoise:
        return ImuNoise(angular_velocity_stddev=self.angular_velocity_stddev,
                        gyro_bias=(self.gyro_bias[0], self.gyro_bias[1], self.gyro_bias[2]),
                        orientation_stddev=self.orientation_stddev)


def _descriptor(description: str, *, read_only: bool = False, dynamic: bool = False,
                low: float | None = None, high: float | None = None,
                int_low: int | None = None, int_high: int | None = None) -> ParameterDescriptor:
    d = ParameterDescriptor(description=description, read_only=read_only,
                            dynamic_typing=dynamic)
    if low is not None and high is not None:
        d.floating_point_range = [FloatingPointRange(from_value=low, to_value=high, step=0.0)]
    if int_low is not None and int_high is not None:
        d.integer_range = [IntegerRange(from_value=int_low, to_value=int_high, step=0)]
    return d


# name -> (default, descriptor). Numbers are dynamically typed so that integers in a
# parameter file (inertia: [100, 150, 185]) are accepted; the values are validated by
# SimulatorSettings.from_values.
_PARAMETERS: dict[str, tuple[Any, ParameterDescriptor]] = {
    "inertia": ([100.0, 150.0, 185.42], _descriptor(
        "Inertia, kg m^2, body frame: 3 principal moments or 9 tensor numbers (row-major). "
        "A change takes effect at once; the state is kept.", dynamic=True)),
    "initial_rates": ([0.0, 0.0, 1.1519173063162573], _descriptor(
        "Body rates at start_time, rad/s, body frame (start-up only).", dynamic=True)),
    "initial_attitude": ([0.0, 0.0, 0.0, 1.0], _descriptor(
        "Attitude at start_time, quaternion x y z w rotating body into inertial "
        "(start-up only).", dynamic=True)),
    "body_frame_id": ("base_link", _descriptor(
        "Body frame: frame_id of imu, child_frame_id of truth.", read_only=True)),
    "inertial_frame_id": ("inertial", _descriptor(
        "Inertial frame: frame_id of truth (REP-105 defines none for space).", read_only=True)),
    "imu_rate": (50.0, _descriptor(
        "IMU rate, Hz of simulation time (0: no imu).", dynamic=True, low=0.0, high=10_000.0)),
    "truth_rate": (50.0, _descriptor(
        "Truth rate, Hz of simulation time (0: no truth).", dynamic=True, low=0.0,
        high=10_000.0)),
    "clock_rate": (100.0, _descriptor(
        "Least /clock rate with publish_clock, Hz of simulation time.", dynamic=True,
        low=0.001, high=10_000.0)),
    "angular_velocity_stddev": (0.0005, _descriptor(
        "Gyro white noise, rad/s per axis (covariance diagonal = its square).", dynamic=True,
        low=0.0, high=10.0)),
    "gyro_bias": ([0.0, 0.0, 0.0], _descriptor(
        "Constant gyro bias, rad/s, body frame (not in the covariance).", dynamic=True)),
    "orientation_stddev": (0.001, _descriptor(
        "Orientation noise, rad per axis of a small random rotation; < 0: the IMU gives "
        "no orientation (orientation_covariance[0] = -1).", dynamic=True, low=-1.0,
        high=math.pi)),
    "seed": (0, _descriptor(
        "Seed of the IMU noise: the same seed gives the same noise (start-up only).",
        int_low=0, int_high=2**31 - 1)),
    "publish_clock": (False, _descriptor(
        "Own simulation time: run at real_time_factor and publish /clock (start-up only).")),
    "real_time_factor": (1.0, _descriptor(
        "Simulation seconds per wall second with publish_clock.", dynamic=True, low=0.001,
        high=10_000.0)),
    "start_time": (1.0, _descriptor(
        "Simulation time of the first step with publish_clock, s (> 0 advised: ROS reads a "
        "zero time as 'no clock yet'; start-up only).", dynamic=True, low=0.0, high=_MAX_TIME)),
}


def declare_parameters(node: Node, parameters: Mapping[str, tuple[Any, ParameterDescriptor]]
                       ) -> None:
    """Declare ``name -> (default, descriptor)``; rclpy's refusals become :class:`ParameterError`
    naming the parameter (a wrong type, a value outside the descriptor's range)."""
    for name, (default, descriptor) in parameters.items():
        try:
            node.declare_parameter(name, default, descriptor)
        except ParameterException as exc:
            detail = str(exc.args[0]) if exc.args else str(exc)
            detail = detail.split("Reason: ", 1)[-1].removesuffix(f": {name}")
            raise ParameterError(f"parameter {name}: {detail}") from exc


def imu_message(sample: ImuSample, frame_id: str) -> Imu:
    """An :class:`ImuSample` as ``sensor_msgs/Imu`` (identity orientation when none)."""
    msg = Imu()
    msg.header.stamp = seconds_to_stamp(sample.time)
    msg.header.frame_id = frame_id
    if sample.orientation is not None:
        msg.orientation = quaternion_msg(sample.orientation.tolist())
    msg.orientation_covariance = [float(v) for v in sample.orientation_covariance]
    msg.angular_velocity = vector3(sample.angular_velocity.tolist())
    msg.angular_velocity_covariance = [float(v) for v in sample.angular_velocity_covariance]
    msg.linear_acceleration = vector3(sample.linear_acceleration.tolist())
    msg.linear_acceleration_covariance = [
        float(v) for v in sample.linear_acceleration_covariance]
    return msg


def truth_message(sample: TruthSample, *, frame_id: str, child_frame_id: str) -> Odometry:
    """A :class:`TruthSample` as ``nav_msgs/Odometry``."""
    msg = Odometry()
    msg.header.stamp = seconds_to_stamp(sample.time)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.orientation = quaternion_msg(sample.quaternion.tolist())
    msg.twist.twist.angular = vector3(sample.omega.tolist())
    return msg


class SimulatorNode(Node):
    """The ``attitude_simulator`` node. Raises :class:`ParameterError` for bad parameters."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        declare_parameters(self, _PARAMETERS)
        self.settings = SimulatorSettings.from_values(self._values())
        if self.settings.publish_clock and self.get_parameter("use_sim_time").value:
            raise ParameterError("parameters publish_clock and use_sim_time are both true: the "
                                 "simulator cannot follow the clock it publishes")
        self.rejected: Counter[str] = Counter()
        self._logged: set[str] = set()
        self._imu = ImuModel(self.settings.noise, seed=self.settings.seed)
        self._sim: RigidBodySimulator | None = None
        self._early: list[tuple[float, FloatArray]] = []
        self._imu_grid = self._truth_grid = self._clock_grid = RateGrid(0.0, 0.0)
        self._last_clock = -math.inf
        self._failed = False
        self._imu_pub = self.create_publisher(Imu, "imu", qos_profile_sensor_data)
        self._truth_pub = self.create_publisher(Odometry, "truth", _TRUTH_QOS)
        self._clock_pub = (self.create_publisher(ClockMsg, "/clock", _CLOCK_QOS)
                           if self.settings.publish_clock else None)
        self.create_subscription(WrenchStamped, "torque_cmd", self._on_torque, _TORQUE_QOS)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        if self.settings.publish_clock:
            self._start(self.settings.start_time)
            self._wall_epoch: float | None = None  # set by the first tick: spinning starts
            self._behind_since: float | None = None
            self._sim_epoch = self.settings.start_time
            self._timer = self.create_timer(_WALL_TICK, self._on_wall_tick,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self._timer = self.create_timer(self._follow_period(), self._on_clock_tick)

    # --- public state --------------------------------------------------------------------

    @property
    def simulator(self) -> RigidBodySimulator | None:
        """The truth model (None until the first step when following the node clock)."""
        return self._sim

    @property
    def sim_time(self) -> float:
        """Simulation time of the last step, s (-inf before the first)."""
        return self._sim.time if self._sim is not None else -math.inf

    # --- parameters ----------------------------------------------------------------------

    def _values(self, changes: Sequence[Parameter] = ()) -> dict[str, Any]:
        values = {name: self.get_parameter(name).value for name in _PARAMETERS}
        values.update({p.name: p.value for p in changes if p.name in _PARAMETERS})
        return values

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            current = self.get_parameter(p.name).value if self.has_parameter(p.name) else None
            if p.name in _STARTUP_ONLY and _plain(p.value) != _plain(current):
                return SetParametersResult(
                    successful=False,
                    reason=f"{p.name} is a start-up setting: restart the node to change it")
            if p.name == "use_sim_time" and p.value and self.settings.publish_clock:
                return SetParametersResult(
                    successful=False,
                    reason="use_sim_time cannot be true while this node publishes /clock")
        try:
            SimulatorSettings.from_values(self._values(params))
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params: list[Parameter]) -> None:
        old, new = self.settings, SimulatorSettings.from_values(self._values())
        self.settings = new
        self._imu.noise = new.noise
        if self._sim is None:
            return
        if new.inertia != old.inertia:
            self._sim.set_inertia(new.inertia)
        now = self._sim.time
        if new.imu_rate != old.imu_rate:
            self._imu_grid = self._regrid(now, new.imu_rate)
        if new.truth_rate != old.truth_rate:
            self._truth_grid = self._regrid(now, new.truth_rate)
        if new.clock_rate != old.clock_rate:
            self._clock_grid = self._regrid(now, new.clock_rate)
        if new.real_time_factor != old.real_time_factor:
            self._wall_epoch, self._sim_epoch = time.monotonic(), now
        if not new.publish_clock and (new.imu_rate, new.truth_rate) != (
                old.imu_rate, old.truth_rate):
            self._timer.timer_period_ns = int(self._follow_period() * 1e9)

    @staticmethod
    def _regrid(now: float, rate: float) -> RateGrid:
        return RateGrid(now + 1.0 / rate if rate > 0.0 else now, rate)

    def _follow_period(self) -> float:
        return 1.0 / max(self.settings.imu_rate, self.settings.truth_rate)

    # --- input ---------------------------------------------------------------------------

    def _reject(self, reason: str, detail: str) -> None:
        self.rejected[reason] += 1
        if reason not in self._logged:
            self._logged.add(reason)
            self.get_logger().warning(f"torque_cmd rejected ({reason}): {detail} "
                                      "(logged once per reason; counted)")

    def _on_torque(self, msg: WrenchStamped) -> None:
        frame = msg.header.frame_id
        if frame not in ("", self.settings.body_frame_id):
            self._reject("wrong_frame", f"frame_id {frame!r}, expected "
                                        f"{self.settings.body_frame_id!r}")
            return
        torque = np.array([msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z])
        if not np.all(np.isfinite(torque)):
            self._reject("non_finite", f"torque {torque.tolist()}")
            return
        stamp = stamp_to_seconds(msg.header.stamp)
        if self._sim is None:
            self._early.append((stamp, torque))
            return
        if not self._sim.command(stamp, torque):
            self.get_logger().warning(
                f"late torque command stamped {stamp:.6f} s, simulation at "
                f"{self._sim.time:.6f} s: applied now", throttle_duration_sec=5.0)

    # --- stepping ------------------------------------------------------------------------

    def _start(self, t0: float) -> None:
        s = self.settings
        self._sim = RigidBodySimulator(s.inertia, initial_rates=s.initial_rates,
                                       initial_attitude=s.initial_attitude, start_time=t0)
        self._imu_grid = RateGrid(t0, s.imu_rate)
        self._truth_grid = RateGrid(t0, s.truth_rate)
        self._clock_grid = RateGrid(t0, s.clock_rate if s.publish_clock else 0.0)
        self._last_clock = -math.inf
        for stamp, torque in self._early:
            self._sim.command(stamp, torque)
        self._early.clear()
        self.get_logger().info(f"simulation starts at {t0:.3f} s")

    def _on_wall_tick(self) -> None:
        assert self._sim is not None
        rtf = self.settings.real_time_factor
        if self._wall_epoch is None:
            self._wall_epoch = time.monotonic()
        target = self._sim_epoch + (time.monotonic() - self._wall_epoch) * rtf
        limit = self._sim.time + _MAX_LAG_TICKS * _WALL_TICK * rtf
        if target > limit:  # behind (slow machine, busy executor): slow down, no burst
            now = time.monotonic()
            if self._behind_since is None:
                self._behind_since = now
            elif now - self._behind_since > _LAG_WARN_AFTER:
                self.get_logger().warning(
                    f"cannot keep real_time_factor {rtf:g}: running slower",
                    throttle_duration_sec=10.0)
            target = limit
            self._wall_epoch, self._sim_epoch = now, target
        else:
            self._behind_since = None
        self._advance(target)

    def _on_clock_tick(self) -> None:
        now = self.get_clock().now().nanoseconds * 1e-9
        if now <= 0.0:
            return  # sim time before the first /clock message
        if self._sim is None:
            self._start(now)
        elif now < self._sim.time:
            self.get_logger().warning(
                f"clock jumped back from {self._sim.time:.3f} s to {now:.3f} s: "
                "simulation restarted from the initial state")
            self._start(now)
        self._advance(now)

    def _advance(self, target: float) -> None:
        if self._failed or self._sim is None:
            return
        imu_times = self._imu_grid.take_until(target)
        truth_times = self._truth_grid.take_until(target)
        clock_times = self._clock_grid.take_until(target)
        times = np.union1d(np.union1d(imu_times, truth_times), clock_times)
        if times.size == 0:
            return
        try:
            states = self._sim.advance(times)
        except (StepBudgetExceeded, SimulationError) as exc:
            self._failed = True
            self.get_logger().error(f"simulation stopped: {exc}")
            return
        by_time = {s.time: s for s in states}
        imu = {m.time: m for m in self._imu.measure([by_time[float(t)] for t in imu_times])}
        truth = {float(t) for t in truth_times}
        s = self.settings
        for sample in states:
            if self._clock_pub is not None and sample.time > self._last_clock:
                self._clock_pub.publish(ClockMsg(clock=seconds_to_stamp(sample.time)))
                self._last_clock = sample.time
            if sample.time in imu:
                self._imu_pub.publish(imu_message(imu[sample.time], s.body_frame_id))
            if sample.time in truth:
                self._truth_pub.publish(truth_message(
                    sample, frame_id=s.inertial_frame_id, child_frame_id=s.body_frame_id))


def run_node(factory: Callable[[], Node], program: str, args: list[str] | None = None) -> int:
    """rclpy.init, build the node, spin, shut down cleanly; bad start-up input: one line, 2."""
    try:
        rclpy.init(args=args)
    except Exception as exc:  # rcl's own errors (bad --ros-args) have no Python type
        print(f"{program}: cannot start: {exc}".splitlines()[0], file=sys.stderr)
        return 2
    node: Node | None = None
    try:
        node = factory()
        rclpy.spin(node)
    except (ParameterError, ParameterException, SimulationError, ValueError, TypeError) as exc:
        if node is not None:
            raise
        print(f"{program}: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        try_shutdown()
    return 0


def main(args: list[str] | None = None) -> int:
    return run_node(SimulatorNode, "simulator_node", args)


if __name__ == "__main__":
    sys.exit(main())
