"""(e) Where users feel the speed: a new body, the default forecast, long horizons, the
public batch API, the numerical fallback, against a compiled integrator.

The compiled peer is what a performance-minded user writes: fixed-step fourth-order
Runge-Kutta in numba with a scalar right-hand side (Euler's equations, eq. 2, and
``q' = q (x) w / 2``), the steps landing on the output times (the largest step that
is the output interval divided by an integer and matches the accuracy), the
quaternion renormalised at each output. Matched accuracy: its largest attitude error
over the outputs against the tight DOP853 reference is no larger than the
perturbation solution's; DOP853 (scipy, plain numpy RHS) at the loosest matching rtol
of :data:`common.DOP853_RTOLS`.
"""

from __future__ import annotations

import functools
import math
import os
import statistics
import time
from collections.abc import Callable
from typing import Any

import numba
import numpy as np

from attitude_predictor.bench import common
from attitude_predictor.core import propagation as prop
from attitude_predictor.core.batch import propagate_batch
from attitude_predictor.core.propagation import Propagator, propagate
from attitude_predictor.core.series import chain, evaluation, kernels, rectification, structure

__all__ = ["compiled_rk4", "compiled_rk4_batch", "speed_section"]

FloatArray = common.FloatArray


@numba.njit(cache=True, inline="always")
def _rhs(y: FloatArray, inertia: FloatArray, torque: FloatArray, out: FloatArray) -> None:
    ix, iy, iz = inertia[0], inertia[1], inertia[2]
    wx, wy, wz, qx, qy, qz, qw = y[0], y[1], y[2], y[3], y[4], y[5], y[6]
    out[0] = (torque[0] - (iz - iy) * wy * wz) / ix
    out[1] = (torque[1] - (ix - iz) * wz * wx) / iy
    out[2] = (torque[2] - (iy - ix) * wx * wy) / iz
    out[3] = 0.5 * (qw * wx + qy * wz - qz * wy)
    out[4] = 0.5 * (qw * wy + qz * wx - qx * wz)
    out[5] = 0.5 * (qw * wz + qx * wy - qy * wx)
    out[6] = -0.5 * (qx * wx + qy * wy + qz * wz)


@numba.njit(cache=True)
def _rk4_one(inertia: FloatArray, torque: FloatArray, y0: FloatArray, t: FloatArray,
             substeps: int, out: FloatArray) -> None:
    y = y0.copy()
    k1, k2, k3, k4, tmp = (np.empty(7), np.empty(7), np.empty(7), np.empty(7), np.empty(7))
    out[0] = y
    for n in range(1, t.shape[0]):
        h = (t[n] - t[n - 1]) / substeps
        for _ in range(substeps):
            _rhs(y, inertia, torque, k1)
            for j in range(7):
                tmp[j] = y[j] + 0.5 * h * k1[j]
            _rhs(tmp, inertia, torque, k2)
            for j in range(7):
                tmp[j] = y[j] + 0.5 * h * k2[j]
            _rhs(tmp, inertia, torque, k3)
            for j in range(7):
                tmp[j] = y[j] + h * k3[j]
            _rhs(tmp, inertia, torque, k4)
            for j in range(7):
                y[j] += (h / 6.0) * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        norm = math.sqrt(y[3] ** 2 + y[4] ** 2 + y[5] ** 2 + y[6] ** 2)
        for j in range(3, 7):
            y[j] /= norm
        out[n] = y


@numba.njit(cache=True)
def compiled_rk4(inertia: FloatArray, torque: FloatArray, y0: FloatArray, t: FloatArray,
                 substeps: int) -> FloatArray:
    """States ``(N, 7)`` at ``t`` (``t[0] = 0``), ``substeps`` RK4 steps per interval."""
    out = np.empty((t.shape[0], 7))
    _rk4_one(inertia, torque, y0, t, substeps, out)
    return out


@numba.njit(cache=True, parallel=True)
def compiled_rk4_batch(inertia: FloatArray, torque: FloatArray, y0: FloatArray,
                       t: FloatArray, substeps: int) -> FloatArray:
    """:func:`compiled_rk4` for states ``(M, 7)`` in parallel: ``(M, N, 7)``."""
    out = np.empty((y0.shape[0], t.shape[0], 7))
    for m in numba.prange(y0.shape[0]):
        _rk4_one(inertia, torque, y0[m], t, substeps, out[m])
    return out


