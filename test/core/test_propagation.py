"""propagate(): the public API, frames, schedules, chaining, validity and errors."""

from __future__ import annotations

import itertools
import math
import pickle

import numpy as np
import pytest

import attitude_predictor as ap
from attitude_predictor.core import budget as work
from attitude_predictor.core.quaternion import (
    QuaternionError,
    angle_between,
    normalize,
    to_matrix,
)
from attitude_predictor.core.reference import StepBudgetExceeded
from attitude_predictor.core.rigid_body import InertiaError, IntermediateAxisSpinError

INERTIA = (100.0, 120.0, 150.0)
W0 = np.array([0.02, -0.01, 1.0])  # eps ~ 0.022 (the check case of docs/derivation.md)
TORQUE = np.array([0.1, -0.05, 0.02])
PERIOD = 2 * math.pi / math.sqrt(0.3 * 50 / 120)  # one nutation period, 17.77 s (K = sqrt(kx ky))
Q0 = normalize([0.2, -0.1, 0.4, 0.85])


def _pair(inertia, w0, q0, torque, t, **kw):  # type: ignore[no-untyped-def]
    pert = ap.propagate(inertia, w0, q0, torque, t, **kw)
    truth = ap.propagate(inertia, w0, q0, torque, t, method="numerical")
    return pert, truth


