"""Evaluation: a segment's series at times, as rates and unit quaternions (compiled loops).

:func:`evaluate`: times -> tau by Newton iteration from eq. (29) (stopped when the next
step, from the curvature of t(tau), would be below the tolerance: usually one step),
then the basis at tau (two complex exponentials per point, every other term by
multiplication), the coefficients combined over each output's own terms, and the paper
variables turned into rates and a unit quaternion (eqs. 5, 30). The points go in
blocks, every step a loop over a block's points that the compiler vectorises (cos and
sin included: :func:`kernels._sincos`); one point alone (a chained segment's end) goes
through :func:`evaluate_point`, the same operations without the loops (each per-point
formula one inlined helper that both use). Rows and plans:
:mod:`attitude_predictor.core.series.kernels`.
"""

from __future__ import annotations

import math

import numpy as np

from attitude_predictor.core.series.kernels import (
    _ASYMMETRY,
    _K,
    _SINCOS_LIMIT,
    _W,
    ROW_SPIN,
    ROW_STATE,
    ComplexArray,
    FloatArray,
    IntArray,
    _basis_sizes,
    _inline,
    _jit,
    _offsets,
    _sincos,
    _sincos_block,
)

__all__ = ["NEWTON_TOLERANCE", "evaluate", "evaluate_point", "point_work_size"]

# The Newton iteration stops when every step is below this fraction of max(1, |tau|).
NEWTON_TOLERANCE = 1e-15
# Points per block of the evaluation loops (their scratch rows stay in the L1 cache).
_BLOCK = 128
# Above this a Newton update's exp(i d) is computed directly, below by its Taylor series.
_TAYLOR_LIMIT = 2.0**-10


@_inline
def _power_up(pr: float, pi: float, er: float, ei: float) -> tuple[float, float]:
    """``(pr + i pi) (er + i ei)``: the next power of a unit exponential."""
    return pr * er - pi * ei, pr * ei + pi * er


@_inline
def _power_down(pr: float, pi: float, er: float, ei: float) -> tuple[float, float]:
    """``(pr + i pi) / (er + i ei)`` for ``|er + i ei| = 1``: the power below."""
    return pr * er + pi * ei, pi * er - pr * ei


@_inline
def _basis_term(power: float, er: float, ei: float, fr: float,
                fi: float) -> tuple[float, float]:
    """``tau**n exp(i a tau) exp(i b w tau)`` from ``tau**n``, ``exp(i a tau)`` and
    ``exp(i b w tau)``."""
    pr = power * er
    pi = power * ei
    return pr * fr - pi * fi, pr * fi + pi * fr


@_inline
def _curvature_term(n: int, f: int, lower_power: float, power: float, er: float,
                    ei: float) -> tuple[float, float]:
    """d/dtau ``tau**n e^(i f tau)`` = ``(n tau**(n-1) + i f tau**n) e^(i f tau)``."""
    return (n * lower_power * er - f * power * ei, n * lower_power * ei + f * power * er)


@_inline
def _newton_update(excess: float, slope: float, curvature: float, iteration: int,
                   previous: float, cos_x: float, sin_x: float,
                   tolerance: float) -> tuple[float, float, float, float, bool]:
    """One step of the time inversion (eq. 29 in iteration 0, then Newton on the
    truncated t(tau), eq. 28) from tau ``previous`` with ``exp(i previous)``: the new
    tau, its ``exp(i tau)`` (the old one turned by the step's Taylor series: error
    below 1e-28 where the step is at most 2**-10), the step and whether it has not
    converged (Newton's next step would be (T''/2T') step**2: converged when that, or
    this step, is below the tolerance; NaN is not converged)."""
    if iteration == 0:
        step = excess - (slope - 1.0) * excess
    else:
        step = excess / slope
    x = previous - step
    d = x - previous
    d2 = d * d
    rr = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0 - d2 * (1.0 / 720.0)))
    ri = d * (1.0 - d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0 - d2 / 5040.0)))
    following = 0.5 * curvature / slope * step * step
    unconverged = not (abs(step) <= tolerance or abs(following) <= tolerance)
    return x, cos_x * rr - sin_x * ri, cos_x * ri + sin_x * rr, d, unconverged


