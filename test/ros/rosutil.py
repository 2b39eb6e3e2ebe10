"""Shared rclpy scaffolding for the ROS tests: contexts, bounded spin loops, processes.

Waits are bounded by a wall-clock deadline: running out is a failure to arrive, never
a timing assertion.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
import weakref
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager, suppress
from typing import Any, Protocol, TypeVar

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.utilities import try_shutdown

__all__ = [
    "WAIT",
    "closing_factory",
    "parameters",
    "process_env",
    "ros_context",
    "spin_for",
    "spin_once",
    "spin_until",
    "stop",
]

WAIT = 20.0  # s of wall time before a wait gives up (a failure, not a timing assertion)
# Every spin of a test uses this one timeout. rclpy's executor keeps the ready entities of
# its last wait and hands them out one per spin_once, but starts a new wait whenever
# spin_once is called with other arguments than the last time: alternating two timeouts,
# every spin serves only the first ready entity in node order, and the later ones (a test
# node's subscriptions after the node under test's timers) are never served.
SPIN_STEP = 0.01
# what a ROS child process must inherit to stay on this host and this test's domain
_PROCESS_VARIABLES = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "AMENT_PREFIX_PATH",
                      "ROS_LOG_DIR", "RMW_IMPLEMENTATION")


class _Closable(Protocol):
    def close(self) -> None: ...


H = TypeVar("H", bound=_Closable)


# Every node made in this process, so that a context's teardown can destroy the nodes a
# failed test left: a node left alive keeps its context's DDS participant and its
# endpoints in the graph, where the next tests' graph queries and matching waits see them.
_nodes: weakref.WeakSet[Node] = weakref.WeakSet()
_node_init = Node.__init__


def _tracked_init(self: Node, *args: Any, **kwargs: Any) -> None:
    _node_init(self, *args, **kwargs)
    _nodes.add(self)


Node.__init__ = _tracked_init  # type: ignore[method-assign]


@contextmanager
def ros_context() -> Iterator[Context]:
    """A fresh rclpy Context, initialised, on LOCALHOST discovery and a set domain.

    On exit every node still alive in it is destroyed, then the context is shut down."""
    assert os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST"
    assert os.environ.get("ROS_DOMAIN_ID")
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        for node in list(_nodes):
            if node.context is ctx:
                _nodes.discard(node)
                with suppress(Exception):  # already destroyed by the test
                    node.destroy_node()
        try_shutdown(context=ctx)


@contextmanager
def closing_factory(build: Callable[..., H]) -> Iterator[Callable[..., H]]:
    """A factory calling ``build``; everything it made is closed on exit."""
    made: list[H] = []

    def factory(**kwargs: Any) -> H:
        h = build(**kwargs)
        made.append(h)
        return h

    try:
        yield factory
    finally:
        for h in made:
            h.close()


def parameters(values: Mapping[str, Any]) -> list[Parameter]:
    """``parameter_overrides`` for a node from a name -> value mapping."""
    return [Parameter(k, value=v) for k, v in values.items()]


def spin_until(executor: Executor, done: Callable[[], bool], what: str, *,
               timeout: float = WAIT) -> None:
    """Spin ``executor`` until ``done()``; fail naming ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not done():
        assert time.monotonic() < deadline, f"gave up waiting for {what}"
        spin_once(executor)


def spin_once(executor: Executor) -> None:
    """One spin of ``executor``, waiting :data:`SPIN_STEP` s at most (one timeout always)."""
    executor.spin_once(timeout_sec=SPIN_STEP)


def spin_for(executor: Executor, seconds: float) -> None:
    """Spin ``executor`` for ``seconds`` of wall time."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        spin_once(executor)


def process_env(**extra: str) -> dict[str, str]:
    """This process's environment for a ROS child (checked: localhost, a domain), unbuffered."""
    env = dict(os.environ)
    for name in _PROCESS_VARIABLES:
        assert env.get(name), name
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    env.update(extra)
    return env


def stop(proc: subprocess.Popen[str], *, timeout: float) -> str:
    """SIGINT ``proc`` if it still runs (kill it after ``timeout`` s); return its stderr."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    return err
