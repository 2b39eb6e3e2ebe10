"""The chained perturbation solution of one constant-torque piece, in one compiled call.

Inside a piece of constant torque the solution restarts ("rectifies", Sec. 2.2) from its
own predicted state every ``interval`` seconds (NaN: one nutation period of the
segment's spin rate, eq. 3). :func:`run` does every segment of a piece in machine code:
rectification (:func:`rectification.rectify`), the validity measures (eq. 17, and the axial
spin change of eqs. 11, 20) and rule (:func:`~attitude_predictor.core.validity.
segment_is_valid`), the evaluation at the piece's output times and at the segment's
end, and the truncation-error estimate. It stops at the piece's end, at the last output
time, at a segment that is not valid (the caller integrates it numerically) or when its
segment log is full. The torque is constant in a piece, so every segment is rectified
through the matrices with that torque put in (:func:`rectification.contract`, made once
per piece, or given: ``tables``, :func:`tables_size`;
:func:`rectification.rectify_contracted`): every path (one call, the general path, the
batch) gives the same numbers, whichever of them made the tables.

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

The companion is evaluated at a segment's first and last output rows, at its end, and
between them at the rows at least ``2 pi / (COMPANION_NODES (1 + 2 w))`` apart in tau
(``w = 1 / 2K``): eight points per period of the fastest motion of the difference, the
nutation (1 in tau) and the body's turn (``Omega t = 2 w tau``). At the rows between,
the differences (rates, and the attitude's ``p^-1 (x) q``) are the cubic through the four
nearest points, and their distances are taken from them. On a grid no denser than that,
every row is such a point.

``state`` ``(8,)``: rates (3), quaternion (4; x, y, z, w) and spin angle at ``progress[0]``
(the start time), paper frame; ``progress`` ``(PROGRESS_SIZE,)``: start time, first
output row not yet written, status (:data:`STOPPED_AT_LIMIT`, ...), the ``eps`` and
axial measure of a segment found invalid. ``log`` ``(S, 4)``: start, end, eps, axial
of each segment done. ``estimate`` ``(N, 2)`` (rates rad/s, attitude rad); ``companion``
``(COMPANION_SIZE,)``: the companion chain's rates (3) and quaternion (4) at the start
time, the estimate it carries from earlier restarts (2) and the estimate reached at the
start time (2).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core.budget import MAX_SEGMENTS, piece_segments
from attitude_predictor.core.dynamics import nutation_period
from attitude_predictor.core.quaternion import angle_of, product
from attitude_predictor.core.series import evaluation, kernels, rectification
from attitude_predictor.core.validity import segment_is_valid

__all__ = ["BLOCK_COLUMNS", "CHECKED_INPUTS_SIZE", "COMPANION_SIZE", "DONE", "INPUTS_SIZE",
           "INVALID", "LOG_FULL", "NOT_NORMALISED", "OVER_BUDGET", "PROGRESS_SIZE",
           "STOPPED_AT_LIMIT", "UNCHECKED", "block_views", "checked_forecast", "forecast",
           "make_tables", "numerical_segment", "run", "run_schedule", "tables_size"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
IntArray = NDArray[np.int64]

STOPPED_AT_LIMIT, INVALID, LOG_FULL, DONE = 0, 1, 2, 3
OVER_BUDGET, NOT_NORMALISED = -2, -1  # of forecast
UNCHECKED = -3  # of checked_forecast
_K, _W, _IZ = 0, 2, 6
# The companion chain is evaluated at no more than this many points per period of the
# fastest motion of the difference it measures: 2 pi / (1 + 2 w) in tau (nutation, 1, and
# the body's turn, Omega t = 2 w tau; w = 1 / 2K); between them the differences are
# interpolated (module docstring)
COMPANION_NODES = 8
# A segment whose tau reaches this is validated on the grid of a whole nutation period,
# [0, 2 pi]: its end time's rounding (``(start + step) - start``, relative ~1e-16
# start / step) leaves tau a little below 2 pi in most segments of a long chain (83 of
# 117 in one), and the grid was made again for each (65 sines and cosines, 0.16 us)
_WHOLE_PERIOD = 2.0 * math.pi * (1.0 - 1e-9)
COMPANION_SIZE = 11
PROGRESS_SIZE = 5
_OFFSET, _LAST = 7, 9  # in companion


@kernels._inline
def _restart(companion: FloatArray, state: FloatArray) -> None:
    """The companion continues from the propagated ``state``, carrying its estimate."""
    for j in range(7):
        companion[j] = state[j]
    companion[_OFFSET], companion[_OFFSET + 1] = companion[_LAST], companion[_LAST + 1]


@kernels._inline
def _distances(difference: FloatArray) -> tuple[float, float]:
    """The rates' distance (rad/s) and the rotation angle (rad, as
    :func:`quaternion.rotation_angle`) of a difference row (rates 3, ``p^-1 (x) q`` 4)."""
    dr = math.sqrt(difference[0] ** 2 + difference[1] ** 2 + difference[2] ** 2)
    return dr, angle_of(difference[3], difference[4], difference[5], difference[6])


@kernels._inline
def _estimate_row(difference: FloatArray, companion: FloatArray, out: FloatArray) -> None:
    """``out`` ``(2,)``: the estimate at a row, its difference's distances
    (:func:`_distances`) plus what the companion carries from earlier restarts."""
    dr, da = _distances(difference)
    out[0] = dr + companion[_OFFSET]
    out[1] = da + companion[_OFFSET + 1]


@kernels._inline
def _stencil(nodes_x: FloatArray, k: int, count: int, stencil: IntArray,
             inverse: FloatArray) -> int:
    """The nodes of the cubic between points ``k - 1`` and ``k`` of ``count`` (ascending
    ``nodes_x``): the four nearest, of equal ones the first, into ``stencil``, and the
    reciprocals of their Lagrange denominators into ``inverse``; returns their number."""
    size = min(count, 4)
    first = min(max(k - 2, 0), count - size)
    nodes = 0
    for c in range(first, first + size):
        if nodes == 0 or nodes_x[c] != nodes_x[stencil[nodes - 1]]:
            stencil[nodes] = c
            nodes += 1
    for p in range(nodes):
        denominator = 1.0
        for q in range(nodes):
            if q != p:
                denominator *= nodes_x[stencil[p]] - nodes_x[stencil[q]]
        inverse[p] = 1.0 / denominator
    return nodes


@kernels._inline
def _cubic(x: float, nodes_x: FloatArray, values: FloatArray, stencil: IntArray,
           inverse: FloatArray, out: FloatArray) -> None:
    """``out``: the cubic through the rows ``stencil[:4]`` of ``values`` (at ``nodes_x``;
    ``inverse``: :func:`_stencil`'s), at ``x`` (the usual stencil, written out)."""
    s0, s1, s2, s3 = stencil[0], stencil[1], stencil[2], stencil[3]
    d0, d1 = x - nodes_x[s0], x - nodes_x[s1]
    d2, d3 = x - nodes_x[s2], x - nodes_x[s3]
    w0, w1 = inverse[0] * (d1 * d2 * d3), inverse[1] * (d0 * d2 * d3)
    w2, w3 = inverse[2] * (d0 * d1 * d3), inverse[3] * (d0 * d1 * d2)
    for j in range(7):
        out[j] = (w0 * values[s0, j] + w1 * values[s1, j] + w2 * values[s2, j]
                  + w3 * values[s3, j])


@kernels._inline
def _lagrange(x: float, nodes_x: FloatArray, values: FloatArray, stencil: IntArray,
              inverse: FloatArray, nodes: int, offsets: FloatArray,
              out: FloatArray) -> None:
    """``out``: the Lagrange polynomial through the rows ``stencil[:nodes]`` of ``values``
    (at ``nodes_x``; ``inverse``: :func:`_stencil`'s), at ``x``."""
    for p in range(nodes):
        offsets[p] = x - nodes_x[stencil[p]]
    for j in range(7):
        out[j] = 0.0
    for p in range(nodes):
        weight = inverse[p]
        for q in range(nodes):
            if q != p:
                weight *= offsets[q]
        for j in range(7):
            out[j] += weight * values[stencil[p], j]


@kernels._inline
def tables_size(ints: IntArray, h_ints: IntArray, estimate_on: bool) -> int:
    """Complex numbers of a piece's contracted tables (:func:`make_tables`): the plan's,
    then the companion's when the estimate is on (also callable from Python)."""
    size: int = rectification.contracted_size(ints)
    if estimate_on:
        size += rectification.contracted_size(h_ints)
    return size


@kernels._jit
def make_tables(torque: FloatArray, ints: IntArray, floats: FloatArray,
                values: ComplexArray, h_ints: IntArray, h_floats: FloatArray,
                h_values: ComplexArray, estimate_on: bool, tables: ComplexArray) -> None:
    """The rectification's matrices with the constant paper-frame ``torque`` ``(3,)`` put
    in (:func:`rectification.contract`), for the plan and (estimate on) the companion's,
    into ``tables`` (:func:`tables_size`): what :func:`run` rectifies a piece through.
    (Costs about one full rectification; each rectification through them then about
    0.65x of a full one at orders 2/2 and 0.55x at the estimate's 4/3, measured.)"""
    low = rectification.contracted_size(ints)
    scratch = np.empty(max(rectification.rectify_scratch_size(ints),
                           rectification.rectify_scratch_size(h_ints) if estimate_on else 0),
                       dtype=np.complex128)
    rectification.contract(torque, ints, floats, values, tables[:low], scratch)
    if estimate_on:
        rectification.contract(torque, h_ints, h_floats, h_values,
                               tables[low: low + rectification.contracted_size(h_ints)],
                               scratch)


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
        h_values: ComplexArray, estimate_on: bool, tables: ComplexArray, tables_made: bool,
        state: FloatArray, progress: FloatArray, paper: FloatArray, estimate: FloatArray,
        companion: FloatArray, log: FloatArray) -> int:
    """Segments of one piece (module docstring); returns the number logged. ``tables``
    (:func:`tables_size`): the piece's contracted matrices (:func:`make_tables` of
    ``torque``) if ``tables_made``, else made into it here."""
    n = t.shape[0]
    big_k, iz = floats[_K], floats[_IZ]
    start, lower = progress[0], int(progress[1])
    n_time, n_state = ints[0], ints[1]
    row = np.empty((1, kernels.ROW_STATE + 4 * n_state + 2 * n_time), dtype=np.complex128)
    h_row = np.empty((1, kernels.ROW_STATE + 4 * h_ints[1] + 2 * h_ints[0]),
                     dtype=np.complex128)
    finite = np.empty(1, dtype=np.bool_)
    # the validity grid's exp(i s tau), made again only where its end changes (every full
    # segment has the same)
    grid_re, grid_im = np.empty(eps_samples), np.empty(eps_samples)
    grid_values, grid_end = np.empty(eps_samples), math.nan
    w3, q4, t3 = np.empty((1, 3)), np.empty((1, 4)), np.empty((1, 3))
    hw3, hq4 = np.empty((1, 3)), np.empty((1, 4))
    # one segment's times and states, at most every output row and the segment's end
    times_space, out_space = np.empty(n + 1), np.empty(8 * (n + 1))
    high_space = np.empty(8 * (n + 1) if estimate_on else 0)
    h_times_space = np.empty(n + 1 if estimate_on else 0)
    difference = np.empty((n + 1 if estimate_on else 0, 7))
    between, offsets, inverse = np.empty(7), np.empty(4), np.empty(4)
    stencil = np.empty(4, dtype=np.int64)
    pick_space = np.empty(n + 1 if estimate_on else 0, dtype=np.int64)
    # a segment with no output row (long chains) is evaluated at its end alone
    point_work = np.empty(max(evaluation.point_work_size(ints),
                              evaluation.point_work_size(h_ints) if estimate_on else 0))
    monomials = np.empty(max(rectification.rectify_scratch_size(ints),
                             rectification.rectify_scratch_size(h_ints) if estimate_on else 0),
                         dtype=np.complex128)
    if not tables_made:
        make_tables(torque, ints, floats, values, h_ints, h_floats, h_values, estimate_on,
                    tables)
    low = rectification.contracted_size(ints)
    low_table = tables[:low]
    high_table = tables[low: tables_size(ints, h_ints, estimate_on)]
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
        rectification.rectify_contracted(w3, q4, t3, ints, floats, low_table, row, finite,
                                         monomials)
        spin = row[0, kernels.ROW_SPIN].real
        step = nutation_period(big_k, spin) if math.isnan(interval) else interval
        stop = min(start + step, limit)
        tau_end = big_k * spin * (stop - start)
        tau_max = min(tau_end, 2.0 * math.pi)
        if tau_max >= _WHOLE_PERIOD:  # (off 2 pi by the rounding of the segment's end only)
            tau_max = 2.0 * math.pi
        if tau_max != grid_end:
            kernels.transverse_grid(tau_max, eps_samples, floats, grid_re, grid_im)
            grid_end = tau_max
        # eq. (17): kernels.max_zeroth_order_transverse's numbers
        eps = kernels.largest_transverse(row, 0, floats, grid_re, grid_im, grid_values,
                                         eps_samples) / spin
        axial = abs(torque[2]) * (stop - start) / (iz * spin)
        if not segment_is_valid(eps, axial, big_k, eps_max, finite[0]):
            progress[2], progress[3], progress[4] = INVALID, eps, axial
            break
        final = stop >= t_end
        upper = n if final else int(np.searchsorted(t, stop, side="left"))
        count_rows = upper - lower
        times = times_space[: count_rows + 1].reshape(1, count_rows + 1)
        for i in range(count_rows):
            times[0, i] = t[lower + i]
        times[0, count_rows] = stop
        out = out_space[: 8 * (count_rows + 1)].reshape(1, count_rows + 1, 8)
        if count_rows == 0:
            evaluation.evaluate_point(stop, start, state[7], big_k, row[0], ints, floats,
                                      out[0, 0], point_work)
        else:
            evaluation.evaluate(times, start, state[7], big_k, row, ints, floats, out)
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
                rectification.rectify_contracted(hw3, hq4, t3, h_ints, h_floats, high_table,
                                                 h_row, finite, monomials)
                if finite[0] or attempt == 1:
                    break
                _restart(companion, state)
            # the companion's points (:data:`COMPANION_NODES`): the first row, each row at
            # least `spacing` s after the last one taken, the last row and the segment's end
            spacing = 2.0 * math.pi / (COMPANION_NODES * (1.0 + 2.0 * floats[_W]) * big_k * spin)
            picks = 0
            for i in range(count_rows + 1):
                if (i == 0 or i >= count_rows - 1
                        or times[0, i] - times[0, pick_space[picks - 1]] >= spacing):
                    pick_space[picks] = i
                    picks += 1
            h_times = h_times_space[:picks].reshape(1, picks)
            for k in range(picks):
                h_times[0, k] = times[0, pick_space[k]]
            high = high_space[: 8 * picks].reshape(1, picks, 8)
            if picks == 1:
                evaluation.evaluate_point(h_times[0, 0], start, 0.0, 1.0, h_row[0], h_ints,
                                          h_floats, high[0, 0], point_work)
            else:
                evaluation.evaluate(h_times, start, 0.0, 1.0, h_row, h_ints, h_floats, high)
            # at each point the rates' difference (3) and the attitude's, p^-1 (x) q (4, the
            # sign of the first point's scalar part >= 0 and each next one's nearer its
            # predecessor: continuous through a half turn): the distances at the points,
            # interpolated between them
            for k in range(picks):
                i = pick_space[k]
                for j in range(3):
                    difference[k, j] = high[0, k, j] - out[0, i, j]
                dx, dy, dz, dw = product(-out[0, i, 3], -out[0, i, 4], -out[0, i, 5],
                                         out[0, i, 6], high[0, k, 3], high[0, k, 4],
                                         high[0, k, 5], high[0, k, 6])
                if k == 0:
                    flip = -1.0 if dw < 0.0 else 1.0
                else:
                    flip = -1.0 if (dx * difference[k - 1, 3] + dy * difference[k - 1, 4]
                                    + dz * difference[k - 1, 5]
                                    + dw * difference[k - 1, 6]) < 0.0 else 1.0
                difference[k, 3], difference[k, 4] = flip * dx, flip * dy
                difference[k, 5], difference[k, 6] = flip * dz, flip * dw
            for k in range(picks):
                dr, da = _distances(difference[k])
                dr += companion[_OFFSET]
                da += companion[_OFFSET + 1]
                i = pick_space[k]
                if i < count_rows:
                    estimate[lower + i, 0] = dr
                    estimate[lower + i, 1] = da
                else:
                    companion[_LAST], companion[_LAST + 1] = dr, da
            for k in range(1, picks):  # rows between two points: cubic interpolation
                a, b = pick_space[k - 1], pick_space[k]
                if b - a >= 2:
                    nodes = _stencil(h_times[0], k, picks, stencil, inverse)
                    # (one loop per form: a loop with both forms in it took three times
                    # as long, measured)
                    if nodes == 4:
                        for i in range(a + 1, b):
                            _cubic(times[0, i], h_times[0], difference, stencil, inverse,
                                   between)
                            _estimate_row(between, companion, estimate[lower + i])
                    else:
                        for i in range(a + 1, b):
                            _lagrange(times[0, i], h_times[0], difference, stencil,
                                      inverse, nodes, offsets, between)
                            _estimate_row(between, companion, estimate[lower + i])
            for j in range(7):
                companion[j] = high[0, picks - 1, j]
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


