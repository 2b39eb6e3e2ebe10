"""The compiled run-time path pinned to the readable series.

Every compiled path (the recorded-arithmetic fill of ``compile_solution`` and the
numeric derivation ``compile_by_derivation``, each through ``rectify`` and
``evaluate``) must give what :func:`exppoly.evaluate` gives for the derived series at
the same tau: rates to 1e-12 relative to |omega|, quaternion components to 1e-12,
for every rate/attitude order pair (and the error estimate's higher orders), both
spin axes, a thin disc (exact 2w - 1 = 0 resonance and near it) and the K = 1/2
resonance (exact and near). Both sides are exact expressions of the same series, so
they agree to rounding; 1e-12 leaves room for the Newton inversion's 1e-15 relative
tolerance times the largest tau.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from attitude_predictor.core.series import evaluation, kernels, rectification
from attitude_predictor.core.series import exppoly as ep
from attitude_predictor.core.series.perturbation import (
    body_constants,
    compile_by_derivation,
    compile_solution,
    derive_series,
)

BODIES = {
    "major": (100.0, 120.0, 150.0),
    "minor": (150.0, 170.0, 100.0),
    "thin_disc": (100.0, 150.0, 250.0),  # Iz = Ix + Iy: K = 1, 2w - 1 = 0
    "near_disc": (100.0, 150.0, 249.95),
    "k_half": (100.0, 100.0, 150.0),  # K = 1/2: w - 1 = 0
    "near_k_half": (100.0, 100.3, 150.04),
}
ORDERS = [(r, a) for r in range(3) for a in range(3)] + [(4, 3), (3, 2)]
RNG = np.random.default_rng(21)


def _state(spin: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    omega = np.array([0.04 * spin * RNG.normal(), 0.04 * spin * RNG.normal(), spin])
    q = RNG.normal(size=4)
    return omega, q / np.linalg.norm(q), RNG.normal(size=3) * 2e-3


def _expected(moments: tuple[float, float, float], order: tuple[int, int],
              omega: np.ndarray, q: np.ndarray, torque: np.ndarray,
              tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rates, quaternion and K Omega t from the exponential polynomials (eqs. 5, 10, 17)."""
    bc = body_constants(*moments)
    series = derive_series(bc, *order)
    spin, sk = omega[2], math.sqrt(bc.k)
    scale = bc.big_k * spin**2
    u0 = complex(omega[0] / (spin * sk), omega[1] * sk / spin)
    c = complex(torque[0] / (scale * bc.ix * sk), torque[1] * sk / (scale * bc.iy))
    r = u0 - bc.sign * 1j * c
    values = [r, r.conjugate(), c, c.conjugate(), torque[2] / (scale * bc.iz),
              complex(q[3], q[0]), complex(q[1], q[2])]
    u, z, rho, sigma, big_t = (ep.evaluate(series[name], values, tau, bc.w)
                               for name in ("u", "z", "rho", "sigma", "T"))
    rates = np.column_stack([spin * sk * u.real, spin * u.imag / sk, spin * z.real])
    quaternion = np.column_stack([rho.imag, sigma.real, sigma.imag, rho.real])
    return rates, quaternion / np.linalg.norm(quaternion, axis=1)[:, None], big_t.real