@numba.njit(cache=True)
def _rk4_loop(count: int, inertia: FloatArray, torque: FloatArray, y0: FloatArray,
              t: FloatArray, substeps: int, out: FloatArray) -> None:
    """:func:`compiled_rk4` ``count`` times into ``out``, in machine code."""
    for _ in range(count):
        _rk4_one(inertia, torque, y0, t, substeps, out)


@numba.njit(cache=True)
def _checked_loop(count: int, t: FloatArray, omega0: FloatArray, q0: FloatArray,
                  torque: FloatArray, inputs: FloatArray, ints: Any, floats: FloatArray,
                  values: Any, h_ints: Any, h_floats: FloatArray, h_values: Any,
                  frame: FloatArray, tables: Any, made: Any, block: FloatArray,
                  log: FloatArray, progress: FloatArray) -> int:
    """:func:`chain.checked_forecast` ``count`` times with a propagator's own arguments
    (:func:`_propagator_call`), in machine code."""
    done = 0
    for _ in range(count):
        done += chain.checked_forecast(t, omega0, q0, torque, inputs, ints, floats, values,
                                       h_ints, h_floats, h_values, frame, tables, made,
                                       block, log, progress)
    return done


def _propagator_call(case: common.Case, t: FloatArray, *, estimate: bool
                     ) -> Callable[[int], object]:
    """The one compiled call of ``Propagator(case.inertia, error_estimate=estimate)
    .propagate`` at ``t`` as a compiled loop of ``count`` calls: the arguments and the
    torque's contracted tables the propagator made and keeps (its private state, read
    here only), so the loop runs exactly what a propagation runs, without Python."""
    w0, q0, torque = np.array(case.omega0), np.array(case.q0), np.array(case.torque)
    propagator = Propagator(case.inertia, error_estimate=estimate)
    segments = len(propagator.propagate(w0, q0, torque, t).segments)
    entry = propagator._recent
    assert entry is not None
    arguments = propagator._arguments[id(entry)]
    tables = propagator._tables[id(entry)][torque.tobytes()]
    block = np.empty(chain.BLOCK_COLUMNS * len(t))
    log, progress = np.empty((segments + 1, 4)), np.empty(chain.PROGRESS_SIZE)
    loop: Callable[..., int] = _checked_loop
    return lambda n: loop(n, t, w0, q0, torque, *arguments, *tables, block, log, progress)


@numba.njit(cache=True)
def _contracted_loop(count: int, omega: FloatArray, quaternion: FloatArray,
                     torque: FloatArray, ints: Any, floats: FloatArray, tables: Any,
                     rows: Any, finite: Any) -> None:
    """:func:`rectification.rectify_contracted` of one state through a piece's tables
    ``count`` times, in machine code."""
    scratch = np.empty(rectification.rectify_scratch_size(ints), dtype=np.complex128)
    for _ in range(count):
        rectification.rectify_contracted(omega, quaternion, torque, ints, floats, tables,
                                         rows, finite, scratch)


@numba.njit(cache=True)
def _validity_loop(count: int, rows: Any, floats: FloatArray, samples: int) -> float:
    """The validity measure of eq. (17) of one segment on a whole period's grid (as
    :func:`chain.run` has it) ``count`` times, in machine code."""
    er, ei, values = np.empty(samples), np.empty(samples), np.empty(samples)
    kernels.transverse_grid(2.0 * math.pi, samples, floats, er, ei)
    largest = 0.0
    for _ in range(count):
        largest += kernels.largest_transverse(rows, 0, floats, er, ei, values, samples)
    return largest


@numba.njit(cache=True)
def _end_point_loop(count: int, time_s: float, rows: Any, ints: Any, floats: FloatArray,
                    out: FloatArray) -> None:
    """:func:`evaluation.evaluate_point` (a chained segment's end) ``count`` times."""
    work = np.empty(evaluation.point_work_size(ints))
    for _ in range(count):
        evaluation.evaluate_point(time_s, 0.0, 0.0, floats[0], rows[0], ints, floats, out,
                                  work)