# forecast: the layout of its ``inputs`` and of its ``block``
_IN_INTERVAL, _IN_EPS_MAX, _IN_MIN_K, _IN_SAMPLES, _IN_ESTIMATE = range(5)
INPUTS_SIZE = 5
BLOCK_COLUMNS = 20  # per output point: paper 8, omega 3, quaternion 4, acceleration 3, estimate 2


@kernels._inline
def block_views(block: FloatArray, n: int) -> tuple[FloatArray, FloatArray, FloatArray,
                                                    FloatArray, FloatArray]:
    """The ``(N, 8)`` paper states, ``(N, 3)`` rates, ``(N, 4)`` quaternions, ``(N, 3)``
    accelerations and ``(N, 2)`` estimates of a :func:`forecast` block (each contiguous)."""
    return (block[: 8 * n].reshape(n, 8), block[8 * n: 11 * n].reshape(n, 3),
            block[11 * n: 15 * n].reshape(n, 4), block[15 * n: 18 * n].reshape(n, 3),
            block[18 * n: 20 * n].reshape(n, 2))


@kernels._jit
def run_schedule(t: FloatArray, starts: FloatArray, torques: FloatArray, interval: float,
                 eps_max: float, min_k: float, eps_samples: int, ints: IntArray,
                 floats: FloatArray, values: ComplexArray, h_ints: IntArray,
                 h_floats: FloatArray, h_values: ComplexArray, estimate_on: bool,
                 given: ComplexArray, state: FloatArray, paper: FloatArray,
                 estimate: FloatArray, companion: FloatArray,
                 log: FloatArray) -> tuple[bool, float]:
    """:func:`run` over the pieces of one torque schedule (``starts`` ``(P,)``, unused
    pieces starting at inf; ``torques`` ``(P, 3)``, paper frame) from ``state`` to
    ``t[-1]``: whether every segment was a valid perturbation segment, and the largest
    eps of the segments run. ``given``: the tables of a schedule of one piece
    (:func:`make_tables` of ``torques[0]``; shared by the samples of a batch), or empty:
    each piece's are made here."""
    t_end = t[-1]
    pieces = starts.shape[0]
    progress = np.zeros(PROGRESS_SIZE)
    shared = pieces == 1 and given.shape[0] > 0
    tables = given if shared else np.empty(tables_size(ints, h_ints, estimate_on),
                                           dtype=np.complex128)
    made = shared
    piece = 0
    largest = -math.inf
    while True:
        start = progress[0]
        while piece + 1 < pieces and starts[piece + 1] <= start:
            piece += 1
            made = False
        limit = min(starts[piece + 1] if piece + 1 < pieces else math.inf, t_end)
        done = run(t, t_end, limit, interval, eps_max, min_k, eps_samples, torques[piece],
                   ints, floats, values, h_ints, h_floats, h_values, estimate_on, tables,
                   made, state, progress, paper, estimate, companion, log)
        made = True
        for i in range(done):
            largest = max(largest, log[i, 2])
        status = int(progress[2])
        if status == DONE:
            return True, largest
        if status == INVALID:
            return False, largest


