"""Accuracy of the perturbation solution against the numerical reference.

The reference is DOP853 at rtol 1e-13 (its own error is below 1e-11, far under
every bound here). Attitude error is always the rotation angle of
q_true^-1 (x) q_pred; rate error is max |w_pred - w_true| / |w0|.

Scaling family: transverse rates AND torques scale with eps (spin fixed),
so the paper's xi, eta, zeta stay fixed and the error of order n falls as
eps^(n+1). Degenerate cases, measured and named below: torque-free, u1 = z1 = 0
and odd orders vanish, so the rate errors of orders 0 and 1 both fall as eps^2
and that of order 2 as eps^4; a symmetric body torque-free is exact.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import attitude_predictor as ap
from attitude_predictor.core.quaternion import angle_between, normalize
from attitude_predictor.core.reference import integrate

# Named bodies: major axis, minor axis (Iz smallest), the thin disc (K = 1, where
# eq. (42) divides by 2w - 1 = 0), the K = 1/2 resonance of the second order
# (w - 1 ~ -4e-4), a near-symmetric and a symmetric one.
BODIES = {
    "major": (100.0, 120.0, 150.0),
    "minor": (150.0, 170.0, 100.0),
    "thin_disc": (100.0, 100.0, 200.0),
    "resonance_k_half": (100.0, 120.0, 165.7),
    "near_symmetric": (100.0, 101.0, 150.0),
    "symmetric": (100.0, 100.0, 150.0),
}
TRANSVERSE = np.array([1.0, -0.5])  # initial transverse rate direction (times eps)
TORQUE = np.array([2.0, -1.0, 0.5])  # torque direction (times eps), N m per kg m^2 scale
EPS_FAMILY = np.array([0.04, 0.02, 0.01, 0.005])


def _nutation_period(moments: tuple[float, float, float], spin: float = 1.0) -> float:
    ix, iy, iz = moments
    return 2 * math.pi / (math.sqrt((iz - iy) / ix * (iz - ix) / iy) * spin)


def _errors(moments: tuple[float, float, float], eps: float, torque_on: np.ndarray,
            orders: list[tuple[int, int]]) -> list[tuple[float, float]]:
    """(rate error, attitude error) over one nutation period for each (rate, attitude) order."""
    scale = np.mean(moments) / 100.0
    w0 = np.array([TRANSVERSE[0] * eps, TRANSVERSE[1] * eps, 1.0])
    torque = TORQUE * torque_on * eps * scale
    q0 = normalize([0.1, -0.2, 0.3, 0.9])
    t = np.linspace(0.0, _nutation_period(moments), 101)
    truth = integrate(np.diag(moments), w0, q0, [(0.0, torque)], t, rtol=1e-13, atol=1e-15)
    out = []
    for rate_order, attitude_order in orders:
        r = ap.propagate(moments, w0, q0, torque, t, rate_order=rate_order,
                         attitude_order=attitude_order, rectify_interval=math.inf, eps_max=1.0)
        assert r.method_used == "perturbation"
        rate_error = np.max(np.linalg.norm(r.omega - truth.omega, axis=1)) / np.linalg.norm(w0)
        out.append((float(rate_error),
                    float(np.max(angle_between(truth.quaternion, r.quaternion)))))
    return out


ORDERS = [(0, 0), (1, 1), (2, 2)]


@pytest.mark.parametrize("body", ["major", "minor", "thin_disc", "resonance_k_half",
                                  "near_symmetric"])
def test_convergence_order_with_torque(body: str) -> None:
    errors = np.array([_errors(BODIES[body], e, np.ones(3), ORDERS) for e in EPS_FAMILY])
    log_eps = np.log(EPS_FAMILY)
    for i, (rate_order, attitude_order) in enumerate(ORDERS):
        rate_slope = np.polyfit(log_eps, np.log(errors[:, i, 0]), 1)[0]
        attitude_slope = np.polyfit(log_eps, np.log(errors[:, i, 1]), 1)[0]
        # measured slopes are within 0.05 of n + 1 for all these bodies
        assert rate_slope == pytest.approx(rate_order + 1, abs=0.25), (body, rate_order)
        assert attitude_slope == pytest.approx(attitude_order + 1, abs=0.25), (body, attitude_order)


@pytest.mark.parametrize("body", ["major", "minor"])
def test_convergence_order_torque_free_degenerate(body: str) -> None:
    """Torque-free: rate orders 0 and 1 fall as eps^2, order 2 as eps^4 (odd terms vanish)."""
    errors = np.array([_errors(BODIES[body], e, np.zeros(3), ORDERS) for e in EPS_FAMILY])
    log_eps = np.log(EPS_FAMILY)
    expected_rate_slopes = [2, 2, 4]
    for i, (_, attitude_order) in enumerate(ORDERS):
        rate_slope = np.polyfit(log_eps, np.log(errors[:, i, 0]), 1)[0]
        attitude_slope = np.polyfit(log_eps, np.log(errors[:, i, 1]), 1)[0]
        assert rate_slope == pytest.approx(expected_rate_slopes[i], abs=0.25)
        assert attitude_slope == pytest.approx(attitude_order + 1, abs=0.25)


def test_symmetric_torque_free_rates_are_exact() -> None:
    (rate_error, _), = _errors(BODIES["symmetric"], 0.02, np.zeros(3), [(2, 1)])
    assert rate_error < 1e-12  # the zeroth-order circle is the exact solution


@pytest.mark.parametrize("body", ["major", "minor", "thin_disc", "resonance_k_half",
                                  "near_symmetric", "symmetric"])
def test_bounds_at_eps_two_percent(body: str) -> None:
    """Issue 2 bounds at eps ~ 0.02 over one nutation period, default orders and order 2.

    Measured (this family, eps = 0.02): rates order 2 <= 8e-8, attitude order 1 <= 7e-3
    (minor axis), attitude order 2 <= 1.6e-4 and at least 40x below order 1.
    """
    (rate2, att1), (_, att2) = _errors(BODIES[body], 0.02, np.ones(3), [(2, 1), (2, 2)])
    assert rate2 <= 1e-6
    assert att1 <= 1e-2
    assert att2 <= att1 / 20  # second order at least 20x better


@pytest.mark.parametrize("component", [0, 1, 2])
@pytest.mark.parametrize("body", ["major", "minor"])
def test_each_torque_component_alone(body: str, component: int) -> None:
    on = np.zeros(3)
    on[component] = 1.0
    (rate2, att1), = _errors(BODIES[body], 0.02, on, [(2, 1)])
    assert rate2 <= 1e-6
    assert att1 <= 1e-2


def test_zero_initial_transverse_rate() -> None:
    """GEOS and HIPPARCOS start with no transverse rate: the scale omega must not be 0."""
    moments = BODIES["major"]
    t = np.linspace(0.0, _nutation_period(moments), 51)
    torque = np.array([0.1, -0.05, 0.02])  # eps ~ 0.01 from the torque alone
    w0 = np.array([0.0, 0.0, 1.0])
    r = ap.propagate(moments, w0, (0, 0, 0, 1), torque, t)
    truth = integrate(np.diag(moments), w0, np.array([0, 0, 0, 1.0]), [(0.0, torque)], t,
                      rtol=1e-13, atol=1e-15)
    assert r.valid and r.eps > 0
    assert np.max(np.abs(r.omega - truth.omega)) < 1e-6
    assert np.max(angle_between(truth.quaternion, r.quaternion)) < 1e-2
