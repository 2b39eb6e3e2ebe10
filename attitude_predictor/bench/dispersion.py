"""Dispersion benchmark: the HIPPARCOS scenario with inertia, torque and initial-rate
dispersions (``config/scenarios/hipparcos_dispersion.yaml``), the same samples through

* the dispersion's batch path (:func:`attitude_predictor.dispersion.chunk.propagate_inputs`:
  the perturbation solution, one body per sample) and its outcomes;
* per-sample DOP853 (:func:`attitude_predictor.core.reference.integrate`, the project's
  integrator) at the loosest rtol in 1e-3 .. 1e-12 whose outcomes are as accurate;
* fixed-step RK4 vectorised over all samples in numpy (per-sample inertia and torque),
  at the fewest steps (a multiple of the output grid) whose outcomes are as accurate.

"As accurate": for every outcome except the crossing time, the largest difference over
the samples to a DOP853 reference at rtol 1e-13 is no larger than the perturbation
solution's (or than 1e-9 of the outcome's spread, when that is larger). Times are one
process, in-process (no cluster), the best of ``repeats`` of the three in turn once
each is matched, after a warm-up call each (the perturbation side with the per-body
compile cache cleared before each call: every sample is a new body).
``dispersion_samples_per_s``: the CLI's path on a local cluster of 2 worker processes,
and its ratio to 1 worker.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.bench import common
from attitude_predictor.core import reference
from attitude_predictor.core.scenario import load_scenario
from attitude_predictor.core.series.perturbation import clear_solution_cache
from attitude_predictor.dispersion.chunk import (
    ChunkTask,
    propagate_inputs,
    propagate_isolated,
    take_samples,
)
from attitude_predictor.dispersion.outcomes import OUTCOMES, compute_outcomes
from attitude_predictor.dispersion.run import plan
from attitude_predictor.dispersion.schema import DrawnInputs, draw_samples
from attitude_predictor.resources import config_path

__all__ = ["KEYS", "dispersion_bench", "sizes"]

FloatArray = NDArray[np.float64]
KEYS = ("dispersion_speedup_vs_dop853", "dispersion_speedup_vs_rk4",
        "dispersion_samples_per_s", "dispersion_scaling_1_to_2_workers")
_COMPARED = OUTCOMES[:-1]
_RTOLS = tuple(10.0 ** -k for k in range(3, 13))


def _outcomes(task: ChunkTask, inputs: DrawnInputs, omega: FloatArray, q: FloatArray
              ) -> dict[str, FloatArray]:
    sign = np.sign(inputs.omega0 @ task.spin_axis_body)
    axis = np.where(sign == 0, 1.0, sign)[:, None] * task.spin_axis_body[None, :]
    return compute_outcomes(times=task.times, window_index=task.window_index, omega=omega,
                            quaternion=q, inertia=inputs.inertia, moments=inputs.moments,
                            spin_axis_body=axis, spin_index=task.spin_index,
                            nominal_axis_inertial=task.nominal_axis_inertial, limit=task.limit)


def _dop853(task: ChunkTask, inputs: DrawnInputs, rtol: float) -> dict[str, FloatArray]:
    n, m = len(inputs.index), len(task.times)
    omega, q = np.empty((n, m, 3)), np.empty((n, m, 4))
    for i in range(n):
        tensor = (np.diag(inputs.inertia[i]) if inputs.inertia.ndim == 2
                  else inputs.inertia[i])
        schedule = list(zip(inputs.schedule_t[i], inputs.schedule_torque[i], strict=True))
        sol = reference.integrate(tensor, inputs.omega0[i], inputs.q0[i], schedule, task.times,
                                  rtol=rtol, atol=rtol * 1e-6)
        omega[i], q[i] = sol.omega, sol.quaternion
    return _outcomes(task, inputs, omega, q)


def _rk4(task: ChunkTask, inputs: DrawnInputs, substeps: int) -> dict[str, FloatArray]:
    """Fixed-step RK4 over all samples at once (one torque per sample from t = 0),
    ``substeps`` steps between consecutive output times."""
    moments = inputs.inertia  # principal moments as the body axes (diagonal bodies)
    torque = inputs.schedule_torque[:, 0]
    n, m = len(inputs.index), len(task.times)
    ix, iy, iz = moments[:, 0], moments[:, 1], moments[:, 2]
    tx, ty, tz = torque[:, 0], torque[:, 1], torque[:, 2]

    def rhs(y: FloatArray) -> FloatArray:
        wx, wy, wz, qx, qy, qz, qw = y
        return np.array([
            (tx - (iz - iy) * wy * wz) / ix, (ty - (ix - iz) * wz * wx) / iy,
            (tz - (iy - ix) * wx * wy) / iz,
            0.5 * (qw * wx + qy * wz - qz * wy), 0.5 * (qw * wy + qz * wx - qx * wz),
            0.5 * (qw * wz + qx * wy - qy * wx), -0.5 * (qx * wx + qy * wy + qz * wz)])

    y = np.concatenate([inputs.omega0.T, inputs.q0.T])
    out = np.empty((m, 7, n))
    out[0] = y
    for k in range(1, m):
        h = (task.times[k] - task.times[k - 1]) / substeps
        for _ in range(substeps):
            k1 = rhs(y)
            k2 = rhs(y + 0.5 * h * k1)
            k3 = rhs(y + 0.5 * h * k2)
            k4 = rhs(y + h * k3)
            y = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[k] = y
    states = out.transpose(2, 0, 1)
    q = states[:, :, 3:]
    return _outcomes(task, inputs, states[:, :, :3].copy(),
                     q / np.linalg.norm(q, axis=2, keepdims=True))


def _errors(result: dict[str, FloatArray], truth: dict[str, FloatArray]) -> dict[str, float]:
    return {k: float(np.max(np.abs(result[k] - truth[k]))) for k in _COMPARED}


def _matches(errors: dict[str, float], bound: dict[str, float]) -> bool:
    return all(errors[k] <= bound[k] for k in _COMPARED)


def _cluster_rate(scenario: Any, samples: int, workers: int) -> dict[str, Any]:
    from distributed import Client

    from attitude_predictor.dispersion.run import local_cluster, run_dispersion

    with local_cluster(workers) as cluster, Client(  # type: ignore[no-untyped-call]
            cluster) as client:
        run = run_dispersion(scenario, client=client, samples=samples, seed=1)
    return {"workers": workers, "samples": samples, "samples_per_s": run.samples_per_s,
            "chunks": run.chunks, "fallbacks": run.fallbacks}


def _geos1(samples: int) -> dict[str, Any]:
    """The GEOS-1 dispersion in this process: how many samples fall back to the numerical
    propagator (its second burn runs near eps_max) or fail, and what each kind costs."""
    scenario = load_scenario(config_path("scenarios/geos1_dispersion.yaml"))
    (task,), _, _ = plan(scenario, method="perturbation", seed=1, samples=samples,
                         chunk_size=samples)
    inputs = draw_samples(seed=1, start=0, stop=samples, scenario=scenario,
                          dispersions=task.dispersions)
    clear_solution_cache()
    start = time.perf_counter()
    result, failures = propagate_isolated(task, inputs)
    total = time.perf_counter() - start
    fell_back = np.flatnonzero((result.method_used != "perturbation") & (failures == ""))
    clean = np.flatnonzero(result.method_used == "perturbation")
    out: dict[str, Any] = {"samples": samples, "output_points": len(task.times),
                           "seconds": total, "fallbacks": len(fell_back),
                           "failed": int(np.count_nonzero(failures != "")),
                           "methods_used": {str(m): int(c) for m, c in zip(
                               *np.unique(result.method_used, return_counts=True),
                               strict=True)}}
    for label, members in (("perturbation", clean), ("fallback", fell_back)):
        if len(members):
            part = take_samples(inputs, members)
            clear_solution_cache()
            start = time.perf_counter()
            propagate_isolated(task, part)
            out[f"{label}_ms_per_sample"] = (time.perf_counter() - start) / len(members) * 1e3
    return out


def sizes(*, quick: bool) -> dict[str, int]:
    """Samples of the in-process comparison and of the cluster runs."""
    return {"samples": 100, "cluster_samples": 200} if quick else {
        "samples": 400, "cluster_samples": 800}


def dispersion_bench(*, samples: int = 400, cluster_samples: int = 800, repeats: int = 2,
                     log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The :data:`KEYS` and their ``_detail`` objects."""
    import os

    say = log or (lambda _text: None)
    path = config_path("scenarios/hipparcos_dispersion.yaml")
    scenario = load_scenario(path)
    tasks, _, _ = plan(scenario, method="perturbation", seed=1, samples=samples,
                       chunk_size=samples)
    task = tasks[0]
    inputs = draw_samples(seed=1, start=0, stop=samples, scenario=scenario,
                          dispersions=task.dispersions)
    say(f"bench: dispersion reference ({samples} samples, DOP853 rtol 1e-13)")
    truth = _dop853(task, inputs, 1e-13)

    def perturbation() -> dict[str, FloatArray]:
        clear_solution_cache()  # every sample is a new body
        result = propagate_inputs(task, inputs)
        return _outcomes(task, inputs, result.omega, result.quaternion)

    say("bench: dispersion perturbation")
    pert = perturbation()
    spread = {k: float(np.std(truth[k])) for k in _COMPARED}
    bound = {k: max(v, 1e-9 * spread[k]) for k, v in _errors(pert, truth).items()}
    say("bench: dispersion DOP853 sweep")
    dop: dict[str, Any] = {"rtol": None}
    for rtol in _RTOLS:
        errors = _errors(_dop853(task, inputs, rtol), truth)
        if _matches(errors, bound):
            dop = {"rtol": rtol, "errors": errors}  # (its seconds: timed below)
            break
    say("bench: dispersion RK4 sweep")
    rk4: dict[str, Any] = {"substeps": None}
    for substeps in (1, 2, 4, 8, 16, 32):
        errors = _errors(_rk4(task, inputs, substeps), truth)
        if _matches(errors, bound):
            rk4 = {"substeps": substeps, "steps": substeps * (len(task.times) - 1),
                   "errors": errors}
            break
    # the matched candidates timed in turn, so that the ratios are of one moment of this
    # machine (its speed moves between blocks timed one after the other)
    candidates: dict[str, Callable[[], dict[str, FloatArray]]] = {"perturbation": perturbation}
    if dop["rtol"]:
        candidates["dop853"] = partial(_dop853, task, inputs, dop["rtol"])
    if rk4["substeps"]:
        candidates["rk4"] = partial(_rk4, task, inputs, rk4["substeps"])
    best = {name: found.minimum for name, found in common.measure_together(
        candidates, repeats=repeats, min_time=0.0).items()}
    pert_s = best["perturbation"]
    if dop["rtol"]:
        dop["seconds"] = best["dop853"]
    if rk4["substeps"]:
        rk4["seconds"] = best["rk4"]
    say("bench: GEOS-1 dispersion (fallbacks)")
    geos1 = _geos1(samples)
    say("bench: dispersion on local clusters of 1 and 2 worker processes")
    one = _cluster_rate(scenario, cluster_samples, 1)
    two = _cluster_rate(scenario, cluster_samples, 2)
    environment = {"load_average": list(os.getloadavg()), "cpu_count": os.cpu_count()}
    detail = {
        "scenario": str(path), "samples": samples, "output_points": len(task.times),
        "perturbation_s": pert_s, "perturbation_errors": _errors(pert, truth),
        "matched_bound": bound, "dop853_per_sample": dop, "rk4_vectorised": rk4,
        "batch_path": "attitude_predictor.dispersion._batch (propagate_batch: every "
                      "body's set-up at once, the samples' chains in one compiled loop)",
        "geos1": geos1, "environment": environment}
    nan = float("nan")
    return {
        "dispersion_speedup_vs_dop853": dop["seconds"] / pert_s if dop["rtol"] else nan,
        "dispersion_speedup_vs_dop853_detail": detail,
        "dispersion_speedup_vs_rk4": rk4["seconds"] / pert_s if rk4["substeps"] else nan,
        "dispersion_speedup_vs_rk4_detail": detail,
        "dispersion_samples_per_s": two["samples_per_s"],
        "dispersion_samples_per_s_detail": {"runs": [one, two], "environment": environment},
        "dispersion_scaling_1_to_2_workers": two["samples_per_s"] / one["samples_per_s"],
        "dispersion_scaling_1_to_2_workers_detail": {"runs": [one, two],
                                                     "environment": environment},
    }


if __name__ == "__main__":  # python -m attitude_predictor.bench.dispersion
    import json
    import sys

    figures = dispersion_bench(samples=int(sys.argv[1]) if len(sys.argv) > 1 else 400,
                               log=lambda text: print(text, file=sys.stderr, flush=True))
    print(json.dumps(figures, indent=2, default=float))
