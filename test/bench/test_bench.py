"""Smoke tests of ``attitude-predictor bench`` at tiny sizes (no timing is asserted)."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from attitude_predictor import bench
from attitude_predictor.bench import batch, common, single
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.propagation import Propagator

TINY = bench.BenchConfig(
    repeats=1, min_time=0.0, batch_states=40, batch_subsample=2, batch_repeats=1,
    growth_points=(10, 50), growth_periods=(1, 2),
    node_runs=(("perturbation", 1000.0, 0.6), ("perturbation", 2000.0, 0.3)),
    node_warm_up_s=0.0, order_variant=False, startup_runs=1)


def test_arguments() -> None:
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    args = parser.parse_args(["--quick", "--json", "out.json"])
    assert args.quick and args.json == "out.json"
    assert not parser.parse_args([]).quick


def test_tiny_run_gives_every_key_as_a_finite_float() -> None:
    results = bench.run_bench(TINY)
    assert set(results) == set(bench.KEYS) | {f"{key}_detail" for key in bench.KEYS}
    for key in bench.KEYS:
        assert isinstance(results[key], float), key
        assert math.isfinite(results[key]), (key, results[key],
                                             str(results.get(f"{key}_detail"))[:2000])
        assert isinstance(results[f"{key}_detail"], dict), key
    json.dumps(results)  # plain Python values all the way down
    # the ceilings each run measures for the compiled-RK4 comparisons: finite and positive
    single_detail = results["single_forecast_speedup_vs_compiled_rk4_detail"]
    long_detail = results["long_horizon_speedup_vs_compiled_rk4_detail"]
    ceilings = ([single_detail[c.name]["kernel_parts"]["ceiling"] for c in common.CASES]
                + [long_detail[c.name]["segment_parts"]["ceiling"] for c in common.CASES]
                + [results["batch_points_per_s_all_cores_detail"]["ceiling"]])
    for ceiling in ceilings:
        assert ceiling and all(math.isfinite(v) and v > 0.0 for v in ceiling.values()), ceiling
    batch_detail = results["batch_points_per_s_all_cores_detail"]
    assert batch_detail["compiled_rk4_all_cores_scaling"] > 0.0


@pytest.mark.parametrize("case", common.CASES, ids=lambda c: c.name)
def test_single_forecast_matches_accuracy_before_comparing(case: common.Case) -> None:
    result = single.single_forecast(case, repeats=1, min_time=0.0)
    target = result["perturbation"]["attitude_error_rad"]
    assert 0.0 < target < 0.05  # eps ~ 0.03: below 0.1 mrad (attitude order 2), a few mrad (1)
    dop = result["dop853"]
    assert dop["matched"] and dop["attitude_error_rad"] <= target
    # the loosest such rtol: every looser one tried before it was less accurate
    assert dop["sweep"][-1]["rtol"] == dop["rtol"]
    assert all(entry["attitude_error_rad"] > target for entry in dop["sweep"][:-1])
    rk = result["rk4"]
    assert rk["matched"] and rk["attitude_error_rad"] <= target
    assert result["speedup_vs_dop853"] > 0.0 and result["speedup_vs_rk4"] > 0.0


def _rotated_about_z(angles: np.ndarray) -> np.ndarray:
    return np.column_stack([np.zeros((len(angles), 2)), np.sin(angles / 2), np.cos(angles / 2)])


def test_matched_rk4_takes_the_fewest_steps_that_meet_the_target() -> None:
    # a stand-in integrator whose attitude error is 1/steps rad at every output
    q_true = _rotated_about_z(np.zeros(11))

    def run(steps: int) -> np.ndarray:
        q = _rotated_about_z(np.full(11, 1.0 / steps))
        return np.column_stack([np.zeros((11, 3)), q])

    rk = common.matched_rk4(run, q_true, 0.05, 10, repeats=1)
    chosen = {rk["outputs"]: rk, rk["alternative"]["outputs"]: rk["alternative"]}
    hermite = min(n for n in common.RK4_STEPS if 1.0 / n <= 0.05 + 1e-15)
    assert chosen["hermite"]["steps"] == hermite
    assert chosen["steps_on_outputs"]["steps"] == 20  # 10 output intervals x 2
    for entry in chosen.values():
        assert entry["matched"] and entry["attitude_error_rad"] <= 0.05 + 1e-12


def test_rk4_outputs_agree_between_hermite_and_step_grid() -> None:
    # both ways to the output times converge to the reference (RK4 order 4)
    case = common.CASES[0]
    period = common.nutation_period(case)
    t = np.linspace(0.0, period, 11)
    rhs, y0 = common.user_rhs(case), common.initial_vector(case.omega0, case.q0)
    truth = common.reference(rhs, y0, t)
    on_grid = common.rk4(rhs, y0, t, 400)  # 40 steps per output interval, no interpolation
    hermite = common.rk4(rhs, y0, t, 397)
    # 0.044 s steps at ~1 rad/s: RK4 attitude error 3.6e-8 (measured; order 4 in the step);
    # cubic Hermite between steps adds an error of the same order
    assert common.attitude_error(truth[:, 3:], on_grid[:, 3:]) < 1e-7
    assert common.attitude_error(truth[:, 3:], hermite[:, 3:]) < 1e-6
    batch_states = common.rk4_batch(common.batch_rhs(case), y0[None], t, 397)[0]
    np.testing.assert_allclose(batch_states, hermite, rtol=0, atol=1e-12)  # same arithmetic


def test_batch_forecast_equals_one_propagation_per_state() -> None:
    case = common.CASES[0]
    # inside every state's first nutation period (spins within 5 %): one segment each
    t = np.linspace(0.0, 0.9 * common.nutation_period(case), 25)
    omega0, q0 = batch.random_states(case, 5)
    propagator = Propagator(case.inertia)
    omega, q, eps = batch.forecast_batch(propagator, omega0, q0, np.array(case.torque), t)
    assert omega.shape == (5, 25, 3) and q.shape == (5, 25, 4) and eps.shape == (5,)
    for i in range(5):
        one = propagator.propagate(omega0[i], q0[i], case.torque, t)
        assert one.method_used == "perturbation" and len(one.segments) == 1
        # the same compiled loops: rounding-level differences only (frame mapping order)
        np.testing.assert_allclose(omega[i], one.omega, rtol=0, atol=1e-13)
        assert float(np.max(quat.angle_between(one.quaternion, q[i]))) < 1e-12
        # eps: the largest of 65 samples of the same zeroth-order circle, over the whole
        # circle here and over the segment's 0.9 of it there; samples 0.1 rad apart find
        # the maximum to within 1 - cos(0.05) ~ 0.1 %
        assert eps[i] == pytest.approx(one.eps, rel=1e-2)