def _paper_inputs(case: common.Case) -> tuple[Propagator, Any, FloatArray, FloatArray,
                                                FloatArray]:
    """The bare propagator of a case, its series plan, and the initial rates, quaternion
    and torque in its paper frame as ``(1, 3)``, ``(1, 4)``, ``(1, 3)`` rows (what the
    kernels take)."""
    w0, q0, torque = np.array(case.omega0), np.array(case.q0), np.array(case.torque)
    bare = Propagator(case.inertia, error_estimate=False)
    frame = bare.frame_for(w0)
    compiled = bare.compiled(frame)
    assert compiled is not None
    return (bare, compiled.plan, np.ascontiguousarray((w0 @ frame.matrix)[None]),
            np.ascontiguousarray(frame.quaternion_to_paper(q0)[None]),
            np.ascontiguousarray((torque @ frame.matrix)[None]))


def _segment_parts(case: common.Case, t: FloatArray, substeps: int, segments: int, *,
                   rounds: int = 7) -> dict[str, Any]:
    """The bound of a chained bare forecast against the compiled RK4: the one compiled
    call without Python, and what every chained segment must do at least (its
    rectification through the piece's contracted tables, its validity measure, its end
    state), each in a compiled loop, interleaved (median us per call)."""
    w0, q0, torque = np.array(case.omega0), np.array(case.q0), np.array(case.torque)
    _, plan, w, q, tq = _paper_inputs(case)
    tables = np.empty(chain.tables_size(plan.ints, plan.ints, False), dtype=np.complex128)
    chain.make_tables(tq[0], plan.ints, plan.floats, plan.values, plan.ints, plan.floats,
                      plan.values, False, tables)
    rows = np.empty((1, plan.row_length), dtype=np.complex128)
    finite = np.empty(1, dtype=np.bool_)
    _contracted_loop(1, w, q, tq, plan.ints, plan.floats, tables, rows, finite)
    period = common.nutation_period(case)
    inertia, y0 = np.array(case.inertia), common.initial_vector(w0, q0)
    rk_out, state = np.empty((len(t), 7)), np.empty(8)
    calls = {"one_call_in_machine_code": 50, "compiled_rk4_in_machine_code": 50,
             "rectify_contracted": 5000, "validity": 5000, "end_point": 5000}
    one_call = _propagator_call(case, t, estimate=False)
    parts: dict[str, Callable[[int], object]] = {
        "one_call_in_machine_code": one_call,
        "compiled_rk4_in_machine_code": lambda n: _rk4_loop(n, inertia, torque, y0, t,
                                                            substeps, rk_out),
        "rectify_contracted": lambda n: _contracted_loop(n, w, q, tq, plan.ints,
                                                         plan.floats, tables, rows, finite),
        "validity": lambda n: _validity_loop(n, rows, plan.floats, prop._EPS_SAMPLES),
        "end_point": lambda n: _end_point_loop(n, period, rows, plan.ints, plan.floats,
                                               state),
    }
    timed = common.measure_together(
        {name: functools.partial(run, calls[name]) for name, run in parts.items()},
        repeats=rounds, min_time=0.0)
    us = {name: found.median / calls[name] * 1e6 for name, found in timed.items()}
    per_segment = us["rectify_contracted"] + us["validity"] + us["end_point"]
    rk = us["compiled_rk4_in_machine_code"]
    return {"us": us, "segments": segments, "parts_per_segment_us": per_segment,
            "ceiling": {"no_python_speedup_vs_compiled_rk4": rk / us["one_call_in_machine_code"],
                        "parts_only_speedup_vs_compiled_rk4": rk / (segments * per_segment)},
            "load_average": list(os.getloadavg()),
            "definition": "median us per call of 7 interleaved rounds, each a compiled "
                          "loop: the bare propagator's one compiled call (chain and "
                          "frames), the compiled RK4, and per segment its rectification "
                          "through the piece's contracted tables, its validity measure "
                          "(65 samples) and its end state; the ceilings are the RK4's "
                          "time over the call's, and over the segments' parts alone"}


@numba.njit(cache=True)
def _evaluate_loop(count: int, times: FloatArray, rows: Any, ints: Any, floats: FloatArray,
                   out: FloatArray) -> None:
    """:func:`evaluation.evaluate` of one segment ``count`` times, in machine code."""
    for _ in range(count):
        evaluation.evaluate(times, 0.0, 0.0, floats[0], rows, ints, floats, out)


