"""The planning benchmark at tiny sizes (no timing is asserted, only what is compared)."""

from __future__ import annotations

import json
import math

from attitude_predictor.bench import plan


def test_plan_bench_matches_accuracy_before_comparing() -> None:
    results = plan.plan_bench(samples=8, repeats=1)
    json.dumps(results)
    for key in plan.KEYS:
        assert math.isfinite(results[key]) and results[key] > 0.0
        detail = results[f"{key}_detail"]
        dop = detail["dop853"]
        assert dop["matched"]
        # the loosest rtol whose error is at most the perturbation solution's
        errors = [next(v for k, v in e.items() if k != "rtol") for e in dop["sweep"]]
        target = next(v for k, v in detail["perturbation"].items() if k.endswith("error")
                      or k.endswith("_error_rad"))
        assert errors[-1] <= target and all(e > target for e in errors[:-1])
    burn = results["plan_burn_duration_speedup_vs_dop853_detail"]
    # both optimisations find the same burn to the spin-change tolerance (0.5 % of 1 rpm
    # is ~0.55 s of burn)
    assert abs(burn["dop853"]["duration_s"] - burn["perturbation"]["duration_s"]) < 0.55
