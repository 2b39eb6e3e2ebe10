"""Compiled adaptive integrator: Dormand-Prince 8(5,3) on Euler's equations.

The numerical propagator of the hot path (fallback segments, ``method="numerical"``):
the same method, step control and dense output as SciPy's ``DOP853`` (Hairer,
Norsett and Wanner, Sec. II.10: order 8, the blended 5th/3rd-order error estimate,
initial step selection, step factor 0.9 err^(-1/8) clipped to [0.2, 10], 7th-order
dense output from three extra stages), compiled with numba on the scalar right-hand
side of :mod:`attitude_predictor.core.dynamics`. States are rates (3), quaternion (4)
and the rate integral (3), as in :mod:`attitude_predictor.core.reference`, whose SciPy
solver stays the independent check of this one in the tests.

:func:`integrate_segment` and :func:`integrate` have the signatures and results of
:func:`reference.integrate_segment` and :func:`reference.integrate`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np
from numba.extending import register_jitable
from numpy.typing import NDArray

from attitude_predictor.core import dop853_coefficients as coef
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.dynamics import angular_acceleration, quaternion_rate
from attitude_predictor.core.reference import (
    DEFAULT_ATOL,
    DEFAULT_MAX_STEPS,
    DEFAULT_RTOL,
    SegmentSolution,
    StepBudgetExceeded,
)

__all__ = ["dense_value", "integrate", "integrate_segment"]

FloatArray = NDArray[np.float64]

_A = np.ascontiguousarray(coef.A)
_B = np.ascontiguousarray(coef.B)
_C = np.ascontiguousarray(coef.C)
_D = np.ascontiguousarray(coef.D)
_E3 = np.ascontiguousarray(coef.E3)
_E5 = np.ascontiguousarray(coef.E5)
_STAGES = coef.N_STAGES
_EXTENDED = coef.N_STAGES_EXTENDED
_POWER = coef.INTERPOLATOR_POWER
_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 10.0
_EXPONENT = -1.0 / 8.0  # -1 / (error estimator order 7 + 1)
_N = 10  # rates, quaternion, rate integral

OK, BUDGET, TOO_SMALL, PROBE, NOT_UNIT = 0, 1, 2, 3, 4  # status of _run


@numba.njit(cache=True, error_model="numpy")
def _rhs(tensor: FloatArray, inverse: FloatArray, torque: FloatArray, y: FloatArray,
         out: FloatArray) -> None:
    wx, wy, wz = y[0], y[1], y[2]
    out[0], out[1], out[2] = angular_acceleration(tensor, inverse, torque[0], torque[1],
                                                  torque[2], wx, wy, wz)
    out[3], out[4], out[5], out[6] = quaternion_rate(y[3], y[4], y[5], y[6], wx, wy, wz)
    out[7], out[8], out[9] = wx, wy, wz


@numba.njit(cache=True, error_model="numpy")
def _rms(x: FloatArray, scale: FloatArray) -> float:
    total = 0.0
    for j in range(_N):
        v = x[j] / scale[j]
        total += v * v
    return math.sqrt(total / _N)


@numba.njit(cache=True, error_model="numpy")  # IEEE: inf/NaN, no ZeroDivisionError
def _run(tensor: FloatArray, inverse: FloatArray, torque: FloatArray, y0: FloatArray,
         duration: float, times: FloatArray, rtol: float, atol: float, max_steps: int,
         probe_time: float, probe_steps: int, out: FloatArray, end: FloatArray
         ) -> tuple[int, int]:
    """Integrate from ``y0`` over [0, duration]; ``out[i]`` the state at ``times[i]``
    (sorted, within [0, duration]), ``end`` the final state, their quaternions scaled to
    unit norm. Returns (status, steps): :data:`BUDGET` past ``max_steps``,
    :data:`PROBE` where the first ``probe_time`` s need more than ``probe_steps`` or
    fail (the work budget's probe, :func:`attitude_predictor.core.budget.probe_of`),
    :data:`TOO_SMALL` where the step falls below the spacing of the numbers after them,
    :data:`NOT_UNIT` where a reported quaternion has a zero or non-finite norm."""
    n = times.shape[0]
    for i in range(n):
        out[i, :] = y0
    end[:] = y0
    if not duration > 0.0:
        return _unit_quaternions(out, end), 0
    k = np.empty((_EXTENDED, _N))
    y = y0.copy()
    y_new = np.empty(_N)
    work = np.empty(_N)
    scale = np.empty(_N)
    f_new = np.empty(_N)
    _rhs(tensor, inverse, torque, y, k[0])
    # initial step (Hairer et al., II.4; as SciPy's select_initial_step, order 7)
    for j in range(_N):
        scale[j] = atol + abs(y[j]) * rtol
    d0 = _rms(y, scale)
    d1 = _rms(k[0], scale)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, duration)
    for j in range(_N):
        work[j] = y[j] + h0 * k[0, j]
    _rhs(tensor, inverse, torque, work, f_new)
    for j in range(_N):
        work[j] = f_new[j] - k[0, j]
    d2 = _rms(work, scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    h_abs = min(100.0 * h0, h1, duration)
    t = 0.0
    steps = 0
    i = 0
    while i < n and times[i] <= 0.0:
        i += 1
    while t < duration:
        if steps >= max_steps:
            return BUDGET, steps
        if steps >= probe_steps and t < probe_time:
            return PROBE, steps
        min_step = 10.0 * (np.nextafter(t, np.inf) - t)
        if h_abs < min_step:
            h_abs = min_step
        rejected = False
        while True:
            if not h_abs >= min_step:  # (NaN too: a state that overflowed)
                # (inside the probe's window: the probe's failure, which says more)
                return (PROBE if t < probe_time else TOO_SMALL), steps
            t_new = t + h_abs
            if t_new > duration:
                t_new = duration
            h = t_new - t
            h_abs = abs(h)
            for s in range(1, _STAGES):  # stages 1..11 (stage 0 is f(t, y))
                for j in range(_N):
                    acc = 0.0
                    for m in range(s):
                        acc += _A[s, m] * k[m, j]
                    work[j] = y[j] + h * acc
                _rhs(tensor, inverse, torque, work, k[s])
            for j in range(_N):
                acc = 0.0
                for m in range(_STAGES):
                    acc += _B[m] * k[m, j]
                y_new[j] = y[j] + h * acc
            _rhs(tensor, inverse, torque, y_new, k[_STAGES])
            # error norm: the 5th-order estimate blended with the 3rd (SciPy's DOP853)
            e5 = 0.0
            e3 = 0.0
            for j in range(_N):
                sc = atol + max(abs(y[j]), abs(y_new[j])) * rtol
                a5 = 0.0
                a3 = 0.0
                for m in range(_STAGES + 1):
                    a5 += _E5[m] * k[m, j]
                    a3 += _E3[m] * k[m, j]
                a5 /= sc
                a3 /= sc
                e5 += a5 * a5
                e3 += a3 * a3
            if e5 == 0.0 and e3 == 0.0:
                error = 0.0
            else:
                error = h_abs * e5 / math.sqrt((e5 + 0.01 * e3) * _N)
            if error < 1.0:
                factor = _MAX_FACTOR if error == 0.0 else min(
                    _MAX_FACTOR, _SAFETY * error ** _EXPONENT)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                break
            h_abs *= (max(_MIN_FACTOR, _SAFETY * error ** _EXPONENT) if error == error
                      else _MIN_FACTOR)  # NaN error: shrink, then fail as too small
            rejected = True
        steps += 1
        if i < n and times[i] <= t_new:
            _dense(tensor, inverse, torque, k, y, y_new, t, h, times, i, out, work)
            while i < n and times[i] <= t_new:
                i += 1
        y[:] = y_new
        k[0, :] = k[_STAGES]
        t = t_new
    for r in range(i, n):
        out[r, :] = y
    end[:] = y
    return _unit_quaternions(out, end), steps


@numba.njit(cache=True, error_model="numpy")
def _unit_quaternions(out: FloatArray, end: FloatArray) -> int:
    """Scale the quaternions (columns 3..6) of ``out``'s rows and of ``end`` to unit
    norm, as :func:`quaternion.normalize`; :data:`NOT_UNIT` if a norm is zero or not
    finite, else :data:`OK`."""
    status = OK
    for r in range(out.shape[0] + 1):
        row = end if r == out.shape[0] else out[r]
        norm = math.sqrt(row[3] * row[3] + row[4] * row[4] + row[5] * row[5]
                         + row[6] * row[6])
        if not (math.isfinite(norm) and norm != 0.0):
            status = NOT_UNIT
        for j in range(3, 7):
            row[j] = row[j] / norm
    return status


@numba.njit(cache=True, error_model="numpy")
def _dense(tensor: FloatArray, inverse: FloatArray, torque: FloatArray, k: FloatArray,
           y_old: FloatArray, y_new: FloatArray, t_old: float, h: float, times: FloatArray,
           first: int, out: FloatArray, work: FloatArray) -> None:
    """The 7th-order dense output of the step [t_old, t_old + h] at ``times[first:]``
    up to t_old + h (``k`` holds stages 0..12; stages 13..15 are added)."""
    for s in range(_STAGES + 1, _EXTENDED):
        for j in range(_N):
            acc = 0.0
            for m in range(s):
                acc += _A[s, m] * k[m, j]
            work[j] = y_old[j] + h * acc
        _rhs(tensor, inverse, torque, work, k[s])
    f = np.empty((_POWER, _N))
    for j in range(_N):
        dy = y_new[j] - y_old[j]
        f[0, j] = dy
        f[1, j] = h * k[0, j] - dy
        f[2, j] = 2.0 * dy - h * (k[_STAGES, j] + k[0, j])
        for r in range(_POWER - 3):
            acc = 0.0
            for m in range(_EXTENDED):
                acc += _D[r, m] * k[m, j]
            f[3 + r, j] = h * acc
    t_new = t_old + h
    i = first
    n = times.shape[0]
    while i < n and times[i] <= t_new:
        x = (times[i] - t_old) / h
        for j in range(_N):
            out[i, j] = dense_value(f, x, j) + y_old[j]
        i += 1


@register_jitable
def dense_value(f: FloatArray, x: float, j: int) -> float:  # pragma: no cover (compiled)
    """The dense-output polynomial of component ``j`` at ``x`` = (t - t_old) / h in [0, 1]
    (its coefficients ``f`` ``(INTERPOLATOR_POWER, n)``, as scipy's DOP853 lays them
    out): the increment over ``y_old``."""
    v = 0.0
    for r in range(_POWER):
        v += f[_POWER - 1 - r, j]
        v *= x if r % 2 == 0 else 1.0 - x
    return v


def _solution(states: FloatArray, end: FloatArray, steps: int) -> SegmentSolution:
    """The result of unit-quaternion ``states`` ``(N, 10)`` and ``end`` ``(10,)``."""
    return SegmentSolution(
        omega=states[:, :3].copy(), quaternion=states[:, 3:7].copy(),
        rate_integral=states[:, 7:].copy(), end_omega=end[:3].copy(),
        end_quaternion=end[3:7].copy(), end_rate_integral=end[7:].copy(), steps=steps)


def _segment(tensor: FloatArray, inverse: FloatArray, y0: FloatArray, torque: FloatArray,
             duration: float, times: FloatArray, rtol: float, atol: float,
             max_steps: int, probe: tuple[float, int] | None = None
             ) -> tuple[FloatArray, FloatArray, int]:
    out = np.empty((len(times), _N))
    end = np.empty(_N)
    probe_time, probe_steps = (-1.0, max_steps) if probe is None else probe
    status, steps = _run(tensor, inverse, torque, y0, float(duration), times, float(rtol),
                         float(atol), int(max_steps), float(probe_time), int(probe_steps),
                         out, end)
    if status == BUDGET:
        raise StepBudgetExceeded(
            f"numerical propagation needed more than {max_steps} steps for {duration:g} s")
    if status == PROBE:
        raise StepBudgetExceeded(
            f"numerical propagation over {duration:g} s would need more than "
            f"{max_steps} steps: its first {probe_time:g} s already need more than "
            f"{probe_steps} (|omega| {float(np.linalg.norm(y0[:3])):.3g} rad/s, |torque| "
            f"{float(np.linalg.norm(torque)):.3g} N m); check omega0, torque, inertia "
            "and the times")
    if status == TOO_SMALL:
        raise StepBudgetExceeded("numerical propagation failed: required step size is "
                                 "less than spacing between numbers")
    if status == NOT_UNIT:
        raise quat.QuaternionError("cannot normalise a zero or non-finite quaternion")
    return out, end, steps


def integrate_segment(
    tensor: FloatArray,
    omega0: FloatArray,
    q0: FloatArray,
    torque: FloatArray,
    duration: float,
    times: FloatArray,
    *,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    max_steps: int = DEFAULT_MAX_STEPS,
    probe: tuple[float, int] | None = None,
    inverse: FloatArray | None = None,
) -> SegmentSolution:
    """Integrate one constant-torque segment of length ``duration`` from its start
    (as :func:`reference.integrate_segment`, compiled).

    ``times`` (sorted, within [0, duration]) are where the state is reported, from the
    dense output. Raises :class:`StepBudgetExceeded` past ``max_steps``, or at once where
    the first ``probe[0]`` s need more than ``probe[1]`` steps
    (:func:`attitude_predictor.core.budget.probe_of`). ``inverse``: ``tensor``'s inverse,
    if the caller keeps it.
    """
    tensor = np.ascontiguousarray(tensor, dtype=np.float64)
    y0 = np.concatenate([np.asarray(omega0, dtype=np.float64),
                         np.asarray(q0, dtype=np.float64), np.zeros(3)])
    out, end, steps = _segment(
        tensor, np.asarray(np.linalg.inv(tensor) if inverse is None else inverse,
                           dtype=np.float64), y0,
        np.ascontiguousarray(torque, dtype=np.float64), duration,
        np.ascontiguousarray(times, dtype=np.float64), rtol, atol, max_steps, probe)
    return _solution(out, end, steps)


def integrate(
    tensor: FloatArray,
    omega0: FloatArray,
    q0: FloatArray,
    schedule: Sequence[tuple[float, FloatArray]],
    times: FloatArray,
    *,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    max_steps: int = DEFAULT_MAX_STEPS,
    probe: tuple[float, int] | None = None,
    inverse: FloatArray | None = None,
) -> SegmentSolution:
    """Integrate a piecewise-constant torque schedule, restarting at every switch (as
    :func:`reference.integrate`, compiled; ``max_steps`` is the budget of the call;
    ``probe`` and ``inverse`` as :func:`integrate_segment`'s, the probe in the first
    piece)."""
    times = np.ascontiguousarray(times, dtype=np.float64)
    tensor = np.ascontiguousarray(tensor, dtype=np.float64)
    inverse = np.asarray(np.linalg.inv(tensor) if inverse is None else inverse,
                         dtype=np.float64)
    n = len(times)
    states = np.empty((n, _N))
    y = np.concatenate([np.asarray(omega0, dtype=np.float64),
                        np.asarray(q0, dtype=np.float64), np.zeros(3)])
    integral = np.zeros(3)
    end_time = float(times[-1]) if n else 0.0
    budget = max_steps
    start = 0.0
    for index, (_, torque) in enumerate(schedule):
        stop = schedule[index + 1][0] if index + 1 < len(schedule) else end_time
        stop = min(max(stop, start), end_time)
        final = stop >= end_time
        lower = int(np.searchsorted(times, start, side="left"))
        upper = int(np.searchsorted(times, stop, side="right" if final else "left"))
        out, end, steps = _segment(tensor, inverse, y, np.ascontiguousarray(
            torque, dtype=np.float64), stop - start, times[lower:upper] - start, rtol, atol,
            budget, probe if index == 0 else None)
        budget -= steps
        states[lower:upper, :7] = out[:, :7]
        states[lower:upper, 7:] = integral + out[:, 7:]
        y = np.concatenate([end[:7], np.zeros(3)])
        integral = integral + end[7:]
        start = stop
        if final:
            break
    y[7:] = integral
    return _solution(states, y, max_steps - budget)
