"""The one-call constant-torque forecast (chain.forecast) against the general path
(Propagator._chain + _result: a compiled call per piece, Python around it)."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

import attitude_predictor as ap
from attitude_predictor.core.propagation import PropagationResult, Propagator
from attitude_predictor.core.series import chain

_Q0 = np.array([0.1, -0.2, 0.3, 0.9]) / np.linalg.norm([0.1, -0.2, 0.3, 0.9])
_FIELDS = ("omega", "quaternion", "angular_acceleration", "spin_rate", "spin_angle",
           "rate_error_estimate", "attitude_error_estimate")


def _general(p: Propagator, w0: np.ndarray, torque: np.ndarray,
             t: np.ndarray) -> PropagationResult:
    entry = p._frame(w0)
    frame = entry.frame
    tp = torque @ frame.matrix
    paper, segments, estimate = p._chain(frame, entry.compiled, w0 @ frame.matrix,
                                         entry.to_paper @ _Q0, [(0.0, tp)], t)
    return p._result(entry, t, paper, np.array([0.0]), tp[None], segments, estimate=estimate)


@pytest.mark.parametrize("inertia, w0", [((100.0, 120.0, 150.0), (0.02, -0.01, 1.0)),
                                         ((150.0, 170.0, 100.0), (0.02, -0.01, 1.0)),
                                         ((100.0, 150.0, 120.0), (0.9, 0.01, -0.02))])
@pytest.mark.parametrize("estimate", [False, True])
@pytest.mark.parametrize("interval", [None, 3.0, math.inf])
def test_one_call_forecast_equals_general_path(inertia: tuple[float, float, float],
                                               w0: tuple[float, float, float], estimate: bool,
                                               interval: float | None) -> None:
    """Same operations in the same order: equal to 1e-12 relative (measured: bit-equal),
    segments and flags identical, every dataclass field set."""
    p = Propagator(inertia, error_estimate=estimate, rectify_interval=interval)
    w, torque = np.array(w0), np.array([0.1, -0.05, 0.02])
    for t in (np.linspace(0.0, 20.0, 100), np.linspace(0.0, 1500.0, 10), np.array([0.0]),
              np.array([0.0, 0.0, 5.0])):
        fast, general = p.propagate(w, _Q0, torque, t), _general(p, w, torque, t)
        assert set(vars(fast)) == {f.name for f in dataclasses.fields(PropagationResult)}
        for name in _FIELDS:
            a, b = getattr(fast, name), getattr(general, name)
            if b is None:
                assert a is None
                continue
            assert a.shape == b.shape and a.flags.c_contiguous == b.flags.c_contiguous
            assert np.max(np.abs(a - b)) <= 1e-12 * max(float(np.max(np.abs(b))), 1e-300)
        assert fast.segments == general.segments
        assert (fast.eps, fast.valid, fast.method_used) == (general.eps, general.valid,
                                                            general.method_used)


def test_outside_validity_takes_the_general_path() -> None:
    """A tumble (eps > eps_max) is integrated numerically as before."""
    result = Propagator((100.0, 120.0, 150.0)).propagate((4.0, 3.0, 10.0), _Q0,
                                                         (0.0, 0.0, 0.0), [0.0, 0.05])
    assert not result.valid and result.method_used == "numerical"


def test_repeat_call_lookup_keeps_the_settings_rules() -> None:
    """propagate() finds a repeat call's propagator by its raw arguments and their types:
    an argument the settings refuse is refused after an equal one they accepted."""
    args = ((100.0, 120.0, 150.0), (0.02, -0.01, 1.0), _Q0, (0.1, -0.05, 0.02), [0.0, 1.0])
    first = ap.propagate(*args, rate_order=1)
    assert np.array_equal(ap.propagate(*args, rate_order=1).omega, first.omega)
    for bad in (True, 1.0):
        with pytest.raises(ValueError, match="rate_order"):
            ap.propagate(*args, rate_order=bad)
    with pytest.raises(ValueError, match="eps_max"):
        ap.propagate(*args, eps_max=float("nan"))


@pytest.mark.parametrize("spin_axis", [None, "z"])
def test_repeat_call_of_plain_arrays_checks_inputs_and_frame(
        spin_axis: str | None, monkeypatch: pytest.MonkeyPatch) -> None:
    """A call of plain float64 arrays after a one-call forecast goes to one compiled call
    that checks the inputs and the frame itself (chain.checked_forecast): it gives what a
    new propagator gives (bit-equal: the same operations) and refuses what it refuses,
    with the same error."""
    inertia = (100.0, 120.0, 150.0)
    w, torque, t = np.array([0.02, -0.01, 1.0]), np.array([0.1, -0.05, 0.02]), \
        np.linspace(0.0, 20.0, 50)
    calls = []
    kernel = chain.checked_forecast

    def counted(*args: object) -> int:
        calls.append(1)
        return int(kernel(*args))

    monkeypatch.setattr(chain, "checked_forecast", counted)
    p = Propagator(inertia, spin_axis=spin_axis)
    p.propagate(w, _Q0, torque, t)
    strided = np.array([[0.02, 0.0], [-0.01, 0.0], [1.0, 0.0]])[:, 0]
    frozen = _Q0.copy()
    frozen.flags.writeable = False
    # the same frame, the spin reversed, another axis (minor), again the first, strided and
    # read-only arrays, a quaternion within the unit tolerance
    for w_new, q_new in ((2.0 * w, _Q0), (-w, _Q0), (np.array([1.0, 0.01, 0.02]), _Q0),
                         (w, _Q0), (strided, frozen), (w, _Q0 * (1.0 + 5e-7))):
        again = p.propagate(w_new, q_new, torque, t)
        fresh = Propagator(inertia, spin_axis=spin_axis).propagate(w_new, q_new, torque, t)
        for name in _FIELDS:
            assert np.array_equal(getattr(again, name), getattr(fresh, name)), name
        assert (again.segments, again.eps, again.method_used) == (fresh.segments, fresh.eps,
                                                                   fresh.method_used)
    nan = math.nan
    bad = [(np.array([nan, 0.0, 1.0]), _Q0, torque, t), (np.array([0.0, math.inf, 1.0]), _Q0,
                                                         torque, t),
           (w, _Q0 * 1.1, torque, t), (w, np.array([nan, 0.0, 0.0, 1.0]), torque, t),
           (w, _Q0, np.array([0.0, nan, 0.0]), t), (w, _Q0, torque, t[::-1].copy()),
           (w, _Q0, torque, t - 1.0), (w, _Q0, torque, np.array([0.0, nan])),
           (w, _Q0, torque, np.array([]))]
    p.propagate(w, _Q0, torque, t)
    for args in bad:
        with pytest.raises(ValueError) as first:
            Propagator(inertia, spin_axis=spin_axis).propagate(*args)
        with pytest.raises(type(first.value), match=f"^{re.escape(str(first.value))}$"):
            p.propagate(*args)
    assert len(calls) >= 10  # the plain repeat calls, strided and read-only arrays not


def test_repeat_call_of_the_same_inertia_object() -> None:
    """propagate() keeps the propagator of its last call for the very same tuple of numbers
    (immutable); a tuple of lists can change between calls and is looked up by value."""
    t = np.linspace(0.0, 10.0, 11)
    w, torque = np.array([0.02, -0.01, 1.0]), np.array([0.1, -0.05, 0.02])
    moments = (100.0, 120.0, 150.0)
    first = ap.propagate(moments, w, _Q0, torque, t)
    assert np.array_equal(ap.propagate(moments, w, _Q0, torque, t).omega, first.omega)
    other = ap.propagate(moments, w, _Q0, torque, t, rate_order=1)
    assert not np.array_equal(other.omega, first.omega)
    with pytest.raises(ValueError, match="rate_order"):
        ap.propagate(moments, w, _Q0, torque, t, rate_order=True)
    rows = ([100.0, 0.0, 0.0], [0.0, 120.0, 0.0], [0.0, 0.0, 150.0])
    assert np.array_equal(ap.propagate(rows, w, _Q0, torque, t).omega, first.omega)
    rows[2][2] = 160.0
    changed = ap.propagate(rows, w, _Q0, torque, t)
    assert np.array_equal(changed.omega,
                          ap.propagate((100.0, 120.0, 160.0), w, _Q0, torque, t).omega)
    assert not np.array_equal(changed.omega, first.omega)


def test_kept_tables_are_each_torques_own() -> None:
    """The one-call path keeps the contracted tables of each torque it met (made by that
    torque's first call): a call with another torque makes and keeps its own, and every
    call gives what a new propagator gives, bit for bit; a torque met again reuses its
    tables."""
    inertia = (100.0, 120.0, 150.0)
    w, t = np.array([0.02, -0.01, 1.0]), np.linspace(0.0, 30.0, 40)
    first, second = np.array([0.1, -0.05, 0.02]), np.array([-0.03, 0.08, -0.01])
    p = Propagator(inertia)
    for torque in (first, second, first, -first, np.zeros(3), second):
        again = p.propagate(w, _Q0, torque, t)
        fresh = Propagator(inertia).propagate(w, _Q0, torque, t)
        for name in _FIELDS:
            assert np.array_equal(getattr(again, name), getattr(fresh, name)), name
    (kept,) = p._tables.values()  # one frame entry
    assert len(kept) == 4  # first, second, -first, zero
    assert all(made[0] == 1 for _, made in kept.values())
