# rclpy is partly annotated:
# mypy: disable-error-code="no-untyped-call,unused-ignore"
"""A node's periodic job that runs once per period of the node's clock, in any executor.

rclpy's ``EventsExecutor`` (``rclpy.experimental``, the predictor node's own executor)
re-checks the timers of a node on ROS time at each step of that clock (each ``/clock``
message under ``use_sim_time``). When its queue holds several such steps before the
timer's turn comes (a busy node), each step finds the timer due and queues it again:
the callback then runs once per queued step, the first at its time and the others
before theirs, and rcl moves the timer's next call on by one period at each of them.
Measured (a 1 s timer on sim time, 10 kHz of 150 us callbacks, ``/clock`` at 100 Hz):
27 calls in 1.7 s of sim time, then none for the next 11 s; in the node, the
diagnostics stopped for the rest of a 10 s burst. ``SingleThreadedExecutor`` calls the
same timer once a second throughout.

:class:`PeriodicTimer` tells such a repeated call from a due one by the timer's own
schedule (a due call leaves the next call at most one period ahead; a repeated one,
more), skips it, and puts the next call back where it was before the repeat. Timers on
the steady or system clock are not affected, and a due call costs two reads of the
timer (its next call and its period).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = ["PeriodicTimer"]


class PeriodicTimer:
    """``job()`` every ``period_s`` of ``node``'s clock, on a timer of ``node``'s
    (``node.create_timer``), never more than once per period (module doc).

    ``repeats_skipped`` counts the calls of the timer that were not due.
    """

    def __init__(self, node: Any, period_s: float, job: Callable[[], None]) -> None:
        self._node = node
        self._job = job
        self.repeats_skipped = 0
        self.timer = node.create_timer(period_s, self._on_timer)

    def _on_timer(self) -> None:
        # rcl has moved the next call on for this call before calling back: a due call
        # leaves it at most one period ahead of now, a call before its time more
        timer = self.timer
        ahead_ns = timer.time_until_next_call()
        period_ns = int(timer.timer_period_ns)  # (``timer.timer_period_ns`` may be set)
        if ahead_ns is not None and ahead_ns > period_ns:
            self.repeats_skipped += 1
            self._restore_next_call(ahead_ns - period_ns, period_ns)
            return
        self._job()

    def _restore_next_call(self, in_ns: int, period_ns: int) -> None:
        """Set the next call to ``in_ns`` from now (where it was before the repeat):
        rclpy's only setter is ``reset`` (next call = now + period), so through a
        period of ``in_ns`` for that one reset."""
        timer = self.timer
        timer.timer_period_ns = in_ns
        try:
            timer.reset()
        finally:
            timer.timer_period_ns = period_ns

    def destroy(self) -> None:
        """Destroy the timer (``node.destroy_timer``)."""
        self._node.destroy_timer(self.timer)
