"""OnlinePredictor and PredictorConfig: rectification, torque schedule, stamp rules, bounds.

Pure Python (no ROS). Where a forecast is compared with ``propagate``, the predictor is
asked for the very same propagation (same state, schedule and times), so agreement is to
rounding (1e-12), which checks the predictor's bookkeeping rather than the physics (the
physics has its own tests in test_propagation/test_accuracy).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pytest
import yaml
from onlinetools import add_imu, add_torque

import attitude_predictor as ap
from attitude_predictor.core import online as pr
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.online import OnlinePredictor, PredictorConfig
from attitude_predictor.core.online.monitor import GAP_WINDOW

CONFIG_FILE = Path(__file__).resolve().parents[3] / "config" / "predictor.yaml"
INERTIA = (100.0, 150.0, 185.42)  # GEOS-1, major-axis spin about z
W0 = np.array([0.01, -0.02, 1.15])
Q0 = quat.normalize([0.1, -0.2, 0.3, 0.9])
TORQUE = np.array([3.2621471191591866, -3.8876755488288133, 0.0])  # GEOS-1 thruster
EXACT = 1e-12  # same computation in two ways: rounding only


def make(**changes: Any) -> OnlinePredictor:
    return OnlinePredictor(PredictorConfig(inertia=INERTIA, spin_axis="z").replace(**changes))


def imu(p: OnlinePredictor, t: float, w: Any = W0, q: Any = None, **kw: Any) -> pr.Outcome:
    kw.setdefault("now", t)
    return add_imu(p, stamp=t, rates=w, orientation=q, **kw)


def epoch_of(p: OnlinePredictor) -> float | None:  # a call: no stale type narrowing
    return p.epoch


def cmd(p: OnlinePredictor, t: float, torque: Any = TORQUE, **kw: Any) -> pr.Outcome:
    kw.setdefault("now", t)
    return add_torque(p, stamp=t, torque=torque, **kw)


# --- configuration ---------------------------------------------------------------------------


def test_yaml_holds_every_parameter_with_the_builtin_default() -> None:
    data = yaml.safe_load(CONFIG_FILE.read_text())["attitude_predictor"]["ros__parameters"]
    node_only = {"preview_horizons", "hardware_id", "diagnostics_period",  # the node's own
                 "forecast_thread"}
    assert set(data) - node_only == {spec.name for spec in pr.PARAMETERS}
    config = {k: v for k, v in data.items() if k not in node_only}
    assert PredictorConfig.from_mapping(config) == PredictorConfig()


def test_parameter_specs_match_the_dataclass() -> None:
    config = PredictorConfig()
    for spec in pr.PARAMETERS:
        value = getattr(config, spec.name)
        assert value == spec.default
        assert spec.description
        if spec.minimum is not None and spec.kind in ("float", "int"):
            assert spec.minimum <= value <= (spec.maximum if spec.maximum is not None
                                             else math.inf)
    read_only = {s.name for s in pr.PARAMETERS if s.read_only}
    assert read_only == {"body_frame_id", "inertial_frame_id", "imu_frame_id", "qos_depth"}


def test_integers_are_accepted_for_doubles_and_quaternions_renormalised() -> None:
    c = PredictorConfig.from_mapping({"inertia": [100, 150, 185], "forecast_horizon": 5,
                                      "initial_attitude": [0.0, 0.0, 0.7071, 0.7071]})
    assert c.inertia == (100.0, 150.0, 185.0) and isinstance(c.forecast_horizon, float)
    assert math.isclose(float(np.linalg.norm(c.initial_attitude)), 1.0, abs_tol=1e-15)


@pytest.mark.parametrize(("changes", "name", "rule"), [
    ({"inertia": [1.0, 2.0, 5.0]}, "inertia", "triangle inequality"),
    ({"inertia": [1.0, -2.0, 2.5]}, "inertia", "positive definite"),
    ({"inertia": [1.0, 2.0]}, "inertia", "3 principal moments"),
    ({"inertia": [1.0, 2.0, float("nan")]}, "inertia", "finite"),
    ({"inertia": [1.0, 2.0, 2.5], "spin_axis": "y"}, "spin_axis", "intermediate"),
    ({"spin_axis": "w"}, "spin_axis", "auto, x, y or z"),
    ({"spin_axis": True}, "spin_axis", "quote it"),  # `spin_axis: y` in YAML
    ({"method": "magic"}, "method", "perturbation or numerical"),
    ({"rate_order": 3}, "rate_order", "0..2"),
    ({"attitude_order": -1}, "attitude_order", "0..2"),
    ({"rate_order": 1.0}, "rate_order", "integer"),
    ({"forecast_horizon": 0.0}, "forecast_horizon", "> 0"),
    ({"forecast_step": -0.1}, "forecast_step", "> 0"),
    ({"forecast_step": 20.0}, "forecast_step", "<= forecast_horizon"),
    ({"forecast_step": 1e-6}, "forecast_step", "points"),
    ({"forecast_rate": "fast"}, "forecast_rate", "must be a number"),
    ({"forecast_rate": float("nan")}, "forecast_rate", ">= 0"),
    ({"publish_rate": 0.0}, "publish_rate", "> 0"),
    ({"use_orientation": 1}, "use_orientation", "true or false"),
    ({"spin_rate_min": 2.0, "spin_rate_max": 1.0}, "spin_rate_max", "> spin_rate_min"),
    ({"rectify_interval": -1.0}, "rectify_interval", ">= 0"),
    ({"eps_max": 0.0}, "eps_max", "> 0"),
    ({"initial_attitude": [0.0, 0.0, 0.0, 0.0]}, "initial_attitude", "unit quaternion"),
    ({"initial_attitude": [0.0, 0.0, 1.0]}, "initial_attitude", "4 numbers"),
    ({"imu_to_body": [0.0, 0.0, 1.0, 0.0]}, "imu_to_body", "needs imu_frame_id"),
    ({"body_frame_id": ""}, "body_frame_id", "empty"),
    ({"inertial_frame_id": "base_link"}, "inertial_frame_id", "differ"),
    ({"time_jump_threshold": 0.5}, "time_jump_threshold", "max_command_latency"),
    ({"stale_warn_after": 2.0, "stale_error_after": 1.0}, "stale_error_after", ">="),
    ({"max_abs_rate": math.inf}, "max_abs_rate", "finite"),
    ({"history_limit": 0}, "history_limit", "1.."),
    ({"qos_depth": True}, "qos_depth", "integer"),
    ({"no_such_parameter": 1}, "no_such_parameter", "unknown parameter"),
])
def test_bad_configuration_names_the_parameter_and_the_rule(
        changes: dict[str, Any], name: str, rule: str) -> None:
    with pytest.raises(ValueError) as info:
        PredictorConfig.from_mapping(changes)
    message = str(info.value)
    assert message.startswith(f"{name}: ") and rule in message, message
    assert "\n" not in message


def test_rectify_interval_zero_means_nutation_period_and_inf_never() -> None:
    assert PredictorConfig(rectify_interval=0.0).propagator_rectify_interval is None
    assert PredictorConfig(rectify_interval=math.inf).propagator_rectify_interval == math.inf


@pytest.mark.parametrize(("horizon", "step", "expected"), [
    (10.0, 0.1, 101), (1.0, 0.3, 5), (0.5, 0.5, 2)])
def test_forecast_times_run_from_zero_to_the_horizon(horizon: float, step: float,
                                                     expected: int) -> None:
    t = pr.forecast_times(PredictorConfig(forecast_horizon=horizon, forecast_step=step))
    assert len(t) == expected and t[0] == 0.0 and t[-1] == horizon
    assert np.all(np.diff(t) > 0) and np.max(np.diff(t)) <= step * (1 + 1e-12)


# --- rectification and forecasts -------------------------------------------------------------


@pytest.mark.parametrize("method", ["perturbation", "numerical"])
def test_forecast_is_the_propagation_from_the_rectified_state(
        method: Literal["perturbation", "numerical"]) -> None:
    p = make(method=method)
    assert cmd(p, 100.0).accepted
    assert imu(p, 100.0, q=Q0).accepted
    f = p.forecast()
    assert f is not None and f.epoch == 100.0
    ref = ap.propagate(INERTIA, W0, Q0, TORQUE, f.times, method=method, spin_axis="z",
                       attitude_order=p.config.attitude_order)
    np.testing.assert_allclose(f.omega, ref.omega, atol=EXACT)
    np.testing.assert_allclose(f.quaternion, ref.quaternion, atol=EXACT)
    np.testing.assert_allclose(f.angular_acceleration, ref.angular_acceleration, atol=EXACT)
    np.testing.assert_allclose(f.spin_rate, ref.spin_rate, atol=EXACT)
    np.testing.assert_allclose(f.spin_acceleration, ref.angular_acceleration @ ref.spin_axis,
                               atol=EXACT)
    assert f.method_used == ref.method_used and f.valid == ref.valid and f.eps == ref.eps


def test_perturbation_forecast_agrees_with_the_numerical_truth() -> None:
    # The first-order Euler-parameter series leaves out O(eps^2) per radian of spin, so
    # the attitude error is bounded by eps^2 * spin angle (8e-3 rad here; measured 1.9e-3);
    # the second-order rate series errs by O(eps^3) of the spin rate (2e-5; measured 4e-9).
    p = make()
    cmd(p, 0.0, TORQUE * 0.05)
    imu(p, 0.0, q=Q0)
    f = p.forecast()
    assert f is not None and f.valid and f.eps < 0.05
    truth = ap.propagate(INERTIA, W0, Q0, TORQUE * 0.05, f.times, method="numerical")
    angle = float(f.spin_angle[-1])
    assert np.max(quat.angle_between(truth.quaternion, f.quaternion)) < f.eps**2 * angle
    assert np.max(np.abs(truth.omega - f.omega)) < f.eps**3 * float(W0[2])


@pytest.mark.parametrize("use_orientation", [True, False])
def test_attitude_from_the_measurement_or_continued_from_the_prediction(
        use_orientation: bool) -> None:
    p = make(use_orientation=use_orientation, initial_attitude=[0.0, 0.0, 0.0, 1.0])
    cmd(p, 0.0)
    imu(p, 0.0, q=Q0)
    first = p.epoch_state()
    assert first is not None
    np.testing.assert_allclose(first.quaternion, Q0 if use_orientation else quat.IDENTITY,
                               atol=EXACT)
    w1 = W0 + np.array([0.001, 0.0, 0.0])
    imu(p, 0.05, w=w1, q=Q0, orientation_known=False)  # covariance[0] == -1
    second = p.epoch_state()
    assert second is not None
    start = Q0 if use_orientation else quat.IDENTITY
    ref = ap.propagate(INERTIA, W0, start, TORQUE, [0.05], spin_axis="z",
                       attitude_order=p.config.attitude_order)
    np.testing.assert_allclose(second.quaternion, ref.quaternion[-1], atol=EXACT)
    np.testing.assert_allclose(second.omega, w1, atol=0.0)  # rates: the measurement


def test_a_planned_command_is_used_by_every_forecast_reaching_it() -> None:
    p = make()
    cmd(p, 0.0, np.zeros(3))
    assert cmd(p, 3.0, TORQUE, now=0.0).accepted  # planned manoeuvre, 3 s ahead
    imu(p, 0.0, q=Q0)
    f = p.forecast()
    assert f is not None
    ref = ap.propagate(INERTIA, W0, Q0, [(0.0, np.zeros(3)), (3.0, TORQUE)], f.times,
                       spin_axis="z")
    np.testing.assert_allclose(f.omega, ref.omega, atol=EXACT)
    free = ap.propagate(INERTIA, W0, Q0, np.zeros(3), f.times, spin_axis="z")
    assert np.max(np.abs(f.omega - free.omega)) > 1e-3  # the burn shows
    imu(p, 2.0, q=Q0)  # a later forecast still holds it, 1 s ahead of its epoch
    g = p.forecast()
    assert g is not None
    ref2 = ap.propagate(INERTIA, W0, Q0, [(0.0, np.zeros(3)), (1.0, TORQUE)], g.times,
                        spin_axis="z")
    np.testing.assert_allclose(g.omega, ref2.omega, atol=EXACT)


def test_a_late_command_re_propagates_as_if_it_had_come_in_time() -> None:
    stamps = [0.0, 0.1, 0.2, 0.3, 0.4]
    in_order, late = make(), make()
    cmd(in_order, 0.0, np.zeros(3))
    cmd(late, 0.0, np.zeros(3))
    cmd(in_order, 0.15, TORQUE)
    for t in stamps:  # no orientation: the attitude is carried by the prediction
        imu(in_order, t)
        imu(late, t)
    out = cmd(late, 0.15, TORQUE, now=0.4)  # 0.25 s late, within max_command_latency
    assert out.accepted and out.repropagated == 3  # the rectifications at 0.2, 0.3, 0.4
    a, b = in_order.epoch_state(), late.epoch_state()
    assert a is not None and b is not None
    np.testing.assert_allclose(b.quaternion, a.quaternion, atol=EXACT)
    fa, fb = in_order.forecast(), late.forecast()
    assert fa is not None and fb is not None
    np.testing.assert_allclose(fb.quaternion, fa.quaternion, atol=EXACT)
    np.testing.assert_allclose(fb.omega, fa.omega, atol=EXACT)


def test_an_identical_repeat_changes_nothing() -> None:
    p = make()
    cmd(p, 0.0)
    imu(p, 0.0)
    before = p.forecast()
    again = cmd(p, 0.0, now=0.1)
    assert again.accepted and not again.changed
    assert p.forecast() is before  # the cached forecast was not even invalidated
    assert p.command_count == 1


def test_torque_holds_from_its_stamp_and_a_new_value_at_a_stamp_replaces_it() -> None:
    p = make()
    cmd(p, 1.0, [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(p.torque_at(0.999), np.zeros(3))
    np.testing.assert_array_equal(p.torque_at(1.0), [1.0, 0.0, 0.0])
    assert cmd(p, 1.0, [2.0, 0.0, 0.0], now=1.1).changed
    np.testing.assert_array_equal(p.torque_at(5.0), [2.0, 0.0, 0.0])


# --- stamp rules and bad values --------------------------------------------------------------


def test_stamp_rules_for_measurements() -> None:
    p = make()
    assert imu(p, 10.0).accepted
    assert imu(p, 10.6, now=10.0).reason == pr.FUTURE_STAMP  # future_tolerance 0.5 s
    assert imu(p, 10.0, now=10.1).reason == pr.DUPLICATE_STAMP
    assert imu(p, 9.5, now=10.1).reason == pr.OUT_OF_ORDER  # within time_jump_threshold
    assert p.epoch == 10.0
    assert imu(p, 10.4, now=10.0).accepted  # within future_tolerance
    counts = p.counters().inputs[pr.IMU]
    assert counts.accepted == 2 and dict(counts.rejected) == {
        pr.FUTURE_STAMP: 1, pr.DUPLICATE_STAMP: 1, pr.OUT_OF_ORDER: 1}


def test_a_time_jump_back_resets_the_predictor() -> None:
    p = make()
    cmd(p, 100.0)
    imu(p, 100.0, q=Q0)
    out = imu(p, 5.0, w=[0.0, 0.0, 1.0])  # bag loop: 95 s back
    assert out.accepted and out.reset and out.forecast_due
    assert p.epoch == 5.0 and p.counters().resets == 1
    np.testing.assert_array_equal(p.torque_at(5.0), np.zeros(3))  # old commands dropped
    state = p.epoch_state()
    assert state is not None
    np.testing.assert_allclose(state.quaternion, quat.IDENTITY)  # initial_attitude again


def test_a_command_after_the_clock_went_back_resets_too() -> None:
    p = make()
    imu(p, 100.0)
    out = cmd(p, 3.0, now=3.0)
    assert out.accepted and out.reset and p.epoch is None


def test_stale_command_is_rejected() -> None:
    p = make()
    imu(p, 10.0)
    assert cmd(p, 9.4, now=10.0).reason == pr.STALE_COMMAND  # 0.6 s > max_command_latency
    assert cmd(p, 20.0 + 3600.5, now=20.0).reason == pr.FUTURE_STAMP  # beyond max_command_lead
    np.testing.assert_array_equal(p.torque_at(10.0), np.zeros(3))


NAN, INF = float("nan"), float("inf")


@pytest.mark.parametrize(("kwargs", "reason"), [
    ({"w": [NAN, 0.0, 1.0]}, pr.NON_FINITE),
    ({"w": [0.0, INF, 1.0]}, pr.NON_FINITE),
    ({"w": [0.0, 1.0]}, pr.NON_FINITE),
    ({"q": [0.0, NAN, 0.0, 1.0]}, pr.NON_FINITE),
    ({"q": [0.0, 0.0, 0.0, 0.0]}, pr.ZERO_QUATERNION),
    ({"w": [0.0, 0.0, 150.0]}, pr.ABSURD_MAGNITUDE),
    ({"frame_id": "camera"}, pr.WRONG_FRAME),
])
def test_bad_measurements_are_rejected_and_not_used(kwargs: dict[str, Any], reason: str) -> None:
    p = make()
    imu(p, 1.0, q=Q0)
    before = p.forecast()
    out = imu(p, 1.1, **kwargs)
    assert not out.accepted and out.reason == reason
    assert p.epoch == 1.0 and p.forecast() is before
    assert p.counters().inputs[pr.IMU].rejected == {reason: 1}
    assert p.counters().rejected[reason] == 1


def test_an_orientation_not_used_is_not_checked() -> None:
    p = make(use_orientation=False)
    assert imu(p, 1.0, q=[NAN, 0.0, 0.0, 0.0]).accepted
    q = make()
    assert imu(q, 1.0, q=[NAN, 0.0, 0.0, 0.0], orientation_known=False).accepted


def test_a_non_unit_orientation_is_renormalised_and_flagged() -> None:
    p = make()
    out = imu(p, 1.0, q=2.0 * Q0)
    assert out.accepted and out.renormalized and p.counters().renormalized == 1
    state = p.epoch_state()
    assert state is not None
    np.testing.assert_allclose(state.quaternion, Q0, atol=EXACT)


@pytest.mark.parametrize(("torque", "frame", "reason"), [
    ([NAN, 0.0, 0.0], "", pr.NON_FINITE),
    ([0.0, 0.0, 2e4], "", pr.ABSURD_MAGNITUDE),
    ([1.0, 0.0, 0.0], "inertial", pr.WRONG_FRAME),
])
def test_bad_commands_are_rejected_and_not_used(torque: list[float], frame: str,
                                                reason: str) -> None:
    p = make()
    imu(p, 1.0)
    assert cmd(p, 1.0, torque, frame_id=frame).reason == reason
    assert p.command_count == 0
    assert p.counters().inputs[pr.TORQUE].rejected == {reason: 1}


def test_a_mounted_imu_is_rotated_into_the_body_frame() -> None:
    q_ib = quat.from_rotation_vector([0.0, 0.0, math.pi / 2])  # IMU yawed 90 deg
    p = make(imu_frame_id="imu_link", imu_to_body=q_ib.tolist())
    w_imu = quat.rotate(quat.conjugate(q_ib), W0)
    q_imu = quat.multiply(Q0, q_ib)
    assert imu(p, 1.0, w=w_imu, q=q_imu, frame_id="imu_link").accepted
    state = p.epoch_state()
    assert state is not None
    np.testing.assert_allclose(state.omega, W0, atol=EXACT)
    np.testing.assert_allclose(quat.angle_between(state.quaternion, Q0), 0.0, atol=1e-7)
    assert imu(p, 1.1, frame_id="base_link").accepted  # body frame: used as is
    assert imu(p, 1.2, frame_id="other").reason == pr.WRONG_FRAME


def test_a_failing_propagation_keeps_the_last_good_state() -> None:
    p = make()
    imu(p, 1.0)
    good = p.epoch_state()

    def broken(*_args: Any, **_kwargs: Any) -> Any:
        raise FloatingPointError("boom")

    p._engine.propagator.propagate = broken  # type: ignore[method-assign]
    p._engine.plain.propagate = broken  # type: ignore[method-assign]  # (reset's step)
    out = imu(p, 1.1)  # no orientation: needs a propagation
    assert out.reason == pr.PROPAGATION_FAILED
    assert p.counters().propagation_failures == 1 and "boom" in (p.last_failure or "")
    assert p.epoch == 1.0 and p.forecast() is None and good is not None


def test_non_finite_propagation_output_is_never_returned() -> None:
    p = make()
    imu(p, 1.0)
    real = p._engine.propagator.propagate

    def poisoned(*args: Any) -> ap.PropagationResult:
        r = real(*args)
        return dataclasses.replace(r, omega=r.omega * np.nan)

    p._engine.propagator.propagate = poisoned  # type: ignore[method-assign, assignment]
    assert p.forecast() is None and p.state_at(1.5) is None
    assert p.counters().propagation_failures == 2


def test_intermediate_axis_spin_falls_back_to_the_numerical_reference() -> None:
    p = OnlinePredictor(PredictorConfig(inertia=(100.0, 150.0, 185.42), spin_axis="auto"))
    assert imu(p, 0.0, w=[0.0, 1.0, 0.01]).accepted  # about y, the intermediate axis
    f = p.forecast()
    assert f is not None and not f.valid and f.method_used == "numerical"
    assert np.all(np.isfinite(f.omega))


# --- outputs ---------------------------------------------------------------------------------


def test_state_at_follows_the_forecast_within_the_horizon_only() -> None:
    p = make()
    assert p.state_at(0.0) is None  # nothing yet
    cmd(p, 0.0)
    imu(p, 0.0, q=Q0)
    f = p.forecast()
    assert f is not None
    s = p.state_at(2.0)
    assert s is not None and s.stamp == 2.0
    np.testing.assert_allclose(s.quaternion, f.quaternion[20], atol=EXACT)  # 20 * 0.1 s
    np.testing.assert_allclose(s.omega, f.omega[20], atol=EXACT)
    early = p.state_at(-0.3)  # within future_tolerance before the epoch: the epoch state
    assert early is not None and np.allclose(early.quaternion, Q0)
    assert p.state_at(10.5) is None and p.state_at(-1.0) is None


def test_forecasts_are_throttled_on_header_stamps() -> None:
    p = make(forecast_rate=10.0)
    due = [imu(p, 0.01 * k).forecast_due for k in range(100)]  # 100 Hz for 1 s
    assert sum(due) == 10 and due[0] and due[10] and not due[5]
    q = make(forecast_rate=0.0)
    assert all(imu(q, 0.01 * k).forecast_due for k in range(10))


@pytest.mark.parametrize(("low", "high", "bound"), [(1.14, math.inf, "min"),
                                                    (0.0, 1.149, "max"), (0.0, 2.0, None)])
def test_spin_rate_crossing_of_the_limits(low: float, high: float, bound: str | None) -> None:
    # GEOS-1 thruster: rate coupling spins down by ~1.1e-3 rad/s per s (Table 1).
    p = make(spin_rate_min=low, spin_rate_max=high)
    cmd(p, 0.0)
    imu(p, 0.0, w=[0.0, 0.0, 1.15])
    f = p.forecast()
    assert f is not None and f.crossing_bound == bound
    if bound is None:
        assert f.spin_rate_crossing is None
        return
    assert f.spin_rate_crossing is not None
    fine = np.linspace(0.0, 10.0, 100_001)
    ref = ap.propagate(INERTIA, [0.0, 0.0, 1.15], quat.IDENTITY, TORQUE, fine, spin_axis="z")
    outside = (ref.spin_rate < low) | (ref.spin_rate > high)
    expected = float(fine[np.argmax(outside)])
    # linear interpolation between 0.1 s points of a smooth rate: well within one step
    assert abs(f.spin_rate_crossing - expected) < 0.02


def test_measurement_status_follows_the_dropout_timeouts() -> None:
    p = make(stale_warn_after=1.0, stale_error_after=3.0)
    assert p.measurement_status(0.0) == "none" and p.last_measurement_age(0.0) is None
    imu(p, 10.0)
    assert [p.measurement_status(t) for t in (10.5, 11.5, 13.5)] == ["ok", "stale", "lost"]
    assert p.last_measurement_age(12.0) == pytest.approx(2.0)
    assert p.forecast() is not None  # forecasts continue from the last state


# --- reconfiguration and memory --------------------------------------------------------------


def test_an_inertia_change_re_initialises_and_other_changes_keep_the_state() -> None:
    p = make()
    imu(p, 1.0)
    assert not p.reconfigure(p.config.replace(forecast_horizon=5.0))
    assert p.epoch == 1.0
    f = p.forecast()
    assert f is not None and f.times[-1] == 5.0
    cmd(p, 5.0, now=1.0)  # a planned command survives the re-initialisation
    assert p.reconfigure(p.config.replace(inertia=[120.0, 150.0, 200.0]))
    assert epoch_of(p) is None and p.counters().reinitialisations == 1
    np.testing.assert_array_equal(p.torque_at(5.0), TORQUE)
    assert p.counters().inputs[pr.IMU].accepted == 1  # counters survive


def test_memory_is_bounded() -> None:
    p = make(history_limit=50, max_commands=20, use_orientation=True)
    for k in range(2000):  # 1 kHz for 2 s, a command every 10 ms
        t = 0.001 * k
        imu(p, t, q=Q0)
        if k % 10 == 0:
            cmd(p, t, TORQUE * (k % 7))
    assert p.history_length <= 50
    assert p.command_count <= 20
    # planned commands beyond the cap are refused, not silently dropped
    outcomes = [cmd(p, 100.0 + k, now=2.0) for k in range(30)]
    assert any(o.reason == pr.QUEUE_FULL for o in outcomes)
    assert p.command_count == 20


def test_a_late_command_beyond_the_kept_history_is_counted() -> None:
    first = make()
    imu(first, 10.0)
    assert cmd(first, 9.8, now=10.0).accepted  # before the first measurement: nothing lost
    assert first.counters().history_truncated == 0
    p = make(history_limit=3)
    for k in range(10):
        imu(p, 0.01 * k)
    assert cmd(p, 0.0, now=0.09).accepted  # older than the 3 kept rectifications
    assert p.counters().history_truncated == 1


# --- losses ----------------------------------------------------------------------------------


def test_losses_are_counted_from_gaps_in_the_stamps() -> None:
    p = make()
    assert p.imu_period is None
    stamps = [0.01 * k for k in range(40)]
    missing = {12, 20, 21, 22, 30}  # one, then three in a row, then one
    for k, t in enumerate(stamps):
        if k not in missing:
            assert imu(p, t).accepted
    assert p.imu_period == pytest.approx(0.01, rel=1e-9)
    c = p.counters()
    assert c.inputs[pr.IMU].lost_gaps == c.lost == c.lost_gaps == len(missing)
    assert c.inputs[pr.IMU].count == len(stamps) - len(missing)  # what arrived
    assert c.lost_qos == 0 and c.dropouts == 0


def test_a_late_message_is_not_a_loss_and_a_gap_counts_with_the_interval_after_it() -> None:
    # A sender that stamps when it sends: now and then a message goes out 0.6-0.9 of a
    # period late (a long interval, then a short one). Each arrived: none is lost.
    p = make()
    period = 0.01
    late = {15: 0.6, 23: 0.9, 31: 0.75, 32: 0.7}  # 31 and 32 both late: the same one slot
    for k in range(60):
        assert imu(p, period * (k + late.get(k, 0.0))).accepted
    assert p.counters().lost == 0
    # one message missing right before a late one: gap 2.6 periods, then 0.4, then 1
    q = make()
    for k in range(20):
        imu(q, period * k)
    imu(q, period * 21.6)  # 20 never sent, 21 late
    imu(q, period * 22)
    assert q.counters().lost_gaps == 0  # a short interval: not back on the grid yet
    imu(q, period * 23)
    assert q.counters().lost_gaps == 1  # on the grid again: one slot was empty
    # three missing, then regular: counted at the next message, as alone (3)
    imu(q, period * 27)
    imu(q, period * 28)
    assert q.counters().lost_gaps == 4
    # a gap followed by a gap: both counted at the regular interval after them
    imu(q, period * 30)
    imu(q, period * 33)
    assert q.counters().lost_gaps == 4
    imu(q, period * 34)
    assert q.counters().lost_gaps == 7
    # a late sender's catch-up burst: stalled, messages 35-42 sent at once at 42.3-42.65
    # periods, then on schedule again (43, 44): every slot taken
    for stamp in [42.3 + 0.05 * k for k in range(8)] + [43.0, 44.0]:
        imu(q, period * stamp)
    assert q.counters().lost_gaps == 7
    # bursts do not shrink the spacing: stalls of 6 periods, each followed by its 6
    # queued messages at once (0.05 apart), for longer than the median's window
    r = make()
    for k in range(10):
        imu(r, period * k)
    for burst in range(8):
        base = 10 + 7 * burst
        for m in range(6):
            imu(r, period * (base + 5.2 + 0.05 * m))
        imu(r, period * (base + 6))
    assert r.imu_period == pytest.approx(period, rel=0.3) and r.counters().lost_gaps == 0
    # the sender's phase moves by 0.6 of a period (1.6 periods, then regular): off the
    # old grid for GAP_WINDOW intervals, then counted as it stands (one slot)
    for k in range(GAP_WINDOW + 1):
        imu(q, period * (45.6 + k))
    assert q.counters().lost_gaps == 8


def test_messages_refused_for_a_clock_behind_are_not_losses() -> None:
    # the node's clock 0.7 s behind the stamps for a while (sim time lagging): those
    # messages are beyond future_tolerance and refused, but each arrived
    p = make()
    for k in range(60):
        t = 0.01 * k
        lag = 0.7 if 20 <= k < 30 else 0.0
        imu(p, t, now=t - lag)
    c = p.counters()
    assert c.rejected[pr.FUTURE_STAMP] == 10 and c.lost == 0


def test_rejected_and_foreign_messages_are_not_losses() -> None:
    p = make()
    for k in range(20):
        t = 0.01 * k
        if k % 4 == 1:  # received, refused for its value: arrived, not lost
            assert imu(p, t, w=[NAN, 0.0, 1.0]).reason == pr.NON_FINITE
        elif k % 4 == 2:
            assert imu(p, t, w=[0.0, 0.0, 500.0]).reason == pr.ABSURD_MAGNITUDE
        else:
            assert imu(p, t).accepted
        imu(p, t + 0.004, frame_id="camera")  # another sensor's stream: not ours
        imu(p, t - 0.005)  # out of order: no gap, no period
    assert p.counters().lost == 0
    assert p.imu_period == pytest.approx(0.01, rel=1e-9)


def test_a_pause_is_a_dropout_not_a_loss_and_a_reset_forgets_the_spacing() -> None:
    p = make(stale_warn_after=1.0, stale_error_after=5.0)
    for k in range(20):
        imu(p, 0.01 * k)
    imu(p, 3.0)  # 2.8 s pause (> stale_warn_after): the sensor stopped, then resumed
    c = p.counters()
    assert c.dropouts == 1 and c.lost == 0
    assert p.imu_period == pytest.approx(0.01, rel=1e-9)  # the pause is not the period
    imu(p, 3.05)  # 0.05 s: four missing at 100 Hz, counted with the next interval
    assert p.counters().lost_gaps == 0
    out = imu(p, 0.5)  # simulator restarted: reset (the gap counts alone), spacing forgotten
    assert out.reset and p.imu_period is None
    assert p.counters().lost_gaps == 4
    for k in range(1, 12):
        imu(p, 0.5 + 0.1 * k)  # restarted at 10 Hz: learnt afresh, no loss
    assert p.counters().lost_gaps == 4 and p.imu_period == pytest.approx(0.1, rel=1e-9)


@pytest.mark.parametrize(("count", "expected"), [
    (3, 3), (np.int64(7), 7), (0, 0), (-2, 0), (True, 0), ("4", 0), (None, 0), (2.7, 0)])
def test_middleware_losses_are_added_and_the_larger_count_is_the_estimate(
        count: Any, expected: int) -> None:
    p = make()
    p.note_lost(count)
    p.note_lost(5, source="no_such_input")  # ignored
    c = p.counters()
    assert c.lost_qos == c.inputs[pr.IMU].lost_qos == expected
    assert c.lost == expected  # no gaps: the middleware's count
    p.note_lost(2, source=pr.TORQUE)
    assert p.counters().lost == expected + 2


@pytest.mark.parametrize("q", [[1e300, 1e300, 0.0, 0.0], [1e300, 0.0, 0.0, 0.0],
                               [0.0, 0.0, 3e-300, 1e-7]])
def test_extreme_orientations_are_renormalised_or_zero_without_overflow(q: list[float]) -> None:
    p = make()
    with np.errstate(over="raise", invalid="raise"):  # (underflow to 0 is harmless)
        out = imu(p, 1.0, q=q)
    if max(abs(v) for v in q) < pr.ZERO_QUATERNION_NORM:
        assert out.reason == pr.ZERO_QUATERNION
        return
    assert out.accepted and out.renormalized
    state = p.epoch_state()
    assert state is not None
    expected = np.array(q) / max(q)
    np.testing.assert_allclose(state.quaternion, expected / np.linalg.norm(expected))


@pytest.mark.parametrize("use_orientation", [True, False])
def test_a_gap_beyond_the_work_bound_is_not_bridged(use_orientation: bool) -> None:
    # A sensor switching from boot time to epoch time: 1.7e9 s later. Continuing the
    # attitude across the gap would propagate for 1.7e9 s (hours of CPU for one message).
    p = make(use_orientation=use_orientation)
    cmd(p, 100.0)
    imu(p, 100.0, q=Q0)
    imu(p, 100.05, q=Q0)
    stamp = 100.0 + 1.7e9
    out = imu(p, stamp, w=[0.0, 0.0, 1.0], q=Q0)
    assert out.accepted and out.reset and out.reset_reason == pr.RESET_GAP
    assert "max_propagation_segments" in out.detail
    assert p.epoch == stamp and p.history_length == 1 and p.counters().resets == 1
    assert p.counters().resets_by_reason == {"time_jump": 0, "gap": 1}
    state = p.epoch_state()
    assert state is not None
    # with an orientation: taken from it; without: unknown (not published), rates kept
    assert p.attitude_known is use_orientation and state.attitude_known is use_orientation
    if use_orientation:
        np.testing.assert_allclose(quat.angle_between(state.quaternion, Q0), 0.0,
                                   atol=1e-12)
    np.testing.assert_array_equal(state.omega, [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(p.torque_at(stamp), TORQUE)  # commands are kept
    assert imu(p, stamp + 10.0, w=[0.0, 0.0, 1.0]).accepted  # within the bound: continues
    assert p.counters().resets == 1 and p.history_length == 2
    f = p.forecast()
    assert f is not None and f.attitude_known is use_orientation  # rates still forecast
    if not use_orientation:  # an orientation makes it known again
        q = make(use_orientation=True)
        for t, orientation in ((0.0, None), (1e6, None), (1e6 + 0.1, Q0)):
            imu(q, t, w=[0.0, 0.0, 1.0], q=orientation)
        assert q.attitude_known and q.counters().resets_by_reason["gap"] == 1


def test_a_dropout_of_seconds_is_bridged() -> None:
    p = make(use_orientation=False)
    imu(p, 100.0, q=Q0)
    out = imu(p, 106.0)  # 6 s: less than one segment (nutation period 12 s)
    assert out.accepted and not out.reset and p.attitude_known
    assert p.history_length == 2


@pytest.mark.parametrize("spin", [0.0, 5e-324, 1e-300])
def test_a_vanishing_spin_rate_forecasts_without_error(spin: float) -> None:
    # found by the input fuzz: a subnormal spin rate underflowed the nutation period's
    # denominator to zero (ZeroDivisionError out of forecast()). propagate() itself may
    # still fail on it: then the forecast is None and the failure counted, never raised.
    p = make()
    assert imu(p, 1.0, w=[0.0, 0.0, spin]).accepted
    f = p.forecast()
    if f is None:
        assert p.counters().propagation_failures >= 1 and spin != 0.0
        return
    assert np.all(np.isfinite(f.quaternion)) and not math.isnan(f.eps)
