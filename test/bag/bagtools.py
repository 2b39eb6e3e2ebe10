"""Constants and helpers of the bag tests (imported by conftest and the test modules)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from attitude_predictor.bag.record import RecordSettings
from attitude_predictor.core.simulation import ImuNoise

REPO = Path(__file__).resolve().parents[2]
# GEOS-1 (van der Ha Table 1): 5 N m thrust from t = 0, spin 11 rpm about the major axis.
GEOS = REPO / "config" / "scenarios" / "geos1_manoeuvre.yaml"
DURATION = 20.0  # s of simulation: room for 10 s horizons, short enough to stay fast
RATE = 20.0  # Hz, IMU and truth
GYRO_STDDEV = 5e-4  # rad/s per axis (config/simulator.yaml)
ORIENTATION_STDDEV = 1e-3  # rad per axis (config/simulator.yaml)
NOISY = RecordSettings(imu_rate=RATE, truth_rate=RATE, noise=ImuNoise(
    angular_velocity_stddev=GYRO_STDDEV, orientation_stddev=ORIENTATION_STDDEV), seed=3)
EXACT = RecordSettings(imu_rate=RATE, truth_rate=RATE, noise=ImuNoise(
    angular_velocity_stddev=0.0, orientation_stddev=0.0))
HORIZONS = "1,5,10"


@dataclass(frozen=True)
class CliResult:
    code: int
    out: str
    err: str

    @property
    def err_lines(self) -> list[str]:
        return [line for line in self.err.splitlines() if line.strip()]
