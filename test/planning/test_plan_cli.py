"""``attitude-predictor plan``: tables, JSON and plots."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from attitude_predictor.cli import main
from attitude_predictor.resources import config_path

GEOS = config_path("scenarios/geos1_manoeuvre.yaml")
HIPPARCOS = config_path("scenarios/hipparcos_init.yaml")


def test_burn_duration_json_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                     ) -> None:
    plot = tmp_path / "burn.png"
    code = main(["plan", "burn-duration", str(GEOS), "--target-spin-rpm", "10", "--json",
                 "--scan", "5", "--plot", str(plot)])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["verified"] is True
    for key in ("duration", "predicted_spin_rate", "achieved_spin_rate",
                "residual_nutation_rad", "verified"):
        assert key in out
    assert out["achieved_spin_rpm"] == pytest.approx(10.0, abs=0.005)  # 0.5 % of 1 rpm
    assert len(out["durations"]) == 5
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_torque_direction_table_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                         ) -> None:
    plot = tmp_path / "sub" / "direction.png"
    code = main(["plan", "torque-direction", str(HIPPARCOS), "--window", "1236",
                 "--transverse-deg-h", "2", "1", "--transverse-deg-h", "-2", "-1",
                 "--samples", "12", "--plot", str(plot)])
    text = capsys.readouterr().out
    assert code == 0
    assert "best angle" in text and "verified" in text and "arcmin" in text
    assert plot.exists()


def test_torque_direction_json_without_plot(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["plan", "torque-direction", str(HIPPARCOS), "--window", "600",
                 "--objective", "transverse_rate", "--samples", "8", "--json", "--no-plot",
                 "--angle-range-deg", "-30", "20"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["plot"] is None
    assert -30.0 <= out["angle_deg"] <= 20.0
    assert out["angle"] == pytest.approx(math.radians(out["angle_deg"]))
    assert len(out["angles"]) == len(out["objective_values"]) == 8


def test_bad_input_is_one_line_and_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "burn-duration", str(GEOS), "--target-spin-rpm", "12",
                 "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert "plan: error:" in err and "wrong way" in err and err.count("\n") == 1
    assert main(["plan", "torque-direction", str(GEOS), "--variant", "nope"]) == 2
    assert "no variant" in capsys.readouterr().err
