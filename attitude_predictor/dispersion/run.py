"""A dispersion run on a Dask cluster: chunks of samples as tasks, results as they come.

:func:`local_cluster` starts the default cluster (worker processes on this machine's
cores, bound to 127.0.0.1, no dashboard); any ``distributed.Client`` works, e.g. one
connected to ``tcp://host:port``. A :class:`RecomputeCounter` scheduler plugin counts
how often each chunk's task was sent to a worker: a chunk sent more than once (its
worker died while computing it, or died holding its result) was recomputed.
"""

from __future__ import annotations

import dataclasses
import math
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from distributed.diagnostics.plugin import SchedulerPlugin
from numpy.typing import NDArray

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.dynamics import nutation_period
from attitude_predictor.core.propagation import METHODS, Method, Propagator
from attitude_predictor.core.rigid_body import RigidBody
from attitude_predictor.core.scenario import Scenario
from attitude_predictor.dispersion.chunk import ChunkResult, ChunkTask, run_chunk
from attitude_predictor.dispersion.outcomes import OUTCOMES, nutation_ratio, output_times
from attitude_predictor.dispersion.schema import (
    BLOCK,
    Dispersions,
    SpinRateLimit,
    parse_dispersions,
    parse_spin_rate_limit,
    spin_reference,
)

__all__ = ["DispersionRun", "RecomputeCounter", "local_cluster", "plan", "run_dispersion"]

FloatArray = NDArray[np.float64]
_PLUGIN = "attitude-predictor-recompute-counter"


class RecomputeCounter(SchedulerPlugin):
    """Scheduler plugin: per task key, how many times it went to ``processing``."""

    name = _PLUGIN
    idempotent = True  # registered once per scheduler; runs share it (keys are unique)

    def __init__(self) -> None:
        super().__init__()
        self.starts: dict[str, int] = {}

    def transition(self, key: Any, start: str, finish: str, *args: Any, **kwargs: Any) -> None:
        if finish == "processing" and str(key).startswith("dispersion-chunk-"):
            self.starts[str(key)] = self.starts.get(str(key), 0) + 1



def _starts(dask_scheduler: Any, prefix: str) -> dict[str, int]:
    plugin = dask_scheduler.plugins.get(_PLUGIN)
    if plugin is None:
        return {}
    return {k: v for k, v in plugin.starts.items() if k.startswith(prefix)}


@dataclass(frozen=True)
class DispersionRun:
    scenario: str
    samples: int
    seed: int
    workers: int
    method: str
    samples_per_s: float
    elapsed_s: float
    fallbacks: int
    rejected_draws: int
    recomputed_chunks: int
    chunks: int
    inputs: dict[str, NDArray[Any]]
    outcomes: dict[str, FloatArray]
    method_used: NDArray[np.str_]
    eps: FloatArray
    limit: SpinRateLimit | None
    failed_samples: int = 0  # samples whose propagation raised (NaN outcomes)
    failures: NDArray[np.str_] | None = None  # per sample: "" or the error's message


