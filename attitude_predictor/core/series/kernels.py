"""Compiled loops of the run-time path (numba, machine code cached on disk).

The perturbation series of one body is a set of coefficients over a small basis
``tau**n exp(i (a + b w) tau)`` (:mod:`attitude_predictor.core.series.perturbation`). At run
time only numbers flow, through these loops; each takes many states at once (one
state is a batch of one, so there is one path):

- :func:`rectify`: states -> monomials of the symbols (R, Rc, c, cc, zeta, A, B; eqs.
  5, 10-12, 17, 37) -> coefficients, one sparse matrix product;
  :func:`contract` and :func:`rectify_contracted` the same in two steps for a known
  torque: the torque's monomials put into the matrix once (per slot of a row: its
  monomial in R, Rc, A, B and its degree d in the torque symbols, each ``~ Omega**-2``),
  then per state the fewer products of those with the state's monomials times
  ``Omega**(-2 d)``;
- :func:`evaluate`: times -> tau by Newton iteration from eq. (29) (stopped when the
  next step, from the curvature of t(tau), would be below the tolerance: usually one
  step), then the basis at tau (two complex exponentials per point, every other term by
  multiplication), the coefficients combined over each output's own terms, and the paper
  variables turned into rates and a unit quaternion (eqs. 5, 30). The points go in
  blocks, every step a loop over a block's points that the compiler vectorises (cos and
  sin included: :func:`_sincos`); one point alone (a chained segment's end) goes through
  :func:`evaluate_point`, the same operations without the loops (each per-point formula
  one inlined helper that both use);
- :func:`max_zeroth_order_transverse`: the validity measure of eq. (17);
- :func:`body_frame`: paper-frame states to the user's body frame, with Euler's
  equations for the angular acceleration.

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
    "NEWTON_TOLERANCE",
    "ROW_CENTRE",
    "ROW_RADIUS",
    "ROW_SPIN",
    "ROW_STATE",
    "Plan",
    "body_frame",
    "check_times",
    "contract",
    "contracted_size",
    "evaluate",
    "evaluate_point",
    "max_zeroth_order_transverse",
    "pack_frame",
    "pack_plan",
    "point_work_size",
    "rectify",
    "rectify_contracted",
    "rectify_scratch_size",
    "rectify_using",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

_F = TypeVar("_F", bound=Callable[..., Any])

ROW_SPIN, ROW_RADIUS, ROW_CENTRE, ROW_STATE = 0, 1, 2, 3
_HEADER = 16
_K, _ASYMMETRY, _W, _SIGN, _IX, _IY, _IZ = range(7)
# The Newton iteration stops when every step is below this fraction of max(1, |tau|).
NEWTON_TOLERANCE = 1e-15
# Points per block of the evaluation loops (their scratch rows stay in the L1 cache).
_BLOCK = 128
# Above this a Newton update's exp(i d) is computed directly, below by its Taylor series.
_TAYLOR_LIMIT = 2.0**-10


def _jit(function: _F) -> _F:
    """A compiled loop, its machine code cached next to this file."""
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


# the symbols of a row's monomials (rectify_using), and which of them are the torque's
_STATE_SYMBOLS, _TORQUE_SYMBOLS = (0, 1, 5, 6), (2, 3, 4)  # (R, Rc, A, B), (c, cc, zeta)


def _contracted_layout(exponents: IntArray, rows: IntArray, columns: IntArray,
                       n_rows: int) -> tuple[list[int], list[IntArray]]:
    """The tables of :func:`contract` and :func:`rectify_contracted`: ``([n_sm, n_tm,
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


@_jit
def rectify(omega: FloatArray, quaternion: FloatArray, torque: FloatArray, ints: IntArray,
            floats: FloatArray, values: ComplexArray, rows: ComplexArray,
            finite: BoolArray) -> None:
    """Rows of ``M`` states: ``omega (M, 3)`` (``omega[:, 2] > 0``), ``quaternion (M, 4)``
    (x, y, z, w) and ``torque (M, 3)``, paper frame. ``finite[m]``: every state
    coefficient of row ``m`` is finite."""
    scratch = np.empty(rectify_scratch_size(ints), dtype=np.complex128)
    rectify_using(omega, quaternion, torque, ints, floats, values, rows, finite, scratch)


@_inline
def rectify_scratch_size(ints: IntArray) -> int:
    """Complex scratch :func:`rectify_using`, :func:`contract` and
    :func:`rectify_contracted` need for a plan (numba only)."""
    size: int = max(ints[2] + ints[3], ints[12] * ints[15] + 4, ints[13] + 3)
    return size


@_inline
def contracted_size(ints: IntArray) -> int:
    """Complex numbers of :func:`contract`'s table for a plan (numba only)."""
    size: int = ints[14]
    return size


@_inline
def _torque_symbols(torque_x: float, torque_y: float, torque_z: float, scale: float,
                    floats: FloatArray) -> tuple[complex, complex]:
    """``c`` (eq. 10) and ``zeta`` (eqs. 10-12) of a torque, for ``scale`` = ``K
    Omega**2`` (at unit spin: ``K``)."""
    sqrt_k = math.sqrt(floats[_ASYMMETRY])
    c = complex(torque_x / (scale * floats[_IX] * sqrt_k),
                torque_y * sqrt_k / (scale * floats[_IY]))
    return c, complex(torque_z / (scale * floats[_IZ]))


@_inline
def _segment_symbols(omega: FloatArray, quaternion: FloatArray, torque: FloatArray, m: int,
                     floats: FloatArray) -> tuple[float, complex, complex, complex, complex,
                                                  complex, complex]:
    """The spin and the symbols of state ``m``: ``R`` (eq. 17), ``s i c``, ``c`` (eq. 10),
    ``zeta`` (eqs. 10-12), ``A = alpha + i beta``, ``B = gamma + i delta``."""
    big_k, sqrt_k, sign = floats[_K], math.sqrt(floats[_ASYMMETRY]), floats[_SIGN]
    spin = omega[m, 2]
    scale = big_k * spin * spin
    u0 = complex(omega[m, 0] / (spin * sqrt_k), omega[m, 1] * sqrt_k / spin)  # eq. (5)
    c, zeta = _torque_symbols(torque[m, 0], torque[m, 1], torque[m, 2], scale, floats)
    centre = sign * 1j * c
    radius = u0 - centre  # eq. (17)
    return (spin, radius, centre, c, zeta, complex(quaternion[m, 3], quaternion[m, 0]),
            complex(quaternion[m, 1], quaternion[m, 2]))


@_inline
def _monomial(ints: IntArray, exponents_at: int, count: int, vector: ComplexArray,
              symbols_at: int) -> complex:
    """The product of ``vector[symbols_at + s] ** ints[exponents_at + s]`` over ``s <
    count``, by repeated products in that order."""
    value = 1.0 + 0.0j
    for s in range(count):
        for _ in range(ints[exponents_at + s]):
            value = value * vector[symbols_at + s]
    return value


@_inline
def _sparse_rows(ints: IntArray, indptr_at: int, columns_at: int, values: ComplexArray,
                 vector: ComplexArray, rows: ComplexArray, m: int, n_rows: int,
                 n_checked: int) -> bool:
    """Row ``m`` of ``rows`` from ``ROW_STATE`` on: the CSR matrix (``values``, its indptr
    and columns in ``ints`` at the offsets given) times ``vector``; whether the first
    ``n_checked`` rows (the state coefficients) are finite."""
    ok = True
    for r in range(n_rows):
        total = 0.0j
        for p in range(ints[indptr_at + r], ints[indptr_at + r + 1]):
            total += values[p] * vector[ints[columns_at + p]]
        rows[m, ROW_STATE + r] = total
        if r < n_checked:
            ok = ok and math.isfinite(total.real) and math.isfinite(total.imag)
    return ok


@_jit
def rectify_using(omega: FloatArray, quaternion: FloatArray, torque: FloatArray,
                  ints: IntArray, floats: FloatArray, values: ComplexArray,
                  rows: ComplexArray, finite: BoolArray, scratch: ComplexArray) -> None:
    """:func:`rectify` in the caller's ``scratch`` (at least :func:`rectify_scratch_size`
    complex numbers): a chain rectifies every segment, without an allocation each."""
    _, _, _, _, exponents_at, indptr_at, columns_at = _offsets(ints)
    n_state, n_mono, n_symbols = ints[1], ints[2], ints[3]
    n_rows = 4 * n_state + 2 * ints[0]
    symbols = n_mono  # scratch: the monomials, then the symbols
    for m in range(omega.shape[0]):
        spin, radius, centre, c, zeta, big_a, big_b = _segment_symbols(omega, quaternion,
                                                                       torque, m, floats)
        rows[m, ROW_SPIN] = spin
        rows[m, ROW_RADIUS] = radius
        rows[m, ROW_CENTRE] = centre
        scratch[symbols] = radius
        scratch[symbols + 1] = radius.conjugate()
        scratch[symbols + 2] = c
        scratch[symbols + 3] = c.conjugate()
        scratch[symbols + 4] = zeta
        scratch[symbols + 5] = big_a
        scratch[symbols + 6] = big_b
        for j in range(n_mono):
            scratch[j] = _monomial(ints, exponents_at + j * n_symbols, n_symbols, scratch,
                                   symbols)
        finite[m] = _sparse_rows(ints, indptr_at, columns_at, values, scratch, rows, m,
                                 n_rows, 4 * n_state)


@_jit
def contract(torque: FloatArray, ints: IntArray, floats: FloatArray, values: ComplexArray,
             contracted: ComplexArray, scratch: ComplexArray) -> None:
    """The matrix of :func:`rectify` with a constant ``torque`` ``(3,)`` (paper frame) put
    in: ``contracted`` (:func:`contracted_size`) holds, per slot of a row (its state
    monomial in ``R, Rc, A, B`` and its degree ``d`` in the torque symbols), the sum of
    the row's entries there times their torque monomials at unit spin. The torque
    symbols ``c``, ``c*``, ``zeta`` are each the torque over ``K Omega**2`` (eqs. 10-12), so
    a monomial of degree ``d`` at spin ``Omega`` is this one times ``Omega**(-2 d)``
    (:func:`rectify_contracted`). ``scratch``: :func:`rectify_scratch_size`."""
    _, torque_at, _, _, entry_slot_at, entry_torque_at = _contracted_offsets(ints)
    nnz, n_tm, n_slots = ints[4], ints[13], ints[14]
    c, zeta = _torque_symbols(torque[0], torque[1], torque[2], floats[_K], floats)
    scratch[n_tm] = c  # scratch: the torque monomials, then the symbols
    scratch[n_tm + 1] = c.conjugate()
    scratch[n_tm + 2] = zeta
    for i in range(n_tm):
        scratch[i] = _monomial(ints, torque_at + 3 * i, 3, scratch, n_tm)
    for k in range(n_slots):
        contracted[k] = 0.0
    for p in range(nnz):
        contracted[ints[entry_slot_at + p]] += values[p] * scratch[ints[entry_torque_at + p]]


@_jit
def rectify_contracted(omega: FloatArray, quaternion: FloatArray, torque: FloatArray,
                       ints: IntArray, floats: FloatArray, contracted: ComplexArray,
                       rows: ComplexArray, finite: BoolArray, scratch: ComplexArray) -> None:
    """:func:`rectify_using` of states under the torque :func:`contract` put into
    ``contracted`` (the same torque in every row of ``torque``): each row a product over
    its slots, the state monomials times the spin's ``Omega**(-2 d)``. The same numbers to
    rounding (tested); fewer products when the torque is known beforehand (402 against
    269 at orders 2/2, 2,234 against 1,170 at the error estimate's 4/3)."""
    state_at, _, slot_indptr_at, slot_term_at, _, _ = _contracted_offsets(ints)
    n_state, n_sm, n_degrees = ints[1], ints[12], ints[15]
    n_rows = 4 * n_state + 2 * ints[0]
    for m in range(omega.shape[0]):
        spin, radius, centre, _, _, big_a, big_b = _segment_symbols(omega, quaternion, torque,
                                                                    m, floats)
        rows[m, ROW_SPIN] = spin
        rows[m, ROW_RADIUS] = radius
        rows[m, ROW_CENTRE] = centre
        inverse = 1.0 / (spin * spin)
        # scratch: the terms (state monomial j times Omega**(-2 d)), then the symbols
        symbols = n_sm * n_degrees
        scratch[symbols] = radius
        scratch[symbols + 1] = radius.conjugate()
        scratch[symbols + 2] = big_a
        scratch[symbols + 3] = big_b
        for j in range(n_sm):
            value = _monomial(ints, state_at + 4 * j, 4, scratch, symbols)
            for d in range(n_degrees):
                scratch[j * n_degrees + d] = value
                value = value * inverse
        finite[m] = _sparse_rows(ints, slot_indptr_at, slot_term_at, contracted, scratch,
                                 rows, m, n_rows, 4 * n_state)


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
            er, ei = math.cos(x), math.sin(x)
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
                if far:  # eq. (29) can move tau by more: exp(i x) afresh there
                    for i in range(count):
                        if abs(big_t[i]) > _TAYLOR_LIMIT:
                            er[i], ei[i] = math.cos(x[i]), math.sin(x[i])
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
