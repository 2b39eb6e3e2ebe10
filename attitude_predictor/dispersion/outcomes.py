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

import numba
import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core import dynamics
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.dynamics import nutation_period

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
    ``spin_axis_body`` ``(n, 3)``; ``inertia`` ``(n, 3)`` moments or ``(n, 3, 3)``. The
    outcomes over the grid come from one compiled pass per sample (:func:`_over_grid`);
    a sample with NaN states has NaN outcomes (no crossing: NaN)."""
    n = omega.shape[0]
    tensors = (np.einsum("ni,ij->nij", inertia, np.eye(3)) if inertia.ndim == 2
               else inertia)
    low, high = (None, None) if limit is None else limit
    out = np.empty((n, 6))
    _over_grid(np.ascontiguousarray(times, dtype=np.float64), int(window_index),
               np.ascontiguousarray(omega, dtype=np.float64),
               np.ascontiguousarray(tensors, dtype=np.float64),
               np.ascontiguousarray(spin_axis_body, dtype=np.float64),
               nutation_ratio(moments, spin_index), limit is not None,
               -math.inf if low is None else float(low),
               math.inf if high is None else float(high), out)
    axis_end = quat.rotate(quaternion[:, -1], spin_axis_body)
    if nominal_axis_inertial is None:
        drift = np.zeros(n)
    else:
        drift = np.arctan2(_cross_norm(axis_end, nominal_axis_inertial),
                           axis_end @ nominal_axis_inertial)
    return {
        "spin_rate_end_rad_s": out[:, 0].copy(),
        "spin_rate_min_rad_s": out[:, 1].copy(),
        "spin_change_rad_s": out[:, 2].copy(),
        "nutation_angle_end_rad": out[:, 3].copy(),
        "nutation_angle_max_rad": out[:, 4].copy(),
        "spin_axis_drift_rad": np.asarray(drift, dtype=np.float64),
        "limit_crossing_time_s": out[:, 5].copy(),
    }


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _over_grid(times: FloatArray, window_index: int, omega: FloatArray, inertia: FloatArray,
               axis: FloatArray, big_k: FloatArray, limited: bool, low: float, high: float,
               out: FloatArray) -> None:  # pragma: no cover (compiled)
    """Per sample ``i`` into ``out[i]``: the spin rate ``omega . s`` at the end and its
    minimum; the spin change (the trapezoid of the spin rate over the window's last
    nutation period, ``2 pi / (K |spin rate at the end|)`` (eq. 3), over its length,
    minus the first spin rate; the whole window when it is shorter than the period); the
    nutation angle ``atan2(|H x s|, H . s)`` (``H = I omega``) at the end and its
    maximum; the first time the spin rate leaves ``[low, high]`` (linear between grid
    points; the first time if it starts outside; NaN if it never does, or not
    ``limited``). NaN states propagate as numpy's reductions do."""
    m = times.shape[0]
    duration = times[m - 1]
    spins = np.empty(m)  # the sample's spin rate at each grid time
    for i in range(omega.shape[0]):
        sx, sy, sz = axis[i, 0], axis[i, 1], axis[i, 2]
        lowest = math.inf
        top_across, top_along, broken = 0.0, 1.0, False
        crossing = math.nan
        across, along = 0.0, 1.0
        for k in range(m):
            wx, wy, wz = omega[i, k, 0], omega[i, k, 1], omega[i, k, 2]
            spin = wx * sx + wy * sy + wz * sz
            spins[k] = spin
            if spin < lowest or spin != spin:  # (a NaN stays)
                lowest = spin
            hx = inertia[i, 0, 0] * wx + inertia[i, 0, 1] * wy + inertia[i, 0, 2] * wz
            hy = inertia[i, 1, 0] * wx + inertia[i, 1, 1] * wy + inertia[i, 1, 2] * wz
            hz = inertia[i, 2, 0] * wx + inertia[i, 2, 1] * wy + inertia[i, 2, 2] * wz
            cx = hy * sz - hz * sy
            cy = hz * sx - hx * sz
            cz = hx * sy - hy * sx
            across = math.sqrt(cx * cx + cy * cy + cz * cz)
            along = hx * sx + hy * sy + hz * sz
            # the largest angle atan2(across, along), in [0, pi], found without the arc
            # tangents: it is above the largest so far where sin(difference) > 0
            if across * top_along - along * top_across > 0.0 or k == 0:
                top_across, top_along = across, along
            broken = broken or across != across or along != along
            if limited and crossing != crossing and (spin < low or spin > high):
                if k == 0:
                    crossing = times[0]
                else:
                    previous = spins[k - 1]
                    bound = low if spin < low else high
                    fraction = ((bound - previous) / (spin - previous) if spin != previous
                                else 1.0)
                    crossing = times[k - 1] + fraction * (times[k] - times[k - 1])
        spin = spins[m - 1]
        # the window's mean over the last period: its cumulative trapezoid, read at the
        # period's start (linear between grid points, as np.interp)
        period = nutation_period(big_k[i], abs(spin))
        start = duration - period  # clipped to [times[window_index], duration]
        if start < times[window_index]:
            start = times[window_index]
        if start > duration:
            start = duration
        length = duration - start
        cumulative = 0.0
        at_start = cumulative if m - 1 == window_index else math.nan
        for k in range(window_index, m - 1):
            step = 0.5 * (spins[k + 1] + spins[k]) * (times[k + 1] - times[k])
            if times[k] <= start < times[k + 1] or (k == m - 2 and start >= times[k + 1]):
                if start == times[k + 1]:
                    at_start = cumulative + step
                else:
                    at_start = ((cumulative + step) - cumulative) / (times[k + 1] - times[k]) * (
                        start - times[k]) + cumulative
            cumulative += step
        mean = (cumulative - at_start) / length if length > 0 else spin
        out[i, 0] = spin
        out[i, 1] = lowest
        out[i, 2] = mean - spins[0]
        out[i, 3] = math.atan2(across, along)
        out[i, 4] = math.nan if broken else math.atan2(top_across, top_along)
        out[i, 5] = crossing


def _cross_norm(a: FloatArray, b: FloatArray) -> FloatArray:
    """``|a x b|`` over the last axis (broadcast), component by component as ``np.cross``
    forms them, without its temporaries."""
    x = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    y = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    z = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return np.asarray(np.sqrt(x * x + y * y + z * z), dtype=np.float64)