@pytest.mark.parametrize("order", ORDERS, ids=str)
@pytest.mark.parametrize("body", list(BODIES))
def test_compiled_paths_equal_the_series(body: str, order: tuple[int, int]) -> None:
    moments = BODIES[body]
    omega, q, torque = _state(2.0)
    times = np.linspace(0.0, 6.0, 41)  # about two nutation periods
    for solution in (compile_solution(*moments, *order), compile_by_derivation(*moments, *order)):
        segment = solution.rectify(omega, q, torque)
        rates, quaternion, tau = segment.evaluate(times)
        want_rates, want_q, big_t = _expected(moments, order, omega, q, torque, tau)
        size = np.linalg.norm(want_rates, axis=1)[:, None]
        np.testing.assert_allclose(rates / size, want_rates / size, rtol=0, atol=1e-12)
        np.testing.assert_allclose(quaternion, want_q, rtol=0, atol=1e-12)
        if order != (0, 0):  # tau inverts K Omega t(tau), eq. (29)
            np.testing.assert_allclose(big_t, solution.constants.big_k * omega[2] * times,
                                       rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("body", list(BODIES))
def test_recorded_fill_equals_the_derivation_for_random_bodies(body: str) -> None:
    """The fill for new bodies near each case: the same plan numbers as a derivation."""
    base = np.array(BODIES[body])
    for _ in range(3):
        moments = tuple(float(m) for m in base * (1.0 + 1e-4 * RNG.uniform(-1, 1, 3)))
        ix, iy, iz = moments
        if iy < ix or (iz - iy) * (iz - ix) <= 0.0:
            continue
        for order in ((2, 2), (4, 3)):
            fast = compile_solution(ix, iy, iz, *order)
            slow = compile_by_derivation(ix, iy, iz, *order)
            omega, q, torque = _state(1.5)
            a = fast.rectify(omega, q, torque).evaluate(np.linspace(0.0, 30.0, 25))
            b = slow.rectify(omega, q, torque).evaluate(np.linspace(0.0, 30.0, 25))
            size = float(np.max(np.linalg.norm(b[0], axis=1)))
            np.testing.assert_allclose(a[0] / size, b[0] / size, rtol=0, atol=1e-12)
            np.testing.assert_allclose(a[1], b[1], rtol=0, atol=1e-12)


def test_vectorised_sincos_equals_numpy() -> None:
    """Over the arguments the loops see (tau and w tau up to ~1e5 rad, both signs), and
    beyond the reduction's limit (libm): within 2 ulp of 1."""
    x = np.concatenate([np.linspace(-10.0, 10.0, 20001), RNG.uniform(-1e5, 1e5, 20000),
                        np.array([2.0**28, -2.0**29, 1e12])])
    cos_out, sin_out = np.empty_like(x), np.empty_like(x)
    kernels._sincos_block(x, 1.0, cos_out, sin_out, len(x))
    np.testing.assert_allclose(cos_out, np.cos(x), rtol=0, atol=4.5e-16)
    np.testing.assert_allclose(sin_out, np.sin(x), rtol=0, atol=4.5e-16)


@pytest.mark.parametrize("order", ORDERS, ids=str)
@pytest.mark.parametrize("body", list(BODIES))
def test_one_point_equals_a_block_of_one(body: str, order: tuple[int, int]) -> None:
    """``evaluate`` of one time takes the point path (a chained segment's end): the same
    numbers, bit for bit, as the block loops give for a block of that one point, at
    times from 0 to ~100 nutation periods and beyond the sincos reduction's limit, with
    and without the spin-angle offset; rows of several segments at once."""
    solution = compile_solution(*BODIES[body], *order)
    plan = solution.plan
    rows = np.vstack([solution.rectify(*_state(2.0))._row() for _ in range(3)])
    times = np.concatenate([[0.0, 1e-9, 0.003], RNG.uniform(0.0, 300.0, 40), [1e9]])
    for t in times:
        for offset, angle, divisor in ((0.0, 0.0, 1.0), (0.25 * t, 3.5, solution.constants.big_k)):
            for shared in (True, False):
                at = np.full((1 if shared else 3, 1), t)
                point, block = np.empty((3, 1, 8)), np.empty((3, 1, 8))
                evaluation.evaluate(at, offset, angle, divisor, rows, plan.ints, plan.floats,
                                    point)
                evaluation._evaluate_blocks(at, offset, angle, divisor, rows, plan.ints,
                                            plan.floats, block)
                np.testing.assert_array_equal(point, block)


# the scratch and table sizes, as the compiled callers find them
_SIZES = numba.njit(lambda ints: (rectification.rectify_scratch_size(ints),
                                  rectification.contracted_size(ints)))


@pytest.mark.parametrize("order", [(0, 0), (2, 2), (4, 3), (3, 2)], ids=str)
@pytest.mark.parametrize("body", list(BODIES))
def test_contracted_rectification_equals_the_full_one(body: str, order: tuple[int, int]) -> None:
    """A long piece's segments are rectified through the matrices with the torque put in
    (``contract``, once per piece) and the spin's ``Omega**(-2 d)``: the same rows as the
    full product, to rounding (1e-13 of the row's largest coefficient: a few hundred to
    a few thousand products of numbers of that size, each ~1e-16 relative), and the same
    finiteness, at spins 0.2-5 rad/s, for torques with zero components too."""
    solution = compile_solution(*BODIES[body], *order)
    plan = solution.plan
    torques = [RNG.normal(size=3) * 2e-3, np.array([0.0, 0.0, 3e-3]), np.array([1e-3, 0.0, 0.0]),
               np.zeros(3)]
    scratch = np.empty(_SIZES(plan.ints)[0], dtype=np.complex128)
    table = np.empty(_SIZES(plan.ints)[1], dtype=np.complex128)
    for torque in torques:
        rectification.contract(torque, plan.ints, plan.floats, plan.values, table, scratch)
        for spin in (0.2, 1.0, 5.0):
            omega, q, _ = _state(spin)
            full = np.empty((1, plan.row_length), dtype=np.complex128)
            contracted = np.empty_like(full)
            finite_full, finite_contracted = np.empty(1, np.bool_), np.empty(1, np.bool_)
            rectification.rectify(omega[None], q[None], torque[None], plan.ints,
                                  plan.floats, plan.values, full, finite_full)
            rectification.rectify_contracted(omega[None], q[None], torque[None], plan.ints,
                                             plan.floats, table, contracted,
                                             finite_contracted, scratch)
            size = np.max(np.abs(full[0, kernels.ROW_STATE:]))
            np.testing.assert_allclose(contracted / size, full / size, rtol=0, atol=1e-13)
            assert finite_contracted[0] == finite_full[0]
