# rclpy and the message packages are untyped:
# mypy: disable-error-code="no-untyped-call, import-untyped"
"""PeriodicTimer: one job per period of the node's clock when the executor calls a
timer again before its time (as rclpy's EventsExecutor does on sim time under load).

The executor's part is played here the way rclpy's executors play it: ``call_timer``
(rcl moves the next call on by a period) and then the callback. The clock is the
node's ROS clock on sim time, set directly, so every step is exact.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from rclpy.clock import ROSClock
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time

from attitude_predictor.ros.timers import PeriodicTimer

PERIOD_S = 1.0
NS = 1_000_000_000


@pytest.fixture
def node(context: Context) -> Iterator[Node]:
    n = Node("periodic_timer_test", context=context, parameter_overrides=[
        Parameter("use_sim_time", Parameter.Type.BOOL, True)])
    _set_clock(n, 100.0)
    yield n
    n.destroy_node()


def _set_clock(node: Node, seconds: float) -> None:
    clock = node.get_clock()
    assert isinstance(clock, ROSClock)
    clock.set_ros_time_override(Time(nanoseconds=round(seconds * NS)))


def _dispatch(timer: Any) -> None:
    """What an executor does when it takes a timer: rcl's call, then the callback."""
    with timer.handle:
        timer.handle.call_timer()
    timer.callback()


def test_a_repeated_call_is_skipped_and_the_next_call_kept(node: Node) -> None:
    ran: list[int] = []
    periodic = PeriodicTimer(node, PERIOD_S, lambda: ran.append(_now(node)))
    timer = periodic.timer
    _set_clock(node, 101.0)
    assert timer.is_ready()
    _dispatch(timer)  # due: runs
    assert ran == [101 * NS]
    for t in (101.0, 101.25, 101.5):  # called again before its time: skipped
        _set_clock(node, t)
        _dispatch(timer)
        assert ran == [101 * NS]
        # the next call is where the due call left it (102 s), not a period later
        assert timer.time_until_next_call() == round((102.0 - t) * NS)
    assert periodic.repeats_skipped == 3
    _set_clock(node, 102.0)
    assert timer.is_ready()
    _dispatch(timer)
    assert ran == [101 * NS, 102 * NS]
    # a late call (clock past two periods) runs once; rcl catches up to the next period
    _set_clock(node, 104.5)
    _dispatch(timer)
    assert ran[-1] == round(104.5 * NS) and len(ran) == 3
    assert timer.time_until_next_call() == round(0.5 * NS)
    assert periodic.repeats_skipped == 3


def test_a_plain_timer_called_again_goes_silent(node: Node) -> None:
    """Why the wrapper: a plain rclpy timer called three times more before its time
    moves its next call three periods on and misses the next three."""
    ran: list[int] = []
    timer = node.create_timer(PERIOD_S, lambda: ran.append(_now(node)))
    _set_clock(node, 101.0)
    _dispatch(timer)
    for t in (101.0, 101.25, 101.5):
        _set_clock(node, t)
        _dispatch(timer)
    assert len(ran) == 4  # the repeats ran
    _set_clock(node, 102.0)
    assert not timer.is_ready()
    assert timer.time_until_next_call() == 3 * NS  # next call at 105 s


def test_destroy_removes_the_timer(node: Node) -> None:
    periodic = PeriodicTimer(node, PERIOD_S, lambda: None)
    assert periodic.timer in list(node.timers)
    periodic.destroy()
    assert periodic.timer not in list(node.timers)


def _now(node: Node) -> int:
    return int(node.get_clock().now().nanoseconds)
