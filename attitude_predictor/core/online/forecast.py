"""Forecast assembly: the :class:`Forecast` and :class:`State` records, the throttle.

A forecast runs from its rectification ``epoch`` at ``times`` s after it (float offsets
from the epoch; the epoch itself is integer ns, :attr:`Forecast.epoch_ns`). Nothing here
returns a non-finite number in a state.

**Throttle** (:class:`Throttle`): at most ``forecast_rate`` forecasts per second of
header-stamp time, decided on integer-ns stamps: a measurement at least
``round(1e9 / forecast_rate)`` ns, less :data:`THROTTLE_SLACK_NS`, after the last
forecast's is due (an IMU at exactly ``forecast_rate`` gives one forecast per message, at
any stamp magnitude, also when its sender computed the stamps in float seconds: those
resolve Unix time to ~0.24 us, so their spacing wanders by that much).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core.checks import all_finite
from attitude_predictor.core.online.config import PredictorConfig
from attitude_predictor.core.online.order import Choice
from attitude_predictor.core.online.update import Rectification
from attitude_predictor.core.propagation import PropagationResult

__all__ = ["THROTTLE_SLACK_NS", "Forecast", "State", "Throttle", "assemble", "epoch_state",
           "finite_state", "predicted_state"]

FloatArray = NDArray[np.float64]
THROTTLE_SLACK_NS = 1_000  # 1 us: above the float-second resolution at Unix time (module doc)


@dataclass(frozen=True)
class State:
    """The prediction at ``stamp`` (s; ``stamp_ns`` exact): attitude (x y z w), body rates
    and their derivative.

    ``rate_error_estimate`` (rad/s) and ``attitude_error_estimate`` (rad): the estimated
    truncation error there (see :class:`Forecast`), 0 at the rectification itself.
    ``attitude_known`` false: the attitude is a placeholder (``initial_attitude`` after a
    gap too long to bridge), not to be published.
    """

    stamp: float
    quaternion: FloatArray
    omega: FloatArray
    angular_acceleration: FloatArray
    rate_error_estimate: float = 0.0
    attitude_error_estimate: float = 0.0
    stamp_ns: int = 0
    attitude_known: bool = True
    # forecast uncertainty at the stamp, body frame (as Forecast's); None: not computed
    rate_covariance: FloatArray | None = None
    attitude_covariance: FloatArray | None = None


@dataclass(frozen=True)
class Forecast:
    """A forecast from the rectification ``epoch`` (absolute s) at ``times`` s after it.

    Arrays as :class:`~attitude_predictor.core.propagation.PropagationResult`;
    ``spin_acceleration`` is the derivative of ``spin_rate``. ``spin_rate_crossing`` is
    the first time (s after the epoch, linearly interpolated between points) the spin
    rate leaves [spin_rate_min, spin_rate_max], ``None`` if it stays inside;
    ``crossing_bound`` says which bound ("min" or "max"). ``eps`` is never NaN: a
    validity the propagator could not measure (a vanishing spin rate) is ``inf``.

    ``rate_error_estimate`` (rad/s) and ``attitude_error_estimate`` (rad), per point: the
    propagation's truncation-error estimate (the difference to the solution one order
    higher, accumulated over rectification segments; 0 on numerical segments). Zeros
    when the propagation gives none. ``rate_order``, ``attitude_order`` and
    ``rectify_interval`` (s; ``inf`` never, the nutation period for the default) are
    what the forecast was computed with (the automatic choice when tolerances are set).
    ``epoch_ns``: the epoch exactly; ``attitude_known`` false: the rotations are
    placeholders (see :class:`State`), the rates are forecast.
    """

    epoch: float
    times: FloatArray
    quaternion: FloatArray
    omega: FloatArray
    angular_acceleration: FloatArray
    spin_axis: FloatArray
    spin_angle: FloatArray
    spin_rate: FloatArray
    spin_acceleration: FloatArray
    eps: float
    valid: bool
    method_used: str
    spin_rate_crossing: float | None
    crossing_bound: str | None
    rate_error_estimate: FloatArray | None = None
    attitude_error_estimate: FloatArray | None = None
    rate_order: int = 0
    attitude_order: int = 0
    rectify_interval: float = 0.0
    epoch_ns: int = 0
    attitude_known: bool = True
    # forecast uncertainty (attitude_predictor.core.covariance), (N, 3, 3) each, body
    # frame: rates rad^2/s^2, attitude rad^2 of dtheta with q_true = q (x) Exp(dtheta);
    # (N,) where they are trustworthy; (1, 3, 3) and (1,) at the last time alone from a
    # Forecaster made with horizon_covariance_only (the node's). None: not computed
    rate_covariance: FloatArray | None = None
    attitude_covariance: FloatArray | None = None
    covariance_valid: NDArray[np.bool_] | None = None


def assemble(choice: Choice, config: PredictorConfig, *, epoch_ns: int,
             attitude_known: bool, rate_covariance: FloatArray | None = None,
             attitude_covariance: FloatArray | None = None,
             covariance_valid: NDArray[np.bool_] | None = None) -> Forecast:
    """The :class:`Forecast` of a chosen propagation (with its covariances, if given)."""
    result = choice.result
    zeros = np.zeros(len(result.times))
    spin_acc = np.asarray(result.angular_acceleration @ result.spin_axis, dtype=np.float64)
    crossing, bound = _crossing(result.times, result.spin_rate, config.spin_rate_min,
                                config.spin_rate_max)
    return Forecast(
        epoch=epoch_ns / 1e9, times=result.times, quaternion=result.quaternion,
        omega=result.omega, angular_acceleration=result.angular_acceleration,
        spin_axis=result.spin_axis, spin_angle=result.spin_angle,
        spin_rate=result.spin_rate, spin_acceleration=spin_acc,
        eps=math.inf if math.isnan(result.eps) else result.eps,  # NaN: validity unknown
        valid=result.valid, method_used=result.method_used,
        spin_rate_crossing=crossing, crossing_bound=bound,
        rate_error_estimate=(zeros if result.rate_error_estimate is None
                             else result.rate_error_estimate),
        attitude_error_estimate=(zeros if result.attitude_error_estimate is None
                                 else result.attitude_error_estimate),
        rate_order=choice.rate_order, attitude_order=choice.attitude_order,
        rectify_interval=choice.rectify_interval, epoch_ns=epoch_ns,
        attitude_known=attitude_known, rate_covariance=rate_covariance,
        attitude_covariance=attitude_covariance, covariance_valid=covariance_valid)


class Throttle:
    """Forecasts at most ``forecast_rate`` per second of stamp time (module doc)."""

    def __init__(self) -> None:
        self.last_ns: int | None = None

    def due(self, stamp_ns: int, forecast_rate: float) -> bool:
        last = self.last_ns
        if forecast_rate == 0.0 or last is None or stamp_ns < last:
            return True
        return stamp_ns - last >= round(1e9 / forecast_rate) - THROTTLE_SLACK_NS


def epoch_state(entry: Rectification, t_ns: int, acceleration: FloatArray) -> State:
    """The rectified state itself, stamped ``t_ns`` (at or just before the epoch)."""
    return State(stamp=t_ns / 1e9, quaternion=entry.q.copy(), omega=entry.omega.copy(),
                 angular_acceleration=acceleration, stamp_ns=t_ns,
                 attitude_known=entry.attitude_known)


def predicted_state(result: PropagationResult, t_ns: int, *, attitude_known: bool,
                    index: int = -1) -> State:
    """Point ``index`` (default the last) of a propagation as a :class:`State` stamped
    ``t_ns``."""
    rate_est, att_est = result.rate_error_estimate, result.attitude_error_estimate
    i = index
    return State(stamp=t_ns / 1e9, quaternion=result.quaternion[i], omega=result.omega[i],
                 angular_acceleration=result.angular_acceleration[i],
                 rate_error_estimate=0.0 if rate_est is None else float(rate_est[i]),
                 attitude_error_estimate=0.0 if att_est is None else float(att_est[i]),
                 stamp_ns=t_ns, attitude_known=attitude_known)


def finite_state(state: State) -> bool:
    return all_finite([state.quaternion, state.omega, state.angular_acceleration])


def _crossing(times: FloatArray, rate: FloatArray, low: float,
              high: float) -> tuple[float | None, str | None]:
    outside = (rate < low) | (rate > high)
    if not np.any(outside):
        return None, None
    i = int(np.argmax(outside))
    bound_name = "min" if rate[i] < low else "max"
    if i == 0:
        return 0.0, bound_name
    bound = low if bound_name == "min" else high
    r0, r1 = float(rate[i - 1]), float(rate[i])
    t0, t1 = float(times[i - 1]), float(times[i])
    fraction = (bound - r0) / (r1 - r0) if r1 != r0 else 1.0
    return t0 + min(max(fraction, 0.0), 1.0) * (t1 - t0), bound_name
