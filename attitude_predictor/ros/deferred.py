"""The node's forecasts and published states, deferred behind its measurements.

A measurement callback rectifies and fixes what its forecast needs (a
:class:`~attitude_predictor.core.online.ForecastRequest`); the forecast, and the publish
timer's states, wait here and are computed and published one job at a time once the
measurement queue is empty, the queue taken again before each further job. The class
knows no rclpy: the node hands it its guard, its publishers and its input drain.
"""

from __future__ import annotations

import collections
from collections.abc import Callable

from attitude_predictor.core.online import (
    Forecast,
    Forecaster,
    ForecastRequest,
    PredictorConfig,
    State,
)

__all__ = ["DeferredPublication"]


class DeferredPublication:
    """The node's forecasts and published states, computed after the measurements.

    The executor thread rectifies a measurement and fixes what its forecast needs (a
    :class:`~attitude_predictor.core.online.ForecastRequest`: the state at that
    measurement); the forecast is computed (by a
    :class:`~attitude_predictor.core.online.Forecaster`: what
    :meth:`OnlinePredictor.forecast` gives for that state) and published by :meth:`run`
    once the input queue is empty, and before each further job the queue is taken
    again: a measurement never waits behind more than one job. At most ``depth``
    forecasts wait (more: the oldest is dropped, counted); one set of published states
    (a newer one replaces it)."""

    def __init__(self, forecaster: Forecaster, depth: int, *,
                 guarded: Callable[..., None],
                 publish_forecast: Callable[[Forecast, int | None], None],
                 publish_states: Callable[[ForecastRequest, int], None],
                 take_inputs: Callable[[], None]) -> None:
        """``guarded(fn, *args)`` runs a job as the node runs a callback (errors counted
        and survived); ``publish_forecast(forecast, stamp_ns)`` and
        ``publish_states(request, now_ns)`` publish; ``take_inputs()`` takes what is
        queued on the measurement input."""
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
        self.dropped = 0

    def warm_up(self, config: PredictorConfig) -> None:
        self._forecaster.warm_up(config)

    def submit(self, request: ForecastRequest, stamp_ns: int | None) -> None:
        """The forecast of ``request``, due at the measurement of stamp ``stamp_ns``."""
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
        pending = self._pending
        for k, (_, _, waiting) in enumerate(pending):
            if waiting is not None:  # the states of an older now are not worth it
                del pending[k]
                break
        pending.append((request, None, now_ns))

    def clear(self) -> None:
        self._pending.clear()

    def states_at_ns(self, request: ForecastRequest,
                     times_ns: list[int]) -> list[State | None]:
        return self._forecaster.states_at_ns(request, times_ns)

    def run(self, *, take_inputs: bool = True) -> None:
        """Run what waits, one job at a time, each after the measurements queued by then
        (``take_inputs``; not re-entered from those measurements' callbacks)."""
        if self._running:
            return
        self._running = True
        try:
            while self._pending:
                request, stamp_ns, now_ns = self._pending.popleft()
                if now_ns is None:
                    self._guarded(self._forecast, request, stamp_ns)
                else:
                    self._guarded(self._publish_states, request, now_ns)
                if self._pending and take_inputs:
                    self._take_inputs()
        finally:
            self._running = False

    def _forecast(self, request: ForecastRequest, stamp_ns: int | None) -> None:
        forecast = self._forecaster.compute(request)
        if forecast is not None:
            self._publish_forecast(forecast, stamp_ns)