@numba.njit(cache=True)
def _rectify_loop(count: int, omega: FloatArray, quaternion: FloatArray, torque: FloatArray,
                  ints: Any, floats: FloatArray, values: Any, rows: Any, finite: Any) -> None:
    """:func:`rectification.rectify` of one state ``count`` times, in machine code."""
    for _ in range(count):
        rectification.rectify(omega, quaternion, torque, ints, floats, values, rows, finite)


def _kernel_parts(case: common.Case, t: FloatArray, substeps: int, *, rounds: int = 7,
                  calls: int = 1000) -> dict[str, Any]:
    """The bare forecast against the compiled RK4 part by part, in machine code and
    through Python, interleaved round by round (median us per call): what the Python
    API adds, what the one compiled call costs (bare and with the error estimate), one
    series point against one RK4 step, and the ceilings these put on the speedups."""
    w0, q0, torque = np.array(case.omega0), np.array(case.q0), np.array(case.torque)
    bare, plan, w, q, tq = _paper_inputs(case)
    rows = np.empty((1, plan.row_length), dtype=np.complex128)
    finite = np.empty(1, dtype=np.bool_)
    rectification.rectify(w, q, tq, plan.ints, plan.floats, plan.values, rows, finite)
    states = np.empty((1, len(t), 8))
    inertia, y0 = np.array(case.inertia), common.initial_vector(w0, q0)
    rk_out = np.empty((len(t), 7))
    times = np.ascontiguousarray(t[None])
    parts: dict[str, Callable[[int], object]] = {
        "propagate_bare": lambda n: [bare.propagate(w0, q0, torque, t) for _ in range(n)],
        "one_call_in_machine_code": _propagator_call(case, t, estimate=False),
        "one_call_default_in_machine_code": _propagator_call(case, t, estimate=True),
        "evaluate_in_machine_code": lambda n: _evaluate_loop(n, times, rows, plan.ints,
                                                             plan.floats, states),
        "rectify_in_machine_code": lambda n: _rectify_loop(n, w, q, tq, plan.ints,
                                                           plan.floats, plan.values, rows,
                                                           finite),
        "compiled_rk4": lambda n: [compiled_rk4(inertia, torque, y0, t, substeps)
                                   for _ in range(n)],
        "compiled_rk4_in_machine_code": lambda n: _rk4_loop(n, inertia, torque, y0, t,
                                                            substeps, rk_out),
    }
    # each part `calls` times per repeat (a compiled loop counts its own calls)
    timed = common.measure_together(
        {name: functools.partial(run, calls) for name, run in parts.items()},
        repeats=rounds, min_time=0.0)
    median = {name: found.median / calls * 1e6 for name, found in timed.items()}
    steps = substeps * (len(t) - 1)
    rk = median["compiled_rk4_in_machine_code"]
    return {"us": median, "points": len(t), "rk4_steps": steps,
            "series_point_ns": median["evaluate_in_machine_code"] / len(t) * 1e3,
            "rk4_step_ns": rk / steps * 1e3,
            "ceiling": {
                "no_python_speedup_vs_compiled_rk4": rk / median["one_call_in_machine_code"],
                "no_python_default_speedup_vs_compiled_rk4":
                    rk / median["one_call_default_in_machine_code"],
                "evaluation_only_speedup_vs_compiled_rk4":
                    rk / median["evaluate_in_machine_code"],
                "no_python_points_per_s_one_core":
                    len(t) / median["one_call_default_in_machine_code"] * 1e6},
            "load_average": list(os.getloadavg()),
            "definition": "median us per call of 7 interleaved rounds of 1000 calls: the "
                          "bare Propagator.propagate, its one compiled call "
                          "(chain.checked_forecast with the propagator's own arguments: "
                          "frames, chain, body frame; bare and with the error estimate), "
                          "the evaluation of the 100 points and one rectification in "
                          "compiled loops, the compiled RK4 through its dispatcher (as "
                          "timed for the speedups) and in a compiled loop. Ceilings: the "
                          "RK4's machine-code time over the one call's (no Python at "
                          "all), with the estimate, and over the evaluation's alone; "
                          "the points per second of the one call with the estimate"}


def _matched_substeps(run: Any, q_true: FloatArray, target: float, limit: int = 1 << 16
                      ) -> tuple[int, float]:
    """The fewest substeps per output interval whose attitude error is <= target
    (doubling, then bisection; the error falls with the step)."""
    high = 1
    while not common.attitude_error(q_true, run(high)[..., 3:]) <= target and high < limit:
        high *= 2
    low = high // 2
    while high - low > 1:
        middle = (low + high) // 2
        if common.attitude_error(q_true, run(middle)[..., 3:]) <= target:
            high = middle
        else:
            low = middle
    return high, common.attitude_error(q_true, run(high)[..., 3:])


