"""Torque schedule: late joiners, commands that arrive twice, density and re-propagation
bounds (the per-message work bound of ``max_propagation_segments``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from attitude_predictor.core import online as pr
from attitude_predictor.core.online import (
    ImuMeasurement,
    OnlinePredictor,
    PredictorConfig,
    TorqueCommand,
)
from attitude_predictor.core.online.schedule import TorqueSchedule

NS = 1_000_000_000
T0 = 1_700_000_000 * NS
W0 = (0.01, -0.02, 1.15)
TORQUE = (3.0, -4.0, 0.5)


def make(**changes: Any) -> OnlinePredictor:
    return OnlinePredictor(PredictorConfig(inertia=(100.0, 150.0, 185.42),
                                           spin_axis="z").replace(**changes))


def cmd(p: OnlinePredictor, stamp_ns: int, now_ns: int, torque: Any = TORQUE,
        late_joiner: bool = False) -> pr.Outcome:
    return p.add_torque_command(TorqueCommand(stamp_ns=stamp_ns, torque=torque,
                                              late_joiner=late_joiner), now_ns=now_ns)


def test_a_late_joiner_in_effect_now_is_accepted_though_old() -> None:
    p = make()
    now = T0 + 600 * NS
    assert cmd(p, T0, now).reason == pr.STALE_COMMAND  # 600 s old, by the ordinary route
    out = cmd(p, T0, now, late_joiner=True)  # the same by transient-local durability
    assert out.accepted and out.repropagated == 0
    np.testing.assert_array_equal(p.torque_at(now / 1e9), TORQUE)
    assert p.add_imu(ImuMeasurement(stamp_ns=now, rates=W0), now_ns=now).accepted
    f = p.forecast()
    assert f is not None  # the forecast from now holds it from its epoch on
    np.testing.assert_array_equal(p._relative(now)[0][1], TORQUE)


def test_a_late_joiner_no_longer_in_effect_is_stale() -> None:
    p = make()
    now = T0 + 600 * NS
    assert cmd(p, T0 + 10 * NS, now, torque=(0.0, 0.0, 0.0), late_joiner=True).accepted
    out = cmd(p, T0, now, late_joiner=True)  # older than the one in effect
    assert out.reason == pr.STALE_COMMAND and p.command_count == 1
    # a planned one still in the future is an ordinary planned command
    assert cmd(p, now + 5 * NS, now, late_joiner=True).accepted and p.command_count == 2


def test_a_command_arriving_by_both_routes_counts_once() -> None:
    p = make()
    now = T0 + NS // 10
    assert cmd(p, T0, now).accepted
    out = cmd(p, T0, now, late_joiner=True)
    assert out.accepted and out.duplicate and not out.changed
    c = p.counters().inputs[pr.TORQUE]
    assert c.accepted == 1 and c.duplicates == 1 and c.count == 2
    changed = cmd(p, T0, now, torque=(1.0, 0.0, 0.0))  # a new torque at the stamp replaces
    assert changed.accepted and not changed.duplicate
    assert p.counters().inputs[pr.TORQUE].accepted == 2


def test_planned_commands_within_one_horizon_are_bounded() -> None:
    # 4096 planned commands inside one 10 s horizon made every forecast cost 1.6 s:
    # each one splits a segment. At most max_propagation_segments within a horizon.
    p = make(max_propagation_segments=64)
    outcomes = [cmd(p, T0 + k * NS // 500, T0, torque=(0.0, 0.0, 0.01 * (k % 3)))
                for k in range(4096)]
    accepted = sum(o.accepted for o in outcomes)
    assert accepted == 64 and p.command_count == 64
    assert {o.reason for o in outcomes if not o.accepted} == {pr.QUEUE_FULL}
    # spread over more than a horizon each, they are all kept
    q = make(max_propagation_segments=64)
    assert all(cmd(q, T0 + k * 11 * NS, T0).accepted for k in range(200))


def test_late_command_re_propagation_is_budgeted_and_counted() -> None:
    p = make(max_propagation_segments=5, use_orientation=False)
    for k in range(40):  # 100 Hz: 40 predicted attitudes within max_command_latency
        t = T0 + k * NS // 100
        assert p.add_imu(ImuMeasurement(stamp_ns=t, rates=W0), now_ns=t).accepted
    out = cmd(p, T0 + NS // 1000, T0 + 40 * NS // 100)
    assert out.accepted and out.repropagated == 5
    assert p.counters().history_truncated == 1


def test_the_schedule_keeps_integer_stamps() -> None:
    s = TorqueSchedule()
    s.put(T0 + 1, np.array(TORQUE))
    assert not np.any(s.torque_at(T0)) and np.array_equal(s.torque_at(T0 + 1), TORQUE)
    assert s.relative(T0, 1.0)[1][0] == 1e-9
    assert s.density(T0, NS) == 1 and s.in_effect_stamp(T0 + 2) == T0 + 1
