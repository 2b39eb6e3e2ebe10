"""The variational equations of Euler's equations and of the attitude error, defined once.

About a nominal solution ``w(t)`` of Euler's equations (eq. 2), ``I w' = T - w x I w``,
a rate error ``dw`` and a body-frame attitude error ``dtheta``
(``q_true = q (x) Exp(dtheta)``) obey to first order::

    dw'     = A(w) dw + I^-1 dT,       A(w) = I^-1 ([I w]x - [w]x I)
    dtheta' = -[w]x dtheta + dw

(the first: eq. 2 differentiated; the second: ``e = q^-1 (x) q_true`` with the
kinematics of eq. 33 on both sides, ``e' = 1/2 (e (x) w_true - w (x) e)``, to first
order in ``e = (dtheta / 2, 1)``; test_variational.py checks both against finite
differences of the full equations). ``dT`` is a torque error (body frame).

* :func:`rate_jacobian`, :func:`error_matrix`, :func:`parameter_sensitivities`: the
  Jacobians, used by the filter's covariance prediction
  (:mod:`attitude_predictor.core.online.filter`) and by :func:`linear_response`;
* :func:`linear_response`: the forecast covariance's linearised part
  (:mod:`attitude_predictor.core.covariance`): the responses of ``(dw, dtheta)`` and of
  the spin angle to a set of input columns (initial rate errors, torque errors of each
  schedule entry), integrated along the nominal in one compiled call.

**Integration.** The nominal rates and the columns are one state, integrated by the
8th-order Dormand-Prince formula (the coefficients of
:mod:`attitude_predictor.core.dop853_coefficients`) with its 7th-order dense output at
the output times; steps end at every torque switch (the forcing is piecewise constant).
The step comes from the formula's error on an oscillation ``y' = i omega y``: per step
``|R(i z) - e^(i z)| <= C z^9`` with ``z = omega h`` and ``C = STEP_ERROR_CONSTANT``
(8.5e-8, measured on the tableau for ``z`` up to ``MAX_STEP_PHASE`` = 3,
test_variational.py), a phase error of ``C z^8`` per radian. Each step is
``h = STEP_PHASE / omega`` with ``omega`` the fastest body-frame frequency of the
deviations at the step's start, ``|w| (1 + K)`` (the spin, at which the body frame turns
an attitude error, plus the nutation, eq. 3), and ``STEP_PHASE`` set for
``PHASE_TOLERANCE`` = 5e-7 per radian (1.25): a column's relative error is at most
``5e-7`` times the phase ``omega T`` of the horizon (5e-5 at 100 rad, e.g. 50 s at
1.5 rad/s; 1e-3 at 2000 rad), the covariance's twice that; measured 3e-8 over 54 rad
against the numerical reference (test_covariance.py). The step sequence depends only on
the nominal and the schedule, not on the output times: a forecast and a state at one of
its times get the same covariance there, to rounding.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numba.extending import register_jitable
from numpy.typing import NDArray

from attitude_predictor.core import dop853_coefficients as coef
from attitude_predictor.core.dop853 import dense_value
from attitude_predictor.core.dynamics import angular_acceleration

__all__ = [
    "MAX_STEP_PHASE",
    "PHASE_TOLERANCE",
    "STEP_ERROR_CONSTANT",
    "STEP_PHASE",
    "acceleration",
    "error_matrix",
    "linear_response",
    "parameter_sensitivities",
    "rate_jacobian",
    "skew_matrix",
]

FloatArray = NDArray[np.float64]

# C of |R(iz) - e^(iz)| <= C z^9 for the DOP853 tableau: measured 6.7e-8 at z <= 1, rising
# to 8.2e-8 at z = 3 (test_variational.py)
STEP_ERROR_CONSTANT = 8.5e-8
PHASE_TOLERANCE = 5e-7  # a column's relative error per radian of the fastest frequency
MAX_STEP_PHASE = 3.0  # largest omega h (where the bound C z^9 holds)
STEP_PHASE = min(MAX_STEP_PHASE, (PHASE_TOLERANCE / STEP_ERROR_CONSTANT) ** 0.125)
_SLOWEST = 1e-3  # rad/s: the frequency a step is sized for when the body barely turns

_A = np.ascontiguousarray(coef.A)
_B = np.ascontiguousarray(coef.B)
_D = np.ascontiguousarray(coef.D)
_STAGES = coef.N_STAGES
_EXTENDED = coef.N_STAGES_EXTENDED
_POWER = coef.INTERPOLATOR_POWER
_ROWS = 7  # per column: dw (3), dtheta (3), spin angle (1)


@register_jitable(inline="always")
def rate_jacobian(tensor: Any, inverse: Any, wx: float, wy: float, wz: float,
                  out: Any) -> None:  # pragma: no cover (compiled)
    """``A(w) = I^-1 ([I w]x - [w]x I)`` (module docstring: eq. 2 differentiated) into
    ``out`` ``(3, 3)``."""
    hx = tensor[0, 0] * wx + tensor[0, 1] * wy + tensor[0, 2] * wz
    hy = tensor[1, 0] * wx + tensor[1, 1] * wy + tensor[1, 2] * wz
    hz = tensor[2, 0] * wx + tensor[2, 1] * wy + tensor[2, 2] * wz
    for j in range(3):
        # column j of [h]x - [w]x I: h x e_j - w x (I e_j)
        cx, cy, cz = tensor[0, j], tensor[1, j], tensor[2, j]
        ex = 1.0 if j == 0 else 0.0
        ey = 1.0 if j == 1 else 0.0
        ez = 1.0 if j == 2 else 0.0
        m0 = (hy * ez - hz * ey) - (wy * cz - wz * cy)
        m1 = (hz * ex - hx * ez) - (wz * cx - wx * cz)
        m2 = (hx * ey - hy * ex) - (wx * cy - wy * cx)
        for i in range(3):
            out[i, j] = inverse[i, 0] * m0 + inverse[i, 1] * m1 + inverse[i, 2] * m2


@numba.njit(cache=True, nogil=True)
def acceleration(w: FloatArray, torque: FloatArray, tensor: FloatArray,
                 inverse: FloatArray) -> FloatArray:  # pragma: no cover (compiled)
    """Eq. (2) :func:`~attitude_predictor.core.dynamics.angular_acceleration` as an
    array."""
    out = np.empty(3)
    out[0], out[1], out[2] = angular_acceleration(tensor, inverse, torque[0], torque[1],
                                                  torque[2], w[0], w[1], w[2])
    return out


@numba.njit(cache=True, nogil=True)
def skew_matrix(v: FloatArray) -> FloatArray:  # pragma: no cover (compiled)
    """``[v]x`` ``(3, 3)``."""
    m = np.zeros((3, 3))
    m[0, 1], m[0, 2], m[1, 2] = -v[2], v[1], -v[0]
    m[1, 0], m[2, 0], m[2, 1] = v[2], -v[1], v[0]
    return m


@numba.njit(cache=True, nogil=True)
def error_matrix(w: FloatArray, n: int, tensor: FloatArray,
                 inverse: FloatArray) -> FloatArray:  # pragma: no cover (compiled)
    """``F`` ``(n, n)`` of the error state ``(dw, dtheta[, ...])`` at rates ``w``: the
    module docstring's equations (further states constant)."""
    f = np.zeros((n, n))
    a = np.empty((3, 3))
    rate_jacobian(tensor, inverse, w[0], w[1], w[2], a)
    f[:3, :3] = a
    for i in range(3):
        f[3 + i, i] = 1.0
    f[3:6, 3:6] = -skew_matrix(w)
    return f


