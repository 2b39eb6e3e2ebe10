"""``attitude-predictor plan``: manoeuvre planning from a scenario file.

``plan burn-duration SCENARIO --target-spin-rpm R``: how long to fire the scenario's
first torque to keep R rpm. ``plan torque-direction SCENARIO --window S``: the torque
direction in a body plane minimising an objective at the end of the window over the
initial states (the scenario's, or ``--omega0`` / ``--transverse-deg-h``, repeated).
Each prints a table (or ``--json``) and writes a PNG of the objective against the
decision variable (``--plot PATH``; default ``out/plan/<problem>.png``; ``--no-plot``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
from dataclasses import asdict
from typing import Any

import numpy as np

__all__ = ["add_arguments", "run"]

RPM = 2.0 * math.pi / 60.0  # rad/s per rpm
ARCMIN = math.pi / (180.0 * 60.0)  # rad per arcmin
DEG_PER_H = math.pi / (180.0 * 3600.0)  # rad/s per deg/h


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="problem", required=True, metavar="PROBLEM")
    burn = sub.add_parser("burn-duration", help="burn duration for a target spin rate")
    burn.add_argument("scenario", metavar="SCENARIO", help="scenario YAML")
    burn.add_argument("--target-spin-rpm", type=float, required=True, metavar="R",
                      help="spin rate to keep after the burn, rpm")
    burn.add_argument("--variant", help="use this variant of the scenario")
    burn.add_argument("--torque", type=float, nargs=3, metavar=("TX", "TY", "TZ"),
                      help="burn torque, N m body (default: the scenario's first torque)")
    burn.add_argument("--tolerance", type=float, default=0.005,
                      help="relative accuracy of the spin change (default 0.005)")
    burn.add_argument("--rectify-interval", type=float, default=None,
                      help="s (default: chosen for the tolerance)")
    burn.add_argument("--scan", type=int, default=31,
                      help="durations tabulated for the plot (default 31; 0: none)")
    _common(burn, "burn_duration")
    direction = sub.add_parser("torque-direction", help="best torque direction in a plane")
    direction.add_argument("scenario", metavar="SCENARIO", help="scenario YAML")
    direction.add_argument("--window", type=float, default=None, metavar="S",
                           help="objective at the end of this window, s (default: the "
                                "scenario's duration)")
    direction.add_argument("--variant", help="use this variant of the scenario")
    direction.add_argument("--magnitude", type=float, default=None,
                           help="torque magnitude, N m (default: the scenario's first torque)")
    direction.add_argument("--plane", nargs=2, default=("x", "y"), choices=("x", "y", "z"),
                           metavar=("A", "B"), help="body plane; angle from A towards B")
    direction.add_argument("--objective", default="scan_shift",
                           choices=("scan_shift", "spin_axis_drift", "transverse_rate",
                                    "nutation"))
    direction.add_argument("--aggregate", default="max", choices=("max", "mean"))
    direction.add_argument("--half-basic-angle-deg", type=float, default=29.0,
                           help="scan_shift: half the basic angle, deg (default 29)")
    direction.add_argument("--omega0", type=float, nargs=3, action="append",
                           metavar=("WX", "WY", "WZ"),
                           help="an initial body rate, rad/s (repeat for several)")
    direction.add_argument("--transverse-deg-h", type=float, nargs=2, action="append",
                           metavar=("WX", "WY"),
                           help="an initial state: these transverse rates (deg/h) and the "
                                "scenario's spin rate (repeat for several)")
    direction.add_argument("--samples", type=int, default=72, help="angles scanned")
    direction.add_argument("--angle-range-deg", type=float, nargs=2, metavar=("LO", "HI"),
                           help="search only these angles, deg (default the full circle)")
    _common(direction, "torque_direction")


def _common(parser: argparse.ArgumentParser, name: str) -> None:
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--plot", default=os.path.join("out", "plan", f"{name}.png"),
                        metavar="PATH", help=f"PNG of the scan (default out/plan/{name}.png)")
    parser.add_argument("--no-plot", action="store_true", help="write no plot")
    parser.set_defaults(plan_name=name)


def _scenario(args: argparse.Namespace) -> Any:
    from attitude_predictor.core.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if args.variant:
        if args.variant not in scenario.variants:
            raise ValueError(f"scenario {args.scenario} has no variant {args.variant!r} "
                             f"(it has: {', '.join(scenario.variants) or 'none'})")
        scenario = scenario.variants[args.variant]
    return scenario


def run(args: argparse.Namespace) -> int:
    if args.problem == "burn-duration":
        return _burn(args)
    return _direction(args)


def _burn(args: argparse.Namespace) -> int:
    from attitude_predictor.planning import burn_duration

    scenario = _scenario(args)
    torque = tuple(args.torque) if args.torque else scenario.torque_at(0.0)
    if not any(torque):
        raise ValueError("the scenario has no torque at t = 0; give --torque")
    settings: dict[str, Any] = {"spin_axis": scenario.spin_axis}
    if args.rectify_interval is not None:
        settings["rectify_interval"] = args.rectify_interval
    if not (args.target_spin_rpm > 0 and math.isfinite(args.target_spin_rpm)):
        raise ValueError(f"--target-spin-rpm must be > 0; got {args.target_spin_rpm}")
    result = burn_duration(scenario.inertia, scenario.initial_rates, scenario.initial_attitude,
                           torque, args.target_spin_rpm * RPM, tolerance=args.tolerance,
                           scan=max(args.scan, 0), **settings)
    plot = None if args.no_plot or not result.durations else args.plot
    if plot:
        _plot(plot, [d for d in result.durations],
              [r / RPM for r in result.spin_rates], result.duration,
              xlabel="burn duration, s", ylabel="mean spin rate after the burn, rpm",
              title=f"{scenario.name}: burn duration for {args.target_spin_rpm:g} rpm",
              target=args.target_spin_rpm)
    if args.json:
        out = asdict(result)
        out.update(scenario=scenario.name, target_spin_rpm=args.target_spin_rpm,
                   predicted_spin_rpm=result.predicted_spin_rate / RPM,
                   achieved_spin_rpm=result.achieved_spin_rate / RPM, plot=plot)
        print(json.dumps(out, indent=2))
        return 0
    change = result.target_spin_rate - result.initial_spin_rate
    print(f"burn duration: {scenario.name}, torque {_vec(torque)} N m, "
          f"from {result.initial_spin_rate / RPM:.4f} rpm to {args.target_spin_rpm:g} rpm "
          f"(change {change / RPM:+.4f} rpm)")
    print(f"  duration                {result.duration:12.3f} s")
    print(f"  predicted spin rate     {result.predicted_spin_rate / RPM:12.5f} rpm "
          "(perturbation solution, mean over one nutation period after the burn)")
    print(f"  achieved spin rate      {result.achieved_spin_rate / RPM:12.5f} rpm "
          "(numerical reference, DOP853)")
    print(f"  spin-change error       {100 * result.achieved_relative_error:+12.3f} % "
          f"(tolerance {100 * result.tolerance:g} %): "
          f"{'verified' if result.verified else 'NOT VERIFIED'}")
    print(f"  residual nutation       {math.degrees(result.residual_nutation_rad):12.3f} deg")
    interval = ("one nutation period" if result.rectify_interval is None
                else f"{result.rectify_interval:.4g} s")
    print(f"  rectify interval {interval}, eps {result.eps:.3f}, "
          f"{result.evaluations} evaluations")
    if plot:
        print(f"plot: {plot}")
    return 0 if result.verified else 1


def _direction(args: argparse.Namespace) -> int:
    from attitude_predictor.planning import torque_direction

    scenario = _scenario(args)
    window = args.window if args.window is not None else scenario.duration
    magnitude = (args.magnitude if args.magnitude is not None
                 else float(np.linalg.norm(scenario.torque_at(0.0))))
    if not magnitude > 0:
        raise ValueError("the scenario has no torque at t = 0; give --magnitude")
    states: list[tuple[float, float, float]] = [tuple(w) for w in args.omega0 or []]
    if args.transverse_deg_h:
        from attitude_predictor.core.rigid_body import RigidBody

        body = RigidBody.from_inertia(scenario.inertia)
        axis = body.frame_for(np.asarray(scenario.initial_rates),
                              None if scenario.spin_axis == "auto" else scenario.spin_axis)
        spin = float(np.dot(scenario.initial_rates, axis.spin_axis_body))
        first, second = (axis.matrix[:, 0], axis.matrix[:, 1])
        for wx, wy in args.transverse_deg_h:
            w = spin * axis.spin_axis_body + (wx * first + wy * second) * DEG_PER_H
            states.append((float(w[0]), float(w[1]), float(w[2])))
    if not states:
        states = [scenario.initial_rates]
    span = (None if args.angle_range_deg is None
            else (math.radians(args.angle_range_deg[0]), math.radians(args.angle_range_deg[1])))
    result = torque_direction(scenario.inertia, states, scenario.initial_attitude, magnitude,
                              plane=tuple(args.plane), objective=args.objective, window=window,
                              aggregate=args.aggregate,
                              half_basic_angle=math.radians(args.half_basic_angle_deg),
                              samples=args.samples, angle_range=span,
                              spin_axis=scenario.spin_axis)
    unit, scale = (("arcmin", ARCMIN) if args.objective != "transverse_rate"
                   else ("rad/s", 1.0))
    plot = None if args.no_plot else args.plot
    if plot:
        _plot(plot, [math.degrees(a) for a in result.angles],
              [v / scale for v in result.objective_values], math.degrees(result.angle),
              xlabel=f"torque angle from {args.plane[0]} towards {args.plane[1]}, deg",
              ylabel=f"{args.aggregate} |{args.objective}| at {window:g} s, {unit}",
              title=f"{scenario.name}: torque direction, {len(states)} initial state(s)")
    if args.json:
        out = asdict(result)
        out.update(scenario=scenario.name, angle_deg=math.degrees(result.angle),
                   unit=unit, objective_value_in_unit=result.objective_value / scale,
                   initial_states=[list(s) for s in states], magnitude=magnitude, plot=plot)
        print(json.dumps(out, indent=2))
        return 0
    print(f"torque direction: {scenario.name}, |T| = {magnitude:.4g} N m in the "
          f"{args.plane[0]}{args.plane[1]} plane, {args.aggregate} |{args.objective}| at "
          f"{window:g} s over {len(states)} initial state(s)")
    print(f"  best angle      {math.degrees(result.angle):10.3f} deg "
          f"(direction {_vec(result.direction)})")
    print(f"  objective       {result.objective_value / scale:10.4f} {unit} (perturbation)  "
          f"{result.numerical_objective_value / scale:10.4f} {unit} (numerical), accuracy "
          f"{result.accuracy / scale:.2g} {unit}: "
          f"{'verified' if result.verified else 'NOT VERIFIED'}")
    print(f"  {'initial rates rad/s':>40}  {'pert.':>10} {'numer.':>10}  ({unit})")
    for w, p, n in zip(states, result.values, result.numerical_values, strict=True):
        print(f"  {_vec(w):>40}  {p / scale:10.4f} {n / scale:10.4f}")
    print(f"  {result.evaluations} evaluations of {len(states)} propagation(s)")
    if plot:
        print(f"plot: {plot}")
    return 0 if result.verified else 1


def _vec(v: Any) -> str:
    return "(" + ", ".join(f"{float(x):.4g}" for x in v) + ")"


def _plot(path: str, x: list[float], y: list[float], best: float, *, xlabel: str,
          ylabel: str, title: str, target: float | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory = os.path.dirname(path)
    if directory:
        os.makedirs(directory, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(x, y, ".-", label="perturbation solution")
    ax.axvline(best, color="C3", linestyle="--", label=f"plan: {best:.4g}")
    if target is not None:
        ax.axhline(target, color="C2", linestyle=":", label=f"target {target:g}")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
