"""The ``filter`` measurement update on the simulator's noisy IMU, scored against truth.

Scenario of every run (README "Filter update"): GEOS-1 body (100, 150, 185.42 kg m^2),
torque-free major-axis spin at 1.15 rad/s with nutation (transverse 0.01, -0.02 rad/s),
a 10 Hz IMU with gyro white noise 5e-4 rad/s, a constant gyro bias (2e-4, -1e-4,
1.5e-4) rad/s and orientation noise 1e-3 rad (body side), seeded; the simulator's
DOP853 truth is the reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from onlinetools import add_imu
from scipy import stats

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.covariance import error_rotation_vector
from attitude_predictor.core.online import OnlinePredictor, PredictorConfig
from attitude_predictor.core.online.config import ConfigError
from attitude_predictor.core.online.filter import gate_threshold
from attitude_predictor.core.simulation import ImuModel, ImuNoise, RigidBodySimulator

INERTIA = (100.0, 150.0, 185.42)
W0 = np.array([0.01, -0.02, 1.15])
BIAS = np.array([2e-4, -1e-4, 1.5e-4])
DT = 0.1
HORIZON_STEPS = {1.0: 10, 10.0: 100}


@dataclass
class Run:
    forecast_rms: dict[float, tuple[float, float]]  # horizon: (rate rad/s, attitude rad)
    nees: dict[int, tuple[float, float, float]]  # sample: (rates, attitude, whole state)
    bias: np.ndarray | None
    bias_sigma: np.ndarray | None
    rejected: int


def run(mode: str, *, seed: int = 1, duration: float = 60.0, forecasts: bool = True,
        orientation: bool = True, nees_at: tuple[int, ...] = (), bias: np.ndarray = BIAS,
        **changes: Any) -> Run:
    """One run (module doc); forecasts from every measurement after 10 s are scored at
    1 and 10 s against truth, the filtered state's NEES at the samples ``nees_at``."""
    horizon = 10.0 if forecasts else 0.0
    sim = RigidBodySimulator(INERTIA, initial_rates=W0)
    truth = sim.advance(DT * np.arange(round((duration + horizon) / DT) + 1))
    noise = ImuNoise(angular_velocity_stddev=5e-4, gyro_bias=tuple(bias.tolist()),
                     orientation_stddev=1e-3 if orientation else -1.0)
    samples = ImuModel(noise, seed=seed).measure(truth)
    p = OnlinePredictor(PredictorConfig(
        inertia=INERTIA, spin_axis="z", rectification=mode, forecast_horizon=10.0,
        forecast_step=DT, forecast_rate=0.0).replace(**changes))
    errors: dict[float, tuple[list[float], list[float]]] = {h: ([], []) for h in HORIZON_STEPS}
    nees: dict[int, tuple[float, float, float]] = {}
    rejected = 0
    for k, s in enumerate(samples):
        if s.time > duration + 1e-9:
            break
        outcome = add_imu(p, stamp=s.time, rates=s.angular_velocity, orientation=s.orientation,
                          now=s.time, angular_velocity_covariance=s.angular_velocity_covariance,
                          orientation_covariance=s.orientation_covariance)
        if not outcome.accepted:  # (the gate): the forecast is still the last epoch's
            rejected += 1
            continue
        if k in nees_at:
            entry = p._history.last
            assert entry is not None and entry.covariance is not None
            e = np.concatenate([truth[k].omega - entry.omega,
                                error_rotation_vector(entry.q, truth[k].quaternion)])
            if entry.gyro_bias is not None:
                e = np.concatenate([e, bias - entry.gyro_bias])
            cov = entry.covariance
            nees[k] = (float(e[:3] @ np.linalg.solve(cov[:3, :3], e[:3])),
                       float(e[3:6] @ np.linalg.solve(cov[3:6, 3:6], e[3:6])),
                       float(e @ np.linalg.solve(cov, e)))
        if not forecasts or s.time < 10.0:
            continue
        f = p.forecast()
        assert f is not None
        for h, (rate_errors, attitude_errors) in errors.items():
            true = truth[k + HORIZON_STEPS[h]]
            rate_errors.append(float(np.linalg.norm(f.omega[HORIZON_STEPS[h]] - true.omega)))
            attitude_errors.append(float(quat.angle_between(
                true.quaternion, f.quaternion[HORIZON_STEPS[h]])))
    last = p._history.last
    assert last is not None
    bias_sigma = (None if last.gyro_bias is None or last.covariance is None
                  else np.sqrt(np.diag(last.covariance)[6:]))
    rms = {h: (float(np.sqrt(np.mean(np.square(r)))), float(np.sqrt(np.mean(np.square(a)))))
           for h, (r, a) in errors.items() if r}
    return Run(rms, nees, last.gyro_bias, bias_sigma, rejected)


