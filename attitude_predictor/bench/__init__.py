"""``attitude-predictor bench [--quick] [--json OUT]``: the analytical forecast against
numerical integration at matched accuracy, batch throughput, cost growth, node latency.

Sections: (a) :mod:`.single` one forecast, (b) :mod:`.batch` 10,000 states,
(c) :mod:`.growth` cost against points and horizon, (d) :mod:`.node` predictor_node
in process. Every timing is the median of repeats, with its spread in the details.
``--json`` writes the headline figures, each a float, and a ``<key>_detail`` object for
each (matched errors, tolerances, cases; the cost growth sits in the single-forecast
detail, the machine and load in every detail).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["FULL", "KEYS", "QUICK", "SECTIONS", "BenchConfig", "add_arguments", "run",
           "run_bench"]

KEYS = (
    "single_forecast_speedup_vs_dop853",
    "single_forecast_speedup_vs_rk4",
    "batch_points_per_s",
    "batch_speedup_vs_rk4",
    "node_p99_rectify_ms_1khz",
    "node_p99_forecast_ms_1khz",
    "node_p99_rectify_ms_1khz_filter",  # rectification: filter
    "node_p99_forecast_ms_1khz_filter",
    "plan_torque_direction_speedup_vs_dop853",  # bench/plan.py
    "plan_burn_duration_speedup_vs_dop853",
    # the speed section (attitude_predictor.bench.speed)
    "new_body_ms",
    "batch_new_body_us",
    "single_forecast_speedup_vs_compiled_rk4",
    "single_forecast_default_speedup_vs_compiled_rk4",
    "single_forecast_default_speedup_vs_dop853",
    "propagate_call_speedup_vs_dop853",
    "long_horizon_speedup_vs_compiled_rk4",
    "error_estimate_overhead",
    "batch_points_per_s_all_cores",
    "batch_speedup_vs_compiled_rk4",
    "fallback_forecast_ms",
    # the node section (attitude_predictor.bench.node)
    "node_lost_1khz",
    "node_lost_2khz",
    "node_startup_s",
    "node_transport_p99_ms_1khz",  # the floor under the node's latencies
    # forecast uncertainty (attitude_predictor.bench.uncertainty)
    "covariance_forecast_overhead",
)


@dataclass(frozen=True)
class BenchConfig:
    """Sizes and repeats of one bench run."""

    repeats: int = 7
    min_time: float = 0.05
    batch_states: int = 10_000
    batch_subsample: int = 20
    batch_repeats: int = 3
    growth_points: tuple[int, ...] = (10, 100, 1_000, 10_000, 100_000)
    growth_periods: tuple[int, ...] = (1, 3, 10, 30, 100)
    node_runs: tuple[tuple[str, float, float], ...] = (  # method, IMU Hz, seconds
        ("perturbation", 1000.0, 60.0), ("perturbation", 2000.0, 60.0),
        ("perturbation", 100.0, 10.0), ("numerical", 100.0, 5.0), ("numerical", 1000.0, 5.0))
    node_warm_up_s: float = 0.3
    order_variant: bool = True  # also the other attitude order (1 or 2; details only)
    plan_samples: int = 72  # torque angles scanned by the planning benchmark
    plan_repeats: int = 3
    # starts of the real executable for node_startup_s (the median: the middleware's
    # discovery adds 0.1 to 3 s depending on the peers' announcement phase)
    startup_runs: int = 3


FULL = BenchConfig()
QUICK = BenchConfig(repeats=5, min_time=0.02, batch_states=2_000, batch_subsample=5,
                    batch_repeats=2, growth_points=(10, 100, 1_000, 10_000),
                    growth_periods=(1, 10),
                    node_runs=(("perturbation", 1000.0, 10.0), ("perturbation", 2000.0, 10.0),
                               ("numerical", 100.0, 1.0)),
                    order_variant=False, plan_samples=24, plan_repeats=2)


def _speed(config: BenchConfig) -> dict[str, Any]:
    from attitude_predictor.bench import speed

    return speed.speed_section(quick=config is not FULL, states=config.batch_states,
                               repeats=max(1, min(config.repeats, 7)),
                               min_time=config.min_time)


# Further sections: each a callable taking the config and returning JSON-ready figures
# (``<key>`` floats and ``<key>_detail`` objects), merged into the results in order.
SECTIONS: list[Callable[[BenchConfig], dict[str, Any]]] = [_speed]


def _uncertainty(config: BenchConfig) -> dict[str, Any]:
    from attitude_predictor.bench import uncertainty

    return uncertainty.covariance_overhead(repeats=max(3, min(config.repeats, 7)),
                                           calls=20 if config is not FULL else 50)


SECTIONS.append(_uncertainty)


# ``--section``: one section alone, by name
SECTION_NAMES = {"speed": _speed, "uncertainty": _uncertainty}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true",
                        help="smaller sizes and fewer repeats (under a minute)")
    parser.add_argument("--json", metavar="OUT", help="write the figures as JSON to OUT")
    parser.add_argument("--section", choices=sorted(SECTION_NAMES), default=None,
                        help="run one section only: speed (new bodies, the single forecast "
                        "against DOP853 and a compiled RK4, long horizons, the error "
                        "estimate's cost, the batch API, the fallback) or uncertainty "
                        "(covariance_forecast_overhead)")


def _check_output(path: str) -> None:
    """Refuse an unwritable ``--json`` path before the run, not after it."""
    out = os.path.abspath(path)
    parent = os.path.dirname(out)
    if os.path.isdir(out):
        raise ValueError(f"--json {path}: is a folder; give a file name, e.g. {path}/bench.json")
    if not os.path.isdir(parent):
        raise ValueError(f"--json {path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK) or (os.path.exists(out) and not os.access(out, os.W_OK)):
        raise ValueError(f"--json {path}: not writable")


def run(args: argparse.Namespace) -> int:
    if args.json:
        _check_output(args.json)
    config = QUICK if args.quick else FULL
    started = time.perf_counter()
    command = "attitude-predictor bench" + (" --quick" if args.quick else "")
    if getattr(args, "section", None):
        results = _public_batch_key(SECTION_NAMES[args.section](config))
        results = {key: _floats(value) for key, value in results.items()}
        print(f"{command} --section {args.section}: load {_load()}")
        for key, value in results.items():
            if not key.endswith("_detail"):
                print(f"{key:48s} {value:.4g}" if isinstance(value, (int, float)) else
                      f"{key:48s} {value}")
        print(f"(bench took {time.perf_counter() - started:.1f} s)")
        _write_json(args.json, results)
        return 0
    results = run_bench(config, log=lambda text: print(text, file=sys.stderr, flush=True))
    from attitude_predictor.bench import dispersion  # (e) Monte Carlo dispersion

    results.update(_floats(dispersion.dispersion_bench(
        **dispersion.sizes(quick=args.quick),
        log=lambda text: print(text, file=sys.stderr, flush=True))))
    _print_table(results, command=command)
    print(f"(bench took {time.perf_counter() - started:.1f} s)")
    _write_json(args.json, results)
    return 0


def _write_json(path: str | None, results: dict[str, Any]) -> None:
    if path:
        with open(path, "w", encoding="utf-8") as out:
            json.dump(results, out, indent=2, allow_nan=True)
            out.write("\n")


def _public_batch_key(results: dict[str, Any]) -> dict[str, Any]:
    """``batch_points_per_s`` is the public batch API's figure (the speed section's);
    the forecast batch's own figure goes into its detail when both are there."""
    if "batch_points_per_s_propagate_batch" in results:
        detail = results.pop("batch_points_per_s_propagate_batch_detail")
        if "batch_points_per_s" in results:
            results["batch_points_per_s_detail"]["forecast_batch_points_per_s"] = results[
                "batch_points_per_s"]
        else:
            results["batch_points_per_s_detail"] = detail
        results["batch_points_per_s"] = results.pop("batch_points_per_s_propagate_batch")
    return results


