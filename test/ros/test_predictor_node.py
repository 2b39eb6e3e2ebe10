# rclpy and the message packages are untyped:
# mypy: disable-error-code="no-untyped-call, import-untyped"
"""predictor_node in-process: forecasts, inputs, parameters, rejections, diagnostics.

Launch-free: one rclpy Context per test, a SingleThreadedExecutor, spin_once loops with
a bounded wall-clock deadline (a failure to arrive, never a timing assertion). The node
runs on sim time from a /clock the test publishes, so every stamp is the test's.
"""

from __future__ import annotations

import math
import subprocess
import sys
from collections.abc import Callable, Iterator
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import QuaternionStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Log
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from rosutil import closing_factory, parameters, spin_once, spin_until
from sensor_msgs.msg import Imu
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

import attitude_predictor as ap
from attitude_predictor.core import online as pr
from attitude_predictor.core import quaternion as quat
from attitude_predictor.ros import conversions as conv
from attitude_predictor.ros import predictor_node
from attitude_predictor.ros.conversions import (
    PREDICTION_STATUS,
    SPIN_STATUS,
    UNKNOWN_VARIANCE,
    seconds_to_stamp,
    stamp_to_seconds,
)
from attitude_predictor.ros.predictor_node import ConfigurationError, PredictorNode

INERTIA = [100.0, 150.0, 185.42]  # GEOS-1
RATES = [0.01, -0.02, 1.15]
Q0 = quat.normalize([0.1, -0.2, 0.3, 0.9]).tolist()
TORQUE = [3.2621471191591866, -3.8876755488288133, 0.0]
T0 = 100.0  # sim time of the first measurement
EXACT = 1e-9  # same computation through the node: float64 stamps (ns) only


def ns(t: float) -> int:
    return round(t * 1e9)


