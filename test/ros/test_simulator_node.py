"""simulator_node: imu and truth content, /clock, torque commands, parameter refusals.

Launch-free: one rclpy Context per test, a SingleThreadedExecutor. Where content is
checked, the test owns time: it publishes /clock itself and the simulator (with
use_sim_time, publish_clock false) follows, so every message is determined.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.exceptions import ParameterException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from rosutil import parameters, spin_until
from sensor_msgs.msg import Imu

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.simulation import RigidBodySimulator
from attitude_predictor.ros.conversions import seconds_to_stamp, stamp_to_seconds
from attitude_predictor.ros.simulator_node import ParameterError, SimulatorNode

INERTIA = [100.0, 150.0, 185.42]
RATES = [0.01, -0.02, 1.15]
ATTITUDE = [0.0, 0.0, 0.38268343236508984, 0.9238795325112867]


class Harness:
    """A simulator node, a test node with subscriptions, one executor."""

    def __init__(self, ctx: Context, overrides: dict[str, Any]) -> None:
        self.sim = SimulatorNode(context=ctx, parameter_overrides=parameters(overrides))
        self.node = Node("simulator_test", context=ctx)
        self.imu: list[Imu] = []
        self.truth: list[Odometry] = []
        self.clock: list[float] = []
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.node.create_subscription(Imu, "imu", self.imu.append, deep)
        self.node.create_subscription(Odometry, "truth", self.truth.append, 1000)
        self.node.create_subscription(
            Clock, "/clock", lambda m: self.clock.append(stamp_to_seconds(m.clock)), 1000)
        self.clock_pub = self.node.create_publisher(Clock, "/clock", 10)
        self.torque_pub = self.node.create_publisher(WrenchStamped, "torque_cmd", 10)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.sim)
        self.executor.add_node(self.node)

    def spin_until(self, done: Callable[[], bool], what: str) -> None:
        spin_until(self.executor, done, what)

    def connect(self) -> None:
        self.spin_until(lambda: self.sim.count_subscribers("truth") > 0
                        and self.sim.count_subscribers("imu") > 0
                        and self.node.count_subscribers("torque_cmd") > 0
                        and self.node.count_subscribers("/clock") > 1, "discovery")

    def set_clock(self, t: float) -> None:
        self.clock_pub.publish(Clock(clock=seconds_to_stamp(t)))
        self.spin_until(lambda: self.sim.sim_time >= t - 1e-9, f"simulation at {t} s")

    def drain(self, n_imu: int, n_truth: int) -> None:
        self.spin_until(lambda: len(self.imu) >= n_imu and len(self.truth) >= n_truth,
                        "imu and truth messages")

    def close(self) -> None:
        self.executor.shutdown()
        self.sim.destroy_node()
        self.node.destroy_node()


def _follow(**extra: Any) -> dict[str, Any]:
    return dict(inertia=INERTIA, initial_rates=RATES, initial_attitude=ATTITUDE,
                use_sim_time=True, publish_clock=False, imu_rate=20.0, truth_rate=10.0) | extra


def _torque(t: float, torque: list[float], frame: str = "base_link") -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp = seconds_to_stamp(t)
    msg.header.frame_id = frame
    msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = torque
    return msg


@pytest.mark.parametrize("orientation_stddev", [0.0, -1.0])
def test_truth_and_imu_follow_the_clock_and_the_torque(context: Context,
                                                      orientation_stddev: float) -> None:
    bias = [0.001, -0.002, 0.003]
    h = Harness(context, _follow(angular_velocity_stddev=0.0, gyro_bias=bias,
                                 orientation_stddev=orientation_stddev))
    try:
        h.connect()
        h.set_clock(10.0)
        assert h.sim.simulator is not None and h.sim.sim_time == 10.0
        planned, torque = 10.35, [2.0, -3.0, 0.5]
        h.torque_pub.publish(_torque(planned, torque))
        h.torque_pub.publish(_torque(10.2, [9.0, 9.0, 9.0], frame="imu_link"))  # rejected
        h.spin_until(lambda: len(h.sim.simulator.pending_commands) == 1  # type: ignore[union-attr]
                     and h.sim.rejected["wrong_frame"] == 1, "the torque commands")
        for k in range(1, 11):
            h.set_clock(10.0 + 0.1 * k)
        h.drain(21, 11)
    finally:
        h.close()
    expected = RigidBodySimulator(INERTIA, initial_rates=RATES, initial_attitude=ATTITUDE,
                                  start_time=10.0)
    expected.command(planned, torque)
    truth_times = [stamp_to_seconds(m.header.stamp) for m in h.truth]
    # stamps on the 10 Hz grid from the first step, to the nanosecond
    assert truth_times == pytest.approx(10.0 + 0.1 * np.arange(11), abs=1e-9)
    states = expected.advance(np.round(truth_times, 9))
    for msg, state in zip(h.truth, states, strict=True):
        assert msg.header.frame_id == "inertial" and msg.child_frame_id == "base_link"
        w = msg.twist.twist.angular
        o = msg.pose.pose.orientation
        # same integrator, split at the same stamp, restarted at other points: 1e-9
        assert np.allclose([w.x, w.y, w.z], state.omega, atol=1e-9, rtol=0.0)
        assert quat.angle_between([o.x, o.y, o.z, o.w], state.quaternion) < 1e-9
    assert states[-1].omega[0] - RATES[0] > 0.005  # the torque acted (~2/100 rad/s^2 x 0.65 s)
    imu_times = [stamp_to_seconds(m.header.stamp) for m in h.imu]
    assert imu_times == pytest.approx(10.0 + 0.05 * np.arange(21), abs=1e-9)
    truth_by_time = dict(zip(np.round(truth_times, 6), states, strict=True))
    for msg in h.imu:
        assert msg.header.frame_id == "base_link"
        assert msg.linear_acceleration_covariance[0] == -1.0
        assert list(msg.angular_velocity_covariance) == [0.0] * 9
        t = round(stamp_to_seconds(msg.header.stamp), 6)
        if t not in truth_by_time:
            continue
        w = msg.angular_velocity
        assert np.allclose([w.x, w.y, w.z], truth_by_time[t].omega + bias, atol=1e-9)
        o = msg.orientation
        if orientation_stddev < 0:
            assert msg.orientation_covariance[0] == -1.0
        else:
            assert list(msg.orientation_covariance) == [0.0] * 9
            assert quat.angle_between([o.x, o.y, o.z, o.w], truth_by_time[t].quaternion) < 1e-9


def test_publish_clock_drives_time(context: Context) -> None:
    h = Harness(context, dict(inertia=[100, 150, 185], publish_clock=True, start_time=5.0,
                              real_time_factor=20.0, imu_rate=50.0, truth_rate=25.0,
                              clock_rate=40.0))
    try:
        h.spin_until(lambda: h.sim.sim_time >= 7.0, "two simulated seconds")
        h.spin_until(lambda: bool(h.clock) and h.clock[-1] >= 7.0, "the /clock messages")
    finally:
        h.close()
    assert h.clock == sorted(set(h.clock))  # strictly increasing
    assert h.clock[0] >= 5.0
    steps = np.diff(h.clock)
    # at least clock_rate Hz of sim time, unless messages were lost before discovery
    assert np.median(steps) <= 1.0 / 40.0 + 1e-9
    stamps = [stamp_to_seconds(m.header.stamp) for m in h.imu]
    assert stamps and np.allclose((np.array(stamps) - 5.0) * 50.0,
                                  np.round((np.array(stamps) - 5.0) * 50.0), atol=1e-6)


@pytest.mark.parametrize("overrides, words", [
    (dict(inertia=[1.0, 1.0, 5.0]), ["inertia", "triangle"]),
    (dict(inertia=[1.0, 2.0]), ["inertia", "3 or 9"]),
    (dict(inertia=["a", "b", "c"]), ["inertia", "numbers"]),
    (dict(initial_attitude=[0.0, 0.0, 0.0, 2.0]), ["initial_attitude", "unit"]),
    (dict(imu_rate=-1), ["imu_rate"]),
    (dict(imu_rate=-1.0), ["imu_rate"]),
    (dict(imu_rate=0.0, truth_rate=0.0), ["publish nothing"]),
    (dict(body_frame_id="inertial"), ["differ"]),
    (dict(gyro_bias=[0.0, float("nan"), 0.0]), ["gyro_bias", "finite"]),
    (dict(publish_clock=True, use_sim_time=True), ["use_sim_time"]),
])
def test_bad_startup_parameters_are_refused(context: Context, overrides: dict[str, Any],
                                            words: list[str]) -> None:
    with pytest.raises((ParameterError, ParameterException)) as info:
        SimulatorNode(context=context, parameter_overrides=parameters(overrides))
    for word in words:
        assert word in str(info.value)


@pytest.mark.parametrize("name, value, reason", [
    ("imu_rate", -5.0, "imu_rate"),
    ("inertia", [1.0, 1.0, 5.0], "triangle"),
    ("initial_rates", [0.0, 0.0, 2.0], "start-up setting"),
    ("seed", 3, "start-up setting"),
    ("body_frame_id", "other", "read-only"),
    ("angular_velocity_stddev", "loud", "number"),
])
def test_runtime_parameter_refusals_give_the_reason(context: Context, name: str, value: Any,
                                                    reason: str) -> None:
    node = SimulatorNode(context=context, parameter_overrides=[
        Parameter("use_sim_time", value=True)])
    try:
        (result,) = node.set_parameters([Parameter(name, value=value)])
        assert not result.successful
        assert reason in result.reason
    finally:
        node.destroy_node()


def test_runtime_changes_take_effect(context: Context) -> None:
    h = Harness(context, _follow(orientation_stddev=0.01, angular_velocity_stddev=0.0))
    try:
        h.connect()
        h.set_clock(3.0)
        h.drain(1, 1)
        assert h.imu[-1].orientation_covariance[0] == pytest.approx(1e-4)
        results = h.sim.set_parameters([Parameter("orientation_stddev", value=-1.0),
                                        Parameter("angular_velocity_stddev", value=0.1),
                                        Parameter("inertia", value=[100, 150, 185])])
        assert all(r.successful for r in results)
        np.testing.assert_array_equal(h.sim.simulator.inertia,  # type: ignore[union-attr]
                                      np.diag([100.0, 150.0, 185.0]))
        h.set_clock(3.5)
        h.drain(11, 6)
    finally:
        h.close()
    last = h.imu[-1]
    assert last.orientation_covariance[0] == -1.0
    assert last.angular_velocity_covariance[0] == pytest.approx(0.01)


def test_main_reports_bad_parameters_in_one_line() -> None:
    env = dict(os.environ)
    proc = subprocess.run(
        [sys.executable, "-m", "attitude_predictor.ros.simulator_node", "--ros-args",
         "-p", "inertia:=[1.0,1.0,5.0]"],
        capture_output=True, text=True, env=env, timeout=60, check=False)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "triangle inequality" in lines[0]