def test_result_fields_and_shapes() -> None:
    t = np.linspace(0.0, PERIOD, 23)
    r = ap.propagate(INERTIA, W0, Q0, TORQUE, t)
    assert r.times.shape == (23,) and r.omega.shape == (23, 3) and r.quaternion.shape == (23, 4)
    assert r.spin_rate.shape == r.spin_angle.shape == (23,)
    assert r.angular_acceleration.shape == (23, 3)
    np.testing.assert_allclose(np.linalg.norm(r.quaternion, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(r.omega[0], W0, atol=1e-15)
    np.testing.assert_allclose(r.quaternion[0], Q0, atol=1e-15)
    assert r.method_used == "perturbation" and r.valid
    assert 0.02 < r.eps < 0.04
    assert isinstance(r.eps, float)


def test_angular_acceleration_is_eulers_equation() -> None:
    t = np.linspace(0.0, 3.0, 301)
    r = ap.propagate(INERTIA, W0, Q0, TORQUE, t)
    # central differences of the rates: error O(h^2 w''') ~ 1e-7 at h = 0.01 s
    numeric = (r.omega[2:] - r.omega[:-2]) / (t[2:] - t[:-2])[:, None]
    np.testing.assert_allclose(r.angular_acceleration[1:-1], numeric, atol=1e-6)


def test_spin_angle_is_integral_of_spin_rate() -> None:
    t = np.linspace(0.0, PERIOD, 2001)
    pert, truth = _pair(INERTIA, W0, Q0, TORQUE, t)
    np.testing.assert_allclose(pert.spin_angle, truth.spin_angle, atol=1e-5)  # tau error ~ eps^3
    trapezoid = np.concatenate([[0.0], np.cumsum(np.diff(t) * 0.5 * (
        truth.spin_rate[1:] + truth.spin_rate[:-1]))])
    np.testing.assert_allclose(truth.spin_angle, trapezoid, atol=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_non_principal_body_frame(seed: int) -> None:
    """A rotated inertia tensor: the answer must be the rotated answer."""
    rng = np.random.default_rng(seed)
    rot_q = normalize(rng.normal(size=4))
    c = to_matrix(rot_q)  # body <- principal
    tensor = c @ np.diag(INERTIA) @ c.T
    t = np.linspace(0.0, PERIOD, 41)
    principal = ap.propagate(INERTIA, W0, Q0, TORQUE, t)
    from attitude_predictor.core.quaternion import conjugate, multiply
    q0_body = multiply(Q0, conjugate(rot_q))  # same inertial attitude of the principal axes
    rotated = ap.propagate(tensor, c @ W0, q0_body, c @ TORQUE, t)
    np.testing.assert_allclose(rotated.omega, principal.omega @ c.T, atol=1e-12)
    np.testing.assert_allclose(angle_between(multiply(rotated.quaternion, rot_q),
                                             principal.quaternion), 0.0, atol=1e-10)
    truth = ap.propagate(tensor, c @ W0, q0_body, c @ TORQUE, t, method="numerical")
    assert np.max(np.abs(rotated.omega - truth.omega)) < 1e-6
    assert np.max(angle_between(truth.quaternion, rotated.quaternion)) < 1e-2


@pytest.mark.parametrize("inertia", [INERTIA, (150.0, 170.0, 100.0)])
def test_negative_spin(inertia: tuple[float, float, float]) -> None:
    w0 = np.array([0.02, -0.01, -1.0])
    t = np.linspace(0.0, PERIOD, 41)
    pert, truth = _pair(inertia, w0, Q0, TORQUE, t)
    assert pert.method_used == "perturbation"
    assert np.max(np.abs(pert.omega - truth.omega)) < 1e-6
    assert np.max(angle_between(truth.quaternion, pert.quaternion)) < 1e-2
    assert pert.spin_rate[0] == pytest.approx(1.0)  # the spin axis points along the spin
    np.testing.assert_allclose(pert.spin_axis, [0, 0, -1], atol=1e-12)


def test_named_spin_axis_and_axis_order() -> None:
    """Spin about body x of a body whose x is the major axis: frame mapping stays hidden."""
    inertia = (150.0, 100.0, 120.0)
    w0 = np.array([1.0, 0.02, -0.01])
    torque = np.array([0.02, 0.1, -0.05])
    t = np.linspace(0.0, PERIOD, 41)
    for spin_axis in ("x", None):
        pert, truth = _pair(inertia, w0, Q0, torque, t, spin_axis=spin_axis)
        assert np.max(np.abs(pert.omega - truth.omega)) < 1e-6
        assert np.max(angle_between(truth.quaternion, pert.quaternion)) < 1e-2
        np.testing.assert_allclose(np.abs(pert.spin_axis), [1, 0, 0], atol=1e-12)


def test_integer_inertia_and_lists_accepted() -> None:
    r = ap.propagate([100, 120, 150], [0, 0, 1], [0, 0, 0, 1], [0, 0, 0], [0, 1, 2])
    assert r.valid and r.omega.shape == (3, 3)


def test_times_not_starting_at_zero() -> None:
    t_full = np.linspace(0.0, PERIOD, 41)
    full = ap.propagate(INERTIA, W0, Q0, TORQUE, t_full)
    late = ap.propagate(INERTIA, W0, Q0, TORQUE, t_full[20:])
    np.testing.assert_allclose(late.omega, full.omega[20:], atol=1e-13)
    np.testing.assert_allclose(late.quaternion, full.quaternion[20:], atol=1e-13)


def test_repeated_times_allowed() -> None:
    r = ap.propagate(INERTIA, W0, Q0, TORQUE, [0.0, 1.0, 1.0, 2.0])
    np.testing.assert_array_equal(r.omega[1], r.omega[2])


def test_torque_schedule_pulses() -> None:
    """Pulsed thrust: propagated segment by segment, restarting at each switch."""
    schedule = [(1.0, (0.3, -0.2, 0.0)), (3.0, (0.0, 0.0, 0.0)), (6.0, (-0.1, 0.2, 0.05))]
    t = np.linspace(0.0, 2 * PERIOD, 201)
    pert, truth = _pair(INERTIA, W0, Q0, schedule, t)
    switches = {s.start for s in pert.segments}
    assert {1.0, 3.0, 6.0} <= switches
    assert np.max(np.abs(pert.omega - truth.omega)) < 1e-6
    assert np.max(angle_between(truth.quaternion, pert.quaternion)) < 2e-2  # two periods
    # zero before the first entry: the first second is torque-free
    free = ap.propagate(INERTIA, W0, Q0, (0, 0, 0), t[t <= 1.0])
    np.testing.assert_allclose(pert.omega[t <= 1.0], free.omega, atol=1e-14)


@pytest.mark.parametrize("start", [0.0, 0, -2.5])
def test_a_schedule_of_one_entry_is_its_constant_torque(start: float) -> None:
    """A schedule of one entry from t <= 0 is the constant torque from 0 on: the same
    numbers, field by field, on the first call and on a repeat (the repeat takes the
    one-call path)."""
    propagator = ap.Propagator(INERTIA)
    torque = np.array([0.3, -0.2, 0.05])
    t = np.linspace(0.0, PERIOD, 37)
    for _ in range(2):
        constant = propagator.propagate(W0, Q0, torque, t)
        scheduled = propagator.propagate(W0, Q0, [(start, torque)], t)
        for name in ("omega", "quaternion", "angular_acceleration", "spin_rate", "spin_angle",
                     "rate_error_estimate", "attitude_error_estimate"):
            assert np.array_equal(getattr(scheduled, name), getattr(constant, name)), name
        assert scheduled.segments == constant.segments


def test_a_schedule_entry_after_zero_or_not_finite_is_not_a_constant_torque() -> None:
    """The one-entry shortcut stops at what the schedule means: zero torque before an
    entry after 0; a start that is not finite is refused with the schedule's error."""
    propagator = ap.Propagator(INERTIA)
    torque = np.array([0.3, -0.2, 0.05])
    t = np.linspace(0.0, 2.0, 5)
    propagator.propagate(W0, Q0, torque, t)  # (the one-call path is ready)
    late = propagator.propagate(W0, Q0, [(1.0, torque)], t)
    free = propagator.propagate(W0, Q0, np.zeros(3), t)
    np.testing.assert_allclose(late.omega[:3], free.omega[:3], atol=1e-14)
    assert not np.allclose(late.omega[-1], free.omega[-1], atol=1e-9)
    for start in (-math.inf, math.nan):
        with pytest.raises(ValueError, match="t_start must be finite"):
            propagator.propagate(W0, Q0, [(start, torque)], t)


def test_chaining_over_fifty_nutation_periods() -> None:
    """Rates stay near 1e-6; attitude error grows at most linearly.

    Measured: rate error 1.2e-6, attitude error 3.8e-3 rad per nutation period
    (attitude order 1; the per-restart error accumulates), 5.5e-5 at order 2.
    """
    t = np.linspace(0.0, 50 * PERIOD, 1001)
    truth = ap.propagate(INERTIA, W0, Q0, TORQUE, t, method="numerical")
    per_period = {}
    for order in (1, 2):
        r = ap.propagate(INERTIA, W0, Q0, TORQUE, t, attitude_order=order)
        assert len(r.segments) >= 50
        assert np.max(np.linalg.norm(r.omega - truth.omega, axis=1)) < 3e-6
        err = angle_between(truth.quaternion, r.quaternion)
        first = float(np.max(err[t <= PERIOD]))
        assert np.max(err) <= 50 * first * 1.5  # at most linear growth
        per_period[order] = float(np.max(err)) / 50
    assert per_period[1] < 5e-3
    assert per_period[2] < per_period[1] / 20


@pytest.mark.parametrize("interval", [None, 5.0, math.inf])
def test_rectify_interval(interval: float | None) -> None:
    t = np.linspace(0.0, 1.9 * PERIOD, 81)
    r = ap.propagate(INERTIA, W0, Q0, TORQUE, t, rectify_interval=interval)
    expected = {None: 2, 5.0: math.ceil(1.9 * PERIOD / 5.0), math.inf: 1}[interval]
    assert len(r.segments) == expected


def test_fallback_outside_validity_is_flagged() -> None:
    w0 = np.array([0.4, 0.3, 1.0])  # eps = 0.5
    t = np.linspace(0.0, 10.0, 11)
    pert, truth = _pair(INERTIA, w0, Q0, TORQUE, t)
    assert not pert.valid
    assert pert.method_used == "numerical"
    assert pert.eps > 0.2
    np.testing.assert_allclose(pert.omega, truth.omega, atol=1e-9)


def test_mixed_when_validity_changes() -> None:
    """A strong pulse pushes eps over eps_max; after it the solution is used again."""
    schedule = [(0.0, (0.0, 0.0, 0.0)), (2.0, (30.0, -20.0, 0.0)), (4.0, (0.0, 0.0, 0.0))]
    t = np.linspace(0.0, 8.0, 81)
    pert, truth = _pair(INERTIA, W0, Q0, schedule, t)
    assert pert.method_used == "mixed" and not pert.valid
    assert np.max(np.abs(pert.omega - truth.omega)) < 1e-4


def test_degenerate_inertia_falls_back() -> None:
    """Iz equal to Iy: K = 0, no nutation frequency; the numerical propagator is used."""
    r = ap.propagate((100.0, 150.0, 150.0), W0, Q0, TORQUE, [0.0, 1.0])
    assert r.method_used == "numerical" and not r.valid


def test_intermediate_axis_refused_but_numerical_allowed() -> None:
    w0 = np.array([0.01, 1.0, 0.01])  # y is the intermediate axis of (100, 120, 150)
    with pytest.raises(IntermediateAxisSpinError, match="intermediate"):
        ap.propagate(INERTIA, w0, Q0, TORQUE, [0.0, 1.0])
    r = ap.propagate(INERTIA, w0, Q0, TORQUE, [0.0, 1.0], method="numerical")
    assert r.method_used == "numerical"


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"inertia": (100, 120, -150)}, "positive definite"),
    ({"inertia": (100, 120, 250)}, "triangle inequality"),
    ({"inertia": (100, 120)}, "3 principal moments"),
    ({"inertia": (100, math.nan, 150)}, "finite"),
    ({"omega0": (0, 1)}, "omega0"),
    ({"omega0": (0, math.inf, 1)}, "omega0 must be finite"),
    ({"q0": (0, 0, 0, 0)}, "unit quaternion"),
    ({"q0": (0, 0, 1)}, "4 components"),
    ({"torque": (1, 2)}, "torque"),
    ({"torque": [(2.0, (0, 0, 1)), (1.0, (0, 0, 0))]}, "sorted"),
    ({"torque": [(0.0, (0, 0, math.nan))]}, "finite"),
    ({"times": [1.0, 0.5]}, "non-decreasing"),
    ({"times": [-1.0, 0.5]}, ">= 0"),
    ({"times": []}, "non-empty"),
    ({"method": "rk45"}, "method"),
    ({"rate_order": 3}, "rate_order"),
    ({"attitude_order": -1}, "attitude_order"),
    ({"rate_order": 1.5}, "rate_order"),
    ({"rectify_interval": 0.0}, "rectify_interval"),
    ({"eps_max": -0.1}, "eps_max"),
    ({"spin_axis": "w"}, "spin_axis"),
])
def test_bad_inputs_raise_clear_errors(kwargs: dict[str, object], match: str) -> None:
    args: dict[str, object] = {"inertia": INERTIA, "omega0": W0, "q0": Q0, "torque": TORQUE,
                               "times": [0.0, 1.0]}
    args.update(kwargs)
    positional = [args.pop(k) for k in ("inertia", "omega0", "q0", "torque", "times")]
    with pytest.raises(ValueError, match=match):
        ap.propagate(*positional, **args)  # type: ignore[arg-type]