def _forecast_case(case: common.Case, periods: float, points: int, repeats: int,
                   min_time: float) -> dict[str, Any]:
    period = common.nutation_period(case)
    t = np.linspace(0.0, periods * period, points)
    w0, q0, torque = np.array(case.omega0), np.array(case.q0), np.array(case.torque)
    bare = Propagator(case.inertia, error_estimate=False)
    default = Propagator(case.inertia)
    result = bare.propagate(w0, q0, torque, t)
    rhs = common.user_rhs(case)
    y0 = common.initial_vector(w0, q0)
    q_true = common.reference(rhs, y0, t)[:, 3:]
    error = common.attitude_error(q_true, result.quaternion)
    inertia, torque_a = np.array(case.inertia), np.array(case.torque)
    substeps, rk_error = _matched_substeps(
        lambda m: compiled_rk4(inertia, torque_a, y0, t, m), q_true, error)
    candidates: dict[str, Callable[[], object]] = {
        "bare": lambda: bare.propagate(w0, q0, torque, t),
        "default": lambda: default.propagate(w0, q0, torque, t),
        "propagate_call": lambda: propagate(case.inertia, w0, q0, torque, t),
        "compiled_rk4": lambda: compiled_rk4(inertia, torque_a, y0, t, substeps),
    }
    dop = common.matched_dop853(rhs, y0, t, q_true, error) if periods <= 1.0 else None
    if dop is not None:
        candidates["dop853"] = lambda: common.dop853(rhs, y0, t, dop["rtol"])
    # interleaved, so that the ratios are of one moment of this machine
    timed = common.measure_together(candidates, repeats=repeats, min_time=min_time)
    timing = {name: found.median for name, found in timed.items()}
    out: dict[str, Any] = {"nutation_periods": periods, "points": points,
                           "perturbation_attitude_error_rad": error,
                           "segments": len(result.segments),
                           "compiled_rk4": {"steps_per_interval": substeps,
                                            "steps": substeps * (points - 1),
                                            "attitude_error_rad": rk_error},
                           "time_s": timing, "timed": "interleaved (measure_together)"}
    if dop is not None:
        out["kernel_parts"] = _kernel_parts(case, t, substeps)
        out["dop853"] = dop
    else:
        out["segment_parts"] = _segment_parts(case, t, substeps, len(result.segments))
    return out


def _new_body_ms(count: int = 20, *, seed: int | None = None) -> dict[str, Any]:
    """First propagate() of a body never seen minus a repeat call, ms (median)."""
    rng = np.random.default_rng(seed if seed is not None else time.time_ns() % 2**32)
    bodies = []
    for i in range(count - 2):
        a = rng.uniform(80.0, 120.0)
        b = a * rng.uniform(1.05, 1.5)
        spin = (rng.uniform(b * 1.05, (a + b) * 0.99) if i % 2 == 0  # major, minor axis
                else rng.uniform(max(b - a, 0.3 * a) * 1.02, a * 0.95))
        bodies.append((a, b, spin))
    bodies.append((100.0, 100.0 * (1 + 1e-3 * rng.uniform()), 150.0 + rng.uniform()))  # K~1/2
    bodies.append((100.0, 150.0, 249.9 + 0.05 * rng.uniform()))  # near-disc
    w0, q0, torque = np.array([0.02, -0.01, 1.0]), np.array(common.CASES[0].q0), \
        np.array([0.1, -0.05, 0.02])
    t = np.linspace(0.0, 30.0, 100)
    costs, firsts = [], []
    traced = structure.TRACED[0]
    for body in bodies:
        start = time.perf_counter()
        propagate(body, w0, q0, torque, t)
        first = time.perf_counter() - start
        def again(body: tuple[float, float, float] = body) -> object:
            return propagate(body, w0, q0, torque, t)

        repeat = common.measure(again, repeats=3, number=5, warm=False).median
        costs.append(first - repeat)
        firsts.append(first)
    return {"median_ms": statistics.median(costs) * 1e3,
            "max_ms": max(costs) * 1e3, "first_call_median_ms": statistics.median(firsts) * 1e3,
            "structures_traced": structure.TRACED[0] - traced,
            "bodies": [list(b) for b in bodies]}


