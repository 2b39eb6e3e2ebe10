"""Property-based tests of propagate() (hypothesis).

Random valid bodies (major and minor axis, near-symmetric, near the thin disc),
rates with eps up to eps_max, torques scaled with eps, attitudes and spin rates over
four decades. Over one nutation period the error must stay within the theory's
scaling: with eps_eff = max(eps, axial spin change) of the segments and w = 1/(2K),

    rate error / |spin|       <= 5  (1 + w) eps_eff^3      (rate order 2)
    attitude error, order 1   <= 15 (1 + w) eps_eff^2
    attitude error, order 2   <= 50 (1 + w) eps_eff^3

The constants are 3x the worst of 600 random cases measured (1.35, 4.4, 15.6).
Outside validity (eps, the axial spin change or half the attitude parameter eps / (2 K)
above eps_max) the numerical fallback must be used and flagged. The default run is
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
    big_k = 0.5 / float(case["w"])  # type: ignore[arg-type]
    for attitude_order, bound in ((1, BOUND_ATT1), (2, BOUND_ATT2)):
        r = ap.propagate(inertia, w0, q0, torque, t,  # type: ignore[arg-type]
                         attitude_order=attitude_order, rectify_interval=math.inf)
        assert np.all(np.isfinite(r.omega)) and np.all(np.isfinite(r.quaternion))
        np.testing.assert_allclose(np.linalg.norm(r.quaternion, axis=1), 1.0, atol=1e-12)
        if not r.valid:
            assert r.method_used in ("numerical", "mixed")
            assert any(max(s.eps, s.axial_spin_change, s.eps / (2 * big_k) / 2) > 0.2
                       for s in r.segments)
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


# --- the error estimate is honest over the whole validity domain ------------------------------
#
# Cases over everything the defaults accept: eps and the axial spin change per segment up
# to eps_max (0.2), every order pair, major and minor axis, K from 0.011 (near an axis of
# symmetry) to the thin disc, spin rates over 2.7 decades, both spin signs, horizons of
# 0.3 to 30 nutation periods (default rectification: one segment per period). Truth: the
# numerical reference at rtol 1e-12. While ``valid`` is true, scoring each case by its
# largest error over the horizon (plus a floor of 1e-8 rad, 1e-8 |spin| rad/s: the
# reference's own accuracy over these horizons), the estimate must be within 3x of the
# true error for >= 95 % of the cases and never below a tenth of it.

_FLOOR = 1e-8


def _honest_case(seed: int, max_angle: float = math.inf) -> dict[str, object]:
    rng = np.random.default_rng(seed)
    kind = ("major", "minor", "small_k", "thin_disc", "symmetric")[seed % 5]
    while True:
        a = rng.uniform(50, 200)
        if kind == "major":
            b = rng.uniform(a, 2 * a)
            c = rng.uniform(1.02 * b, a + b)
        elif kind == "minor":
            b = rng.uniform(a, 1.9 * a)
            c = rng.uniform(max(b - a, 0.05 * a), a / 1.02)
        elif kind == "small_k":  # Iz near Iy (major axis) or near Ix (minor axis)
            b = rng.uniform(a, 1.9 * a)
            c = (b * (1 + 10 ** rng.uniform(-4, -2)) if rng.random() < 0.5
                 else a * (1 - 10 ** rng.uniform(-4, -2)))
        elif kind == "thin_disc":
            b = rng.uniform(a, 2 * a)
            c = (a + b) * (1 - rng.uniform(0, 1e-3))
        else:
            b = a * (1 + rng.uniform(0, 1e-3))
            c = b * rng.uniform(1.1, 1.9)
        big_k = math.sqrt(abs((c - b) / a * (c - a) / b))
        if big_k >= 0.011:
            break
    spin = rng.choice([-1.0, 1.0]) * 10 ** rng.uniform(-2, 0.7)
    eps = 10 ** rng.uniform(-3, math.log10(0.2))
    angle = rng.uniform(0, 2 * math.pi)
    w0 = np.array([0.7 * eps * abs(spin) * math.cos(angle),
                   0.7 * eps * abs(spin) * math.sin(angle), spin])
    transverse = 10 ** rng.uniform(-3, math.log10(0.2)) * 0.5 * big_k * spin**2 * math.sqrt(a * b)
    axial = rng.choice([-1.0, 1.0]) * 10 ** rng.uniform(-4, math.log10(0.2))  # per period
    d = rng.normal(size=2)
    d /= np.linalg.norm(d)
    torque = np.array([transverse * d[0], transverse * d[1],
                       axial * c * big_k * spin**2 / (2 * math.pi)])
    period = 2 * math.pi / (big_k * abs(spin))
    q = rng.normal(size=4)
    return {"inertia": (a, b, c), "w0": w0, "q0": q / np.linalg.norm(q), "torque": torque,
            "t": np.linspace(0, min(period * 10 ** rng.uniform(-0.5, 1.5),
                                    max_angle / abs(spin)), 80),
            "orders": (int(rng.integers(0, 3)), int(rng.integers(0, 3)))}


def _honesty(seed: int, max_angle: float = math.inf) -> tuple[float, float] | None:
    """(estimate / error) for the attitude and the rates, or None outside validity;
    ``max_angle`` (rad of spin) caps the horizon, i.e. the reference's work."""
    case = _honest_case(seed, max_angle)
    inertia, w0, q0, torque, t = (case[k] for k in ("inertia", "w0", "q0", "torque", "t"))
    rate_order, attitude_order = case["orders"]  # type: ignore[misc]
    r = ap.propagate(inertia, w0, q0, torque, t,  # type: ignore[arg-type]
                     rate_order=rate_order, attitude_order=attitude_order)
    if not r.valid:
        return None
    spin = abs(float(w0[2]))  # type: ignore[index]
    truth = integrate(np.diag(inertia), w0, q0, [(0.0, torque)], t,  # type: ignore[arg-type]
                      rtol=1e-12, atol=1e-14 * spin, max_steps=2_000_000)
    assert r.attitude_error_estimate is not None and r.rate_error_estimate is not None
    attitude = float(np.max(angle_between(truth.quaternion, r.quaternion)))
    rates = float(np.max(np.linalg.norm(r.omega - truth.omega, axis=1)))
    return ((float(np.max(r.attitude_error_estimate)) + _FLOOR) / (attitude + _FLOOR),
            (float(np.max(r.rate_error_estimate)) + _FLOOR * spin) / (rates + _FLOOR * spin))


def _assert_honest(seeds: range, max_angle: float = math.inf) -> None:
    found = [x for x in (_honesty(seed, max_angle) for seed in seeds) if x is not None]
    assert len(found) >= 0.5 * len(seeds)  # most of the domain is inside validity
    ratios = np.array(found)
    within = np.mean((ratios >= 1 / 3) & (ratios <= 3), axis=0)
    assert np.all(within >= 0.95), (within, np.min(ratios, axis=0))
    assert np.all(ratios >= 0.1), np.min(ratios, axis=0)


def test_estimate_is_honest_over_the_domain() -> None:
    _assert_honest(range(12), max_angle=300.0)  # the default run: short horizons


@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**32 - 1))
def test_estimate_never_below_a_tenth(seed: int) -> None:
    ratios = _honesty(seed, max_angle=300.0)
    assert ratios is None or min(ratios) >= 0.1, ratios


@pytest.mark.slow
@pytest.mark.timeout(7200)
def test_estimate_is_honest_over_the_domain_many() -> None:
    _assert_honest(range(1000, 1300))
