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
see ERRATA). The series ``u = u0 + u1 + u2 + ...`` (eq. 15) and the Euler-parameter
series are produced order by order with :mod:`attitude_predictor.core.exppoly`;
eqs. (17), (20), (22)-(27) and (37), (41)-(43) are what it gives for the major axis
(checked in the tests).

Work is split in two: :func:`compile_solution` derives the series once per body
and order and turns it into matrices; :meth:`CompiledSolution.rectify` turns one
state into coefficients (one matrix product), and :meth:`Segment.evaluate` evaluates
them on a time grid (time inversion by Newton iteration, then one matrix product).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core import exppoly as ep
from attitude_predictor.core.rigid_body import IntermediateAxisSpinError

__all__ = [
    "MAX_ATTITUDE_ORDER",
    "MAX_RATE_ORDER",
    "BodyConstants",
    "CompiledSolution",
    "Segment",
    "body_constants",
    "compile_solution",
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
    s, w = bc.sign, bc.w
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
        z_rhs = ep.add(ep.mul(zeta, inv_z, n), ep.scale(xy, -bc.kappa))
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
    factor = 1j * w / math.sqrt(bc.k)
    g_minus = ep.scale(ep.mul(inv_z_att, ep.add(ep.scale(x, bc.k), ep.scale(y, -1j))), factor)
    g_plus = ep.scale(ep.mul(inv_z_att, ep.add(ep.scale(x, bc.k), ep.scale(y, 1j))), factor)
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


@dataclass(frozen=True)
class _Group:
    """Outputs sharing one basis tau**n exp(i f tau): coefficients = matrix @ monomials."""

    powers: NDArray[np.int64]  # (n_basis,)
    frequencies: FloatArray  # (n_basis,)
    matrix: ComplexArray  # (n_out * n_basis, n_mono)
    n_out: int

    def basis(self, tau: FloatArray) -> ComplexArray:
        t = tau[:, None]
        return np.asarray(t ** self.powers * np.exp(1j * t * self.frequencies), dtype=np.complex128)


def _group(series: list[ep.ExpPoly], monomials: dict[ep.Monomial, int], w: float) -> _Group:
    keys = sorted({k for e in series for k in e})
    index = {k: i for i, k in enumerate(keys)}
    matrix = np.zeros((len(series), len(keys), len(monomials)), dtype=np.complex128)
    for o, e in enumerate(series):
        for k, poly in e.items():
            for m, v in poly.items():
                matrix[o, index[k], monomials[m]] += v
    return _Group(
        powers=np.array([k[0] for k in keys], dtype=np.int64),
        frequencies=np.array([k[1] + k[2] * w for k in keys], dtype=np.float64),
        matrix=matrix.reshape(len(series) * len(keys), len(monomials)),
        n_out=len(series),
    )


@dataclass(frozen=True)
class CompiledSolution:
    """The series of one body and order pair, ready for fast evaluation."""

    constants: BodyConstants
    rate_order: int
    attitude_order: int
    exponents: NDArray[np.int64]  # (n_mono, n_symbols)
    state_group: _Group  # u, z, rho, sigma
    time_group: _Group  # T, dT

    def rectify(self, omega: FloatArray, quaternion: FloatArray, torque: FloatArray) -> Segment:
        """Coefficients for a state in the paper frame (``omega[2] > 0``; q as x, y, z, w)."""
        bc = self.constants
        spin = float(omega[2])
        if not spin > 0.0:
            raise ValueError(f"spin rate in the paper frame must be positive, got {spin}")
        sqrt_k = math.sqrt(bc.k)
        scale = bc.big_k * spin * spin
        u0 = omega[0] / (spin * sqrt_k) + 1j * omega[1] * sqrt_k / spin  # eq. (5)
        c = torque[0] / (scale * bc.ix * sqrt_k) + 1j * torque[1] * sqrt_k / (scale * bc.iy)  # (10)
        zeta = torque[2] / (scale * bc.iz)  # eqs. (10)-(12)
        r = u0 - bc.sign * 1j * c
        values = np.array([
            r, r.conjugate(), c, c.conjugate(), zeta,
            quaternion[3] + 1j * quaternion[0], quaternion[1] + 1j * quaternion[2],
        ], dtype=np.complex128)
        monomials = np.prod(values[None, :] ** self.exponents, axis=1)
        return Segment(
            solution=self,
            spin=spin,
            radius=complex(r),
            centre=complex(bc.sign * 1j * c),
            state_coefficients=(self.state_group.matrix @ monomials).reshape(
                self.state_group.n_out, -1),
            time_coefficients=(self.time_group.matrix @ monomials).reshape(
                self.time_group.n_out, -1),
        )


@dataclass(frozen=True)
class Segment:
    """The solution from one rectification epoch: coefficients of one state."""

    solution: CompiledSolution
    spin: float  # Omega = w_z(0), rad/s
    radius: complex  # R = U0 - s i c: zeroth-order circle, eqs. (17)-(18)
    centre: complex  # s i c
    state_coefficients: ComplexArray  # (4, n_basis): u, z, rho, sigma
    time_coefficients: ComplexArray  # (2, n_basis): T, dT

    @property
    def nutation_period(self) -> float:
        """2 pi / (K Omega), s (tau = 2 pi is one nutation period, eq. 17)."""
        return 2.0 * math.pi / (self.solution.constants.big_k * self.spin)

    def tau(self, t: FloatArray) -> FloatArray:
        """Invert t(tau) by Newton iteration on the truncated series, eqs. (28)-(29)."""
        bc = self.solution.constants
        target = bc.big_k * self.spin * np.asarray(t, dtype=np.float64)  # tau0 = K Omega t
        group, coeff = self.solution.time_group, self.time_coefficients
        if np.all(coeff[0] == 0):
            return target
        values = (group.basis(target) @ coeff.T).real
        excess, slope = values[:, 0] - target, values[:, 1] - 1.0
        tau = target - excess + slope * excess  # eq. (29): second order in tau(t)
        for _ in range(_NEWTON_ITERATIONS):
            values = (group.basis(tau) @ coeff.T).real
            step = (values[:, 0] - target) / values[:, 1]
            tau = tau - step
            if np.max(np.abs(step), initial=0.0) <= 1e-15 * max(1.0, float(np.max(np.abs(tau)))):
                break
        return np.asarray(tau, dtype=np.float64)

    def evaluate(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Rates (N, 3), unit quaternions (N, 4; x y z w) and tau (N,) at times t after epoch."""
        bc = self.solution.constants
        tau = self.tau(t)
        values = self.solution.state_group.basis(tau) @ self.state_coefficients.T
        u, z, rho, sigma = values[:, 0], values[:, 1].real, values[:, 2], values[:, 3]
        sqrt_k = math.sqrt(bc.k)
        omega = np.column_stack([self.spin * sqrt_k * u.real, self.spin * u.imag / sqrt_k,
                                 self.spin * z])
        q = np.column_stack([rho.imag, sigma.real, sigma.imag, rho.real])
        q /= np.linalg.norm(q, axis=1)[:, None]
        return omega, q, tau

    def zeroth_order_transverse(self, tau: FloatArray) -> FloatArray:
        """Magnitude of the zeroth-order transverse rate (rad/s) at tau, eq. (17)."""
        bc = self.solution.constants
        u0 = self.radius * np.exp(1j * bc.sign * tau) + self.centre
        sqrt_k = math.sqrt(bc.k)
        return np.asarray(self.spin * np.hypot(sqrt_k * u0.real, u0.imag / sqrt_k),
                          dtype=np.float64)


@lru_cache(maxsize=64)
def compile_solution(ix: float, iy: float, iz: float, rate_order: int,
                     attitude_order: int) -> CompiledSolution:
    """Derive and compile the series for a body (paper-frame moments) and orders (cached)."""
    if rate_order not in range(MAX_RATE_ORDER + 1):
        raise ValueError(f"rate_order must be 0..{MAX_RATE_ORDER}, got {rate_order}")
    if attitude_order not in range(MAX_ATTITUDE_ORDER + 1):
        raise ValueError(f"attitude_order must be 0..{MAX_ATTITUDE_ORDER}, got {attitude_order}")
    bc = body_constants(ix, iy, iz)
    series = derive_series(bc, rate_order, attitude_order)
    monomials: dict[ep.Monomial, int] = {}
    for e in series.values():
        for poly in e.values():
            for m in poly:
                monomials.setdefault(m, len(monomials))
    exponents = np.array(list(monomials), dtype=np.int64).reshape(len(monomials), len(ep.SYMBOLS))
    return CompiledSolution(
        constants=bc,
        rate_order=rate_order,
        attitude_order=attitude_order,
        exponents=exponents,
        state_group=_group([series[k] for k in ("u", "z", "rho", "sigma")], monomials, bc.w),
        time_group=_group([series["T"], series["dT"]], monomials, bc.w),
    )