def _batch(states: int, repeats: int) -> dict[str, Any]:
    case = common.CASES[0]
    period = common.nutation_period(case)
    t = np.linspace(0.0, period, 100)
    rng = np.random.default_rng(7)
    spin = rng.uniform(0.95, 1.05, states)
    transverse = 0.03 * spin * np.sqrt(rng.uniform(0.0, 1.0, states))
    angle = rng.uniform(0.0, 2.0 * math.pi, states)
    w0 = np.column_stack([transverse * np.cos(angle), transverse * np.sin(angle), spin])
    q0 = rng.normal(size=(states, 4))
    q0 /= np.linalg.norm(q0, axis=1, keepdims=True)
    torque = np.array(case.torque)
    threads = numba.get_num_threads()
    result = propagate_batch(case.inertia, w0, q0, torque, t)
    picks = np.linspace(0, states - 1, 10).astype(int)
    y0 = np.column_stack([w0, q0])
    rhs = common.user_rhs(case)
    q_true = np.array([common.reference(rhs, y0[i], t)[:, 3:] for i in picks])
    error = common.attitude_error(q_true, result.quaternion[picks])
    inertia = np.array(case.inertia)
    substeps, rk_error = _matched_substeps(
        lambda m: compiled_rk4_batch(inertia, torque, y0[picks], t, m), q_true, error)

    def on(count: int, **settings: Any) -> Callable[[], object]:
        def run() -> object:
            numba.set_num_threads(count)
            return propagate_batch(case.inertia, w0, q0, torque, t, **settings)
        return run

    def rk4_on(count: int) -> Callable[[], object]:
        def run() -> object:
            numba.set_num_threads(count)
            return compiled_rk4_batch(inertia, torque, y0, t, substeps)
        return run

    # interleaved (one call each in turn), so that the ratios are of one moment of this VM
    try:
        timed = common.measure_together(
            {"one_core": on(1), "all_cores": on(threads),
             "one_core_no_estimate": on(1, error_estimate=False),
             "compiled_rk4_all_cores": rk4_on(threads),
             "compiled_rk4_one_core": rk4_on(1)}, repeats=repeats, min_time=0.0)
    finally:
        numba.set_num_threads(threads)
    timing = {name: found.median for name, found in timed.items()}
    rk = timing.pop("compiled_rk4_all_cores")
    rk_one = timing.pop("compiled_rk4_one_core")
    # new bodies: every sample its own inertia, minus the shared-inertia time
    # (twice: a new resonance class met in the first is derived once per machine)
    runs = []
    for _ in range(2):
        moments = np.array(case.inertia) * (1.0 + 0.02 * rng.uniform(-1.0, 1.0, (states, 3)))
        traced = structure.TRACED[0]
        start = time.perf_counter()
        propagate_batch(moments, w0, q0, torque, t)
        runs.append({"s": time.perf_counter() - start,
                     "structures_traced": structure.TRACED[0] - traced})
    per_body = runs[-1]["s"]
    return {"states": states, "points": 100, "threads": threads,
            "time_s": {**timing, "compiled_rk4_all_cores": rk,
                       "compiled_rk4_one_core": rk_one, "new_bodies": per_body},
            "all_cores_scaling": timing["one_core"] / timing["all_cores"],
            # what this machine's cores give a compiled loop with no Python at all, the
            # same minute: the peer's batch on all threads against one
            "compiled_rk4_all_cores_scaling": rk_one / rk,
            "points_per_s": states * 100 / timing["one_core"],
            "points_per_s_all_cores": states * 100 / timing["all_cores"],
            "points_per_s_one_core_no_estimate": states * 100 / timing["one_core_no_estimate"],
            "attitude_error_rad": error,
            "compiled_rk4": {"steps_per_interval": substeps, "attitude_error_rad": rk_error},
            "speedup_vs_compiled_rk4": rk / timing["all_cores"],
            "new_body_us": (per_body - timing["all_cores"]) / states * 1e6,
            "new_body_runs": runs}


