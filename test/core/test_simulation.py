"""The truth model: rigid-body simulator, IMU noise model, sample grids, event stream."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from attitude_predictor import propagate
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core import reference
from attitude_predictor.core.rigid_body import InertiaError
from attitude_predictor.core.scenario import load_scenario
from attitude_predictor.core.simulation import (
    ImuModel,
    ImuNoise,
    ImuSample,
    RateGrid,
    RigidBodySimulator,
    SimulationError,
    TorqueCommand,
    TruthSample,
    scenario_commands,
    simulate,
    simulator_from_scenario,
)

CONFIG = Path(__file__).resolve().parents[2] / "config" / "scenarios"

# A body given by a full (non-diagonal) tensor: principal moments 100, 150, 185.42 seen
# from a body frame rotated by 0.3 rad about (1, 2, 3).
_R = quat.to_matrix(quat.from_rotation_vector(0.3 * np.array([1.0, 2.0, 3.0]) / math.sqrt(14)))
_TENSOR = (_R @ np.diag([100.0, 150.0, 185.42]) @ _R.T).ravel().tolist()

CASES = {
    "geos1_major_axis": dict(
        inertia=[100.0, 150.0, 185.42], rates=[0.0, 0.0, 1.1519], attitude=[0, 0, 0, 1],
        schedule=[(0.0, (3.26, -3.89, 0.0)), (30.0, (0.0, 0.0, 0.0))], duration=40.0),
    "minor_axis": dict(
        inertia=[1500.0, 1700.0, 1100.0], rates=[0.002, 0.001, 0.05],
        attitude=[0.1, -0.2, 0.3, 0.9273618495495703],
        schedule=[(2.5, (0.01, -0.02, 0.0))], duration=60.0),
    "non_principal_frame": dict(
        inertia=_TENSOR, rates=(_R @ np.array([0.01, -0.02, 1.0])).tolist(),
        attitude=[0, 0, 0, 1], schedule=[(0.0, (0.5, 0.2, -0.1)), (7.25, (0.0, 1.0, 0.0))],
        duration=20.0),
}


def _truth_series(case: dict, *, start_time: float, rate: float, chunk: float
                  ) -> list[TruthSample]:
    sim = RigidBodySimulator(case["inertia"], initial_rates=case["rates"],
                             initial_attitude=case["attitude"], start_time=start_time)
    commands = [TorqueCommand(start_time + t, np.array(v)) for t, v in case["schedule"]]
    events = simulate(sim, ImuModel(), duration=case["duration"], imu_rate=0.0,
                      truth_rate=rate, commands=commands, chunk=chunk)
    return [e for e in events if isinstance(e, TruthSample)]


@pytest.mark.parametrize("name", sorted(CASES))
def test_truth_agrees_with_numerical_propagation(name: str) -> None:
    case = CASES[name]
    start = 100.0
    truth = _truth_series(case, start_time=start, rate=10.0, chunk=0.7)
    times = np.array([s.time for s in truth]) - start
    ref = propagate(case["inertia"], case["rates"], case["attitude"], case["schedule"], times,
                    method="numerical")
    omega = np.array([s.omega for s in truth])
    q = np.array([s.quaternion for s in truth])
    # Both are DOP853 at rtol 1e-11, but restarted at different points (chunks, stamps)
    # and in different frames (body vs principal): the difference is integration error,
    # measured below 1e-11 over these spans; 1e-8 leaves margin for other platforms.
    assert np.max(np.abs(omega - ref.omega)) < 1e-8
    assert np.max(quat.angle_between(q, ref.quaternion)) < 1e-8
    assert len(truth) == round(case["duration"] * 10.0) + 1


def test_command_takes_effect_inside_a_step_at_its_stamp() -> None:
    # Pure spin about the principal z axis with torque along z stays a pure spin:
    # w_z(t) = w0 + (T / Iz) (t - stamp) after the stamp, exactly.
    iz, w0, torque, stamp = 185.42, 1.2, 3.0, 0.37
    sim = RigidBodySimulator([100.0, 150.0, iz], initial_rates=[0.0, 0.0, w0])
    assert sim.command(stamp, [0.0, 0.0, torque])
    times = np.linspace(0.0, 1.0, 11)
    states = sim.advance(times)
    expected = w0 + torque / iz * np.clip(times - stamp, 0.0, None)
    # rtol 1e-11 of an O(1) rate; the kink at the stamp is resolved by the split.
    assert np.max(np.abs([s.omega[2] for s in states] - expected)) < 1e-10
    assert sim.time == 1.0 and sim.pending_commands == ()
    np.testing.assert_array_equal(sim.torque, [0.0, 0.0, torque])


@pytest.mark.parametrize("stamps", [(0.37,), (0.2, 0.55, 0.9), (0.0, 1.0)])
def test_split_step_equals_reference_schedule(stamps: tuple[float, ...]) -> None:
    inertia = [100.0, 150.0, 185.42]
    w0, q0 = np.array([0.05, -0.03, 1.1]), np.array([0.0, 0.0, 0.0, 1.0])
    torques = [np.array([1.0 + k, -2.0, 0.5 * k]) for k in range(len(stamps))]
    sim = RigidBodySimulator(inertia, initial_rates=w0, initial_attitude=q0)
    for stamp, torque in zip(stamps, torques, strict=True):
        sim.command(stamp, torque)
    end = sim.advance([0.1, 0.5, 1.0])[-1]
    schedule = [(0.0, np.zeros(3)), *zip(stamps, torques, strict=True)]
    ref = reference.integrate(np.diag(inertia), w0, q0, schedule, np.array([1.0]))
    # Same integrator and tolerances, same switch points: equal to integration error.
    assert np.max(np.abs(end.omega - ref.end_omega)) < 1e-10
    assert quat.angle_between(end.quaternion, ref.end_quaternion) < 1e-10


def test_late_command_applies_now_and_is_counted() -> None:
    sim = RigidBodySimulator([1.0, 2.0, 2.5], initial_rates=[0.0, 0.0, 1.0], start_time=5.0)
    sim.advance_to(6.0)
    assert not sim.command(5.5, [0.0, 0.0, 2.5])
    assert sim.late_commands == 1
    after = sim.advance_to(7.0)
    # torque/Iz = 1 rad/s^2 over the one second since it took effect (at 6.0, not 5.5)
    assert after.omega[2] == pytest.approx(2.0, abs=1e-10)


def test_same_stamp_replaces_and_out_of_order_commands_sort() -> None:
    sim = RigidBodySimulator([1.0, 2.0, 2.5], initial_rates=[0.0, 0.0, 1.0])
    sim.command(2.0, [0.0, 0.0, 1.0])
    sim.command(1.0, [0.0, 0.0, 2.0])
    sim.command(2.0, [0.0, 0.0, 3.0])
    assert [c.time for c in sim.pending_commands] == [1.0, 2.0]
    assert sim.pending_commands[1].torque[2] == 3.0


@pytest.mark.parametrize("bad", [
    dict(inertia=[1.0, 1.0, 5.0]),  # triangle inequality
    dict(initial_rates=[0.0, math.nan, 1.0]),
    dict(initial_attitude=[0.0, 0.0, 0.0, 2.0]),
    dict(start_time=math.inf),
])
def test_simulator_refuses_bad_settings(bad: dict) -> None:
    kwargs = dict(inertia=[1.0, 2.0, 2.5], initial_rates=[0.0, 0.0, 1.0],
                  initial_attitude=[0.0, 0.0, 0.0, 1.0], start_time=0.0) | bad
    inertia = kwargs.pop("inertia")
    with pytest.raises((SimulationError, InertiaError)):
        RigidBodySimulator(inertia, **kwargs)


def test_simulator_cannot_step_back() -> None:
    sim = RigidBodySimulator([1.0, 2.0, 2.5], initial_rates=[0.0, 0.0, 1.0], start_time=3.0)
    with pytest.raises(SimulationError, match="back in time"):
        sim.advance([2.0])


def _still(n: int) -> list[TruthSample]:
    q = quat.normalize(np.array([0.1, 0.2, -0.3, 0.9]))
    return [TruthSample(0.01 * k, np.array([0.1, -0.2, 1.0]), q) for k in range(n)]


@pytest.mark.parametrize("sigma, bias, orientation_sigma", [
    (0.01, (0.0, 0.0, 0.0), 0.002),
    (0.001, (0.003, -0.001, 0.0005), 0.05),
])
def test_noise_statistics(sigma: float, bias: tuple[float, float, float],
                          orientation_sigma: float) -> None:
    n = 20_000
    truth = _still(n)
    imu = ImuModel(ImuNoise(sigma, bias, orientation_sigma), seed=7)
    samples = imu.measure(truth)
    err = np.array([s.angular_velocity for s in samples]) - truth[0].omega - bias
    # 5-sigma bounds from the sample size: mean ~ sigma/sqrt(n); variance of the sample
    # variance ~ sigma^2 sqrt(2/n) (normal); with a fixed seed they either pass or not.
    assert np.all(np.abs(err.mean(axis=0)) < 5 * sigma / math.sqrt(n))
    assert np.all(np.abs(err.var(axis=0) / sigma**2 - 1.0) < 5 * math.sqrt(2.0 / n))
    assert abs(np.corrcoef(err[:, 0], err[:, 1])[0, 1]) < 5 / math.sqrt(n)
    # orientation: q_meas = q_true (x) exp(v), v ~ N(0, s^2 I); recover v (small angles)
    d = quat.multiply(quat.conjugate(truth[0].quaternion), np.array(
        [s.orientation for s in samples]))
    d *= np.sign(d[:, 3])[:, None]
    v = 2.0 * np.arctan2(np.linalg.norm(d[:, :3], axis=1), d[:, 3])[:, None] * (
        d[:, :3] / np.linalg.norm(d[:, :3], axis=1)[:, None])
    assert np.all(np.abs(v.mean(axis=0)) < 5 * orientation_sigma / math.sqrt(n))
    assert np.all(np.abs(v.var(axis=0) / orientation_sigma**2 - 1.0) < 5 * math.sqrt(2.0 / n))


def test_covariances_follow_rep145() -> None:
    with_orientation = ImuModel(ImuNoise(0.02, orientation_stddev=0.003), seed=1)
    s = with_orientation.measure_one(_still(1)[0])
    assert s.angular_velocity_covariance == pytest.approx(np.diag([4e-4] * 3).ravel())
    assert s.orientation_covariance == pytest.approx(np.diag([9e-6] * 3).ravel())
    assert s.linear_acceleration_covariance[0] == -1.0
    np.testing.assert_array_equal(s.linear_acceleration, np.zeros(3))
    without = ImuModel(ImuNoise(0.02, orientation_stddev=-1.0), seed=1)
    t = without.measure_one(_still(1)[0])
    assert t.orientation is None and t.orientation_covariance[0] == -1.0
    exact = ImuModel(ImuNoise(0.0, orientation_stddev=0.0), seed=1).measure_one(_still(1)[0])
    np.testing.assert_array_equal(exact.angular_velocity, _still(1)[0].omega)
    assert exact.orientation is not None
    assert quat.angle_between(exact.orientation, _still(1)[0].quaternion) < 1e-15


def _rates(samples: list[ImuSample]) -> np.ndarray:
    return np.array([s.angular_velocity for s in samples])


def test_seeds_are_deterministic() -> None:
    truth = _still(50)
    noise = ImuNoise(0.01, orientation_stddev=0.01)
    a = ImuModel(noise, seed=3).measure(truth)
    b = ImuModel(noise, seed=3).measure(truth)
    c = ImuModel(noise, seed=4).measure(truth)
    np.testing.assert_array_equal(_rates(a), _rates(b))
    np.testing.assert_array_equal([s.orientation for s in a], [s.orientation for s in b])
    assert np.all(_rates(a) != _rates(c))
    one_by_one = ImuModel(noise, seed=3)
    np.testing.assert_array_equal(_rates([one_by_one.measure_one(t) for t in truth]), _rates(a))
    # the gyro stream does not depend on whether orientation is produced
    no_orientation = ImuModel(ImuNoise(0.01, orientation_stddev=-1.0), seed=3).measure(truth)
    np.testing.assert_array_equal(_rates(no_orientation), _rates(a))


@pytest.mark.parametrize("bad", [
    dict(angular_velocity_stddev=-0.1),
    dict(angular_velocity_stddev=math.nan),
    dict(gyro_bias=(0.0, math.inf, 0.0)),
    dict(gyro_bias=(0.0, 1.0)),
    dict(orientation_stddev=math.nan),
])
def test_imu_noise_refuses_bad_settings(bad: dict) -> None:
    with pytest.raises(SimulationError):
        ImuNoise(**bad)


@pytest.mark.parametrize("start, rate", [(0.0, 50.0), (1000.0, 3.0), (0.1, 7.0)])
def test_rate_grid_hands_out_each_time_once(start: float, rate: float) -> None:
    grid = RateGrid(start, rate)
    taken = np.concatenate([grid.take_until(start + x) for x in np.linspace(0.0, 10.0, 37)])
    expected = start + np.arange(round(10.0 * rate) + 1) / rate
    np.testing.assert_array_equal(taken, expected)
    assert grid.take_until(start + 10.0).size == 0
    assert RateGrid(start, 0.0).take_until(start + 100.0).size == 0


def test_event_stream_is_time_ordered_with_commands_first() -> None:
    scenario = load_scenario(CONFIG / "geos1_manoeuvre.yaml")
    sim = simulator_from_scenario(scenario, start_time=10.0)
    commands = scenario_commands(scenario, start_time=10.0)
    assert [c.time for c in commands] == [10.0, 191.0]
    events = list(simulate(sim, ImuModel(ImuNoise(0.001), seed=0), duration=200.0,
                           imu_rate=5.0, truth_rate=2.0, commands=commands, chunk=3.0))
    kinds = [type(e).__name__ for e in events]
    times = [e.time for e in events]
    assert times == sorted(times)
    assert kinds.count("TorqueCommand") == 2
    assert kinds.count("ImuSample") == 1001 and kinds.count("TruthSample") == 401
    assert kinds[:3] == ["TorqueCommand", "ImuSample", "TruthSample"]
    at_burn_end = [k for k, t in zip(kinds, times, strict=True) if t == 191.0]
    assert at_burn_end == ["TorqueCommand", "ImuSample", "TruthSample"]
    # GEOS-1: the burn spins the body down by rate coupling (no torque along the spin
    # axis); measured 11.00 -> 9.25 rpm (ratio 0.841) over the 181 s burn.
    last = [e for e in events if isinstance(e, TruthSample)][-1]
    assert 0.8 < last.omega[2] / scenario.initial_rates[2] < 0.9
