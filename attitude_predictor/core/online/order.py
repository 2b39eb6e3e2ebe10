"""Orders and rectify interval of a forecast: the configured ones, or the automatic choice.

Without tolerances: the configured ``rate_order``, ``attitude_order`` and
``rectify_interval``. With ``attitude_tolerance_rad`` / ``rate_tolerance_rad_s`` (method
perturbation): the first of :data:`AUTO_ORDERS` whose largest estimated errors meet both
tolerances, else the highest orders rectified every nutation period / 2, / 4, ... (down
to / 2**AUTO_HALVINGS) until they do; when none does, the one tried with the smallest
estimate relative to the tolerances (the estimate sums the errors of every segment, so
more restarts do not always lower it).

Work bound: a forecast never takes more than ``max_propagation_segments`` rectification
segments. Where the state's nutation period (or a halving of it) would need more, the
interval is lengthened to ``forecast_horizon / max_propagation_segments`` and the
forecast counted in ``work_limited`` (its error estimate says what that cost).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core.online.engine import Engine
from attitude_predictor.core.propagation import PropagationResult, Propagator

__all__ = ["AUTO_HALVINGS", "AUTO_ORDERS", "Choice", "OrderChooser"]

FloatArray = NDArray[np.float64]
AUTO_ORDERS = ((1, 1), (2, 1), (2, 2))
AUTO_HALVINGS = 4
_CACHE = 64  # propagators kept (halved nutation periods change with the spin rate)


@dataclass(frozen=True)
class Choice:
    """A forecast's propagation and the settings it used."""

    stamp_ns: int
    propagator: Propagator
    rate_order: int
    attitude_order: int
    rectify_interval: float  # s actually used (nutation period for the default)
    result: PropagationResult


class OrderChooser:
    """Chooses (and caches, per epoch) the forecast's propagation (module doc)."""

    def __init__(self, engine: Engine) -> None:
        self._engine = engine
        self._propagators: dict[tuple[int, int, float], Propagator] = {}
        self.choice: Choice | None = None

    @property
    def automatic(self) -> bool:
        cfg = self._engine.config
        return cfg.method == "perturbation" and (cfg.attitude_tolerance_rad > 0.0
                                                 or cfg.rate_tolerance_rad_s > 0.0)

    def invalidate(self) -> None:
        self.choice = None

    def choose(self, stamp_ns: int, omega: FloatArray, q: FloatArray,
               schedule: list[tuple[float, FloatArray]], times: FloatArray) -> Choice | None:
        """The forecast from the state at ``stamp_ns`` (cached until :meth:`invalidate`)."""
        cached = self.choice
        if cached is not None and cached.stamp_ns == stamp_ns:
            return cached
        engine, cfg = self._engine, self._engine.config
        nutation = engine.nutation_period(omega)
        configured = nutation if cfg.rectify_interval == 0.0 else cfg.rectify_interval
        # (a hair longer than horizon / max, so that the count stays within the bound)
        shortest = cfg.forecast_horizon / cfg.max_propagation_segments * (1.0 + 1e-9)
        if not self.automatic:
            propagator, used = engine.propagator, configured
            if cfg.rectify_interval == 0.0 and configured < shortest:
                engine.monitor.work_limited += 1
                used = shortest
                propagator = self._propagator(cfg.rate_order, cfg.attitude_order, shortest)
            result = engine.propagate(omega, q, schedule, times, propagator=propagator)
            if result is None:
                return None
            self.choice = Choice(stamp_ns, propagator, cfg.rate_order, cfg.attitude_order,
                                 used, result)
            return self.choice
        candidates: list[tuple[int, int, float]] = [
            (r, a, cfg.rectify_interval) for r, a in AUTO_ORDERS]
        start = min(configured, nutation)
        if math.isfinite(start) and start > 0.0:
            top_r, top_a = AUTO_ORDERS[-1]
            candidates.extend((top_r, top_a, start / 2.0 ** k)
                              for k in range(1, AUTO_HALVINGS + 1))
        limited = False
        best: Choice | None = None
        best_score = math.inf
        for rate_order, attitude_order, interval in candidates:
            effective = configured if interval == 0.0 else interval
            if effective < shortest:
                limited, interval, effective = True, shortest, shortest
            propagator = self._propagator(rate_order, attitude_order, interval)
            result = engine.propagate(omega, q, schedule, times, propagator=propagator)
            if result is None:
                continue
            choice = Choice(stamp_ns, propagator, rate_order, attitude_order, effective,
                            result)
            score = self._score(result)
            if score <= 1.0:
                best = choice
                break
            if best is None or score < best_score:
                best, best_score = choice, score
        if limited:
            engine.monitor.work_limited += 1
        self.choice = best
        return best

    def state_propagator(self, stamp_ns: int, omega: FloatArray, q: FloatArray,
                         schedule: list[tuple[float, FloatArray]],
                         times: FloatArray) -> Propagator | None:
        """The propagator for states between the epoch and the horizon: the forecast's
        choice (automatic), else the configured one within the work bound."""
        if self.automatic:
            choice = self.choose(stamp_ns, omega, q, schedule, times)
            return None if choice is None else choice.propagator
        engine, cfg = self._engine, self._engine.config
        shortest = cfg.forecast_horizon / cfg.max_propagation_segments * (1.0 + 1e-9)
        if cfg.rectify_interval == 0.0 and engine.nutation_period_below(omega, shortest):
            return self._propagator(cfg.rate_order, cfg.attitude_order, shortest)
        return engine.propagator

    def _score(self, result: PropagationResult) -> float:
        """The largest estimate over its tolerance (<= 1: both tolerances met)."""
        cfg = self._engine.config
        score = 0.0
        for tolerance, estimate in ((cfg.rate_tolerance_rad_s, result.rate_error_estimate),
                                    (cfg.attitude_tolerance_rad,
                                     result.attitude_error_estimate)):
            if tolerance > 0.0 and estimate is not None and len(estimate):
                score = max(score, float(np.max(estimate)) / tolerance)
        return score

    def _propagator(self, rate_order: int, attitude_order: int,
                    interval: float) -> Propagator:
        key = (rate_order, attitude_order, interval)
        propagator = self._propagators.get(key)
        if propagator is None:
            if len(self._propagators) >= _CACHE:
                self._propagators.clear()
            cfg = self._engine.config.replace(rate_order=rate_order,
                                              attitude_order=attitude_order,
                                              rectify_interval=interval)
            propagator = self._propagators[key] = cfg.make_propagator()
        return propagator
