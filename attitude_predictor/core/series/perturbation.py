"""The van der Ha (1985) perturbation solution for constant body-fixed torque.

Everything here is in the paper's principal frame (z = spin axis, spin rate > 0,
``Iy >= Ix``) and in the paper's variables. With the scale ``omega = Omega`` in
eq. (5) (it is bookkeeping only, so a zero initial transverse rate is fine) the
non-dimensional rates are ``x = w_x / (Omega sqrt k)``, ``y = w_y sqrt k / Omega``,
``z = w_z / Omega``, and, with ``s = +1`` (major axis) or ``-1`` (minor axis), eq. (9)
reads, ``'`` being d/d tau with ``tau = K Omega int z dt`` (eq. 8)::

    u' = c / z + s i u,   u = x + i y,  c = xi + i eta          (13)
    z' = (zeta - kappa x y) / z                                  (9), (11)
    t' = 1 / (K Omega z)                                          (14)

and the Euler parameters ``rho = alpha + i beta``, ``sigma = gamma + i delta`` obey
eq. (36). Both axes are solved directly in these variables, so no Appendix
substitution is needed (for the minor axis it would be wrong for the attitude,
see docs/derivation.md). The series ``u = u0 + u1 + u2 + ...`` (eq. 15) and the Euler-parameter
series are produced order by order with :mod:`attitude_predictor.core.series.exppoly`;
eqs. (17), (20), (22)-(27) and (37), (41)-(43) are what it gives for the major axis
(checked in the tests).

Work is split in two: :func:`compile_solution` derives the series once per body
and order and turns it into matrices over a basis ``tau**n exp(i (a + b w) tau)``;
:meth:`CompiledSolution.rectify` turns one state into coefficients (monomials, then
one matrix product), and :meth:`Segment.evaluate` evaluates them on a time grid
(time inversion by Newton iteration from eq. 29, then the basis from two complex
exponentials per point, combined with the coefficients). The run-time loops are
compiled (:mod:`attitude_predictor.core.series.kernels`); :meth:`CompiledSolution.
rectify_batch` and :class:`SegmentBatch` run them over many states at once, and a
single state is a batch of one.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from attitude_predictor.core.dynamics import nutation_period
from attitude_predictor.core.rigid_body import IntermediateAxisSpinError
from attitude_predictor.core.series import evaluation, kernels, rectification
from attitude_predictor.core.series import exppoly as ep

__all__ = [
    "MAX_ATTITUDE_ORDER",
    "MAX_RATE_ORDER",
    "BodyConstants",
    "CompiledSolution",
    "Segment",
    "SegmentBatch",
    "body_constants",
    "body_constants_many",
    "compile_by_derivation",
    "compile_solution",
    "compile_solutions",
    "derive_series",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

MAX_RATE_ORDER = 2
MAX_ATTITUDE_ORDER = 2
_NEWTON_ITERATIONS = 6


@dataclass(frozen=True)
class BodyConstants:
    """Inertia parameters of the paper's frame, eqs. (1), (3), (4), (7), (12), (36)."""

    ix: float
    iy: float
    iz: float
    kx: float  # (Iz - Iy)/Ix, eq. (1)
    ky: float  # (Iz - Ix)/Iy
    kz: float  # (Iy - Ix)/Iz
    big_k: float  # K = sqrt(kx ky): nutation frequency / spin rate, eq. (3)
    k: float  # asymmetry ratio sqrt(kx/ky), eq. (4)
    w: float  # 1/(2K), eq. (36)
    kappa: float  # kz/K, eq. (12) corrected
    sign: int  # +1: spin about the major axis, -1: minor axis (eq. 7)