class Harness:
    """The predictor node, a test node publishing inputs and /clock, one executor."""

    def __init__(self, ctx: Context, imu_reliable: bool = False, **overrides: Any) -> None:
        params = {"use_sim_time": True, "inertia": INERTIA, "spin_axis": "z", **overrides}
        self.node = PredictorNode(context=ctx, parameter_overrides=parameters(params))
        self.tester = Node("predictor_test", context=ctx)
        self.forecasts: list[MultiDOFJointTrajectory] = []
        self.spins: list[JointTrajectory] = []
        self.attitudes: list[QuaternionStamped] = []
        self.odometry: list[Odometry] = []
        self.diagnostics: list[DiagnosticArray] = []
        sub = self.tester.create_subscription
        sub(MultiDOFJointTrajectory, "attitude_predictor/forecast", self.forecasts.append, 100)
        sub(JointTrajectory, "attitude_predictor/spin_rate_forecast", self.spins.append, 100)
        sub(QuaternionStamped, "attitude_predictor/attitude", self.attitudes.append, 100)
        sub(Odometry, "attitude_predictor/odometry", self.odometry.append, 100)
        sub(DiagnosticArray, "/diagnostics", self.diagnostics.append, 100)
        reliability = ReliabilityPolicy.RELIABLE if imu_reliable else ReliabilityPolicy.BEST_EFFORT
        self.imu_pub = self.tester.create_publisher(
            Imu, "imu", QoSProfile(depth=100, reliability=reliability))
        self.torque_pub = self.tester.create_publisher(WrenchStamped, "torque_cmd", 100)
        self.clock_pub = self.tester.create_publisher(Clock, "/clock", 10)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.tester)
        self.now = 0.0
        self.spin_until(lambda: all(p.get_subscription_count() > 0 for p in (
            self.imu_pub, self.torque_pub, self.clock_pub)), "the node's subscriptions")
        self.set_clock(T0)

    def spin_until(self, done: Callable[[], bool], what: str) -> None:
        spin_until(self.executor, done, what)

    def set_clock(self, t: float) -> None:
        self.now = t
        self.clock_pub.publish(Clock(clock=seconds_to_stamp(t)))
        self.spin_until(lambda: abs(self.node.now_seconds() - t) < 1e-9, f"clock {t}")
        # what the new time made due is published by the node's forecast thread
        self.spin_until(lambda: self.node.publications_pending == 0, "the publications")

    def counts(self) -> tuple[int, int]:
        c = self.node.predictor.counters()
        return c.accepted, sum(c.rejected.values())

    def _await_processing(self, before: tuple[int, int]) -> None:
        self.spin_until(lambda: self.counts() != before, "the node to take the message")

    def send_imu(self, t: float, rates: Any = RATES, orientation: Any = None,
                 frame_id: str = "base_link") -> None:
        msg = Imu()
        msg.header.stamp = seconds_to_stamp(t)
        msg.header.frame_id = frame_id
        msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = (
            float(v) for v in rates)
        if orientation is None:
            msg.orientation.w = 1.0
            msg.orientation_covariance[0] = -1.0  # not provided (REP-145)
        else:
            o = msg.orientation
            o.x, o.y, o.z, o.w = (float(v) for v in orientation)
        msg.linear_acceleration_covariance[0] = -1.0
        before = self.counts()
        self.imu_pub.publish(msg)
        self._await_processing(before)

    def send_torque(self, t: float, torque: Any = TORQUE, frame_id: str = "") -> None:
        msg = WrenchStamped()
        msg.header.stamp = seconds_to_stamp(t)
        msg.header.frame_id = frame_id
        msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = (
            float(v) for v in torque)
        msg.wrench.force.x = math.nan  # force is ignored: never checked, never used
        before = self.counts()
        self.torque_pub.publish(msg)
        self._await_processing(before)

    def stamped(self, messages: list[Any], epoch: float) -> Any:
        """Wait for the message of ``messages`` whose header stamp is ``epoch``."""
        def find() -> Any:
            for m in reversed(messages):
                if abs(stamp_to_seconds(m.header.stamp) - epoch) < 1e-9:
                    return m
            return None
        self.spin_until(lambda: find() is not None, f"a message stamped {epoch}")
        return find()

    def forecast_at(self, epoch: float) -> MultiDOFJointTrajectory:
        return self.stamped(self.forecasts, epoch)

    def next_diagnostics(self, advance: float = 1.01) -> dict[str, DiagnosticStatus]:
        """Advance the clock past the 1 Hz timer; the statuses stamped at the new time."""
        first = len(self.diagnostics)
        self.set_clock(self.now + advance)
        target = self.now

        def latest() -> DiagnosticArray | None:
            for m in reversed(self.diagnostics[first:]):
                if stamp_to_seconds(m.header.stamp) >= target - 1e-9:
                    return m
            return None

        self.spin_until(lambda: latest() is not None, f"diagnostics at {target}")
        found = latest()
        assert found is not None
        return {s.name: s for s in found.status}

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.tester.destroy_node()


@pytest.fixture
def make(context: Context) -> Iterator[Callable[..., Harness]]:
    with closing_factory(partial(Harness, context)) as factory:
        yield factory


