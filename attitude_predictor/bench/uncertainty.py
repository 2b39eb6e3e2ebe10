"""Bench section: what a forecast covariance costs (``covariance_forecast_overhead``).

A single default forecast (``propagate()``, 100 points over one nutation period,
truncation-error estimate on) with every uncertainty input given (initial rates and
attitude, relative inertia, torque magnitude and direction: 6 inertia sigma points, 6
linearised columns and the exact attitude block) against the same forecast without;
the key is the largest (worst) of the major- and minor-axis ratios of the median times
and the node's. The node's (``node`` in the details): the predictor node's own forecast
path (``Forecaster.compute``, the covariance at the horizon alone as the node publishes
it; the defaults of ``config/predictor.yaml``: 101 points, error estimate on;
``inertia_stddev`` 0.02, torque 3 % and 1 degree, a torque commanded): the requests of
consecutive measurements, each state with its measurement covariances, against the
same requests from the states without them; each call a new request, as each
forecast is in the node (its propagation included). The details hold the
measurement-only case (rates and attitude: 3 linearised columns and the attitude
block), the CPU-time ratios (insensitive to other processes on a loaded machine) and
the load.
"""

from __future__ import annotations

import dataclasses
import itertools
import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np

import attitude_predictor as ap
from attitude_predictor.bench import common
from attitude_predictor.core.rigid_body import RigidBody

__all__ = ["UNCERTAINTY", "covariance_overhead"]

# the bench's uncertainty inputs: a gyro of 1e-4 rad/s and a star tracker of 1e-3 rad
# (1-sigma per axis), inertia 2 %, torque 3 % in magnitude and 1 degree in direction
UNCERTAINTY: dict[str, Any] = {
    "omega0_covariance": np.eye(3) * 1e-4**2, "q0_covariance": np.eye(3) * 1e-3**2,
    "inertia_stddev": 0.02, "torque_stddev": (0.03, 0.0175)}
MEASUREMENT_ONLY = {k: UNCERTAINTY[k] for k in ("omega0_covariance", "q0_covariance")}
# the node's forecasts: requests of this many consecutive measurements, cycled
NODE_REQUESTS = 8


def _median_pair(with_fn: Callable[[], object], without_fn: Callable[[], object],
                 repeats: int, calls: int) -> dict[str, float]:
    """Median seconds per call (wall and CPU) of both, interleaved repeat by repeat."""
    with_fn(), without_fn()
    wall: dict[str, list[float]] = {"with": [], "without": []}
    cpu: dict[str, list[float]] = {"with": [], "without": []}
    for _ in range(repeats):
        for name, fn in (("with", with_fn), ("without", without_fn)):
            start, start_cpu = time.perf_counter(), time.thread_time()
            for _ in range(calls):
                fn()
            cpu[name].append((time.thread_time() - start_cpu) / calls)
            wall[name].append((time.perf_counter() - start) / calls)
    out = {f"{name}_s": float(np.median(v)) for name, v in wall.items()}
    out.update({f"{name}_cpu_s": float(np.median(v)) for name, v in cpu.items()})
    out["ratio"] = out["with_s"] / out["without_s"]
    out["cpu_ratio"] = out["with_cpu_s"] / out["without_cpu_s"]
    return out


