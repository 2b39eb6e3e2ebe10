"""Shared rclpy scaffolding for the ROS tests: contexts, bounded spin loops, processes.

Waits are bounded by a wall-clock deadline: running out is a failure to arrive, never
a timing assertion.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from typing import Any, Protocol, TypeVar

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.parameter import Parameter
from rclpy.utilities import try_shutdown

__all__ = [
    "WAIT",
    "closing_factory",
    "parameters",
    "process_env",
    "ros_context",
    "spin_for",
    "spin_until",
    "stop",
]

WAIT = 20.0  # s of wall time before a wait gives up (a failure, not a timing assertion)
# what a ROS child process must inherit to stay on this host and this test's domain
_PROCESS_VARIABLES = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "AMENT_PREFIX_PATH",
                      "ROS_LOG_DIR", "RMW_IMPLEMENTATION")


class _Closable(Protocol):
    def close(self) -> None: ...


H = TypeVar("H", bound=_Closable)


@contextmanager
def ros_context() -> Iterator[Context]:
    """A fresh rclpy Context, initialised, on LOCALHOST discovery and a set domain."""
    assert os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST"
    assert os.environ.get("ROS_DOMAIN_ID")
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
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
        executor.spin_once(timeout_sec=0.01)


def spin_for(executor: Executor, seconds: float, *, step: float = 0.01) -> None:
    """Spin ``executor`` for ``seconds`` of wall time, ``step`` s per spin at most."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=step)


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