# --- accuracy against weighted and reset --------------------------------------------------


def test_filter_forecasts_beat_weighted_and_reset() -> None:
    """Measured (seed 1, 60 s, forecasts from every measurement after 10 s), RMS error:

    ====================  ==============  ==============  ==============  ==============
    update                rate 1 s        rate 10 s       attitude 1 s    attitude 10 s
    ====================  ==============  ==============  ==============  ==============
    reset                 9.1e-4 rad/s    9.6e-4          2.0e-3 rad      5.6e-3
    weighted              1.6e-4          1.5e-4          2.3e-3          3.5e-3
    filter + gyro bias    5.8e-5          5.7e-5          1.7e-4          2.9e-4
    ====================  ==============  ==============  ==============  ==============

    filter vs weighted: 2.7x (rates) and 13x / 12x (attitude); vs reset 16x / 17x
    (rates), 11x / 20x (attitude). Asserted with margin: 2x better than both at both
    horizons for the rates, 5x for the attitude."""
    reset, weighted = run("reset"), run("weighted")
    filtered = run("filter", estimate_gyro_bias=True)
    for h in HORIZON_STEPS:
        for other in (reset, weighted):
            assert filtered.forecast_rms[h][0] < other.forecast_rms[h][0] / 2.0, (
                h, other.forecast_rms, filtered.forecast_rms)
            assert filtered.forecast_rms[h][1] < other.forecast_rms[h][1] / 5.0, (
                h, other.forecast_rms, filtered.forecast_rms)


# --- consistency: NEES over seeded runs ---------------------------------------------------

NEES_RUNS = 24
NEES_SAMPLES = (100, 300)  # 10 s and 30 s into the run
# tests made on NEES means: 2 configurations x 2 samples x 3 (rates, attitude, state)
NEES_TESTS = 12
NEES_ALPHA = 0.01 / NEES_TESTS  # Bonferroni: 1 % family-wise for a correct covariance


@pytest.mark.parametrize("bias_states", [False, True], ids=["no-bias", "gyro-bias"])
def test_filtered_state_nees_is_consistent(bias_states: bool) -> None:
    """NEES of the filtered state against truth, mean over NEES_RUNS seeds at 10 s and
    30 s, inside the two-sided chi-square interval for dof x runs (Bonferroni over the
    NEES_TESTS means). The truth has no unmodelled torque, so the filter runs without
    process noise (its random walks 0): the covariance then has to come from the
    measurements and the analytic prediction alone. Without bias states the simulated
    IMU has no bias (a filter that does not model a bias cannot be consistent with
    one). Measured (24 seeds) at 10 s / 30 s: no-bias rates 2.52 / 2.75, attitude 2.57 /
    2.27, state 5.33 / 5.17 (of 3, 3, 6; intervals [1.60, 4.96], [3.92, 8.65]); gyro-bias
    rates 2.11 / 2.73, attitude 2.31 / 2.28, state 7.82 / 8.39 (of 9; [6.39, 12.18])."""
    changes: dict[str, Any] = {"rate_process_noise": 0.0, "attitude_process_noise": 0.0,
                               "estimate_gyro_bias": bias_states, "gyro_bias_stddev": 5e-4}
    bias = BIAS if bias_states else np.zeros(3)
    runs = [run("filter", seed=seed, duration=30.0, forecasts=False, nees_at=NEES_SAMPLES,
                bias=bias, **changes).nees for seed in range(NEES_RUNS)]
    for k in NEES_SAMPLES:
        for index, dof in enumerate((3, 3, 9 if bias_states else 6)):
            mean = float(np.mean([r[k][index] for r in runs]))
            total = dof * NEES_RUNS
            low = stats.chi2.ppf(NEES_ALPHA / 2, total) / NEES_RUNS
            high = stats.chi2.ppf(1 - NEES_ALPHA / 2, total) / NEES_RUNS
            assert low <= mean <= high, (k, index, dof, mean, (low, high))


