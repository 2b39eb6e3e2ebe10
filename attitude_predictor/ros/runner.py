# rclpy is partly annotated:
# mypy: disable-error-code="no-untyped-call,unused-ignore"
"""``main`` of every node: start, spin without dying, stop cleanly; bad start-up: one line, exit 2.

A callback that raises (ours, or rclpy's own, e.g. its time source given a ``/clock``
with a negative time) is logged, counted and survived: the node keeps running.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from typing import Any

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.utilities import try_shutdown

__all__ = ["CallbackFailures", "log_line", "run", "spin_surviving"]

_LOG_EVERY_S = 10.0


def log_line(logger: Any, text: str, *, warn: bool = True) -> None:
    """``text`` through ``logger`` (an rclpy logger) at WARN or INFO, to the console and
    ``/rosout`` as ``logger.warning``/``info`` would send it, without rclpy's caller
    lookup: that lookup (``inspect.getframeinfo``, which may scan ``sys.modules``) took
    1 to 160 ms a line on the executor thread, measured, while the line itself takes
    ~15 us. It calls rclpy's C logging function, rclpy's only way in without the lookup
    (no public API; the caller named is this function); if that is not there, the
    public call."""
    from rclpy.impl.logging_severity import LoggingSeverity

    severity = LoggingSeverity.WARN if warn else LoggingSeverity.INFO
    try:
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        emit = _rclpy.rclpy_logging_rcutils_log
    except (ImportError, AttributeError):  # another rclpy: the public call
        (logger.warning if warn else logger.info)(text)
        return
    if logger.is_enabled_for(severity):
        emit(severity, logger.name, text, "log_line", __file__, 0)


class CallbackFailures:
    """Exceptions that left a callback: counted by type, logged once per type per 10 s."""

    def __init__(self) -> None:
        self.count = 0
        self._last: dict[str, float] = {}

    def note(self, node: Node, exc: BaseException) -> None:
        self.count += 1
        key = type(exc).__name__
        now = time.monotonic()
        if now - self._last.get(key, -_LOG_EVERY_S) >= _LOG_EVERY_S:
            self._last[key] = now
            node.get_logger().error(
                f"a callback failed and was skipped ({key}: {_one_line(str(exc))}); "
                f"{self.count} so far")


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def spin_surviving(node: Node, *, failures: CallbackFailures | None = None,
                   executor: Callable[[Any], Any] | None = None) -> None:
    """Spin ``node`` until shutdown in ``executor(context)`` (default
    ``SingleThreadedExecutor``); an exception from a callback is logged and counted."""
    failures = failures if failures is not None else CallbackFailures()
    spinner = (executor or _single_threaded)(node.context)
    spinner.add_node(node)
    try:
        while node.context.ok():
            try:
                spinner.spin_once(timeout_sec=0.5)
            except (KeyboardInterrupt, ExternalShutdownException):
                raise
            except Exception as exc:  # survive it: no exception may stop the node
                failures.note(node, exc)
    finally:
        spinner.remove_node(node)
        spinner.shutdown()


def _single_threaded(context: Any) -> SingleThreadedExecutor:
    return SingleThreadedExecutor(context=context)


@contextlib.contextmanager
def _held_stderr() -> Iterator[list[bool]]:
    """Hold what C code writes to fd 2; replay it unless the caller sets ``drop[0]``.

    rcl logs its own line when it cannot parse the arguments; the node reports the
    failure in one line of its own instead.
    """
    drop = [False]
    try:
        saved = os.dup(2)
    except OSError:  # no usable fd 2: nothing to hold
        yield drop
        return
    with tempfile.TemporaryFile() as held:
        sys.stderr.flush()
        os.dup2(held.fileno(), 2)
        try:
            yield drop
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            held.seek(0)
            text = held.read()
            if text and not drop[0]:
                sys.stderr.write(text.decode(errors="replace"))
                sys.stderr.flush()


def run(factory: Callable[[], Node], program: str, args: list[str] | None = None, *,
        executor: Callable[[Any], Any] | None = None,
        before_spin: Callable[[], None] | None = None) -> int:
    """rclpy.init, build the node, ``before_spin()`` (if given), spin (surviving callback
    failures) in ``executor`` (see :func:`spin_surviving`), shut down cleanly.

    Bad start-up input (arguments rcl cannot parse, an invalid parameter): one line on
    stderr, ``"<program>: ..."``, and exit code 2.
    """
    with _held_stderr() as drop:
        try:
            rclpy.init(args=args)
        except Exception as exc:  # rcl's own errors (bad --ros-args) have no Python type
            drop[0] = True
            failure = _one_line(str(exc))
        else:
            failure = ""
    if failure:
        print(f"{program}: cannot start: {failure}", file=sys.stderr)
        return 2
    node: Node | None = None
    try:
        try:
            node = factory()
        except (ParameterException, ValueError, TypeError) as exc:
            text: Any = exc.args[0] if isinstance(exc, ParameterException) and exc.args else exc
            print(f"{program}: invalid parameter: {_one_line(str(text))}", file=sys.stderr)
            return 2
        if before_spin is not None:
            before_spin()
        spin_surviving(node, executor=executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        try_shutdown()
    return 0
