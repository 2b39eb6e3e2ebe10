"""How the predictor node is spun: the executor its ``main`` uses, the callback form that
takes the message info in either executor of this rclpy, and the process settings
``main`` makes (README "The node at 1 kHz")."""

from __future__ import annotations

import gc
import inspect
import sys
from collections.abc import Callable
from typing import Any

__all__ = ["SWITCH_INTERVAL_S", "WithMessageInfo", "configure_process", "make_executor",
           "settle_start_up_heap"]


def make_executor(context: Any = None) -> Any:
    """The executor the predictor node's ``main`` spins it in: rclpy's ``EventsExecutor``
    (``rclpy.experimental``) where this rclpy has it, else ``SingleThreadedExecutor``.

    Measured at 1 kHz (README "The node at 1 kHz"): a bare raw subscription costs about a
    third of the CPU per message in the ``EventsExecutor``. The node itself runs in any
    executor (:class:`WithMessageInfo` takes the message info either way).
    """
    try:
        from rclpy.experimental.events_executor import EventsExecutor
    except ImportError:  # an rclpy without it
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


class WithMessageInfo:
    """A subscription callback that takes the message and its message info, called the
    way either executor of this rclpy calls it.

    rclpy gives the info to a callback that binds two arguments (this object's
    ``__signature__``). ``SingleThreadedExecutor`` then calls ``callback(msg, info)``;
    this rclpy's ``EventsExecutor`` calls ``callback((msg, info))``, one tuple (a
    two-parameter function fails there with ``SystemError``). Both reach ``function(msg,
    info)``.
    """

    __signature__ = inspect.Signature([
        inspect.Parameter("msg", inspect.Parameter.POSITIONAL_ONLY),
        inspect.Parameter("info", inspect.Parameter.POSITIONAL_ONLY)])

    def __init__(self, function: Callable[[Any, Any], None]) -> None:
        self._function = function

    def __call__(self, *args: Any) -> None:
        if len(args) == 1 and type(args[0]) is tuple and len(args[0]) == 2:
            args = args[0]
        self._function(*args)


#: The interval (s) at which the interpreter hands the GIL from a running thread to a
#: waiting one (``sys.setswitchinterval``; Python's default is 5 ms) in the node's own
#: process: with ``forecast_thread``, a measurement callback waits at most about this
#: long for the forecast thread's Python (README "The node at 1 kHz").
SWITCH_INTERVAL_S = 2e-4


def configure_process() -> None:
    """What the predictor node's ``main`` sets for the whole process before the node starts: the GIL
    switch interval :data:`SWITCH_INTERVAL_S`. (A node added to another program's
    executor leaves that program's settings alone.)"""
    sys.setswitchinterval(SWITCH_INTERVAL_S)


def settle_start_up_heap() -> None:
    """What the predictor node's ``main`` does once its node is built, before it spins:
    every object made so far (the imported modules', numba's, rclpy's, the warmed-up
    kernels') goes to the garbage collector's permanent generation (``gc.freeze``), so
    that a full collection while the node runs scans only what it made since. A full
    collection of the start-up heap took 55 ms in a 1 kHz run (measured with
    ``gc.callbacks``), 55 measurements waiting behind it; after the freeze the
    collections of a 6 s run took at most 0.4 ms."""
    gc.freeze()