def values(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def arrays(m: MultiDOFJointTrajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    t = np.array([stamp_to_seconds(p.time_from_start) for p in m.points])
    q = np.array([[p.transforms[0].rotation.x, p.transforms[0].rotation.y,
                   p.transforms[0].rotation.z, p.transforms[0].rotation.w] for p in m.points])
    w = np.array([[p.velocities[0].angular.x, p.velocities[0].angular.y,
                   p.velocities[0].angular.z] for p in m.points])
    a = np.array([[p.accelerations[0].angular.x, p.accelerations[0].angular.y,
                   p.accelerations[0].angular.z] for p in m.points])
    return t, q, w, a


# --- forecasts -------------------------------------------------------------------------------


@pytest.mark.parametrize("use_orientation", [True, False])
def test_forecast_content_against_the_numerical_truth(make: Callable[..., Harness],
                                                      use_orientation: bool) -> None:
    h = make(use_orientation=use_orientation)
    h.send_torque(T0, np.array(TORQUE) * 0.05)
    h.send_imu(T0, orientation=Q0)
    m = h.forecast_at(T0)
    assert m.header.frame_id == "inertial" and m.joint_names == ["base_link"]
    t, q, w, a = arrays(m)
    np.testing.assert_allclose(t, np.arange(101) * 0.1, atol=1e-9)  # 0, 0.1, ..., 10 s
    assert all(p.transforms[0].translation.x == 0.0 for p in m.points)
    q_start = Q0 if use_orientation else [0.0, 0.0, 0.0, 1.0]  # else initial_attitude
    truth = ap.propagate(INERTIA, RATES, q_start, np.array(TORQUE) * 0.05, t,
                         method="numerical")
    # eps ~ 0.026 here: first-order attitude series within eps^2 * spin angle (8e-3 rad,
    # measured 1.9e-3), rates within eps^3 * spin rate (2e-5 rad/s, measured 4e-9)
    forecast = h.node.predictor.forecast()
    assert forecast is not None
    eps = forecast.eps
    assert 0.01 < eps < 0.05
    assert np.max(quat.angle_between(truth.quaternion, q)) < eps**2 * 1.15 * 10.0
    assert np.max(np.abs(truth.omega - w)) < eps**3 * 1.15
    body = ap.Propagator(INERTIA).body  # acceleration = Euler's equations on the forecast
    np.testing.assert_allclose(a, body.angular_acceleration(w, np.array(TORQUE) * 0.05),
                               atol=1e-12)
    spin = h.stamped(h.spins, T0)
    assert spin.joint_names == ["spin"] and len(spin.points) == 101
    np.testing.assert_allclose([p.velocities[0] for p in spin.points], w[:, 2], atol=1e-12)
    assert spin.points[0].positions[0] == 0.0 and spin.points[-1].positions[0] > 11.0
    for arr in (q, w, a):
        assert np.all(np.isfinite(arr))


@pytest.mark.parametrize("imu_reliable", [False, True])
def test_imu_from_best_effort_and_reliable_publishers(make: Callable[..., Harness],
                                                      imu_reliable: bool) -> None:
    h = make(imu_reliable=imu_reliable)
    for k in range(3):
        h.send_imu(T0 + 0.1 * k)
    assert h.node.predictor.counters().inputs[pr.IMU].accepted == 3


def test_a_planned_command_is_in_the_forecast(make: Callable[..., Harness]) -> None:
    h = make()
    h.send_torque(T0 + 4.0)  # a manoeuvre 4 s ahead of the clock
    h.send_imu(T0, orientation=Q0)
    t, _, w, _ = arrays(h.forecast_at(T0))
    ref = ap.propagate(INERTIA, RATES, Q0, [(0.0, [0.0, 0.0, 0.0]), (4.0, TORQUE)], t,
                       spin_axis="z")
    np.testing.assert_allclose(w, ref.omega, atol=EXACT)
    free = ap.propagate(INERTIA, RATES, Q0, [0.0, 0.0, 0.0], t, spin_axis="z").omega
    np.testing.assert_allclose(w[t <= 4.0], free[t <= 4.0], atol=EXACT)
    assert np.max(np.abs(w[-1] - free[-1])) > 1e-3  # the burn shows after 4 s


def test_a_late_command_is_re_propagated(make: Callable[..., Harness]) -> None:
    h = make(forecast_rate=0.0)
    offline = pr.OnlinePredictor(h.node.config)  # the replay's predictor, fed in time
    offline.add_torque_command(pr.TorqueCommand(stamp_ns=ns(T0 + 0.15), torque=TORQUE),
                               now_ns=ns(T0 + 0.15))
    for k in range(5):
        stamp = T0 + 0.1 * k
        h.set_clock(stamp)
        h.send_imu(stamp)
        offline.add_imu(pr.ImuMeasurement(stamp_ns=ns(stamp), rates=RATES), now_ns=ns(stamp))
    h.send_torque(T0 + 0.15)  # 0.25 s late
    assert h.node.predictor.counters().inputs[pr.TORQUE].accepted == 1
    mine, theirs = h.node.predictor.epoch_state(), offline.epoch_state()
    assert mine is not None and theirs is not None
    np.testing.assert_allclose(mine.quaternion, theirs.quaternion, atol=EXACT)
    h.send_imu(T0 + 0.5)
    offline.add_imu(pr.ImuMeasurement(stamp_ns=ns(T0 + 0.5), rates=RATES),
                    now_ns=ns(T0 + 0.5))
    f = offline.forecast()
    assert f is not None
    _, q, w, _ = arrays(h.forecast_at(T0 + 0.5))
    np.testing.assert_allclose(q, f.quaternion, atol=EXACT)
    np.testing.assert_allclose(w, f.omega, atol=EXACT)


def test_attitude_and_odometry_follow_the_node_clock(make: Callable[..., Harness]) -> None:
    h = make(publish_rate=20.0)
    h.send_imu(T0, orientation=Q0)
    for k in range(1, 6):
        h.set_clock(T0 + 0.05 * k)
    h.spin_until(lambda: len(h.odometry) >= 2 and len(h.attitudes) >= 2, "odometry")
    odo = h.odometry[-1]
    stamp = stamp_to_seconds(odo.header.stamp)
    assert T0 < stamp <= T0 + 0.25 + 1e-9
    state = h.node.predictor.state_at(stamp)
    assert state is not None
    o = odo.pose.pose.orientation
    np.testing.assert_allclose([o.x, o.y, o.z, o.w], state.quaternion, atol=EXACT)
    tw = odo.twist.twist.angular
    np.testing.assert_allclose([tw.x, tw.y, tw.z], state.omega, atol=EXACT)
    assert odo.header.frame_id == "inertial" and odo.child_frame_id == "base_link"
    assert odo.pose.covariance[0] == UNKNOWN_VARIANCE == odo.twist.covariance[0]
    assert odo.pose.pose.position.x == 0.0
    assert h.attitudes[-1].header.frame_id == "inertial"


def test_odometry_covariance_and_diagnostics_carry_the_error_estimate(
        make: Callable[..., Harness]) -> None:
    # attitude_order 1 over 0.25 s: a non-zero estimate (first order is not exact)
    h = make(publish_rate=20.0, attitude_order=1, attitude_tolerance_rad=0.0)
    h.send_imu(T0, orientation=Q0)
    for k in range(1, 6):
        h.set_clock(T0 + 0.05 * k)
    h.spin_until(lambda: len(h.odometry) >= 2, "odometry")
    odo = h.odometry[-1]
    state = h.node.predictor.state_at(stamp_to_seconds(odo.header.stamp))
    assert state is not None and state.attitude_error_estimate > 0.0
    assert state.attitude_covariance is not None and state.rate_covariance is not None
    # the rotation blocks: the state's forecast covariance (measurement noise from the
    # parameters, the estimate squared as a floor), the attitude about the header frame
    c = quat.to_matrix(state.quaternion)
    pose = np.array(odo.pose.covariance).reshape(6, 6)[3:, 3:]
    twist = np.array(odo.twist.covariance).reshape(6, 6)[3:, 3:]
    np.testing.assert_allclose(pose, c @ state.attitude_covariance @ c.T, rtol=1e-9, atol=0)
    np.testing.assert_allclose(twist, state.rate_covariance, rtol=1e-9, atol=0)
    for i in (21, 28, 35):  # every axis at least the truncation-error estimate squared
        assert odo.pose.covariance[i] >= state.attitude_error_estimate ** 2
        assert odo.twist.covariance[i] >= state.rate_error_estimate ** 2
    assert odo.pose.covariance[0] == UNKNOWN_VARIANCE == odo.twist.covariance[14]
    v = values(h.next_diagnostics()[PREDICTION_STATUS])
    forecast = h.node.predictor.forecast()
    assert forecast is not None and forecast.attitude_error_estimate is not None
    assert float(v["attitude_error_estimate_rad"]) == pytest.approx(
        float(np.max(forecast.attitude_error_estimate)), rel=1e-8)
    assert float(v["rate_error_estimate_rad_s"]) >= 0.0
    assert v["order_used"] == "2,1" and v["rectification"] == "reset"
    assert float(v["rectify_interval_used"]) == pytest.approx(forecast.rectify_interval)


# --- parameters ------------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "value", "words"), [
    ("inertia", [1.0, 2.0, 5.0], "triangle inequality"),
    ("inertia", [1.0, 2.0], "3 principal moments"),
    ("forecast_step", 0.0, "forecast_step: must be a finite number > 0"),
    ("forecast_horizon", -1.0, "forecast_horizon"),
    ("rate_order", 7, "rate_order"),
    ("forecast_rate", "fast", "forecast_rate: must be a number"),
    ("spin_rate_max", 0.0, "spin_rate_max: must be > spin_rate_min"),
    ("spin_axis", "w", "spin_axis: must be auto, x, y or z"),
    ("rectification", "kalman", "rectification: must be reset, weighted or filter"),
    ("rate_process_noise", -1.0, "rate_process_noise: must be a number >= 0"),  # descriptor range
    ("body_frame_id", "other", "read-only"),
])
def test_parameter_refusals_give_the_reason_and_keep_the_config(
        make: Callable[..., Harness], name: str, value: Any, words: str) -> None:
    h = make()
    before = h.node.config
    [result] = h.node.set_parameters([Parameter(name, value=value)])
    assert not result.successful and words in result.reason, result.reason
    assert h.node.config == before
    assert name in result.reason


