"""Outcomes: against the ``paper`` definition, on constructed states, and the
perturbation against the numerical reference on the same samples."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from attitude_predictor.core.scenario import load_scenario
from attitude_predictor.dispersion.chunk import run_chunk
from attitude_predictor.dispersion.outcomes import OUTCOMES, compute_outcomes
from attitude_predictor.dispersion.run import plan
from attitude_predictor.evaluation.paper import RPM, spin_change
from attitude_predictor.resources import config_path


def _one(scenario: Any, method: str, samples: int = 1, seed: int = 0) -> Any:
    tasks, _, _ = plan(scenario, method=method, seed=seed, samples=samples, chunk_size=samples)
    return run_chunk(tasks[0])


def test_spin_change_is_the_papers() -> None:
    geos = load_scenario(config_path("scenarios/geos1_manoeuvre.yaml")).variants["manoeuvre_2"]
    paper = spin_change(geos)
    # Numerical: the paper's mean comes from the integrated spin angle over the period of
    # the perturbation run's end; ours from the trapezoid over the sample's own period
    # (converged: 129 vs 513 window points agree to 1e-8 rad/s). The periods differ by
    # the spin difference (2.6 %) of the two runs, the means by ~3e-5 rad/s (2e-4 rel).
    numerical = _one(geos, "numerical").outcomes["spin_change_rad_s"][0]
    assert numerical == pytest.approx(paper.numerical_rpm / RPM, rel=3e-4)
    # Perturbation: the paper integrates the series' own spin angle, we its spin rate;
    # they differ at the solution's truncation order (the run differs 2.6 % from the
    # numerical one, these two by 7e-4 rel).
    perturbation = _one(geos, "perturbation").outcomes["spin_change_rad_s"][0]
    assert perturbation == pytest.approx(paper.perturbation_rpm / RPM, rel=1.5e-3)


def test_outcomes_on_constructed_states() -> None:
    # a body at constant rates (0, wt, W) about z with the spin rate falling linearly
    times = np.linspace(0.0, 10.0, 101)
    spin = 1.0 - 0.01 * times
    omega = np.zeros((1, len(times), 3))
    omega[0, :, 1], omega[0, :, 2] = 0.05, spin
    q = np.tile([0.0, 0.0, 0.0, 1.0], (1, len(times), 1))
    moments = np.array([[100.0, 150.0, 200.0]])
    out = compute_outcomes(times=times, window_index=0, omega=omega, quaternion=q,
                           inertia=moments, moments=moments,
                           spin_axis_body=np.array([[0.0, 0.0, 1.0]]), spin_index=2,
                           nominal_axis_inertial=np.array([1.0, 0.0, 0.0]),
                           limit=(0.95, None))
    assert out["spin_rate_end_rad_s"][0] == pytest.approx(0.9)
    assert out["spin_rate_min_rad_s"][0] == pytest.approx(0.9)
    # linear spin: the trapezoid is exact; the period (33 s) exceeds the run: whole run
    assert out["spin_change_rad_s"][0] == pytest.approx(-0.05, rel=1e-12)
    assert out["nutation_angle_end_rad"][0] == pytest.approx(math.atan2(150 * 0.05, 200 * 0.9))
    assert out["nutation_angle_max_rad"][0] == pytest.approx(math.atan2(150 * 0.05, 200 * 0.9))
    assert out["spin_axis_drift_rad"][0] == pytest.approx(math.pi / 2)
    assert out["limit_crossing_time_s"][0] == pytest.approx(5.0)  # 1 - 0.01 t = 0.95


def _agreement(samples: int) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    scenario = load_scenario(config_path("scenarios/hipparcos_dispersion.yaml"))
    return (_one(scenario, "perturbation", samples, seed=4).outcomes,
            _one(scenario, "numerical", samples, seed=4).outcomes)


# The second-order solution's error at eps ~ 0.04 (HIPPARCOS, eps of the samples <= 0.05):
# rates O(eps^3 Omega) = 1.3e-4 * 8.2e-4 ~ 1e-7 rad/s, angles O(eps^3) ~ 1.3e-4 rad.
# The same samples, so percentiles differ by at most the largest per-sample difference.
RATE_TOL = 1e-7
ANGLE_TOL = 1.3e-4
TOLERANCE = {"spin_rate_end_rad_s": RATE_TOL, "spin_rate_min_rad_s": RATE_TOL,
             "spin_change_rad_s": RATE_TOL, "nutation_angle_end_rad": ANGLE_TOL,
             "nutation_angle_max_rad": ANGLE_TOL, "spin_axis_drift_rad": ANGLE_TOL,
             "limit_crossing_time_s": 1.0}  # s: a crossing moves by RATE_TOL / spin drift


def _check(samples: int) -> None:
    pert, num = _agreement(samples)
    for name in OUTCOMES:
        a, b = pert[name], num[name]
        assert np.array_equal(np.isnan(a), np.isnan(b)), name
        if np.all(np.isnan(a)):
            continue
        pa = np.nanpercentile(a, [5, 50, 95])
        pb = np.nanpercentile(b, [5, 50, 95])
        assert np.all(np.abs(pa - pb) <= TOLERANCE[name]), (name, pa, pb)


def test_perturbation_agrees_with_numerical_percentiles_small() -> None:
    _check(24)


@pytest.mark.slow
def test_perturbation_agrees_with_numerical_percentiles_2000() -> None:
    _check(2000)
