"""Compiled loops behind :mod:`attitude_predictor.core.perturbation` (numba, cached).

The series of one body is a coefficient matrix over a small basis
``tau**n exp(i (a + b w) tau)`` (see :class:`~attitude_predictor.core.perturbation.
CompiledSolution`). Run time is three loops, each over many states at once (a single
state is a batch of one, so there is one path):

- :func:`rectify`: state -> monomials of the symbols -> coefficients (eqs. 5, 10-12, 17);
- :func:`evaluate`: time -> tau by Newton iteration from eq. (29), then the basis at tau
  (two complex exponentials per point, every other term by multiplication) combined
  with the coefficients, and the paper variables turned into rates and a unit
  quaternion (eq. 5, 30);
- :func:`zeroth_order_transverse`: the validity measure of eq. (17).

A basis table is an int64 array ``(3, n_basis)`` with rows ``n``, ``a``, ``b``.
Numba compiles these on first use and caches the machine code next to this file
(``cache=True``), so later processes load them in milliseconds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["body_frame", "check_times", "evaluate", "rectify", "zeroth_order_transverse"]

_F = TypeVar("_F", bound=Callable[..., Any])

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
IntArray = NDArray[np.int64]


def _jit(function: _F) -> _F:
    compiled: _F = numba.njit(cache=True, nogil=True, error_model="numpy")(function)
    return compiled


@_jit
def _powers(base: complex, low: int, high: int, out: ComplexArray) -> None:
    """``out[j] = base**(low + j)`` for ``j = 0 .. high - low`` (|base| = 1: conj = inverse)."""
    out[-low] = 1.0
    value = 1.0 + 0.0j
    for j in range(1, high + 1):
        value = value * base
        out[j - low] = value
    value = 1.0 + 0.0j
    inverse = base.conjugate()
    for j in range(1, -low + 1):
        value = value * inverse
        out[-low - j] = value


@_jit
def _basis_at(tau: float, w: float, table: IntArray, a_low: int, a_high: int, b_low: int,
              b_high: int, e1: ComplexArray, e2: ComplexArray, tau_powers: FloatArray,
              out: ComplexArray) -> None:
    """The basis ``tau**n exp(i (a + b w) tau)`` at one tau, into ``out``."""
    _powers(complex(math.cos(tau), math.sin(tau)), a_low, a_high, e1)
    if b_high > b_low or b_low != 0:
        _powers(complex(math.cos(w * tau), math.sin(w * tau)), b_low, b_high, e2)
    else:
        e2[0] = 1.0
    power = 1.0
    for n in range(tau_powers.shape[0]):
        tau_powers[n] = power
        power *= tau
    for k in range(table.shape[1]):
        out[k] = tau_powers[table[0, k]] * e1[table[1, k] - a_low] * e2[table[2, k] - b_low]


@_jit
def basis(tau: FloatArray, w: float, table: IntArray, out: ComplexArray) -> None:
    """``out[i, k] = tau[i]**n_k exp(i (a_k + b_k w) tau[i])``."""
    a_low, a_high = min(0, table[1].min()), max(0, table[1].max())
    b_low, b_high = min(0, table[2].min()), max(0, table[2].max())
    e1 = np.empty(a_high - a_low + 1, dtype=np.complex128)
    e2 = np.empty(b_high - b_low + 1, dtype=np.complex128)
    tau_powers = np.empty(table[0].max() + 1)
    for i in range(tau.shape[0]):
        _basis_at(tau[i], w, table, a_low, a_high, b_low, b_high, e1, e2, tau_powers, out[i])


@_jit
def _time_series(tau: float, table: IntArray, coefficients: ComplexArray, a_low: int,
                 a_high: int, e1: ComplexArray, e2: ComplexArray, tau_powers: FloatArray,
                 values: ComplexArray) -> tuple[float, float]:
    """``T(tau)`` and ``dT/dtau`` (real parts) from the time coefficients ``(2, n_basis)``."""
    _basis_at(tau, 0.0, table, a_low, a_high, 0, 0, e1, e2, tau_powers, values)
    big_t = 0.0
    slope = 0.0
    for k in range(table.shape[1]):
        big_t += (coefficients[0, k] * values[k]).real
        slope += (coefficients[1, k] * values[k]).real
    return big_t, slope


@_jit
def rectify(omega: FloatArray, quaternion: FloatArray, torque: FloatArray, moments: FloatArray,
            constants: FloatArray, exponents: IntArray, state_matrix: ComplexArray,
            time_matrix: ComplexArray, radius: ComplexArray, centre: ComplexArray,
            state_coefficients: ComplexArray, time_coefficients: ComplexArray) -> bool:
    """Coefficients of the states ``(M, 3)``, ``(M, 4)`` under torques ``(M, 3)`` (paper frame).

    ``constants`` = (K, k, sign); the rows of ``exponents`` are the monomials of the
    symbols (R, Rc, c, cc, zeta, A, B); ``*_matrix`` map monomials to coefficients.
    Writes ``radius``/``centre`` ``(M,)`` and the coefficients ``(M, n_out * n_basis)``;
    returns whether every coefficient is finite.
    """
    big_k, asym, sign = constants[0], constants[1], constants[2]
    sqrt_k = math.sqrt(asym)
    n_mono, n_sym = exponents.shape
    values = np.empty(n_sym, dtype=np.complex128)
    monomials = np.empty(n_mono, dtype=np.complex128)
    finite = True
    for m in range(omega.shape[0]):
        spin = omega[m, 2]
        scale = big_k * spin * spin
        u0 = complex(omega[m, 0] / (spin * sqrt_k), omega[m, 1] * sqrt_k / spin)  # eq. (5)
        c = complex(torque[m, 0] / (scale * moments[0] * sqrt_k),
                    torque[m, 1] * sqrt_k / (scale * moments[1]))  # eq. (10)
        zeta = torque[m, 2] / (scale * moments[2])  # eqs. (10)-(12)
        r = u0 - sign * 1j * c
        radius[m] = r
        centre[m] = sign * 1j * c
        values[0] = r
        values[1] = r.conjugate()
        values[2] = c
        values[3] = c.conjugate()
        values[4] = zeta
        values[5] = complex(quaternion[m, 3], quaternion[m, 0])
        values[6] = complex(quaternion[m, 1], quaternion[m, 2])
        for j in range(n_mono):
            value = 1.0 + 0.0j
            for s in range(n_sym):
                for _ in range(exponents[j, s]):
                    value = value * values[s]
            monomials[j] = value
        for matrix, out in ((state_matrix, state_coefficients[m]),
                            (time_matrix, time_coefficients[m])):
            for i in range(matrix.shape[0]):
                total = 0.0 + 0.0j
                for j in range(n_mono):
                    total += matrix[i, j] * monomials[j]
                out[i] = total
                if not (math.isfinite(total.real) and math.isfinite(total.imag)):
                    finite = False
    return finite


@_jit
def evaluate(times: FloatArray, offset: float, spin: FloatArray, constants: FloatArray,
             time_table: IntArray, time_coefficients: ComplexArray, state_table: IntArray,
             state_coefficients: ComplexArray, newton_iterations: int, omega: FloatArray,
             quaternion: FloatArray, tau: FloatArray) -> None:
    """Rates, unit quaternions and tau of ``M`` segments at ``times - offset``.

    ``times`` is ``(N,)`` (shared) or ``(M, N)``; ``spin`` ``(M,)``; ``constants`` =
    (K, k, w); coefficients ``(M, 2, n_time)`` and ``(M, 4, n_state)`` (rows: T, dT
    and u, z, rho, sigma). Writes ``omega (M, N, 3)``, ``quaternion (M, N, 4)``
    (x, y, z, w) and ``tau (M, N)``.
    """
    big_k, sqrt_k, w = constants[0], math.sqrt(constants[1]), constants[2]
    t_low, t_high = min(0, time_table[1].min()), max(0, time_table[1].max())
    s_low, s_high = min(0, state_table[1].min()), max(0, state_table[1].max())
    b_low, b_high = min(0, state_table[2].min()), max(0, state_table[2].max())
    e1 = np.empty(max(t_high - t_low, s_high - s_low) + 1, dtype=np.complex128)
    e2 = np.empty(b_high - b_low + 1, dtype=np.complex128)
    tau_powers = np.empty(max(time_table[0].max(), state_table[0].max()) + 1)
    time_basis = np.empty(time_table.shape[1], dtype=np.complex128)
    state_basis = np.empty(state_table.shape[1], dtype=np.complex128)
    n_points = times.shape[-1]
    for m in range(spin.shape[0]):
        rate = big_k * spin[m]
        coefficients = time_coefficients[m]
        invert = False
        for k in range(coefficients.shape[1]):
            if coefficients[0, k] != 0.0:
                invert = True
        state = state_coefficients[m]
        for i in range(n_points):
            t = times[m, i] if times.ndim == 2 else times[i]
            target = rate * (t - offset)  # tau0 = K Omega t
            x = target
            if invert:  # eqs. (28)-(29), then Newton on the truncated series
                big_t, slope = _time_series(target, time_table, coefficients, t_low, t_high,
                                            e1, e2, tau_powers, time_basis)
                excess = big_t - target
                x = target - excess + (slope - 1.0) * excess
                for _ in range(newton_iterations):
                    big_t, slope = _time_series(x, time_table, coefficients, t_low, t_high,
                                                e1, e2, tau_powers, time_basis)
                    step = (big_t - target) / slope
                    x -= step
                    if abs(step) <= 1e-15 * max(1.0, abs(x)):
                        break
            tau[m, i] = x
            _basis_at(x, w, state_table, s_low, s_high, b_low, b_high, e1, e2, tau_powers,
                      state_basis)
            u = 0.0j
            z = 0.0
            rho = 0.0j
            sigma = 0.0j
            for k in range(state_table.shape[1]):
                value = state_basis[k]
                u += state[0, k] * value
                z += (state[1, k] * value).real
                rho += state[2, k] * value
                sigma += state[3, k] * value
            omega[m, i, 0] = spin[m] * sqrt_k * u.real
            omega[m, i, 1] = spin[m] * u.imag / sqrt_k
            omega[m, i, 2] = spin[m] * z
            norm = math.sqrt(rho.imag**2 + sigma.real**2 + sigma.imag**2 + rho.real**2)
            quaternion[m, i, 0] = rho.imag / norm
            quaternion[m, i, 1] = sigma.real / norm
            quaternion[m, i, 2] = sigma.imag / norm
            quaternion[m, i, 3] = rho.real / norm


@_jit
def zeroth_order_transverse(tau: FloatArray, spin: FloatArray, radius: ComplexArray,
                            centre: ComplexArray, sign: float, asymmetry: float,
                            out: FloatArray) -> None:
    """``|w_transverse|`` of the zeroth-order circle (eq. 17) for ``M`` segments at ``tau``."""
    sqrt_k = math.sqrt(asymmetry)
    for m in range(spin.shape[0]):
        for i in range(tau.shape[-1]):
            x = tau[m, i] if tau.ndim == 2 else tau[i]
            u0 = radius[m] * complex(math.cos(sign * x), math.sin(sign * x)) + centre[m]
            out[m, i] = spin[m] * math.hypot(sqrt_k * u0.real, u0.imag / sqrt_k)


@_jit
def check_times(times: FloatArray) -> int:
    """0 if ``times`` are finite, >= 0 and non-decreasing; else 1, 2 or 3 (first failure)."""
    for i in range(times.shape[0]):
        if not math.isfinite(times[i]):
            return 1
    if times.shape[0] and times[0] < 0.0:
        return 2
    for i in range(1, times.shape[0]):
        if times[i] < times[i - 1]:
            return 3
    return 0


@_jit
def body_frame(omega_paper: FloatArray, quaternion_paper: FloatArray, matrix: FloatArray,
               frame_quaternion: FloatArray, moments: FloatArray, torque_index: IntArray,
               torques_paper: FloatArray, omega: FloatArray, quaternion: FloatArray,
               acceleration: FloatArray) -> bool:
    """Paper-frame states to the user's body frame, with Euler's equations (eq. 2).

    ``matrix`` has the paper axes as columns in the body frame; ``frame_quaternion`` is
    the paper-to-body rotation. The angular acceleration is evaluated in the principal
    (paper) frame, where the inertia is diagonal, then rotated. Returns False if a
    quaternion has zero or non-finite norm.
    """
    ix, iy, iz = moments[0], moments[1], moments[2]
    # q_body = q_paper (x) conj(frame_quaternion)
    cx, cy, cz, cw = (-frame_quaternion[0], -frame_quaternion[1], -frame_quaternion[2],
                      frame_quaternion[3])
    ok = True
    for i in range(omega_paper.shape[0]):
        wx, wy, wz = omega_paper[i, 0], omega_paper[i, 1], omega_paper[i, 2]
        tq = torques_paper[torque_index[i]]
        ax = (tq[0] - (iz - iy) * wy * wz) / ix
        ay = (tq[1] - (ix - iz) * wz * wx) / iy
        az = (tq[2] - (iy - ix) * wx * wy) / iz
        for r in range(3):
            omega[i, r] = matrix[r, 0] * wx + matrix[r, 1] * wy + matrix[r, 2] * wz
            acceleration[i, r] = matrix[r, 0] * ax + matrix[r, 1] * ay + matrix[r, 2] * az
        px, py, pz, pw = (quaternion_paper[i, 0], quaternion_paper[i, 1],
                          quaternion_paper[i, 2], quaternion_paper[i, 3])
        qx = pw * cx + px * cw + py * cz - pz * cy
        qy = pw * cy - px * cz + py * cw + pz * cx
        qz = pw * cz + px * cy - py * cx + pz * cw
        qw = pw * cw - px * cx - py * cy - pz * cz
        norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        if not (norm > 0.0 and math.isfinite(norm)):
            ok = False
        quaternion[i, 0] = qx / norm
        quaternion[i, 1] = qy / norm
        quaternion[i, 2] = qz / norm
        quaternion[i, 3] = qw / norm
    return ok