@_inline
def _block_powers(low: int, er: FloatArray, ei: FloatArray, out_re: FloatArray,
                  out_im: FloatArray, count: int) -> None:
    """Rows ``j`` of ``out``: ``(er + i ei)**(low + j)`` over ``count`` points (``|e| = 1``)."""
    zero = -low
    for i in range(count):
        out_re[zero, i] = 1.0
        out_im[zero, i] = 0.0
    for j in range(zero + 1, out_re.shape[0]):
        for i in range(count):
            out_re[j, i], out_im[j, i] = _power_up(out_re[j - 1, i], out_im[j - 1, i],
                                                   er[i], ei[i])
    for j in range(zero - 1, -1, -1):
        for i in range(count):
            out_re[j, i], out_im[j, i] = _power_down(out_re[j + 1, i], out_im[j + 1, i],
                                                     er[i], ei[i])


@_inline
def _tau_powers(x: FloatArray, out: FloatArray, count: int) -> None:
    for i in range(count):
        out[0, i] = 1.0
    for n in range(1, out.shape[0]):
        for i in range(count):
            out[n, i] = out[n - 1, i] * x[i]


@_jit
def evaluate(times: FloatArray, time_offset: float, angle_offset: float, angle_divisor: float,
             rows: ComplexArray, ints: IntArray, floats: FloatArray, out: FloatArray) -> None:
    """States of ``M`` segments (``rows``) at ``times - time_offset`` into ``out (M, N, 8)``.

    ``times`` is ``(1, N)`` (shared) or ``(M, N)``. Columns of ``out``: rates (3), unit
    quaternion (4; x, y, z, w), and ``angle_offset + tau / angle_divisor``. Points go in
    blocks of :data:`_BLOCK`, each step a loop over the block's points (vectorised); one
    point alone (a chained segment's end) goes through :func:`evaluate_point`, the same
    operations without the block's loops (their set-up is most of a one-point block).
    """
    if times.shape[1] == 1:
        work = np.empty(point_work_size(ints))
        for m in range(rows.shape[0]):
            evaluate_point(times[0 if times.shape[0] == 1 else m, 0], time_offset,
                           angle_offset, angle_divisor, rows[m], ints, floats, out[m, 0], work)
        return
    _evaluate_blocks(times, time_offset, angle_offset, angle_divisor, rows, ints, floats, out)


@_inline
def point_work_size(ints: IntArray) -> int:
    """Floats of scratch :func:`evaluate_point` needs for a plan (numba only)."""
    _, _, _, n_powers, n_e, n_f = _basis_sizes(ints)
    n_state: int = ints[1]
    return n_powers + 2 * n_e + 2 * n_f + 2 * n_state + 7


