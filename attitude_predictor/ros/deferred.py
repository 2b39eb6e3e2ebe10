"""The node's forecasts and published states, deferred behind its measurements.

A measurement callback rectifies and fixes what its forecast needs (a
:class:`~attitude_predictor.core.online.ForecastRequest`); the forecast, and the publish
timer's states, wait here. Two ways to serve them:

* **threaded** (the node's): a thread of this object's computes and publishes them, one
  job at a time, while the executor thread goes on taking measurements. The compiled
  kernels release the GIL, so the forecast's heavy part runs beside the measurements;
* **inline**: :meth:`DeferredPublication.run`, from the executor thread, computes and
  publishes them once the measurement queue is empty, taking the queue again before each
  further job and between a job's steps.

A job is steps: its publish callbacks may be generators, each ``yield`` a point where
the measurements queued meanwhile are taken (inline) before the job goes on. The
forecast's steps are its computation, then each message; a measurement then waits
behind one step, not a whole job (README "The node at 1 kHz").

The class knows no rclpy: the node hands it its guard, its publishers and its input drain.
"""

from __future__ import annotations

import collections
import threading
from collections.abc import Callable, Iterator
from typing import cast

from attitude_predictor.core.online import (
    Forecast,
    Forecaster,
    ForecastRequest,
    PredictorConfig,
    State,
)

__all__ = ["STEP_INPUTS", "DeferredPublication", "Steps"]

#: Measurements taken between two steps of a job, at most (inline; more wait for the
#: next round): at 1 kHz about one arrives during a step (a 1 kHz run: steps of 95-142 us
#: median, 1.7 ms at most); under an overload the steps add at most this many
#: measurements per step to a callback's work.
STEP_INPUTS = 4

#: What a publish callback returns: None (done), or a generator of its steps.
Steps = Iterator[None] | None
_ENDED, _FAILED = object(), object()