def test_error_classes_are_value_errors() -> None:
    assert issubclass(InertiaError, ValueError)
    assert issubclass(QuaternionError, ValueError)
    assert issubclass(IntermediateAxisSpinError, ValueError)


# --- input errors name the argument; work is estimated before it is done ----------------------

_I, _W, _Q, _T = (100, 120, 150), (0.02, -0.01, 1.0), (0, 0, 0, 1), (0.1, -0.05, 0.02)


@pytest.mark.parametrize(("change", "match"), [
    ({"q0": [[0, 0, 0, 1]]}, "q0 must be one quaternion of 4"),
    ({"times": None}, "times must be numbers"),
    ({"torque": [("1", (0, 0, 0))]}, "t_start a number"),
    ({"torque": [(True, (0, 0, 0))]}, "t_start a number"),
    ({"torque": [(0.0, (0, 0, 0)), (np.bool_(True), (1, 0, 0))]}, "entry 1"),
])
def test_input_errors_name_the_argument(change: dict[str, object], match: str) -> None:
    args: dict[str, object] = {"inertia": _I, "omega0": _W, "q0": _Q, "torque": _T,
                               "times": [0.0, 1.0]}
    args.update(change)
    with pytest.raises(ValueError, match=match):
        ap.propagate(**args)  # type: ignore[arg-type]


