"""Property-based tests of propagate() (hypothesis).

Random valid bodies (major and minor axis, near-symmetric, near the thin disc),
rates with eps up to eps_max, torques scaled with eps, attitudes and spin rates over
four decades. Over one nutation period the error must stay within the theory's
scaling: with eps_eff = max(eps, axial spin change) of the segments and w = 1/(2K),

    rate error / |spin|       <= 5  (1 + w) eps_eff^3      (rate order 2)
    attitude error, order 1   <= 15 (1 + w) eps_eff^2
    attitude error, order 2   <= 50 (1 + w) eps_eff^3

The constants are 3x the worst of 600 random cases measured (1.35, 4.4, 15.6).
Outside validity the numerical fallback must be used and flagged. The default run is
derandomised (reproducible in CI); `pytest -m slow` runs many more random cases.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import attitude_predictor as ap
from attitude_predictor.core.quaternion import angle_between
from attitude_predictor.core.reference import integrate

BOUND_RATE, BOUND_ATT1, BOUND_ATT2 = 5.0, 15.0, 50.0


@st.composite
def bodies(draw: st.DrawFn) -> tuple[float, float, float]:
    kind = draw(st.sampled_from(["major", "minor", "near_symmetric", "near_thin_disc"]))
    a = draw(st.floats(50.0, 200.0))
    if kind == "near_symmetric":
        b = a * (1.0 + draw(st.floats(0.0, 1e-3)))
        return (a, b, draw(st.floats(1.1, 1.9)) * b)
    if kind == "near_thin_disc":
        b = draw(st.floats(a, 2.0 * a))
        return (a, b, (a + b) * (1.0 - draw(st.floats(0.0, 1e-3))))
    if kind == "major":
        b = draw(st.floats(a, 2.0 * a))
        return (a, b, draw(st.floats(1.05 * b, a + b)))
    b = draw(st.floats(a, 1.9 * a))  # minor axis: Iy - Ix <= Iz < Ix / 1.05 must be non-empty
    return (a, b, draw(st.floats(max(b - a, 0.05 * a), a / 1.05)))


@st.composite
def cases(draw: st.DrawFn, eps_high: float = 0.2) -> dict[str, object]:
    inertia = draw(bodies())
    ix, iy, iz = inertia
    big_k = math.sqrt((iz - iy) / ix * (iz - ix) / iy)
    eps = draw(st.floats(1e-3, eps_high))
    spin = draw(st.sampled_from([-1.0, 1.0])) * 10.0 ** draw(st.floats(-3.0, 1.0))
    angle = draw(st.floats(0.0, 2 * math.pi))
    w0 = np.array([0.5 * eps * abs(spin) * math.cos(angle),
                   0.5 * eps * abs(spin) * math.sin(angle), spin])
    direction = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3)))
    torque = direction * 0.3 * eps * spin**2 * float(np.mean(inertia)) * big_k
    q = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4)))
    if np.linalg.norm(q) < 0.1:
        q = np.array([0.0, 0.0, 0.0, 1.0])
    return {"inertia": inertia, "w0": w0, "q0": q / np.linalg.norm(q), "torque": torque,
            "period": 2 * math.pi / (big_k * abs(spin)), "w": 1.0 / (2.0 * big_k)}


def _check(case: dict[str, object]) -> None:
    inertia, w0, q0, torque = case["inertia"], case["w0"], case["q0"], case["torque"]
    t = np.linspace(0.0, float(case["period"]), 41)  # type: ignore[arg-type]
    spin = abs(float(w0[2]))  # type: ignore[index]
    truth = integrate(np.diag(inertia), w0, q0, [(0.0, torque)], t,  # type: ignore[arg-type]
                      rtol=1e-12, atol=1e-14 * spin)
    scale = 1.0 + float(case["w"])  # type: ignore[arg-type]
    for attitude_order, bound in ((1, BOUND_ATT1), (2, BOUND_ATT2)):
        r = ap.propagate(inertia, w0, q0, torque, t,  # type: ignore[arg-type]
                         attitude_order=attitude_order, rectify_interval=math.inf)
        assert np.all(np.isfinite(r.omega)) and np.all(np.isfinite(r.quaternion))
        np.testing.assert_allclose(np.linalg.norm(r.quaternion, axis=1), 1.0, atol=1e-12)
        if not r.valid:
            assert r.method_used in ("numerical", "mixed")
            assert any(max(s.eps, s.axial_spin_change) > 0.2 for s in r.segments)
            np.testing.assert_allclose(r.omega, truth.omega, atol=1e-8 * spin)
            continue
        eps_eff = max(max(s.eps, s.axial_spin_change) for s in r.segments)
        rate_error = np.max(np.linalg.norm(r.omega - truth.omega, axis=1)) / spin
        attitude_error = np.max(angle_between(truth.quaternion, r.quaternion))
        assert rate_error <= BOUND_RATE * scale * eps_eff**3 + 1e-10
        assert attitude_error <= bound * scale * eps_eff ** (attitude_order + 1) + 1e-9


_FAST = settings(max_examples=40, deadline=None, derandomize=True,
                 suppress_health_check=[HealthCheck.too_slow])


@_FAST
@given(cases())
def test_error_scales_with_eps(case: dict[str, object]) -> None:
    _check(case)


@_FAST
@given(cases(eps_high=0.6))
def test_outside_validity_falls_back(case: dict[str, object]) -> None:
    _check(case)


@pytest.mark.slow
@pytest.mark.timeout(3600)
@settings(max_examples=1500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases(eps_high=0.3))
def test_error_scales_with_eps_many(case: dict[str, object]) -> None:
    _check(case)
