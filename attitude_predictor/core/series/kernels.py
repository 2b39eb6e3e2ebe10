"""Compiled loops of the run-time path (numba, machine code cached on disk): what they share.

The perturbation series of one body is a set of coefficients over a small basis
``tau**n exp(i (a + b w) tau)`` (:mod:`attitude_predictor.core.series.perturbation`). At run
time only numbers flow, through compiled loops; each takes many states at once (one
state is a batch of one, so there is one path):

- :mod:`~attitude_predictor.core.series.rectification`: states -> each segment's
  coefficients (its row);
- :mod:`~attitude_predictor.core.series.evaluation`: a segment's row at times -> rates
  and unit quaternions;
- here: :func:`max_zeroth_order_transverse`, the validity measure of eq. (17);
  :func:`body_frame`, paper-frame states to the user's body frame, with Euler's
  equations for the angular acceleration; :func:`check_times`; and what every loop
  shares: the plan and row layouts, the decorators (:func:`_jit`, :func:`_inline`) and
  a ``cos`` and ``sin`` whose loops vectorise (:func:`_sincos`).

Everything a compiled solution holds for the loops is packed by :func:`pack_plan` into
one :class:`Plan` (three arrays), and every segment's numbers into one complex row
(:data:`ROW_SPIN`, ...), so that a call passes few arguments: the dispatcher's cost
grows with their number and is a large part of a 100-point forecast.

Plan layout. ``ints``: a header of :data:`_HEADER` entries ``(n_time, n_state, n_mono,
n_symbols, nnz, newton_iterations, t_low, a_low, b_low, n_powers, n_e, n_f, n_sm, n_tm,
n_slots, n_degrees)`` (six as :func:`_basis_sizes` names them, four of the contracted
tables: :func:`_contracted_layout`), then the time basis table ``(3, n_time)``
and the state basis table ``(3, n_state)`` (rows ``n, a, b``), the number of terms of
each of the 4 state outputs ``(4,)`` and their basis indices ``(4, n_state)``, the
monomial exponents ``(n_mono, n_symbols)``, and the CSR index arrays (``n_rows + 1``,
``nnz``) of the matrix from monomials to a row's coefficients, then the contracted
tables (:func:`_contracted_offsets`). The loops read these
tables by their offsets (:func:`_offsets`), not through array views of them: a view
costs a reference count taken and dropped, and at one point or one rectification those
were most of the time (measured: a one-point evaluation 2.6x faster without them).
``floats``: ``(K, k, w, sign, Ix, Iy, Iz)``. ``values``: the CSR values.

Row layout (complex, one per segment): ``spin`` (real part), ``R``, ``s i c``, then the
state coefficients ``(4, n_state)`` (u, z, rho, sigma) and the time coefficients
``(2, n_time)`` (``K Omega t(tau)`` and its derivative).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar, cast

import numba
import numpy as np
from numba.extending import register_jitable
from numpy.typing import NDArray

from attitude_predictor.core.dynamics import angular_acceleration
from attitude_predictor.core.quaternion import product

__all__ = [
    "ROW_CENTRE",
    "ROW_RADIUS",
    "ROW_SPIN",
    "ROW_STATE",
    "Plan",
    "body_frame",
    "check_times",
    "largest_transverse",
    "max_zeroth_order_transverse",
    "pack_frame",
    "pack_plan",
    "transverse_grid",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

_F = TypeVar("_F", bound=Callable[..., Any])

ROW_SPIN, ROW_RADIUS, ROW_CENTRE, ROW_STATE = 0, 1, 2, 3
_HEADER = 16
_K, _ASYMMETRY, _W, _SIGN, _IX, _IY, _IZ = range(7)


def _jit(function: _F) -> _F:
    """A compiled loop, its machine code cached next to its source file."""
    return cast(_F, numba.njit(cache=True, nogil=True, error_model="numpy")(function))


def _inline(function: _F) -> _F:
    """A helper of the loops, inlined into them (numba only: not callable from Python)."""
    inlined: _F = register_jitable(inline="always")(function)
    return inlined


@dataclass(frozen=True)
class Plan:
    """A compiled solution's constant arrays for the loops (layout: module docstring)."""

    ints: IntArray
    floats: FloatArray
    values: ComplexArray
    n_time: int
    n_state: int

    @property
    def row_length(self) -> int:
        return ROW_STATE + 4 * self.n_state + 2 * self.n_time