@pytest.mark.parametrize(("change", "error"), [
    ({"times": np.linspace(0, 20, 5), "rectify_interval": 1e-6}, "segments"),
    ({"times": [1e12]}, "segments"),
    ({"times": np.linspace(0, 1e6, 5)}, "segments"),
    ({"omega0": (0, 0, 1e200)}, "segments"),
    ({"torque": (1e10, 0, 0)}, "steps"),
    ({"inertia": (1e-10, 1.2e-10, 1.5e-10)}, "segments"),
    ({"torque": (1e10, 0, 0), "method": "numerical"}, "steps"),
])
def test_work_beyond_the_budget_fails_fast(change: dict[str, object], error: str) -> None:
    """Each of these ran for minutes before a counter tripped. Now the segment count is
    estimated from the schedule (nutation periods at the spin rate the axial torque
    gives) and the numerical steps from a probe over the first 1/1000 of the span,
    before the work: refused at once (asserted by the error's wording, not a clock)."""
    args: dict[str, object] = {"inertia": _I, "omega0": _W, "q0": _Q, "torque": _T,
                               "times": np.linspace(0, 10, 5)}
    args.update(change)
    with pytest.raises((work.SegmentBudgetExceeded, StepBudgetExceeded), match=error) as info:
        ap.propagate(**args)  # type: ignore[arg-type]
    assert "would need" in str(info.value)


