"""The ROS graph a user has: planned manoeuvres for late joiners, several spacecraft in one
graph and in one process, a /clock the time source cannot read, previews.

Every wait is on a condition (a message arrived, a counter reached a value); the wall
deadline of rosutil.spin_until is only a safety net.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, KeyValue
from geometry_msgs.msg import QuaternionStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Log
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from rosutil import parameters, process_env, spin_until, stop
from sensor_msgs.msg import Imu

from attitude_predictor.ros.conversions import seconds_to_stamp, stamp_to_seconds
from attitude_predictor.ros.predictor_node import (
    PredictorNode,
    preview_topic,
    previews_out_of_reach,
)
from attitude_predictor.ros.torque_profile_node import TorqueProfileNode

LEAD = 200.0  # s: torque_profile publishes both GEOS-1 commands (t = 0 and t = 181) at once
PROCESS_WAIT = 90.0  # s of wall time for a child process to come up (a safety net)
# The plan's commands a late joiner uses: the t = 181 s one (planned, ahead of now) and
# the t = 0 one (in effect now, though older than max_command_latency).
USABLE = 2


@pytest.fixture
def executor(context: Context) -> Iterator[SingleThreadedExecutor]:
    ex = SingleThreadedExecutor(context=context)
    yield ex
    ex.shutdown()


def _values(status: Any) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def _torque(stamp: float, x: float) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp = seconds_to_stamp(stamp)
    msg.header.frame_id = "base_link"
    msg.wrench.torque.x = x
    return msg


# --- planned manoeuvres reach late joiners ----------------------------------------------------


def test_a_predictor_started_after_the_plan_gets_it_and_a_volatile_publisher_connects(
        context: Context, executor: SingleThreadedExecutor) -> None:
    profile = TorqueProfileNode(context=context,
                                parameter_overrides=parameters({"lead_time": LEAD}))
    executor.add_node(profile)
    spin_until(executor, lambda: profile.done, "the plan to be published")
    predictor = PredictorNode(context=context)
    executor.add_node(predictor)
    spin_until(executor, lambda: predictor.late_joiner_commands == 2,
               "the kept plan on the transient-local route")
    accepted = predictor.predictor.counters().inputs["torque_cmd"]
    assert accepted.accepted == USABLE, accepted
    tester = Node("volatile_controller", context=context)
    executor.add_node(tester)
    pub = tester.create_publisher(WrenchStamped, "torque_cmd", QoSProfile(
        depth=10, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE))
    spin_until(executor, lambda: pub.get_subscription_count() >= 1, "the volatile route")
    now = predictor.now_seconds()
    pub.publish(_torque(now, 0.5))
    spin_until(executor, lambda: predictor.predictor.counters().inputs[
        "torque_cmd"].accepted == USABLE + 1, "the volatile command")
    assert predictor.late_joiner_commands == 2  # it did not come by the other route
    for node in (tester, predictor, profile):
        node.destroy_node()


def _diagnostics_probe(context: Context, executor: SingleThreadedExecutor,
                       name: str = "graph_probe") -> tuple[Node, list[DiagnosticArray]]:
    probe = Node(name, context=context)
    got: list[DiagnosticArray] = []
    probe.create_subscription(DiagnosticArray, "/diagnostics", got.append, 100)
    executor.add_node(probe)
    return probe, got


def _latest(got: list[DiagnosticArray], status_name: str) -> dict[str, str] | None:
    for msg in reversed(got):
        for status in msg.status:
            if status.name == status_name:
                return _values(status)
    return None


def _node(*args: str, module: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", f"attitude_predictor.ros.{module}",
                             "--ros-args", *args], env=process_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def test_late_joiner_and_volatile_publisher_as_separate_processes(
        context: Context, executor: SingleThreadedExecutor) -> None:
    probe, got = _diagnostics_probe(context, executor)
    plan: list[WrenchStamped] = []
    probe.create_subscription(WrenchStamped, "torque_cmd", plan.append, QoSProfile(
        depth=10, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    pub = probe.create_publisher(WrenchStamped, "torque_cmd", 10)
    procs = [_node("-p", f"lead_time:={LEAD}", module="torque_profile_node")]
    try:
        spin_until(executor, lambda: len(plan) == 2, "the plan", timeout=PROCESS_WAIT)
        procs.append(_node(module="predictor_node"))  # after the plan was published
        status = "attitude_predictor: prediction"

        def accepted() -> int:
            v = _latest(got, status)
            return -1 if v is None else int(v["accepted.torque_cmd"])

        spin_until(executor, lambda: accepted() == USABLE, "the plan in the predictor",
                   timeout=PROCESS_WAIT)
        spin_until(executor, lambda: pub.get_subscription_count() >= 1,
                   "the volatile publisher to reach the predictor's volatile route")
        pub.publish(_torque(probe.get_clock().now().nanoseconds * 1e-9, 0.25))
        spin_until(executor, lambda: accepted() == USABLE + 1, "the volatile command")
        assert all(p.poll() is None for p in procs)
    finally:
        errors = [stop(p, timeout=30) for p in procs]
        probe.destroy_node()
    assert all(p.returncode == 0 for p in procs), errors
    assert not any("Traceback" in e for e in errors), errors


# --- a /clock the time source cannot read -----------------------------------------------------


def test_a_clock_before_1970_does_not_kill_the_node(
        context: Context, executor: SingleThreadedExecutor) -> None:
    probe, got = _diagnostics_probe(context, executor)
    logs: list[Log] = []
    probe.create_subscription(Log, "/rosout", logs.append, QoSProfile(
        depth=100, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    clock = probe.create_publisher(Clock, "/clock", 10)
    proc = _node("-p", "use_sim_time:=true", module="predictor_node")
    t = 50.0

    def diagnostics_after(start: float) -> Callable[[], bool]:
        def done() -> bool:
            nonlocal t
            t += 0.5  # sim time moves on; diagnostics come once per second of it
            clock.publish(Clock(clock=seconds_to_stamp(t)))
            return any(stamp_to_seconds(m.header.stamp) >= start for m in got)
        return done

    def failure_logged() -> bool:
        if not any("a callback failed and was skipped" in m.msg for m in logs):
            bad = Clock()
            bad.clock.sec = -10
            clock.publish(bad)  # again until the node has taken it
            return False
        return True

    try:
        spin_until(executor, diagnostics_after(50.0), "the node spinning",
                   timeout=PROCESS_WAIT)
        spin_until(executor, failure_logged, "the bad clock to be taken")
        spin_until(executor, diagnostics_after(t + 1.0), "diagnostics after the bad clock")
        assert proc.poll() is None
    finally:
        err = stop(proc, timeout=30)
        probe.destroy_node()
    assert proc.returncode == 0, err
    assert "Traceback" not in err, err


# --- several spacecraft ---------------------------------------------------------------------------


def test_two_spacecraft_in_namespaces_as_separate_processes(
        context: Context, executor: SingleThreadedExecutor) -> None:
    # sat_a spins at 1.15 rad/s, sat_b at 0.6 rad/s: each predictor must follow its own
    rates = {"sat_a": 1.15, "sat_b": 0.6}
    probe, got = _diagnostics_probe(context, executor)
    truth: dict[str, list[Odometry]] = {ns: [] for ns in rates}
    odometry: dict[str, list[Odometry]] = {ns: [] for ns in rates}
    for ns in rates:
        probe.create_subscription(Odometry, f"/{ns}/truth", truth[ns].append, 100)
        probe.create_subscription(Odometry, f"/{ns}/attitude_predictor/odometry",
                                  odometry[ns].append, 100)
    procs = []
    try:
        for ns, w in rates.items():
            procs.append(_node("-r", f"__ns:=/{ns}", "-p", f"initial_rates:=[0.0, 0.0, {w}]",
                               "-p", "imu_rate:=20.0", "-p", "truth_rate:=20.0",
                               module="simulator_node"))
            procs.append(_node("-r", f"__ns:=/{ns}", "-p", "spin_axis:=z",
                               "-p", "publish_rate:=10.0", module="predictor_node"))
        for ns in rates:
            spin_until(executor, lambda ns=ns: len(odometry[ns]) >= 5 and len(truth[ns]) >= 5,
                       f"{ns}: odometry and truth", timeout=PROCESS_WAIT)
            names = [f"{ns}/attitude_predictor: prediction",
                     f"{ns}/attitude_predictor: spin rate"]
            spin_until(executor, lambda names=names: all(
                _latest(got, n) is not None for n in names), f"{ns}: diagnostics")
            hardware = {s.hardware_id for m in got for s in m.status if s.name in names}
            assert hardware == {"attitude_predictor"}
        for ns, w in rates.items():
            # the single-spacecraft figure: the predicted rate follows the truth to the
            # gyro noise (0.0005 rad/s per sample) plus the torque-free drift (none)
            odo = odometry[ns][-1].twist.twist.angular
            assert odo.z == pytest.approx(w, abs=0.01), ns
            measured = truth[ns][-1].twist.twist.angular
            assert measured.z == pytest.approx(w, abs=1e-9), ns
        assert all(p.poll() is None for p in procs)
    finally:
        errors = [stop(p, timeout=30) for p in procs]
        probe.destroy_node()
    assert all(p.returncode == 0 for p in procs), errors


def test_ten_predictors_in_one_executor_each_take_every_message(
        context: Context, executor: SingleThreadedExecutor) -> None:
    n, messages, t0 = 10, 100, 100.0
    nodes = [PredictorNode(context=context, namespace=f"sat_{i}", parameter_overrides=
                           parameters({"use_sim_time": True, "spin_axis": "z",
                                       "preview_horizons": None}))
             for i in range(n)]
    tester = Node("feeder", context=context)
    for node in (*nodes, tester):
        executor.add_node(node)
    imu_pubs = [tester.create_publisher(Imu, f"/sat_{i}/imu", QoSProfile(
        depth=10, reliability=ReliabilityPolicy.RELIABLE)) for i in range(n)]
    clock = tester.create_publisher(Clock, "/clock", 10)
    spin_until(executor, lambda: all(p.get_subscription_count() >= 1 for p in imu_pubs)
               and clock.get_subscription_count() >= n, "ten predictors")
    msg = Imu()
    msg.header.frame_id = "base_link"
    msg.orientation.w = 1.0
    msg.orientation_covariance[0] = -1.0
    msg.angular_velocity.z = 1.15
    for k in range(messages):  # 50 Hz of stamps; the next only once all took this one
        t = t0 + 0.02 * k
        clock.publish(Clock(clock=seconds_to_stamp(t)))
        spin_until(executor, lambda t=t: all(abs(x.now_seconds() - t) < 1e-9 for x in nodes),
                   "the clock")
        msg.header.stamp = seconds_to_stamp(t)
        for pub in imu_pubs:
            pub.publish(msg)
        spin_until(executor, lambda k=k: all(
            x.predictor.counters().inputs["imu"].accepted == k + 1 for x in nodes),
            f"message {k} in every predictor")
    for node in nodes:
        counters = node.predictor.counters()
        assert counters.lost == 0 and counters.inputs["imu"].accepted == messages
        assert node.status_prefix == node.get_namespace().strip("/") + "/attitude_predictor"
    for node in (*nodes, tester):
        node.destroy_node()


# --- previews -------------------------------------------------------------------------------------


def test_previews_predict_now_plus_h_within_the_forecast_horizon(
        context: Context, executor: SingleThreadedExecutor) -> None:
    node = PredictorNode(context=context, parameter_overrides=parameters(
        {"use_sim_time": True, "spin_axis": "z", "preview_horizons": [1.0, 10.0],
         "publish_rate": 10.0}))
    tester = Node("preview_probe", context=context)
    for x in (node, tester):
        executor.add_node(x)
    previews: dict[float, list[Odometry]] = {1.0: [], 10.0: []}
    for h, got in previews.items():
        assert preview_topic(h) == f"~/preview/horizon_{round(h * 1000)}ms"
        tester.create_subscription(Odometry, f"attitude_predictor/preview/horizon_"
                                   f"{round(h * 1000)}ms", got.append, 100)
    attitudes: list[QuaternionStamped] = []
    tester.create_subscription(QuaternionStamped, "attitude_predictor/attitude",
                               attitudes.append, 100)
    imu = tester.create_publisher(Imu, "imu", 10)
    clock = tester.create_publisher(Clock, "/clock", 10)
    # matched from the node's end: the publishers' own subscription counts
    outputs = [*node._preview_pubs.values(), node._attitude_pub]
    spin_until(executor, lambda: imu.get_subscription_count() >= 1
               and clock.get_subscription_count() >= 1
               and all(p.get_subscription_count() >= 1 for p in outputs), "the node")
    tick = 100_000_000  # ns: the publish period, so that every clock step is one tick
    t0_ns = 100 * 10**9

    def set_clock(t_ns: int) -> None:
        clock.publish(Clock(clock=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)))
        spin_until(executor, lambda: node.now_ns() == t_ns, "the clock")

    set_clock(t0_ns)
    t0 = t0_ns * 1e-9
    msg = Imu()
    msg.header.stamp = seconds_to_stamp(t0)
    msg.header.frame_id = "base_link"
    msg.orientation.w = 1.0
    msg.angular_velocity.z = 1.15
    imu.publish(msg)
    spin_until(executor, lambda: node.predictor.counters().accepted == 1, "the measurement")
    t_ns = t0_ns
    while not previews[1.0]:  # sim time moves only after the node published this tick
        t_ns += tick
        assert t_ns <= t0_ns + 50 * tick, "no preview"
        set_clock(t_ns)
        spin_until(executor, lambda t_ns=t_ns: any(
            a.header.stamp.sec * 10**9 + a.header.stamp.nanosec == t_ns for a in attitudes),
            "the attitude of this tick")
        # the previews are published in the same callback, before the attitude
        spin_until(executor, lambda t_ns=t_ns: len(previews[1.0]) >= 1, "the preview")
    first = previews[1.0][0]
    stamp = stamp_to_seconds(first.header.stamp)
    assert stamp - 1.0 == pytest.approx(t0, abs=1.0)  # now + 1 s, now within the run
    state = node.predictor.state_at(stamp)
    assert state is not None
    q = first.pose.pose.orientation
    np.testing.assert_allclose([q.x, q.y, q.z, q.w], state.quaternion, atol=1e-12)
    # the 10 s preview targets now + 10 > t0 + forecast_horizon (10 s): none yet
    assert all(stamp_to_seconds(m.header.stamp) <= t0 + 10.0 + 1e-9 for m in previews[10.0])
    for x in (tester, node):
        x.destroy_node()


def test_previews_at_or_beyond_the_forecast_horizon_are_named(context: Context) -> None:
    """The defaults (a 10 s preview, a 10 s forecast horizon) give a preview that is
    published only while the clock is at or behind the last measurement's stamp: the
    node names it (and logs it at start-up)."""
    assert previews_out_of_reach((1.0, 10.0), 10.0) == (10.0,)
    assert previews_out_of_reach((1.0, 9.999), 10.0) == ()
    node = PredictorNode(context=context)
    assert node.config.forecast_horizon == 10.0
    assert node.previews_out_of_reach == (10.0,)
    node.destroy_node()
    node = PredictorNode(context=context, parameter_overrides=parameters(
        {"forecast_horizon": 12.0}))
    assert node.previews_out_of_reach == ()
    node.destroy_node()


_unused: tuple[Callable[..., Any], ...] = (KeyValue,)
