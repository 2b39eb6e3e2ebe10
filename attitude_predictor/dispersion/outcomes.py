"""Per-sample outcomes of a dispersion run, from states on a shared time grid.

* ``spin_rate_end_rad_s``, ``spin_rate_min_rad_s``: the spin rate ``omega . s`` (``s``
  the sample's principal spin axis, body frame, pointing so that the initial spin rate
  is positive) at the end, and its minimum over the grid.
* ``spin_change_rad_s``: as ``attitude-predictor paper`` defines it, the mean spin rate
  over the last nutation period of the scenario minus the initial spin rate. The period
  is the sample's own, ``2 pi / (K |spin rate at the end|)`` (eq. 3); the mean is the
  trapezoidal integral of the spin rate over it on a dense window of the grid
  (:data:`WINDOW_POINTS` points over 1.25 nominal periods), divided by its length; a
  scenario shorter than a period takes the whole run.
* ``nutation_angle_end_rad``, ``nutation_angle_max_rad``: the angle between the angular
  momentum ``I omega`` and the spin axis (body frame), at the end and its maximum.
* ``spin_axis_drift_rad``: at the end, the angle between the sample's spin axis in the
  inertial frame and the nominal run's.
* ``limit_crossing_time_s``: first time the spin rate leaves ``[min, max]`` of the
  scenario's ``spin_rate_limit`` (linear interpolation on the grid; 0 if it starts
  outside); NaN if it never does or there is no limit.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core import dynamics
from attitude_predictor.core import quaternion as quat

__all__ = ["OUTCOMES", "WINDOW_POINTS", "compute_outcomes", "nutation_ratio", "output_times"]

FloatArray = NDArray[np.float64]

OUTCOMES = (
    "spin_rate_end_rad_s",
    "spin_rate_min_rad_s",
    "spin_change_rad_s",
    "nutation_angle_end_rad",
    "nutation_angle_max_rad",
    "spin_axis_drift_rad",
    "limit_crossing_time_s",
)
WINDOW_POINTS = 129
_POINTS_PER_PERIOD = 16
_MIN_POINTS = 201
_MAX_POINTS = 20_001


def nutation_ratio(moments: FloatArray, spin_index: int) -> FloatArray:
    """``K`` of eq. (3) per sample: sqrt(|(Iz - Ix)(Iz - Iy)| / (Ix Iy)), ``(n,)``."""
    m = np.atleast_2d(moments)
    others = np.delete(m, spin_index, axis=1)
    return np.asarray(dynamics.nutation_ratio(others[:, 0], others[:, 1], m[:, spin_index]),
                      dtype=np.float64)


def output_times(duration: float, period: float) -> tuple[FloatArray, int]:
    """The shared grid: uniform over [0, duration] (16 points per nominal nutation
    period, 201 .. 20,001 points) joined with a dense window over the last 1.25 periods;
    returns the grid and the index where the window starts."""
    count = int(min(max(_MIN_POINTS, math.ceil(duration / period * _POINTS_PER_PERIOD) + 1),
                    _MAX_POINTS))
    window_start = max(duration - 1.25 * period, 0.0)
    coarse = np.linspace(0.0, duration, count)
    coarse = coarse[coarse < window_start]
    window = np.linspace(window_start, duration, WINDOW_POINTS)
    return np.concatenate([coarse, window]), len(coarse)


def compute_outcomes(*, times: FloatArray, window_index: int, omega: FloatArray,
                     quaternion: FloatArray, inertia: FloatArray, moments: FloatArray,
                     spin_axis_body: FloatArray, spin_index: int,
                     nominal_axis_inertial: FloatArray | None,
                     limit: tuple[float | None, float | None] | None
                     ) -> dict[str, FloatArray]:
    """Outcomes ``(n,)`` from ``omega`` ``(n, M, 3)`` and ``quaternion`` ``(n, M, 4)``;
    ``spin_axis_body`` ``(n, 3)``; ``inertia`` ``(n, 3)`` moments or ``(n, 3, 3)``."""
    n = omega.shape[0]
    spin = np.einsum("nmk,nk->nm", omega, spin_axis_body)
    duration = float(times[-1])
    period = dynamics.nutation_period(nutation_ratio(moments, spin_index), np.abs(spin[:, -1]))
    w_t = times[window_index:]
    w_s = spin[:, window_index:]
    cumulative = np.concatenate([np.zeros((n, 1)), np.cumsum(
        0.5 * (w_s[:, 1:] + w_s[:, :-1]) * np.diff(w_t), axis=1)], axis=1)
    start = np.clip(duration - period, w_t[0], duration)
    at_start = _interp_rows(start, w_t, cumulative)
    length = duration - start
    mean = np.where(length > 0, (cumulative[:, -1] - at_start) / np.where(length > 0, length,
                                                                          1.0), spin[:, -1])
    if inertia.ndim == 2:
        momentum = omega * inertia[:, None, :]
    else:
        momentum = np.einsum("nij,nmj->nmi", inertia, omega)
    along = np.einsum("nmk,nk->nm", momentum, spin_axis_body)
    across = _cross_norm(momentum, spin_axis_body[:, None, :])
    nutation = np.arctan2(across, along)
    axis_end = quat.rotate(quaternion[:, -1], spin_axis_body)
    if nominal_axis_inertial is None:
        drift = np.zeros(n)
    else:
        drift = np.arctan2(_cross_norm(axis_end, nominal_axis_inertial),
                           axis_end @ nominal_axis_inertial)
    return {
        "spin_rate_end_rad_s": spin[:, -1].copy(),
        "spin_rate_min_rad_s": spin.min(axis=1),
        "spin_change_rad_s": mean - spin[:, 0],
        "nutation_angle_end_rad": nutation[:, -1].copy(),
        "nutation_angle_max_rad": nutation.max(axis=1),
        "spin_axis_drift_rad": np.asarray(drift, dtype=np.float64),
        "limit_crossing_time_s": _crossing(times, spin, limit),
    }


def _cross_norm(a: FloatArray, b: FloatArray) -> FloatArray:
    """``|a x b|`` over the last axis (broadcast), component by component as ``np.cross``
    forms them, without its temporaries."""
    x = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    y = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    z = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return np.asarray(np.sqrt(x * x + y * y + z * z), dtype=np.float64)


def _interp_rows(x: FloatArray, xp: FloatArray, fp: FloatArray) -> FloatArray:
    """``np.interp(x[i], xp, fp[i])`` for every row ``i`` at once (``xp`` increasing,
    ``x`` within ``[xp[0], xp[-1]]``)."""
    j = np.clip(np.searchsorted(xp, x, side="right") - 1, 0, len(xp) - 2)
    rows = np.arange(len(x))
    left, right = fp[rows, j], fp[rows, j + 1]
    slope = (right - left) / (xp[j + 1] - xp[j])
    return np.asarray(np.where(x == xp[j + 1], right, slope * (x - xp[j]) + left),
                      dtype=np.float64)


def _crossing(times: FloatArray, spin: FloatArray,
              limit: tuple[float | None, float | None] | None) -> FloatArray:
    n = spin.shape[0]
    out = np.full(n, np.nan)
    if limit is None:
        return out
    low, high = limit
    outside = np.zeros(spin.shape, dtype=np.bool_)
    if low is not None:
        outside |= spin < low
    if high is not None:
        outside |= spin > high
    for i in np.flatnonzero(outside.any(axis=1)):
        k = int(np.argmax(outside[i]))
        if k == 0:
            out[i] = times[0]
            continue
        bound = low if (low is not None and spin[i, k] < low) else high
        assert bound is not None
        s0, s1 = spin[i, k - 1], spin[i, k]
        fraction = (bound - s0) / (s1 - s0) if s1 != s0 else 1.0
        out[i] = times[k - 1] + fraction * (times[k] - times[k - 1])
    return out
