"""Outcomes: against the ``paper`` definition, on constructed states, and the
perturbation against the numerical reference on the same samples."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from attitude_predictor.core.quaternion import rotate
from attitude_predictor.core.scenario import load_scenario
from attitude_predictor.dispersion.chunk import run_chunk
from attitude_predictor.dispersion.outcomes import OUTCOMES, compute_outcomes, nutation_ratio
from attitude_predictor.dispersion.run import plan
from attitude_predictor.evaluation.paper import RPM, spin_change
from attitude_predictor.resources import config_path


def _one(scenario: Any, method: str, samples: int = 1, seed: int = 0) -> Any:
    tasks, _, _ = plan(scenario, method=method, seed=seed, samples=samples, chunk_size=samples)
    return run_chunk(tasks[0])


def test_spin_change_is_the_papers() -> None:
    geos = load_scenario(config_path("scenarios/geos1_manoeuvre.yaml")).variants["manoeuvre_2"]
    paper = spin_change(geos)
    # Numerical: the paper's mean comes from the integrated spin angle over the period of
    # the perturbation run's end; ours from the trapezoid over the sample's own period
    # (converged: 129 vs 513 window points agree to 1e-8 rad/s). The periods differ by
    # the spin difference (2.6 %) of the two runs, the means by ~3e-5 rad/s (2e-4 rel).
    numerical = _one(geos, "numerical").outcomes["spin_change_rad_s"][0]
    assert numerical == pytest.approx(paper.numerical_rpm / RPM, rel=3e-4)
    # Perturbation: the paper integrates the series' own spin angle, we its spin rate;
    # they differ at the solution's truncation order (the run differs 2.6 % from the
    # numerical one, these two by 7e-4 rel).
    perturbation = _one(geos, "perturbation").outcomes["spin_change_rad_s"][0]
    assert perturbation == pytest.approx(paper.perturbation_rpm / RPM, rel=1.5e-3)


def test_outcomes_on_constructed_states() -> None:
    # a body at constant rates (0, wt, W) about z with the spin rate falling linearly
    times = np.linspace(0.0, 10.0, 101)
    spin = 1.0 - 0.01 * times
    omega = np.zeros((1, len(times), 3))
    omega[0, :, 1], omega[0, :, 2] = 0.05, spin
    q = np.tile([0.0, 0.0, 0.0, 1.0], (1, len(times), 1))
    moments = np.array([[100.0, 150.0, 200.0]])
    out = compute_outcomes(times=times, window_index=0, omega=omega, quaternion=q,
                           inertia=moments, moments=moments,
                           spin_axis_body=np.array([[0.0, 0.0, 1.0]]), spin_index=2,
                           nominal_axis_inertial=np.array([1.0, 0.0, 0.0]),
                           limit=(0.95, None))
    assert out["spin_rate_end_rad_s"][0] == pytest.approx(0.9)
    assert out["spin_rate_min_rad_s"][0] == pytest.approx(0.9)
    # linear spin: the trapezoid is exact; the period (33 s) exceeds the run: whole run
    assert out["spin_change_rad_s"][0] == pytest.approx(-0.05, rel=1e-12)
    assert out["nutation_angle_end_rad"][0] == pytest.approx(math.atan2(150 * 0.05, 200 * 0.9))
    assert out["nutation_angle_max_rad"][0] == pytest.approx(math.atan2(150 * 0.05, 200 * 0.9))
    assert out["spin_axis_drift_rad"][0] == pytest.approx(math.pi / 2)
    assert out["limit_crossing_time_s"][0] == pytest.approx(5.0)  # 1 - 0.01 t = 0.95


def _agreement(samples: int) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    scenario = load_scenario(config_path("scenarios/hipparcos_dispersion.yaml"))
    return (_one(scenario, "perturbation", samples, seed=4).outcomes,
            _one(scenario, "numerical", samples, seed=4).outcomes)


# The second-order solution's error at eps ~ 0.04 (HIPPARCOS, eps of the samples <= 0.05):
# rates O(eps^3 Omega) = 1.3e-4 * 8.2e-4 ~ 1e-7 rad/s, angles O(eps^3) ~ 1.3e-4 rad.
# The same samples, so percentiles differ by at most the largest per-sample difference.
RATE_TOL = 1e-7
ANGLE_TOL = 1.3e-4
TOLERANCE = {"spin_rate_end_rad_s": RATE_TOL, "spin_rate_min_rad_s": RATE_TOL,
             "spin_change_rad_s": RATE_TOL, "nutation_angle_end_rad": ANGLE_TOL,
             "nutation_angle_max_rad": ANGLE_TOL, "spin_axis_drift_rad": ANGLE_TOL,
             "limit_crossing_time_s": 1.0}  # s: a crossing moves by RATE_TOL / spin drift


def _check(samples: int) -> None:
    pert, num = _agreement(samples)
    for name in OUTCOMES:
        a, b = pert[name], num[name]
        assert np.array_equal(np.isnan(a), np.isnan(b)), name
        if np.all(np.isnan(a)):
            continue
        pa = np.nanpercentile(a, [5, 50, 95])
        pb = np.nanpercentile(b, [5, 50, 95])
        assert np.all(np.abs(pa - pb) <= TOLERANCE[name]), (name, pa, pb)


def test_perturbation_agrees_with_numerical_percentiles_small() -> None:
    _check(24)


@pytest.mark.slow
def test_perturbation_agrees_with_numerical_percentiles_2000() -> None:
    _check(2000)


def _readable_outcomes(*, times: np.ndarray, window_index: int, omega: np.ndarray,
                       quaternion: np.ndarray, inertia: np.ndarray, moments: np.ndarray,
                       spin_axis_body: np.ndarray, spin_index: int,
                       nominal_axis_inertial: np.ndarray | None,
                       limit: tuple[float | None, float | None] | None
                       ) -> dict[str, np.ndarray]:
    """The outcomes' definition (the module docstring) in array operations: the oracle
    of the compiled pass."""
    n = omega.shape[0]
    spin = np.einsum("nmk,nk->nm", omega, spin_axis_body)
    duration = float(times[-1])
    with np.errstate(divide="ignore", invalid="ignore"):
        period = 2 * np.pi / (nutation_ratio(moments, spin_index) * np.abs(spin[:, -1]))
    w_t, w_s = times[window_index:], spin[:, window_index:]
    cumulative = np.concatenate([np.zeros((n, 1)), np.cumsum(
        0.5 * (w_s[:, 1:] + w_s[:, :-1]) * np.diff(w_t), axis=1)], axis=1)
    start = np.clip(duration - period, w_t[0], duration)
    at_start = np.array([np.interp(start[i], w_t, cumulative[i]) for i in range(n)])
    length = duration - start
    with np.errstate(invalid="ignore"):
        mean = np.where(length > 0, (cumulative[:, -1] - at_start)
                        / np.where(length > 0, length, 1.0), spin[:, -1])
    momentum = (omega * inertia[:, None, :] if inertia.ndim == 2
                else np.einsum("nij,nmj->nmi", inertia, omega))
    along = np.einsum("nmk,nk->nm", momentum, spin_axis_body)
    across = np.linalg.norm(np.cross(momentum, spin_axis_body[:, None, :]), axis=-1)
    nutation = np.arctan2(across, along)
    axis_end = rotate(quaternion[:, -1], spin_axis_body)
    drift = (np.zeros(n) if nominal_axis_inertial is None else np.arctan2(
        np.linalg.norm(np.cross(axis_end, nominal_axis_inertial), axis=-1),
        axis_end @ nominal_axis_inertial))
    crossing = np.full(n, np.nan)
    if limit is not None:
        low, high = limit
        with np.errstate(invalid="ignore"):
            outside = ((spin < low) if low is not None else np.zeros(spin.shape, bool)) | (
                (spin > high) if high is not None else np.zeros(spin.shape, bool))
        for i in np.flatnonzero(outside.any(axis=1)):
            k = int(np.argmax(outside[i]))
            if k == 0:
                crossing[i] = times[0]
                continue
            bound = low if (low is not None and spin[i, k] < low) else high
            s0, s1 = spin[i, k - 1], spin[i, k]
            fraction = (bound - s0) / (s1 - s0) if s1 != s0 else 1.0
            crossing[i] = times[k - 1] + fraction * (times[k] - times[k - 1])
    return {"spin_rate_end_rad_s": spin[:, -1], "spin_rate_min_rad_s": spin.min(axis=1),
            "spin_change_rad_s": mean - spin[:, 0], "nutation_angle_end_rad": nutation[:, -1],
            "nutation_angle_max_rad": nutation.max(axis=1), "spin_axis_drift_rad": drift,
            "limit_crossing_time_s": crossing}


@pytest.mark.parametrize("window_index", [0, 40])
@pytest.mark.parametrize("tensor", [False, True])
def test_the_compiled_outcomes_are_their_definition(window_index: int, tensor: bool) -> None:
    # random bodies and rate histories with every kind of sample: a crossing below and
    # above the limit, one starting outside it, none, a period longer and shorter than
    # the window, a zero spin rate at the end (an infinite period) and NaN states (a
    # failed sample)
    rng = np.random.default_rng(7)
    n, m = 40, 129
    times = np.linspace(0.0, 100.0, m)
    moments = rng.uniform(80.0, 200.0, (n, 3))
    moments[:, 2] = moments[:, :2].max(axis=1) + rng.uniform(5.0, 50.0, n)  # major axis z
    spin = rng.uniform(0.2, 2.0, n)[:, None] + rng.normal(0.0, 0.3, (n, 1)) * np.sin(
        rng.uniform(0.0, 1.0, (n, 1)) * times)
    omega = np.stack([rng.normal(0.0, 0.05, (n, m)), rng.normal(0.0, 0.05, (n, m)), spin], -1)
    omega[3, -1, 2] = 0.0
    omega[5] = np.nan
    q = rng.normal(size=(n, m, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    axis = np.tile([0.0, 0.0, 1.0], (n, 1))
    axis[::2] *= -1.0
    rotation = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    inertia = (np.einsum("ij,nj,kj->nik", rotation, moments, rotation) if tensor else moments)
    if tensor:  # the same states in the rotated body frame
        omega, axis = omega @ rotation.T, axis @ rotation.T
    for limit in [(0.6, 1.5), (None, 1.2), (0.9, None), None]:
        for nominal in (np.array([0.0, 0.6, 0.8]), None):
            kwargs = dict(times=times, window_index=window_index, omega=omega, quaternion=q,
                          inertia=inertia, moments=moments, spin_axis_body=axis,
                          spin_index=2, nominal_axis_inertial=nominal, limit=limit)
            with np.errstate(invalid="ignore", divide="ignore"):
                got = compute_outcomes(**kwargs)  # type: ignore[arg-type]
                want = _readable_outcomes(**kwargs)  # type: ignore[arg-type]
            for name in OUTCOMES:
                # the same operations in another order (einsum's sums, the interpolation's
                # search): rounding of the last bits of the largest term
                scale = np.nanmax(np.abs(want[name])) if np.any(np.isfinite(want[name])) else 1
                assert np.array_equal(np.isnan(got[name]), np.isnan(want[name])), name
                np.testing.assert_allclose(got[name], want[name], rtol=0,
                                           atol=1e-14 * scale, err_msg=name)
            crossed = np.isfinite(got["limit_crossing_time_s"])
            if limit is not None:
                assert 0 < crossed.sum() < n - 1  # some cross, not all
