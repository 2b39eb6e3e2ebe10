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
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from numpy.typing import NDArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_system_default,
)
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
from attitude_predictor.ros import messages, params, tables
from attitude_predictor.ros.conversions import (
    seconds_to_stamp,
    stamp_to_seconds,
)
from attitude_predictor.ros.runner import run
from attitude_predictor.ros.timers import PeriodicTimer

__all__ = [
    "NODE_NAME",
    "ParameterError",
    "SimulatorNode",
    "SimulatorSettings",
    "imu_message",
    "main",
    "truth_message",
]

NODE_NAME = "attitude_simulator"
FloatArray = NDArray[np.float64]

_WALL_TICK = 0.02  # s of wall time between steps with publish_clock
_MAX_LAG_TICKS = 5  # more behind than this many ticks: slow down instead of bursting
_LAG_WARN_AFTER = 2.0  # s of wall time behind before saying so
_MAX_TIME = 2.0**31 - 1.0  # builtin_interfaces/Time.sec is int32
_TORQUE_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
# the plan's route (transient-local publishers only: request vs offer)
_LATE_TORQUE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                              reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)
_TRUTH_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
_CLOCK_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)



ParameterError = params.ParameterError  # the one error class of every node's parameters
_TABLE = {p.name: p for p in tables.SIMULATOR}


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

    max_abs_torque: float = 1.0e4

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> SimulatorSettings:
        """Validate parameter values (a name -> value mapping); raises :class:`ParameterError`."""
        v = {name: params.check_value(_TABLE[name], values[name]) for name in _TABLE}
        try:
            RigidBody.from_inertia(v["inertia"])
        except InertiaError as exc:
            raise ParameterError(f"inertia: {exc}, got {list(v['inertia'])!r}") from exc
        try:
            quat.as_unit(v["initial_attitude"], name="initial_attitude")
        except quat.QuaternionError as exc:
            raise ParameterError(f"{exc}, got {list(v['initial_attitude'])!r}") from exc
        for key in ("body_frame_id", "inertial_frame_id"):
            frame = v[key]
            if not frame.strip() or frame != frame.strip():
                raise ParameterError(f"{key}: must be a non-empty frame name without "
                                     f"spaces around it, got {frame!r}")
        if v["body_frame_id"] == v["inertial_frame_id"]:
            raise ParameterError("inertial_frame_id: must differ from body_frame_id, got "
                                 f"{v['inertial_frame_id']!r}")
        if v["imu_rate"] == 0.0 and v["truth_rate"] == 0.0:
            raise ParameterError("truth_rate: must be > 0 while imu_rate is 0 (the simulator "
                                 "would publish nothing), got 0.0")
        return cls(**v)

    @property
    def noise(self) -> ImuNoise:
        return ImuNoise(angular_velocity_stddev=self.angular_velocity_stddev,
                        gyro_bias=(self.gyro_bias[0], self.gyro_bias[1], self.gyro_bias[2]),
                        orientation_stddev=self.orientation_stddev)


def imu_message(sample: ImuSample, frame_id: str) -> Imu:
    """An :class:`ImuSample` as ``sensor_msgs/Imu`` (identity orientation when none)."""
    msg: Imu = messages.imu_message(messages.rclpy_types, sample, frame_id=frame_id)
    return msg


def truth_message(sample: TruthSample, *, frame_id: str, child_frame_id: str) -> Odometry:
    """A :class:`TruthSample` as ``nav_msgs/Odometry``."""
    msg: Odometry = messages.truth_message(messages.rclpy_types, sample, frame_id=frame_id,
                                           child_frame_id=child_frame_id)
    return msg


class SimulatorNode(Node):
    """The ``attitude_simulator`` node. Raises :class:`ParameterError` for bad parameters."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._params = params.NodeParameters(
            self, tables.SIMULATOR, build=SimulatorSettings.from_values,
            apply=self._after_set_parameters, couplings=tables.SIMULATOR_COUPLINGS,
            extra_check=self._check_clock)
        self.settings = self._params.settings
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
        # REP-2003: a sensor publishes with the system-default (reliable) QoS, subscribers
        # choose sensor-data QoS; both kinds connect.
        self._imu_pub = self.create_publisher(Imu, "imu", qos_profile_system_default)
        self._truth_pub = self.create_publisher(Odometry, "truth", _TRUTH_QOS)
        self._clock_pub = (self.create_publisher(ClockMsg, "/clock", _CLOCK_QOS)
                           if self.settings.publish_clock else None)
        self.create_subscription(WrenchStamped, "torque_cmd", self._on_torque, _TORQUE_QOS)
        self.create_subscription(  # volatile publishers reach the other route: no warning
            WrenchStamped, "torque_cmd", self._on_torque, _LATE_TORQUE_QOS,
            event_callbacks=SubscriptionEventCallbacks(incompatible_qos=lambda _info: None))
        self.restarts = 0  # simulations restarted after a failed step
        self.add_on_set_parameters_callback(self._on_set_use_sim_time)
        if self.settings.publish_clock:
            self._start(self.settings.start_time)
            self._wall_epoch: float | None = None  # set by the first tick: spinning starts
            self._behind_since: float | None = None
            self._sim_epoch = self.settings.start_time
            self._timer = self.create_timer(_WALL_TICK, self._on_wall_tick,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            # on the node clock (sim time too): once per period in any executor
            self._timer = PeriodicTimer(self, self._follow_period(), self._on_clock_tick).timer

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

    def set_parameters(self, parameter_list: list[Parameter]) -> list[Any]:
        """Set ``parameter_list`` all or none, validated as one configuration."""
        return self._params.set_all(parameter_list)

    def _check_clock(self, values: Mapping[str, Any]) -> None:
        if values["publish_clock"] and self.get_parameter("use_sim_time").value:
            raise ParameterError("publish_clock: must be false while use_sim_time is true "
                                 "(the simulator cannot follow the clock it publishes), "
                                 "got True")

    def _on_set_use_sim_time(self, changes: list[Parameter]) -> SetParametersResult:
        for p in changes:
            if p.name == "use_sim_time" and p.value and self.settings.publish_clock:
                return SetParametersResult(
                    successful=False, reason="use_sim_time: must be false while this node "
                    "publishes /clock (publish_clock), got True")
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, new: SimulatorSettings, changed: frozenset[str]) -> None:
        old = self.settings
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
        if float(np.max(np.abs(torque))) > self.settings.max_abs_torque:
            self._reject("absurd_magnitude", f"torque {float(np.max(np.abs(torque))):g} N m > "
                                             f"max_abs_torque {self.settings.max_abs_torque:g}")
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
        if self._sim is None:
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
            # never stop for good: start over from the initial state, torque-free, at the
            # time that could not be reached
            self.restarts += 1
            self.get_logger().error(f"simulation step failed ({exc}): restarted from the "
                                    f"initial state at {target:.3f} s ({self.restarts} so far)")
            self._start(target)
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


def main(args: list[str] | None = None) -> int:
    return run(SimulatorNode, "simulator_node", args)


if __name__ == "__main__":
    sys.exit(main())