@kernels._jit
def forecast(t: FloatArray, omega0: FloatArray, q0: FloatArray, torque_body: FloatArray,
             inputs: FloatArray, ints: IntArray, floats: FloatArray,
             values: ComplexArray, h_ints: IntArray, h_floats: FloatArray,
             h_values: ComplexArray, frame: FloatArray, tables: ComplexArray,
             tables_made: IntArray, block: FloatArray, log: FloatArray,
             progress: FloatArray) -> int:
    """One constant-torque propagation from the epoch, body frame in and out.

    ``omega0``, ``q0`` (unit), ``torque_body``: the body-frame state and torque;
    ``inputs`` ``(INPUTS_SIZE,)``: the interval (NaN: a nutation period), ``eps_max``, the
    smallest ``K``, the validity samples and the estimate switch (1.0: on); ``frame``: as
    :func:`kernels.body_frame`; ``tables`` (:func:`tables_size`): the contracted matrices
    of this torque (:func:`make_tables` of its paper-frame value) where ``tables_made[0]``
    is 1, else made into it here and ``tables_made[0]`` set to 1 (a caller keeps them per
    torque). The rates, quaternion and torque go to the paper frame
    (``w_paper = w M``, ``q_paper = q (x) frame quaternion``), :func:`run` does the
    segments, and :func:`kernels.body_frame` maps the states back, into ``block``
    (:func:`block_views`). Returns the number of segments logged; ``progress[2]`` is
    :data:`DONE` if the chain reached the last time, :data:`OVER_BUDGET` (nothing done)
    if :func:`budget.piece_segments` estimates more than ``MAX_SEGMENTS``,
    :data:`NOT_NORMALISED` for a quaternion that cannot be normalised, else where the
    chain stopped (the caller then takes the general path).
    """
    n = t.shape[0]
    paper, omega, quaternion, acceleration, estimate = block_views(block, n)
    state = np.empty(8)
    torque = np.empty((1, 3))
    for j in range(3):
        w = 0.0
        tq = 0.0
        for r in range(3):
            w += omega0[r] * frame[3 * r + j]
            tq += torque_body[r] * frame[3 * r + j]
        state[j] = w
        torque[0, j] = tq
    px, py, pz, pw = product(q0[0], q0[1], q0[2], q0[3], frame[9], frame[10], frame[11],
                             frame[12])
    state[3], state[4], state[5], state[6], state[7] = px, py, pz, pw, 0.0
    companion = np.zeros(COMPANION_SIZE)
    for j in range(7):
        companion[j] = state[j]
    for j in range(PROGRESS_SIZE):
        progress[j] = 0.0
    if state[2] > 0.0:  # (else run stops at once: the general path says why)
        count_estimate = piece_segments(state[2], torque[0, 2] / floats[_IZ], t[n - 1],
                                        floats[_K], inputs[_IN_INTERVAL])
        if not count_estimate <= MAX_SEGMENTS:
            progress[2] = OVER_BUDGET
            return 0
    on = inputs[_IN_ESTIMATE] != 0.0
    if on:
        for i in range(n):
            estimate[i, 0], estimate[i, 1] = 0.0, 0.0
    if tables_made[0] != 1:
        make_tables(torque[0], ints, floats, values, h_ints, h_floats, h_values, on, tables)
        tables_made[0] = 1
    t_end = t[n - 1]
    count = run(t, t_end, t_end, inputs[_IN_INTERVAL],
                inputs[_IN_EPS_MAX], inputs[_IN_MIN_K], int(inputs[_IN_SAMPLES]), torque[0],
                ints, floats, values, h_ints, h_floats, h_values, on, tables, True, state,
                progress, paper, estimate, companion, log)
    if int(progress[2]) != DONE:
        return count
    starts = np.zeros(1)
    if not kernels.body_frame(paper, t, starts, torque, frame, omega, quaternion,
                              acceleration):
        progress[2] = NOT_NORMALISED
    return count


