"""``attitude-predictor dispersion SCENARIO --samples N``: a Monte Carlo dispersion.

By default on a local Dask cluster of worker processes (this machine's cores, on
127.0.0.1, no dashboard); ``--scheduler tcp://host:port`` sends the same work to an
existing cluster (its workers need attitude_predictor installed).
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from attitude_predictor.dispersion.outcomes import OUTCOMES

    parser.add_argument("scenario", metavar="SCENARIO", help="scenario YAML with dispersions")
    parser.add_argument("--samples", type=int, required=True, metavar="N")
    parser.add_argument("--seed", type=int, default=0, metavar="S")
    parser.add_argument("--workers", type=int, default=None, metavar="K",
                        help="local worker processes (default: this machine's cores)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="an existing Dask scheduler, tcp://host:port")
    parser.add_argument("--report", default=None, metavar="DIR",
                        help="write report.json, samples.npz and plots to DIR")
    parser.add_argument("--method", choices=("perturbation", "numerical"),
                        default="perturbation")
    parser.add_argument("--main-outcome", choices=OUTCOMES, default="spin_change_rad_s",
                        metavar="NAME", help="outcome of the scatter plot "
                        "(default spin_change_rad_s)")
    parser.add_argument("--chunk-size", type=int, default=None, metavar="C",
                        help="samples per task (default: about 4 chunks per worker)")


def _progress() -> Any:
    if not sys.stderr.isatty():
        return None
    started = time.perf_counter()

    def show(done: int, total: int) -> None:
        width = 30
        filled = int(width * done / total)
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} chunks "
                         f"{time.perf_counter() - started:6.1f} s")
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()
    return show


def run(args: argparse.Namespace) -> int:
    import json

    from distributed import Client

    from attitude_predictor.core.scenario import load_scenario
    from attitude_predictor.dispersion.report import summary, write_report
    from attitude_predictor.dispersion.run import local_cluster, plan, run_dispersion

    if args.samples < 1:
        raise ValueError(f"--samples must be >= 1, got {args.samples}")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    if args.chunk_size is not None and args.chunk_size < 1:
        raise ValueError(f"--chunk-size must be >= 1, got {args.chunk_size}")
    scenario = load_scenario(args.scenario)
    plan(scenario, method=args.method, seed=args.seed, samples=1, chunk_size=1)  # validate
    cluster = None
    try:
        if args.scheduler:
            client = Client(args.scheduler)  # type: ignore[no-untyped-call]
        else:
            cluster = local_cluster(args.workers)
            client = Client(cluster)  # type: ignore[no-untyped-call]
        with client:
            result = run_dispersion(scenario, client=client, samples=args.samples,
                                    seed=args.seed, method=args.method,
                                    chunk_size=args.chunk_size, progress=_progress())
    finally:
        if cluster is not None:
            cluster.close()
    if args.report:
        report = write_report(result, args.report, main_outcome=args.main_outcome,
                              scenario_path=args.scenario)
    else:
        report = summary(result, scenario_path=args.scenario)
    print(json.dumps({k: report[k] for k in ("scenario", "samples", "seed", "workers",
                                             "method", "samples_per_s", "fallbacks",
                                             "rejected_draws", "recomputed_chunks")}))
    for name, stats in report["outcomes"].items():
        p = stats["percentiles"]
        if stats["mean"] is None:
            print(f"{name:<24} no finite values")
            continue
        print(f"{name:<24} mean {stats['mean']: .6e} std {stats['std']:.3e} "
              f"p5 {p['5']: .6e} p50 {p['50']: .6e} p95 {p['95']: .6e}")
    if "limit_crossing" in report:
        lc = report["limit_crossing"]
        print(f"limit crossing probability {lc['probability']:.4f} "
              f"(95 % Wilson {lc['ci_low']:.4f} .. {lc['ci_high']:.4f})")
    return 0