# --- gyro bias ------------------------------------------------------------------------------


def test_gyro_bias_converges_within_three_sigma() -> None:
    """With orientation measurements every bias component converges: after 60 s each
    estimate lies within 3 predicted sigma of the simulator's bias, for 4 seeds, and the
    sigma has fallen well below the initial 1e-3 rad/s (measured ~2e-5)."""
    for seed in range(4):
        r = run("filter", seed=seed, forecasts=False, estimate_gyro_bias=True)
        assert r.bias is not None and r.bias_sigma is not None
        assert np.all(np.abs(r.bias - BIAS) <= 3.0 * r.bias_sigma), (seed, r.bias, r.bias_sigma)
        assert np.all(r.bias_sigma < 1e-4), r.bias_sigma


def test_spin_axis_bias_is_barely_observable_from_rates_alone() -> None:
    """Without orientation the transverse bias is separated from the nutating rates (a
    constant does not rotate with the nutation); the spin-axis one only through the
    nutation frequency, which depends on the spin rate: measured after 60 s, 1-sigma
    2.1e-5 rad/s transverse, 1.9e-4 rad/s about the spin axis (from 1e-3), against 2e-5
    for every component with orientation (test above). Asserted: the spin-axis sigma
    stays above 1e-4 and at least 5x the transverse ones (README "Filter update")."""
    r = run("filter", forecasts=False, orientation=False, estimate_gyro_bias=True)
    assert r.bias_sigma is not None
    assert r.bias_sigma[2] > 1e-4, r.bias_sigma
    assert np.all(r.bias_sigma[:2] < r.bias_sigma[2] / 5.0), r.bias_sigma


# --- the gate -------------------------------------------------------------------------------


def test_an_outlier_is_refused_counted_and_not_applied() -> None:
    p = OnlinePredictor(PredictorConfig(inertia=INERTIA, spin_axis="z",
                                        rectification="filter"))
    sim = RigidBodySimulator(INERTIA, initial_rates=W0)
    truth = sim.advance(DT * np.arange(21))
    samples = ImuModel(ImuNoise(angular_velocity_stddev=5e-4, orientation_stddev=1e-3),
                       seed=3).measure(truth)
    for s in samples[:20]:
        assert add_imu(p, stamp=s.time, rates=s.angular_velocity, orientation=s.orientation,
                       now=s.time).accepted
    before = p.epoch_state()
    bad = samples[20]
    outcome = add_imu(p, stamp=bad.time, rates=bad.angular_velocity + np.array([0.0, 0.05, 0.0]),
                      orientation=bad.orientation, now=bad.time)
    assert not outcome.accepted and outcome.reason == "innovation_outlier"
    assert "chi-square" in outcome.detail
    assert p.counters().inputs["imu"].rejected["innovation_outlier"] == 1
    assert p.epoch_state() == before  # not applied
    # the same measurement without the fault is taken
    assert add_imu(p, stamp=bad.time, rates=bad.angular_velocity, orientation=bad.orientation,
                   now=bad.time).accepted


def test_gate_probability_one_takes_everything() -> None:
    assert math.isinf(gate_threshold(1.0, 6))
    assert gate_threshold(0.999, 3) == pytest.approx(16.266, abs=1e-3)  # chi-square table
    p = OnlinePredictor(PredictorConfig(inertia=INERTIA, spin_axis="z",
                                        rectification="filter", gate_probability=1.0))
    assert add_imu(p, stamp=0.0, rates=W0, now=0.0).accepted
    assert add_imu(p, stamp=0.1, rates=W0 + 1.0, now=0.1).accepted


def test_new_parameters_are_checked() -> None:
    with pytest.raises(ConfigError, match="gate_probability: must be a number <= 1"):
        PredictorConfig(gate_probability=1.5)
    with pytest.raises(ConfigError, match="gate_probability: must be a finite number > 0"):
        PredictorConfig(gate_probability=0.0)
    with pytest.raises(ConfigError, match="gyro_bias_stddev"):
        PredictorConfig(gyro_bias_stddev=0.0)
    with pytest.raises(ConfigError, match="rectification: must be reset, weighted or filter"):
        PredictorConfig(rectification="kalman")
    assert PredictorConfig().physics_key() != PredictorConfig(
        estimate_gyro_bias=True).physics_key()  # a new state size: re-initialised