# checked_forecast: its ``inputs`` are forecast's, then the unit quaternion's tolerance, the
# fixed spin axis (-1: the largest rate component), the frame's spin axis and sign (1.0:
# positive) and the body's principal axes (3 x 3, row-major, as RigidBody.axes)
_IN_UNIT_TOLERANCE, _IN_FIXED_AXIS, _IN_SPIN_INDEX, _IN_POSITIVE, _IN_AXES = 5, 6, 7, 8, 9
CHECKED_INPUTS_SIZE = 18


@kernels._jit
def checked_forecast(t: FloatArray, omega0: FloatArray, q0: FloatArray,
                     torque_body: FloatArray, inputs: FloatArray, ints: IntArray,
                     floats: FloatArray, values: ComplexArray, h_ints: IntArray,
                     h_floats: FloatArray, h_values: ComplexArray, frame: FloatArray,
                     tables: ComplexArray, tables_made: IntArray, block: FloatArray,
                     log: FloatArray, progress: FloatArray) -> int:
    """:func:`forecast` of inputs as a caller got them, checked here: ``omega0`` and
    ``torque_body`` finite, ``q0`` finite with a norm within the tolerance of 1 (then
    divided by it, as :func:`inputs._unit_quaternion`), ``t`` as
    :func:`kernels.check_times` wants it, and ``frame`` the paper frame of ``omega0``
    (the principal axis of the largest rate component ``omega0 @ axes``, first of equals,
    or the fixed one; the sign of that component, as ``Propagator._frame``).
    ``inputs`` ``(CHECKED_INPUTS_SIZE,)``: layout above. Where a check fails nothing is
    done and ``progress[2]`` is :data:`UNCHECKED` (the caller checks them its own way);
    else as :func:`forecast`."""
    for j in range(PROGRESS_SIZE):
        progress[j] = 0.0
    progress[2] = UNCHECKED
    finite = True
    for j in range(3):
        finite = finite and math.isfinite(omega0[j]) and math.isfinite(torque_body[j])
    x, y, z, w = q0[0], q0[1], q0[2], q0[3]
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not (finite and abs(norm - 1.0) <= inputs[_IN_UNIT_TOLERANCE]):
        return 0
    if t.shape[0] == 0 or kernels.check_times(t) != 0:
        return 0
    fixed = int(inputs[_IN_FIXED_AXIS])
    index, chosen, largest = fixed, 0.0, -1.0
    for j in range(3):
        principal = 0.0
        for r in range(3):
            principal += omega0[r] * inputs[_IN_AXES + 3 * r + j]
        if fixed < 0 and abs(principal) > largest:
            index, chosen, largest = j, principal, abs(principal)
        elif j == fixed:
            chosen = principal
    if index != int(inputs[_IN_SPIN_INDEX]) or (chosen >= 0.0) != (inputs[_IN_POSITIVE] != 0.0):
        return 0
    q = np.empty(4)
    q[0], q[1], q[2], q[3] = x / norm, y / norm, z / norm, w / norm
    return forecast(t, omega0, q, torque_body, inputs, ints, floats, values, h_ints, h_floats,
                    h_values, frame, tables, tables_made, block, log, progress)