def plan(scenario: Scenario, *, method: str, seed: int, samples: int, chunk_size: int
         ) -> tuple[list[ChunkTask], Dispersions, SpinRateLimit | None]:
    """The chunk tasks of a run (validates dispersions, runs the nominal case)."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if samples < 1 or chunk_size < 1:
        raise ValueError(f"samples and chunk size must be >= 1, got {samples}, {chunk_size}")
    dispersions = parse_dispersions(scenario.dispersions, scenario)
    limit = parse_spin_rate_limit(scenario.spin_rate_limit)
    spin_axis = None if scenario.spin_axis == "auto" else scenario.spin_axis
    frame = RigidBody.from_inertia(scenario.inertia).frame_for(scenario.initial_rates,
                                                                spin_axis)
    spin_index, _ = spin_reference(scenario)
    nominal = Propagator(scenario.inertia, method=cast(Method, method), spin_axis=spin_axis,
                         error_estimate=False)
    schedule = list(scenario.torque_schedule) or (0.0, 0.0, 0.0)
    end = nominal.propagate(scenario.initial_rates, scenario.initial_attitude, schedule,
                            [0.0, scenario.duration])
    k = float(nutation_ratio(np.asarray(frame.moments)[None, :], 2)[0])
    period = float(nutation_period(k, max(abs(float(end.spin_rate[-1])), 1e-300)))
    times, window = output_times(scenario.duration, period)
    nominal_axis = quat.rotate(end.quaternion[-1], frame.spin_axis_body)
    tasks = [ChunkTask(scenario=scenario, dispersions=dispersions, seed=seed, start=s,
                       stop=min(s + chunk_size, samples), method=method, times=times,
                       window_index=window, spin_index=spin_index,
                       spin_axis_body=frame.spin_axis_body,
                       nominal_axis_inertial=np.asarray(nominal_axis, dtype=np.float64),
                       limit=None if limit is None else (limit.minimum, limit.maximum))
             for s in range(0, samples, chunk_size)]
    return tasks, dispersions, limit


def default_chunk_size(samples: int, workers: int) -> int:
    """About four chunks per worker, whole blocks of draws, at most 16 blocks."""
    blocks = math.ceil(samples / BLOCK)
    per_chunk = min(max(1, math.ceil(blocks / (4 * max(workers, 1)))), 16)
    return min(per_chunk * BLOCK, samples)


def local_cluster(workers: int | None = None) -> Any:
    """A ``distributed.LocalCluster`` of worker processes (one thread each) on
    127.0.0.1, no dashboard; ``workers`` defaults to this machine's cores. Each worker's
    compiled loops get its share of the cores (``NUMBA_NUM_THREADS``: the cores over the
    workers, at least 1; unless this process's environment sets it): numba would
    otherwise start a thread per core in every worker, and the workers' threads would
    compete for the cores (measured: 2 workers on 2 cores, 14-17k samples/s with 2
    threads each, 21-23k with 1)."""
    import os

    from distributed import LocalCluster

    count = workers or os.cpu_count() or 1
    env = ({} if "NUMBA_NUM_THREADS" in os.environ
           else {"NUMBA_NUM_THREADS": str(max(1, (os.cpu_count() or 1) // count))})
    return LocalCluster(  # type: ignore[no-untyped-call]
        n_workers=count, threads_per_worker=1, processes=True, host="127.0.0.1",
        dashboard_address=None, silence_logs=40, env=env)


def _warm(task: ChunkTask) -> int:
    """Load the compiled kernels in a worker: a chunk of one sample, the run's path (part
    of start-up, not of the run)."""
    run_chunk(dataclasses.replace(task, stop=task.start + 1))
    return 0


def run_dispersion(scenario: Scenario, *, client: Any, samples: int, seed: int = 0,
                   method: str = "perturbation", chunk_size: int | None = None,
                   progress: Callable[[int, int], None] | None = None) -> DispersionRun:
    """Run ``samples`` samples of ``scenario``'s dispersions on ``client``'s cluster.
    ``progress(done_chunks, total_chunks)`` is called as chunks arrive."""
    from distributed import as_completed

    workers = len(client.scheduler_info()["workers"])
    size = chunk_size or default_chunk_size(samples, workers)
    tasks, _, limit = plan(scenario, method=method, seed=seed, samples=samples,
                           chunk_size=size)
    client.register_plugin(RecomputeCounter(), name=_PLUGIN)
    client.run(_warm, tasks[0])
    prefix = f"dispersion-chunk-{uuid.uuid4().hex}-"
    started = time.perf_counter()
    futures = client.map(run_chunk, tasks, key=[f"{prefix}{i}" for i in range(len(tasks))],
                         pure=False)
    results: list[ChunkResult] = []
    arrivals = as_completed(futures)  # type: ignore[no-untyped-call]
    for done, future in enumerate(arrivals, start=1):
        results.append(future.result())
        future.release()
        if progress is not None:
            progress(done, len(tasks))
    elapsed = time.perf_counter() - started
    starts = client.run_on_scheduler(_starts, prefix=prefix)
    results.sort(key=lambda r: r.start)
    inputs = {
        "index": np.concatenate([r.inputs.index for r in results]),
        "inertia": np.concatenate([r.inputs.inertia for r in results]),
        "principal_moments": np.concatenate([r.inputs.moments for r in results]),
        "omega0": np.concatenate([r.inputs.omega0 for r in results]),
        "q0": np.concatenate([r.inputs.q0 for r in results]),
        "schedule_t": np.concatenate([r.inputs.schedule_t for r in results]),
        "schedule_torque": np.concatenate([r.inputs.schedule_torque for r in results]),
    }
    method_used = np.concatenate([r.method_used for r in results])
    failures = np.concatenate([np.full(r.stop - r.start, "") if r.failures is None
                               else r.failures for r in results]).astype(str)
    return DispersionRun(
        scenario=scenario.name, samples=samples, seed=seed, workers=workers, method=method,
        samples_per_s=samples / elapsed, elapsed_s=elapsed,
        fallbacks=int(np.count_nonzero(method_used != method)),
        rejected_draws=sum(r.inputs.rejected for r in results),
        recomputed_chunks=sum(1 for v in starts.values() if v > 1), chunks=len(tasks),
        inputs=inputs,
        outcomes={name: np.concatenate([r.outcomes[name] for r in results])
                  for name in OUTCOMES},
        method_used=method_used, eps=np.concatenate([r.eps for r in results]), limit=limit,
        failed_samples=int(np.count_nonzero(failures != "")), failures=failures)
