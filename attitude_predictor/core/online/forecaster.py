"""Forecasts served from a fixed request, apart from the predictor's own state.

:class:`ForecastRequest` holds what one forecast needs (the rectification it starts
from, the torque schedule relative to its stamp, the times, the configuration), fixed
when the forecast became due; :class:`Forecaster` computes forecasts and published
states from such requests with propagators of its own (the node defers them behind
queued measurements). :func:`build_forecast`, :func:`state_at` and :func:`states_at`
are the one path: :class:`~.predictor.OnlinePredictor` uses them too.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core.online import intake
from attitude_predictor.core.online.config import PredictorConfig
from attitude_predictor.core.online.engine import Engine
from attitude_predictor.core.online.forecast import (
    Forecast,
    State,
    assemble,
    epoch_state,
    finite_state,
    predicted_state,
)
from attitude_predictor.core.online.monitor import Monitor
from attitude_predictor.core.online.order import OrderChooser
from attitude_predictor.core.online.update import Rectification
from attitude_predictor.core.propagation import PropagationResult, Propagator
from attitude_predictor.core.records import replaced

__all__ = ["ForecastRequest", "Forecaster", "build_forecast", "state_at", "states_at"]

FloatArray = NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class ForecastRequest:
    """The inputs of one forecast (:meth:`OnlinePredictor.forecast_request`): the
    rectification it starts from, the torque schedule relative to its stamp, the
    forecast times and the configuration. Nothing in it changes afterwards."""

    last: Rectification
    schedule: list[tuple[float, FloatArray]]
    times: FloatArray
    config: PredictorConfig


class Forecaster:
    """Computes forecasts from :class:`ForecastRequest` s with propagators of its own
    (nothing shared with the predictor but the counters, ``monitor``): one forecaster
    per thread. The result is the predictor's :meth:`OnlinePredictor.forecast` for the
    same state; with ``horizon_covariance_only`` its covariances are those of the last
    forecast time alone (the same numbers as that row of the full ones: a point of a
    propagation and of its covariance does not depend on the other output times), for
    a user who publishes no more of them (the node: the 1-sigma at the horizon in its
    diagnostics), at a fraction of the cost."""

    def __init__(self, monitor: Monitor, *, horizon_covariance_only: bool = False) -> None:
        self._horizon_only = horizon_covariance_only
        self._monitor = monitor
        self._config: PredictorConfig | None = None
        self._engine: Engine | None = None
        self._orders: OrderChooser | None = None
        self._request: ForecastRequest | None = None

    def warm_up(self, config: PredictorConfig) -> None:
        """Build (and compile) the propagators of ``config`` now."""
        self._engine_for(config).warm_up()

    def _engine_for(self, config: PredictorConfig) -> Engine:
        if self._engine is None or config is not self._config:
            self._config = config
            self._engine = Engine(config, self._monitor)
            self._orders = OrderChooser(self._engine)
        return self._engine

    def _for(self, request: ForecastRequest) -> tuple[Engine, OrderChooser]:
        engine = self._engine_for(request.config)
        assert self._orders is not None
        if request is not self._request:  # the chosen orders are per request
            self._request = request
            self._orders.invalidate()
        return engine, self._orders

    def compute(self, request: ForecastRequest) -> Forecast | None:
        """The forecast of ``request``; None if its propagation failed (counted)."""
        engine, orders = self._for(request)
        return build_forecast(request, engine, orders,
                              horizon_covariance_only=self._horizon_only)

    def state_at_ns(self, request: ForecastRequest, t_ns: int) -> State | None:
        """:meth:`OnlinePredictor.state_at_ns` of the state of ``request``."""
        engine, orders = self._for(request)
        return state_at(request, t_ns, engine, orders)

    def states_at_ns(self, request: ForecastRequest,
                     times_ns: Sequence[int]) -> list[State | None]:
        """:meth:`state_at_ns` at each of ``times_ns``, from one propagation."""
        engine, orders = self._for(request)
        return states_at(request, times_ns, engine, orders)


def build_forecast(request: ForecastRequest, engine: Engine, orders: OrderChooser, *,
                   horizon_covariance_only: bool = False) -> Forecast | None:
    """The forecast of ``request`` with ``engine``'s propagators (orders chosen by
    ``orders``) and its covariances (at every time, or at the last alone:
    :class:`Forecaster`); None if the propagation failed."""
    last, config = request.last, request.config
    choice = orders.choose(last.stamp_ns, last.omega, last.q, request.schedule,
                           request.times)
    if choice is None:
        return None
    engine.monitor.count_forecast()
    rate = attitude = valid = None
    if last.rate_covariance is not None and last.attitude_covariance is not None:
        result = _at_horizon(choice.result) if horizon_covariance_only else choice.result
        rate, attitude, valid = _covariances(result, choice.propagator, last,
                                             request.schedule, config, engine.monitor)
    return assemble(choice, config, epoch_ns=last.stamp_ns,
                    attitude_known=last.attitude_known, rate_covariance=rate,
                    attitude_covariance=attitude, covariance_valid=valid)


def state_at(request: ForecastRequest, t_ns: int, engine: Engine,
             orders: OrderChooser) -> State | None:
    """The prediction at ``t_ns`` from the state of ``request``
    (:meth:`OnlinePredictor.state_at_ns`); None outside its span or if it failed."""
    return states_at(request, [t_ns], engine, orders)[0]


def states_at(request: ForecastRequest, times_ns: Sequence[int], engine: Engine,
              orders: OrderChooser) -> list[State | None]:
    """:func:`state_at` at each of ``times_ns``, from one propagation (and one covariance
    computation) through the later ones: the same states (a point of a propagation does
    not depend on the other output times)."""
    last, cfg = request.last, request.config
    low = -intake.seconds_to_ns(cfg.future_tolerance)
    high = intake.seconds_to_ns(cfg.forecast_horizon)
    schedule = request.schedule
    states: list[State | None] = [None] * len(times_ns)
    later = sorted({t - last.stamp_ns for t in times_ns if 0 < t - last.stamp_ns <= high})
    for k, t_ns in enumerate(times_ns):
        dt_ns = t_ns - last.stamp_ns
        if low <= dt_ns <= 0:
            torque = schedule[0][1]  # in effect at the epoch
            acc = engine.propagator.body.angular_acceleration(last.omega, torque)
            states[k] = dataclasses.replace(
                epoch_state(last, t_ns, np.asarray(acc, dtype=np.float64)),
                rate_covariance=last.rate_covariance,
                attitude_covariance=last.attitude_covariance)
    if later:
        propagator = orders.state_propagator(last.stamp_ns, last.omega, last.q, schedule,
                                             request.times)
        result = None if propagator is None else engine.propagate(
            last.omega, last.q, schedule, np.array(later, dtype=np.float64) / 1e9,
            propagator=propagator)
        if result is not None:
            assert propagator is not None
            rate, attitude, _ = _covariances(result, propagator, last, schedule, cfg,
                                             engine.monitor)
            row = {dt: i for i, dt in enumerate(later)}
            for k, t_ns in enumerate(times_ns):
                i = row.get(t_ns - last.stamp_ns)
                if i is None:
                    continue
                state = predicted_state(result, t_ns, attitude_known=last.attitude_known,
                                        index=i)
                if rate is not None and attitude is not None:
                    state = dataclasses.replace(state, rate_covariance=rate[i],
                                                attitude_covariance=attitude[i])
                states[k] = state
    for k, found in enumerate(states):
        if found is not None and not finite_state(found):
            engine.fail("non-finite state")
            states[k] = None
    return states


def _at_horizon(result: PropagationResult) -> PropagationResult:
    """``result`` at its last output time alone (a copy whose per-time fields are their
    last rows)."""
    last = slice(len(result.times) - 1, None)
    fields = result.__dict__
    return replaced(result, **{
        name: fields[name][last] for name in (
            "times", "omega", "quaternion", "spin_rate", "spin_angle", "angular_acceleration",
            "rate_error_estimate", "attitude_error_estimate") if fields[name] is not None})


def _covariances(result: PropagationResult, propagator: Propagator, last: Rectification,
                 schedule: list[tuple[float, FloatArray]], config: PredictorConfig,
                 monitor: Monitor) -> tuple[FloatArray | None, FloatArray | None,
                                            NDArray[np.bool_] | None]:
    """The covariances of a propagation from ``last`` (rates, attitude, valid), from
    the state's and the configured inertia and torque uncertainty; None (the failure
    noted in ``last_failure``) if they cannot be computed."""
    from attitude_predictor.core import covariance

    if last.rate_covariance is None or last.attitude_covariance is None:
        return None, None, None
    try:
        out = covariance.with_covariance(
            result, inertia=config.inertia, omega0=last.omega, q0=last.q,
            torque=schedule, settings=propagator.settings,
            omega0_covariance=last.rate_covariance,
            q0_covariance=last.attitude_covariance, **config.uncertainty())
    except (ValueError, ArithmeticError) as exc:
        monitor.last_failure = f"forecast covariance: {exc}"
        return None, None, None
    rate, attitude = out.rate_covariance, out.attitude_covariance
    if (rate is None or attitude is None or not np.isfinite(rate).all()
            or not np.isfinite(attitude).all()):
        monitor.last_failure = "forecast covariance: not finite"
        return None, None, None
    return rate, attitude, out.covariance_valid