def pack_plan(*, time_table: IntArray, state_table: IntArray, time_matrix: ComplexArray,
              state_matrix: ComplexArray, exponents: IntArray, constants: FloatArray,
              newton_iterations: int) -> Plan:
    """Pack the basis tables, the monomial-to-coefficient matrices (state rows first, as
    in a row) and ``constants`` ``(K, k, w, sign, Ix, Iy, Iz)`` into a :class:`Plan`."""
    n_time, n_state = time_table.shape[1], state_table.shape[1]
    n_mono, n_symbols = exponents.shape
    outputs = state_matrix.reshape(4, n_state, n_mono)
    support = np.zeros((4, n_state), dtype=np.int64)
    counts = np.zeros(4, dtype=np.int64)
    for o in range(4):
        used = np.flatnonzero(np.any(outputs[o] != 0.0, axis=1))
        counts[o] = len(used)
        support[o, : len(used)] = used
    matrix = np.vstack([state_matrix, time_matrix])
    rows, columns = np.nonzero(matrix)
    indptr = np.searchsorted(rows, np.arange(matrix.shape[0] + 1))
    t_low, t_high = min(0, int(time_table[1].min())), max(0, int(time_table[1].max()))
    a_low, a_high = min(0, int(state_table[1].min())), max(0, int(state_table[1].max()))
    b_low, b_high = min(0, int(state_table[2].min())), max(0, int(state_table[2].max()))
    n_powers = max(int(time_table[0].max()), int(state_table[0].max())) + 1
    contracted = _contracted_layout(exponents, rows, columns, matrix.shape[0])
    header = [n_time, n_state, n_mono, n_symbols, len(columns), newton_iterations, t_low,
              a_low, b_low, n_powers, max(t_high - t_low, a_high - a_low) + 1,
              b_high - b_low + 1, *contracted[0]]
    ints = np.concatenate([np.array(header), time_table.ravel(), state_table.ravel(), counts,
                           support.ravel(), exponents.ravel(), indptr, columns,
                           *contracted[1]])
    return Plan(ints=np.ascontiguousarray(ints, dtype=np.int64),
                floats=np.ascontiguousarray(constants, dtype=np.float64),
                values=np.ascontiguousarray(matrix[rows, columns], dtype=np.complex128),
                n_time=n_time, n_state=n_state)


# the symbols of a row's monomials (rectification.rectify), and which of them are the
# torque's
_STATE_SYMBOLS, _TORQUE_SYMBOLS = (0, 1, 5, 6), (2, 3, 4)  # (R, Rc, A, B), (c, cc, zeta)


def _contracted_layout(exponents: IntArray, rows: IntArray, columns: IntArray,
                       n_rows: int) -> tuple[list[int], list[IntArray]]:
    """The tables of :func:`rectification.contract` and
    :func:`rectification.rectify_contracted`: ``([n_sm, n_tm,
    n_slots, n_degrees], [state monomial exponents (n_sm, 4), torque monomial exponents
    (n_tm, 3), slot indptr (n_rows + 1), slot term (n_slots), entry slot (nnz), entry
    torque monomial (nnz)])``. A slot is a row's (state monomial ``j``, torque degree
    ``d``) pair, its term ``j * n_degrees + d``; every matrix entry adds to one."""
    state_part = exponents[:, list(_STATE_SYMBOLS)]
    torque_part = exponents[:, list(_TORQUE_SYMBOLS)]
    state_list, state_of = np.unique(state_part, axis=0, return_inverse=True)
    torque_list, torque_of = np.unique(torque_part, axis=0, return_inverse=True)
    state_of, torque_of = state_of.ravel(), torque_of.ravel()
    degree = torque_part.sum(axis=1)
    keys = np.stack([rows, state_of[columns], degree[columns]], axis=1)
    slots, entry_slot = np.unique(keys, axis=0, return_inverse=True)  # (row-major order)
    slot_indptr = np.searchsorted(slots[:, 0], np.arange(n_rows + 1))
    n_degrees = int(degree.max()) + 1 if len(degree) else 1
    return ([len(state_list), len(torque_list), len(slots), n_degrees],
            [state_list.ravel(), torque_list.ravel(), slot_indptr,
             slots[:, 1] * n_degrees + slots[:, 2], entry_slot.ravel(), torque_of[columns]])


