"""optimise: a second pulse that cancels the nutation a first one left."""

from __future__ import annotations

import math

import pytest

import attitude_predictor as ap
from attitude_predictor.core.rigid_body import RigidBody
from attitude_predictor.planning import Pulse, ScheduleTemplate, nutation_angle, optimise

GEOS = (100.0, 150.0, 185.42)


def test_two_pulses_cancel_a_nutation() -> None:
    template = ScheduleTemplate((Pulse(0.0, 1.0, 3.0, 0.0),
                                 Pulse("start", 1.0, 3.0, "direction")))
    w0 = (0.0, 0.0, 1.15)
    after_first = ap.propagate(GEOS, w0, (0, 0, 0, 1), [(0.0, (3.0, 0, 0)), (1.0, (0, 0, 0))],
                               [1.0])
    left = nutation_angle(RigidBody.from_inertia(GEOS), after_first.omega[-1],
                          after_first.spin_axis)
    assert left > 0.02  # 3 N m for 1 s: ~0.03 rad / 1.15 rad/s of transverse rate
    r = optimise(template, "nutation", {"start": (2.0, 10.0), "direction": (-math.pi, math.pi)},
                 inertia=GEOS, omega0=w0)
    assert r.verified and r.success
    # the residual on the numerical reference: a thousandth of the nutation left
    assert r.numerical_objective_value < 1e-3 * left
    assert r.horizon == pytest.approx(r.parameters["start"] + 1.0)
    # torque-free, the transverse rate is reversed half a nutation period 2 pi/(K spin)
    # later (the polhode is symmetric), so the same pulse then cancels it: found to 1e-3
    # of the period (the pulses' 1 s length shifts it slightly), same direction to 0.01 rad
    big_k = math.sqrt((GEOS[2] - GEOS[1]) / GEOS[0] * (GEOS[2] - GEOS[0]) / GEOS[1])
    half_period = math.pi / (big_k * w0[2])
    assert abs(r.parameters["start"] - half_period) < 1e-3 * 2 * half_period
    assert abs(r.parameters["direction"]) < 0.01
    assert set(r.parameters) == {"start", "direction"}
    # the schedule holds the optimum: the first pulse, a gap, the second, zero
    assert [t for t, _ in r.schedule] == pytest.approx([0.0, 1.0, r.parameters["start"],
                                                        r.parameters["start"] + 1.0])


def test_overlapping_pulses_add_and_the_last_entry_is_zero() -> None:
    template = ScheduleTemplate((Pulse(0.0, 2.0, 1.0, 0.0),
                                 Pulse("t", 2.0, "m", math.pi / 2, plane=("y", "z"))))
    schedule = template.schedule({"t": 1.0, "m": 2.0})
    assert [t for t, _ in schedule] == [0.0, 1.0, 2.0, 3.0]
    assert schedule[0][1] == pytest.approx((1.0, 0.0, 0.0))
    assert schedule[1][1] == pytest.approx((1.0, 0.0, 2.0))
    assert schedule[2][1] == pytest.approx((0.0, 0.0, 2.0))
    assert schedule[3][1] == (0.0, 0.0, 0.0)
    assert template.parameters == ("t", "m")


def test_bounds_must_name_exactly_the_free_parameters() -> None:
    template = ScheduleTemplate((Pulse("a", 1.0, 1.0),))
    with pytest.raises(ValueError, match="exactly the free parameters"):
        optimise(template, "nutation", {"b": (0.0, 1.0)}, inertia=GEOS, omega0=(0, 0, 1))
    with pytest.raises(ValueError, match="low < high"):
        optimise(template, "nutation", {"a": (1.0, 0.0)}, inertia=GEOS, omega0=(0, 0, 1))
    with pytest.raises(ValueError, match="objective"):
        optimise(template, "wobble", {"a": (0.0, 1.0)}, inertia=GEOS, omega0=(0, 0, 1))
    with pytest.raises(ValueError, match=r"Pulse\.duration"):
        Pulse(0.0, math.nan, 1.0)
