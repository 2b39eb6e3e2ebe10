"""Fuzzing of propagate()'s argument handling (hypothesis).

Any input must give either a result whose arrays are all finite with unit
quaternions, or one of the documented exceptions: ValueError (and its subclasses
InertiaError, QuaternionError, IntermediateAxisSpinError) or StepBudgetExceeded.
The default run tries 300 cases; `pytest -m slow` runs 100,000.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import attitude_predictor as ap
from attitude_predictor.core.reference import StepBudgetExceeded

_numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-1e3, 1e3),
    st.integers(-10**6, 10**6),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300, math.nan, math.inf]),
)
_junk = st.one_of(st.none(), st.text(max_size=3), st.booleans(), st.just(object()),
                  st.just({"a": 1}), st.just(b"xyz"))


def _vectors(n: int) -> st.SearchStrategy[object]:
    return st.one_of(
        st.lists(_numbers, min_size=n, max_size=n),
        st.lists(st.floats(-2.0, 2.0), min_size=n, max_size=n),
        st.lists(_numbers, max_size=n + 2),
        st.lists(st.lists(_numbers, max_size=3), max_size=3),
        _junk,
        _numbers,
    )


_inertia = st.one_of(
    _vectors(3),
    st.lists(st.floats(1.0, 300.0), min_size=3, max_size=3),
    st.lists(st.lists(st.floats(-50.0, 300.0), min_size=3, max_size=3), min_size=3,
             max_size=3),
)
_schedule = st.one_of(
    _vectors(3),
    st.lists(st.tuples(_numbers, _vectors(3)), max_size=4),
    st.lists(st.tuples(st.floats(-5.0, 30.0), st.lists(st.floats(-5.0, 5.0), min_size=3,
                                                        max_size=3)), max_size=4),
    st.lists(_junk, max_size=2),
)
_times = st.one_of(
    st.lists(st.floats(0.0, 50.0), min_size=1, max_size=6).map(sorted),
    st.lists(_numbers, max_size=4),
    _numbers,
    _junk,
)
_options = st.fixed_dictionaries({}, optional={
    "method": st.one_of(st.sampled_from(["perturbation", "numerical"]), _junk),
    "rate_order": st.one_of(st.integers(-2, 4), _junk, st.floats(0, 3)),
    "attitude_order": st.one_of(st.integers(-2, 4), _junk, st.floats(0, 3)),
    "rectify_interval": st.one_of(st.none(), _numbers),
    "spin_axis": st.one_of(st.sampled_from([None, "auto", "x", "y", "z"]), _junk),
    "eps_max": st.one_of(_numbers, _junk),
})


def _call(inertia: object, omega0: object, q0: object, torque: object, times: object,
          options: dict[str, object]) -> None:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            r = ap.propagate(inertia, omega0, q0, torque, times, **options)  # type: ignore[arg-type]
    except (ValueError, StepBudgetExceeded):
        return
    for name in ("omega", "quaternion", "spin_rate", "spin_angle", "angular_acceleration"):
        assert np.all(np.isfinite(getattr(r, name))), name
    np.testing.assert_allclose(np.linalg.norm(r.quaternion, axis=1), 1.0, atol=1e-12)
    assert r.method_used in ("perturbation", "numerical", "mixed")


_ARGS = (_inertia, _vectors(3), _vectors(4), _schedule, _times, _options)


@settings(max_examples=300, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(*_ARGS)
def test_fuzz_propagate_arguments(inertia: object, omega0: object, q0: object, torque: object,
                                  times: object, options: dict[str, object]) -> None:
    _call(inertia, omega0, q0, torque, times, options)


@pytest.mark.slow
@pytest.mark.timeout(3600)
@settings(max_examples=100_000, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(*_ARGS)
def test_fuzz_propagate_arguments_100k(inertia: object, omega0: object, q0: object,
                                       torque: object, times: object,
                                       options: dict[str, object]) -> None:
    _call(inertia, omega0, q0, torque, times, options)
