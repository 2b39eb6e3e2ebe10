"""``attitude-predictor``: command-line front end over the core library.

Subcommands: ``propagate`` (one propagation, a table or JSON), ``paper`` (the
paper's Table 1 for GEOS-1 and Table 2 for HIPPARCOS), and the ones other modules
register (``demo``, ``bench``, ``record``, ``replay``). Errors in the input print one
line and exit 2.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = ["build_parser", "main"]

# Subcommands living in other modules: name -> (module, help). Each module has
# add_arguments(parser) and run(args) -> int; it is imported only when used.
_PLUGINS = {
    "demo": ("attitude_predictor.evaluation.demo", "closed-loop demo: simulator + predictor (ROS)"),
    "bench": ("attitude_predictor.bench", "benchmark against numerical integration"),
    "record": ("attitude_predictor.bag.record_cli", "record a simulated rosbag2 bag"),
    "replay": ("attitude_predictor.bag.replay_cli", "replay a bag through the predictor"),
    "plan": ("attitude_predictor.planning.cli", "manoeuvre planning: burn duration, torque "
             "direction"),
    "dispersion": ("attitude_predictor.dispersion.cli",
                   "Monte Carlo dispersion of a scenario on a Dask cluster"),
}


class _CliError(Exception):
    """A user input error: printed as one line, exit code 2."""


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.replace(",", " ").split()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not a list of numbers: {text!r}") from exc


def _add_propagate(sub: Any) -> None:
    p = sub.add_parser("propagate", help="propagate one initial state",
                       description="Predict rates and attitude; every argument of "
                                   "attitude_predictor.propagate has a flag.")
    p.add_argument("--scenario", help="scenario YAML giving inertia, rates, attitude, torques")
    p.add_argument("--inertia", type=float, nargs="+", metavar="I",
                   help="3 principal moments or 9 tensor numbers, kg m^2")
    p.add_argument("--omega0", type=float, nargs=3, metavar=("WX", "WY", "WZ"),
                   help="initial body rates, rad/s")
    p.add_argument("--q0", type=float, nargs=4, metavar=("X", "Y", "Z", "W"),
                   help="initial attitude quaternion (default identity)")
    p.add_argument("--torque", type=float, nargs=3, metavar=("TX", "TY", "TZ"),
                   help="constant body torque, N m")
    p.add_argument("--torque-step", type=float, nargs=4, action="append",
                   metavar=("T", "TX", "TY", "TZ"),
                   help="a torque schedule entry: from T s on, torque (repeat; zero before)")
    p.add_argument("--times", type=float, nargs="+", metavar="T", help="output times, s")
    p.add_argument("--horizon", type=float, help="output times 0..horizon s (with --step)")
    p.add_argument("--step", type=float, default=1.0, help="output step for --horizon, s")
    p.add_argument("--method", choices=("perturbation", "numerical"), default="perturbation")
    p.add_argument("--rate-order", type=int, default=2, choices=(0, 1, 2))
    p.add_argument("--attitude-order", type=int, default=2, choices=(0, 1, 2))
    p.add_argument("--rectify-interval", type=float, default=None,
                   help="seconds between restarts (default one nutation period; inf: never)")
    p.add_argument("--spin-axis", choices=("auto", "x", "y", "z"), default="auto")
    p.add_argument("--eps-max", type=float, default=0.2)
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=_run_propagate)


def _run_propagate(args: argparse.Namespace) -> int:
    from attitude_predictor import propagate
    from attitude_predictor.core.scenario import load_scenario

    scenario = load_scenario(args.scenario) if args.scenario else None
    inertia = args.inertia or (scenario.inertia if scenario else None)
    omega0 = args.omega0 or (scenario.initial_rates if scenario else None)
    if inertia is None or omega0 is None:
        raise _CliError("give --inertia and --omega0, or a --scenario")
    q0 = args.q0 or (scenario.initial_attitude if scenario else (0.0, 0.0, 0.0, 1.0))
    torque: Any
    if args.torque_step:
        torque = [(s[0], tuple(s[1:])) for s in sorted(args.torque_step, key=lambda s: s[0])]
    elif args.torque:
        torque = args.torque
    elif scenario and scenario.torque_schedule:
        torque = list(scenario.torque_schedule)
    else:
        torque = (0.0, 0.0, 0.0)
    if args.times:
        times = np.asarray(args.times)
    else:
        horizon = args.horizon if args.horizon is not None else (
            scenario.duration if scenario else None)
        if horizon is None:
            raise _CliError("give --times or --horizon (or a --scenario with a duration)")
        if not (args.step > 0 and math.isfinite(horizon) and horizon >= 0):
            raise _CliError("--horizon must be >= 0 and --step > 0")
        count = math.floor(horizon / args.step + 0.5) + 1
        if count > _MAX_OUTPUT_TIMES:
            raise _CliError(f"--horizon {horizon:g} s with --step {args.step:g} s gives {count:g} "
                            f"output times, more than {_MAX_OUTPUT_TIMES}: use a larger --step")
        times = np.arange(0.0, horizon + 0.5 * args.step, args.step)
    result = propagate(
        inertia, omega0, q0, torque, times, method=args.method, rate_order=args.rate_order,
        attitude_order=args.attitude_order, rectify_interval=args.rectify_interval,
        spin_axis=args.spin_axis, eps_max=args.eps_max)
    if args.json:
        eps_note = _eps_note(result.eps)
        print(json.dumps({
            "times": result.times.tolist(), "omega": result.omega.tolist(),
            "quaternion": result.quaternion.tolist(), "spin_rate": result.spin_rate.tolist(),
            "spin_angle": result.spin_angle.tolist(),
            "eps": None if eps_note else result.eps, "valid": result.valid,
            "method_used": result.method_used, "spin_axis": result.spin_axis.tolist(),
            **({"eps_note": eps_note} if eps_note else {}),
        }, allow_nan=False))
        return 0
    print(f"{'t s':>9} {'wx rad/s':>12} {'wy rad/s':>12} {'wz rad/s':>12} "
          f"{'qx':>10} {'qy':>10} {'qz':>10} {'qw':>10}")
    for t, w, q in zip(result.times, result.omega, result.quaternion, strict=True):
        print(f"{t:9.3f} {w[0]:12.6e} {w[1]:12.6e} {w[2]:12.6e} "
              f"{q[0]:10.7f} {q[1]:10.7f} {q[2]:10.7f} {q[3]:10.7f}")
    print(f"method {result.method_used}, eps {result.eps:.4f}, valid {result.valid}, "
          f"{len(result.segments)} segment(s)")
    return 0


_MAX_OUTPUT_TIMES = 10_000_000  # output times of --horizon/--step (8 doubles each, per array)


def _eps_note(eps: float) -> str | None:
    """Why ``eps`` is not a number in the JSON output (it is then null), or None."""
    if math.isfinite(eps):
        return None
    return ("eps is undefined: the spin rate about the spin axis was zero or negative, or "
            "the rates are not a spin (a symmetric body, or a vanishing spin rate); "
            "the numerical propagator was used")


def _add_paper(sub: Any) -> None:
    p = sub.add_parser("paper", help="reproduce the paper's Table 1 (GEOS-1 spin-down) and "
                                     "Table 2 (HIPPARCOS field-of-view shift)")
    p.add_argument("--table", type=int, choices=(1, 2), default=None,
                   help="1: GEOS-1 spin change; 2: HIPPARCOS shift, with the inertia fitted "
                        "to the printed table (default: both)")
    p.add_argument("--scenario", default=None,
                   help="scenario file (default config/scenarios/geos1_manoeuvre.yaml for "
                        "Table 1, config/scenarios/hipparcos_init.yaml for --table 2; "
                        "without --table it is Table 1's)")
    p.add_argument("--method", choices=("numerical", "perturbation"), default="numerical",
                   help="propagator of every Table 2 entry in the fit (default numerical)")
    p.add_argument("--json", action="store_true",
                   help="print JSON instead of a table (without --table: Table 1's rows)")
    p.set_defaults(func=_run_paper)


def _run_paper(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from attitude_predictor.core.scenario import load_scenario
    from attitude_predictor.evaluation.paper import format_table, spin_change_table
    from attitude_predictor.resources import config_path

    one = args.table in (None, 1)
    two = args.table == 2 or (args.table is None and not args.json)
    if one:
        path = args.scenario or config_path("scenarios/geos1_manoeuvre.yaml")
        rows = spin_change_table(load_scenario(path))
        if args.json:
            print(json.dumps([asdict(r) for r in rows], indent=2))
        else:
            print(format_table(rows))
    if two:
        from attitude_predictor.evaluation.paper_table2 import (
            format_table2,
            table2,
            table2_json,
        )

        custom = args.scenario if args.table == 2 else None
        result = table2(load_scenario(custom or config_path("scenarios/hipparcos_init.yaml")),
                        method=args.method)
        if args.json:
            print(json.dumps(table2_json(result), indent=2))
        else:
            print(("\n" if one else "") + format_table2(result))
    return 0


def _add_accuracy(sub: Any) -> None:
    p = sub.add_parser("accuracy", help="accuracy table against the numerical reference")
    p.add_argument("--chained-periods", type=int, default=50,
                   help="nutation periods for the chained-rectification rows")
    p.set_defaults(func=_run_accuracy)


def _run_accuracy(args: argparse.Namespace) -> int:
    from attitude_predictor.evaluation.accuracy import (
        MAX_CHAINED_PERIODS,
        accuracy_table,
        format_accuracy,
    )

    if not 1 <= args.chained_periods <= MAX_CHAINED_PERIODS:
        raise _CliError(f"--chained-periods must be 1..{MAX_CHAINED_PERIODS}, "
                        f"got {args.chained_periods}")
    print(format_accuracy(accuracy_table(chained_periods=args.chained_periods)))
    return 0


# The highest DDS domain id: RTPS ports are 7400 + 250 * domain + offsets (up to 11 + 2 per
# participant), and 7400 + 250 * 233 > 65535 (the ROS 2 "About Domain ID" page: 0..232;
# 0..101 avoids Linux's ephemeral ports).
MAX_DOMAIN_ID = 232


def _check_demo(args: argparse.Namespace) -> None:
    """The demo's domain id (``--domain-id``, else ``ROS_DOMAIN_ID``), before DDS sees it."""
    domain = getattr(args, "domain_id", None)
    source = "--domain-id"
    if domain is None:
        text = os.environ.get("ROS_DOMAIN_ID", "").strip()
        if not text:
            return
        source = "ROS_DOMAIN_ID (the demo's domain when --domain-id is not given)"
        try:
            domain = int(text)
        except ValueError:
            raise _CliError(f"{source} must be an integer 0..{MAX_DOMAIN_ID}, "
                            f"got {text!r}") from None
    if not 0 <= domain <= MAX_DOMAIN_ID:
        raise _CliError(f"{source} must be 0..{MAX_DOMAIN_ID} (DDS maps a domain to UDP ports "
                        f"7400 + 250 x domain; 0..101 is safe on Linux), got {domain}")


# Checks of a subcommand's arguments before it runs (plugins parse their own flags).
_CHECKS: dict[str, Callable[[argparse.Namespace], None]] = {"demo": _check_demo}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; a plugin subcommand's flags are loaded only when it is ``command``."""
    parser = argparse.ArgumentParser(
        prog="attitude-predictor",
        description="Attitude prediction with van der Ha's perturbation solution.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_propagate(sub)
    _add_paper(sub)
    _add_accuracy(sub)
    for name, (module, help_text) in _PLUGINS.items():
        p = sub.add_parser(name, help=help_text)
        p.set_defaults(func=_plugin(module), plugin=module)
        if name == command:
            importlib.import_module(module).add_arguments(p)
    return parser


def _plugin(module: str) -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        return int(importlib.import_module(module).run(args))
    return run


def main(argv: Sequence[str] | None = None) -> int:
    from attitude_predictor.core.reference import StepBudgetExceeded

    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(argv[0] if argv else None).parse_args(argv)
    try:
        check = _CHECKS.get(args.command)
        if check is not None:
            check(args)
        return int(args.func(args))
    except (_CliError, ValueError, FileNotFoundError, StepBudgetExceeded) as exc:
        print(f"attitude-predictor {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
