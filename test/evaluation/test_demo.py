"""The closed-loop demo (simulator + torque profile + predictor in one process) runs.

Short GEOS-1 runs: one with the shipped defaults (noisy IMU, perturbation method)
through :func:`run_demo` and its printed report, one noise-free with the numerical
method through :func:`closed_loop`, where the forecast must equal the truth to
integration error: that checks the plumbing end to end (stamps, frames, the
torque plan reaching predictor and simulator at the same stamps, the scoring).
"""

from __future__ import annotations

import io
import os
import re
from pathlib import Path

import pytest

from attitude_predictor.evaluation.demo import closed_loop, run_demo


def test_demo_prints_the_report_and_writes_the_plot(tmp_path: Path) -> None:
    assert os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST"
    out = io.StringIO()
    # spin_rate_min just under the initial 1.1519 rad/s: the burn crosses it within
    # ~8 s, inside the first 10 s forecasts, so the despin warning must fire.
    code = run_demo(duration=15.0, real_time_factor=20.0, out_dir=tmp_path,
                    despin_threshold=1.145, out=out)
    text = out.getvalue()
    assert code == 0, text
    assert "forecast error against truth" in text
    rows = {float(m[1]): [float(v) for v in m[2].split()]
            for m in re.finditer(r"^\s+(\d+(?:\.\d+)?)\s+(\d+\s+\S+\s+\S+\s+\S+\s+\S+)\s*$",
                                 text, re.MULTILINE)}
    assert set(rows) == {1.0, 5.0, 10.0}
    samples, att_rms, _, rate_rms, _ = rows[1.0]
    assert samples >= 10  # 1 Hz forecasts over 15 s, each scored at 1 s
    # Noise-dominated at 1 s: orientation noise 1e-3 rad per axis (~1.7e-3 rad angle),
    # gyro 5e-4 rad/s per axis (~8.7e-4 rad/s); measured 2.6e-3 rad and 8.8e-4 rad/s.
    assert att_rms < 1e-2
    assert rate_rms < 3e-3
    assert "DESPIN WARNING" in text
    plot = tmp_path / "demo_spin_rate.png"
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert str(plot) in text


def test_noise_free_numerical_loop_matches_truth(tmp_path: Path) -> None:
    result = closed_loop(
        duration=12.0, real_time_factor=20.0, out_dir=tmp_path, plot=False,
        simulator_parameters=dict(angular_velocity_stddev=0.0, orientation_stddev=0.0),
        predictor_parameters=dict(method="numerical"))
    assert [s.horizon_s for s in result.scores] == [1.0, 5.0, 10.0]
    for score in result.scores:
        assert score.samples >= 3
        # The predictor's numerical method and the simulator are the same DOP853 at
        # rtol 1e-11 from the same state (exact IMU): they agree to integration error
        # (measured 2e-11 rad, 8e-14 rad/s over 10 s); a stamp or torque-plan mismatch
        # would show as >= 1e-3.
        assert max(score.attitude_error) < 1e-8
        assert max(score.rate_error) < 1e-10
    assert result.truth_samples >= 141  # 10 Hz over the 2 s lead-in and the 12 s, both ends
    assert result.spin_start == pytest.approx(1.1519173063162573, abs=1e-12)
