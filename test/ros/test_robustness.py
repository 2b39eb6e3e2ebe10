# rclpy and the message packages are untyped:
# mypy: disable-error-code="no-untyped-call, import-untyped"
"""Robustness of predictor_node: bad messages into a running process, faults, losses.

The in-process bad-message, bad-parameter, dropout and time-jump tests are in
test_predictor_node.py; here:

* a running ``predictor_node`` process (``python -m attitude_predictor.ros.predictor_node``
  on sim time, LOCALHOST discovery, this test's domain id) gets one message of every bad
  kind, stays up, counts each by reason in /diagnostics, logs each reason once, publishes
  nothing non-finite and exits 0 on SIGINT;
* faults in-process: a simulator restarted mid-run (its stream starting over), a burst of
  5000 torque commands, IMU losses counted from stamp gaps and middleware events.

Waits are bounded by a wall-clock deadline (a failure to arrive, never a timing
assertion).
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from functools import partial
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import QuaternionStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.event_handler import QoSSubscriptionEventType, UnsupportedEventTypeError
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from rosutil import (
    WAIT,
    closing_factory,
    parameters,
    process_env,
    spin_for,
    spin_once,
    spin_until,
    stop,
)
from sensor_msgs.msg import Imu
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from attitude_predictor.core import online as pr
from attitude_predictor.core import quaternion as quat
from attitude_predictor.ros.conversions import (
    PREDICTION_STATUS,
    seconds_to_stamp,
    stamp_to_seconds,
)
from attitude_predictor.ros.predictor_node import PredictorNode

INERTIA = [100.0, 150.0, 185.42]  # GEOS-1
RATES = [0.01, -0.02, 1.15]
Q0 = quat.normalize([0.1, -0.2, 0.3, 0.9]).tolist()
TORQUE = [3.2621471191591866, -3.8876755488288133, 0.0]
NAN, INF = math.nan, math.inf


def imu_msg(t: float, rates: Any = RATES, orientation: Any = None,
            frame_id: str = "base_link") -> Imu:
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
    return msg


def torque_msg(t: float, torque: Any = TORQUE, frame_id: str = "") -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp = seconds_to_stamp(t)
    msg.header.frame_id = frame_id
    msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = (float(v) for v in torque)
    return msg


def values(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def published_numbers(forecasts: list[MultiDOFJointTrajectory], spins: list[JointTrajectory],
                      attitudes: list[QuaternionStamped], odometry: list[Odometry]) -> np.ndarray:
    """Every number the predictor published in these messages, flattened."""
    out: list[float] = []
    for m in forecasts:
        for p in m.points:
            r, v, a = p.transforms[0].rotation, p.velocities[0].angular, p.accelerations[0].angular
            out += [r.x, r.y, r.z, r.w, v.x, v.y, v.z, a.x, a.y, a.z]
    for s in spins:
        for p in s.points:
            out += [*p.positions, *p.velocities, *p.accelerations]
    for q in attitudes:
        out += [q.quaternion.x, q.quaternion.y, q.quaternion.z, q.quaternion.w]
    for o in odometry:
        ori, w = o.pose.pose.orientation, o.twist.twist.angular
        out += [ori.x, ori.y, ori.z, ori.w, w.x, w.y, w.z]
    return np.array(out, dtype=np.float64)


class Probe:
    """A test node: publishes imu, torque_cmd and /clock, records the predictor's outputs."""

    def __init__(self, ctx: Context, *, imu_depth: int = 100, torque_depth: int = 100,
                 prefix: str = "attitude_predictor") -> None:
        self.node = Node("robustness_probe", context=ctx)
        self.forecasts: list[MultiDOFJointTrajectory] = []
        self.spins: list[JointTrajectory] = []
        self.attitudes: list[QuaternionStamped] = []
        self.odometry: list[Odometry] = []
        self.diagnostics: list[DiagnosticArray] = []
        sub = self.node.create_subscription
        sub(MultiDOFJointTrajectory, f"{prefix}/forecast", self.forecasts.append, 100)
        sub(JointTrajectory, f"{prefix}/spin_rate_forecast", self.spins.append, 100)
        sub(QuaternionStamped, f"{prefix}/attitude", self.attitudes.append, 100)
        sub(Odometry, f"{prefix}/odometry", self.odometry.append, 100)
        sub(DiagnosticArray, "/diagnostics", self.diagnostics.append, 100)
        self.imu_pub = self.node.create_publisher(
            Imu, "imu", QoSProfile(depth=imu_depth, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.torque_pub = self.node.create_publisher(WrenchStamped, "torque_cmd", torque_depth)
        self.clock_pub = self.node.create_publisher(Clock, "/clock", 10)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.now = 0.0

    def spin_until(self, done: Callable[[], bool], what: str, timeout: float = WAIT) -> None:
        spin_until(self.executor, done, what, timeout=timeout)

    def spin_for(self, seconds: float) -> None:
        spin_for(self.executor, seconds)

    def connected(self) -> bool:
        return (all(p.get_subscription_count() > 0
                    for p in (self.imu_pub, self.torque_pub, self.clock_pub))
                and self.node.count_publishers("/diagnostics") > 0)

    def diagnostics_at(self, t: float) -> dict[str, DiagnosticStatus] | None:
        """The statuses of the latest diagnostics stamped in [t, t + 0.04) s, if any."""
        for m in reversed(self.diagnostics):
            if t - 1e-9 <= stamp_to_seconds(m.header.stamp) < t + 0.04:
                return {s.name: s for s in m.status}
        return None

    def advance(self, t: float) -> dict[str, DiagnosticStatus]:
        """Publish /clock = t (re-sent until the node shows it) and return its diagnostics."""
        self.now = t
        deadline = time.monotonic() + WAIT
        while True:  # re-sent: a /clock published before the node matched is lost
            self.clock_pub.publish(Clock(clock=seconds_to_stamp(t)))
            resend = time.monotonic() + 0.1
            while self.diagnostics_at(t) is None and time.monotonic() < resend:
                spin_once(self.executor)
            found = self.diagnostics_at(t)
            if found is not None:
                return found
            assert time.monotonic() < deadline, (
                f"gave up waiting for diagnostics at {t}; got "
                f"{[stamp_to_seconds(m.header.stamp) for m in self.diagnostics[-5:]]}")

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


# --- bad messages into a running process -----------------------------------------------------

T0 = 100.0
COMMAND_LATENCY = 5.0  # the process's max_command_latency, s (default 0.5)
STEP = 0.05  # s of sim time per clock step and diagnostics period of the process

# (input, message, expected outcome: "accepted" or a reason); sent in this order at now = T0
BAD_MESSAGES: list[tuple[str, Any, str]] = [
    ("imu", imu_msg(T0, orientation=Q0), "accepted"),
    ("torque", torque_msg(T0), "accepted"),
    ("imu", imu_msg(T0 + 0.01, rates=[NAN, 0.0, 1.0]), pr.NON_FINITE),
    ("imu", imu_msg(T0 + 0.02, rates=[0.0, INF, 1.0]), pr.NON_FINITE),
    ("imu", imu_msg(T0 + 0.03, orientation=[0.0, NAN, 0.0, 1.0]), pr.NON_FINITE),
    ("imu", imu_msg(T0 + 0.04, orientation=[0.0, 0.0, 0.0, 0.0]), pr.ZERO_QUATERNION),
    ("imu", imu_msg(T0 + 0.05, orientation=[2.0 * v for v in Q0]), "accepted"),  # renormalised
    ("imu", imu_msg(T0 + 0.06, frame_id="camera"), pr.WRONG_FRAME),
    ("imu", imu_msg(T0 + 1.0e4), pr.FUTURE_STAMP),  # beyond future_tolerance (0.5 s)
    ("imu", imu_msg(T0 + 0.02), pr.OUT_OF_ORDER),  # 0.03 s before the last accepted
    ("imu", imu_msg(T0 + 0.05), pr.DUPLICATE_STAMP),
    ("imu", imu_msg(T0 + 0.07, rates=[0.0, 0.0, 1.0e3]), pr.ABSURD_MAGNITUDE),  # > 100 rad/s
    ("imu", imu_msg(T0 + 0.08, rates=[1.0e300, 0.0, 0.0]), pr.ABSURD_MAGNITUDE),
    ("torque", torque_msg(T0, [NAN, 0.0, 0.0]), pr.NON_FINITE),
    ("torque", torque_msg(T0, [0.0, -INF, 0.0]), pr.NON_FINITE),
    ("torque", torque_msg(T0, frame_id="inertial"), pr.WRONG_FRAME),
    ("torque", torque_msg(T0, [0.0, 0.0, 1.0e6]), pr.ABSURD_MAGNITUDE),  # > 1e4 N m
    ("torque", torque_msg(T0 - COMMAND_LATENCY - 1.0), pr.STALE_COMMAND),
    ("torque", torque_msg(T0 + 1.0e5), pr.FUTURE_STAMP),  # > max_command_lead (3600 s)
    ("imu", imu_msg(T0 + 0.10), "accepted"),
]


def _expected_rejections() -> dict[str, int]:
    out = dict.fromkeys(pr.REASONS, 0)
    for _, _, outcome in BAD_MESSAGES:
        if outcome != "accepted":
            out[outcome] += 1
    return out


def test_a_running_node_survives_every_bad_message(context: Context) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "attitude_predictor.ros.predictor_node", "--ros-args",
         "-p", "use_sim_time:=true", "-p", "spin_axis:=z", "-p", "qos_depth:=100",
         # diagnostics every STEP of sim time: the test advances the clock by one STEP
         # at a time and only after it has read the counters, so a loaded machine costs
         # wall time, never the sim-time budget of the commands
         "-p", f"diagnostics_period:={STEP}",
         "-p", "stale_warn_after:=10.0", "-p", "stale_error_after:=20.0",
         # a command stays acceptable for COMMAND_LATENCY s of sim time after its stamp,
         # longer than any clock this test sets before it checks the command arrived
         # (/clock and torque_cmd are separate topics: the node may take a later /clock
         # before an earlier command)
         "-p", f"max_command_latency:={COMMAND_LATENCY}",
         "-p", f"time_jump_threshold:={COMMAND_LATENCY + 1.0}"],
        env=process_env(RCUTILS_COLORIZED_OUTPUT="0"), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    probe = Probe(context)
    try:
        probe.spin_until(probe.connected, "the predictor process to connect", timeout=60.0)
        start = probe.advance(T0)
        assert values(start[PREDICTION_STATUS])["accepted"] == "0"
        for source, msg, _ in BAD_MESSAGES:  # paced: one process, in publish order
            (probe.imu_pub if source == "imu" else probe.torque_pub).publish(msg)
            probe.spin_for(0.02)
        sent = len(BAD_MESSAGES)

        def arrived(statuses: dict[str, DiagnosticStatus]) -> int:
            v = values(statuses[PREDICTION_STATUS])
            return int(v["accepted"]) + sum(int(v[f"rejected.{r}"]) for r in pr.REASONS)

        t = T0 + STEP + 0.001  # the next diagnostics tick
        statuses = probe.advance(t)
        while arrived(statuses) < sent:
            t += STEP
            assert t < T0 + COMMAND_LATENCY, "the node did not take every message"
            statuses = probe.advance(t)
        status = statuses[PREDICTION_STATUS]
        v = values(status)
        accepted = sum(outcome == "accepted" for _, _, outcome in BAD_MESSAGES)
        assert v["accepted"] == str(accepted)
        for reason, n in _expected_rejections().items():
            assert v[f"rejected.{reason}"] == str(n), reason
        assert v["renormalized"] == "1" and v["resets"] == "0"
        assert v["propagation_failures"] == "0"
        assert status.level == DiagnosticStatus.OK, status.message
        assert float(v["forecast_epoch"]) == pytest.approx(T0 + 0.10, abs=1e-9)

        # the simulator restarts: its time starts over, the clock goes back
        for _ in range(3):
            probe.clock_pub.publish(Clock(clock=seconds_to_stamp(20.0)))
            probe.spin_for(0.05)
        for k, stamp in enumerate((20.0, 20.01)):  # resets whatever the node's now
            probe.imu_pub.publish(imu_msg(stamp, orientation=Q0 if k == 0 else None))
            probe.spin_for(0.02)
        probe.advance(21.0)  # the node's clock follows
        probe.torque_pub.publish(torque_msg(20.9))  # 0.1 s late on the new clock: fine
        t = 21.0 + STEP + 0.001
        statuses = probe.advance(t)
        while int(values(statuses[PREDICTION_STATUS])["accepted"]) < accepted + 3:
            t += STEP
            assert t < 20.9 + COMMAND_LATENCY, (
                "the node did not take the messages after the restart")
            statuses = probe.advance(t)
        v = values(statuses[PREDICTION_STATUS])
        assert v["resets"] == "1" and v["accepted.torque_cmd"] == "2"
        assert v["rejected.out_of_order"] == "1"  # the restart is not out of order
        # the first message after the reset is forecast; 20.01 is throttled (10 Hz)
        assert float(v["forecast_epoch"]) == pytest.approx(20.0, abs=1e-9)
        for key in ("lost", "lost.gaps", "lost.sequence", "lost.qos", "dropouts"):
            assert v[key] == "0", key  # a reset is not a loss
        probe.spin_until(lambda: any(abs(stamp_to_seconds(m.header.stamp) - 20.0) < 1e-9
                                     for m in probe.forecasts), "a forecast after the restart")
        assert proc.poll() is None, "the node exited"
    finally:
        probe.close()
        err = stop(proc, timeout=20)
    assert proc.returncode == 0, err
    assert "Traceback" not in err, err
    assert probe.forecasts and probe.spins and probe.attitudes and probe.odometry
    numbers = published_numbers(probe.forecasts, probe.spins, probe.attitudes, probe.odometry)
    assert numbers.size > 1000 and np.all(np.isfinite(numbers))
    # one log line per reason and input, not one per message (throttled, 10 s)
    for source, reason in (("imu", pr.NON_FINITE), ("imu", pr.ABSURD_MAGNITUDE),
                           ("torque_cmd", pr.NON_FINITE), ("torque_cmd", pr.FUTURE_STAMP)):
        lines = [line for line in err.splitlines()
                 if f"rejected {source} message: {reason}" in line]
        assert len(lines) == 1, (source, reason, err)


# --- faults, in-process ----------------------------------------------------------------------


class InProcess(Probe):
    """A PredictorNode (sim time) and the probe on one executor."""

    def __init__(self, ctx: Context, *, torque_depth: int = 100, **overrides: Any) -> None:
        super().__init__(ctx, torque_depth=torque_depth)
        params = {"use_sim_time": True, "inertia": INERTIA, "spin_axis": "z", **overrides}
        self.predictor_node = PredictorNode(context=ctx, parameter_overrides=parameters(params))
        self.executor.add_node(self.predictor_node)
        self.spin_until(self.connected, "the node's subscriptions")

    @property
    def predictor(self) -> pr.OnlinePredictor:
        return self.predictor_node.predictor

    def arrived(self) -> int:
        return sum(c.count for c in self.predictor.counters().inputs.values())

    def set_clock(self, t: float) -> None:
        self.now = t
        self.clock_pub.publish(Clock(clock=seconds_to_stamp(t)))
        self.spin_until(lambda: abs(self.predictor_node.now_seconds() - t) < 1e-9, f"clock {t}")
        # what the new time made due is published by the node's forecast thread
        self.spin_until(lambda: self.predictor_node.publications_pending == 0,
                        "the publications")

    def send(self, msg: Any) -> None:
        """Publish one imu or torque message and wait until the node has taken it."""
        before = self.arrived()
        (self.imu_pub if isinstance(msg, Imu) else self.torque_pub).publish(msg)
        self.spin_until(lambda: self.arrived() > before, "the node to take the message")

    def next_diagnostics(self) -> dict[str, DiagnosticStatus]:
        return self.advance(self.now + 1.01)

    def close(self) -> None:
        super().close()
        self.predictor_node.destroy_node()


@pytest.fixture
def make(context: Context) -> Iterator[Callable[..., InProcess]]:
    with closing_factory(partial(InProcess, context)) as factory:
        yield factory


def test_a_restarted_simulator_resets_and_its_new_stream_is_taken(
        make: Callable[..., InProcess]) -> None:
    h = make(stale_warn_after=5.0, stale_error_after=10.0)  # diagnostics come at 1 Hz
    h.set_clock(100.5)
    h.send(torque_msg(100.2))
    h.send(torque_msg(103.0, [0.0, 0.0, -1.0]))  # a planned manoeuvre of the first run
    for k in range(51):  # 100 Hz from 100 s; period learnt
        h.send(imu_msg(100.0 + 0.01 * k, orientation=Q0))
    h.send(imu_msg(100.505, rates=[NAN, 0.0, 0.0]))  # a warning logged before the reset
    assert h.predictor.imu_period == pytest.approx(0.01, rel=1e-6)
    h.set_clock(0.0)  # restarted: its clock and stamps start over at 0
    for k in range(31):
        h.send(imu_msg(0.01 * k))
    c = h.predictor.counters()
    assert c.resets == 1 and c.rejected[pr.OUT_OF_ORDER] == 0
    assert c.lost == 0 and c.dropouts == 0  # a restart is neither a loss nor a pause
    assert c.inputs[pr.IMU].accepted == 51 + 31
    assert h.predictor.epoch == pytest.approx(0.3) and h.predictor.command_count == 0
    assert not np.any(h.predictor.torque_at(3.0))  # the old run's manoeuvre is gone
    h.set_clock(0.35)
    h.send(torque_msg(0.3))  # a command on the new clock is not stale
    assert h.predictor.counters().inputs[pr.TORQUE].accepted == 3
    epochs = {round(stamp_to_seconds(m.header.stamp), 6) for m in h.forecasts}
    h.spin_until(lambda: {0.0, 0.1, 0.2, 0.3} <= {
        round(stamp_to_seconds(m.header.stamp), 6) for m in h.forecasts},
        "forecasts of the new run at 10 Hz of its stamps")
    assert 100.5 in epochs or 100.4 in epochs  # the first run was forecast too
    status = h.next_diagnostics()[PREDICTION_STATUS]
    v = values(status)
    assert v["resets"] == "1" and v["lost"] == "0"
    assert status.level == DiagnosticStatus.OK, status.message
    numbers = published_numbers(h.forecasts, h.spins, h.attitudes, h.odometry)
    assert np.all(np.isfinite(numbers))


BURST = 5000


@pytest.mark.parametrize("qos_depth", [BURST, 10])
def test_a_burst_of_torque_commands_is_bounded_and_the_node_responsive(
        make: Callable[..., InProcess], qos_depth: int) -> None:
    # 5000 planned commands stamped over one second, published back to back (the node
    # does not spin meanwhile). With a subscription deep enough for all of them, the
    # bound on commands within one forecast_horizon (max_propagation_segments, 256; all
    # of them are within one) holds and the rest are refused as queue_full; with the default
    # depth (10) the reliable middleware keeps the last 10 only, silently (no QoS
    # event): the jump in the publication sequence numbers counts the others lost.
    # Either way the schedule stays bounded and the node answers the next measurement.
    h = make(qos_depth=qos_depth, torque_depth=BURST)
    h.set_clock(T0)
    h.send(imu_msg(T0, orientation=Q0))
    h.send(torque_msg(T0))  # the command stream has begun (a first sequence number)
    for k in range(1, BURST):
        h.torque_pub.publish(torque_msg(T0 + 0.01 + 2e-4 * k, [0.0, 0.0, 1e-3 * (k % 7)]))
    def all_accounted() -> bool:  # each one arrived, or a later one's number counts it lost
        torque = h.predictor.counters().inputs[pr.TORQUE]
        return torque.count + torque.lost == BURST

    h.spin_until(all_accounted, "every command taken or counted lost")
    c = h.predictor.counters()
    torque = c.inputs[pr.TORQUE]
    cfg = h.predictor.config
    cap = min(cfg.max_commands, cfg.max_propagation_segments)  # all within one horizon
    assert h.predictor.command_count <= cap
    assert torque.count + torque.lost == BURST  # each one arrived, or is counted lost
    if qos_depth == BURST:
        assert torque.count == BURST and torque.lost == 0
        assert torque.accepted == cap and torque.rejected == {pr.QUEUE_FULL: BURST - cap}
        assert h.predictor.command_count == cap
    else:
        assert torque.count >= 10 and torque.lost_sequence == torque.lost > 0
    h.set_clock(T0 + 0.2)
    h.send(imu_msg(T0 + 0.2, orientation=Q0))
    assert h.predictor.counters().inputs[pr.IMU].accepted == 2
    h.spin_until(lambda: any(abs(stamp_to_seconds(m.header.stamp) - (T0 + 0.2)) < 1e-9
                             for m in h.forecasts), "the forecast through the burst")
    v = values(h.next_diagnostics()[PREDICTION_STATUS])
    assert v["rejected.queue_full"] == str(torque.rejected.get(pr.QUEUE_FULL, 0))
    assert v["lost.sequence"] == str(torque.lost_sequence)
    numbers = published_numbers(h.forecasts, h.spins, h.attitudes, h.odometry)
    assert np.all(np.isfinite(numbers))


# --- losses ----------------------------------------------------------------------------------


def _message_lost_handler(node: PredictorNode, topic: str) -> Any:
    [sub] = [s for s in node.subscriptions if s.topic_name.endswith(topic)]
    handlers = [e for e in sub.event_handlers
                if e.event_type == QoSSubscriptionEventType.RCL_SUBSCRIPTION_MESSAGE_LOST]
    return handlers[0] if handlers else None


def test_losses_from_stamp_gaps_and_middleware_events_reach_the_diagnostics(
        make: Callable[..., InProcess]) -> None:
    h = make(stale_warn_after=5.0, stale_error_after=10.0)
    # rmw_fastrtps_cpp (this build) gives message-lost events: the handler is in place
    assert h.predictor_node.message_lost_events
    handler = _message_lost_handler(h.predictor_node, "imu")
    assert handler is not None
    h.set_clock(T0 + 0.3)
    missing = {10, 11, 17}
    for k in range(30):  # 100 Hz, three never sent
        if k not in missing:
            h.send(imu_msg(T0 + 0.01 * k))
    v = values(h.next_diagnostics()[PREDICTION_STATUS])
    assert (v["lost"], v["lost.gaps"], v["lost.qos"], v["dropouts"]) == ("3", "3", "0", "0")
    assert float(v["imu_period_s"]) == pytest.approx(0.01, rel=1e-6)
    # what the middleware reports (rmw_message_lost_status_t) is added as lost.qos
    handler.callback(SimpleNamespace(total_count=5, total_count_change=5))
    v = values(h.next_diagnostics()[PREDICTION_STATUS])
    assert (v["lost"], v["lost.gaps"], v["lost.qos"]) == ("5", "3", "5")  # the larger


def test_a_middleware_without_message_lost_events_leaves_the_stamp_gaps(
        make: Callable[..., InProcess], monkeypatch: pytest.MonkeyPatch) -> None:
    real = Node.create_subscription

    def without_events(self: Node, *args: Any, **kwargs: Any) -> Any:
        events = kwargs.get("event_callbacks")
        if events is not None and events.message_lost is not None:
            raise UnsupportedEventTypeError("message lost event not supported")
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Node, "create_subscription", without_events)
    h = make()
    assert not h.predictor_node.message_lost_events
    assert _message_lost_handler(h.predictor_node, "imu") is None
    h.set_clock(T0 + 0.2)
    for k in range(20):
        if k != 12:
            h.send(imu_msg(T0 + 0.01 * k))
    h.send(torque_msg(T0 + 0.2))
    c = h.predictor.counters()
    assert c.inputs[pr.IMU].accepted == 19 and c.inputs[pr.TORQUE].accepted == 1
    assert c.lost_gaps == 1


