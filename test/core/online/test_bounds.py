"""Bounded work per message, and the inputs that used to cost seconds or crash.

The bound is ``max_propagation_segments`` segments, a segment being the shortest of
``rectify_interval``, one nutation period and one rotation of the state (engine module
doc). These tests state it in segments, never in seconds of CPU.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from attitude_predictor.core import online as pr
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.online import (
    ConfigError,
    ImuMeasurement,
    OnlinePredictor,
    PredictorConfig,
    TorqueCommand,
)

NS = 1_000_000_000
T0 = 1_700_000_000 * NS
INERTIA = (100.0, 150.0, 185.42)
W0 = (0.01, -0.02, 1.15)
Q0 = tuple(quat.normalize([0.1, -0.2, 0.3, 0.9]).tolist())


def make(**changes: Any) -> OnlinePredictor:
    return OnlinePredictor(PredictorConfig(inertia=INERTIA, spin_axis="z").replace(**changes))


def imu(p: OnlinePredictor, stamp_ns: int, *, rates: Any = W0, q: Any = None,
        orientation_covariance: Any = ()) -> pr.Outcome:
    return p.add_imu(ImuMeasurement(stamp_ns=stamp_ns, rates=rates, orientation=q,
                                    orientation_covariance=orientation_covariance),
                     now_ns=stamp_ns)


@pytest.mark.parametrize("after_reset", [False, True])
def test_weighted_with_an_uninformative_orientation_covariance(after_reset: bool) -> None:
    # a diagonal of 1e308 made the first variance inf, then the gain NaN: QuaternionError
    # escaped add_imu. Such a variance carries no information: the default stddev is used.
    p = make(rectification="weighted")
    huge = [1e308, 0.0, 0.0, 0.0, 1e308, 0.0, 0.0, 0.0, 1e308]
    start = T0
    if after_reset:
        assert imu(p, T0, q=Q0).accepted
        start = T0 + 10**6 * NS  # far beyond the work bound: a gap reset
    first = imu(p, start, q=Q0, orientation_covariance=huge)
    assert first.accepted and (first.reset is after_reset)
    for k in range(1, 4):
        out = imu(p, start + k * NS // 10, q=Q0, orientation_covariance=huge)
        assert out.accepted, out
    state = p.epoch_state()
    assert state is not None and np.all(np.isfinite(state.quaternion))


def test_a_torque_that_would_run_the_rates_past_max_abs_rate_is_absurd() -> None:
    # 9999 N m (under max_abs_torque) on a 100 kg m^2 axis: 100 rad/s^2, 1000 rad/s after
    # the 10 s horizon; forecasts of it cost seconds. Refused relative to the body.
    p = make()
    out = p.add_torque_command(TorqueCommand(stamp_ns=T0, torque=(9999.0, 0.0, 0.0)),
                               now_ns=T0)
    assert out.reason == pr.ABSURD_MAGNITUDE and "max_abs_rate" in out.detail
    # the limit: |T| / I_min * forecast_horizon <= max_abs_rate (100 * 100 / 10 = 1000 N m)
    assert p.add_torque_command(TorqueCommand(stamp_ns=T0, torque=(1000.0, 0.0, 0.0)),
                                now_ns=T0).accepted
    assert p.add_torque_command(TorqueCommand(stamp_ns=T0 + 1, torque=(1000.1, 0.0, 0.0)),
                                now_ns=T0).reason == pr.ABSURD_MAGNITUDE


@pytest.mark.parametrize(("changes", "name", "words"), [
    ({"rectify_interval": 1e-4}, "rectify_interval", "max_propagation_segments"),
    ({"forecast_step": 10.0, "forecast_horizon": 1e6}, "forecast_step", "points"),
    ({"forecast_horizon": 1e6}, "forecast_step", "points"),
])
def test_settings_that_would_freeze_the_node_are_refused(changes: dict[str, Any], name: str,
                                                         words: str) -> None:
    with pytest.raises(ConfigError) as info:
        PredictorConfig.from_mapping(changes)
    message = str(info.value)
    assert message.startswith(f"{name}: ") and words in message and "in one call" in message


def test_a_forecast_never_takes_more_segments_than_the_bound() -> None:
    # 10 rad/s about z: nutation period ~1.4 s, so a 10 s horizon is ~7 segments; with a
    # bound of 4 the interval is lengthened to horizon / 4 and the forecast counted.
    p = make(max_propagation_segments=4)
    assert imu(p, T0, rates=(0.01, 0.0, 10.0), q=Q0).accepted
    nutation = p._engine.nutation_period(np.array([0.01, 0.0, 10.0]))
    assert nutation < 10.0 / 4
    f = p.forecast()
    assert f is not None and f.rectify_interval >= 10.0 / 4
    assert p.counters().work_limited == 1
    assert p.state_at_ns(T0 + 5 * NS) is not None  # states within the same bound
    q = make()  # the default bound (256) leaves it alone: one nutation period
    assert imu(q, T0, rates=(0.01, 0.0, 10.0), q=Q0).accepted
    g = q.forecast()
    assert g is not None and g.rectify_interval == pytest.approx(nutation)
    assert q.counters().work_limited == 0


def test_the_gap_bound_is_in_segments() -> None:
    # GEOS-1 at 1.15 rad/s: a segment is one rotation, 2 pi / |omega| = 5.46 s (shorter
    # than the 12.3 s nutation period). Bound 2: a 10 s gap is bridged, 12 s is not.
    rotation = 2.0 * math.pi / float(np.linalg.norm(W0))
    p = make(max_propagation_segments=2)
    assert p._engine.segment_length(np.array(W0)) == pytest.approx(rotation)
    assert imu(p, T0, q=Q0).accepted
    bridged = imu(p, T0 + 10 * NS)
    assert bridged.accepted and not bridged.reset and p.attitude_known
    out = imu(p, T0 + 22 * NS)
    assert out.reset and out.reset_reason == pr.RESET_GAP and not p.attitude_known


def test_a_programming_error_in_a_propagation_is_not_counted_but_raised() -> None:
    p = make(use_orientation=False)
    assert imu(p, T0).accepted

    def broken(*_args: Any, **_kwargs: Any) -> Any:
        raise TypeError("a bug, not bad input")

    # (reset's per-message prediction runs the propagator without the error estimate)
    p._engine.propagator.propagate = broken  # type: ignore[method-assign]
    p._engine.plain.propagate = broken  # type: ignore[method-assign]
    with pytest.raises(TypeError, match="a bug"):
        imu(p, T0 + NS // 10)
    assert p.counters().propagation_failures == 0


def test_the_engine_nutation_period_is_the_paper_frame_one() -> None:
    """The engine's period (its K kept per spin axis) is 2 pi / (K |spin|) of the state's
    own paper frame, on every axis and for both signs of the spin; inf about the
    intermediate axis."""
    from attitude_predictor.core.dynamics import nutation_period, nutation_ratio
    from attitude_predictor.core.online.engine import Engine
    from attitude_predictor.core.online.monitor import Monitor

    engine = Engine(PredictorConfig(inertia=(100.0, 120.0, 150.0)), Monitor())
    body = engine.propagator.body
    for _ in range(2):  # (the second time from what the engine kept)
        for index in range(3):
            for sign in (1.0, -1.0):
                omega = sign * 0.7 * body.axes[:, index] + np.array([0.01, -0.02, 0.005])
                frame = body.paper_frame(body.spin_index(omega), 1.0)
                ix, iy, iz = (float(m) for m in frame.moments)
                period = engine.nutation_period(omega)
                if frame.spin_kind == "intermediate":
                    assert period == math.inf
                    continue
                spin = abs(float(np.dot(omega, frame.spin_axis_body)))
                k = float(nutation_ratio(ix, iy, iz))
                assert period == float(nutation_period(k * spin / spin, spin))

