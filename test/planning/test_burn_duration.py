"""burn_duration: GEOS-1 from 11.00 to 10.00 rpm, verified by the numerical reference."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

import attitude_predictor as ap
from attitude_predictor.core.rigid_body import RigidBody
from attitude_predictor.core.scenario import load_scenario
from attitude_predictor.planning import burn_duration, nutation_angle
from attitude_predictor.resources import config_path

RPM = 2.0 * math.pi / 60.0


@pytest.fixture(scope="module")
def geos() -> Any:
    return load_scenario(config_path("scenarios/geos1_manoeuvre.yaml"))


@pytest.fixture(scope="module")
def planned(geos: Any) -> Any:
    s = geos
    return burn_duration(s.inertia, s.initial_rates, s.initial_attitude,
                         s.torque_at(0.0), 10.0 * RPM, tolerance=0.005,
                         spin_axis="z")


def test_geos1_eleven_to_ten_rpm_is_verified_within_half_a_percent(planned: Any,
                                                                   geos: Any) -> None:
    r = planned
    assert r.verified
    change = r.target_spin_rate - r.initial_spin_rate
    assert change == pytest.approx(-1.0 * RPM, rel=1e-12)
    # the numerical reference's spin change within 0.5 % of the target change (the issue)
    assert abs(r.achieved_spin_rate - r.target_spin_rate) <= 0.005 * abs(change)
    assert abs(r.achieved_relative_error) <= 0.005
    # the root is solved on the perturbation solution to 1e-3 of the tolerance
    assert abs(r.predicted_spin_rate - r.target_spin_rate) <= 1e-5 * abs(change)
    # Table 1: 181 s take 11.00 rpm down by 1.67 rpm (numerical), so 1 rpm takes about
    # 181 / 1.67 = 108 s; the nutation phase at the burn end moves it by a few s
    assert 95.0 < r.duration < 125.0
    assert r.rectify_interval is not None and r.rectify_interval < 2.0


def test_residual_nutation_is_that_of_the_numerical_end_state(planned: Any,
                                                               geos: Any) -> None:
    s, r = geos, planned
    end = ap.propagate(s.inertia, s.initial_rates, s.initial_attitude,
                       [(0.0, s.torque_at(0.0))], [r.duration], method="numerical")
    body = RigidBody.from_inertia(s.inertia)
    expected = nutation_angle(body, end.omega[-1], end.spin_axis)
    assert r.residual_nutation_rad == pytest.approx(expected, rel=1e-6)
    # eps ~ 0.17 transverse over spin: the cone is about Ix eps / Iz ~ 0.1 .. 0.15 rad
    assert 0.05 < r.residual_nutation_rad < 0.25


def test_result_is_frozen(planned: Any) -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        planned.duration = 1.0


def test_nutation_angle_is_the_largest_cone_angle_of_the_torque_free_motion() -> None:
    inertia = (100.0, 150.0, 185.42)
    w0 = np.array([0.05, -0.08, 1.1])
    body = RigidBody.from_inertia(inertia)
    big_k = math.sqrt((185.42 - 150) / 100 * (185.42 - 100) / 150)
    period = 2 * math.pi / (big_k * 1.1)
    times = np.linspace(0.0, 1.2 * period, 4001)
    r = ap.propagate(inertia, w0, (0, 0, 0, 1), (0, 0, 0), times, method="numerical")
    h = r.omega * np.array(inertia)
    cone = np.arctan2(np.hypot(h[:, 0], h[:, 1]), h[:, 2])
    # sampled maximum: the spacing (1e-3 rad of phase) costs < 1e-6 relative at the peak
    assert nutation_angle(body, w0, np.array([0.0, 0.0, 1.0])) == pytest.approx(
        float(cone.max()), rel=1e-5)
    assert nutation_angle(body, np.array([0.0, 0.0, 1.1]), np.array([0.0, 0.0, 1.0])) == 0.0


def test_the_package_exports_plan_lazily() -> None:
    assert ap.plan.burn_duration is burn_duration
    from attitude_predictor import plan

    assert plan.torque_direction.__name__ == "torque_direction"


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"tolerance": 0.0}, "tolerance"),
    ({"tolerance": 1.5}, "tolerance"),
    ({"rectify": 1.0}, "unknown propagation setting"),
    ({"scan": -1}, "scan"),
])
def test_bad_settings_are_refused_by_name(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        burn_duration((100, 150, 185.42), (0, 0, 1.15), (0, 0, 0, 1), (3.26, -3.89, 0),
                      1.05, **kwargs)


def test_a_torque_that_spins_the_wrong_way_is_refused() -> None:
    # Tx Ty < 0 spins GEOS-1 down (eq. (45)); asking it to spin up cannot work
    with pytest.raises(ValueError, match="wrong way"):
        burn_duration((100, 150, 185.42), (0, 0, 1.15), (0, 0, 0, 1), (3.26, -3.89, 0), 1.25)
    with pytest.raises(ValueError, match="target_spin_rate"):
        burn_duration((100, 150, 185.42), (0, 0, 1.15), (0, 0, 0, 1), (3.26, -3.89, 0), -1.0)
    with pytest.raises(ValueError, match="omega0"):
        burn_duration((100, 150, 185.42), (0, 0, 0), (0, 0, 0, 1), (3.26, -3.89, 0), 1.0)
