"""Forecast covariance validated for statistical consistency against the numerical truth.

For each case (a body spinning about its major or minor axis, a state, a torque, noise
levels) the true initial rates, attitude, inertia and torque are drawn from the stated
distributions with the input model (:mod:`attitude_predictor.core.uncertainty`, the
one the dispersion uses), integrated numerically, and scored by the normalised
estimation error squared (NEES, 3 dof) of the truth about the prediction, at 1, 10 and
60 s and one nutation period, for rates and attitude:

* the mean NEES over R runs, times R, is chi-square with 3R dof if the covariance is
  right (errors Gaussian); the test's two-sided interval has family-wise false-failure
  probability ALPHA, Bonferroni-divided over every mean the module checks;
* the fraction of runs whose attitude error lies inside the predicted 95 % ellipsoid
  (NEES <= chi2.ppf(0.95, 3)) is binomial(R, 0.95): the same family-wise interval.

The cases lie inside the validated domain (README "Forecast uncertainty"); each must be
``covariance_valid`` up to 10 s. The two-sided checks apply where the covariance is the
inputs' own; where the truncation floor dominates (it is a bound) or the forecast flags
a point, only over-confidence fails the test.

The truth: a fixed-step RK4 of Euler's equations and quaternion kinematics, vectorised
over the runs, steps landing on the output times and torque switches; its error
against the DOP853 reference (rtol 1e-11) is checked below to be under 1e-8 rad,
rad/s, four orders under the smallest predicted 1-sigma of the cases.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
import pytest
from scipy import stats

import attitude_predictor as ap
from attitude_predictor.core import covariance as cov
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core import reference
from attitude_predictor.core import uncertainty as unc
from attitude_predictor.core.rigid_body import RigidBody

ALPHA = 0.01  # family-wise false-failure probability of the module's default tests
RUNS = 200


@dataclass(frozen=True)
class Case:
    name: str
    inertia: Any
    omega0: tuple[float, float, float]
    torque: Any
    q0: tuple[float, float, float, float] = (0.1, -0.2, 0.3, 0.927)
    rate_sigma: float = 2e-4  # rad/s, each axis
    attitude_sigma: float = 2e-3  # rad, each axis
    inertia_stddev: Any = 0.01  # relative
    torque_stddev: tuple[float, float] = (0.03, 0.01)
    extra: dict[str, Any] = field(default_factory=dict)


CASES = [
    Case("major-axis", (100.0, 120.0, 150.0), (0.03, -0.02, 1.0), (0.02, -0.01, 0.05)),
    Case("minor-axis", (150.0, 120.0, 60.0), (0.02, 0.03, -0.8), (0.01, 0.02, -0.02),
         inertia_stddev=(1.0, 1.0, 0.5)),
    Case("tensor, schedule", [[110.0, 4.0, -2.0], [4.0, 95.0, 3.0], [-2.0, 3.0, 140.0]],
         (0.02, 0.0, 0.7), [(0.0, (0.0, 0.02, 0.03)), (5.0, (0.0, 0.0, 0.0)),
                            (20.0, (0.01, -0.01, -0.04))],
         rate_sigma=5e-4, attitude_sigma=5e-3, torque_stddev=(0.05, 0.02)),
]


def _nutation_period(case: Case) -> float:
    body = RigidBody.from_inertia(case.inertia)
    frame = body.frame_for(np.asarray(case.omega0))
    ix, iy, iz = frame.moments
    k = math.sqrt((iz - ix) * (iz - iy) / (ix * iy))
    return 2.0 * math.pi / (k * abs(float(np.asarray(case.omega0) @ frame.spin_axis_body)))


def _horizons(case: Case) -> np.ndarray:
    return np.array(sorted([1.0, 10.0, 60.0, _nutation_period(case)]))


def _schedule(torque: Any) -> list[tuple[float, np.ndarray]]:
    return [(float(s), np.asarray(v, dtype=float)) for s, v in
            ap.core.propagation.normalize_schedule(torque)]


@numba.njit(cache=True)
def _rk4(tensor: np.ndarray, inverse: np.ndarray, w: np.ndarray, q: np.ndarray,
         torque: np.ndarray, span: float, steps: int) -> None:  # pragma: no cover
    """``steps`` RK4 steps of Euler's equations (eq. 2) and q' = q (x) (w, 0) / 2,
    in place."""
    h = span / steps
    k = np.empty((4, 7))
    y = np.empty(7)
    for _ in range(steps):
        for stage in range(4):
            a = 0.0 if stage == 0 else (0.5 if stage < 3 else 1.0)
            for j in range(3):
                y[j] = w[j] + (a * h * k[stage - 1, j] if stage else 0.0)
            for j in range(4):
                y[3 + j] = q[j] + (a * h * k[stage - 1, 3 + j] if stage else 0.0)
            hx = tensor[0, 0] * y[0] + tensor[0, 1] * y[1] + tensor[0, 2] * y[2]
            hy = tensor[1, 0] * y[0] + tensor[1, 1] * y[1] + tensor[1, 2] * y[2]
            hz = tensor[2, 0] * y[0] + tensor[2, 1] * y[1] + tensor[2, 2] * y[2]
            rx = torque[0] - (y[1] * hz - y[2] * hy)
            ry = torque[1] - (y[2] * hx - y[0] * hz)
            rz = torque[2] - (y[0] * hy - y[1] * hx)
            for j in range(3):
                k[stage, j] = inverse[j, 0] * rx + inverse[j, 1] * ry + inverse[j, 2] * rz
            x_, y_, z_, w_ = y[3], y[4], y[5], y[6]
            k[stage, 3] = 0.5 * (w_ * y[0] + y_ * y[2] - z_ * y[1])
            k[stage, 4] = 0.5 * (w_ * y[1] + z_ * y[0] - x_ * y[2])
            k[stage, 5] = 0.5 * (w_ * y[2] + x_ * y[1] - y_ * y[0])
            k[stage, 6] = -0.5 * (x_ * y[0] + y_ * y[1] + z_ * y[2])
        for j in range(3):
            w[j] += h / 6.0 * (k[0, j] + 2 * k[1, j] + 2 * k[2, j] + k[3, j])
        for j in range(4):
            q[j] += h / 6.0 * (k[0, 3 + j] + 2 * k[1, 3 + j] + 2 * k[2, 3 + j] + k[3, 3 + j])
    norm = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
    for j in range(4):
        q[j] /= norm


def truth(tensors: np.ndarray, omega0: np.ndarray, q0: np.ndarray, starts: np.ndarray,
          torques: np.ndarray, times: np.ndarray, step: float = 5e-3
          ) -> tuple[np.ndarray, np.ndarray]:
    """RK4 of R runs: tensors (R, 3, 3), omega0 (R, 3), q0 (R, 4), schedule starts (P,)
    and torques (R, P, 3); states (R, M, 3), (R, M, 4) at times (M,)."""
    marks = np.unique(np.concatenate([times, starts[starts > 0], [0.0]]))
    out_w = np.empty((len(omega0), len(times), 3))
    out_q = np.empty((len(omega0), len(times), 4))
    for r in range(len(omega0)):
        w, q = omega0[r].copy(), q0[r].copy()
        inverse = np.linalg.inv(tensors[r])
        now = 0.0
        for mark in marks:
            span = mark - now
            if span > 0:
                piece = np.searchsorted(starts, now, side="right") - 1
                _rk4(tensors[r], inverse, w, q, torques[r, piece], span,
                     max(1, math.ceil(span / step)))
                now = mark
            hit = np.flatnonzero(times == mark)
            out_w[r, hit], out_q[r, hit] = w, q
    return out_w, out_q


def _draw(case: Case, rng: np.random.Generator, runs: int
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """True inputs of ``runs`` runs, drawn with the input model."""
    model = unc.UncertaintyModel.build(inertia_stddev=case.inertia_stddev)
    w = unc.draw_rates(rng, case.omega0, np.eye(3) * case.rate_sigma**2, runs)
    q = unc.draw_attitude(rng, quat.normalize(np.array(case.q0)),
                          np.eye(3) * case.attitude_sigma**2, runs)
    assert model.inertia_stddev is not None
    inertia = unc.draw_inertia(rng, case.inertia, model.inertia_stddev if not
                               model.inertia_relative else float(model.inertia_stddev[0]),
                               runs, relative=model.inertia_relative)
    tensors = inertia if inertia.ndim == 3 else np.einsum("ri,ij->rij", inertia, np.eye(3))
    schedule = _schedule(case.torque)
    starts = np.array([s for s, _ in schedule])
    stddev = unc.TorqueStddev(*case.torque_stddev)
    torques = np.stack([unc.draw_torque(rng, v, stddev, runs) for _, v in schedule], axis=1)
    return tensors, w, q, starts, torques


def _prediction(case: Case, times: np.ndarray) -> ap.PropagationResult:
    return ap.propagate(case.inertia, case.omega0, quat.normalize(np.array(case.q0)),
                        case.torque, times,
                        omega0_covariance=np.eye(3) * case.rate_sigma**2,
                        q0_covariance=np.eye(3) * case.attitude_sigma**2,
                        inertia_stddev=case.inertia_stddev, torque_stddev=case.torque_stddev)


def _nees(error: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """(R, M) NEES of errors (R, M, 3) about covariances (M, 3, 3)."""
    return np.einsum("rmi,mij,rmj->rm", error, np.linalg.inv(covariance), error)


def scores(case: Case, runs: int, seed: int) -> dict[str, np.ndarray]:
    times = _horizons(case)
    result = _prediction(case, times)
    tensors, w, q, starts, torques = _draw(case, np.random.default_rng(seed), runs)
    true_w, true_q = truth(tensors, w, q, starts, torques, times)
    assert result.rate_covariance is not None and result.attitude_covariance is not None
    assert result.covariance_valid is not None
    rate = _nees(true_w - result.omega[None], result.rate_covariance)
    attitude = _nees(cov.error_rotation_vector(result.quaternion[None], true_q),
                     result.attitude_covariance)
    assert result.rate_error_estimate is not None
    assert result.attitude_error_estimate is not None
    # the floor's mean share over the covariance's principal directions
    share = {f"{kind}_floor_share": estimate**2 * np.trace(np.linalg.inv(c), axis1=1,
                                                           axis2=2) / 3.0
             for kind, estimate, c in (
                 ("rate", result.rate_error_estimate, result.rate_covariance),
                 ("attitude", result.attitude_error_estimate, result.attitude_covariance))}
    return {"times": times, "rate": rate, "attitude": attitude,
            "valid": result.covariance_valid, **share}


def _mean_interval(runs: int, tests: int) -> tuple[float, float]:
    a = ALPHA / tests
    return (stats.chi2.ppf(a / 2, 3 * runs) / runs, stats.chi2.ppf(1 - a / 2, 3 * runs) / runs)


def _coverage_interval(runs: int, tests: int) -> tuple[float, float]:
    a = ALPHA / tests
    return (stats.binom.ppf(a / 2, runs, 0.95) / runs, stats.binom.ppf(1 - a / 2, runs, 0.95)
            / runs)


# every mean (2 per horizon) and coverage (1 per horizon) the default tests check
_TESTS = len(CASES) * 4 * 3


def test_truth_matches_the_dop853_reference() -> None:
    case = CASES[2]
    tensors, w, q, starts, torques = _draw(case, np.random.default_rng(5), 2)
    times = _horizons(case)
    true_w, true_q = truth(tensors, w, q, starts, torques, times)
    for r in range(2):
        schedule = [(float(s), torques[r, k]) for k, s in enumerate(starts)]
        ref = reference.integrate(tensors[r], w[r], q[r], schedule, times)
        assert np.max(np.abs(ref.omega - true_w[r])) < 1e-8
        assert np.max(quat.angle_between(ref.quaternion, true_q[r])) < 1e-8


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_nees_inside_chi_square_interval(case: Case) -> None:
    """Two-sided where the covariance is the inputs' (the truncation floor under 10 % of
    it, on average over its principal directions); where the floor dominates (a bound, up to 3x the true error, README) or
    the forecast flags its covariance, it must still not be over-confident."""
    s = scores(case, RUNS, seed=11)
    assert np.all(s["valid"][s["times"] <= 10.0]), (
        f"{case.name}: covariance flagged at {s['times'][~s['valid']]}")
    low, high = _mean_interval(RUNS, _TESTS)
    cov_low, cov_high = _coverage_interval(RUNS, _TESTS)
    limit = stats.chi2.ppf(0.95, 3)
    for m, t in enumerate(s["times"]):
        for kind in ("rate", "attitude"):
            tight = bool(s["valid"][m] and s[f"{kind}_floor_share"][m] < 0.1)
            lower = low if tight else 0.0
            mean = float(np.mean(s[kind][:, m]))
            assert lower <= mean <= high, (f"{case.name} {kind} at {t:.1f} s: mean NEES "
                                           f"{mean:.3f} outside [{lower:.3f}, {high:.3f}]")
        inside = float(np.mean(s["attitude"][:, m] <= limit))
        tight = bool(s["valid"][m] and s["attitude_floor_share"][m] < 0.1)
        assert (cov_low if tight else 0.0) <= inside <= (cov_high if tight else 1.0), (
            f"{case.name} at {t:.1f} s: {inside:.3f} inside the 95 % ellipsoid")


LARGE_EPS = Case("tensor, eps 0.16", CASES[2].inertia, (0.05, 0.0, 0.7), CASES[2].torque,
                 rate_sigma=5e-4, attitude_sigma=5e-3, torque_stddev=(0.05, 0.02))


def test_large_eps_is_flagged() -> None:
    """At eps ~ 0.16 the rate covariance measured over-confident (mean NEES 3.8 at one
    nutation period, 200 runs, above the interval's 3.6): outside the validated domain,
    so every point is flagged."""
    result = _prediction(LARGE_EPS, _horizons(LARGE_EPS))
    assert result.eps > cov.MAX_EPS
    assert result.covariance_valid is not None and not np.any(result.covariance_valid)


def random_cases(seed: int) -> list[Case]:
    """Bodies spinning about the major and the minor axis (moment ratios 1.1-1.5 and
    1.1-1.4, triangle inequality), eps 0.02, 0.06 and 0.1, relative inertia 1-sigma
    0.5 %, 2 % and 5 %, spin 0.3-2 rad/s of either sign, torque ~N(0, 0.02 N m) per
    axis, gyro 1e-4 or 1e-3 rad/s and attitude 1e-3 or 1e-2 rad, torque 3 % and 1 deg."""
    rng = np.random.default_rng(seed)
    cases = []
    for axis in ("major", "minor"):
        for eps in (0.02, 0.06, 0.1):
            for relative in (0.005, 0.02, 0.05):
                while True:
                    a = rng.uniform(60, 150)
                    b = a * rng.uniform(1.1, 1.5)
                    c = b * rng.uniform(1.1, 1.4)
                    if c < a + b:
                        break
                spin = rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 2.0)
                angle = rng.uniform(0, 2 * np.pi)
                omega = (abs(spin) * eps * np.cos(angle), abs(spin) * eps * np.sin(angle),
                         spin)
                cases.append(Case(
                    f"{axis} eps {eps} inertia {relative}", (a, b, c) if axis == "major"
                    else (c, b, a), omega, tuple(rng.normal(0.0, 0.02, 3)),
                    rate_sigma=float(rng.choice([1e-4, 1e-3])),
                    attitude_sigma=float(rng.choice([1e-3, 1e-2])),
                    inertia_stddev=relative, torque_stddev=(0.03, 0.0175)))
    return cases


@pytest.mark.slow
def test_random_cases_never_over_confident_where_valid() -> None:
    """18 random cases x 4 horizons x rates/attitude, 1000 runs each: at every point the
    forecast marks valid, the mean NEES is under the Bonferroni-widened upper bound;
    where the inputs' covariance dominates (floor share < 10 %, mean over directions) inside the two-sided
    interval. Prints the table (README "Forecast uncertainty")."""
    runs = 1000
    cases = random_cases(2024)
    tests = len(cases) * 4 * 2
    low, high = _mean_interval(runs, tests)
    failures = []
    for case in cases:
        s = scores(case, runs, seed=7)
        for m, t in enumerate(s["times"]):
            row = [f"{case.name:28s} t={t:6.1f} valid={int(s['valid'][m])}"]
            for kind in ("rate", "attitude"):
                mean = float(np.mean(s[kind][:, m]))
                share = float(s[f"{kind}_floor_share"][m])
                row.append(f"{kind} {mean:9.2f} (floor {share:.2f})")
                if not s["valid"][m]:
                    continue
                if mean > high or (share < 0.1 and mean < low):
                    failures.append((case.name, t, kind, mean, share))
            print(" ".join(row))
    print(f"interval [{low:.3f}, {high:.3f}] for {runs} runs, {tests} tests")
    assert not failures, failures