@numba.njit(cache=True, nogil=True)
def parameter_sensitivities(w: FloatArray, torque: FloatArray, tensor: FloatArray,
                            inverse: FloatArray, axes: FloatArray, inertia_sigma: FloatArray,
                            magnitude_sigma: float, direction_size: float,
                            direction: FloatArray) -> FloatArray:  # pragma: no cover
    """``d omega' / d p`` ``(3, 6)`` per 1-sigma of the three principal moments (kg m^2,
    along ``axes``), the torque magnitude (relative) and its two direction components
    (``direction_size`` times the unit vectors ``direction`` ``(2, 3)``; zero columns
    where the 1-sigma is 0): eq. 2 differentiated."""
    g = np.zeros((3, 6))
    if np.any(inertia_sigma > 0.0):
        acc = acceleration(w, torque, tensor, inverse)
        for k in range(3):
            a = axes[:, k].copy()
            d = inertia_sigma[k] * np.outer(a, a)
            g[:, k] = -(inverse @ (d @ acc + np.cross(w, d @ w)))
    if magnitude_sigma > 0.0:
        g[:, 3] = inverse @ (magnitude_sigma * torque)
    if direction_size > 0.0:
        for k in range(2):
            g[:, 4 + k] = inverse @ (direction_size * direction[k])
    return g