@_inline
def _offsets(ints: IntArray) -> tuple[int, int, int, int, int, int, int]:
    """Where the plan's tables start in ``ints`` (layout: module docstring): the time basis
    table (rows ``n, a, b`` of ``n_time`` each), the state basis table (of ``n_state``),
    the output term counts, their basis indices (rows of ``n_state``), the monomial
    exponents (rows of ``n_symbols``), the CSR ``indptr`` and ``columns``."""
    n_time, n_state, n_mono, n_symbols = ints[0], ints[1], ints[2], ints[3]
    time_at = _HEADER
    state_at = time_at + 3 * n_time
    counts_at = state_at + 3 * n_state
    support_at = counts_at + 4
    exponents_at = support_at + 4 * n_state
    indptr_at = exponents_at + n_mono * n_symbols
    columns_at = indptr_at + 4 * n_state + 2 * n_time + 1
    return time_at, state_at, counts_at, support_at, exponents_at, indptr_at, columns_at


# cos and sin by Cody-Waite reduction modulo pi/4 and the Cephes polynomials (about 1 ulp
# for |x| < _SINCOS_LIMIT; libm beyond): a loop of them vectorises, unlike libm calls.
_PI4_1, _PI4_2, _PI4_3 = 7.85398125648498535156e-1, 3.77489470793079817668e-8, \
    2.69515142907905952645e-15
_SINCOS_LIMIT = 2.0**28


@_inline
def _sincos(x: float) -> tuple[float, float]:
    """``(cos x, sin x)`` for |x| < _SINCOS_LIMIT, without branches (so loops vectorise)."""
    ax = abs(x)
    y = math.floor(ax * (4.0 / math.pi))
    j = int(y)
    odd = j & 1  # to the even octant above: reduce to [-pi/4, pi/4]
    j += odd
    y += odd
    z = ((ax - y * _PI4_1) - y * _PI4_2) - y * _PI4_3
    zz = z * z
    s = z + z * zz * (((((1.58962301576546568060e-10 * zz - 2.50507477628578072866e-8) * zz
                         + 2.75573136213857245213e-6) * zz - 1.98412698295895385996e-4) * zz
                       + 8.33333333332211858878e-3) * zz - 1.66666666666666307295e-1)
    c = 1.0 - 0.5 * zz + zz * zz * (((((-1.13585365213876817300e-11 * zz
                                        + 2.08757008419747316778e-9) * zz
                                       - 2.75573141792967388112e-7) * zz
                                      + 2.48015872888517045348e-5) * zz
                                     - 1.38888888888730564116e-3) * zz
                                    + 4.16666666666665929218e-2)
    # octant 0: (c, s); 2: (-s, c); 4: (-c, -s); 6: (s, -c)
    swap = float((j >> 1) & 1)
    sign = 1.0 - 2.0 * float((j >> 2) & 1)
    return sign * (c - swap * (c + s)), sign * math.copysign(1.0, x) * (s + swap * (c - s))


@_jit
def _sincos_block(x: FloatArray, scale: float, cos_out: FloatArray, sin_out: FloatArray,
                  count: int) -> None:
    """``cos(scale x[i])``, ``sin(scale x[i])`` for ``i < count`` (vectorised)."""
    far = 0
    for i in range(count):
        cos_out[i], sin_out[i] = _sincos(scale * x[i])
        far += abs(scale * x[i]) >= _SINCOS_LIMIT
    if far:
        for i in range(count):
            if abs(scale * x[i]) >= _SINCOS_LIMIT:
                cos_out[i], sin_out[i] = math.cos(scale * x[i]), math.sin(scale * x[i])