def _fallback(repeats: int) -> dict[str, Any]:
    """propagate() of a tumble outside validity (the compiled DOP853 fallback), its
    attitude error, and the compiled RK4 at the same accuracy."""
    case = common.CASES[0]
    w0 = np.array([4.0, 3.0, 10.0])  # a 10 rad/s tumble, eps = 0.5 > eps_max
    t = np.linspace(0.0, common.nutation_period(case) / 10.0, 100)
    result = propagate(case.inertia, w0, case.q0, case.torque, t)
    timing = common.measure(lambda: propagate(case.inertia, w0, case.q0, case.torque, t),
                            repeats=repeats, number=1)
    y0 = common.initial_vector(w0, case.q0)
    q_true = common.reference(common.user_rhs(case), y0, t)[:, 3:]
    error = common.attitude_error(q_true, result.quaternion)
    inertia, torque = np.array(case.inertia), np.array(case.torque)
    substeps, rk_error = _matched_substeps(
        lambda m: compiled_rk4(inertia, torque, y0, t, m), q_true, max(error, 1e-13))
    rk = common.measure(lambda: compiled_rk4(inertia, torque, y0, t, substeps),
                        repeats=repeats).median
    return {"eps": result.eps, "method_used": result.method_used,
            "median_ms": timing.median * 1e3, "attitude_error_rad": error,
            "compiled_rk4": {"steps_per_interval": substeps, "attitude_error_rad": rk_error,
                             "median_ms": rk * 1e3},
            "time_vs_compiled_rk4": timing.median / rk}


def speed_section(*, quick: bool, states: int = 10_000, repeats: int = 7,
                  min_time: float = 0.05) -> dict[str, Any]:
    """The figures of this section (:data:`attitude_predictor.bench.KEYS` under "the speed
    section", with ``_detail`` objects): ``states``
    samples in the batch, ``repeats`` timings of at least ``min_time`` s each."""
    single = {case.name: _forecast_case(case, 1.0, 100, repeats, min_time)
              for case in common.CASES}
    long = {case.name: _forecast_case(case, 100.0, 10, max(1, repeats // 2), min_time)
            for case in common.CASES}
    new_body = _new_body_ms(20 if not quick or states >= 1000 else 4)
    batch = _batch(states, 5)
    # what one core can give at most: every sample is at least the one compiled call of
    # the single forecast of the batch's body (its own arguments, no Python)
    batch["ceiling"] = {"no_python_points_per_s_one_core": single[common.CASES[0].name][
        "kernel_parts"]["ceiling"]["no_python_points_per_s_one_core"]}
    fallback = _fallback(repeats)

    def ratio(cases: dict[str, Any], num: str, den: str) -> float:
        return float(min(c["time_s"][num] / c["time_s"][den] for c in cases.values()))

    detail = {"single": single, "long_horizon": long, "new_body": new_body, "batch": batch,
              "fallback": fallback}
    figures = {
        "new_body_ms": new_body["median_ms"],
        "batch_new_body_us": batch["new_body_us"],
        "single_forecast_speedup_vs_compiled_rk4": ratio(single, "compiled_rk4", "bare"),
        "single_forecast_default_speedup_vs_compiled_rk4": ratio(single, "compiled_rk4",
                                                                 "default"),
        "single_forecast_default_speedup_vs_dop853": ratio(single, "dop853", "default"),
        "propagate_call_speedup_vs_dop853": ratio(single, "dop853", "propagate_call"),
        "long_horizon_speedup_vs_compiled_rk4": ratio(long, "compiled_rk4", "bare"),
        "error_estimate_overhead": max(c["time_s"]["default"] / c["time_s"]["bare"] - 1.0
                                       for c in single.values()),
        "batch_points_per_s_all_cores": batch["points_per_s_all_cores"],
        "batch_speedup_vs_compiled_rk4": batch["speedup_vs_compiled_rk4"],
        "fallback_forecast_ms": fallback["median_ms"],
        "batch_points_per_s_propagate_batch": batch["points_per_s"],
    }
    part = {"new_body_ms": "new_body", "batch_new_body_us": "batch",
            "long_horizon_speedup_vs_compiled_rk4": "long_horizon",
            "batch_points_per_s_all_cores": "batch", "batch_speedup_vs_compiled_rk4": "batch",
            "fallback_forecast_ms": "fallback", "batch_points_per_s_propagate_batch": "batch"}
    out: dict[str, Any] = dict(figures)
    for key in figures:
        out[f"{key}_detail"] = detail[part.get(key, "single")]
    return out
