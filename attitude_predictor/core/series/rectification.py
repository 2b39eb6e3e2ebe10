"""Rectification: a segment's series coefficients from its initial state (compiled loops).

A segment's row (:mod:`attitude_predictor.core.series.kernels`, row layout) comes from
its state in the paper frame: the symbols R, Rc, c, cc, zeta, A, B (eqs. 5, 10-12, 17,
37), their monomials, and one sparse matrix product from those to the coefficients
(:func:`rectify`). :func:`contract` and
:func:`rectify_contracted` do the same in two steps for a known torque: the torque's
monomials put into the matrix once (per slot of a row: its monomial in R, Rc, A, B and
its degree d in the torque symbols, each ``~ Omega**-2``), then per state the fewer
products of those with the state's monomials times ``Omega**(-2 d)``.
"""

from __future__ import annotations

import math

import numpy as np

from attitude_predictor.core.series.kernels import (
    _ASYMMETRY,
    _IX,
    _IY,
    _IZ,
    _K,
    _SIGN,
    ROW_CENTRE,
    ROW_RADIUS,
    ROW_SPIN,
    ROW_STATE,
    BoolArray,
    ComplexArray,
    FloatArray,
    IntArray,
    _contracted_offsets,
    _inline,
    _jit,
    _offsets,
)

__all__ = [
    "contract",
    "contracted_size",
    "rectify",
    "rectify_contracted",
    "rectify_scratch_size",
]


@_jit
def rectify(omega: FloatArray, quaternion: FloatArray, torque: FloatArray, ints: IntArray,
            floats: FloatArray, values: ComplexArray, rows: ComplexArray,
            finite: BoolArray) -> None:
    """Rows of ``M`` states: ``omega (M, 3)`` (``omega[:, 2] > 0``), ``quaternion (M, 4)``
    (x, y, z, w) and ``torque (M, 3)``, paper frame. ``finite[m]``: every state
    coefficient of row ``m`` is finite."""
    _, _, _, _, exponents_at, indptr_at, columns_at = _offsets(ints)
    n_state, n_mono, n_symbols = ints[1], ints[2], ints[3]
    n_rows = 4 * n_state + 2 * ints[0]
    scratch = np.empty(rectify_scratch_size(ints), dtype=np.complex128)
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


@_inline
def rectify_scratch_size(ints: IntArray) -> int:
    """Complex scratch :func:`rectify`, :func:`contract` and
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
    """:func:`rectify` of states under the torque :func:`contract` put into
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
