"""Exact algebra of exponential polynomials with symbolic coefficients.

An :data:`ExpPoly` is a finite sum ``sum c_k(p) * tau**n_k * exp(i f_k tau)`` where the
frequency ``f_k = a_k + b_k * w`` is kept as the integer pair ``(a_k, b_k)`` (``w`` is
the body's ``1/(2K)``, eq. 36) and the coefficient ``c_k(p)`` is a polynomial with
complex numeric coefficients in the symbols :data:`SYMBOLS` (the state of one
rectification). Sums, products, conjugates and the integrals ``int_0^tau`` of such
sums are again such sums, computed term by term (docs/derivation.md). The
perturbation solution is derived with it once per body; at run time only numbers
flow (see :mod:`attitude_predictor.core.series.perturbation`).

Symbols, each of perturbation order one except ``A`` and ``B`` (order zero):

- ``R``, ``Rc``: ``R = U0 - s i c`` (centre-relative initial transverse rate, eq. 17)
  and its conjugate,
- ``c``, ``cc``: ``c = xi + i eta`` (eq. 13) and its conjugate,
- ``zeta``: axial torque constant (eqs. 11-12, real),
- ``A``, ``B``: initial Euler parameters ``alpha + i beta`` and ``gamma + i delta``
  (eq. 37).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "SYMBOLS",
    "ExpPoly",
    "Key",
    "Monomial",
    "Poly",
    "add",
    "conj",
    "constant",
    "degree_part",
    "derivative",
    "evaluate",
    "integrate0",
    "mul",
    "poly_combine",
    "scale",
    "shift",
    "solve_forced",
    "symbol",
    "truncate",
]

SYMBOLS = ("R", "Rc", "c", "cc", "zeta", "A", "B")
_ORDER_ONE = (1, 1, 1, 1, 1, 0, 0)  # perturbation order carried by each symbol
_CONJ_PERMUTATION = (1, 0, 3, 2, 4)

ComplexArray = NDArray[np.complex128]
Monomial = tuple[int, ...]
Poly = dict[Monomial, complex]
Key = tuple[int, int, int]  # (power of tau, a, b): tau**n * exp(i (a + b w) tau)
ExpPoly = dict[Key, Poly]

# Integration of tau**n exp(i f tau) divides by f**(n+1). When |f| is this small
# (near a resonance such as 2w - 1 = 0 for a thin disc, or w - 1 = 0 at K = 1/2)
# the limit form is used: exp(i f tau) is expanded in its Taylor series to
# _TAYLOR_TERMS terms before integrating, exact as f -> 0 and accurate to
# (|f| tau)^12 / 12! (below 1e-13 for tau < 400, about 60 nutation periods).
SMALL_FREQUENCY = 1e-3
_TAYLOR_TERMS = 12
_DROP = 0.0  # coefficients exactly zero are dropped


def _degree(m: Monomial) -> int:
    return sum(e * o for e, o in zip(m, _ORDER_ONE, strict=True))


def symbol(name: str) -> Poly:
    exps = [0] * len(SYMBOLS)
    exps[SYMBOLS.index(name)] = 1
    return {tuple(exps): 1.0 + 0j}


def constant(value: complex) -> Poly:
    return {(0,) * len(SYMBOLS): complex(value)}


def _poly_add_into(target: Poly, p: Poly, factor: complex = 1.0) -> None:
    for m, v in p.items():
        target[m] = target.get(m, 0j) + factor * v


def poly_combine(p: Poly, q: Poly, factor: complex) -> Poly:
    """``p + factor * q``."""
    out = dict(p)
    _poly_add_into(out, q, factor)
    return out


def _poly_mul(p: Poly, q: Poly, max_degree: int | None) -> Poly:
    out: Poly = {}
    for m1, v1 in p.items():
        d1 = _degree(m1)
        for m2, v2 in q.items():
            if max_degree is not None and d1 + _degree(m2) > max_degree:
                continue
            m = tuple(a + b for a, b in zip(m1, m2, strict=True))
            out[m] = out.get(m, 0j) + v1 * v2
    return out


def _clean(e: ExpPoly) -> ExpPoly:
    out: ExpPoly = {}
    for k, p in e.items():
        kept = {m: v for m, v in p.items() if abs(v) > _DROP}
        if kept:
            out[k] = kept
    return out


def add(*terms: ExpPoly) -> ExpPoly:
    out: defaultdict[Key, Poly] = defaultdict(dict)
    for e in terms:
        for k, p in e.items():
            _poly_add_into(out[k], p)
    return _clean(dict(out))


def scale(e: ExpPoly, factor: complex | Poly) -> ExpPoly:
    poly = factor if isinstance(factor, dict) else constant(factor)
    return _clean({k: _poly_mul(p, poly, None) for k, p in e.items()})


def mul(e1: ExpPoly, e2: ExpPoly, max_degree: int | None = None) -> ExpPoly:
    """Product, dropping monomials of perturbation order above ``max_degree``."""
    out: defaultdict[Key, Poly] = defaultdict(dict)
    for (n1, a1, b1), p1 in e1.items():
        for (n2, a2, b2), p2 in e2.items():
            _poly_add_into(out[(n1 + n2, a1 + a2, b1 + b2)], _poly_mul(p1, p2, max_degree))
    return _clean(dict(out))


def shift(e: ExpPoly, a: int, b: int) -> ExpPoly:
    """Multiply by ``exp(i (a + b w) tau)``."""
    return {(n, fa + a, fb + b): dict(p) for (n, fa, fb), p in e.items()}


def conj(e: ExpPoly) -> ExpPoly:
    """Complex conjugate, with the symbols taken as conjugate pairs (R, Rc), (c, cc)."""
    out: ExpPoly = {}
    for (n, a, b), p in e.items():
        q: Poly = {}
        for m, v in p.items():
            if m[5] or m[6]:
                raise ValueError("conjugate of an expression in A or B is not represented")
            cm = (*(m[i] for i in _CONJ_PERMUTATION), 0, 0)
            q[cm] = q.get(cm, 0j) + v.conjugate()
        out[(n, -a, -b)] = q
    return out


def degree_part(e: ExpPoly, degree: int) -> ExpPoly:
    """The terms of perturbation order exactly ``degree``."""
    return _clean({k: {m: v for m, v in p.items() if _degree(m) == degree} for k, p in e.items()})


def truncate(e: ExpPoly, max_degree: int) -> ExpPoly:
    return _clean({k: {m: v for m, v in p.items() if _degree(m) <= max_degree}
                   for k, p in e.items()})


def derivative(e: ExpPoly, w: float) -> ExpPoly:
    out: defaultdict[Key, Poly] = defaultdict(dict)
    for (n, a, b), p in e.items():
        f = a + b * w
        if f != 0.0:
            _poly_add_into(out[(n, a, b)], p, 1j * f)
        if n > 0:
            _poly_add_into(out[(n - 1, a, b)], p, float(n))
    return _clean(dict(out))


def integrate0(e: ExpPoly, w: float) -> ExpPoly:
    """``int_0^tau e(mu) d mu``, exactly; limit form for |f| < SMALL_FREQUENCY."""
    out: defaultdict[Key, Poly] = defaultdict(dict)
    for (n, a, b), p in e.items():
        f = a + b * w
        if abs(f) < SMALL_FREQUENCY:
            # exp(i f mu) = sum_m (i f mu)^m / m!, then int_0^tau mu^(n+m) = tau^(n+m+1)/(n+m+1)
            for m in range(_TAYLOR_TERMS if f != 0.0 else 1):
                coeff = (1j * f) ** m / math.factorial(m) / (n + m + 1)
                _poly_add_into(out[(n + m + 1, 0, 0)], p, coeff)
            continue
        # int_0^tau mu^n e^{i f mu} = e^{i f tau} sum_j (-1)^j n!/(n-j)! tau^(n-j) / (i f)^(j+1)
        #                             - (-1)^n n! / (i f)^(n+1)
        inv = 1.0 / (1j * f)
        for j in range(n + 1):
            coeff = (-1) ** j * math.factorial(n) / math.factorial(n - j) * inv ** (j + 1)
            _poly_add_into(out[(n - j, a, b)], p, coeff)
        _poly_add_into(out[(0, 0, 0)], p, -((-1) ** n) * math.factorial(n) * inv ** (n + 1))
    return _clean(dict(out))


def evaluate(e: ExpPoly, values: Sequence[complex], tau: ArrayLike, w: float) -> ComplexArray:
    """Numerical value of ``e`` at ``tau`` for symbol values in :data:`SYMBOLS` order."""
    t = np.asarray(tau, dtype=np.float64)
    out = np.zeros(t.shape, dtype=np.complex128)
    for (n, a, b), p in e.items():
        coeff = sum(v * np.prod([complex(x) ** k for x, k in zip(values, m, strict=True)])
                    for m, v in p.items())
        out += coeff * t**n * np.exp(1j * (a + b * w) * t)
    return out


def solve_forced(forcing: ExpPoly, a: int, b: int, w: float) -> ExpPoly:
    """Solution of ``y' = i (a + b w) y + forcing``, ``y(0) = 0``.

    Variation of parameters, as eq. (40): ``y = e^{i f tau} int_0^tau e^{-i f mu} forcing``.
    """
    return shift(integrate0(shift(forcing, -a, -b), w), a, b)