def test_runtime_inertia_change_re_initialises(make: Callable[..., Harness]) -> None:
    h = make()
    h.send_imu(T0, orientation=Q0)
    new = [120, 150, 200]  # integers accepted
    [result] = h.node.set_parameters([Parameter("inertia", value=new)])
    assert result.successful, result.reason
    assert h.node.config.inertia == (120.0, 150.0, 200.0)
    assert h.node.predictor.counters().reinitialisations == 1
    assert h.node.predictor.epoch is None  # re-initialised: waits for a measurement
    h.set_clock(T0 + 0.5)
    h.send_imu(T0 + 0.5, orientation=Q0)
    t, _, w, _ = arrays(h.forecast_at(T0 + 0.5))
    ref = ap.propagate(new, RATES, Q0, [0.0, 0.0, 0.0], t, spin_axis="z")
    np.testing.assert_allclose(w, ref.omega, atol=EXACT)
    [ok] = h.node.set_parameters([Parameter("forecast_horizon", value=5)])
    assert ok.successful and h.node.predictor.epoch == T0 + 0.5  # kept the state


def test_bad_parameters_at_start_raise_one_clear_error(context: Context) -> None:
    with pytest.raises(ConfigurationError) as info:
        PredictorNode(context=context, parameter_overrides=[
            Parameter("inertia", value=[1.0, 2.0, 5.0])])
    assert str(info.value).startswith("inertia: ") and "\n" not in str(info.value)


