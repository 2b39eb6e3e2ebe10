"""Integer-nanosecond stamps near Unix time, and the time-jump and gap rules.

Stamps near 1.7e9 s are what a wall-clock driver sends; a float second resolves them
to ~0.24 us only, so these tests would catch a decision taken on float seconds. The
bad-stamp tests compare the forecasts after a single bad message with those of the same
stream without it: equal to rounding (the same arithmetic on the same state), 1e-12.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from attitude_predictor.core import online as pr
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.online import (
    ImuMeasurement,
    OnlinePredictor,
    PredictorConfig,
    TorqueCommand,
)

NS = 1_000_000_000
T0 = 1_700_000_000 * NS + 123_456_789  # an ordinary wall-clock stamp
W0 = (0.01, -0.02, 1.15)
Q0 = tuple(quat.normalize([0.1, -0.2, 0.3, 0.9]).tolist())
TORQUE = (3.0, -4.0, 0.5)
EXACT = 1e-12
HOUR = 3600 * NS
YEAR = 365 * 24 * HOUR


def make(**changes: Any) -> OnlinePredictor:
    return OnlinePredictor(PredictorConfig(inertia=(100.0, 150.0, 185.42),
                                           spin_axis="z").replace(**changes))


def imu(p: OnlinePredictor, stamp_ns: int, *, now_ns: int | None = None,
        q: Any = None) -> pr.Outcome:
    return p.add_imu(ImuMeasurement(stamp_ns=stamp_ns, rates=W0, orientation=q),
                     now_ns=stamp_ns if now_ns is None else now_ns)


def test_an_imu_at_exactly_forecast_rate_gives_one_forecast_per_message() -> None:
    p = make(forecast_rate=10.0)
    period = NS // 10
    due = [imu(p, T0 + k * period).forecast_due for k in range(400)]
    assert all(due)  # 400 of 400 (float stamps gave 240 of 400 at this magnitude)
    q = make(forecast_rate=10.0)
    assert [imu(q, T0 + k * period // 2).forecast_due for k in range(8)] == [
        True, False] * 4  # at twice the rate: every other one


def test_messages_one_microsecond_apart_are_distinct_and_ordered() -> None:
    p = make()
    assert imu(p, T0).accepted
    assert imu(p, T0 + 1_000).accepted  # 1 us later: a new measurement
    assert imu(p, T0 + 1_000).reason == pr.DUPLICATE_STAMP
    assert imu(p, T0 + 500, now_ns=T0 + 1_000).reason == pr.OUT_OF_ORDER
    assert p.epoch_ns == T0 + 1_000 and p.history_length == 2


def test_a_command_one_nanosecond_after_a_measurement_takes_effect_after_it() -> None:
    p = make()
    assert imu(p, T0, q=Q0).accepted
    assert p.add_torque_command(TorqueCommand(stamp_ns=T0 + 1, torque=TORQUE),
                                now_ns=T0 + 1).accepted
    np.testing.assert_array_equal(p.torque_at(T0 / 1e9 - 1.0), np.zeros(3))
    state = p.epoch_state()
    assert state is not None  # at the epoch itself the command is not yet in effect
    np.testing.assert_array_equal(
        state.angular_acceleration,
        p._engine.propagator.body.angular_acceleration(np.array(W0), np.zeros(3)))
    f = p.forecast()
    assert f is not None and f.epoch_ns == T0
    # the schedule the forecast used: zero at 0, the command from 1 ns on
    schedule = p._relative(T0)
    assert schedule[0][0] == 0.0 and not np.any(schedule[0][1])
    assert schedule[1][0] == pytest.approx(1e-9, rel=1e-6)
    np.testing.assert_array_equal(schedule[1][1], TORQUE)


def stream(bad: int | None, *, at: int = 5, count: int = 12,
           **changes: Any) -> tuple[OnlinePredictor, list[pr.Forecast], list[pr.Outcome]]:
    """An ordinary 10 Hz wall-clock stream; a message stamped ``bad`` inserted at ``at``
    (now = the wall clock, which keeps going)."""
    p = make(forecast_rate=10.0, **changes)
    forecasts: list[pr.Forecast] = []
    outcomes: list[pr.Outcome] = []
    for k in range(count):
        t = T0 + k * NS // 10
        if k == at and bad is not None:
            outcomes.append(p.add_imu(ImuMeasurement(stamp_ns=bad, rates=(0.0, 0.3, 2.0)),
                                      now_ns=t - 1))
        out = imu(p, t, q=Q0 if k == 0 else None)
        outcomes.append(out)
        assert out.accepted, out
        if out.forecast_due:
            f = p.forecast()
            assert f is not None
            forecasts.append(f)
    return p, forecasts, outcomes


@pytest.mark.parametrize(("bad", "reason"), [
    (0, pr.UNCONFIRMED_JUMP),  # a driver publishing before its clock is set
    (T0 - HOUR, pr.UNCONFIRMED_JUMP),
    (T0 + YEAR, pr.FUTURE_STAMP),
])
def test_one_bad_stamp_costs_neither_the_state_nor_the_service(bad: int, reason: str) -> None:
    _, clean, _ = stream(None)
    p, forecasts, outcomes = stream(bad)
    assert outcomes[5].reason == reason
    assert p.counters().resets == 0 and p.counters().rejected[reason] == 1
    assert len(forecasts) == len(clean) == 12  # one per message: the rate never drops
    for f, g in zip(forecasts, clean, strict=True):
        assert f.epoch_ns == g.epoch_ns
        np.testing.assert_allclose(f.quaternion, g.quaternion, rtol=0.0, atol=EXACT)
        np.testing.assert_allclose(f.omega, g.omega, rtol=0.0, atol=EXACT)


def test_the_same_stamp_repeated_n_times_is_a_confirmed_jump() -> None:
    p = make(jump_confirmations=3)
    for k in range(5):
        assert imu(p, T0 + k * NS // 10).accepted
    now = T0 + NS
    first = [p.add_imu(ImuMeasurement(stamp_ns=0, rates=W0), now_ns=now + k)
             for k in range(3)]
    assert [o.reason for o in first[:2]] == [pr.UNCONFIRMED_JUMP] * 2
    assert first[2].accepted and first[2].reset and first[2].reset_reason == pr.RESET_TIME_JUMP
    assert p.epoch_ns == 0 and p.history_length == 1
    assert p.counters().resets_by_reason[pr.RESET_TIME_JUMP] == 1


def test_a_jump_counts_only_consecutive_messages_in_the_new_time_base() -> None:
    p = make(jump_confirmations=2)
    assert imu(p, T0).accepted
    assert imu(p, 0, now_ns=T0 + 1).reason == pr.UNCONFIRMED_JUMP
    assert imu(p, T0 + NS // 10).accepted  # the old time base again: the count starts over
    assert imu(p, 10 * NS, now_ns=T0 + NS // 5).reason == pr.UNCONFIRMED_JUMP
    assert imu(p, 10 * NS + NS // 10, now_ns=T0 + NS // 4).reset  # 2 in a row
    assert p.epoch_ns == 10 * NS + NS // 10


def test_the_clock_going_back_with_the_stamps_confirms_a_jump_at_once() -> None:
    p = make(jump_confirmations=3)
    assert imu(p, 100 * NS).accepted  # sim time, node clock = the stamps
    out = imu(p, 20 * NS)  # restarted simulator: its clock and stamps start over
    assert out.accepted and out.reset and p.epoch_ns == 20 * NS
    p2 = make()
    assert imu(p2, 100 * NS).accepted
    out = p2.add_torque_command(TorqueCommand(stamp_ns=20 * NS, torque=TORQUE),
                                now_ns=20 * NS)
    assert out.accepted and out.reset and p2.epoch is None  # a command confirms it too


def test_an_unconfirmed_command_jump_is_rejected_and_keeps_the_schedule() -> None:
    p = make()
    assert p.add_torque_command(TorqueCommand(stamp_ns=T0, torque=TORQUE), now_ns=T0).accepted
    assert imu(p, T0 + 2 * NS).accepted
    # a command 1.3 s older than the last measurement, fresh on a clock that went back
    # by less than time_jump_threshold (1 s): not a confirmation
    out = p.add_torque_command(TorqueCommand(stamp_ns=T0 + 7 * NS // 10, torque=(1.0, 0, 0)),
                               now_ns=T0 + 11 * NS // 10)
    assert out.reason == pr.UNCONFIRMED_JUMP and p.command_count == 1


def test_a_zero_stamp_then_wall_clock_does_not_propagate_across_the_gap() -> None:
    # the first message stamped 0 (driver before its clock), then ordinary stamps: the
    # 1.7e9 s gap is far beyond the work bound, so it is not bridged (this returned only
    # after hours of propagation when it was).
    p = make()
    assert imu(p, 0, now_ns=T0).accepted
    out = imu(p, T0)
    assert out.accepted and out.reset_reason == pr.RESET_GAP and not p.attitude_known
    assert p.forecast() is not None  # the rates are forecast
    assert imu(p, T0 + NS // 10, q=Q0).accepted and p.attitude_known


def test_stamps_wandering_by_float_second_resolution_give_one_forecast_each() -> None:
    # a sender computing stamps in float seconds near 1.7e9 s resolves them to ~0.24 us:
    # its 10 Hz spacing wanders by that much around 0.1 s
    p = make(forecast_rate=10.0)
    stamps = [T0 + k * NS // 10 + (120 if k % 2 else -120) for k in range(200)]
    assert all(imu(p, t).forecast_due for t in stamps)
