"""The dispersion benchmark's competitors compute the same outcomes as the dispersion
path (so the speed comparison is at matched accuracy of the same thing)."""

from __future__ import annotations

import numpy as np

from attitude_predictor.bench import dispersion as bench
from attitude_predictor.core.scenario import load_scenario
from attitude_predictor.dispersion.chunk import run_chunk
from attitude_predictor.dispersion.run import plan
from attitude_predictor.dispersion.schema import draw_samples
from attitude_predictor.resources import config_path


def test_rk4_and_dop853_give_the_dispersion_outcomes() -> None:
    scenario = load_scenario(config_path("scenarios/hipparcos_dispersion.yaml"))
    (task,) = plan(scenario, method="numerical", seed=3, samples=3, chunk_size=3)[0]
    inputs = draw_samples(seed=3, start=0, stop=3, scenario=scenario,
                          dispersions=task.dispersions)
    ours = run_chunk(task).outcomes  # the project's numerical reference path
    dop = bench._dop853(task, inputs, 1e-10)
    rk4 = bench._rk4(task, inputs, 2)
    # HIPPARCOS rotates ~1 rad in 1236 s: RK4 with 256 steps errs ~1e-12 relative, DOP853
    # at rtol 1e-10 ~1e-10; the outcomes agree to 1e-8 of their size (rates) / 1e-8 rad.
    for name in bench._COMPARED:
        scale = max(float(np.max(np.abs(ours[name]))), 1e-6)
        assert np.allclose(dop[name], ours[name], rtol=0, atol=1e-8 * scale), name
        assert np.allclose(rk4[name], ours[name], rtol=0, atol=1e-8 * scale), name
