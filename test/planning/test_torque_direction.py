"""torque_direction: the HIPPARCOS minimax over Table 2's five initial states."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

import attitude_predictor as ap
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.scenario import load_scenario
from attitude_predictor.planning import scan_shift, torque_direction
from attitude_predictor.planning.direction import direction_objective, make_problem
from attitude_predictor.planning.model import NumericalModel
from attitude_predictor.resources import config_path

DEG_PER_H = math.pi / (180.0 * 3600.0)
ARCMIN = math.pi / (180.0 * 60.0)
ROWS = ((0.0, 0.0), (2.0, 1.0), (-2.0, 1.0), (2.0, -1.0), (-2.0, -1.0))  # Table 2, deg/h
TABLE2_RANGE = (math.radians(-30.0), math.radians(20.0))  # the angles Table 2 covers


@pytest.fixture(scope="module")
def hipparcos() -> Any:
    return load_scenario(config_path("scenarios/hipparcos_init.yaml"))


def _states(s: Any) -> list[tuple[float, float, float]]:
    return [(wx * DEG_PER_H, wy * DEG_PER_H, s.initial_rates[2]) for wx, wy in ROWS]


@pytest.fixture(scope="module")
def planned(hipparcos: Any) -> Any:
    s = hipparcos
    return torque_direction(s.inertia, _states(s), s.initial_attitude,
                            float(np.linalg.norm(s.torque_at(0.0))), window=s.duration,
                            angle_range=TABLE2_RANGE, samples=26, spin_axis="z")


def test_eq46_is_the_out_of_plane_component_of_the_following_field_of_view() -> None:
    rng = np.random.default_rng(3)
    half = math.radians(29.0)
    for _ in range(20):
        q = quat.normalize(rng.normal(size=4))
        following = np.array([math.cos(half), -math.sin(half), 0.0])
        expected = float(quat.rotate(q, following)[2])
        assert scan_shift(np.array([0.0, 0.0, 0.0, 1.0]), q) == pytest.approx(expected,
                                                                              abs=1e-14)


def test_the_minimax_direction_is_verified_and_optimal_on_the_numerical_reference(
        planned: Any, hipparcos: Any) -> None:
    r, s = planned, hipparcos
    assert r.verified
    assert abs(r.numerical_objective_value - r.objective_value) <= r.accuracy
    # the accuracy comes from the error estimate: far below Table 2's 1 arcmin rounding
    assert r.accuracy < 0.05 * ARCMIN
    assert TABLE2_RANGE[0] <= r.angle <= TABLE2_RANGE[1]
    assert r.direction == pytest.approx((math.cos(r.angle), math.sin(r.angle), 0.0))
    assert r.objective_value == pytest.approx(max(abs(v) for v in r.values))
    # every scanned angle is worse than the optimum
    assert min(r.objective_values) >= r.objective_value - 1e-12
    # and on the numerical reference the optimum beats its neighbours 0.2 deg away
    problem = make_problem(_states(s), s.initial_attitude, float(np.linalg.norm(
        s.torque_at(0.0))), plane=("x", "y"), objective="scan_shift", window=s.duration,
        aggregate="max", half_basic_angle=math.radians(29.0))
    reference = NumericalModel(s.inertia, spin_axis="z")
    best = direction_objective(reference, problem, r.angle)
    for step in (-0.2, 0.2):
        assert best < direction_objective(reference, problem, r.angle + math.radians(step))


def test_the_optimum_equals_the_paper_modules_table2_optimum(planned: Any) -> None:
    """Enabled once evaluation.paper exposes the Table 2 optimum (the minimax alpha over
    the five rows, from the fitted inertia in hipparcos_init.yaml)."""
    from attitude_predictor.evaluation import paper

    optimum = getattr(paper, "table2_optimum", None)
    if optimum is None:
        pytest.skip("evaluation.paper has no table2_optimum yet")
    expected = optimum()
    alpha = expected.alpha_deg  # same conventions: alpha from x towards +y, scan about +z
    # same scenario, same minimax: the same angle to the Brent refinement's 1e-7 rad,
    # allowing 0.01 deg for a grid-based optimum on the paper module's side
    assert math.degrees(planned.angle) == pytest.approx(float(alpha), abs=0.01)


def test_one_state_and_mean_aggregate_and_other_objectives(hipparcos: Any) -> None:
    s = hipparcos
    magnitude = float(np.linalg.norm(s.torque_at(0.0)))
    for objective in ("spin_axis_drift", "transverse_rate"):
        r = torque_direction(s.inertia, s.initial_rates, s.initial_attitude, magnitude,
                             window=s.duration, objective=objective, aggregate="mean",
                             samples=12, spin_axis="z")
        assert r.verified and r.objective == objective and len(r.values) == 1
        assert -math.pi < r.angle <= math.pi
        assert min(r.objective_values) >= r.objective_value - 1e-15


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"plane": ("x", "x")}, "plane"),
    ({"plane": ("x", "w")}, "plane"),
    ({"objective": "shift"}, "objective"),
    ({"aggregate": "min"}, "aggregate"),
    ({"window": -1.0}, "window"),
    ({"samples": 2}, "samples"),
    ({"angle_range": (1.0, 0.0)}, "angle_range"),
    ({"eps": 0.1}, "unknown propagation setting"),
])
def test_bad_arguments_are_refused_by_name(kwargs: dict[str, Any], message: str) -> None:
    settings: dict[str, Any] = {"window": 100.0, **kwargs}
    with pytest.raises(ValueError, match=message):
        ap.plan.torque_direction((1500, 1700, 1100), (0, 0, 8e-4), (0, 0, 0, 1), 1e-5,
                                 **settings)
