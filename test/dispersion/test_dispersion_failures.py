"""A sample whose propagation raises (a numerical fallback out of its step budget) does
not stop its chunk: it is isolated by halving the failing batch, gets NaN outcomes and
``method_used`` "failed" with the error's message, and every other sample is computed
exactly as without the failure (same bits: a sample's result does not depend on the
batch it is in), in this process (no cluster)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from attitude_predictor.core.reference import StepBudgetExceeded
from attitude_predictor.core.scenario import load_scenario
from attitude_predictor.dispersion import chunk
from attitude_predictor.dispersion.outcomes import OUTCOMES
from attitude_predictor.dispersion.report import summary
from attitude_predictor.dispersion.run import plan
from attitude_predictor.dispersion.schema import draw_samples
from attitude_predictor.resources import config_path

SAMPLES = 12
BAD = (3, 8)


def test_a_failing_sample_is_counted_and_the_chunk_goes_on(monkeypatch: Any) -> None:
    scenario = load_scenario(config_path("scenarios/hipparcos_dispersion.yaml"))
    (task,), _, _ = plan(scenario, method="perturbation", seed=5, samples=SAMPLES,
                         chunk_size=SAMPLES)
    clean = chunk.run_chunk(task)
    drawn = draw_samples(seed=task.seed, start=task.start, stop=task.stop,
                         scenario=task.scenario, dispersions=task.dispersions)
    bad_rates = drawn.omega0[list(BAD)]
    real = chunk._batch.propagate_batch
    calls = []

    def failing(inertia: Any, omega0: Any, *args: Any, **kwargs: Any) -> Any:
        calls.append(len(omega0))
        if any(np.any(np.all(np.asarray(omega0) == r, axis=1)) for r in bad_rates):
            raise StepBudgetExceeded("numerical propagation needs more than 1 steps")
        return real(inertia, omega0, *args, **kwargs)

    monkeypatch.setattr(chunk._batch, "propagate_batch", failing)
    result = chunk.run_chunk(task)
    assert result.failures is not None
    good = np.setdiff1d(np.arange(SAMPLES), BAD)
    for i in BAD:
        assert result.method_used[i] == chunk.FAILED
        assert "StepBudgetExceeded" in result.failures[i]
        assert math.isnan(result.eps[i])
        assert all(math.isnan(result.outcomes[name][i]) for name in OUTCOMES)
    assert all(result.failures[i] == "" for i in good)
    np.testing.assert_array_equal(result.method_used[good], clean.method_used[good])
    for name in OUTCOMES:
        np.testing.assert_array_equal(result.outcomes[name][good], clean.outcomes[name][good])
    # halving: about 2 log2(n) batch calls per failing sample, not one per sample
    assert len(calls) <= 1 + 2 * len(BAD) * math.ceil(math.log2(SAMPLES)) < 2 * SAMPLES


def test_the_report_counts_failed_samples() -> None:
    from attitude_predictor.dispersion.run import DispersionRun

    failures = np.array(["", "StepBudgetExceeded: out of steps", ""])
    run = DispersionRun(
        scenario="s", samples=3, seed=0, workers=1, method="perturbation", samples_per_s=1.0,
        elapsed_s=1.0, fallbacks=1, rejected_draws=0, recomputed_chunks=0, chunks=1,
        inputs={}, outcomes={name: np.array([1.0, math.nan, 2.0]) for name in OUTCOMES},
        method_used=np.array(["perturbation", "failed", "perturbation"]),
        eps=np.array([0.01, math.nan, 0.02]), limit=None, failed_samples=1,
        failures=failures)
    report = summary(run)
    assert report["failed_samples"] == 1 and report["failed_sample_indices"] == [1]
    assert report["eps_max_over_samples"] == pytest.approx(0.02)
    assert report["methods_used"]["failed"] == 1
