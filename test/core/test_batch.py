"""propagate_batch: every sample equals its own propagate(), fallbacks per sample.

Both paths run the same compiled chain on the same numbers (the batch maps frames with
array products instead of vector products), so a sample agrees with its single
propagation to rounding; 1e-12 relative to the magnitude is the contract.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import attitude_predictor as ap

RNG = np.random.default_rng(2126)
TIMES = np.linspace(0.0, 40.0, 31)


def _states(count: int, spin: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    w = np.column_stack([RNG.normal(0.0, 0.02 * spin, count), RNG.normal(0.0, 0.02 * spin, count),
                         spin * RNG.uniform(0.9, 1.1, count)])
    q = RNG.normal(size=(count, 4))
    return w, q / np.linalg.norm(q, axis=1, keepdims=True)


def _assert_samples_equal(batch: ap.BatchResult, inertia: np.ndarray, omega0: np.ndarray,
                          q0: np.ndarray, torque: object, **settings: object) -> None:
    for i in range(len(omega0)):
        single = ap.propagate(inertia[i] if inertia.ndim > 1 and len(inertia) == len(omega0)
                              else inertia, omega0[i], q0[i],
                              torque[i] if isinstance(torque, np.ndarray) and torque.ndim == 2
                              else torque, batch.times, **settings)  # type: ignore[arg-type]
        size = float(np.max(np.abs(single.omega)))
        np.testing.assert_allclose(batch.omega[i], single.omega, rtol=0, atol=1e-12 * size)
        np.testing.assert_allclose(batch.quaternion[i], single.quaternion, rtol=0, atol=1e-12)
        assert single.rate_error_estimate is not None
        assert single.attitude_error_estimate is not None
        np.testing.assert_allclose(batch.rate_error_estimate[i], single.rate_error_estimate,
                                   rtol=1e-12, atol=1e-15 * size)
        np.testing.assert_allclose(batch.attitude_error_estimate[i],
                                   single.attitude_error_estimate, rtol=1e-12, atol=1e-15)
        assert batch.eps[i] == pytest.approx(single.eps, rel=1e-12)
        assert batch.valid[i] == single.valid
        assert batch.method_used[i] == single.method_used


def test_shared_body_and_torque() -> None:
    w, q = _states(40)
    w[::7] *= -1.0  # both spin signs
    torque = np.array([0.1, -0.05, 0.02])
    batch = ap.propagate_batch((100.0, 120.0, 150.0), w, q, torque, TIMES)
    assert batch.omega.shape == (40, 31, 3) and batch.quaternion.shape == (40, 31, 4)
    assert batch.eps.shape == batch.valid.shape == batch.method_used.shape == (40,)
    assert batch.rate_error_estimate.shape == batch.attitude_error_estimate.shape == (40, 31)
    _assert_samples_equal(batch, np.array([100.0, 120.0, 150.0]), w, q, torque)


def test_per_sample_inertia_torque_and_both_axes() -> None:
    count = 24
    w, q = _states(count)
    inertia = np.column_stack([RNG.uniform(90, 110, count), RNG.uniform(115, 125, count),
                               RNG.uniform(140, 160, count)])
    inertia[1::2] = inertia[1::2][:, ::-1] * [1.0, 1.0, 0.6]  # minor-axis spinners (z least)
    torque = RNG.normal(size=(count, 3)) * 0.05
    batch = ap.propagate_batch(inertia, w, q, torque, TIMES, attitude_order=1)
    _assert_samples_equal(batch, inertia, w, q, torque, attitude_order=1)


def test_shared_schedule_and_fallback_per_sample() -> None:
    w, q = _states(6)
    w[2] = (0.5, 0.4, 1.0)  # eps far above eps_max: integrated numerically
    schedule = [(0.0, (0.1, 0.0, 0.0)), (12.5, (0.0, 0.05, 0.02)), (30.0, (0.0, 0.0, 0.0))]
    inertia = np.array([[100.0, 2.0, 0.0], [2.0, 120.0, 0.0], [0.0, 0.0, 150.0]])
    batch = ap.propagate_batch(inertia, w, q, schedule, TIMES)
    assert not batch.valid[2] and batch.method_used[2] != "perturbation"
    assert batch.valid[[0, 1, 3, 4, 5]].all()
    _assert_samples_equal(batch, inertia, w, q, schedule)


def test_numerical_method_and_shared_q0() -> None:
    w, _ = _states(3)
    batch = ap.propagate_batch((100.0, 120.0, 150.0), w, (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0),
                               TIMES[:5], method="numerical")
    assert list(batch.method_used) == ["numerical"] * 3
    q = np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))
    _assert_samples_equal(batch, np.array([100.0, 120.0, 150.0]), w, q, (0.0, 0.0, 0.0),
                          method="numerical")


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"omega0": np.zeros((2, 2))}, "omega0 must have shape"),
    ({"q0": np.ones((2, 4))}, "q0 must be unit quaternions.*sample 0"),
    ({"inertia": np.ones((3, 3, 3))}, "inertia must have shape"),
    ({"times": [1.0, 0.5]}, "non-decreasing"),
    ({"omega0": [[0.0, 0.0, 1.0], [0.0, math.nan, 1.0]]}, "omega0 must be finite; sample 1"),
    ({"order": 3}, "unknown setting"),
])
def test_bad_input_names_the_argument(kwargs: dict[str, object], match: str) -> None:
    args: dict[str, object] = {"inertia": (100.0, 120.0, 150.0),
                               "omega0": [[0.0, 0.0, 1.0], [0.01, 0.0, 1.0]],
                               "q0": (0.0, 0.0, 0.0, 1.0), "torque": (0.0, 0.0, 0.0),
                               "times": [0.0, 1.0]}
    settings = {k: v for k, v in kwargs.items() if k not in args}
    args.update({k: v for k, v in kwargs.items() if k in args})
    with pytest.raises(ValueError, match=match):
        ap.propagate_batch(args.pop("inertia"), args.pop("omega0"), args.pop("q0"),  # type: ignore[arg-type]
                           args.pop("torque"), args.pop("times"), **settings)  # type: ignore[arg-type]


def test_without_the_error_estimate() -> None:
    """error_estimate=False: the same states as with it (the estimate does not feed back),
    estimate arrays NaN; a fallback sample too."""
    w, q = _states(12)
    w[3] = (0.5, 0.4, 1.0)  # eps > eps_max: numerical fallback
    inertia = np.array([100.0, 120.0, 150.0])
    torque = np.array([0.1, -0.05, 0.02])
    with_estimate = ap.propagate_batch(inertia, w, q, torque, TIMES)
    bare = ap.propagate_batch(inertia, w, q, torque, TIMES, error_estimate=False)
    np.testing.assert_array_equal(bare.omega, with_estimate.omega)
    np.testing.assert_array_equal(bare.quaternion, with_estimate.quaternion)
    np.testing.assert_array_equal(bare.method_used, with_estimate.method_used)
    assert bare.method_used[3] == "numerical" and bare.method_used[0] == "perturbation"
    assert np.all(np.isnan(bare.rate_error_estimate))
    assert np.all(np.isnan(bare.attitude_error_estimate))
    per_body = ap.propagate_batch(np.tile(inertia, (12, 1)), w, q, torque, TIMES,
                                  error_estimate=False)
    np.testing.assert_array_equal(per_body.omega, bare.omega)


def test_per_sample_tensors_near_resonance_near_disc_and_named_spin_axis() -> None:
    """Every sample its own rotated tensor (the set-up of all bodies at once: batched eigh,
    frames, one tape replay per structure), including a body near K = 1/2, a near-disc and
    minor-axis spinners, the spin axis named, both spin signs."""
    moments = [(100.0, 100.1, 150.05), (100.0, 150.0, 249.95), (90.0, 120.0, 60.0),
               (80.0, 110.0, 150.0), (95.0, 118.0, 70.0), (100.0, 120.0, 150.0)]
    tensors = []
    for m in moments:
        small = RNG.normal(0.0, 0.05, 2)  # a small rotation keeps "z" the spin axis
        c, s = math.cos(small[0]), math.sin(small[0])
        rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        c, s = math.cos(small[1]), math.sin(small[1])
        rotation = rotation @ np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
        tensors.append(rotation @ np.diag(m) @ rotation.T)
    inertia = np.array(tensors)
    w, q = _states(len(moments))
    w[1] *= -1.0
    torque = np.array([0.05, -0.02, 0.01])
    batch = ap.propagate_batch(inertia, w, q, torque, TIMES, spin_axis="z")
    assert batch.valid.all()
    _assert_samples_equal(batch, inertia, w, q, torque, spin_axis="z")


def test_a_schedule_per_sample() -> None:
    """propagate_batch_schedules: each sample its own schedule (different start times,
    lengths and torques, one a constant torque), each equal to its own propagate()."""
    from attitude_predictor.core.batch import propagate_batch_schedules

    w, q = _states(5)
    schedules: list[object] = [
        [(0.0, (0.1, 0.0, 0.0)), (12.5, (0.0, 0.05, 0.02)), (30.0, (0.0, 0.0, 0.0))],
        [(3.0, (0.0, -0.1, 0.01))],
        (0.02, 0.03, -0.01),
        [(0.0, (0.05, 0.0, 0.0)), (17.25, (0.0, 0.0, 0.0))],
        [(-1.0, (0.0, 0.02, 0.0)), (5.0, (0.1, 0.0, 0.0)), (9.0, (0.0, 0.0, 0.03)),
         (41.0, (1.0, 1.0, 1.0))],  # the last piece starts after the last time
    ]
    inertia = np.array([[100.0, 2.0, 0.0], [2.0, 120.0, 0.0], [0.0, 0.0, 150.0]])
    batch = propagate_batch_schedules(inertia, w, q, schedules, TIMES)  # type: ignore[arg-type]
    for i, schedule in enumerate(schedules):
        _assert_samples_equal(_sample(batch, i), inertia, w[i: i + 1], q[i: i + 1], schedule)


def _sample(batch: ap.BatchResult, i: int) -> ap.BatchResult:
    import dataclasses

    return ap.BatchResult(batch.times, *(getattr(batch, f.name)[i: i + 1]
                                         for f in dataclasses.fields(batch) if f.name != "times"))


def test_dense_grid_where_the_estimate_is_interpolated() -> None:
    """201 points over 40 s (0.2 s apart, closer than the companion chain's points): the
    estimate between those points is interpolated, in the batch as in propagate()."""
    w, q = _states(12)
    torque = np.array([0.1, -0.05, 0.02])
    t = np.linspace(0.0, 40.0, 201)
    batch = ap.propagate_batch((100.0, 120.0, 150.0), w, q, torque, t)
    _assert_samples_equal(batch, np.array([100.0, 120.0, 150.0]), w, q, torque)


def test_shared_tables_give_what_each_sample_makes_itself(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # the batch makes the contracted tables once per (body, torque) and its samples share
    # them; with sharing off each sample makes its own: the same numbers, bit for bit
    from attitude_predictor.core import batch as batch_module

    w, q = _states(24)
    w[::5] *= -1.0  # two paper frames: two paper-frame torques
    inertia = np.array([[100.0, 120.0, 150.0], [150.0, 170.0, 100.0]])[np.arange(24) % 2]
    torque = np.array([0.1, -0.05, 0.02])
    made = batch_module._shared_tables
    counts: list[int] = []

    def counted(*args: object) -> object:
        tables, table_of = made(*args)  # type: ignore[arg-type]
        counts.append(int(np.count_nonzero(table_of >= 0)))
        return tables, table_of

    monkeypatch.setattr(batch_module, "_shared_tables", counted)
    shared = ap.propagate_batch(inertia, w, q, torque, TIMES)
    assert sum(counts) == 24  # every sample took a shared table
    monkeypatch.setattr(batch_module, "_SAMPLES_PER_TABLE", 10**9)
    counts.clear()
    alone = ap.propagate_batch(inertia, w, q, torque, TIMES)
    assert sum(counts) == 0  # every sample made its own
    for name in ("omega", "quaternion", "rate_error_estimate", "attitude_error_estimate",
                 "eps"):
        assert np.array_equal(getattr(shared, name), getattr(alone, name)), name
    tables, table_of = made(
        np.array([[[0.1, 0.0, 0.0]]] * 8), np.zeros(8, dtype=np.int64),
        *(_plan_arguments()))
    assert tables.shape[0] == 1 and np.all(table_of == 0)


def _plan_arguments() -> tuple[object, ...]:
    from attitude_predictor.core.propagation import Propagator

    p = Propagator((100.0, 120.0, 150.0))
    entry = p._frame(np.array([0.0, 0.0, 1.0]))
    low, high = entry.compiled, p._higher_of(entry)
    assert low is not None and high is not None
    return (low.plan.ints, low.plan.floats[None], low.plan.values[None], high.plan.ints,
            high.plan.values[None], True)
