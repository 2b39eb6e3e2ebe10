# rclpy and the message packages are untyped:
# mypy: disable-error-code="no-untyped-call, import-untyped"
"""Fuzzing of the message-to-state conversions (hypothesis), messages to messages.

Real ``sensor_msgs/Imu`` and ``geometry_msgs/WrenchStamped`` messages with any float64
(NaN, inf, subnormal, huge), any int32/uint32 stamp (nanosec beyond 1e9 included), any
frame string, go through ``imu_input``/``torque_input``/``feed_imu``/``feed_torque``
into an OnlinePredictor; whatever it accepts is turned back into the node's messages
(``ForecastMessages``, ``attitude_msg``, ``odometry_msg``, diagnostics). Nothing may
raise (bad input is a counted rejection), every message is counted once, the extracted
values are the message's own, and no published message holds a non-finite number.

The default run tries 300 derandomised cases; ``pytest -m slow`` runs 100,000.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sensor_msgs.msg import Imu

from attitude_predictor.core import online as pr
from attitude_predictor.core.online import OnlinePredictor, PredictorConfig
from attitude_predictor.ros import conversions as conv

# Short horizons and max_abs_rate 10 rad/s keep the numerical fallback cheap (any
# float64 rate below the limit is accepted, and off the spin axis at tens of rad/s a
# 10 s forecast takes ~1 s): this fuzzes the conversions, not the physics.
CONFIGS = [
    PredictorConfig(inertia=(100.0, 150.0, 185.42), spin_axis="z", forecast_horizon=2.0,
                    max_abs_rate=10.0),
    PredictorConfig(inertia=(300.0, 320.0, 150.0), spin_axis="auto", forecast_rate=0.0,
                    forecast_horizon=2.0, forecast_step=0.5, max_abs_rate=10.0),
]
INT32 = (-(2**31), 2**31 - 1)
UINT32 = (0, 2**32 - 1)

_any_float = st.floats(allow_nan=True, allow_infinity=True)
_small = st.floats(-2.0, 2.0)


def _mostly(draw: st.DrawFn, good: st.SearchStrategy[Any], bad: st.SearchStrategy[Any]) -> Any:
    return draw(bad) if draw(st.integers(0, 3)) == 0 else draw(good)


def _floats(draw: st.DrawFn, n: int, good: st.SearchStrategy[float]) -> list[float]:
    return [_mostly(draw, good, _any_float) for _ in range(n)]


@st.composite
def _stamp(draw: st.DrawFn, clock: float) -> tuple[int, int]:
    """(sec, nanosec): near the clock three times in four, anything in range otherwise."""
    if draw(st.integers(0, 3)):
        t = clock + draw(st.one_of(st.floats(-0.05, 0.05), st.floats(-2.0, 2.0),
                                   st.just(0.0)))
        sec = math.floor(t)
        return sec, min(int((t - sec) * 1e9), UINT32[1])
    return (draw(st.one_of(st.integers(*INT32), st.sampled_from(INT32))),
            draw(st.one_of(st.integers(*UINT32), st.sampled_from(UINT32))))


_frames = st.one_of(st.sampled_from(["", "base_link", "base_link", "camera"]),
                    st.text(max_size=8))


@st.composite
def _imu(draw: st.DrawFn, clock: float) -> Imu:
    msg = Imu()
    msg.header.stamp.sec, msg.header.stamp.nanosec = draw(_stamp(clock))
    msg.header.frame_id = draw(_frames)
    w = msg.angular_velocity
    w.x, w.y = _floats(draw, 2, st.floats(-0.05, 0.05))
    w.z = _mostly(draw, st.floats(0.3, 2.0), _any_float)
    q = msg.orientation
    q.x, q.y, q.z, q.w = _floats(draw, 4, _small)
    cov = _mostly(draw, st.sampled_from([-1.0, 0.0, 1e-4]), _any_float)
    msg.orientation_covariance[0] = cov
    msg.linear_acceleration.x = draw(_any_float)  # not used: never checked
    return msg


@st.composite
def _wrench(draw: st.DrawFn, clock: float) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = draw(_stamp(clock))
    msg.header.frame_id = draw(_frames)
    t = msg.wrench.torque
    t.x, t.y, t.z = _floats(draw, 3, st.floats(-5.0, 5.0))
    msg.wrench.force.x = draw(_any_float)  # ignored
    return msg


@st.composite
def _case(draw: st.DrawFn) -> tuple[int, list[tuple[float, Any]]]:
    clock = draw(st.one_of(st.floats(0.0, 2.0e9), st.sampled_from([0.0, 1.7e9, 2.0**31 - 2])))
    steps: list[tuple[float, Any]] = []
    for _ in range(draw(st.integers(1, 6))):
        clock += draw(st.floats(0.0, 0.3))
        kind = draw(st.sampled_from(["imu", "imu", "torque"]))
        steps.append((clock, draw(_imu(clock) if kind == "imu" else _wrench(clock))))
    return draw(st.sampled_from(range(len(CONFIGS)))), steps


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def _numbers_finite(*arrays: Any) -> bool:
    return all(np.all(np.isfinite(np.asarray(a, dtype=np.float64))) for a in arrays)


def _check_outputs(p: OnlinePredictor, builder: conv.ForecastMessages, now: float,
                   due: bool) -> None:
    f = p.forecast() if due else None
    if f is not None:
        multi, spin = builder.build(f)
        numbers = []
        for point in multi.points:
            r, v, a = (point.transforms[0].rotation, point.velocities[0].angular,
                       point.accelerations[0].angular)
            numbers += [r.x, r.y, r.z, r.w, v.x, v.y, v.z, a.x, a.y, a.z]
        for point in spin.points:
            numbers += [*point.positions, *point.velocities, *point.accelerations]
        assert _numbers_finite(numbers)
        assert conv.stamp_to_seconds(multi.header.stamp) == pytest.approx(f.epoch, abs=1e-6)
    state = p.state_at(now)
    if state is not None:
        att = conv.attitude_msg(state, inertial_frame_id="inertial")
        odo = conv.odometry_msg(state, inertial_frame_id="inertial", body_frame_id="base_link")
        q, o, w = att.quaternion, odo.pose.pose.orientation, odo.twist.twist.angular
        assert _numbers_finite([q.x, q.y, q.z, q.w, o.x, o.y, o.z, o.w, w.x, w.y, w.z])
    statuses = [conv.prediction_status(p, f, now=now, hardware_id="base_link"),
                conv.spin_rate_status(p, f, hardware_id="base_link")]
    array = conv.diagnostic_array(now, statuses)
    for status in array.status:
        for kv in status.values:
            assert kv.value.lower() != "nan", kv.key


def run_case(config_index: int, steps: list[tuple[float, Any]]) -> None:
    p = OnlinePredictor(CONFIGS[config_index])
    cfg = p.config
    builder = conv.ForecastMessages(body_frame_id=cfg.body_frame_id,
                                    inertial_frame_id=cfg.inertial_frame_id)
    sent = dict.fromkeys(pr.INPUTS, 0)
    for now, msg in steps:
        stamp = msg.header.stamp
        raw = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)  # exact
        fits = -(2**31) * 1_000_000_000 <= raw < 2**31 * 1_000_000_000
        now_ns = round(now * 1e9)
        if isinstance(msg, Imu):
            m = conv.imu_input(msg)
            assert m.stamp_ns == (raw if fits else None)
            w = msg.angular_velocity
            assert all(_same(a, b) for a, b in zip(m.rates, (w.x, w.y, w.z), strict=True))
            assert m.orientation_known == (msg.orientation_covariance[0] != -1.0)
            out = conv.feed_imu(p, msg, now_ns=now_ns)
            sent[pr.IMU] += 1
        else:
            m2 = conv.torque_input(msg)
            assert m2.stamp_ns == (raw if fits else None)
            out = conv.feed_torque(p, msg, now_ns=now_ns)
            sent[pr.TORQUE] += 1
        assert out.reason is None or out.reason in pr.REASONS
        _check_outputs(p, builder, now, out.forecast_due)
    counters = p.counters()
    for name in pr.INPUTS:
        assert counters.inputs[name].count == sent[name]


_SETTINGS: dict[str, Any] = {
    "deadline": None,
    "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large],
}


@settings(max_examples=300, derandomize=True, **_SETTINGS)
@given(_case())
def test_fuzz_message_conversions(case: tuple[int, list[tuple[float, Any]]]) -> None:
    run_case(*case)


@pytest.mark.slow
@pytest.mark.timeout(7200)  # ~15 ms a case: 25 min on a free core, more when shared
@settings(max_examples=100_000, **_SETTINGS)
@given(_case())
def test_fuzz_message_conversions_100k(case: tuple[int, list[tuple[float, Any]]]) -> None:
    run_case(*case)