def test_messages_the_queue_overwrote_are_counted_by_sequence_number(
        make: Callable[..., InProcess]) -> None:
    # The node is behind (it does not spin while 50 messages come in): its imu queue
    # (qos_depth 10) keeps the last 10, silently. The publication sequence numbers show
    # the other 40; the stamps cannot yet (no spacing learnt before the gap).
    h = make(qos_depth=10)
    h.set_clock(T0 + 1.0)
    h.send(imu_msg(T0))
    for k in range(1, 51):
        h.imu_pub.publish(imu_msg(T0 + 0.01 * k))
    h.spin_until(lambda: h.predictor.epoch == pytest.approx(T0 + 0.5), "the last message")
    c = h.predictor.counters().inputs[pr.IMU]
    assert c.count == 11 and c.lost_sequence == 40 and c.lost == 40
    assert c.lost_gaps == 0 and c.lost_qos == 0


def test_two_publishers_interleaving_are_not_taken_for_losses(
        make: Callable[..., InProcess]) -> None:
    h = make()
    h.set_clock(T0 + 1.0)
    for k in range(30):  # the first publisher's sequence runs ahead of the second's
        h.send(imu_msg(T0 + 0.001 * k))
    other = h.node.create_publisher(Imu, "imu", QoSProfile(
        depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
    # matched from both ends (a graph count would also see endpoints of other processes)
    [imu_sub] = [s for s in h.predictor_node.subscriptions if s.topic_name.endswith("/imu")]
    h.spin_until(lambda: other.get_subscription_count() >= 1
                 and imu_sub.get_publisher_count() >= 2, "a second publisher")
    for k in range(30, 60):
        before = h.arrived()
        (other if k % 2 else h.imu_pub).publish(imu_msg(T0 + 0.001 * k))
        h.spin_until(lambda before=before: h.arrived() > before,
                     "the node to take the message")
    c = h.predictor.counters().inputs[pr.IMU]
    assert c.accepted == 60 and c.lost == 0