def _node_forecasts() -> tuple[Callable[[], object], Callable[[], object]]:
    """The node's forecast with the state's covariances and without them (module
    docstring): two forecasters, each cycling through the same :data:`NODE_REQUESTS`
    requests of consecutive measurements (with their covariances, and the same
    stripped of them). Each call is a new request, as each forecast is in the node:
    its propagation runs (a forecaster keeps the propagation of one request only)."""
    from attitude_predictor.core.online import (
        ImuMeasurement,
        OnlinePredictor,
        PredictorConfig,
        TorqueCommand,
    )

    config = PredictorConfig(inertia_stddev=(0.02,), torque_magnitude_stddev=0.03,
                             torque_direction_stddev=0.0175)
    predictor = OnlinePredictor(config)
    body = RigidBody.from_inertia(config.inertia)
    spin = 1.0 * body.axes[:, int(np.argmax(body.moments))]
    epoch = 1_765_000_000 * 10**9
    predictor.add_torque_command(
        TorqueCommand(stamp_ns=epoch, torque=0.05 * body.axes[:, 0],
                      frame_id=config.body_frame_id),
        now_ns=epoch)
    requests = []
    for k in range(NODE_REQUESTS + 1):
        t = epoch + k * 10**7
        predictor.add_imu(ImuMeasurement(stamp_ns=t, rates=spin + np.array([0.02, -0.01, 0.0]),
                                         orientation_known=False,
                                         frame_id=config.body_frame_id), now_ns=t)
        request = predictor.forecast_request()
        if k > 0:  # (from the second on: a state that has its covariances)
            if request is None or request.last.rate_covariance is None:
                raise RuntimeError("the node's forecast has no state to start from")
            requests.append(request)
    bare = [dataclasses.replace(r, last=dataclasses.replace(
        r.last, rate_covariance=None, attitude_covariance=None)) for r in requests]
    with_cov = predictor.forecaster(horizon_covariance_only=True)
    without_cov = OnlinePredictor(config).forecaster(horizon_covariance_only=True)
    for forecaster, reqs, covariance in ((with_cov, requests, True),
                                         (without_cov, bare, False)):
        for req in reqs:
            forecast = forecaster.compute(req)
            if forecast is None or (forecast.rate_covariance is not None) != covariance:
                raise RuntimeError("the node's forecast did not come out as measured")
    with_next, without_next = itertools.cycle(requests).__next__, itertools.cycle(bare).__next__
    return (lambda: with_cov.compute(with_next())), (lambda: without_cov.compute(without_next()))


def covariance_overhead(*, repeats: int = 7, calls: int = 50) -> dict[str, Any]:
    """The ``covariance_forecast_overhead`` key and its detail."""
    load_start = os.getloadavg()
    cases: dict[str, Any] = {}
    for case in common.CASES:
        times = np.linspace(0.0, common.nutation_period(case), 100)

        def without(case: common.Case = case, times: np.ndarray = times) -> object:
            return ap.propagate(case.inertia, case.omega0, case.q0, case.torque, times)

        def full(case: common.Case = case, times: np.ndarray = times) -> object:
            return ap.propagate(case.inertia, case.omega0, case.q0, case.torque, times,
                                **UNCERTAINTY)

        def measurement(case: common.Case = case, times: np.ndarray = times) -> object:
            return ap.propagate(case.inertia, case.omega0, case.q0, case.torque, times,
                                **MEASUREMENT_ONLY)

        cases[case.name] = {"all_inputs": _median_pair(full, without, repeats, calls),
                            "measurement_only": _median_pair(measurement, without, repeats,
                                                             calls)}
    node = _median_pair(*_node_forecasts(), repeats, calls)
    worst = max([c["all_inputs"]["ratio"] for c in cases.values()] + [node["ratio"]])
    return {
        "covariance_forecast_overhead": worst,
        "covariance_forecast_overhead_detail": {
            "definition": "propagate() with omega0_covariance, q0_covariance, "
            "inertia_stddev (relative) and torque_stddev over the same call without "
            "(default settings, 100 points over one nutation period), median seconds "
            "per call, interleaved; the largest of the major- and minor-axis ratios and "
            "the node's (its forecast path with the state's covariances, inertia 2 %, "
            "torque 3 % and 1 deg, over the same request without them)",
            "target": 5.0, "uncertainty": {k: np.asarray(v).tolist()
                                           for k, v in UNCERTAINTY.items()},
            "cases": cases, "node": node, "load_average_start": list(load_start),
            "load_average_end": list(os.getloadavg())},
    }
