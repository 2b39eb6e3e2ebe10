"""The chained perturbation solution of one constant-torque piece, in one compiled call.

Inside a piece of constant torque the solution restarts ("rectifies", Sec. 2.2) from its
own predicted state every ``interval`` seconds (NaN: one nutation period of the
segment's spin rate, eq. 3). :func:`run` does every segment of a piece in machine code:
rectification (:func:`kernels.rectify`), the validity measures (eq. 17, and the axial
spin change of eqs. 11, 20) and rule (:func:`~attitude_predictor.core.validity.
segment_is_valid`), the evaluation at the piece's output times and at the segment's
end, and the truncation-error estimate. It stops at the piece's end, at the last output
time, at a segment that is not valid (the caller integrates it numerically) or when its
segment log is full.

The estimate at a point is the distance between the propagated state and the state of
a *companion chain*: the solution of higher order (rates two orders up, attitude one)
restarted at the same segment boundaries from its **own** states, not from the
propagated ones. The difference of two chains holds what a per-segment comparison does
not see: the rates' error feeding the attitude (a restart from rates off by ``d_omega``
turns the attitude at ``|d_omega|`` rad per second; the axial torque's spin change,
neglected at ``rate_order=0``, does this on every segment) and the growth over chained
segments. Two orders up in the rates because without axial torque the odd orders
vanish (eqs. 19-21), so one order up can be the same solution. Where the companion
cannot be rectified (and after a numerical segment, :func:`numerical_segment`) it
restarts from the propagated state, carrying the estimate it had reached.

``state`` ``(8,)``: rates (3), quaternion (4; x, y, z, w) and spin angle at ``progress[0]``
(the start time), paper frame; ``progress`` ``(5,)``: start time, first output row not
yet written, status (:data:`STOPPED_AT_LIMIT`, ...), and the ``eps`` and axial measure
of a segment found invalid. ``log`` ``(S, 4)``: start, end, eps, axial of each segment
done. ``estimate`` ``(N, 2)`` (rates rad/s, attitude rad); ``companion``
``(COMPANION_SIZE,)``: the companion chain's rates (3) and quaternion (4) at the start
time, the estimate it carries from earlier restarts (2) and the estimate reached at the
start time (2).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core.quaternion import rotation_angle
from attitude_predictor.core.series import kernels
from attitude_predictor.core.validity import segment_is_valid

__all__ = ["COMPANION_SIZE", "DONE", "INVALID", "LOG_FULL", "STOPPED_AT_LIMIT",
           "numerical_segment", "run"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
IntArray = NDArray[np.int64]

STOPPED_AT_LIMIT, INVALID, LOG_FULL, DONE = 0, 1, 2, 3
_K, _IZ = 0, 6
COMPANION_SIZE = 11
_OFFSET, _LAST = 7, 9  # in companion


@kernels._inline
def _restart(companion: FloatArray, state: FloatArray) -> None:
    """The companion continues from the propagated ``state``, carrying its estimate."""
    for j in range(7):
        companion[j] = state[j]
    companion[_OFFSET], companion[_OFFSET + 1] = companion[_LAST], companion[_LAST + 1]


@kernels._jit
def numerical_segment(companion: FloatArray, state: FloatArray, out: FloatArray) -> None:
    """After a numerical segment ending in ``state``: its rows ``out`` ``(n, 2)`` keep the
    estimate of the segment's start (the reference adds only ~rtol), and the companion
    restarts from ``state``."""
    for i in range(out.shape[0]):
        out[i, 0], out[i, 1] = companion[_LAST], companion[_LAST + 1]
    _restart(companion, state)


@kernels._jit
def run(t: FloatArray, t_end: float, limit: float, interval: float, eps_max: float,
        min_k: float, eps_samples: int, torque: FloatArray, ints: IntArray,
        floats: FloatArray, values: ComplexArray, h_ints: IntArray, h_floats: FloatArray,
        h_values: ComplexArray, estimate_on: bool, state: FloatArray, progress: FloatArray,
        paper: FloatArray, estimate: FloatArray, companion: FloatArray,
        log: FloatArray) -> int:
    """Segments of one piece (module docstring); returns the number logged."""
    n = t.shape[0]
    big_k, iz = floats[_K], floats[_IZ]
    start, lower = progress[0], int(progress[1])
    n_time, n_state = ints[0], ints[1]
    row = np.empty((1, kernels.ROW_STATE + 4 * n_state + 2 * n_time), dtype=np.complex128)
    h_row = np.empty((1, kernels.ROW_STATE + 4 * h_ints[1] + 2 * h_ints[0]),
                     dtype=np.complex128)
    finite = np.empty(1, dtype=np.bool_)
    largest = np.empty(1)
    w3, q4, t3 = np.empty((1, 3)), np.empty((1, 4)), np.empty((1, 3))
    hw3, hq4 = np.empty((1, 3)), np.empty((1, 4))
    for j in range(3):
        t3[0, j] = torque[j]
    count = 0
    while True:
        if count == log.shape[0]:
            progress[2] = LOG_FULL
            break
        if not (state[2] > 0.0 and big_k >= min_k):
            progress[2], progress[3], progress[4] = INVALID, math.inf, math.inf
            break
        for j in range(3):
            w3[0, j] = state[j]
        for j in range(4):
            q4[0, j] = state[3 + j]
        kernels.rectify(w3, q4, t3, ints, floats, values, row, finite)
        spin = row[0, kernels.ROW_SPIN].real
        step = 2.0 * math.pi / (big_k * spin) if math.isnan(interval) else interval
        stop = min(start + step, limit)
        tau_end = big_k * spin * (stop - start)
        kernels.max_zeroth_order_transverse(min(tau_end, 2.0 * math.pi), eps_samples, row,
                                            floats, largest)
        eps = largest[0] / spin
        axial = abs(torque[2]) * (stop - start) / (iz * spin)
        if not segment_is_valid(eps, axial, big_k, eps_max, finite[0]):
            progress[2], progress[3], progress[4] = INVALID, eps, axial
            break
        final = stop >= t_end
        upper = n if final else int(np.searchsorted(t, stop, side="left"))
        count_rows = upper - lower
        times = np.empty((1, count_rows + 1))
        for i in range(count_rows):
            times[0, i] = t[lower + i]
        times[0, count_rows] = stop
        out = np.empty((1, count_rows + 1, 8))
        kernels.evaluate(times, start, state[7], big_k, row, ints, floats, out)
        for i in range(count_rows):
            for j in range(8):
                paper[lower + i, j] = out[0, i, j]
        if estimate_on:
            usable = companion[2] > 0.0
            for j in range(7):
                usable = usable and math.isfinite(companion[j])
            if not usable:
                _restart(companion, state)
            for attempt in range(2):
                for j in range(3):
                    hw3[0, j] = companion[j]
                for j in range(4):
                    hq4[0, j] = companion[3 + j]
                kernels.rectify(hw3, hq4, t3, h_ints, h_floats, h_values, h_row, finite)
                if finite[0] or attempt == 1:
                    break
                _restart(companion, state)
            high = np.empty((1, count_rows + 1, 8))
            kernels.evaluate(times, start, 0.0, 1.0, h_row, h_ints, h_floats, high)
            for i in range(count_rows + 1):
                dr = math.sqrt((high[0, i, 0] - out[0, i, 0]) ** 2
                               + (high[0, i, 1] - out[0, i, 1]) ** 2
                               + (high[0, i, 2] - out[0, i, 2]) ** 2)
                da = rotation_angle(high[0, i, 3], high[0, i, 4], high[0, i, 5],
                                    high[0, i, 6], out[0, i, 3], out[0, i, 4], out[0, i, 5],
                                    out[0, i, 6])
                dr += companion[_OFFSET]
                da += companion[_OFFSET + 1]
                if i < count_rows:
                    estimate[lower + i, 0] = dr
                    estimate[lower + i, 1] = da
                else:
                    companion[_LAST], companion[_LAST + 1] = dr, da
            for j in range(7):
                companion[j] = high[0, count_rows, j]
        log[count, 0], log[count, 1], log[count, 2], log[count, 3] = start, stop, eps, axial
        count += 1
        if not final:
            for j in range(8):
                state[j] = out[0, count_rows, j]
        start, lower = stop, upper
        if final:
            progress[2] = DONE
            break
        if start >= limit:
            progress[2] = STOPPED_AT_LIMIT
            break
    progress[0], progress[1] = start, lower
    return count