def body_constants(ix: float, iy: float, iz: float) -> BodyConstants:
    """Constants for principal moments in the paper's order (``Iy >= Ix``, z = spin)."""
    if iy < ix:
        raise ValueError(f"paper frame needs Iy >= Ix, got Ix={ix}, Iy={iy}")
    kx = (iz - iy) / ix
    ky = (iz - ix) / iy
    kz = (iy - ix) / iz
    if kx * ky <= 0.0:
        if kx * ky < 0.0:
            raise IntermediateAxisSpinError(
                f"spin about the intermediate axis (Ix={ix:g}, Iy={iy:g}, Iz={iz:g} kg m^2) "
                "is unstable and outside the perturbation theory"
            )
        raise ValueError(
            f"spin axis moment Iz={iz:g} equals an equatorial moment (K = 0): "
            "no nutation frequency, the perturbation solution does not apply"
        )
    big_k = math.sqrt(kx * ky)
    return BodyConstants(
        ix=ix, iy=iy, iz=iz, kx=kx, ky=ky, kz=kz, big_k=big_k,
        k=math.sqrt(kx / ky), w=1.0 / (2.0 * big_k), kappa=kz / big_k,
        sign=1 if kx > 0 else -1,
    )


def body_constants_many(moments: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """:func:`body_constants` of ``D`` bodies ``(D, 3)`` (paper-frame ``Ix, Iy, Iz``) as
    arrays, the same arithmetic: the plan's ``floats`` ``(D, 7)`` (``K, k, w, sign, Ix,
    Iy, Iz``, as :func:`_constants`) and ``kappa`` ``(D,)``. Raises as
    :func:`body_constants` for the first body it rejects."""
    m = np.asarray(moments, dtype=np.float64).reshape(-1, 3)
    ix, iy, iz = m[:, 0], m[:, 1], m[:, 2]
    kx = (iz - iy) / ix
    ky = (iz - ix) / iy
    kz = (iy - ix) / iz
    bad = (iy < ix) | ~(kx * ky > 0.0)
    if np.any(bad):
        body_constants(*(float(v) for v in m[int(np.flatnonzero(bad)[0])]))  # raises
    big_k = np.sqrt(kx * ky)
    floats = np.empty((len(m), 7))
    floats[:, 0] = big_k
    floats[:, 1] = np.sqrt(kx / ky)
    floats[:, 2] = 1.0 / (2.0 * big_k)
    floats[:, 3] = np.where(kx > 0, 1.0, -1.0)
    floats[:, 4:] = m
    return floats, kz / big_k


def _symbols() -> dict[str, ep.ExpPoly]:
    return {name: {(0, 0, 0): ep.symbol(name)} for name in ep.SYMBOLS}


def _inverse(e: ep.ExpPoly, max_degree: int) -> ep.ExpPoly:
    """``1 / (1 + e)`` truncated at ``max_degree`` (e has order >= 1)."""
    one: ep.ExpPoly = {(0, 0, 0): ep.constant(1.0)}
    out = dict(one)
    power = dict(one)
    for _ in range(max_degree):
        power = ep.mul(power, ep.scale(e, -1.0), max_degree)
        out = ep.add(out, power)
    return ep.truncate(out, max_degree)


def derive_series(bc: BodyConstants, rate_order: int, attitude_order: int) -> dict[str, ep.ExpPoly]:
    """The perturbation series as exponential polynomials in the state symbols.

    Returns ``u`` (orders 0..rate_order, perturbation degree <= rate_order + 1), ``z``
    (1 + z1 + ... + z_rate_order), ``T = K Omega t(tau)`` and its derivative ``dT``
    (time series to order ``max(rate_order, attitude_order)``), and ``rho``, ``sigma``
    (orders 0..attitude_order). Orders are per eq. (15): a term of order n has
    perturbation degree n+1 in ``u`` and n in ``z``, ``t`` and the Euler parameters.
    """
    return _derive(bc.sign, bc.w, bc.kappa, bc.k, _factor(bc.w, bc.k), rate_order,
                   attitude_order)


def _factor(w: float, k: float) -> complex:
    """``i w / sqrt k``, the factor of eq. (36) in ``p = rho + sigma``, ``q = rho - sigma``."""
    return 1j * w / math.sqrt(k)


def _number(value: Any) -> ep.Poly:
    """A body number as a coefficient (a float, or a traced number: see ``tape``)."""
    return {(0,) * len(ep.SYMBOLS): value}


def _derive(s: int, w: Any, kappa: Any, k: Any, factor: Any, rate_order: int,
            attitude_order: int) -> dict[str, ep.ExpPoly]:
    """:func:`derive_series` for the sign ``s`` and the body numbers ``w``, ``kappa``,
    ``k`` and ``factor`` (floats, or :class:`~attitude_predictor.core.series.tape.Traced`:
    the same arithmetic either way)."""
    sym = _symbols()
    c, zeta = sym["c"], sym["zeta"]
    n_max = max(rate_order, attitude_order)
    # u0 = (U0 - s i c) exp(s i tau) + s i c, eq. (17)
    u_total = ep.add(ep.shift(sym["R"], s, 0), ep.scale(c, s * 1j))
    u_parts = [u_total]
    z_parts: list[ep.ExpPoly] = [{(0, 0, 0): ep.constant(1.0)}]
    excess: ep.ExpPoly = {}  # z - 1
    for n in range(1, n_max + 1):
        inv_z = _inverse(excess, n - 1)
        x = ep.scale(ep.add(u_total, ep.conj(u_total)), 0.5)
        y = ep.scale(ep.add(u_total, ep.scale(ep.conj(u_total), -1.0)), -0.5j)
        xy = ep.mul(ep.mul(x, y, n), inv_z, n)
        z_rhs = ep.add(ep.mul(zeta, inv_z, n), ep.scale(xy, _number(-kappa)))
        z_n = ep.integrate0(ep.degree_part(z_rhs, n), w)  # eqs. (19), (21): z_n(0) = 0
        z_parts.append(z_n)
        excess = ep.add(excess, z_n)
        inv_z = _inverse(excess, n)
        u_n = ep.solve_forced(ep.degree_part(ep.mul(c, inv_z, n + 1), n + 1), s, 0, w)
        u_parts.append(u_n)
        u_total = ep.add(u_total, u_n)
    time_order = n_max
    inv_z_time = _inverse(ep.add(*z_parts[1: time_order + 1]) if time_order else {}, time_order)
    series: dict[str, ep.ExpPoly] = {
        "u": ep.add(*u_parts[: rate_order + 1]),
        "z": ep.add(*z_parts[: rate_order + 1]),
        "T": ep.integrate0(inv_z_time, w),  # K Omega t(tau), eqs. (17), (20), (24)
        "dT": inv_z_time,
    }
    # Euler parameters, eq. (36) in p = rho + sigma, q = rho - sigma:
    #   p' = i w p + g- q,  q' = -i w q + g+ p,  g(+/-) = (i w / sqrt k)(1/z)(k x +/- i y)
    u_att = ep.add(*u_parts[:attitude_order]) if attitude_order else {}
    x = ep.scale(ep.add(u_att, ep.conj(u_att)), 0.5)
    y = ep.scale(ep.add(u_att, ep.scale(ep.conj(u_att), -1.0)), -0.5j)
    inv_z_att = _inverse(ep.add(*z_parts[1:attitude_order]) if attitude_order > 1 else {},
                         max(attitude_order - 1, 0))
    g_minus = ep.scale(ep.mul(inv_z_att, ep.add(ep.scale(x, _number(k)), ep.scale(y, -1j))),
                       _number(factor))
    g_plus = ep.scale(ep.mul(inv_z_att, ep.add(ep.scale(x, _number(k)), ep.scale(y, 1j))),
                      _number(factor))
    a, b = sym["A"][(0, 0, 0)], sym["B"][(0, 0, 0)]
    p_total: ep.ExpPoly = {(0, 0, 1): ep.poly_combine(a, b, 1.0)}  # eq. (37)
    q_total: ep.ExpPoly = {(0, 0, -1): ep.poly_combine(a, b, -1.0)}
    for n in range(1, attitude_order + 1):
        p_n = ep.solve_forced(ep.degree_part(ep.mul(g_minus, q_total, n), n), 0, 1, w)
        q_n = ep.solve_forced(ep.degree_part(ep.mul(g_plus, p_total, n), n), 0, -1, w)
        p_total, q_total = ep.add(p_total, p_n), ep.add(q_total, q_n)
    series["rho"] = ep.scale(ep.add(p_total, q_total), 0.5)
    series["sigma"] = ep.scale(ep.add(p_total, ep.scale(q_total, -1.0)), 0.5)
    return series


def _group(series: list[ep.ExpPoly], monomials: dict[ep.Monomial, int],
           coefficient: Callable[[Any], complex]) -> tuple[NDArray[np.int64], ComplexArray]:
    """Outputs sharing one basis ``tau**n exp(i (a + b w) tau)``: the basis table ``(3,
    n_basis)`` (rows ``n``, ``a``, ``b``) and the matrix ``(n_out * n_basis, n_mono)``
    from monomials to coefficients."""
    keys = sorted({k for e in series for k in e})
    index = {k: i for i, k in enumerate(keys)}
    matrix = np.zeros((len(series), len(keys), len(monomials)), dtype=np.complex128)
    for o, e in enumerate(series):
        for k, poly in e.items():
            for m, v in poly.items():
                matrix[o, index[k], monomials[m]] += coefficient(v)
    table = np.array(keys, dtype=np.int64).reshape(len(keys), 3).T.copy()
    return table, matrix.reshape(len(series) * len(keys), len(monomials))


def _rows(values: ArrayLike, width: int, count: int, name: str) -> FloatArray:
    """``values`` as a C-contiguous ``(count, width)`` float array (a ``(width,)`` is shared)."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.shape == (width,):
        arr = np.broadcast_to(arr, (count, width))
    if arr.shape != (count, width):
        raise ValueError(f"{name} must have shape ({count}, {width}) or ({width},), "
                         f"got {arr.shape}")
    return np.ascontiguousarray(arr)


@dataclass(frozen=True)
class CompiledSolution:
    """The series of one body and order pair, ready for fast evaluation."""

    constants: BodyConstants
    rate_order: int
    attitude_order: int
    exponents: NDArray[np.int64]  # (n_mono, n_symbols)
    plan: kernels.Plan  # basis tables, monomial-to-coefficient matrix, body constants

    def rectify(self, omega: FloatArray, quaternion: FloatArray, torque: FloatArray) -> Segment:
        """Coefficients for a state in the paper frame (``omega[2] > 0``; q as x, y, z, w)."""
        w = np.asarray(omega, dtype=np.float64)
        spin = float(w[2])
        if not spin > 0.0:
            raise ValueError(f"spin rate in the paper frame must be positive, got {spin}")
        rows, finite = self._rectify(w.reshape(1, 3),
                                     np.asarray(quaternion, dtype=np.float64).reshape(1, 4),
                                     np.asarray(torque, dtype=np.float64).reshape(1, 3))
        return Segment._from_row(self, rows, bool(finite[0]))

    def rectify_batch(self, omega: ArrayLike, quaternion: ArrayLike,
                      torque: ArrayLike) -> SegmentBatch:
        """Coefficients for ``M`` states at once (paper frame, as :meth:`rectify`).

        ``omega`` ``(M, 3)`` with ``omega[:, 2] > 0``, ``quaternion`` ``(M, 4)`` (x, y, z,
        w), ``torque`` ``(M, 3)`` or one ``(3,)`` for all.
        """
        w = np.asarray(omega, dtype=np.float64)
        if w.ndim != 2 or w.shape[1] != 3:
            raise ValueError(f"omega must have shape (M, 3), got {w.shape}")
        if not np.all(w[:, 2] > 0.0):
            raise ValueError("spin rates in the paper frame must be positive, got minimum "
                             f"{np.min(w[:, 2])}")
        count = len(w)
        rows, finite = self._rectify(np.ascontiguousarray(w),
                                     _rows(quaternion, 4, count, "quaternion"),
                                     _rows(torque, 3, count, "torque"))
        return SegmentBatch(solution=self, rows=rows, finite=finite)

    def _rectify(self, omega: FloatArray, quaternion: FloatArray,
                 torque: FloatArray) -> tuple[ComplexArray, NDArray[np.bool_]]:
        plan = self.plan
        rows = np.empty((len(omega), plan.row_length), dtype=np.complex128)
        finite = np.empty(len(omega), dtype=np.bool_)
        rectification.rectify(omega, quaternion, torque, plan.ints, plan.floats, plan.values, rows,
                        finite)
        return rows, finite


def _state_views(plan: kernels.Plan, rows: ComplexArray) -> tuple[ComplexArray, ComplexArray]:
    """Views of rows ``(M, L)`` as state ``(M, 4, n_state)`` and time ``(M, 2, n_time)``
    coefficients."""
    split = kernels.ROW_STATE + 4 * plan.n_state
    return (rows[:, kernels.ROW_STATE: split].reshape(-1, 4, plan.n_state),
            rows[:, split:].reshape(-1, 2, plan.n_time))


@dataclass(frozen=True)
class Segment:
    """The solution from one rectification epoch: coefficients of one state."""

    solution: CompiledSolution
    spin: float  # Omega = w_z(0), rad/s
    radius: complex  # R = U0 - s i c: zeroth-order circle, eqs. (17)-(18)
    centre: complex  # s i c
    state_coefficients: ComplexArray  # (4, n_basis): u, z, rho, sigma
    time_coefficients: ComplexArray  # (2, n_basis): T, dT
    finite: bool = True  # every state coefficient is finite (as computed by rectify)
    row: ComplexArray | None = field(default=None, repr=False, compare=False)  # (1, L)

    @classmethod
    def _from_row(cls, solution: CompiledSolution, rows: ComplexArray, finite: bool) -> Segment:
        """The segment of ``rows`` ``(1, L)`` (its coefficients are views of it)."""
        plan = solution.plan
        split = kernels.ROW_STATE + 4 * plan.n_state
        spin, radius, centre = rows[0, : kernels.ROW_STATE].tolist()
        return cls(solution=solution, spin=spin.real, radius=radius, centre=centre,
                   state_coefficients=rows[0, kernels.ROW_STATE: split].reshape(4, plan.n_state),
                   time_coefficients=rows[0, split:].reshape(2, plan.n_time), finite=finite,
                   row=rows)

    def _row(self) -> ComplexArray:
        if self.row is not None:
            return self.row
        return np.concatenate([[self.spin, self.radius, self.centre],
                               self.state_coefficients.ravel(),
                               self.time_coefficients.ravel()]).astype(np.complex128)[None]

    @property
    def nutation_period(self) -> float:
        """2 pi / (K Omega), s (tau = 2 pi is one nutation period, eq. 17)."""
        return float(nutation_period(self.solution.constants.big_k, self.spin))

    def evaluate(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Rates (N, 3), unit quaternions (N, 4; x y z w) and tau (N,) at times t after epoch.

        The three are views of one ``(N, 8)`` array (:meth:`evaluate_into`).
        """
        times = np.ascontiguousarray(t, dtype=np.float64).reshape(-1)
        out = np.empty((len(times), 8))
        self.evaluate_into(times, out)
        return out[:, :3], out[:, 3:7], out[:, 7]

    def evaluate_into(self, times: FloatArray, out: FloatArray, *, time_offset: float = 0.0,
                      spin_angle_offset: float | None = None) -> None:
        """The state at ``times - time_offset`` into ``out`` ``(N, 8)``: rates (3), unit
        quaternion (4; x, y, z, w) and tau, or, given ``spin_angle_offset``, that plus the
        spin angle ``tau / K`` (``int w_z dt``, eq. 8). ``times`` and ``out`` must be
        C-contiguous float64."""
        if spin_angle_offset is None:
            angle_offset, divisor = 0.0, 1.0
        else:
            angle_offset, divisor = spin_angle_offset, self.solution.constants.big_k
        plan = self.solution.plan
        evaluation.evaluate(times[None], time_offset, angle_offset, divisor, self._row(),
                         plan.ints, plan.floats, out[None])

    def max_zeroth_order_transverse(self, tau_max: float, samples: int) -> float:
        """The largest zeroth-order transverse rate (rad/s, eq. 17) on ``linspace(0, tau_max,
        samples)``."""
        out = np.empty(1)
        kernels.max_zeroth_order_transverse(tau_max, samples, self._row(),
                                            self.solution.plan.floats, out)
        return float(out[0])


@dataclass(frozen=True)
class SegmentBatch:
    """Coefficients of ``M`` states of one body (:meth:`CompiledSolution.rectify_batch`)."""

    solution: CompiledSolution
    rows: ComplexArray  # (M, L): packed as in attitude_predictor.core.series.kernels
    finite: NDArray[np.bool_]  # (M,): every state coefficient is finite

    def __len__(self) -> int:
        return len(self.rows)

    @property
    def spin(self) -> FloatArray:
        """Omega = w_z(0) of each state, rad/s ``(M,)``."""
        return np.asarray(self.rows[:, kernels.ROW_SPIN].real, dtype=np.float64)

    @property
    def state_coefficients(self) -> ComplexArray:
        """``(M, 4, n_basis)``: u, z, rho, sigma (a view of :attr:`rows`)."""
        return _state_views(self.solution.plan, self.rows)[0]

    @property
    def time_coefficients(self) -> ComplexArray:
        """``(M, 2, n_basis)``: T, dT (a view of :attr:`rows`)."""
        return _state_views(self.solution.plan, self.rows)[1]

    @property
    def nutation_period(self) -> FloatArray:
        """``(M,)`` s."""
        return np.asarray(nutation_period(self.solution.constants.big_k, self.spin),
                          dtype=np.float64)

    def max_zeroth_order_transverse(self, tau_max: float, samples: int) -> FloatArray:
        """``(M,)``: :meth:`Segment.max_zeroth_order_transverse` of every state."""
        out = np.empty(len(self))
        kernels.max_zeroth_order_transverse(tau_max, samples, self.rows,
                                            self.solution.plan.floats, out)
        return out

    def segment(self, index: int) -> Segment:
        """State ``index`` as a :class:`Segment`."""
        return Segment._from_row(self.solution, self.rows[index: index + 1],
                                 bool(self.finite[index]))

    def evaluate(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Rates ``(M, N, 3)``, unit quaternions ``(M, N, 4)`` and tau ``(M, N)``, views of
        one ``(M, N, 8)`` array. ``t`` (s after each epoch) is ``(N,)`` for all states or
        ``(M, N)``, one row each."""
        times = self._times(t)
        out = np.empty((len(self), times.shape[1], 8))
        self.evaluate_into(times, out)
        return out[..., :3], out[..., 3:7], out[..., 7]

    def evaluate_into(self, t: ArrayLike, out: FloatArray) -> None:
        """:meth:`evaluate` into a C-contiguous ``(M, N, 8)`` array: rates (3), quaternion
        (4; x, y, z, w), tau."""
        times = self._times(t)
        if out.shape != (len(self), times.shape[1], 8) or not out.flags.c_contiguous:
            raise ValueError(f"out must be a C-contiguous ({len(self)}, {times.shape[1]}, 8) "
                             f"array, got {out.shape}")
        plan = self.solution.plan
        evaluation.evaluate(times, 0.0, 0.0, 1.0, self.rows, plan.ints, plan.floats, out)

    def _times(self, t: ArrayLike) -> FloatArray:
        times = np.asarray(t, dtype=np.float64)
        times = np.ascontiguousarray(times.reshape(1, -1) if times.ndim <= 1 else times)
        if times.ndim != 2 or times.shape[0] not in (1, len(self)):
            raise ValueError(f"times must have shape (N,) or ({len(self)}, N), "
                             f"got {times.shape}")
        return times


def _check_orders(rate_order: int, attitude_order: int) -> None:
    # Orders above the public ones are compiled for the truncation-error estimate (rates
    # two above: without axial torque every odd order of the rates vanishes).
    if rate_order not in range(MAX_RATE_ORDER + 3):
        raise ValueError(f"rate_order must be 0..{MAX_RATE_ORDER + 2}, got {rate_order}")
    if attitude_order not in range(MAX_ATTITUDE_ORDER + 2):
        raise ValueError(
            f"attitude_order must be 0..{MAX_ATTITUDE_ORDER + 1}, got {attitude_order}")


def _constants(bc: BodyConstants) -> FloatArray:
    """The plan's ``floats`` (layout: :mod:`attitude_predictor.core.series.kernels`)."""
    return np.array([bc.big_k, bc.k, bc.w, bc.sign, bc.ix, bc.iy, bc.iz])


def _pack(series: dict[str, ep.ExpPoly], constants: FloatArray,
          coefficient: Callable[[Any], complex]) -> tuple[NDArray[np.int64], kernels.Plan]:
    """The monomial exponents and the plan of a derived series; each matrix entry is
    ``coefficient(c)`` of the series coefficient ``c``."""
    monomials: dict[ep.Monomial, int] = {}
    for e in series.values():
        for poly in e.values():
            for m in poly:
                monomials.setdefault(m, len(monomials))
    exponents = np.array(list(monomials), dtype=np.int64).reshape(len(monomials), len(ep.SYMBOLS))
    state_table, state_matrix = _group([series[k] for k in ("u", "z", "rho", "sigma")],
                                       monomials, coefficient)
    time_table, time_matrix = _group([series["T"], series["dT"]], monomials, coefficient)
    return exponents, kernels.pack_plan(
        time_table=time_table, state_table=state_table, time_matrix=time_matrix,
        state_matrix=state_matrix, exponents=exponents, constants=constants,
        newton_iterations=_NEWTON_ITERATIONS)


def compile_by_derivation(ix: float, iy: float, iz: float, rate_order: int,
                          attitude_order: int) -> CompiledSolution:
    """Derive the series for this body with numbers and compile it (not cached): the
    readable path, the oracle of :func:`compile_solution`."""
    _check_orders(rate_order, attitude_order)
    bc = body_constants(ix, iy, iz)
    exponents, plan = _pack(derive_series(bc, rate_order, attitude_order), _constants(bc),
                            complex)
    return CompiledSolution(constants=bc, rate_order=rate_order,
                            attitude_order=attitude_order, exponents=exponents, plan=plan)


_SOLUTIONS: OrderedDict[tuple[float, float, float, int, int], CompiledSolution] = OrderedDict()
_SOLUTIONS_KEPT = 1024
_SOLUTIONS_LOCK = threading.Lock()


def compile_solution(ix: float, iy: float, iz: float, rate_order: int,
                     attitude_order: int) -> CompiledSolution:
    """The compiled series for a body (paper-frame moments) and orders (the last
    ``1024`` kept).

    The same numbers as :func:`compile_by_derivation`, from the derivation's recorded
    arithmetic (:mod:`attitude_predictor.core.series.structure`): microseconds for a new
    body once the structure of its orders, sign and resonance class is known.
    """
    return compile_solutions([(ix, iy, iz)], rate_order, attitude_order)[0]


def compile_solutions(moments: Sequence[tuple[float, float, float]], rate_order: int,
                      attitude_order: int) -> list[CompiledSolution]:
    """:func:`compile_solution` for many bodies, the new ones filled together."""
    from attitude_predictor.core.series import structure  # (it builds on this module)

    _check_orders(rate_order, attitude_order)
    keys = [(float(ix), float(iy), float(iz), rate_order, attitude_order)
            for ix, iy, iz in moments]
    with _SOLUTIONS_LOCK:
        found = [_SOLUTIONS.get(key) for key in keys]
    missing = [i for i, f in enumerate(found) if f is None]
    if missing:
        constants = [body_constants(*keys[i][:3]) for i in missing]
        for i, solution in zip(missing, structure.fill(constants, rate_order, attitude_order),
                               strict=True):
            found[i] = solution
    solutions = [f for f in found if f is not None]
    with _SOLUTIONS_LOCK:
        for key, solution in zip(keys, solutions, strict=True):
            _SOLUTIONS[key] = solution
            _SOLUTIONS.move_to_end(key)
        while len(_SOLUTIONS) > _SOLUTIONS_KEPT:
            _SOLUTIONS.popitem(last=False)
    return solutions


def clear_solution_cache() -> None:
    """Forget every compiled body (the next :func:`compile_solution` of each is a new one)."""
    with _SOLUTIONS_LOCK:
        _SOLUTIONS.clear()
