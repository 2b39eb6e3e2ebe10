# rclpy is partly annotated and the message packages not at all:
# mypy: disable-error-code="import-untyped,no-untyped-call,unused-ignore"
"""``replay --through-node``: the bag published into a real ``predictor_node``.

One process, one rclpy ``Context``, a ``SingleThreadedExecutor`` holding a
:class:`~attitude_predictor.ros.predictor_node.PredictorNode` (``use_sim_time``, the
replay's parameters) and a feeder node. For each bag message in record order the
feeder publishes ``/clock`` = the record time (when it changes) and waits until the
node's clock reads it, then publishes the message's own CDR bytes on the node's input
and waits until the node has taken it (its predictor's counters move) and has published
the forecast it made. What is scored is what the node published on ``~/forecast`` and
``~/spin_rate_forecast``, decoded from the bytes received.

Isolation: both nodes live in a private namespace (``/attitude_predictor_replay_<pid>_
<n>``) and the node's ``/clock`` and ``/diagnostics`` are remapped into it, so other
processes on the ROS domain neither disturb nor see the replay (DDS discovery still
follows ``ROS_DOMAIN_ID`` / ``ROS_AUTOMATIC_DISCOVERY_RANGE`` of the environment).
"""

from __future__ import annotations

import itertools
import os
import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import numpy as np

from attitude_predictor.bag import messages as m
from attitude_predictor.bag.output import FORECAST_TOPIC, SPIN_RATE_FORECAST_TOPIC
from attitude_predictor.bag.replay import (
    DIAGNOSTICS_TOPIC,
    NODE_NAME,
    OUTPUT_TOPICS,
    BagSource,
    OutputBag,
    Progress,
    ReplayError,
    ReplayResult,
    TopicChoice,
    TruthCollector,
    decode_message,
    imu_body_rates,
    replay_result,
)
from attitude_predictor.core.online import IMU, TORQUE, PredictorConfig
from attitude_predictor.core.rigid_body import RigidBody
from attitude_predictor.evaluation.scoring import (
    ForecastRecord,
    Scorer,
    spin_axis_from_forecast,
)

__all__ = ["forecast_from_messages", "replay_through_node"]

_ids = itertools.count()
_DEPTH = 1000  # subscriber depth for the node's outputs (nothing is dropped while waiting)


def _seconds(t: Any) -> float:
    return float(t.sec) + float(t.nanosec) * 1e-9


def forecast_from_messages(multi: Any, spin: Any, principal_axes: Any) -> ForecastRecord:
    """A :class:`ForecastRecord` from a decoded ``~/forecast`` and ``~/spin_rate_forecast``.

    The spin axis is not published; it is the principal axis whose rate component is
    the published spin rate
    (:func:`~attitude_predictor.evaluation.scoring.spin_axis_from_forecast`).
    """
    points = multi.points
    times = np.array([_seconds(p.time_from_start) for p in points], dtype=np.float64)
    q = np.array([[p.transforms[0].rotation.x, p.transforms[0].rotation.y,
                   p.transforms[0].rotation.z, p.transforms[0].rotation.w] for p in points],
                 dtype=np.float64).reshape(-1, 4)
    w = np.array([[p.velocities[0].angular.x, p.velocities[0].angular.y,
                   p.velocities[0].angular.z] for p in points], dtype=np.float64).reshape(-1, 3)
    s = np.array([float(p.velocities[0]) for p in spin.points], dtype=np.float64)
    if s.shape != times.shape:
        raise ReplayError(f"the node published a forecast with {times.size} points and a spin "
                          f"rate forecast with {s.size}")
    axis = spin_axis_from_forecast(principal_axes, w, s)
    return ForecastRecord(epoch=_seconds(multi.header.stamp), times=times, quaternion=q,
                          omega=w, spin_rate=s, spin_axis=axis)


def _parameter_overrides(config: PredictorConfig) -> list[Any]:
    from rclpy.parameter import Parameter

    values = config.as_parameters()
    overrides = [Parameter("use_sim_time", value=True)]
    overrides.extend(Parameter(name, value=value) for name, value in values.items())
    return overrides