class DeferredPublication:
    """The node's forecasts and published states, computed apart from the measurements.

    The executor thread rectifies a measurement and fixes what its forecast needs (a
    :class:`~attitude_predictor.core.online.ForecastRequest`: the state at that
    measurement); the forecast is computed (by a
    :class:`~attitude_predictor.core.online.Forecaster`: what
    :meth:`OnlinePredictor.forecast` gives for that state) and published by this
    object's thread (``threaded``) or by :meth:`run` once the input queue is empty (and
    before each further job the queue is taken again): a measurement never waits behind
    more than one job. At most ``depth`` forecasts wait (more: the oldest is dropped,
    counted); one set of published states (a newer one replaces it). :meth:`close`
    stops the thread."""

    def __init__(self, forecaster: Forecaster, depth: int, *,
                 guarded: Callable[..., None],
                 publish_forecast: Callable[[Forecast, int | None], Steps],
                 publish_states: Callable[[ForecastRequest, int], Steps],
                 take_inputs: Callable[[int | None], None], threaded: bool = False) -> None:
        """``guarded(fn, *args)`` runs a job's step as the node runs a callback (errors
        counted and survived; a step that fails ends its job);
        ``publish_forecast(forecast, stamp_ns)`` and ``publish_states(request, now_ns)``
        publish, in steps if they are generators (module doc); ``take_inputs(limit)``
        takes what is queued on the measurement input, at most ``limit`` messages (None:
        the input's own bound; inline only)."""
        self._forecaster = forecaster
        self._guarded = guarded
        self._publish_forecast = publish_forecast
        self._publish_states = publish_states
        self._take_inputs = take_inputs
        # (request, stamp of the measurement, or None: the states at now_ns)
        self._pending: collections.deque[tuple[ForecastRequest, int | None, int | None]] = (
            collections.deque())
        self._depth = max(1, depth)
        self._running = False
        self._active = 0  # a job is running (1) or not
        self.dropped = 0
        self._changed = threading.Condition()  # guards _pending; a job waits or ends
        self._job = threading.Lock()  # held while a job runs (clear waits for it)
        self._stopping = False
        self._thread: threading.Thread | None = None
        if threaded:
            self._thread = threading.Thread(target=self._serve, daemon=True,
                                            name="attitude_predictor_forecasts")
            self._thread.start()

    @property
    def threaded(self) -> bool:
        return self._thread is not None

    @property
    def pending(self) -> int:
        """Jobs waiting or running now (0: everything submitted has been published)."""
        with self._changed:
            return len(self._pending) + self._active

    def warm_up(self, config: PredictorConfig) -> None:
        self._forecaster.warm_up(config)

    def submit(self, request: ForecastRequest, stamp_ns: int | None) -> None:
        """The forecast of ``request``, due at the measurement of stamp ``stamp_ns``."""
        with self._changed:
            pending = self._pending
            if sum(1 for _, _, waiting in pending if waiting is None) >= self._depth:
                for k, (_, _, waiting) in enumerate(pending):
                    if waiting is None:  # the oldest forecast
                        del pending[k]
                        self.dropped += 1
                        break
            pending.append((request, stamp_ns, None))

    def submit_states(self, request: ForecastRequest, now_ns: int) -> None:
        """The published states at ``now_ns`` from ``request``."""
        with self._changed:
            pending = self._pending
            for k, (_, _, waiting) in enumerate(pending):
                if waiting is not None:  # the states of an older now are not worth it
                    del pending[k]
                    break
            pending.append((request, None, now_ns))

    def clear(self) -> None:
        """Forget what waits, and wait for a job running now to end (nothing of the old
        jobs is published after this returns)."""
        with self._changed:
            self._pending.clear()
        with self._job:
            pass

    def close(self) -> None:
        """Stop the thread (after the job it runs), forgetting what waits."""
        with self._changed:
            self._stopping = True
            self._pending.clear()
            self._changed.notify_all()
        thread, self._thread = self._thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=10.0)

    def states_at_ns(self, request: ForecastRequest,
                     times_ns: list[int]) -> list[State | None]:
        return self._forecaster.states_at_ns(request, times_ns)

    def run(self, *, take_inputs: bool = True) -> None:
        """Serve what waits: threaded, wake the thread; inline, run it here, one job at a
        time, each after the measurements queued by then (``take_inputs``; not
        re-entered from those measurements' callbacks)."""
        if self._thread is not None:
            with self._changed:
                if self._pending:
                    self._changed.notify()
            return
        if self._running or self._stopping:  # (closed: nothing is served)
            return
        self._running = True
        try:
            while self._pending:
                job = self._pending.popleft()
                self._active = 1
                try:
                    self._run_job(job, take_inputs=take_inputs)
                finally:
                    self._active = 0
                if self._pending and take_inputs:
                    self._take_inputs(None)
        finally:
            self._running = False

    def _serve(self) -> None:
        """The thread: one job at a time until :meth:`close`."""
        while True:
            with self._changed:
                while not self._pending and not self._stopping:
                    self._changed.wait()
                if self._stopping:
                    return
            with self._job:
                with self._changed:
                    if not self._pending:  # cleared meanwhile
                        continue
                    job = self._pending.popleft()
                    self._active = 1
                try:
                    self._run_job(job, take_inputs=False)
                finally:
                    with self._changed:
                        self._active = 0

    def _run_job(self, job: tuple[ForecastRequest, int | None, int | None], *,
                 take_inputs: bool) -> None:
        """The job's steps, the measurements queued meanwhile taken between them
        (``take_inputs``)."""
        request, stamp_ns, now_ns = job
        steps: Steps
        if now_ns is None:
            name, steps = "forecast", self._forecast(request, stamp_ns)
        else:
            name = getattr(self._publish_states, "__name__", "publish_states")
            steps = _started(self._guarded, self._publish_states, request, now_ns)
        while self._step(steps, name):
            if take_inputs:
                self._take_inputs(STEP_INPUTS)

    def _step(self, steps: Steps, name: str) -> bool:
        """One step of the job ``name``, guarded (a failure is reported under that
        name); False once the job has ended (or failed)."""
        if steps is None:
            return False
        outcome = _call_guarded(self._guarded, name, lambda: next(steps, _ENDED))
        return outcome is not _ENDED and outcome is not _FAILED

    def _forecast(self, request: ForecastRequest, stamp_ns: int | None) -> Iterator[None]:
        """Compute, then (a step on) publish."""
        forecast = self._forecaster.compute(request)
        if forecast is not None:
            yield
            steps = self._publish_forecast(forecast, stamp_ns)
            if steps is not None:
                yield from steps


def _started(guarded: Callable[..., None], publish: Callable[[ForecastRequest, int], Steps],
             request: ForecastRequest, now_ns: int) -> Steps:
    """``publish(request, now_ns)`` called through ``guarded``: its steps, or None (it
    was a plain function, or it failed)."""
    made = _call_guarded(guarded, getattr(publish, "__name__", "publish_states"),
                         lambda: publish(request, now_ns))
    return None if made is _FAILED else cast(Steps, made)


def _call_guarded(guarded: Callable[..., None], name: str, fn: Callable[[], object]) -> object:
    """``fn()`` run through ``guarded`` as a callback named ``name`` (its failure reported
    under that name): what it returned, or ``_FAILED``."""
    result: list[object] = [_FAILED]

    def call() -> None:
        result[0] = fn()

    call.__name__ = name
    guarded(call)
    return result[0]