def test_the_filter_covariance_is_what_the_next_prediction_starts_from() -> None:
    """A measurement with a huge noise (1e6 x) barely moves the state: the prediction's
    covariance, carried from the last update, dominates; the covariance after the update
    is the prediction's, positive definite and symmetric."""
    p = OnlinePredictor(PredictorConfig(inertia=INERTIA, spin_axis="z",
                                        rectification="filter", method="numerical"))
    q0 = quat.IDENTITY
    assert add_imu(p, stamp=0.0, rates=W0, orientation=q0, now=0.0).accepted
    first = p._history.last
    assert first is not None and first.covariance is not None
    big = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
    assert add_imu(p, stamp=0.1, rates=W0 + 0.5, orientation=q0, now=0.1,
                   angular_velocity_covariance=big, orientation_covariance=big).accepted
    second = p._history.last
    assert second is not None and second.covariance is not None
    predicted = p._update._predict(first, second.stamp_ns)
    assert predicted is not None
    # the correction is the gain (~ P-/R ~ 1e-6) times the 0.5 rad/s innovation
    assert float(np.max(np.abs(second.omega - predicted.omega[-1]))) < 1e-5
    cov = second.covariance
    np.testing.assert_array_equal(cov, cov.T)
    assert np.all(np.linalg.eigvalsh(cov) > 0.0)
    # ... and the prediction of the first update's covariance, up to the gain's ~P-/R
    # (<= 1e-4 of the largest element: P- <= 1e-4, R = 1)
    update = p._update
    carried = update.predict_covariance(first.covariance, first.omega, predicted.omega[-1],
                                        np.zeros(3), 0.1)
    np.testing.assert_allclose(cov, carried, rtol=2e-4, atol=2e-4 * float(np.max(carried)))
    assert not np.allclose(carried, first.covariance, rtol=1e-6)  # it was carried


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def test_the_update_uses_the_full_measurement_covariance() -> None:
    """A gyro whose axes' errors are correlated (the REP-145 matrix, off-diagonal terms):
    the first state's rate covariance is that matrix, and one update is the textbook
    Kalman update with the full ``R`` (Joseph form, then the attitude error reset about
    the corrected attitude), not with its diagonal."""
    p = OnlinePredictor(PredictorConfig(inertia=INERTIA, spin_axis="z",
                                        rectification="filter", method="numerical"))
    r = np.array([[4.0, 1.5, -1.0], [1.5, 3.0, 0.5], [-1.0, 0.5, 2.0]]) * 1e-6
    assert add_imu(p, stamp=0.0, rates=W0, orientation=quat.IDENTITY, now=0.0,
                   angular_velocity_covariance=r.reshape(-1).tolist()).accepted
    first = p._history.last
    assert first is not None and first.covariance is not None
    np.testing.assert_allclose(first.covariance[:3, :3], r, rtol=1e-15, atol=0.0)

    update = p._update
    rng = np.random.default_rng(3)
    a = rng.normal(size=(6, 6)) * 1e-3
    prior = a @ a.T + 1e-6 * np.eye(6)  # a correlated prior, rates and attitude
    w, q, bias = np.array(W0, dtype=np.float64), quat.IDENTITY, np.zeros(3)
    z = w + np.array([2e-3, -1e-3, 1.5e-3])
    w1, _, _, posterior = update.correct(w, q, bias, prior, z, None, r, np.eye(3))
    h = np.hstack([np.eye(3), np.zeros((3, 3))])
    s = h @ prior @ h.T + r
    gain = prior @ h.T @ np.linalg.inv(s)
    dx = gain @ (z - w)
    keep = np.eye(6) - gain @ h
    expected = keep @ prior @ keep.T + gain @ r @ gain.T
    reset = np.eye(6)
    reset[3:, 3:] -= 0.5 * _skew(dx[3:])
    expected = reset @ expected @ reset.T
    np.testing.assert_allclose(w1, w + dx[:3], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(posterior, 0.5 * (expected + expected.T), rtol=1e-9,
                               atol=1e-9 * float(np.max(np.abs(expected))))
    # with the diagonal only, the update differs by far more than that tolerance
    _, _, _, diagonal = update.correct(w, q, bias, prior, z, None, np.diag(np.diag(r)),
                                       np.eye(3))
    assert float(np.max(np.abs(diagonal - posterior))) > 1e-3 * float(np.max(posterior))
