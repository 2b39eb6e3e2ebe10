"""``rectification: filter`` through the bag tools: ``attitude-predictor record`` a noisy,
biased IMU, ``attitude-predictor replay BAG --params P`` with each measurement update,
the forecasts scored against the bag's truth (README "Filter update")."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from attitude_predictor import cli

REPO = Path(__file__).resolve().parents[2]
DEFAULTS = REPO / "config" / "predictor.yaml"
# GEOS-1 thruster burn (torque known and constant over the 40 s), 10 Hz IMU
RECORD = ["record", "--scenario", str(REPO / "config" / "scenarios" / "geos1_manoeuvre.yaml"),
          "--duration", "40", "--imu-rate", "10", "--truth-rate", "10",
          "--angular-velocity-stddev", "5e-4",
          "--gyro-bias", "2e-4", "1e-4", "1.5e-4", "--orientation-stddev", "1e-3",
          "--seed", "1"]


def _params(tmp: Path, mode: str) -> Path:
    data = yaml.safe_load(DEFAULTS.read_text())
    values = data["attitude_predictor"]["ros__parameters"]
    values["rectification"] = mode
    values["estimate_gyro_bias"] = mode == "filter"
    path = tmp / f"{mode}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_filter_beats_weighted_and_reset_in_the_replay(tmp_path: Path) -> None:
    """Measured on this bag (40 s, seed 1; deterministic), RMS rate / attitude error:
    1 s: reset 9.0e-4 rad/s / 1.9e-3 rad, weighted 2.1e-4 / 1.4e-3, filter 1.7e-4 /
    3.8e-4; 10 s: reset 9.9e-4 / 6.7e-3, weighted 3.6e-4 / 4.6e-3, filter 2.8e-4 /
    4.1e-3 (the 10 s attitude error of every update is mostly the series' truncation
    during the burn). Asserted: the filter below the better of weighted and reset at 1
    and 10 s, rates and attitude; at most 4 measurements refused, all by the gate
    (gate 0.999: 0.4 expected of 401; measured 1)."""
    bag = tmp_path / "geos"
    assert cli.main([*RECORD, str(bag)]) == 0
    rms: dict[str, dict[float, tuple[float, float]]] = {}
    for mode in ("reset", "weighted", "filter"):
        report = tmp_path / f"report_{mode}"
        assert cli.main(["replay", str(bag), "--params", str(_params(tmp_path, mode)),
                         "--horizons", "1,10", "--report", str(report)]) == 0
        data = json.loads((report / "report.json").read_text())
        rms[mode] = {row["horizon_s"]: (row["rate_error_rms_rad_s"],
                                        row["attitude_error_rms_rad"])
                     for row in data["horizons"]}
        if mode == "filter":
            rejected = data["messages"]["/imu"]["rejected"]
            assert set(rejected) <= {"innovation_outlier"}, rejected
            assert sum(rejected.values()) <= 4, rejected
    for h in (1.0, 10.0):
        for index in (0, 1):
            best_other = min(rms["reset"][h][index], rms["weighted"][h][index])
            assert rms["filter"][h][index] < best_other, (h, index, rms)