@_inline
def _contracted_offsets(ints: IntArray) -> tuple[int, int, int, int, int, int]:
    """Where the tables of :func:`_contracted_layout` start in ``ints``: the state and
    torque monomial exponents, the slot indptr and term, the entry slot and torque
    monomial."""
    nnz, n_sm, n_tm, n_slots = ints[4], ints[12], ints[13], ints[14]
    n_rows = 4 * ints[1] + 2 * ints[0]
    _, _, _, _, _, _, columns_at = _offsets(ints)
    state_at = columns_at + nnz
    torque_at = state_at + 4 * n_sm
    slot_indptr_at = torque_at + 3 * n_tm
    slot_term_at = slot_indptr_at + n_rows + 1
    entry_slot_at = slot_term_at + n_slots
    entry_torque_at = entry_slot_at + nnz
    return state_at, torque_at, slot_indptr_at, slot_term_at, entry_slot_at, entry_torque_at


@_inline
def _basis_sizes(ints: IntArray) -> tuple[int, int, int, int, int, int]:
    """``(t_low, a_low, b_low, n_powers, n_e, n_f)`` of a plan: the lowest exponents of
    ``exp(i tau)`` in the time and state bases and of ``exp(i w tau)``, and the rows of
    tau powers and of the two exponentials' powers a point needs (from the header, as
    :func:`pack_plan` found them)."""
    return ints[6], ints[7], ints[8], ints[9], ints[10], ints[11]


@_jit
def max_zeroth_order_transverse(tau_max: float, samples: int, rows: ComplexArray,
                                floats: FloatArray, out: FloatArray) -> None:
    """``out[m]``: the largest zeroth-order transverse rate (rad/s, eq. 17) of segment ``m``
    on the grid ``numpy.linspace(0, tau_max, samples)`` (the same numbers: ``j * (tau_max /
    (samples - 1))``, the last ``tau_max``); NaN if any is."""
    er, ei, values = np.empty(samples), np.empty(samples), np.empty(samples)
    transverse_grid(tau_max, samples, floats, er, ei)
    for m in range(rows.shape[0]):
        out[m] = largest_transverse(rows, m, floats, er, ei, values, samples)


@_inline
def transverse_grid(tau_max: float, samples: int, floats: FloatArray, er: FloatArray,
                    ei: FloatArray) -> None:
    """``exp(i s tau)`` on :func:`max_zeroth_order_transverse`'s grid into ``er``, ``ei``
    (``(samples,)``; numba only)."""
    step = tau_max / (samples - 1) if samples > 1 else 0.0
    grid = np.empty(samples)
    for j in range(samples):
        grid[j] = j * step
    grid[samples - 1] = tau_max
    _sincos_block(grid, floats[_SIGN], er, ei, samples)


@_inline
def largest_transverse(rows: ComplexArray, m: int, floats: FloatArray, er: FloatArray,
                       ei: FloatArray, values: FloatArray, samples: int) -> float:
    """:func:`max_zeroth_order_transverse` of row ``m`` on the grid of
    :func:`transverse_grid` (``er``, ``ei``; ``values``: scratch; numba only)."""
    _transverse(rows, m, floats, er, ei, values, samples)
    largest = -math.inf
    for j in range(samples):
        largest = max(largest, values[j])
    for j in range(samples):
        if math.isnan(values[j]):  # as numpy.max
            largest = values[j]
    return largest