@pytest.mark.parametrize(("args", "words"), [
    (["-p", "method:=fast"], "method: must be perturbation or numerical"),
    (["-p", "inertia:=[1.0, 2.0, 2.5]", "-p", "spin_axis:='y'"], "intermediate"),
    (["-p", "spin_axis:=y"], "quote it"),  # YAML reads a bare y as true
])
def test_main_refuses_bad_parameters(capsys: pytest.CaptureFixture[str], args: list[str],
                                     words: str) -> None:
    code = predictor_node.main(["predictor_node", "--ros-args", *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and words in err[0], err


@pytest.mark.parametrize(("args", "words"), [
    (["-p", "forecast_step:=0.0"], "forecast_step: must be a finite number > 0"),
    (["--params-file", "MIXED"], "Sequence should be of same type"),  # rcl's own parser
])
def test_the_process_exits_non_zero_with_one_line_and_no_traceback(
        tmp_path: Path, args: list[str], words: str) -> None:
    mixed = tmp_path / "mixed.yaml"  # rcl refuses a list mixing integers and doubles
    mixed.write_text("attitude_predictor:\n  ros__parameters:\n    inertia: [1, 2.0, 3]\n")
    argv = [str(mixed) if a == "MIXED" else a for a in args]
    proc = subprocess.run(
        [sys.executable, "-m", "attitude_predictor.ros.predictor_node", "--ros-args", *argv],
        capture_output=True, text=True, timeout=60)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert words in lines[0] and lines[0].startswith("attitude_predictor: ")


# --- rejections, resets, diagnostics ---------------------------------------------------------


def test_rejected_messages_are_counted_and_not_used(make: Callable[..., Harness]) -> None:
    h = make()
    h.send_imu(T0, orientation=Q0)
    first = h.node.predictor.forecast()
    h.send_imu(T0 + 0.01, rates=[math.nan, 0.0, 1.0])
    h.send_imu(T0 + 0.02, frame_id="camera")
    h.send_imu(T0 + 5.0)  # the clock is at T0: beyond future_tolerance
    h.send_imu(T0 + 0.03, orientation=[0.0, 0.0, 0.0, 0.0])
    h.send_imu(T0 + 0.04, rates=[0.0, 0.0, 1e3])
    h.send_imu(T0 - 0.1)  # out of order
    h.send_imu(T0)  # duplicate
    h.send_torque(T0, [0.0, 0.0, 1e6])  # absurd
    h.send_torque(T0 - 2.0)  # stale
    h.send_torque(T0, frame_id="inertial")
    assert h.node.predictor.epoch == T0 and h.node.predictor.command_count == 0
    assert h.node.predictor.forecast() is first  # nothing reached the state
    status = h.next_diagnostics()[PREDICTION_STATUS]
    v = values(status)
    assert v["accepted"] == "1"
    expected = {pr.NON_FINITE: 1, pr.WRONG_FRAME: 2, pr.FUTURE_STAMP: 1,
                pr.ZERO_QUATERNION: 1, pr.ABSURD_MAGNITUDE: 2, pr.OUT_OF_ORDER: 1,
                pr.DUPLICATE_STAMP: 1, pr.STALE_COMMAND: 1}
    for reason in pr.REASONS:
        assert v[f"rejected.{reason}"] == str(expected.get(reason, 0)), reason
    for key in ("eps", "valid", "method", "last_measurement_age_s"):
        assert key in v
    assert all(math.isfinite(x) for m in h.forecasts for x in arrays(m)[1].ravel())


def test_a_rejection_is_logged_once_per_reason_not_per_message(
        make: Callable[..., Harness]) -> None:
    h = make()
    logs: list[Log] = []
    h.tester.create_subscription(Log, "/rosout", logs.append, QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    h.send_imu(T0)
    for k in range(5):
        h.send_imu(T0 + 0.01 * (k + 1), rates=[math.inf, 0.0, 1.0])
    for k in range(3):
        h.send_imu(T0 + 0.01 * (k + 1), frame_id="camera")
    h.spin_until(lambda: sum("wrong_frame" in m.msg for m in logs) >= 1, "the log line")
    for _ in range(20):  # let any further (wrong) log lines arrive
        spin_once(h.executor)
    mine = [m.msg for m in logs if m.name == "attitude_predictor"]
    assert sum("non_finite" in m for m in mine) == 1, mine
    assert sum("wrong_frame" in m for m in mine) == 1, mine


def test_a_time_jump_resets(make: Callable[..., Harness]) -> None:
    h = make()
    h.send_imu(T0, orientation=Q0)
    h.set_clock(20.0)  # the simulator restarted, its time starting over
    h.send_imu(20.0, orientation=Q0)
    assert h.node.predictor.epoch == 20.0
    h.forecast_at(20.0)
    v = values(h.next_diagnostics()[PREDICTION_STATUS])
    assert v["resets"] == "1" and v["accepted"] == "2"


def test_dropout_goes_warn_then_error(make: Callable[..., Harness]) -> None:
    h = make(stale_warn_after=1.0, stale_error_after=2.5)
    h.send_imu(T0, orientation=Q0)
    levels = []
    for _ in range(3):
        s = h.next_diagnostics()[PREDICTION_STATUS]
        levels.append(s.level)
        assert float(values(s)["last_measurement_age_s"]) > 0.0
    assert levels == [DiagnosticStatus.WARN, DiagnosticStatus.WARN, DiagnosticStatus.ERROR]


@pytest.mark.parametrize(("spin_rate_min", "warn"), [(1.145, True), (0.5, False)])
def test_despin_warning(make: Callable[..., Harness], spin_rate_min: float, warn: bool) -> None:
    # GEOS-1 burn from 11 rpm spins down ~1e-3 rad/s per s: 1.145 rad/s is crossed within
    # the 10 s horizon, 0.5 rad/s is not.
    h = make(spin_rate_min=spin_rate_min)
    h.send_torque(T0)
    h.send_imu(T0, rates=[0.0, 0.0, 1.15])
    h.forecast_at(T0)
    s = h.next_diagnostics()[SPIN_STATUS]
    v = values(s)
    f = h.node.predictor.forecast()
    assert f is not None
    if not warn:
        assert s.level == DiagnosticStatus.OK and v["predicted_crossing_s"] == "none"
        return
    assert s.level == DiagnosticStatus.WARN, s.message
    assert f.spin_rate_crossing is not None and 0.0 < f.spin_rate_crossing < 10.0
    assert float(v["predicted_crossing_s"]) == pytest.approx(f.spin_rate_crossing, abs=1e-6)
    assert v["crossing_bound"] == "min"


# --- conversions -----------------------------------------------------------------------------


@pytest.mark.parametrize(("t", "sec", "nanosec"), [
    (0.0, 0, 0), (1.5, 1, 500_000_000), (-1.25, -2, 750_000_000),
    (1_700_000_000.123456789, 1_700_000_000, 123_456_768)])  # float64: 2.4e-7 s steps at 1.7e9
def test_stamps_round_trip(t: float, sec: int, nanosec: int) -> None:
    stamp = seconds_to_stamp(t)
    assert (stamp.sec, stamp.nanosec) == (sec, nanosec)
    assert stamp_to_seconds(stamp) == pytest.approx(t, abs=1e-9 * max(1.0, abs(t)))
    with pytest.raises(ValueError):
        seconds_to_stamp(math.nan)


def test_forecast_messages_follow_the_forecast_shape() -> None:
    builder = conv.ForecastMessages(body_frame_id="base_link", inertial_frame_id="inertial")
    for horizon in (10.0, 2.0):
        p = pr.OnlinePredictor(pr.PredictorConfig(forecast_horizon=horizon))
        p.add_imu(pr.ImuMeasurement(stamp_ns=ns(5.0), rates=RATES), now_ns=ns(5.0))
        f = p.forecast()
        assert f is not None
        multi, spin = builder.build(f)
        assert len(multi.points) == len(spin.points) == len(f.times)
        assert stamp_to_seconds(multi.header.stamp) == stamp_to_seconds(spin.header.stamp) == 5.0
        assert stamp_to_seconds(multi.points[-1].time_from_start) == pytest.approx(horizon)
        r = multi.points[-1].transforms[0].rotation
        np.testing.assert_array_equal([r.x, r.y, r.z, r.w], f.quaternion[-1])
        assert spin.points[-1].accelerations[0] == f.spin_acceleration[-1]


@pytest.mark.parametrize(("sec", "nanosec", "usable"), [
    (2**31 - 1, 999_000_000, True), (2**31 - 1, 2**32 - 1, False),  # nanosec past int32 sec
    (2**31 - 1, 999_999_999, True),  # integer ns: the last nanosecond a Time can hold
    (-(2**31), 0, True), (-(2**31), 2**32 - 1, True), (0, 2**32 - 1, True)])
def test_an_input_stamp_no_time_can_hold_is_non_finite(sec: int, nanosec: int,
                                                       usable: bool) -> None:
    msg = Imu()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    m = conv.imu_input(msg)
    assert (m.stamp_ns is not None) == usable
    if m.stamp_ns is not None:  # exact, and it can stamp a forecast again
        assert m.stamp_ns == sec * 1_000_000_000 + nanosec
        again = conv.ns_to_stamp(m.stamp_ns)
        assert again.sec * 1_000_000_000 + again.nanosec == m.stamp_ns
    p = pr.OnlinePredictor(pr.PredictorConfig())
    out = conv.feed_imu(p, msg, now_ns=m.stamp_ns if m.stamp_ns is not None else 0)
    assert out.accepted == usable and (usable or out.reason == pr.NON_FINITE)


# --- stamps near Unix time, unconfirmed jumps, attitude unknown -------------------------------

WALL = 1_700_000_000_123_456_789  # ns: an ordinary wall-clock stamp


def set_clock_ns(h: Harness, t_ns: int) -> None:
    h.now = t_ns / 1e9
    h.clock_pub.publish(Clock(clock=conv.ns_to_stamp(t_ns)))
    h.spin_until(lambda: h.node.now_ns() == t_ns, f"clock {t_ns} ns")
    h.spin_until(lambda: h.node.publications_pending == 0, "the publications")


def imu_ns(t_ns: int, orientation: Any = None, rates: Any = RATES) -> Imu:
    msg = Imu()
    msg.header.stamp = conv.ns_to_stamp(t_ns)
    msg.header.frame_id = "base_link"
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = (
        float(v) for v in rates)
    if orientation is None:
        msg.orientation.w = 1.0
        msg.orientation_covariance[0] = -1.0
    else:
        o = msg.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in orientation)
    return msg


def stamped_ns(h: Harness, messages: list[Any], t_ns: int) -> Any:
    """Wait for the message of ``messages`` stamped exactly ``t_ns``."""
    def find() -> Any:
        return next((m for m in reversed(messages)
                     if conv.stamp_to_ns(m.header.stamp) == t_ns), None)
    h.spin_until(lambda: find() is not None, f"a message stamped {t_ns} ns")
    return find()


def publish_imu(h: Harness, msg: Imu) -> None:
    before = h.counts()
    h.imu_pub.publish(msg)
    h._await_processing(before)


@pytest.mark.parametrize(("bad", "reason"), [
    (0, "unconfirmed_jump"), (WALL - 3600 * 10**9, "unconfirmed_jump"),
    (WALL + 365 * 86400 * 10**9, "future_stamp")])
def test_one_bad_stamp_in_a_wall_clock_stream_costs_no_forecast(
        make: Callable[..., Harness], bad: int, reason: str) -> None:
    h = make(forecast_rate=10.0)
    clean = pr.OnlinePredictor(h.node.config)  # the same stream without the bad message
    epochs = [WALL + k * 10**8 for k in range(8)]  # exactly 10 Hz
    for k, t in enumerate(epochs):
        set_clock_ns(h, t)
        if k == 4:
            publish_imu(h, imu_ns(bad, rates=[0.0, 0.3, 2.0]))
        msg = imu_ns(t, orientation=Q0 if k == 0 else None)
        publish_imu(h, msg)
        assert conv.feed_imu(clean, msg, now_ns=t).forecast_due
        mine = stamped_ns(h, h.forecasts, t)  # one forecast per message
        clean_forecast = clean.forecast()
        assert clean_forecast is not None
        assert conv.stamp_to_ns(mine.header.stamp) == t
        _, q, w, _ = arrays(mine)
        np.testing.assert_allclose(q, clean_forecast.quaternion, rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(w, clean_forecast.omega, rtol=0.0, atol=1e-12)
    v = values(h.next_diagnostics()[PREDICTION_STATUS])
    assert v[f"rejected.{reason}"] == "1" and v["resets"] == "0" and v["accepted"] == "8"


def test_attitude_outputs_wait_for_an_orientation_after_a_gap(
        make: Callable[..., Harness]) -> None:
    h = make(use_orientation=True, stale_warn_after=5.0, stale_error_after=10.0)
    set_clock_ns(h, WALL)
    publish_imu(h, imu_ns(WALL, orientation=Q0))
    later = WALL + 10**6 * 10**9  # far beyond max_propagation_segments: not bridged
    set_clock_ns(h, later)
    publish_imu(h, imu_ns(later))  # no orientation: attitude unknown
    assert not h.node.predictor.attitude_known
    stamped_ns(h, h.spins, later)  # the rates are still forecast
    n_forecasts, n_attitudes = len(h.forecasts), len(h.attitudes)
    status = h.next_diagnostics()[PREDICTION_STATUS]
    v = values(status)
    assert v["attitude_known"] == "false" and v["resets.gap"] == "1"
    assert status.level == DiagnosticStatus.WARN and "attitude unknown" in status.message
    assert len(h.forecasts) == n_forecasts and len(h.attitudes) == n_attitudes  # withheld
    assert all(conv.stamp_to_ns(m.header.stamp) != later for m in h.forecasts)
    fixed = later + 10**8
    set_clock_ns(h, fixed)
    publish_imu(h, imu_ns(fixed, orientation=Q0))  # an orientation: known again
    stamped_ns(h, h.forecasts, fixed)
    set_clock_ns(h, fixed + 10**8)
    h.spin_until(lambda: len(h.attitudes) > n_attitudes, "~/attitude again")
