"""Fuzzing of the OnlinePredictor's inputs (hypothesis): add_imu, add_torque_command, note_lost.

A case is a short sequence of inputs to a fresh predictor, most of them near a running
clock (so they pass the stamp rules and reach the state), any of them carrying junk:
NaN, inf, huge or subnormal numbers, wrong lengths, nested lists, strings, None,
objects, booleans, frames that are not strings. The documented behaviour:

* ``add_imu`` / ``add_torque_command`` never raise for message content; they return an
  Outcome, accepted or rejected with one of REASONS. The only exception is
  ``ValueError`` for a ``now`` that is not a finite number (a caller bug);
* every message is counted exactly once (accepted or rejected by reason);
* no forecast or state holds a non-finite number, and every quaternion is unit.

propagate()'s own argument fuzzing is test_fuzz.py. The default run tries 300
derandomised cases; ``pytest -m slow`` runs 100,000.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from onlinetools import add_imu, add_torque, ns

from attitude_predictor.core import online as pr
from attitude_predictor.core.online import OnlinePredictor, PredictorConfig

# A few bodies and settings; propagators are built (and their series compiled) once.
# Short horizons and max_abs_rate 10 rad/s keep the numerical fallback cheap (off the
# spin axis at 100 rad/s it takes ~1 s per 10 s forecast): this fuzzes the input
# handling, not the physics (test_fuzz.py, test_properties.py do that).
_FAST = {"forecast_horizon": 2.0, "forecast_step": 0.1, "max_abs_rate": 10.0}
CONFIGS = [
    PredictorConfig(inertia=(100.0, 150.0, 185.42), spin_axis="z", **_FAST),  # GEOS-1, major
    PredictorConfig(inertia=(100.0, 150.0, 185.42), spin_axis="auto", **_FAST),  # any axis
    PredictorConfig(inertia=(300.0, 320.0, 150.0), spin_axis="z",  # minor axis, no orientation
                    use_orientation=False, forecast_rate=0.0, forecast_horizon=2.0,
                    forecast_step=0.5, history_limit=5, max_commands=4, max_abs_rate=10.0),
    PredictorConfig(inertia=(100.0, 150.0, 185.42), imu_frame_id="imu_link",  # mounted IMU
                    imu_to_body=(0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)),
                    forecast_horizon=1.0, forecast_step=0.25, max_abs_rate=10.0),
]
FRAMES = ["", "base_link", "imu_link", "camera", "inertial"]

_junk = st.one_of(st.none(), st.text(max_size=3), st.booleans(), st.just(object()),
                  st.just({"x": 1.0}), st.just(b"abc"), st.complex_numbers(max_magnitude=2.0),
                  st.integers(-10**400, 10**400))
_number = st.one_of(
    st.floats(-2.0, 2.0),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 5e-324, 1e-300, 1e300, 9.99, 10.01, 1e4, math.nan, math.inf,
                     -math.inf]),
    st.integers(-3, 3),
)


def _vector(n: int) -> st.SearchStrategy[Any]:
    return st.one_of(
        st.lists(st.floats(-1.5, 1.5), min_size=n, max_size=n),  # plausible
        st.lists(_number, min_size=n, max_size=n),
        st.lists(_number, max_size=n + 2),  # wrong lengths
        st.lists(st.one_of(_number, _junk), min_size=n, max_size=n),
        st.lists(st.lists(_number, max_size=3), max_size=3),  # nested, ragged
        st.tuples(*[st.floats(-1.0, 1.0)] * n).map(lambda v: np.array(v, dtype=np.float32)),
        _junk,
    )


# A message has at most one field of junk (picked once: "" = none, three times in
# seven), the others plausible, so that messages reach the state and not only the
# first check (hypothesis' one_of flattens nested one_ofs and weighs their leaves
# alike: junk would win), and a case costs few draws.
_spin = st.tuples(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05),
                  st.floats(0.5, 2.0)).map(list)
_rates = st.one_of(_spin, st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
                   # at rest; around max_abs_rate (10 rad/s here)
                   st.sampled_from([[0.0, 0.0, 0.0], [0.0, 0.0, 15.0], [0.0, 0.0, 9.9],
                                    [0.0, -10.05, 1.0]]))
_unit = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(
    lambda q: sum(v * v for v in q) > 1e-3).map(
    lambda q: [v / math.sqrt(sum(u * u for u in q)) for v in q])
_orientation = st.one_of(st.none(), _unit, _unit.map(lambda q: [2.0 * v for v in q]),
                         st.sampled_from([[0.0] * 4, [0.0, 0.0, 0.0, 1e-7]]))  # zero
_torque_values = st.one_of(st.lists(st.floats(-5.0, 5.0), min_size=3, max_size=3),
                           st.sampled_from([[0.0, 0.0, 2e4], [1e4, 0.0, 0.0]]))  # max_abs_torque
_offset = st.one_of(  # stamp relative to the running clock
    st.floats(-0.05, 0.05), st.floats(-1.5, 1.5), st.sampled_from([0.0, -3.0, 1e4, -1e6]),
)
_stamp_junk = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf]), _junk)
_frames = st.sampled_from(["", "base_link", "", "base_link", "imu_link", "camera"])
_frame_junk = st.one_of(_junk, st.just(["base_link"]), st.text(max_size=4))


_bad_imu_field = st.sampled_from(["", "", "", "stamp", "rates", "orientation", "frame"])
_bad_torque_field = st.sampled_from(["", "", "", "stamp", "torque", "frame"])


@st.composite
def _imu(draw: st.DrawFn) -> dict[str, Any]:
    bad = draw(_bad_imu_field)
    return {"kind": "imu", "advance": draw(st.floats(0.0, 0.2)),
            "offset": draw(_offset),
            "stamp_junk": draw(_stamp_junk) if bad == "stamp" else None,
            "rates": draw(_vector(3) if bad == "rates" else _rates),
            "orientation": draw(_vector(4) if bad == "orientation" else _orientation),
            "orientation_known": draw(st.booleans()),
            "frame_id": draw(_frame_junk if bad == "frame" else _frames)}


@st.composite
def _torque(draw: st.DrawFn) -> dict[str, Any]:
    bad = draw(_bad_torque_field)
    return {"kind": "torque", "advance": draw(st.floats(0.0, 0.2)),
            "offset": draw(st.one_of(_offset, st.floats(0.0, 20.0))),
            "stamp_junk": draw(_stamp_junk) if bad == "stamp" else None,
            "torque": draw(_vector(3) if bad == "torque" else _torque_values),
            "frame_id": draw(_frame_junk if bad == "frame" else _frames)}


_other = st.one_of(
    st.just({"kind": "repeat"}),  # the previous message again: duplicate, identical repeat
    st.fixed_dictionaries({"kind": st.just("lost"),
                           "count": st.one_of(st.integers(-5, 10**6), _junk)}),
    st.fixed_dictionaries({"kind": st.just("now"),
                           "now": st.sampled_from([math.nan, math.inf, -math.inf, None, "1.0",
                                                   b"1", object(), True, 10**400, [1.0],
                                                   complex(1.0, 0.0), 1.5, 2**63])}),
)
_case = st.tuples(st.sampled_from(range(len(CONFIGS))),
                  st.floats(-1e6, 1e9),  # the clock's start (header-stamp seconds)
                  st.lists(st.one_of(_imu(), _imu(), _torque(), _other), min_size=1,
                           max_size=8))


def _check_forecast(f: pr.Forecast | None) -> None:
    if f is None:
        return
    for name in ("times", "quaternion", "omega", "angular_acceleration", "spin_axis",
                 "spin_angle", "spin_rate", "spin_acceleration"):
        assert np.all(np.isfinite(getattr(f, name))), name
    # eps is a validity measure, inf for a body at rest (no spin): never NaN
    assert math.isfinite(f.epoch) and not math.isnan(f.eps) and f.eps >= 0.0
    np.testing.assert_allclose(np.linalg.norm(f.quaternion, axis=1), 1.0, atol=1e-9)


def _check_state(s: pr.State | None) -> None:
    if s is None:
        return
    for a in (s.quaternion, s.omega, s.angular_acceleration):
        assert np.all(np.isfinite(a))
    assert abs(float(np.linalg.norm(s.quaternion)) - 1.0) < 1e-9


def run_case(config_index: int, start: float, ops: list[dict[str, Any]]) -> None:
    p = OnlinePredictor(CONFIGS[config_index])
    now = start
    sent = dict.fromkeys(pr.INPUTS, 0)
    previous: tuple[str, dict[str, Any]] | None = None
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy RuntimeWarning / ComplexWarning either
        for op in ops:
            kind = op["kind"]
            if kind == "lost":
                before = p.counters().lost_qos
                p.note_lost(op["count"])
                assert p.counters().lost_qos >= before
                continue
            if kind == "now":  # the one documented exception: a caller's bad now
                with pytest.raises(ValueError, match="now_ns must be an integer"):
                    p.add_imu(pr.ImuMeasurement(stamp_ns=ns(now), rates=[0.0, 0.0, 1.0]),
                              now_ns=op["now"])
                continue
            if kind == "repeat":
                if previous is None:
                    continue
                kind, kwargs = previous
            else:
                now += op["advance"]
                stamp = now + op["offset"] if op["stamp_junk"] is None else op["stamp_junk"]
                if kind == "imu":
                    kwargs = {"stamp": stamp, "rates": op["rates"],
                              "orientation": op["orientation"],
                              "orientation_known": op["orientation_known"],
                              "frame_id": op["frame_id"], "now": now}
                else:
                    kwargs = {"stamp": stamp, "torque": op["torque"],
                              "frame_id": op["frame_id"], "now": now}
                previous = (kind, kwargs)
            if kind == "imu":
                out = add_imu(p, **kwargs)
                sent[pr.IMU] += 1
            else:
                out = add_torque(p, **kwargs)
                sent[pr.TORQUE] += 1
            assert isinstance(out, pr.Outcome)
            assert out.accepted == (out.reason is None)
            assert out.reason is None or out.reason in pr.REASONS
            if out.accepted and kind == "imu":
                assert p.epoch is not None and math.isfinite(p.epoch)
            _check_state(p.epoch_state())
            if out.forecast_due:
                _check_forecast(p.forecast())
            _check_state(p.state_at(now))
    counters = p.counters()
    for name in pr.INPUTS:
        assert counters.inputs[name].count == sent[name], name  # each counted exactly once
    assert counters.lost >= 0 and counters.dropouts >= 0
    _check_forecast(p.forecast())


_SETTINGS: dict[str, Any] = {
    "deadline": None,
    "suppress_health_check": [HealthCheck.too_slow, HealthCheck.filter_too_much,
                              HealthCheck.data_too_large],
}


@settings(max_examples=300, derandomize=True, **_SETTINGS)
@given(_case)
def test_fuzz_predictor_inputs(case: tuple[int, float, list[dict[str, Any]]]) -> None:
    run_case(*case)


@pytest.mark.slow
@pytest.mark.timeout(7200)  # ~15 ms a case: 25 min on a free core, more when shared
@settings(max_examples=100_000, **_SETTINGS)
@given(_case)
def test_fuzz_predictor_inputs_100k(case: tuple[int, float, list[dict[str, Any]]]) -> None:
    run_case(*case)
