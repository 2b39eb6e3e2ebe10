"""Forecast covariance: API contract, exact parts, and the compiled sigma-point path
against the public one. Statistical consistency: test_uncertainty_consistency.py."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

import attitude_predictor as ap
from attitude_predictor.core import covariance as cov
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core import reference, sigma_kernels
from attitude_predictor.core import uncertainty as unc
from attitude_predictor.core.settings import DEFAULT_SETTINGS

INERTIA = (100.0, 120.0, 150.0)
W0 = np.array([0.03, -0.02, 1.0])
Q0 = quat.normalize(np.array([0.1, -0.2, 0.3, 0.9]))
TORQUE = np.array([0.02, -0.01, 0.05])
TIMES = np.linspace(0.0, 40.0, 41)
ALL = {"omega0_covariance": np.diag([1e-8, 2e-8, 4e-8]),
       "q0_covariance": np.diag([1e-6, 4e-6, 1e-6]), "inertia_stddev": 0.02,
       "torque_stddev": (0.03, 0.01)}


def test_without_uncertainty_the_result_is_unchanged() -> None:
    plain = ap.propagate(INERTIA, W0, Q0, TORQUE, TIMES)
    assert plain.rate_covariance is None and plain.attitude_covariance is None
    assert plain.covariance_valid is None
    with_cov = ap.propagate(INERTIA, W0, Q0, TORQUE, TIMES, **ALL)
    # the nominal prediction stays exactly what it is without uncertainty input
    assert np.array_equal(with_cov.omega, plain.omega)
    assert np.array_equal(with_cov.quaternion, plain.quaternion)
    assert np.array_equal(with_cov.rate_error_estimate, plain.rate_error_estimate)


def test_shapes_symmetric_positive_definite() -> None:
    r = ap.propagate(INERTIA, W0, Q0, TORQUE, TIMES, **ALL)
    assert r.rate_covariance is not None and r.attitude_covariance is not None
    assert r.covariance_valid is not None and r.covariance_valid.shape == (len(TIMES),)
    for c in (r.rate_covariance, r.attitude_covariance):
        assert c.shape == (len(TIMES), 3, 3)
        assert np.array_equal(c, np.swapaxes(c, 1, 2))
        assert np.all(np.linalg.eigvalsh(c) > 0.0)
    # at the epoch: the input covariances (plus a zero truncation floor), to rounding
    for got, given in ((r.rate_covariance[0], ALL["omega0_covariance"]),
                       (r.attitude_covariance[0], ALL["q0_covariance"])):
        assert np.all(np.abs(got - given) <= 1e-12 * np.max(given))


def test_initial_attitude_block_is_exact() -> None:
    """q_true = q0 Exp(a) gives q_pred^-1 q_true = Exp(C(dq)^T a) at every time, for a
    large a too; the covariance C^T P C is therefore exact."""
    p = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, -0.3], [0.0, -0.3, 3.0]]) * 1e-4
    r = ap.propagate(INERTIA, W0, Q0, TORQUE, TIMES, q0_covariance=p)
    a = np.array([0.3, -0.2, 0.1])
    shifted = ap.propagate(INERTIA, W0, unc.apply_attitude(Q0, a[None])[0], TORQUE, TIMES)
    dq = quat.multiply(quat.conjugate(Q0), r.quaternion)
    c = quat.to_matrix(dq)
    expected = np.einsum("nki,k->ni", c, a)
    assert np.allclose(cov.error_rotation_vector(r.quaternion, shifted.quaternion), expected,
                       atol=1e-9)
    assert r.attitude_covariance is not None and r.rate_covariance is not None
    floor = (np.asarray(r.attitude_error_estimate) ** 2)[:, None, None] * np.eye(3)
    assert np.allclose(r.attitude_covariance - floor,
                       np.einsum("nki,kl,nlj->nij", c, p, c), rtol=1e-12, atol=1e-20)
    # the rates do not depend on the attitude: only the truncation floor
    rate_floor = (np.asarray(r.rate_error_estimate) ** 2)[:, None, None] * np.eye(3)
    assert np.allclose(r.rate_covariance, rate_floor, rtol=1e-12, atol=0)


def _jacobians(states: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
               h: float) -> tuple[np.ndarray, np.ndarray]:
    """Central differences ``(N, 3, 3)`` of rates and attitude (``dtheta``) in the
    initial rates at step ``h``."""
    jac_rate = np.empty((len(TIMES), 3, 3))
    jac_att = np.empty((len(TIMES), 3, 3))
    for k in range(3):
        step = np.zeros(3)
        step[k] = h
        (w_plus, q_plus), (w_minus, q_minus) = states(W0 + step), states(W0 - step)
        jac_rate[:, :, k] = (w_plus - w_minus) / (2 * h)
        jac_att[:, :, k] = cov.error_rotation_vector(q_minus, q_plus) / (2 * h)
    return jac_rate, jac_att


def _linear_part_error(r: ap.PropagationResult, jacobians: tuple[np.ndarray, np.ndarray],
                       p: np.ndarray) -> list[float]:
    """The largest ``|C - floor - J P J^T|`` (less 1e-24 of rounding) relative to
    ``trace(J P J^T)``, rates and attitude."""
    assert r.rate_covariance is not None and r.attitude_covariance is not None
    floor_r = (np.asarray(r.rate_error_estimate) ** 2)[:, None, None] * np.eye(3)
    floor_a = (np.asarray(r.attitude_error_estimate) ** 2)[:, None, None] * np.eye(3)
    errors = []
    for got, jac, floor in ((r.rate_covariance, jacobians[0], floor_r),
                            (r.attitude_covariance, jacobians[1], floor_a)):
        want = np.einsum("nik,kl,njl->nij", jac, p, jac)
        scale = np.trace(want, axis1=1, axis2=2)[:, None, None]
        error = np.abs(got - floor - want) - 1e-24
        some = scale[:, 0, 0] > 0.0
        assert np.all(error[~some] <= 0.0)
        errors.append(float(max(0.0, np.max(error[some] / scale[some]))))
    return errors


def test_small_rate_noise_gives_the_linear_map() -> None:
    """The initial rates' part is J P J^T, J the Jacobian of the model (Euler's equations
    and the kinematics): central differences of the numerical reference (DOP853, rtol
    1e-12) at 3e-6 rad/s agree to 1e-4 relative (the linearised integration's bound is
    2e-5, the differences' rounding 1e-12 / 3e-6 ~ 3e-7, their truncation h^2 ~ 1e-11).
    The perturbation series' own central differences agree to its accuracy: rates
    1e-4 (measured 2e-5), attitude 2e-3 (measured 5e-4; its attitude is one order less
    accurate than its rates, attitude_error_estimate 4e-4 rad here)."""
    sigma = 1e-5
    p = np.eye(3) * sigma**2
    r = ap.propagate(INERTIA, W0, Q0, TORQUE, TIMES, omega0_covariance=p)

    def model(w0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = reference.integrate(np.diag(INERTIA), w0, Q0, [(0.0, TORQUE)], TIMES,
                                  rtol=1e-12, atol=1e-15)
        return out.omega, out.quaternion

    def series(w0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = ap.propagate(INERTIA, w0, Q0, TORQUE, TIMES)
        return out.omega, out.quaternion

    rate_error, attitude_error = _linear_part_error(r, _jacobians(model, 3e-6), p)
    assert rate_error <= 1e-4 and attitude_error <= 1e-4
    rate_error, attitude_error = _linear_part_error(r, _jacobians(series, 3e-6), p)
    assert rate_error <= 1e-4 and attitude_error <= 2e-3


def test_small_torque_uncertainty_gives_the_linear_map() -> None:
    """The torque's part is sum_k S_k Sigma S_k^T over the schedule's non-zero entries,
    S_k the model's sensitivity to the entry's magnitude and two direction components
    (apply_torque's definition): central differences of the numerical reference (rtol
    1e-12) at 1e-4 (relative, rad) agree to 1e-4 relative, as for the initial rates."""
    schedule = [(0.0, TORQUE), (10.0, np.zeros(3)), (25.0, -2.0 * TORQUE)]
    sigma = (1e-4, 2e-4)
    r = ap.propagate(INERTIA, W0, Q0, schedule, TIMES, torque_stddev=sigma)
    h = 1e-4
    want = np.zeros((2, len(TIMES), 3, 3))
    for entry in (0, 2):
        for magnitude, direction, s in (([h], None, sigma[0]), (None, [[h, 0.0]], sigma[1]),
                                        (None, [[0.0, h]], sigma[1])):
            runs = []
            for sign in (1.0, -1.0):
                value = unc.apply_torque(
                    schedule[entry][1],
                    magnitude=None if magnitude is None else sign * np.asarray(magnitude),
                    direction=None if direction is None else sign * np.asarray(direction))[0]
                shifted = [(t, value if k == entry else v)
                           for k, (t, v) in enumerate(schedule)]
                runs.append(reference.integrate(np.diag(INERTIA), W0, Q0, shifted, TIMES,
                                                rtol=1e-12, atol=1e-15))
            d_rate = (runs[0].omega - runs[1].omega) / (2 * h) * s
            d_att = cov.error_rotation_vector(runs[1].quaternion, runs[0].quaternion) / (2 * h) * s
            want[0] += np.einsum("ni,nj->nij", d_rate, d_rate)
            want[1] += np.einsum("ni,nj->nij", d_att, d_att)
    assert r.rate_covariance is not None and r.attitude_covariance is not None
    for got, estimate, expected in ((r.rate_covariance, r.rate_error_estimate, want[0]),
                                    (r.attitude_covariance, r.attitude_error_estimate,
                                     want[1])):
        floor = (np.asarray(estimate) ** 2)[:, None, None] * np.eye(3)
        scale = np.trace(expected, axis1=1, axis2=2)[:, None, None]
        assert np.all(np.abs(got - floor - expected) <= 1e-4 * scale + 1e-24)


def test_linearised_spin_angle_spread_flags_the_forecast() -> None:
    """A spin-rate 1-sigma s spreads the spin angle by s t: flagged by the attitude
    limit once that is well over MAX_ATTITUDE_SIGMA, valid while well under it (the
    nutation phase, K s t with K = 0.354 here, stays under MAX_PHASE_SIGMA until then:
    for K < MAX_PHASE_SIGMA / MAX_ATTITUDE_SIGMA the attitude limit comes first)."""
    s = 0.01
    times = np.linspace(0.0, 200.0, 201)
    r = ap.propagate(INERTIA, W0, Q0, np.zeros(3), times,
                     omega0_covariance=np.diag([1e-10, 1e-10, s**2]))
    assert r.covariance_valid is not None
    spread = s * times
    assert np.all(r.covariance_valid[spread < 0.8 * cov.MAX_ATTITUDE_SIGMA])
    assert not np.any(r.covariance_valid[spread > 1.25 * cov.MAX_ATTITUDE_SIGMA])


def test_flags_of_the_linearised_part() -> None:
    """combined_validity without sigma pairs: the nutation phase 1-sigma K sigma_psi
    against MAX_PHASE_SIGMA, the rates' second-order estimate sqrt(3 trace) / |w|
    against NONLINEARITY_LIMIT, each on its own."""
    n = 4
    covariances = np.zeros((2, n, 3, 3))
    omega = np.tile([0.0, 0.0, 1.0], (n, 1))
    big_k = 0.8
    linearised = np.zeros((2, n))
    linearised[0] = (np.array([0.9, 1.1, 0.5, 0.5]) * cov.MAX_PHASE_SIGMA / big_k) ** 2
    linearised[1] = np.array([0.0, 0.0, 0.9, 1.1]) ** 2 * cov.NONLINEARITY_LIMIT**2 / 3.0
    valid = np.empty(n, dtype=np.bool_)
    sigma_kernels.combined_validity(np.zeros((0, n)), np.arange(n, dtype=float),
                                    np.arange(n, dtype=float), np.zeros((2, n)),
                                    np.zeros((2, n)), covariances, linearised, big_k, omega,
                                    cov.NONLINEARITY_LIMIT, cov.MAX_PHASE_SIGMA,
                                    cov.MAX_RELATIVE_PHASE_SIGMA, cov.MAX_ATTITUDE_SIGMA,
                                    valid)
    assert valid.tolist() == [True, False, True, False]


def test_large_rate_uncertainty_is_flagged() -> None:
    """A rate 1-sigma comparable to the rates themselves: Euler's second-order term is
    as large as the first (sqrt(3) sigma > NONLINEARITY_LIMIT |w|), flagged from the
    start."""
    r = ap.propagate(INERTIA, W0, Q0, TORQUE, TIMES[:5],
                     omega0_covariance=np.eye(3) * 0.4**2)
    assert r.covariance_valid is not None and not np.any(r.covariance_valid)
    small = ap.propagate(INERTIA, W0, Q0, TORQUE, TIMES[:5],
                         omega0_covariance=np.eye(3) * 0.04**2)
    assert small.covariance_valid is not None and small.covariance_valid[0]


def test_compiled_sigma_points_equal_propagate() -> None:
    """Each inertia sigma point (the forecast's sigma points) through the compiled run
    equals propagate() for its inputs, under a schedule with a switch."""
    schedule = [(0.0, TORQUE), (10.0, np.zeros(3)), (25.0, -TORQUE)]
    model = unc.UncertaintyModel.build(**ALL)
    values = np.array([v for _, v in ap.core.propagation.normalize_schedule(schedule)])
    settings = DEFAULT_SETTINGS
    # all inputs: 6 rates, 6 inertia, 2 non-zero entries x (2 magnitude + 4 direction)
    assert len(cov.sigma_points(model, np.asarray(INERTIA), W0, values)) == 24
    points = cov.sigma_points(unc.UncertaintyModel.build(inertia_stddev=ALL["inertia_stddev"]),
                              np.asarray(INERTIA), W0, values)
    fixed = cov._sigma_set(model, np.asarray(INERTIA), values, settings)
    assert len(points) == len(fixed.body) == 6
    w0 = np.array([p.omega0 for p in points])
    torques = np.array([p.torques for p in points])
    assert np.array_equal(torques, fixed.torques)
    starts = np.array([s for s, _ in ap.core.propagation.normalize_schedule(schedule)])
    omega, quaternion, _ = cov._run_set(fixed, bodies=fixed.body, omega0=w0, torques=torques,
                                     q0=Q0, starts=starts, times=TIMES)
    for i, point in enumerate(points):
        assert point.inertia is not None
        assert np.array_equal(point.inertia, fixed.tensors[fixed.body[i]].diagonal())
        ref = ap.propagate(point.inertia, point.omega0, Q0,
                           [(s, v) for s, v in zip(starts, point.torques, strict=True)], TIMES)
        assert np.max(np.abs(omega[i] - ref.omega)) <= 1e-12 * np.max(np.abs(ref.omega))
        assert np.max(quat.angle_between(quaternion[i], ref.quaternion)) <= 1e-12


def test_zero_torque_entry_has_no_sigma_points() -> None:
    model = unc.UncertaintyModel.build(torque_stddev=(0.03, 0.01))
    points = cov.sigma_points(model, np.asarray(INERTIA), W0,
                              np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]]))
    assert len(points) == 6
    assert all(np.all(p.torques[0] == 0.0) for p in points)


def test_tensor_inertia_and_numerical_method() -> None:
    tensor = [[110.0, 4.0, -2.0], [4.0, 95.0, 3.0], [-2.0, 3.0, 140.0]]
    fast = ap.propagate(tensor, (0.02, 0.0, 0.7), Q0, TORQUE, TIMES[:11], **ALL)
    slow = ap.propagate(tensor, (0.02, 0.0, 0.7), Q0, TORQUE, TIMES[:11], method="numerical",
                        **ALL)
    assert fast.attitude_covariance is not None and slow.attitude_covariance is not None
    # the same map two ways: covariances agree to the perturbation solution's accuracy
    # relative to the spread (eps ~ 0.1 over 10 s: a few percent in sigma)
    for a, b in ((fast.rate_covariance, slow.rate_covariance),
                 (fast.attitude_covariance, slow.attitude_covariance)):
        assert a is not None and b is not None
        sa = np.sqrt(np.trace(a, axis1=1, axis2=2))
        sb = np.sqrt(np.trace(b, axis1=1, axis2=2))
        assert np.all(np.abs(sa / sb - 1.0) < 0.05)


@pytest.mark.parametrize(("kwargs", "name"), [
    ({"omega0_covariance": np.eye(2)}, "omega0_covariance"),
    ({"q0_covariance": -np.eye(3)}, "q0_covariance"),
    ({"q0_covariance": [[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]},
     "q0_covariance"),
    ({"inertia_stddev": (1.0, 2.0)}, "inertia_stddev"),
    ({"inertia_stddev": -0.1}, "inertia_stddev"),
    ({"torque_stddev": (0.1,)}, "torque_stddev"),
    ({"torque_stddev": (0.1, math.nan)}, "torque_stddev"),
])
def test_bad_uncertainty_input_names_the_argument(kwargs: dict[str, object],
                                                  name: str) -> None:
    with pytest.raises(ValueError, match=name):
        ap.propagate(INERTIA, W0, Q0, TORQUE, TIMES, **kwargs)  # type: ignore[arg-type]


# seeds whose forecasts are flagged valid somewhere (3 is flagged nowhere, both ways)
@pytest.mark.parametrize("seed", [0, 1, 2, 4, 5, 7])
def test_node_grid_matches_the_evaluation_at_every_output(
        seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Dense outputs: the sigma points run at the node grid and are carried to the outputs
    by cubic Hermite interpolation; against the run at every output the covariances agree
    to 3e-3 relative (Frobenius, per output time, where covariance_valid). Measured worst
    1.5e-3 (attitude; rates 1e-4) over 51 random bodies, spins, torques (with switches),
    noise levels and horizons of 1 to 60 s at 12 nodes per period; the Hermite term alone
    is ~(2 pi / 12)^4 / 384 = 2e-4 of a deviation's oscillating part, the rest comes from
    the chain's segment restarts, which are no nodes."""
    rng = np.random.default_rng(100 + seed)
    m = 100.0 + np.cumsum([0.0, *rng.uniform(15.0, 40.0, 2)])  # K well away from 0
    inertia = tuple(m) if seed % 2 else (m[2], m[1], m[0])  # major / minor axis spin
    spin = rng.uniform(0.4, 1.5) * rng.choice([-1.0, 1.0])
    w0 = np.array([*rng.normal(0.0, 0.02 * abs(spin), 2), spin])
    q0 = quat.normalize(rng.normal(size=4))
    torque = rng.normal(0.0, 0.05, 3)
    horizon = float(rng.choice([10.0, 30.0, 60.0]))
    schedule = ([(0.0, torque), (0.37 * horizon, np.zeros(3)), (0.71 * horizon, -torque)]
                if seed % 3 == 0 else torque)
    times = np.linspace(0.0, horizon, 1000)
    kwargs = {"omega0_covariance": np.eye(3) * (1e-3 * spin) ** 2,
              "q0_covariance": np.eye(3) * 1e-6, "inertia_stddev": 0.02,
              "torque_stddev": (0.05, 0.02)}
    grid = ap.propagate(inertia, w0, q0, schedule, times, **kwargs)
    nominal = ap.propagate(inertia, w0, q0, schedule, times)
    fixed = cov._sigma_set(cov._model(*kwargs.values()), np.asarray(inertia), np.array(
        [v for _, v in ap.core.propagation.normalize_schedule(schedule)]), DEFAULT_SETTINGS)
    nodes = cov.node_times(times, np.array([0.0, 0.37 * horizon, 0.71 * horizon]),
                           nominal.omega, fixed.frequency_factor)
    assert nodes is not None and len(nodes) < len(times) / 4  # the grid is used
    monkeypatch.setattr(cov, "node_times", lambda *args: None)
    full = ap.propagate(inertia, w0, q0, schedule, times, **kwargs)
    assert grid.covariance_valid is not None and full.covariance_valid is not None
    assert np.array_equal(grid.covariance_valid, full.covariance_valid)
    assert np.any(full.covariance_valid)
    for got, want in ((grid.rate_covariance, full.rate_covariance),
                      (grid.attitude_covariance, full.attitude_covariance)):
        assert got is not None and want is not None
        error = np.linalg.norm(got - want, axis=(1, 2)) / np.linalg.norm(want, axis=(1, 2))
        assert np.max(error[full.covariance_valid]) <= 3e-3


def test_node_grid_only_for_dense_outputs() -> None:
    """The node grid: first and last output, the torque switches inside, graded first
    interval; none when the outputs are fewer than _GRID_GAIN per node."""
    omega = np.tile([0.0, 0.0, 1.0], (1000, 1))
    times = np.linspace(0.0, 60.0, 1000)
    nodes = cov.node_times(times, np.array([0.0, 12.5]), omega, 1.5)
    assert nodes is not None
    assert nodes[0] == 0.0 and nodes[-1] == 60.0 and 12.5 in nodes
    assert np.all(np.diff(nodes) > 0.0)
    # spacing: NODES_PER_PERIOD per period of the fastest frequency, 1.5 rad/s
    assert np.max(np.diff(nodes)) <= 2 * math.pi / 1.5 / cov.NODES_PER_PERIOD + 1e-12
    assert cov.node_times(times[::10], np.array([0.0]), omega[::10], 1.5) is None


_ONE_CALL_INPUTS = [ALL, {k: ALL[k] for k in ("omega0_covariance", "q0_covariance")},
                    {"inertia_stddev": np.array([2.0, 1.0, 3.0])},
                    {"torque_stddev": (0.03, 0.01)},
                    {**ALL, "omega0_covariance": np.diag([1e-8, 0.0, 2e-8])}]


@pytest.mark.parametrize("given", _ONE_CALL_INPUTS, ids=["all", "measurement", "inertia",
                                                         "torque", "rank_deficient"])
@pytest.mark.parametrize("inertia, omega0, torque", [
    (INERTIA, W0, TORQUE),
    (INERTIA, W0, [(0.0, TORQUE), (10.0, np.zeros(3)), (25.0, -TORQUE)]),
    ((150.0, 120.0, 100.0), (0.02, 0.01, -0.8), (0.0, 0.02, -0.03)),  # minor axis, tuples
    ([[110.0, 4.0, -2.0], [4.0, 95.0, 3.0], [-2.0, 3.0, 140.0]], (0.02, 0.0, 0.7), TORQUE),
], ids=["major", "schedule", "minor", "tensor"])
def test_the_one_call_path_equals_the_general_path(
        monkeypatch: pytest.MonkeyPatch, given: dict[str, object], inertia: object,
        omega0: object, torque: object) -> None:
    """propagate()'s covariance in one compiled call (sigma_kernels.one_call, from a
    plan kept per body, inertia and torque uncertainty and schedule) is bit for bit
    forecast_covariance's, for the first measurement covariance and for another on the
    same plan, without the general path."""
    ap.propagate(inertia, omega0, Q0, torque, TIMES, **given)  # (the plan is made)
    general = cov.forecast_covariance
    taken: list[bool] = []

    def counted(**kwargs: object) -> cov.ForecastCovariance:
        taken.append(True)
        return general(**kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(cov, "forecast_covariance", counted)
    fast = ap.propagate(inertia, omega0, Q0, torque, TIMES, **given)
    assert not taken
    # and another measurement covariance on the same plan (a filter's next state)
    other = {**given, "omega0_covariance": np.diag([3e-8, 1e-8, 5e-9]),
             "q0_covariance": np.diag([2e-6, 1e-6, 3e-6])}
    changed = ap.propagate(inertia, omega0, Q0, torque, TIMES, **other)
    assert not taken
    for inputs, result in ((given, fast), (other, changed)):
        assert result.rate_covariance is not None and result.attitude_covariance is not None
        reference_cov = general(
            model=cov._model(*(inputs.get(k) for k in (
                "omega0_covariance", "q0_covariance", "inertia_stddev", "torque_stddev"))),
            inertia=np.asarray(inertia, dtype=np.float64),
            omega0=np.asarray(omega0, dtype=np.float64), q0=Q0,
            schedule=ap.core.propagation.normalize_schedule(torque),  # type: ignore[arg-type]
            times=result.times, nominal_omega=result.omega,
            nominal_quaternion=result.quaternion,
            rate_error_estimate=result.rate_error_estimate,
            attitude_error_estimate=result.attitude_error_estimate,
            settings=DEFAULT_SETTINGS, spin_axis=result.spin_axis)
        assert np.array_equal(result.rate_covariance, reference_cov.rate_covariance)
        assert np.array_equal(result.attitude_covariance, reference_cov.attitude_covariance)
        assert np.array_equal(result.covariance_valid,
                              reference_cov.covariance_valid & (result.eps <= cov.MAX_EPS))


def test_the_one_call_path_gives_way_where_its_plan_does_not_hold(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Dense outputs (the node grid) and rates whose inertia points change frame take
    the general path, with the same result as a first call."""
    dense = np.linspace(0.0, 40.0, 2001)
    ap.propagate(INERTIA, W0, Q0, TORQUE, TIMES, **ALL)  # (the plan of these inputs)
    first = ap.propagate(INERTIA, W0, Q0, TORQUE, dense, **ALL)
    taken: list[bool] = []
    general = cov.forecast_covariance

    def counted(**kwargs: object) -> cov.ForecastCovariance:
        taken.append(True)
        return general(**kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(cov, "forecast_covariance", counted)
    again = ap.propagate(INERTIA, W0, Q0, TORQUE, dense, **ALL)
    assert taken  # the node grid
    assert again.rate_covariance is not None and first.rate_covariance is not None
    assert np.array_equal(again.rate_covariance, first.rate_covariance)
    # spun about the minor axis: the points' frame keys differ from the plan's
    flipped = np.array([1.0, 0.02, -0.03])
    taken.clear()
    moved = ap.propagate(INERTIA, flipped, Q0, TORQUE, TIMES, **ALL)
    assert taken
    monkeypatch.setattr(cov, "forecast_covariance", general)
    assert moved.rate_covariance is not None
    assert np.all(np.isfinite(moved.rate_covariance))


def test_the_one_call_kernel_has_one_specialisation() -> None:
    """With and without inertia points, one schedule entry or several, the one call's
    arguments have the same types (a second specialisation would compile, for many
    seconds, at a user's first forecast of that kind)."""
    for given in _ONE_CALL_INPUTS:
        for torque in (TORQUE, [(0.0, TORQUE), (5.0, np.zeros(3))]):
            ap.propagate(INERTIA, W0, Q0, torque, TIMES, **given)
    assert len(sigma_kernels.one_call.signatures) == 1


@pytest.mark.parametrize("rank", [0, 1, 2, 3])
def test_factor_columns_reconstruct_the_covariance(rank: int) -> None:
    """``L^T L`` (columns as rows) gives the covariance back: Cholesky with pivoting is
    backward stable, an error of a few ulp of the largest entry (measured at most 4.3e-16
    relative over 2,000 random matrices of every rank; asserted 1e-14); never more
    columns than 3, and a covariance of zero has none."""
    rng = np.random.default_rng(7 + rank)
    for _ in range(200):
        factor = rng.normal(size=(3, rank)) * 10.0 ** rng.uniform(-6.0, 0.0)
        covariance = factor @ factor.T
        covariance = 0.5 * (covariance + covariance.T)
        columns = cov.factor_columns(covariance)
        assert columns.shape[1] == 3 and columns.shape[0] <= 3
        if rank == 0:
            assert columns.shape == (0, 3)
            continue
        scale = float(np.max(np.abs(covariance)))
        assert float(np.max(np.abs(columns.T @ columns - covariance))) <= 1e-14 * scale


def test_factor_columns_of_a_singular_diagonal_keep_its_rank() -> None:
    """A direction without variance gives no column (the linearised part then carries
    one column fewer)."""
    columns = cov.factor_columns(np.diag([4.0e-8, 0.0, 1.0e-8]))
    np.testing.assert_array_equal(columns, [[2.0e-4, 0.0, 0.0], [0.0, 0.0, 1.0e-4]])
