# rclpy is partly annotated and the message packages not at all:
# mypy: disable-error-code="import-untyped,no-untyped-call"
"""The closed-loop demo: simulator + torque profile + predictor in one process.

``attitude-predictor demo`` (:func:`run_demo`): the three nodes of the package run in
one rclpy context and one executor, on the simulation time the simulator publishes on
``/clock`` (faster than real time; DDS confined to this host, domain from
``ROS_DOMAIN_ID`` unless given). The scenario (GEOS-1's axial thruster burn by default)
sets the body, the initial state and the torque profile; the predictor gets the
simulator's noisy IMU and the planned commands. The demo scores every forecast
against the truth topic at several horizons, compares the predicted spin-down at the
burn end with the true one, reports the despin warning if ``/diagnostics`` raises it,
and writes a plot of spin rate (forecasts and truth) against time.

Timeline (simulation time): the simulator starts at ``start_time``; scenario t = 0 is
``lead_in`` s later (so the predictor has measurements before the burn starts); torque
commands are published ``command_lead`` s before their stamp (planned manoeuvres).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.rigid_body import RigidBody
from attitude_predictor.core.scenario import Scenario, ScenarioError, load_scenario
from attitude_predictor.evaluation.demo_nodes import (
    _ORIGIN,
    DemoError,
    Recorder,
    run_nodes,
)
from attitude_predictor.evaluation.scoring import (
    ForecastRecord,
    HorizonScore,
    Reference,
    Scorer,
    interpolate_reference,
)

__all__ = [
    "DemoError",
    "DemoResult",
    "add_arguments",
    "closed_loop",
    "print_report",
    "run",
    "run_demo",
]

FloatArray = NDArray[np.float64]

DEFAULT_SCENARIO = "scenarios/geos1_manoeuvre.yaml"
DEFAULT_HORIZONS = (1.0, 5.0, 10.0)
_NS = 1_000_000_000
_WALL_LIMIT = 300.0  # s: give up (a hung executor, a starved machine) after this


@dataclass(frozen=True)
class PreviewScore:
    """The forecast covariance at one horizon, from the ``~/preview/horizon_<H>ms``
    messages: the rms over them of ``sqrt(trace P)`` (comparable with the rms error:
    ``E|e|^2 = trace P``) beside their own rms error against truth at the stamps they
    predict."""

    horizon_s: float
    samples: int
    predicted_attitude_sigma_rad: float
    attitude_error_rms_rad: float
    predicted_rate_sigma_rad_s: float
    rate_error_rms_rad_s: float


@dataclass
class DemoResult:
    """What the demo measured (also printed)."""

    scenario: str
    simulated_s: float
    wall_s: float
    forecasts: int
    truth_samples: int
    scores: list[HorizonScore] = field(default_factory=list)
    previews: list[PreviewScore] = field(default_factory=list)
    spin_start: float = math.nan
    spin_end_true: float = math.nan
    spin_end_predicted: dict[float, float] = field(default_factory=dict)
    threshold: float = math.nan
    setup: str = ""
    burn_end_s: float | None = None
    warning_time_s: float | None = None  # scenario time of the first despin WARN
    warning_crossing_s: float | None = None  # the crossing it predicted, scenario time
    true_crossing_s: float | None = None
    plot: Path | None = None


class _Truth:
    """The truth the demo recorded, as a scoring :class:`Reference` (seconds)."""

    def __init__(self, rec: Recorder) -> None:
        self.reference = Reference.from_samples([t / _NS for t in rec.truth_ns], rec.truth_w,
                                                rec.truth_q)

    def __len__(self) -> int:
        return len(self.reference)

    def at(self, t_ns: int) -> tuple[FloatArray, FloatArray] | None:
        """Attitude and rates at ``t_ns`` (slerp / linear), or None outside the truth."""
        usable, w, q = interpolate_reference(self.reference, [t_ns / _NS])
        if not usable[0] or q is None:
            return None
        return q[0], w[0]


def _score(rec: Recorder, truth: _Truth, horizons: Sequence[float],
           axis: FloatArray) -> list[HorizonScore]:
    """Every forecast at every horizon against the truth, as the bag replay scores."""
    scorer = Scorer(horizons)
    for epoch, offsets, q, w in rec.forecasts:
        scorer.add(ForecastRecord(epoch=epoch / _NS, times=offsets, quaternion=q, omega=w,
                                  spin_rate=w @ axis, spin_axis=axis))
    return scorer.score(truth.reference)


def _rms(values: list[float]) -> float:
    return float(np.sqrt(np.mean(np.square(values)))) if values else math.nan


def _preview_scores(rec: Recorder, truth: _Truth,
                    horizons: Sequence[float]) -> list[PreviewScore]:
    """Each horizon's previews: predicted 1-sigma and actual error (:class:`PreviewScore`)."""
    scores = []
    for h in horizons:
        sig_att, sig_rate, err_att, err_rate = [], [], [], []
        for stamp, q_p, w_p, s_att, s_rate in rec.previews.get(h, []):
            true = truth.at(stamp)
            if true is None:
                continue
            sig_att.append(s_att)
            sig_rate.append(s_rate)
            err_att.append(float(quat.angle_between(true[0], q_p)))
            err_rate.append(float(np.linalg.norm(w_p - true[1])))
        scores.append(PreviewScore(h, len(sig_att), _rms(sig_att), _rms(err_att),
                                   _rms(sig_rate), _rms(err_rate)))
    return scores

