"""The derived series against the paper's printed formulas and against numerics.

The exponential-polynomial derivation (core/series/perturbation.py) must reproduce the
paper's rate solution, eqs. (17), (20), (22)-(27), and first-order Euler parameters,
eqs. (41)-(43), for the major axis with the corrected constants of docs/derivation.md: the printed
formulas are a test of the machinery. Agreement is to rounding (1e-12), since both
are exact expressions of the same series.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from attitude_predictor.core.series import exppoly as ep
from attitude_predictor.core.series.perturbation import (
    IntermediateAxisSpinError,
    body_constants,
    compile_solution,
    derive_series,
)

TAU = np.linspace(0.0, 2.0 * math.pi, 37)
RNG = np.random.default_rng(1985)


def _state() -> dict[str, complex]:
    x0, y0, xi, eta, zeta = RNG.uniform(-1.0, 1.0, 5)
    a0 = complex(*RNG.normal(size=2))
    b0 = complex(*RNG.normal(size=2))
    return {"X0": x0, "Y0": y0, "xi": xi, "eta": eta, "zeta": zeta, "A0": a0, "B0": b0}


def _symbols(st: dict[str, complex], sign: int) -> list[complex]:
    c = complex(st["xi"], st["eta"])
    r = complex(st["X0"], st["Y0"]) - sign * 1j * c
    return [r, r.conjugate(), c, c.conjugate(), st["zeta"], st["A0"], st["B0"]]


def _paper_rates(st: dict[str, complex], kappa: float, tau: np.ndarray) -> dict[str, np.ndarray]:
    """Eqs. (17), (20), (22)-(27) as printed, constants as corrected (docs/derivation.md),
    epsilon = 1."""
    x0, y0, xi, eta, zeta = (float(np.real(st[k])) for k in ("X0", "Y0", "xi", "eta", "zeta"))
    c = complex(xi, eta)
    u_init = complex(x0, y0)
    e = np.exp(1j * tau)
    a1 = -kappa * (xi * (x0 + eta) - eta * (y0 - xi))
    a2 = -kappa * (x0 + eta) * (y0 - xi)
    b1 = kappa * (xi * (y0 - xi) + eta * (x0 + eta))
    b2 = -kappa * ((x0 + eta) ** 2 - (y0 - xi) ** 2) / 2
    f = (a1 * np.sin(tau) + a2 / 2 * np.sin(2 * tau) + b1 * (1 - np.cos(tau))
         + b2 * (1 - np.cos(2 * tau)) / 2)
    g = (a1 * (1 - np.cos(tau)) + a2 * (1 - np.cos(2 * tau)) / 4 + b1 * (tau - np.sin(tau))
         + b2 * (2 * tau - np.sin(2 * tau)) / 4)
    big_a2 = kappa * xi * eta - a2 / 3 + 1j * (3 * zeta**2 + b1 / 2 + 2 * b2 / 3)
    u2 = c * (3j * zeta**2 * tau**2 / 2 + (3 * zeta**2 - 1j * kappa * xi * eta) * (tau - 1j)
              - 1j * (b1 + b2 / 2) + (b1 + 1j * a1) / 2 * tau * np.cos(tau)
              - (a1 - 1j * b1) / 2 * tau * np.sin(tau) + (big_a2 + 1j * b1 / 2) * np.cos(tau)
              + 1j * (big_a2 - a1 / 2) * np.sin(tau) + (2 * a2 - 1j * b2) / 6 * np.cos(2 * tau)
              + (2 * b2 + 1j * a2) / 6 * np.sin(2 * tau))
    return {
        "u0": (u_init - 1j * c) * e + 1j * c,  # (17)
        "u1": c * zeta * (e - 1 - 1j * tau),  # (20)
        "u2": u2,  # (26), (27)
        "z1": zeta * tau,  # (20)
        "z2": kappa * xi * eta * tau - zeta**2 * tau**2 / 2 + f,  # (22), (23)
        "T1": -zeta * tau**2 / 2,  # K Omega t1, (20)
        "T2": zeta**2 * tau**3 / 2 - kappa * xi * eta * tau**2 / 2 - g,  # K Omega t2, (24), (25)
    }


def _paper_attitude(st: dict[str, complex], k: float, w: float, tau: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """First-order Euler parameters, eqs. (41)-(43) as printed (major axis)."""
    x0, y0, xi, eta = (float(np.real(st[k_])) for k_ in ("X0", "Y0", "xi", "eta"))
    a0, b0 = st["A0"], st["B0"]
    sk = math.sqrt(k)
    c1p = w * (k + 1) * (1j * a0 * (y0 - xi) + b0 * (x0 + eta)) / (2 * sk)
    c1m = w * (k - 1) * (1j * a0 * (y0 - xi) - b0 * (x0 + eta)) / (2 * sk)
    s1p = w * (k + 1) * (1j * a0 * (x0 + eta) - b0 * (y0 - xi)) / (2 * sk)
    s1m = w * (k - 1) * (1j * a0 * (x0 + eta) + b0 * (y0 - xi)) / (2 * sk)
    cp, cm = c1p / (2 * w + 1), c1m / (2 * w - 1)
    sp, sm = s1p / (2 * w + 1), s1m / (2 * w - 1)
    big_c = (1j * xi * a0 - k * eta * b0) / sk
    big_s = (1j * k * eta * a0 + xi * b0) / sk
    d, t = cp - cm, sp + sm
    wp, wm = w + 1, w - 1
    rho = (cp * np.cos(wp * tau) - cm * np.cos(wm * tau) + sp * np.sin(wp * tau)
           + sm * np.sin(wm * tau) - d * np.cos(w * tau) + (t - big_s) * np.sin(w * tau))
    sigma = (1j * sp * np.cos(wp * tau) + 1j * sm * np.cos(wm * tau) - 1j * cp * np.sin(wp * tau)
             + 1j * cm * np.sin(wm * tau) - 1j * t * np.cos(w * tau)
             - 1j * (big_c + d) * np.sin(w * tau))
    return rho, sigma


# Major-axis bodies (K != 1 so that eq. (42) has no zero divisor), incl. near-symmetric.
MAJOR = [(100.0, 120.0, 150.0), (100.0, 150.0, 185.42), (100.0, 101.0, 150.0)]


@pytest.mark.parametrize("moments", MAJOR)
@pytest.mark.parametrize("trial", range(3))
def test_rate_series_equal_printed_equations(moments: tuple[float, float, float],
                                             trial: int) -> None:
    del trial
    bc = body_constants(*moments)
    series = derive_series(bc, 2, 0)
    st = _state()
    values = _symbols(st, bc.sign)
    paper = _paper_rates(st, bc.kappa, TAU)
    derived = {
        "u0": ep.degree_part(series["u"], 1), "u1": ep.degree_part(series["u"], 2),
        "u2": ep.degree_part(series["u"], 3), "z1": ep.degree_part(series["z"], 1),
        "z2": ep.degree_part(series["z"], 2), "T1": ep.degree_part(series["T"], 1),
        "T2": ep.degree_part(series["T"], 2),
    }
    for name, expected in paper.items():
        got = ep.evaluate(derived[name], values, TAU, bc.w)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12, err_msg=name)


@pytest.mark.parametrize("moments", MAJOR)
@pytest.mark.parametrize("trial", range(3))
def test_first_order_euler_parameters_equal_printed_equations(
        moments: tuple[float, float, float], trial: int) -> None:
    del trial
    bc = body_constants(*moments)
    series = derive_series(bc, 0, 1)
    st = _state()
    values = _symbols(st, bc.sign)
    rho_paper, sigma_paper = _paper_attitude(st, bc.k, bc.w, TAU)
    for name, expected in (("rho", rho_paper), ("sigma", sigma_paper)):
        got = ep.evaluate(ep.degree_part(series[name], 1), values, TAU, bc.w)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12, err_msg=name)
    # zeroth order, eq. (37)
    a0, b0 = st["A0"], st["B0"]
    rho0 = np.cos(bc.w * TAU) * a0 + 1j * np.sin(bc.w * TAU) * b0
    np.testing.assert_allclose(ep.evaluate(ep.degree_part(series["rho"], 0), values, TAU, bc.w),
                               rho0, atol=1e-13)


def test_minor_axis_attitude_is_not_the_appendix_substitution() -> None:
    """Copying eqs. (41)-(43) through (A1) is wrong for the minor axis.

    The derived minor-axis first-order Euler parameters must differ from the
    substituted major-axis ones (y -> -y, eta -> -eta), by an O(1) relative amount.
    """
    bc = body_constants(150.0, 170.0, 100.0)
    assert bc.sign == -1
    st = _state()
    derived = ep.evaluate(ep.degree_part(derive_series(bc, 0, 1)["rho"], 1),
                          _symbols(st, bc.sign), TAU, bc.w)
    substituted = dict(st, Y0=-st["Y0"], eta=-st["eta"])
    rho_sub, _ = _paper_attitude(substituted, bc.k, bc.w, TAU)
    assert np.max(np.abs(derived - rho_sub)) > 0.1 * np.max(np.abs(derived))


def test_body_constants_refuse_intermediate_axis() -> None:
    with pytest.raises(IntermediateAxisSpinError, match="intermediate"):
        body_constants(100.0, 150.0, 120.0)


@pytest.mark.parametrize("order", [(5, 1), (2, 4), (-1, 0)])
def test_compile_refuses_orders_out_of_range(order: tuple[int, int]) -> None:
    with pytest.raises(ValueError, match="order"):
        compile_solution(100.0, 120.0, 150.0, *order)