@_jit
def evaluate_point(time: float, time_offset: float, angle_offset: float,
                   angle_divisor: float, row: ComplexArray, ints: IntArray,
                   floats: FloatArray, out: FloatArray, work: FloatArray) -> None:
    """:func:`evaluate` of one segment's ``row`` ``(L,)`` at one time into ``out``
    ``(8,)``: the operations of a block of one point in :func:`_evaluate_blocks`, in the
    same order (the same numbers, tested), without the block's loops. ``work``: scratch
    of at least :func:`point_work_size` floats. (The row, not the rows and an index: one
    specialisation for every caller; each costs seconds to compile.)"""
    time_at, state_at, counts_at, support_at, _, _, _ = _offsets(ints)
    n_time, n_state, newton_iterations = ints[0], ints[1], ints[5]
    big_k, sqrt_k, w = floats[_K], math.sqrt(floats[_ASYMMETRY]), floats[_W]
    t_low, a_low, b_low, n_powers, n_e, n_f = _basis_sizes(ints)
    # work: tau powers, exp(i tau) powers (re, im), exp(i w tau) powers (re, im), the basis
    # (re, im), the sums
    e_re = n_powers
    e_im = e_re + n_e
    f_re = e_im + n_e
    f_im = f_re + n_f
    basis_re = f_im + n_f
    basis_im = basis_re + n_state
    sums = basis_im + n_state
    time_start = ROW_STATE + 4 * n_state
    spin = row[ROW_SPIN].real
    invert = False
    for k in range(n_time):
        invert = invert or row[time_start + k] != 0.0
    target = big_k * spin * (time - time_offset)
    x = target
    tolerance = NEWTON_TOLERANCE * max(1.0, abs(target))
    er, ei = _sincos_scalar(x)
    curvature = 0.0
    for iteration in range(newton_iterations + 1 if invert else 0):
        _point_powers(t_low, er, ei, work, e_re, e_im, n_e)
        _point_tau_powers(x, work, n_powers)
        big_t = 0.0
        slope = 0.0
        for k in range(n_time):
            n, a = ints[time_at + k], ints[time_at + n_time + k] - t_low
            c0 = row[time_start + k]
            c1 = row[time_start + n_time + k]
            vr = work[n] * work[e_re + a]
            vi = work[n] * work[e_im + a]
            big_t += c0.real * vr - c0.imag * vi
            slope += c1.real * vr - c1.imag * vi
        if iteration > 0:
            curvature = 0.0
            for k in range(n_time):
                n, f = ints[time_at + k], ints[time_at + n_time + k]
                lower, a = max(n - 1, 0), f - t_low
                c1 = row[time_start + n_time + k]
                gr, gi = _curvature_term(n, f, work[lower], work[n], work[e_re + a],
                                         work[e_im + a])
                curvature += c1.real * gr - c1.imag * gi
        x, er, ei, d, unconverged = _newton_update(big_t - target, slope, curvature,
                                                   iteration, x, er, ei, tolerance)
        if abs(d) > _TAYLOR_LIMIT:
            er, ei = _sincos_scalar(x)
        if iteration > 0 and not unconverged:
            break
    fr, fi = _sincos_scalar(w * x)
    _point_powers(a_low, er, ei, work, e_re, e_im, n_e)
    _point_powers(b_low, fr, fi, work, f_re, f_im, n_f)
    _point_tau_powers(x, work, n_powers)
    for k in range(n_state):
        n = ints[state_at + k]
        a = ints[state_at + n_state + k] - a_low
        b = ints[state_at + 2 * n_state + k] - b_low
        work[basis_re + k], work[basis_im + k] = _basis_term(
            work[n], work[e_re + a], work[e_im + a], work[f_re + b], work[f_im + b])
    for j in range(7):
        work[sums + j] = 0.0
    for o in range(4):  # u, z, rho, sigma over their own terms
        column = sums + 2 * o - (1 if o > 1 else 0)  # 0, 2, 3, 5
        for j in range(ints[counts_at + o]):
            k = ints[support_at + o * n_state + j]
            c = row[ROW_STATE + o * n_state + k]
            work[column] += c.real * work[basis_re + k] - c.imag * work[basis_im + k]
            if o != 1:
                work[column + 1] += c.real * work[basis_im + k] + c.imag * work[basis_re + k]
    _write_state(work[sums], work[sums + 1], work[sums + 2], work[sums + 3], work[sums + 4],
                 work[sums + 5], work[sums + 6], spin, sqrt_k, angle_offset + x / angle_divisor,
                 out)


@_inline
def _sincos_scalar(x: float) -> tuple[float, float]:
    """:func:`_sincos_block` of one value (libm beyond :data:`_SINCOS_LIMIT`)."""
    if abs(x) >= _SINCOS_LIMIT:
        return math.cos(x), math.sin(x)
    return _sincos(x)