def _spin_axis(scenario: Scenario) -> FloatArray:
    body = RigidBody.from_inertia(scenario.inertia)
    axis = None if scenario.spin_axis == "auto" else scenario.spin_axis
    return body.frame_for(np.asarray(scenario.initial_rates), axis).spin_axis_body


def _predicted_at(rec: Recorder, target_ns: int, lead: float) -> float | None:
    """Spin rate at ``target_ns`` from the forecast made closest to ``lead`` s before it."""
    best: tuple[float, float] | None = None
    for epoch, offsets, rates in rec.spin:
        ahead = (target_ns - epoch) / _NS
        if ahead < 0 or ahead > offsets[-1] + 1e-9:
            continue
        value = float(np.interp(ahead, offsets, rates))
        if best is None or abs(ahead - lead) < abs(best[0] - lead):
            best = (ahead, value)
    return None if best is None or abs(best[0] - lead) > 0.5 else best[1]


def _plot(path: Path, rec: Recorder, truth: _Truth, axis: FloatArray, origin_ns: int,
          scores: list[HorizonScore], threshold: float, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 7), sharex=True,
                                      gridspec_kw={"height_ratios": [3, 2]})
    ref = truth.reference
    top.plot(ref.times - origin_ns / _NS, ref.omega @ axis, color="black", lw=3.0,
             alpha=0.35, label="truth")
    step = max(1, len(rec.spin) // 60)
    for i, (epoch, offsets, rates) in enumerate(rec.spin[::step]):
        top.plot((epoch - origin_ns) / _NS + offsets, rates, color="tab:orange", lw=0.8,
                 label=f"forecasts (every {step}-th, {offsets[-1]:g} s)" if i == 0 else None)
    if math.isfinite(threshold):
        top.axhline(threshold, color="tab:red", ls="--", lw=1, label="spin_rate_min")
    top.set_ylabel("spin rate, rad/s")
    top.set_title(title)
    top.legend(loc="best")
    top.grid(True, alpha=0.3)
    for score in scores:
        bottom.semilogy(score.target_times - origin_ns / _NS,
                        np.maximum(score.attitude_error, 1e-12), lw=1,
                        label=f"{score.horizon_s:g} s ahead")
    bottom.set_xlabel("scenario time (of the predicted state), s")
    bottom.set_ylabel("attitude error, rad")
    bottom.legend(loc="best")
    bottom.grid(True, alpha=0.3, which="both")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def print_report(result: DemoResult, out: TextIO) -> None:
    """The demo's report: error table, spin-down, despin warning, plot path."""
    threshold, burn_end = result.threshold, result.burn_end_s
    speed = result.simulated_s / result.wall_s if result.wall_s > 0 else math.inf
    print(f"closed-loop demo: {result.scenario}: {result.simulated_s:.0f} s simulated in "
          f"{result.wall_s:.1f} s wall (x{speed:.1f}); {result.forecasts} forecasts, "
          f"{result.truth_samples} truth samples", file=out)
    if result.setup:
        print(f"  {result.setup}", file=out)
    print("\nforecast error against truth:", file=out)
    print(f"  {'horizon':>8} {'samples':>8} {'att. rms':>11} {'att. max':>11} "
          f"{'rate rms':>11} {'rate max':>11}", file=out)
    print(f"  {'s':>8} {'':>8} {'rad':>11} {'rad':>11} {'rad/s':>11} {'rad/s':>11}", file=out)
    for score in result.scores:
        row = {k: math.nan if v is None else v for k, v in score.summary().items()}
        print(f"  {score.horizon_s:8g} {score.samples:8d} {row['attitude_error_rms_rad']:11.3e} "
              f"{row['attitude_error_max_rad']:11.3e} {row['rate_error_rms_rad_s']:11.3e} "
              f"{row['rate_error_max_rad_s']:11.3e}", file=out)
    print("\npredicted 1-sigma (forecast covariance, rms of sqrt(trace P) over the "
          "~/preview/horizon_<H>ms messages) beside their actual error (rms):", file=out)
    print(f"  {'horizon':>8} {'samples':>8} {'att. 1-sig':>11} {'att. err':>11} "
          f"{'rate 1-sig':>11} {'rate err':>11}", file=out)
    print(f"  {'s':>8} {'':>8} {'rad':>11} {'rad':>11} {'rad/s':>11} {'rad/s':>11}", file=out)
    for p in result.previews:
        print(f"  {p.horizon_s:8g} {p.samples:8d} {p.predicted_attitude_sigma_rad:11.3e} "
              f"{p.attitude_error_rms_rad:11.3e} {p.predicted_rate_sigma_rad_s:11.3e} "
              f"{p.rate_error_rms_rad_s:11.3e}", file=out)
    print("\nspin-down (spin rate about the principal spin axis):", file=out)
    print(f"  truth at t = 0:{'':24}{result.spin_start:10.6f} rad/s", file=out)
    if burn_end is not None and math.isfinite(result.spin_end_true):
        print(f"  truth at the burn end (t = {burn_end:g} s):{'':3}{result.spin_end_true:10.6f}"
              f" rad/s  (change {result.spin_end_true - result.spin_start:+.6f})", file=out)
        for lead, value in sorted(result.spin_end_predicted.items()):
            print(f"  predicted {lead:4g} s before the burn end: {value:10.6f} rad/s  "
                  f"(error {value - result.spin_end_true:+.2e})", file=out)
    if result.warning_time_s is not None:
        crossing = result.warning_crossing_s
        at = "" if crossing is None or not math.isfinite(crossing) else (
            f", predicted crossing at t = {crossing:.1f} s")
        true = ("" if result.true_crossing_s is None
                else f"; truth crosses at t = {result.true_crossing_s:.1f} s")
        print(f"\nDESPIN WARNING (spin_rate_min {threshold:.4f} rad/s): first at t = "
              f"{result.warning_time_s:.1f} s{at}{true}", file=out)
    elif math.isfinite(threshold):
        print(f"\nno despin warning (spin_rate_min {threshold:.4f} rad/s)", file=out)
    if result.plot is not None:
        print(f"\nplot: {result.plot}", file=out)


def run_demo(*, out: TextIO | None = None, **options: Any) -> int:
    """Run the closed loop (:func:`closed_loop`, whose keyword arguments ``options`` are);
    print the report to ``out`` (default stdout); return 0 (ok), 1 (no forecast scored) or
    2 (bad input: one line on stderr)."""
    try:
        result = closed_loop(**options)
    except DemoError as exc:
        print(f"demo: {exc}", file=sys.stderr)
        return exc.code
    print_report(result, out if out is not None else sys.stdout)
    return 0 if any(s.samples for s in result.scores) else 1


def closed_loop(
    *,
    scenario_path: str | Path | None = None,
    duration: float | None = None,
    real_time_factor: float = 20.0,
    out_dir: str | Path = "out/demo",
    domain_id: int | None = None,
    variant: str | None = None,
    horizons: Sequence[float] = DEFAULT_HORIZONS,
    despin_threshold: float | None = None,
    imu_rate: float = 5.0,
    forecast_rate: float = 1.0,
    simulator_parameters: Mapping[str, Any] | None = None,
    predictor_parameters: Mapping[str, Any] | None = None,
    plot: bool = True,
) -> DemoResult:
    """The closed loop (simulator, torque profile and predictor in one process) and the
    measured :class:`DemoResult`; raises :class:`DemoError` for bad input.

    ``scenario_path``: a scenario file (default GEOS-1; a path relative to the package
    config folder works); ``duration``: simulated seconds from scenario t = 0 (default
    the scenario's); ``real_time_factor``: simulation speed; ``out_dir``: where the plot
    goes; ``domain_id``: ROS domain (default ``ROS_DOMAIN_ID``); ``despin_threshold``:
    the predictor's ``spin_rate_min`` (default 0.9 x the initial spin rate);
    ``imu_rate``: IMU and truth rate, Hz; ``simulator_parameters`` /
    ``predictor_parameters``: extra node parameters (e.g. noise, method).
    """
    from attitude_predictor.ros.torque_profile_node import resolve_scenario

    try:
        path = resolve_scenario(str(scenario_path or DEFAULT_SCENARIO))
        scenario = load_scenario(path)
    except (ScenarioError, ValueError) as exc:
        raise DemoError(str(exc)) from exc
    if variant:
        if variant not in scenario.variants:
            raise DemoError(f"{path}: no variant {variant!r} (known: "
                            f"{', '.join(sorted(scenario.variants)) or 'none'})")
        scenario = scenario.variants[variant]
    span = float(scenario.duration if duration is None else duration)
    for name, value in (("duration", span), ("real_time_factor", real_time_factor),
                        ("imu_rate", imu_rate), ("forecast_rate", forecast_rate)):
        if not (math.isfinite(value) and value > 0):
            raise DemoError(f"{name} must be > 0, got {value}")
    if not horizons or any(not (math.isfinite(h) and h > 0) for h in horizons):
        raise DemoError(f"horizons must be positive seconds, got {list(horizons)}")
    axis = _spin_axis(scenario)
    spin0 = float(np.asarray(scenario.initial_rates) @ axis)
    threshold = 0.9 * spin0 if despin_threshold is None else float(despin_threshold)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    rec, wall, setup = run_nodes(
        scenario, path, variant=variant or "", span=span, rtf=real_time_factor,
        domain_id=domain_id, horizons=sorted(horizons), threshold=threshold, imu_rate=imu_rate,
        forecast_rate=forecast_rate, simulator_parameters=dict(simulator_parameters or {}),
        predictor_parameters=dict(predictor_parameters or {}))
    origin_ns = round(_ORIGIN * _NS)
    truth = _Truth(rec)
    result = DemoResult(scenario=scenario.name, simulated_s=span, wall_s=wall,
                        forecasts=len(rec.forecasts), truth_samples=len(truth),
                        threshold=threshold, setup=setup)
    result.scores = _score(rec, truth, sorted(horizons), axis)
    result.previews = _preview_scores(rec, truth, sorted(horizons))
    at0 = truth.at(origin_ns)
    result.spin_start = float(at0[1] @ axis) if at0 is not None else spin0
    switches = [t for t, _ in scenario.torque_schedule if 0.0 < t <= span]
    result.burn_end_s = switches[-1] if switches else None
    if result.burn_end_s is not None:
        target = origin_ns + round(result.burn_end_s * _NS)
        true_end = truth.at(target)
        if true_end is not None:
            result.spin_end_true = float(true_end[1] @ axis)
        for lead in sorted(horizons):
            predicted = _predicted_at(rec, target, lead)
            if predicted is not None:
                result.spin_end_predicted[lead] = predicted
    if rec.warnings:
        stamp, crossing = rec.warnings[0]
        result.warning_time_s = stamp - _ORIGIN
        result.warning_crossing_s = crossing - _ORIGIN
    ref = truth.reference
    below = np.nonzero(ref.omega @ axis < threshold)[0]
    if below.size:
        result.true_crossing_s = float(ref.times[below[0]]) - _ORIGIN
    if plot and rec.spin:
        result.plot = Path(out_dir) / "demo_spin_rate.png"
        _plot(result.plot, rec, truth, axis, origin_ns, result.scores, threshold,
              f"{scenario.name}: spin rate, forecasts against truth")
    return result


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO,
                        help="scenario YAML (default: the packaged GEOS-1 manoeuvre)")
    parser.add_argument("--variant", default=None, help="a variant of the scenario")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated seconds from scenario t = 0 (default: the scenario's)")
    parser.add_argument("--real-time-factor", type=float, default=20.0,
                        help="simulation seconds per wall second, at most (default 20)")
    parser.add_argument("--out-dir", default="out/demo", help="where the plot goes")
    parser.add_argument("--domain-id", type=int, default=None,
                        help="ROS domain id (default: ROS_DOMAIN_ID)")
    parser.add_argument("--horizons", default="1,5,10",
                        help="comma-separated forecast horizons to score, s")
    parser.add_argument("--despin-threshold", type=float, default=None,
                        help="spin_rate_min for the despin warning, rad/s "
                             "(default 0.9 x initial spin rate)")
    parser.add_argument("--no-plot", action="store_true", help="skip the PNG")


def run(args: argparse.Namespace) -> int:
    try:
        horizons = [float(h) for h in str(args.horizons).split(",") if h.strip()]
    except ValueError:
        print(f"demo: --horizons must be comma-separated numbers, got {args.horizons!r}",
              file=sys.stderr)
        return 2
    return run_demo(scenario_path=args.scenario, duration=args.duration,
                    real_time_factor=args.real_time_factor, out_dir=args.out_dir,
                    domain_id=args.domain_id, variant=args.variant, horizons=horizons,
                    despin_threshold=args.despin_threshold, plot=not args.no_plot)