@register_jitable(inline="always")
def _rhs(y: Any, out: Any, torque: Any, tensor: Any, inverse: Any, spin_axis: Any,
         forcing: Any, active: Any, a: Any) -> None:  # pragma: no cover (compiled)
    """The derivative of :func:`linear_response`'s state ``y``: the nominal rates (eq. 2)
    and per column ``(dw, dtheta, spin angle)`` (module docstring; the spin angle's
    error grows as ``spin_axis . dw``); ``active[j]``: column ``j``'s forcing is on."""
    wx, wy, wz = y[0], y[1], y[2]
    out[0], out[1], out[2] = angular_acceleration(tensor, inverse, torque[0], torque[1],
                                                  torque[2], wx, wy, wz)
    rate_jacobian(tensor, inverse, wx, wy, wz, a)
    sx, sy, sz = spin_axis[0], spin_axis[1], spin_axis[2]
    for j in range(forcing.shape[0]):
        b = 3 + _ROWS * j
        dx, dy, dz = y[b], y[b + 1], y[b + 2]
        tx, ty, tz = y[b + 3], y[b + 4], y[b + 5]
        out[b] = a[0, 0] * dx + a[0, 1] * dy + a[0, 2] * dz
        out[b + 1] = a[1, 0] * dx + a[1, 1] * dy + a[1, 2] * dz
        out[b + 2] = a[2, 0] * dx + a[2, 1] * dy + a[2, 2] * dz
        if active[j]:
            out[b] += forcing[j, 0]
            out[b + 1] += forcing[j, 1]
            out[b + 2] += forcing[j, 2]
        # -w x dtheta + dw
        out[b + 3] = (ty * wz - tz * wy) + dx
        out[b + 4] = (tz * wx - tx * wz) + dy
        out[b + 5] = (tx * wy - ty * wx) + dz
        out[b + 6] = sx * dx + sy * dy + sz * dz


@register_jitable
def _stage_state(s: int, y: Any, k: Any, h: float, work: Any,
                 n: int) -> None:  # pragma: no cover (compiled)
    """``work[:n]`` = the state at which stage ``s`` is evaluated: ``y + h sum_r A[s, r]
    k[r]``."""
    for q in range(n):
        work[q] = 0.0
    for r in range(s):
        coefficient = _A[s, r]
        if coefficient != 0.0:
            for q in range(n):
                work[q] += coefficient * k[r, q]
    for q in range(n):
        work[q] = y[q] + h * work[q]


@numba.njit(cache=True, nogil=True)
def _output(y: Any, i: int, columns: int, covariances: Any,
            extra: Any) -> None:  # pragma: no cover (compiled)
    """Adds the columns' outer products at output ``i`` (rates, attitude) and their
    spin-angle variance and rate-variance trace (``extra[0, i]``, ``extra[1, i]``)."""
    phase = rate = 0.0
    for j in range(columns):
        b = 3 + _ROWS * j
        for r in range(3):
            for c in range(3):
                covariances[0, i, r, c] += y[b + r] * y[b + c]
                covariances[1, i, r, c] += y[b + 3 + r] * y[b + 3 + c]
            rate += y[b + r] * y[b + r]
        phase += y[b + 6] * y[b + 6]
    extra[0, i] += phase
    extra[1, i] += rate


