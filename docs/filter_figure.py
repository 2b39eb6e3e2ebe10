"""The README figure of "Filter update": `python docs/filter_figure.py [OUT.png]`.

The scenario of test/core/online/test_filter.py (GEOS-1 body, torque-free, 10 Hz IMU,
gyro noise 5e-4 rad/s, bias (2e-4, -1e-4, 1.5e-4) rad/s, orientation noise 1e-3 rad,
seed 1): left, the 1 s forecast's attitude error of each update against the simulator's
truth; right, the filter's gyro-bias estimate minus the truth with its predicted 3-sigma.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.online import ImuMeasurement, OnlinePredictor, PredictorConfig
from attitude_predictor.core.simulation import ImuModel, ImuNoise, RigidBodySimulator

INERTIA = (100.0, 150.0, 185.42)
W0 = np.array([0.01, -0.02, 1.15])
BIAS = np.array([2e-4, -1e-4, 1.5e-4])
DT, DURATION = 0.1, 60.0


def main(out: str) -> None:
    truth = RigidBodySimulator(INERTIA, initial_rates=W0).advance(
        DT * np.arange(round((DURATION + 1.0) / DT) + 1))
    samples = ImuModel(ImuNoise(angular_velocity_stddev=5e-4, gyro_bias=tuple(BIAS.tolist()),
                                orientation_stddev=1e-3), seed=1).measure(truth)
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4))
    for mode in ("reset", "weighted", "filter"):
        p = OnlinePredictor(PredictorConfig(
            inertia=INERTIA, spin_axis="z", rectification=mode, forecast_horizon=1.0,
            forecast_step=DT, forecast_rate=0.0, estimate_gyro_bias=mode == "filter"))
        times, errors, bias, sigma = [], [], [], []
        for k, s in enumerate(samples):
            if s.time > DURATION + 1e-9:
                break
            stamp = round(s.time * 1e9)
            outcome = p.add_imu(ImuMeasurement(
                stamp_ns=stamp, rates=s.angular_velocity, orientation=s.orientation,
                angular_velocity_covariance=s.angular_velocity_covariance,
                orientation_covariance=s.orientation_covariance), now_ns=stamp)
            f = p.forecast()
            if f is None or not outcome.accepted:  # (a refused one: the last epoch's)
                continue
            times.append(s.time)
            errors.append(float(quat.angle_between(truth[k + 10].quaternion, f.quaternion[10])))
            last = p._history.last
            if last is not None and last.gyro_bias is not None and last.covariance is not None:
                bias.append(last.gyro_bias - BIAS)
                sigma.append(3.0 * np.sqrt(np.diag(last.covariance)[6:]))
        left.semilogy(times, errors, label=mode, lw=0.8)
        if bias:
            b, s3 = np.array(bias), np.array(sigma)
            for i, name in enumerate("xyz"):
                line, = right.plot(times, b[:, i] * 1e6, lw=0.8, label=f"{name} error")
                right.fill_between(times, -s3[:, i] * 1e6, s3[:, i] * 1e6,
                                   color=line.get_color(), alpha=0.15)
    left.set(xlabel="measurement time, s", ylabel="attitude error of the 1 s forecast, rad",
             title="forecast error against truth")
    left.legend()
    right.set(xlabel="measurement time, s", ylabel="bias estimate - truth, urad/s",
              title="filter gyro bias, shaded: predicted 3-sigma", ylim=(-300, 300))
    right.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=90)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else str(Path(__file__).with_name("filter.png")))