@_jit
def _transverse(rows: ComplexArray, m: int, floats: FloatArray, er: FloatArray,
                ei: FloatArray, out: FloatArray, count: int) -> None:
    """``Omega |R exp(i s tau) + s i c|`` in rates (eqs. 5, 17), ``exp(i s tau)`` given."""
    sqrt_k = math.sqrt(floats[_ASYMMETRY])
    spin = rows[m, ROW_SPIN].real
    r, c = rows[m, ROW_RADIUS], rows[m, ROW_CENTRE]
    for j in range(count):
        re = r.real * er[j] - r.imag * ei[j] + c.real
        im = r.real * ei[j] + r.imag * er[j] + c.imag
        out[j] = spin * math.sqrt((sqrt_k * re) ** 2 + (im / sqrt_k) ** 2)


@_jit
def check_times(times: FloatArray) -> int:
    """0 if ``times`` are finite, >= 0 and non-decreasing; else the first failure: 1 (not
    finite), 2 (negative start) or 3 (decreasing)."""
    for i in range(times.shape[0]):
        if not math.isfinite(times[i]):
            return 1
    if times.shape[0] and times[0] < 0.0:
        return 2
    for i in range(1, times.shape[0]):
        if times[i] < times[i - 1]:
            return 3
    return 0


def pack_frame(matrix: FloatArray, quaternion: FloatArray, moments: FloatArray) -> FloatArray:
    """The ``frame`` argument of :func:`body_frame`: the paper axes in the body frame
    (columns of ``matrix``), the paper-to-body quaternion (x, y, z, w), the paper moments."""
    return np.ascontiguousarray(np.concatenate([np.ravel(matrix), quaternion, moments]),
                                dtype=np.float64)


@_jit
def body_frame(paper: FloatArray, times: FloatArray, starts: FloatArray, torques: FloatArray,
               frame: FloatArray, omega: FloatArray, quaternion: FloatArray,
               acceleration: FloatArray) -> bool:
    """Paper-frame states ``paper (N, >= 7)`` (rates, quaternion) to the body frame.

    ``times`` (sorted) and the schedule ``starts (P,)``, ``torques (P, 3)`` (paper frame,
    ``starts[0] <= times[0]``) give the torque in effect. ``frame`` is ``(16,)``: the
    paper axes in the body frame as the columns of a row-major 3x3 matrix, the
    paper-to-body quaternion (x, y, z, w) and the paper moments. Euler's equations
    (eq. 2, :func:`dynamics.angular_acceleration`) are evaluated in the paper frame,
    where the inertia is diagonal, and rotated. Writes ``omega``, ``quaternion`` (unit)
    and ``acceleration``; returns False if a quaternion had a zero or non-finite norm.
    """
    tensor, inverse = np.zeros((3, 3)), np.zeros((3, 3))  # paper frame: diagonal
    for j in range(3):
        tensor[j, j] = frame[13 + j]
        inverse[j, j] = 1.0 / frame[13 + j]
    cx, cy, cz, cw = -frame[9], -frame[10], -frame[11], frame[12]  # conj(frame quaternion)
    ok = True
    piece = 0
    for i in range(paper.shape[0]):
        while piece + 1 < starts.shape[0] and starts[piece + 1] <= times[i]:
            piece += 1
        wx, wy, wz = paper[i, 0], paper[i, 1], paper[i, 2]
        ax, ay, az = angular_acceleration(tensor, inverse, torques[piece, 0], torques[piece, 1],
                                          torques[piece, 2], wx, wy, wz)
        for r in range(3):
            omega[i, r] = frame[3 * r] * wx + frame[3 * r + 1] * wy + frame[3 * r + 2] * wz
            acceleration[i, r] = frame[3 * r] * ax + frame[3 * r + 1] * ay + frame[3 * r + 2] * az
        px, py, pz, pw = paper[i, 3], paper[i, 4], paper[i, 5], paper[i, 6]
        qx, qy, qz, qw = product(px, py, pz, pw, cx, cy, cz, cw)  # q_paper (x) conj(frame)
        norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        ok = ok and norm > 0.0 and math.isfinite(norm)
        quaternion[i, 0] = qx / norm
        quaternion[i, 1] = qy / norm
        quaternion[i, 2] = qz / norm
        quaternion[i, 3] = qw / norm
    return ok