@_inline
def _point_powers(low: int, er: float, ei: float, work: FloatArray, re_at: int, im_at: int,
                  count: int) -> None:
    """:func:`_block_powers` of one point: ``work[re_at + j] + i work[im_at + j] = (er + i
    ei)**(low + j)`` for ``j < count``."""
    zero = -low
    work[re_at + zero] = 1.0
    work[im_at + zero] = 0.0
    for j in range(zero + 1, count):
        work[re_at + j], work[im_at + j] = _power_up(work[re_at + j - 1], work[im_at + j - 1],
                                                     er, ei)
    for j in range(zero - 1, -1, -1):
        work[re_at + j], work[im_at + j] = _power_down(work[re_at + j + 1],
                                                       work[im_at + j + 1], er, ei)


@_inline
def _point_tau_powers(x: float, work: FloatArray, count: int) -> None:
    """``work[n] = x**n`` for ``n < count``."""
    work[0] = 1.0
    for n in range(1, count):
        work[n] = work[n - 1] * x


@_inline
def _write_state(u_re: float, u_im: float, z: float, alpha: float, beta: float, gamma: float,
                 delta: float, spin: float, sqrt_k: float, angle: float,
                 out: FloatArray) -> None:
    """The paper variables of a point to ``out`` ``(8,)``: rates (eq. 5), the unit
    quaternion (x, y, z, w) = (beta, gamma, delta, alpha) (rho = alpha + i beta, sigma =
    gamma + i delta, eq. 30) and the angle."""
    out[0] = spin * sqrt_k * u_re  # eq. (5)
    out[1] = spin * u_im / sqrt_k
    out[2] = spin * z
    scale = 1.0 / math.sqrt(beta**2 + gamma**2 + delta**2 + alpha**2)
    out[3] = beta * scale
    out[4] = gamma * scale
    out[5] = delta * scale
    out[6] = alpha * scale
    out[7] = angle