def run_bench(config: BenchConfig, *, log: Callable[[str], None] | None = None
              ) -> dict[str, Any]:
    """All four sections; the JSON object (:data:`KEYS` and their ``_detail`` objects)."""
    from attitude_predictor.bench import batch, common, growth, node, single

    say = log or (lambda _text: None)
    environment = _environment()
    say("bench: (a) single forecast")
    cases = {case.name: single.single_forecast(case, repeats=config.repeats,
                                               min_time=config.min_time)
             for case in common.CASES}
    major = common.CASES[0]
    variant = 1 if common.forecaster(major).attitude_order == 2 else 2  # the other order
    order_variant = ({"attitude_order": variant, "cases": {
        case.name: single.single_forecast(case, repeats=config.repeats,
                                          min_time=config.min_time, attitude_order=variant)
        for case in common.CASES}} if config.order_variant else None)
    say("bench: (b) batch")
    batched = batch.batch_forecast(major, states=config.batch_states,
                                   subsample=config.batch_subsample,
                                   repeats=config.batch_repeats)
    batched_variant = (batch.batch_forecast(major, states=config.batch_states,
                                            subsample=config.batch_subsample,
                                            repeats=config.batch_repeats,
                                            attitude_order=variant)
                       if config.order_variant else None)
    say("bench: (c) cost growth")
    rtol = cases[major.name]["dop853"]["rtol"]
    cost = {"case": major.name, "dop853_rtol": rtol,
            "points": growth.cost_vs_points(major, config.growth_points, rtol,
                                            repeats=config.repeats, min_time=config.min_time),
            "horizon": growth.cost_vs_horizon(major, config.growth_periods, rtol,
                                              repeats=max(3, config.repeats // 2),
                                              min_time=config.min_time)}
    say("bench: (d) node")
    node_runs = _node_runs(node.node_latency, config)
    floor = _transport_floor(config)
    fast = next((r for r in node_runs if r.get("method") == "perturbation"
                 and r.get("imu_rate_hz") == 1000.0 and "error" not in r), None)
    double = next((r for r in node_runs if r.get("method") == "perturbation"
                   and r.get("imu_rate_hz") == 2000.0 and "error" not in r), None)
    try:
        starts = [node.node_startup() for _ in range(max(1, config.startup_runs))]
        median = statistics.median(run["startup_s"] for run in starts)
        startup: dict[str, Any] = {
            **min(starts, key=lambda run: abs(run["startup_s"] - median)),
            "startup_s": median, "runs": starts,
            "statistic": f"median of {len(starts)} starts"}
    except Exception as exc:  # a ROS problem must not lose the other sections
        startup = {"error": f"{type(exc).__name__}: {exc}", "startup_s": math.nan}
    environment["load_average_end"] = _load()

    single_definition = (
        "Propagator.propagate, default orders (input checks, frame mapping, rectification, "
        "validity check, 100 points over one nutation period, body frame, angular "
        "acceleration; no truncation-error estimate) against "
        "scipy DOP853 (solve_ivp, t_eval, plain numpy RHS) at the loosest rtol in 1e-1.."
        "1e-10 (atol = rtol * 1e-3) whose max attitude error is <= the perturbation "
        "solution's, and fixed-step RK4 at the largest matching step; the smaller of the "
        "major- and minor-axis speedups")
    results: dict[str, Any] = {
        "single_forecast_speedup_vs_dop853": min(c["speedup_vs_dop853"]
                                                 for c in cases.values()),
        "single_forecast_speedup_vs_dop853_detail": {
            "definition": single_definition, "cases": cases,
            "other_attitude_order": order_variant, "cost_growth": cost,
            "environment": environment},
        "single_forecast_speedup_vs_rk4": min(c["speedup_vs_rk4"] for c in cases.values()),
        "single_forecast_speedup_vs_rk4_detail": {
            "definition": single_definition,
            "cases": {name: {"perturbation_s": c["perturbation"]["time"]["median_s"],
                             "perturbation_attitude_error_rad":
                                 c["perturbation"]["attitude_error_rad"],
                             "rk4": c["rk4"], "speedup_vs_rk4": c["speedup_vs_rk4"]}
                      for name, c in cases.items()},
            "environment": environment},
        "batch_points_per_s": batched["perturbation"]["points_per_s"],
        "batch_points_per_s_detail": {**batched, "other_attitude_order": batched_variant,
                                      "environment": environment},
        "batch_speedup_vs_rk4": batched["speedup_vs_rk4"],
        "batch_speedup_vs_rk4_detail": {
            "perturbation_s": batched["perturbation"]["time"]["median_s"],
            "perturbation_attitude_error_rad": batched["perturbation"]["attitude_error_rad"],
            "rk4_vectorised": batched["rk4_vectorised"],
            "dop853_per_state": batched["dop853_per_state"],
            "speedup_vs_dop853": batched["speedup_vs_dop853"],
            "states": batched["states"], "environment": environment},
        "node_p99_rectify_ms_1khz": (fast["rectify_latency"]["p99_ms"] if fast
                                     else math.nan),
        "node_p99_rectify_ms_1khz_detail": {"runs": node_runs, "environment": environment},
        "node_p99_forecast_ms_1khz": (fast["forecast_latency"]["p99_ms"] if fast
                                      else math.nan),
        "node_p99_forecast_ms_1khz_detail": {
            "run": fast, "definition": "feeder publish time (header stamp, wall clock, a "
            "feeder in a separate process) to ~/forecast handed to the middleware, forecasts "
            "of 101 points at forecast_rate 10 Hz, error estimate on",
            "environment": environment},
        "node_transport_p99_ms_1khz": float(floor["latency"]["p99_ms"]) if "latency" in floor
        else math.nan,
        "node_transport_p99_ms_1khz_detail": {**floor, "environment": environment},
        "node_lost_1khz": float(fast["lost"]) if fast else math.nan,
        "node_lost_1khz_detail": {"run": fast, "environment": environment},
        "node_lost_2khz": float(double["lost"]) if double else math.nan,
        "node_lost_2khz_detail": {"run": double, "environment": environment},
        "node_startup_s": float(startup["startup_s"]),
        "node_startup_s_detail": {**startup, "environment": environment},
    }
    results.update(_filter_node(config, environment))
    from attitude_predictor.bench import plan
    results.update(plan.plan_bench(samples=config.plan_samples, repeats=config.plan_repeats,
                                   log=say, environment=environment))
    for section in SECTIONS:
        say(f"bench: {getattr(section, '__name__', 'section').strip('_')}")
        results.update(section(config))
    results = _public_batch_key(results)  # the public batch API, one core
    return {key: _floats(value) for key, value in results.items()}


def _filter_node(config: BenchConfig, environment: dict[str, Any]) -> dict[str, Any]:
    """The node at 1 kHz with ``rectification: filter`` (the error-state Kalman update):
    keys ``node_p99_rectify_ms_1khz_filter`` / ``node_p99_forecast_ms_1khz_filter``."""
    from attitude_predictor.bench import node

    duration = max((d for m, r, d in config.node_runs if r == 1000.0), default=2.0)
    runs = _node_runs(lambda **kw: node.node_latency(**kw, parameters={
        "rectification": "filter"}), dataclasses.replace(
            config, node_runs=(("perturbation", 1000.0, duration),)))
    run = runs[0]
    ok = "error" not in run
    detail = {"run": run, "definition": "as node_p99_rectify_ms_1khz / "
              "node_p99_forecast_ms_1khz, the node with rectification: filter (default "
              "filter parameters, no bias states)", "environment": environment}
    return {"node_p99_rectify_ms_1khz_filter": (run["rectify_latency"]["p99_ms"] if ok
                                                else math.nan),
            "node_p99_rectify_ms_1khz_filter_detail": detail,
            "node_p99_forecast_ms_1khz_filter": (run["forecast_latency"]["p99_ms"] if ok
                                                 else math.nan),
            "node_p99_forecast_ms_1khz_filter_detail": detail}


def _transport_floor(config: BenchConfig) -> dict[str, Any]:
    """:func:`node.transport_floor` at 1 kHz for as long as the 1 kHz node run, right
    after it (key ``node_transport_p99_ms_1khz``)."""
    from attitude_predictor.bench import node

    duration = max((d for m, r, d in config.node_runs if r == 1000.0), default=2.0)
    try:
        return node.transport_floor(rate_hz=1000.0, duration_s=duration,
                                    warm_up_s=config.node_warm_up_s)
    except Exception as exc:  # a ROS problem must not lose the other sections
        return {"error": f"{type(exc).__name__}: {exc}"}


def _node_runs(latency: Callable[..., dict[str, Any]], config: BenchConfig
               ) -> list[dict[str, Any]]:
    runs = []
    for method, rate, duration in config.node_runs:
        try:
            runs.append(latency(rate_hz=rate, duration_s=duration, method=method,
                                warm_up_s=config.node_warm_up_s))
        except Exception as exc:  # a ROS problem must not lose the other sections
            runs.append({"method": method, "imu_rate_hz": rate,
                         "error": f"{type(exc).__name__}: {exc}"})
    return runs


def _floats(value: Any) -> Any:
    """numpy scalars to Python numbers, recursively (json.dump takes only those)."""
    if isinstance(value, dict):
        return {k: _floats(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_floats(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        return value.item()
    return value


def _load() -> list[float] | None:
    try:
        return [float(v) for v in os.getloadavg()]
    except OSError:
        return None


def _environment() -> dict[str, Any]:
    import numba
    import numpy
    import scipy

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as info:
            cpu = next((line.split(":", 1)[1].strip() for line in info
                        if line.startswith("model name")), cpu)
    except OSError:
        pass
    return {"cpu": cpu, "cpu_count": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version(), "numpy": numpy.__version__,
            "scipy": scipy.__version__, "numba": numba.__version__,
            "load_average_start": _load()}


def _print_table(results: dict[str, Any], *, command: str) -> None:
    single = results["single_forecast_speedup_vs_dop853_detail"]
    env = single["environment"]
    print(f"{command}: {env['cpu']} ({env['cpu_count']} cores), load {env['load_average_start']}"
          f" -> {env['load_average_end']}")
    print(f"{'case':8s} {'eps':>6s} {'pert us':>8s} {'err rad':>9s} {'DOP853 rtol':>11s} "
          f"{'us':>7s} {'x':>6s} {'RK4 steps':>9s} {'us':>7s} {'x':>6s}")
    for name, c in single["cases"].items():
        print(f"{name:8s} {c['eps']:6.3f} {c['perturbation']['time']['median_s'] * 1e6:8.1f} "
              f"{c['perturbation']['attitude_error_rad']:9.2e} {c['dop853']['rtol']:11.0e} "
              f"{c['dop853']['time']['median_s'] * 1e6:7.0f} {c['speedup_vs_dop853']:6.1f} "
              f"{c['rk4']['steps']:9d} {c['rk4']['median_s'] * 1e6:7.0f} "
              f"{c['speedup_vs_rk4']:6.1f}")
    for key in KEYS + tuple(k for k in results if k not in KEYS and not k.endswith("_detail")):
        value = results[key]
        print(f"{key:48s} {value:.4g}" if isinstance(value, (int, float)) else
              f"{key:48s} {value}")
    growth = single["cost_growth"]
    print("points:  " + "  ".join(f"{r['points']}: {r['perturbation_s'] * 1e6:.0f} us "
                                   f"(x{r['speedup_vs_dop853']:.0f})" for r in growth["points"]))
    print("horizon: " + "  ".join(f"{r['nutation_periods']} T: {r['perturbation_s'] * 1e3:.2f} ms"
                                  f" (x{r['speedup_vs_dop853']:.0f})" for r in growth["horizon"]))
    for run in results["node_p99_rectify_ms_1khz_detail"]["runs"]:
        if "error" in run:
            print(f"node {run['method']} {run['imu_rate_hz']:.0f} Hz: {run['error']}")
            continue
        print(f"node {run['method']:12s} {run['imu_rate_hz']:6.0f} Hz: rectify p50/p99 "
              f"{run['rectify_latency']['p50_ms']:.2f}/{run['rectify_latency']['p99_ms']:.2f} ms,"
              f" forecast p50/p99 {run['forecast_latency']['p50_ms']:.2f}/"
              f"{run['forecast_latency']['p99_ms']:.2f} ms, cpu/msg "
              f"{run['process_cpu_us_per_message']:.0f} us, lost {run['lost']}, queue growth "
              f"{run['queue_growth']}")
