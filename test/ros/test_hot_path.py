"""The predictor node's hot path: raw (CDR) inputs, the public latency probe, forecasts
published as bytes that subscribers read as ordinary messages, a backlog taken in one
callback without losing order or counts."""

from __future__ import annotations

import time

import pytest
from rclpy.context import Context
from rclpy.node import Node
from rosutil import parameters, spin_until
from sensor_msgs.msg import Imu
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from attitude_predictor.ros.conversions import ns_to_stamp
from attitude_predictor.ros.predictor_node import PredictorNode, make_executor


def _imu(stamp_ns: int) -> Imu:
    msg = Imu()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = "base_link"
    msg.angular_velocity.x, msg.angular_velocity.z = 0.01, 1.15
    msg.orientation_covariance[0] = -1.0
    return msg


@pytest.mark.parametrize("thread", [False, True], ids=["inline", "forecast_thread"])
def test_probe_sees_every_rectification_and_the_forecasts(context: Context,
                                                          thread: bool) -> None:
    # forecast_rate 0: a forecast for every accepted measurement, each the forecast of
    # its measurement, in order, computed on the executor thread or the node's own
    executor = make_executor(context)
    node = PredictorNode(context=context, parameter_overrides=parameters(
        {"forecast_rate": 0.0, "forecast_thread": thread}))
    events: list[tuple[str, int | None]] = []
    node.latency_probe = lambda event, stamp: events.append((event, stamp))
    tester = Node("hot_path_probe", context=context)
    forecasts: list[MultiDOFJointTrajectory] = []
    spins: list[JointTrajectory] = []
    tester.create_subscription(MultiDOFJointTrajectory, "attitude_predictor/forecast",
                               forecasts.append, 10)
    tester.create_subscription(JointTrajectory, "attitude_predictor/spin_rate_forecast",
                               spins.append, 10)
    imu = tester.create_publisher(Imu, "imu", 10)
    for x in (node, tester):
        executor.add_node(x)
    try:
        spin_until(executor, lambda: imu.get_subscription_count() >= 1
                   and tester.count_subscribers("imu") >= 1
                   and node.count_subscribers("attitude_predictor/forecast") >= 1,
                   "discovery")
        start = time.time_ns() - 1_000_000_000
        stamps = [start + k * 10_000_000 for k in range(3)]
        for stamp in stamps:
            imu.publish(_imu(stamp))
        spin_until(executor, lambda: len(forecasts) >= 3 and len(spins) >= 3
                   and node.publications_pending == 0, "three forecasts")
    finally:
        executor.shutdown()
        tester.destroy_node()
        node.destroy_node()
    assert [s for e, s in events if e == "rectified"] == stamps  # in order, none twice
    assert [s for e, s in events if e == "forecast"] == stamps
    last = forecasts[-1]
    assert (last.header.stamp.sec, last.header.stamp.nanosec) == divmod(stamps[-1], 10**9)
    assert list(last.joint_names) == ["base_link"] and last.header.frame_id == "inertial"
    assert len(last.points) == 101  # 10 s at 0.1 s
    assert last.points[0].velocities[0].angular.z == pytest.approx(1.15, abs=1e-12)
    assert list(spins[-1].joint_names) == ["spin"]
    assert node.predictor.counters().inputs["imu"].accepted == 3
    assert node.callback_errors == 0


def test_a_backlog_is_taken_in_order_with_its_counts(context: Context) -> None:
    executor = make_executor(context)
    node = PredictorNode(context=context)
    rectified: list[int | None] = []
    node.latency_probe = lambda event, stamp: rectified.append(stamp) if (
        event == "rectified") else None
    tester = Node("hot_path_backlog", context=context)
    imu = tester.create_publisher(Imu, "imu", 10)
    executor.add_node(node)  # the publisher's node spins nowhere: nothing else runs
    try:
        spin_until(executor, lambda: imu.get_subscription_count() >= 1
                   and tester.count_subscribers("imu") >= 1, "discovery")
        start = time.time_ns() - 1_000_000_000
        stamps = [start + k * 1_000_000 for k in range(8)]  # within qos_depth
        for stamp in stamps:
            imu.publish(_imu(stamp))
        spin_until(executor, lambda: len(rectified) >= len(stamps), "the backlog")
    finally:
        executor.shutdown()
        tester.destroy_node()
        node.destroy_node()
    assert rectified == stamps
    counters = node.predictor.counters()
    assert counters.inputs["imu"].accepted == len(stamps)
    assert counters.lost_sequence == 0 and node.callback_errors == 0