def replay_through_node(
    source: BagSource,
    topics: TopicChoice,
    config: PredictorConfig,
    *,
    horizons: Sequence[float],
    output: OutputBag | None = None,
    progress: Progress | None = None,
    timeout: float = 10.0,
    keep_records: bool = False,
    on_forecast: Callable[[ForecastRecord], None] | None = None,
) -> ReplayResult:
    """Publish the bag into a ``predictor_node`` and collect what it publishes."""
    import rclpy
    from builtin_interfaces.msg import Time
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from rclpy.utilities import try_shutdown
    from rosgraph_msgs.msg import Clock
    from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

    from attitude_predictor.ros import predictor_node as pn

    from geometry_msgs.msg import QuaternionStamped, WrenchStamped  # isort: skip
    from nav_msgs.msg import Odometry  # isort: skip
    from sensor_msgs.msg import Imu  # isort: skip

    namespace = f"/attitude_predictor_replay_{os.getpid()}_{next(_ids)}"
    body = RigidBody.from_inertia(config.inertia)
    context = Context()
    rclpy.init(args=[], context=context)
    executor = None
    nodes: list[Any] = []
    try:
        try:
            node = pn.PredictorNode(
                context=context, namespace=namespace,
                parameter_overrides=_parameter_overrides(config),
                cli_args=["--ros-args", "-r", f"/clock:={namespace}/clock",
                          "-r", f"/diagnostics:={namespace}/diagnostics"])
        except ValueError as exc:
            raise ReplayError(f"predictor_node refused the parameters: {exc}") from None
        nodes.append(node)
        feeder = Node(f"{NODE_NAME}_replay_feeder", namespace=namespace, context=context)
        nodes.append(feeder)
        reliable = QoSProfile(depth=_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
        clock_pub = feeder.create_publisher(Clock, f"{namespace}/clock", 10)
        imu_pub = feeder.create_publisher(Imu, f"{namespace}/imu", reliable)
        torque_pub = feeder.create_publisher(WrenchStamped, f"{namespace}/torque_cmd", reliable)
        received: dict[str, list[tuple[int, bytes]]] = {topic: [] for topic in OUTPUT_TOPICS}
        clock_ns = [0]
        types = {m.MULTI_DOF_JOINT_TRAJECTORY: MultiDOFJointTrajectory,
                 m.JOINT_TRAJECTORY: JointTrajectory, m.QUATERNION_STAMPED: QuaternionStamped,
                 m.ODOMETRY: Odometry}
        subscriptions = []
        for topic, msgtype in OUTPUT_TOPICS.items():
            def keep(data: bytes, topic: str = topic) -> None:
                received[topic].append((clock_ns[0], bytes(data)))
            subscriptions.append(feeder.create_subscription(
                types[msgtype], f"{namespace}{topic}", keep, reliable, raw=True))
        if output is not None:  # the node's /diagnostics, for --write-bag only
            from diagnostic_msgs.msg import DiagnosticArray

            received[DIAGNOSTICS_TOPIC] = []

            def keep_diagnostics(data: bytes) -> None:
                received[DIAGNOSTICS_TOPIC].append((clock_ns[0], bytes(data)))
            feeder.create_subscription(DiagnosticArray, f"{namespace}/diagnostics",
                                       keep_diagnostics, reliable, raw=True)
        written_topics = list(received)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(feeder)

        def spin_until(done: Callable[[], bool], what: str) -> None:
            deadline = time.monotonic() + timeout
            while not done():
                if time.monotonic() > deadline:
                    raise ReplayError(f"predictor_node did not {what} within {timeout:g} s")
                executor.spin_once(timeout_sec=0.01)

        spin_until(lambda: all(p.get_subscription_count() > 0
                               for p in (clock_pub, imu_pub, torque_pub))
                   and all(s.get_publisher_count() > 0 for s in subscriptions),
                   "connect to the replay")
        forecast_topic, spin_topic = FORECAST_TOPIC, SPIN_RATE_FORECAST_TOPIC

        def counts() -> tuple[int, int]:
            c = node.predictor.counters()
            return c.inputs[IMU].count, c.inputs[TORQUE].count

        def forecasts_in() -> bool:  # (the node's forecast thread has nothing left)
            made = node.predictor.counters().forecasts
            return (node.publications_pending == 0 and len(received[forecast_topic]) >= made
                    and len(received[spin_topic]) >= made)

        truth = TruthCollector()
        imu_times: list[float] = []
        imu_rates: list[list[float]] = []
        origin: float | None = None
        wanted = None if output is not None else [t for t in topics.as_dict().values() if t]
        done = 0
        written = {topic: 0 for topic in written_topics}
        for connection, timestamp, data in source.messages(wanted):
            done += 1
            if progress is not None and done % 200 == 0:
                progress.update(done)
            if origin is None:
                origin = timestamp * 1e-9
            if output is not None:
                output.copy(connection, timestamp, data)
            topic = connection.topic
            if topic not in (topics.imu, topics.torque, topics.truth):
                continue
            if timestamp != clock_ns[0]:
                clock_ns[0] = timestamp
                sec, nanosec = divmod(timestamp, 1_000_000_000)
                clock_pub.publish(Clock(clock=Time(sec=sec, nanosec=nanosec)))
                spin_until(partial(_clock_reads, node, timestamp),
                           f"follow /clock to {timestamp * 1e-9:.9f} s")
            if topic == topics.truth:
                truth.add(decode_message(data, m.ODOMETRY, topic, timestamp))
                continue
            msgtype = m.IMU if topic == topics.imu else m.WRENCH_STAMPED
            decoded = decode_message(data, msgtype, topic, timestamp)  # never publish garbage
            before = counts()
            (imu_pub if topic == topics.imu else torque_pub).publish(data)
            spin_until(partial(_changed, counts, before),
                       f"take the {topic} message at {timestamp * 1e-9:.9f} s")
            spin_until(forecasts_in, "publish its forecast")
            if topic == topics.imu and node.predictor.counters().inputs[IMU].accepted > len(
                    imu_times):
                stamp, rates = imu_body_rates(decoded, config)
                imu_times.append(stamp)
                imu_rates.append(rates)
            if output is not None:
                for out_topic in written_topics:
                    for t_ns, raw in received[out_topic][written[out_topic]:]:
                        output.write_output(out_topic, t_ns, raw)
                    written[out_topic] = len(received[out_topic])
        for _ in range(5):  # late attitude / odometry from the last clock step
            executor.spin_once(timeout_sec=0.01)
        if output is not None:
            for out_topic in written_topics:
                for t_ns, raw in received[out_topic][written[out_topic]:]:
                    output.write_output(out_topic, t_ns, raw)
        if progress is not None:
            progress.update(done)
        counters = node.predictor.counters()
        scorer = Scorer(horizons)
        records: list[ForecastRecord] = []
        first_axis = None
        multis = [deserialize_message(raw, MultiDOFJointTrajectory)
                  for _, raw in received[forecast_topic]]
        spins = [deserialize_message(raw, JointTrajectory) for _, raw in received[spin_topic]]
        if len(multis) != len(spins):
            raise ReplayError(f"the node published {len(multis)} forecasts but {len(spins)} "
                              "spin-rate forecasts")
        for multi, spin in zip(multis, spins, strict=True):
            record = forecast_from_messages(multi, spin, body.axes)
            if first_axis is None:
                first_axis = record.spin_axis
            scorer.add(record)
            if keep_records:
                records.append(record)
            if on_forecast is not None:
                on_forecast(record)
    finally:
        if executor is not None:
            executor.shutdown()
        for n in nodes:
            n.destroy_node()
        try_shutdown(context=context)
    return replay_result(config, topics, counters=counters, truth=truth,
                         imu_times=imu_times, imu_rates=imu_rates, scorer=scorer,
                         first_axis=first_axis, origin=origin, mode="through_node",
                         records=records)



def _clock_reads(node: Any, t_ns: int) -> bool:
    return int(node.get_clock().now().nanoseconds) == t_ns


def _changed(counts: Callable[[], tuple[int, int]], before: tuple[int, int]) -> bool:
    return counts() != before
