"""The exponential-polynomial algebra: exact integration, products, limit forms."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from attitude_predictor.core.series import exppoly as ep

VALUES = [0.3 + 0.1j, 0.3 - 0.1j, -0.2 + 0.5j, -0.2 - 0.5j, 0.7, 1.0 + 0.0j, 0.5j]
W = 1.37


def _term(n: int, a: int, b: int, coeff: complex = 1.0) -> ep.ExpPoly:
    return {(n, a, b): ep.constant(coeff)}


@pytest.mark.parametrize(("n", "a", "b"), [(0, 0, 0), (2, 0, 0), (0, 1, 0), (3, -1, 1),
                                           (1, 2, -1)])
def test_integrate0_matches_quadrature(n: int, a: int, b: int) -> None:
    e = ep.mul(_term(n, a, b), {(0, 0, 0): ep.symbol("R")})
    tau = 4.2
    exact = ep.evaluate(ep.integrate0(e, W), VALUES, np.array([tau]), W)[0]
    f = a + b * W
    re = quad(lambda m: (VALUES[0] * m**n * np.exp(1j * f * m)).real, 0, tau)[0]
    im = quad(lambda m: (VALUES[0] * m**n * np.exp(1j * f * m)).imag, 0, tau)[0]
    assert exact == pytest.approx(re + 1j * im, abs=1e-10)


@pytest.mark.parametrize("delta", [0.0, 3e-4, 5e-3])
def test_limit_form_near_resonance(delta: float) -> None:
    """|f| < SMALL_FREQUENCY uses a Taylor limit form; above it the exact form; both agree."""
    w = 1.0 + delta  # frequency (-1, 1) is w - 1 = delta
    e = _term(1, -1, 1, 2.0)
    tau = np.linspace(0, 30, 7)
    got = ep.evaluate(ep.integrate0(e, w), VALUES, tau, w)
    expected = np.array([quad(lambda m: (2 * m * np.exp(1j * delta * m)).real, 0, t)[0]
                         + 1j * quad(lambda m: (2 * m * np.exp(1j * delta * m)).imag, 0, t)[0]
                         for t in tau])
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-10)


def test_derivative_inverts_integral() -> None:
    e = ep.add(_term(2, 1, 0, 0.5), _term(0, 0, -1, 1j), _term(1, 0, 0, 3.0))
    back = ep.derivative(ep.integrate0(e, W), W)
    tau = np.linspace(0, 5, 11)
    np.testing.assert_allclose(ep.evaluate(back, VALUES, tau, W), ep.evaluate(e, VALUES, tau, W),
                               atol=1e-12)


def test_product_conjugate_and_degree() -> None:
    r = {(0, 1, 0): ep.symbol("R")}
    prod = ep.mul(r, ep.conj(r))  # |R|^2, frequency 0
    tau = np.linspace(0, 3, 5)
    np.testing.assert_allclose(ep.evaluate(prod, VALUES, tau, W), abs(VALUES[0]) ** 2, atol=1e-15)
    assert ep.mul(r, r, max_degree=1) == {}
    assert ep.degree_part(ep.add(r, prod), 2) == prod


def test_solve_forced_satisfies_the_ode() -> None:
    forcing = ep.add(_term(1, 1, 0, 1.0), _term(0, 0, 1, 0.5j))
    y = ep.solve_forced(forcing, 0, 1, W)
    tau = np.linspace(0, 6, 13)
    lhs = ep.evaluate(ep.derivative(y, W), VALUES, tau, W)
    rhs = 1j * W * ep.evaluate(y, VALUES, tau, W) + ep.evaluate(forcing, VALUES, tau, W)
    np.testing.assert_allclose(lhs, rhs, atol=1e-11)
    assert ep.evaluate(y, VALUES, np.array([0.0]), W)[0] == pytest.approx(0.0, abs=1e-15)


def test_conjugate_of_attitude_symbols_refused() -> None:
    with pytest.raises(ValueError, match="conjugate"):
        ep.conj({(0, 0, 0): ep.symbol("A")})