@_jit
def _evaluate_blocks(times: FloatArray, time_offset: float, angle_offset: float,
                     angle_divisor: float, rows: ComplexArray, ints: IntArray,
                     floats: FloatArray, out: FloatArray) -> None:
    """:func:`evaluate` in blocks of points (its docstring)."""
    time_at, state_at, counts_at, support_at, _, _, _ = _offsets(ints)
    n_time, n_state, newton_iterations = ints[0], ints[1], ints[5]
    big_k, sqrt_k, w = floats[_K], math.sqrt(floats[_ASYMMETRY]), floats[_W]
    t_low, a_low, b_low, n_powers, n_e, n_f = _basis_sizes(ints)
    block = max(1, min(_BLOCK, times.shape[1]))  # (scratch no larger than the points)
    work = np.empty((16 + n_powers + 2 * n_e + 2 * n_f + 2 * n_state, block))  # one allocation
    target, x, big_t, slope, curvature = work[0], work[1], work[2], work[3], work[4]
    er, ei = work[5], work[6]  # exp(i x)
    fr, fi = work[7], work[8]  # exp(i w x)
    sums = work[9:16]  # u (re, im), z, rho (re, im), sigma (re, im)
    curvature[:] = 0.0  # (read, unused, in iteration 0)
    row = 16
    powers = work[row: row + n_powers]
    row += n_powers
    e_re, e_im = work[row: row + n_e], work[row + n_e: row + 2 * n_e]
    row += 2 * n_e
    f_re, f_im = work[row: row + n_f], work[row + n_f: row + 2 * n_f]
    row += 2 * n_f
    basis_re, basis_im = work[row: row + n_state], work[row + n_state: row + 2 * n_state]
    time_start = ROW_STATE + 4 * n_state
    shared = times.shape[0] == 1
    for m in range(rows.shape[0]):
        spin = rows[m, ROW_SPIN].real
        rate = big_k * spin
        invert = False
        for k in range(n_time):
            invert = invert or rows[m, time_start + k] != 0.0
        source = 0 if shared else m
        for first in range(0, times.shape[1], block):
            count = min(block, times.shape[1] - first)
            largest = 1.0
            for i in range(count):
                target[i] = rate * (times[source, first + i] - time_offset)  # tau0 = K Omega t
                x[i] = target[i]
                largest = max(largest, abs(target[i]))
            # converged: every step below NEWTON_TOLERANCE of the block's largest tau (~tau0)
            tolerance = NEWTON_TOLERANCE * largest
            _sincos_block(x, 1.0, er, ei, count)
            # eq. (29) from tau0 (iteration 0), then Newton on the truncated t(tau), eq. (28)
            for iteration in range(newton_iterations + 1 if invert else 0):
                _block_powers(t_low, er, ei, e_re, e_im, count)
                _tau_powers(x, powers, count)
                for i in range(count):
                    big_t[i] = 0.0
                    slope[i] = 0.0
                for k in range(n_time):
                    n, a = ints[time_at + k], ints[time_at + n_time + k] - t_low
                    c0 = rows[m, time_start + k]
                    c1 = rows[m, time_start + n_time + k]
                    for i in range(count):
                        vr = powers[n, i] * e_re[a, i]
                        vi = powers[n, i] * e_im[a, i]
                        big_t[i] += c0.real * vr - c0.imag * vi
                        slope[i] += c1.real * vr - c1.imag * vi
                if iteration > 0:  # d slope / d tau, for the size of the next step
                    for i in range(count):
                        curvature[i] = 0.0
                    for k in range(n_time):
                        n, f = ints[time_at + k], ints[time_at + n_time + k]
                        lower, a = max(n - 1, 0), f - t_low
                        c1 = rows[m, time_start + n_time + k]
                        for i in range(count):
                            gr, gi = _curvature_term(n, f, powers[lower, i], powers[n, i],
                                                     e_re[a, i], e_im[a, i])
                            curvature[i] += c1.real * gr - c1.imag * gi
                unconverged = 0
                far = 0
                for i in range(count):  # (no branches, no float reductions: vectorised)
                    x[i], er[i], ei[i], d, open_step = _newton_update(
                        big_t[i] - target[i], slope[i], curvature[i], iteration, x[i], er[i],
                        ei[i], tolerance)
                    big_t[i] = d  # kept for the large steps below
                    unconverged += open_step
                    far += abs(d) > _TAYLOR_LIMIT
                if far:  # eq. (29) can move tau by more: exp(i x) afresh there, in
                    # one vectorised pass (fr, fi are free until after the inversion)
                    _sincos_block(x, 1.0, fr, fi, count)
                    for i in range(count):  # (selects, no branches: vectorised)
                        fresh = abs(big_t[i]) > _TAYLOR_LIMIT
                        er[i] = fr[i] if fresh else er[i]
                        ei[i] = fi[i] if fresh else ei[i]
                if iteration > 0 and unconverged == 0:
                    break
            _sincos_block(x, w, fr, fi, count)
            _block_powers(a_low, er, ei, e_re, e_im, count)
            _block_powers(b_low, fr, fi, f_re, f_im, count)
            _tau_powers(x, powers, count)
            for k in range(n_state):
                n = ints[state_at + k]
                a = ints[state_at + n_state + k] - a_low
                b = ints[state_at + 2 * n_state + k] - b_low
                for i in range(count):
                    basis_re[k, i], basis_im[k, i] = _basis_term(
                        powers[n, i], e_re[a, i], e_im[a, i], f_re[b, i], f_im[b, i])
            for j in range(7):
                for i in range(count):
                    sums[j, i] = 0.0
            for o in range(4):  # u, z, rho, sigma over their own terms
                column = 2 * o - (1 if o > 1 else 0)  # 0, 2, 3, 5
                for j in range(ints[counts_at + o]):
                    k = ints[support_at + o * n_state + j]
                    c = rows[m, ROW_STATE + o * n_state + k]
                    for i in range(count):
                        sums[column, i] += c.real * basis_re[k, i] - c.imag * basis_im[k, i]
                    if o != 1:
                        for i in range(count):
                            sums[column + 1, i] += (c.real * basis_im[k, i]
                                                    + c.imag * basis_re[k, i])
            for i in range(count):
                _write_state(sums[0, i], sums[1, i], sums[2, i], sums[3, i], sums[4, i],
                             sums[5, i], sums[6, i], spin, sqrt_k,
                             angle_offset + x[i] / angle_divisor, out[m, first + i])