@numba.njit(cache=True, nogil=True)
def linear_response(times: FloatArray, starts: FloatArray, torques: FloatArray,
                    tensor: FloatArray, inverse: FloatArray, axes: FloatArray,
                    ratios: FloatArray, spin_axis: FloatArray,
                    omega0: FloatArray, initial: FloatArray, forcing: FloatArray,
                    pieces: Any, covariances: FloatArray,
                    extra: FloatArray) -> float:  # pragma: no cover (compiled)
    """The linearised responses of ``c`` input columns along the nominal from rates
    ``omega0`` at t = 0 under the schedule (``starts`` ``(P,)``, from 0, ascending;
    ``torques`` ``(P, 3)`` body frame), at the output ``times`` (ascending, >= 0).

    Column ``j`` starts from ``initial[j]`` ``(7,)`` (``dw``, ``dtheta``, spin angle) and
    is forced by ``forcing[j]`` ``(3,)`` (``I^-1 dT``, rad/s^2) while the schedule piece
    ``pieces[j]`` is in effect (-1: never). Adds to ``covariances`` ``(2, N, 3, 3)`` the
    sums of the columns' outer products (rates, attitude) and to ``extra`` ``(2, N)``
    the spin angle's variance and the rate covariance's trace of this part.

    The body: ``tensor``, ``inverse``, its principal ``axes`` (columns) and ``ratios``
    ``(3,)`` the nutation ratio ``K`` (eq. 3) of a spin about each; ``spin_axis`` the
    nominal's (body frame). Each step is ``STEP_PHASE / (|w| (1 + K))``, ``K`` that of the
    spin axis, ``|w|`` at the step's start (module docstring). Returns that ``K``."""
    best, big_k = -1.0, 0.0
    for j in range(3):
        along = abs(spin_axis[0] * axes[0, j] + spin_axis[1] * axes[1, j]
                    + spin_axis[2] * axes[2, j])
        if along > best:
            best, big_k = along, ratios[j]
    c = forcing.shape[0]
    n = 3 + _ROWS * c
    y = np.empty(n)
    y[0], y[1], y[2] = omega0[0], omega0[1], omega0[2]
    for j in range(c):
        for r in range(_ROWS):
            y[3 + _ROWS * j + r] = initial[j, r]
    count = times.shape[0]
    i = 0
    while i < count and times[i] <= 0.0:
        _output(y, i, c, covariances, extra)
        i += 1
    if i == count:
        return big_k
    k = np.empty((_EXTENDED, n))
    work = np.empty(n)
    y_new = np.empty(n)
    f = np.empty((_POWER, n))
    a = np.empty((3, 3))
    active = np.zeros(c, dtype=np.bool_)
    end = times[count - 1]
    piece_count = starts.shape[0]
    for p in range(piece_count):
        left = starts[p]
        if i == count or left >= end:
            break
        # steps from the piece's start, the last one cut at the next switch, until the
        # outputs are done: the step sequence does not depend on the outputs
        right = math.inf if p + 1 == piece_count else starts[p + 1]
        for j in range(c):
            active[j] = pieces[j] == p
        torque = torques[p]
        _rhs(y, k[0], torque, tensor, inverse, spin_axis, forcing, active, a)
        t = left
        while i < count and t < right:
            rate = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2])
            h = STEP_PHASE / (max(rate, _SLOWEST) * (1.0 + big_k))
            if t + h >= right:
                h = right - t
                t_new = right
            else:
                t_new = t + h
            for s in range(1, _STAGES):
                _stage_state(s, y, k, h, work, n)
                _rhs(work, k[s], torque, tensor, inverse, spin_axis, forcing, active, a)
            for q in range(n):
                work[q] = 0.0
            for r in range(_STAGES):
                coefficient = _B[r]
                if coefficient != 0.0:
                    for q in range(n):
                        work[q] += coefficient * k[r, q]
            for q in range(n):
                y_new[q] = y[q] + h * work[q]
            _rhs(y_new, k[_STAGES], torque, tensor, inverse, spin_axis, forcing, active, a)
            if i < count and times[i] <= t_new:
                # the 7th-order dense output (dop853._dense's formulas)
                for s in range(_STAGES + 1, _EXTENDED):
                    _stage_state(s, y, k, h, work, n)
                    _rhs(work, k[s], torque, tensor, inverse, spin_axis, forcing, active, a)
                for q in range(n):
                    dy = y_new[q] - y[q]
                    f[0, q] = dy
                    f[1, q] = h * k[0, q] - dy
                    f[2, q] = 2.0 * dy - h * (k[_STAGES, q] + k[0, q])
                for r in range(_POWER - 3):
                    for q in range(n):
                        f[3 + r, q] = 0.0
                    for s in range(_EXTENDED):
                        coefficient = h * _D[r, s]
                        if coefficient != 0.0:
                            for q in range(n):
                                f[3 + r, q] += coefficient * k[s, q]
                while i < count and times[i] <= t_new:
                    x = (times[i] - t) / h
                    for q in range(n):
                        work[q] = dense_value(f, x, q) + y[q]
                    _output(work, i, c, covariances, extra)
                    i += 1
            for q in range(n):
                y[q] = y_new[q]
                k[0, q] = k[_STAGES, q]
            t = t_new
    while i < count:  # (rounding at the end)
        _output(y, i, c, covariances, extra)
        i += 1
    return big_k