def test_segment_estimate_matches_the_count() -> None:
    """The estimate is what the chain does (within 5 %): 937 segments over 1e4 s."""
    t = np.linspace(0, 1e4, 5)
    r = ap.propagate(_I, _W, _Q, _T, t)
    estimate = work.estimate_segments(spin=1.0, big_k=math.sqrt(30 / 100 * 50 / 120), iz=150,
                                      schedule=[(0.0, np.array(_T))], t_end=1e4,
                                      rectify_interval=None)
    assert abs(estimate - len(r.segments)) <= 0.05 * len(r.segments)


def test_the_frames_matrices_are_row_major() -> None:
    """The frame's matrices are C-contiguous, as the compiled kernels take them (another
    layout is another specialisation, and a matrix product in another order)."""
    propagator = ap.Propagator(INERTIA)
    for w0 in (W0, -W0, np.array([1.0, 0.01, -0.02])):
        entry = propagator._frame(np.asarray(w0, dtype=np.float64))
        assert entry.to_paper.flags.c_contiguous and entry.packed.flags.c_contiguous


def test_segment_log_reads_as_the_tuple_of_its_reports() -> None:
    """A one-call propagation's segments are made from its log when read: the same
    reports the general path builds (test_forecast_path), and every sequence operation
    a tuple of them has."""
    from attitude_predictor.core.propagation import SegmentLog, SegmentReport

    r = ap.propagate(INERTIA, W0, Q0, TORQUE, np.linspace(0.0, 12 * PERIOD, 7))
    segments = r.segments
    assert isinstance(segments, SegmentLog) and len(segments) >= 12
    reports = tuple(segments)
    assert all(isinstance(s, SegmentReport) and s.method == "perturbation" for s in reports)
    assert reports[0].start == 0.0 and reports[-1].end == pytest.approx(12 * PERIOD)
    assert all(a.end == b.start for a, b in itertools.pairwise(reports))
    assert segments == reports and reports == tuple(segments) and segments == SegmentLog(
        segments._log.copy())
    assert segments != reports[1:] and segments != list(reports)
    assert segments[1] is reports[1] and segments[-2:] == reports[-2:]
    assert hash(segments) == hash(reports) and repr(segments) == repr(reports)
    assert segments + reports[:1] == reports + reports[:1]
    assert segments.index(reports[3]) == 3 and segments.count(reports[0]) == 1
    assert r.eps == max(s.eps for s in reports)
    assert segments._log.base is None  # its own rows, not the call's whole log buffer
    again = pickle.loads(pickle.dumps(r))  # (results go to other processes: Dask)
    assert again.segments == reports


def test_a_strided_vector_takes_the_kernels_one_specialisation() -> None:
    """A rate or torque that is a column of a matrix (not contiguous) is taken as its
    contiguous copy: the same numbers, and no second specialisation of the one-call
    kernel (each is compiled or loaded from the cache once, about 55 ms at start-up)."""
    from attitude_predictor.core.series import chain

    columns = np.column_stack([W0, TORQUE])
    assert not columns[:, 0].flags.c_contiguous
    t = np.linspace(0.0, PERIOD, 9)
    strided = ap.propagate(INERTIA, columns[:, 0], Q0, columns[:, 1], t)
    plain = ap.propagate(INERTIA, W0, Q0, TORQUE, t)
    np.testing.assert_array_equal(strided.quaternion, plain.quaternion)
    np.testing.assert_array_equal(strided.omega, plain.omega)
    for kernel in (chain.forecast, chain.checked_forecast):
        assert all(arg.layout == "C" for sig in kernel.signatures for arg in sig
                   if hasattr(arg, "layout")), kernel.signatures
