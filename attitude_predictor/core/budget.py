"""Work budgets of a propagation, estimated before the work is done.

A call that cannot finish within its budget is refused at once with an error that says
what it would need, instead of running for minutes until a counter trips.

* Perturbation segments: at most :data:`MAX_SEGMENTS` per call. The count is estimated
  from the schedule: every torque switch starts a segment, and inside a piece a segment
  lasts ``rectify_interval`` or, by default, one nutation period ``2 pi / (K Omega)``
  with the spin rate ``Omega`` changing at ``Tz / Iz`` (eq. 2, the axial torque's
  spin-up); the integral of ``K |Omega| / (2 pi)`` over the piece counts the periods.
* Numerical steps (DOP853): at most ``max_steps`` per call. The first ``1 /
  PROBE_FRACTION`` of a numerical integration may take ``max_steps / PROBE_FRACTION``
  steps (times :data:`PROBE_MARGIN`, :func:`probe_of`); if it needs more, the whole
  would need more than ``max_steps`` at the same step rate, and the integration stops
  there with :class:`~attitude_predictor.core.reference.StepBudgetExceeded`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba.extending import register_jitable
from numpy.typing import NDArray

__all__ = [
    "MAX_SEGMENTS",
    "PROBE_FRACTION",
    "PROBE_MARGIN",
    "SegmentBudgetExceeded",
    "check_segments",
    "estimate_segments",
    "piece_segments",
    "probe_of",
]

FloatArray = NDArray[np.float64]

MAX_SEGMENTS = 100_000
PROBE_FRACTION = 1000
PROBE_MARGIN = 4


class SegmentBudgetExceeded(ValueError):
    """The horizon needs more perturbation segments than the budget allows."""


@register_jitable(inline="always")
def _periods(spin: float, rate: float, duration: float, big_k: float) -> float:
    """Nutation periods in ``duration`` s at spin ``spin + rate t``: int K |Omega| / 2 pi."""
    end = spin + rate * duration
    if spin * end >= 0.0:
        area = 0.5 * (abs(spin) + abs(end)) * duration
    else:  # through zero
        area = 0.5 * (spin * spin + end * end) / abs(rate)
    return big_k * area / (2.0 * math.pi)


def estimate_segments(*, spin: float, big_k: float, iz: float,
                      schedule: Sequence[tuple[float, FloatArray]], t_end: float,
                      rectify_interval: float | None) -> float:
    """Estimated number of segments of a chained propagation to ``t_end`` s (paper frame:
    ``spin`` rad/s about z, ``iz`` kg m^2, schedule torques in the paper frame)."""
    total = 0.0
    omega = spin
    for k, (start, torque) in enumerate(schedule):
        if start >= t_end:
            break
        stop = min(schedule[k + 1][0], t_end) if k + 1 < len(schedule) else t_end
        duration = max(stop - start, 0.0)
        rate = float(torque[2]) / iz
        total += piece_segments(omega, rate, duration, big_k,
                                math.nan if rectify_interval is None else rectify_interval)
        omega += rate * duration
    return total


@register_jitable(inline="always")
def piece_segments(spin: float, rate: float, duration: float, big_k: float,
                   interval: float) -> float:
    """Estimated segments of one constant-torque piece of ``duration`` s from spin ``spin``
    rad/s at ``rate`` rad/s^2, restarted every ``interval`` s (NaN: one nutation period,
    ``inf``: never)."""
    if math.isnan(interval):
        return 1.0 + _periods(spin, rate, duration, big_k)
    if math.isinf(interval):
        return 1.0
    return float(math.ceil(duration / interval)) if duration > 0 else 1.0


def check_segments(*, spin: float, big_k: float, iz: float,
                   schedule: Sequence[tuple[float, FloatArray]], t_end: float,
                   rectify_interval: float | None) -> None:
    """Raise :class:`SegmentBudgetExceeded` if :func:`estimate_segments` is above
    :data:`MAX_SEGMENTS`; the message names the horizon, the interval and the spin."""
    count = estimate_segments(spin=spin, big_k=big_k, iz=iz, schedule=schedule, t_end=t_end,
                              rectify_interval=rectify_interval)
    if not count <= MAX_SEGMENTS:
        if rectify_interval is None:
            per = (f"one nutation period each (2 pi / (K |spin|), K = {big_k:.3g}, spin "
                   f"{spin:.3g} rad/s at the epoch"
                   + (", changed by the axial torque)" if len(schedule) > 1
                      or any(float(v[2]) != 0.0 for _, v in schedule) else ")"))
        else:
            per = f"rectify_interval = {rectify_interval:g} s each"
        raise SegmentBudgetExceeded(
            f"propagation to {t_end:g} s would need about {count:.3g} segments ({per}), "
            f"more than the budget of {MAX_SEGMENTS}: shorten the times, lengthen "
            "rectify_interval, or check omega0 and torque")


def probe_of(duration: float, max_steps: int) -> tuple[float, int] | None:
    """The probe of a numerical integration over ``duration`` s with ``max_steps``: its
    first ``duration / PROBE_FRACTION`` s may take at most ``PROBE_MARGIN * max_steps /
    PROBE_FRACTION`` steps (at least 50), checked by the integration itself
    (:func:`attitude_predictor.core.dop853.integrate_segment`, which raises
    ``StepBudgetExceeded`` naming the estimate as soon as they do not suffice, or the
    integration fails inside them); None where the probe's budget would not be below the
    whole's."""
    probe_budget = max(PROBE_MARGIN * max_steps // PROBE_FRACTION, 50)
    if probe_budget >= max_steps or not duration > 0.0:
        return None
    return duration / PROBE_FRACTION, probe_budget
