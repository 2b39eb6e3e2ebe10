"""One chunk of a dispersion run: draw samples ``start .. stop-1``, propagate, score.

A chunk is a pure function of its :class:`ChunkTask` (the draw depends only on the seed
and the sample index), so a chunk recomputed after a lost worker gives the same bits.

Torques go to the batch path in the form it takes: one ``(N, 3)`` torque per sample
when the schedule has a single entry from t = 0; the shared schedule when no sample's
schedule differs from the first; otherwise (dispersed start times or torques of a
multi-entry schedule) one batch with a schedule per sample.

A sample whose propagation raises (its numerical fallback exhausts its step or segment
budget) does not stop the chunk: the failing batch is split in halves until the failing
samples are alone; those get NaN states, ``method_used`` ``"failed"`` and the error's
message in ``failures``, and are counted in the report.
"""

from __future__ import annotations

import dataclasses
import os
import socket
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core.scenario import Scenario
from attitude_predictor.dispersion import _batch
from attitude_predictor.dispersion.outcomes import OUTCOMES, compute_outcomes
from attitude_predictor.dispersion.schema import Dispersions, DrawnInputs, draw_samples

__all__ = [
    "FAILED",
    "ChunkResult",
    "ChunkTask",
    "compiled_threads",
    "propagate_inputs",
    "propagate_isolated",
    "run_chunk",
    "take_samples",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ChunkTask:
    scenario: Scenario
    dispersions: Dispersions
    seed: int
    start: int
    stop: int
    method: str
    times: FloatArray
    window_index: int
    spin_index: int  # into the principal moments (principal_decomposition's order)
    spin_axis_body: FloatArray  # nominal principal spin axis, body frame
    nominal_axis_inertial: FloatArray | None
    limit: tuple[float | None, float | None] | None


@dataclass(frozen=True)
class ChunkResult:
    start: int
    stop: int
    inputs: DrawnInputs
    outcomes: dict[str, FloatArray]
    method_used: NDArray[np.str_]
    eps: FloatArray
    worker: str  # host:pid that computed it
    failures: NDArray[np.str_] | None = None  # per sample: "" or why it could not be computed


FAILED = "failed"  # method_used of a sample whose propagation raised


def _spin_settings(scenario: Scenario) -> str | None:
    return None if scenario.spin_axis == "auto" else scenario.spin_axis


def propagate_inputs(task: ChunkTask, inputs: DrawnInputs) -> _batch.BatchResult:
    """The batch propagation of a chunk's inputs (see the module docstring); a sample that
    fails is isolated (:func:`propagate_isolated`)."""
    return propagate_isolated(task, inputs)[0]


def propagate_isolated(task: ChunkTask, inputs: DrawnInputs
                       ) -> tuple[_batch.BatchResult, NDArray[np.str_]]:
    """:func:`_propagate` of the inputs, and per sample the message of the error that
    stopped it ("" for none): a batch that raises is split in halves until each failing
    sample is alone (a few extra batch calls per failure)."""
    n = len(inputs.index)
    messages = np.full(n, "", dtype=object)
    try:
        return _propagate(task, inputs), messages.astype(str)
    except (ArithmeticError, RuntimeError, ValueError) as exc:
        if n == 1:
            messages[0] = f"{type(exc).__name__}: {exc}"
            m = len(task.times)
            nan = np.full((1, m), np.nan)
            return _batch.BatchResult(
                task.times, np.full((1, m, 3), np.nan), np.full((1, m, 4), np.nan),
                np.full((1, m, 3), np.nan), nan, nan.copy(), np.full(1, np.nan),
                np.zeros(1, dtype=np.bool_), np.array([FAILED]), nan.copy(), nan.copy()
            ), messages.astype(str)
    half = n // 2
    parts = [propagate_isolated(task, take_samples(inputs, slice(0, half))),
             propagate_isolated(task, take_samples(inputs, slice(half, n)))]
    merged = _batch.BatchResult(task.times, *(
        np.concatenate([getattr(p, f.name) for p, _ in parts])
        for f in dataclasses.fields(_batch.BatchResult) if f.name != "times"))
    return merged, np.concatenate([m for _, m in parts])


def take_samples(inputs: DrawnInputs, part: slice | NDArray[np.int64]) -> DrawnInputs:
    """The samples ``part`` of a chunk's inputs."""
    return dataclasses.replace(inputs, **{
        f.name: getattr(inputs, f.name)[part] for f in dataclasses.fields(inputs)
        if isinstance(getattr(inputs, f.name), np.ndarray)})


def _propagate(task: ChunkTask, inputs: DrawnInputs) -> _batch.BatchResult:
    # (the outcomes use the states only: no truncation-error estimate, which does not
    # change them)
    settings = {"method": task.method, "spin_axis": _spin_settings(task.scenario),
                "error_estimate": False}
    n = len(inputs.index)
    t, torque = inputs.schedule_t, inputs.schedule_torque
    if t.shape[1] == 0:
        return _batch.propagate_batch(inputs.inertia, inputs.omega0, inputs.q0, np.zeros((n, 3)),
                                      task.times, **settings)
    if t.shape[1] == 1 and np.all(t[:, 0] <= 0.0):
        return _batch.propagate_batch(inputs.inertia, inputs.omega0, inputs.q0, torque[:, 0],
                                      task.times, **settings)
    if np.all(t == t[0]) and np.all(torque == torque[0]):
        shared = [(float(s), tuple(v)) for s, v in zip(t[0], torque[0], strict=True)]
        return _batch.propagate_batch(inputs.inertia, inputs.omega0, inputs.q0, shared,
                                      task.times, **settings)
    return _batch.propagate_batch_schedules(
        inputs.inertia, inputs.omega0, inputs.q0,
        [[(float(s), tuple(v)) for s, v in zip(t[i], torque[i], strict=True)]
         for i in range(n)], task.times, **settings)


def compiled_threads() -> int | None:
    """Threads the compiled loops of a chunk get in this thread of a Dask worker: numba's
    pool shared by the worker's threads (all of it on a worker of one thread; a worker
    of ``k`` threads runs ``k`` chunks at once). None outside a worker (the caller's
    setting stays)."""
    import numba

    try:
        from distributed import get_worker

        worker_threads = max(1, int(get_worker().state.nthreads))
    except (ImportError, ValueError):  # (not in a worker)
        return None
    pool: int = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]
    return max(1, pool // worker_threads)


def run_chunk(task: ChunkTask) -> ChunkResult:
    threads = compiled_threads()
    if threads is not None:
        import numba

        numba.set_num_threads(threads)  # (for this thread only)
    inputs = draw_samples(seed=task.seed, start=task.start, stop=task.stop,
                          scenario=task.scenario, dispersions=task.dispersions)
    result, failures = propagate_isolated(task, inputs)
    sign = np.sign(inputs.omega0 @ task.spin_axis_body)
    sign[sign == 0] = 1.0
    axis = sign[:, None] * task.spin_axis_body[None, :]
    outcomes = compute_outcomes(
        times=task.times, window_index=task.window_index, omega=result.omega,
        quaternion=result.quaternion, inertia=inputs.inertia, moments=inputs.moments,
        spin_axis_body=axis, spin_index=task.spin_index,
        nominal_axis_inertial=task.nominal_axis_inertial, limit=task.limit)
    assert set(outcomes) == set(OUTCOMES)
    return ChunkResult(task.start, task.stop, inputs, outcomes, result.method_used, result.eps,
                       f"{socket.gethostname()}:{os.getpid()}", failures)