def test_the_nodes_own_executor_gives_the_message_info(context: Context) -> None:
    # main's executor (this rclpy's EventsExecutor) hands a callback with message info
    # one (msg, info) tuple; the node takes it either way. Its measure: the queue
    # overwrote 40 of 50 messages published while the node did not spin (qos_depth 10),
    # and the publication sequence numbers count exactly those.
    executor = make_executor(context)
    assert type(executor).__name__ == "EventsExecutor"
    node = PredictorNode(context=context, parameter_overrides=parameters({"qos_depth": 10}))
    rectified: list[int | None] = []
    node.latency_probe = lambda event, stamp: rectified.append(stamp) if (
        event == "rectified") else None
    tester = Node("hot_path_info", context=context)
    imu = tester.create_publisher(Imu, "imu", 10)
    executor.add_node(node)
    try:
        spin_until(executor, lambda: imu.get_subscription_count() >= 1
                   and tester.count_subscribers("imu") >= 1, "discovery")
        start = time.time_ns() - 1_000_000_000
        imu.publish(_imu(start))
        spin_until(executor, lambda: len(rectified) == 1, "the first message")
        stamps = [start + k * 1_000_000 for k in range(1, 51)]
        for stamp in stamps:
            imu.publish(_imu(stamp))
        spin_until(executor, lambda: rectified[-1] == stamps[-1], "the last message")
    finally:
        executor.shutdown()
        tester.destroy_node()
        node.destroy_node()
    assert rectified[1:] == stamps[-10:]  # the queue kept the last ten, in order
    counters = node.predictor.counters()
    assert counters.lost_sequence == 40 and counters.inputs["imu"].accepted == 11
    assert node.callback_errors == 0


def test_a_callback_with_message_info_is_called_either_way() -> None:
    from attitude_predictor.ros.predictor_node import WithMessageInfo

    calls: list[tuple[object, object]] = []
    callback = WithMessageInfo(lambda msg, info: calls.append((msg, info)))
    callback(b"m", {"publication_sequence_number": 3})  # SingleThreadedExecutor
    callback((b"n", {"publication_sequence_number": 4}))  # this rclpy's EventsExecutor
    assert calls == [(b"m", {"publication_sequence_number": 3}),
                     (b"n", {"publication_sequence_number": 4})]
    # rclpy passes the info to a callback that binds two arguments, not one
    import inspect

    inspect.signature(callback).bind(object(), object())
    with pytest.raises(TypeError):
        inspect.signature(callback).bind(object())


def test_main_settles_the_start_up_heap_once_the_node_is_built() -> None:
    """``run`` calls ``before_spin`` after the node is built and before it spins (the
    predictor's ``main`` passes ``settle_start_up_heap``), and that freezes what the
    start-up made: the collector's permanent generation holds it. A ``before_spin``
    that stops the program (KeyboardInterrupt) ends it cleanly, the node destroyed."""
    import gc

    from attitude_predictor.ros import runner
    from attitude_predictor.ros.executor import settle_start_up_heap

    order: list[str] = []

    class Probe(Node):
        def destroy_node(self) -> None:
            order.append("destroyed")
            super().destroy_node()

    def factory() -> Node:
        order.append("built")
        return Probe("before_spin_probe")

    def before_spin() -> None:
        order.append("before_spin")
        settle_start_up_heap()
        assert gc.get_freeze_count() > 0
        raise KeyboardInterrupt

    try:
        assert runner.run(factory, "probe", [], before_spin=before_spin) == 0
    finally:
        gc.unfreeze()
    assert order == ["built", "before_spin", "destroyed"]
