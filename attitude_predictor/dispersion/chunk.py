"""One chunk of a dispersion run: draw samples ``start .. stop-1``, propagate, score.

A chunk is a pure function of its :class:`ChunkTask` (the draw depends only on the seed
and the sample index), so a chunk recomputed after a lost worker gives the same bits.

Torques go to the batch path in the form it takes: one ``(N, 3)`` torque per sample
when the schedule has a single entry from t = 0; the shared schedule when no sample's
schedule differs from the first; otherwise (dispersed start times or torques of a
multi-entry schedule) each sample is its own batch of one with its own schedule.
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

__all__ = ["ChunkResult", "ChunkTask", "propagate_inputs", "run_chunk"]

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


def _spin_settings(scenario: Scenario) -> str | None:
    return None if scenario.spin_axis == "auto" else scenario.spin_axis


def propagate_inputs(task: ChunkTask, inputs: DrawnInputs) -> _batch.BatchResult:
    """The batch propagation of a chunk's inputs (see the module docstring)."""
    settings = {"method": task.method, "spin_axis": _spin_settings(task.scenario)}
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
    parts = [_batch.propagate_batch(
        inputs.inertia[i:i + 1], inputs.omega0[i:i + 1], inputs.q0[i:i + 1],
        [(float(s), tuple(v)) for s, v in zip(t[i], torque[i], strict=True)], task.times,
        **settings) for i in range(n)]
    return _batch.BatchResult(task.times, *(
        np.concatenate([getattr(p, f.name) for p in parts])
        for f in dataclasses.fields(_batch.BatchResult) if f.name != "times"))


def run_chunk(task: ChunkTask) -> ChunkResult:
    inputs = draw_samples(seed=task.seed, start=task.start, stop=task.stop,
                          scenario=task.scenario, dispersions=task.dispersions)
    result = propagate_inputs(task, inputs)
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
                       f"{socket.gethostname()}:{os.getpid()}")
