"""Planning benchmark: each plan on the perturbation solution against the same
optimisation on DOP853 at matched accuracy, in one run on one machine.

* ``plan_torque_direction_speedup_vs_dop853``: HIPPARCOS (``hipparcos_init.yaml``),
  Table 2's five initial states, the minimax |scan shift| (eq. (46)) at the end of the
  scenario's window over the torque angle (:func:`~attitude_predictor.planning.direction.
  find_direction`, ``samples`` angles and a bounded Brent refinement).
* ``plan_burn_duration_speedup_vs_dop853``: GEOS-1 (``geos1_manoeuvre.yaml``), the burn
  from 11.00 to 10.00 rpm at the 0.5 % tolerance: the planner's part of
  :func:`~attitude_predictor.planning.burn.burn_duration` (choosing the rectification
  interval and Brent's root) against Brent's root on DOP853.

The perturbation planner runs on a new body each repeat (a cold propagator: the body
validated, its series compiled or looked up), timed as the user calls it; the median of
``repeats``. DOP853 (scipy, the project's reference right-hand side) runs at the loosest
rtol of 1e-3 ... 1e-12 (atol = rtol * 1e-2) whose error in the planned quantity, against
rtol 1e-12, is no larger than the perturbation solution's; it is timed once (it is the
slow side). The verification that every plan ends with is the same for both and is not
timed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from attitude_predictor.core.scenario import load_scenario
from attitude_predictor.planning import burn, direction
from attitude_predictor.planning.model import NumericalModel, PerturbationModel
from attitude_predictor.resources import config_path

__all__ = ["KEYS", "plan_bench", "plan_burn_duration", "plan_torque_direction"]

KEYS = ("plan_torque_direction_speedup_vs_dop853", "plan_burn_duration_speedup_vs_dop853")
RTOLS = tuple(10.0 ** -k for k in range(1, 13))
_REFERENCE_RTOL = 1e-12
_ATOL_RATIO = 1e-2
RPM = 2.0 * math.pi / 60.0
DEG_PER_H = math.pi / (180.0 * 3600.0)
# Table 2's initial transverse rates, deg/h (at rest and the four worst cases)
TABLE2_ROWS = ((0.0, 0.0), (2.0, 1.0), (-2.0, 1.0), (2.0, -1.0), (-2.0, -1.0))


def _new_body(inertia: tuple[float, ...], k: int) -> tuple[float, ...]:
    """The inertia scaled by 1 + k 1e-12: a new body to every cache, the same physics."""
    return tuple(float(v) * (1.0 + k * 1e-12) for v in inertia)


def _time(call: Callable[[], Any]) -> tuple[float, Any]:
    start = time.perf_counter()
    out = call()
    return time.perf_counter() - start, out


def _stats(times: list[float]) -> dict[str, Any]:
    return {"median_s": float(np.median(times)), "min_s": float(np.min(times)),
            "max_s": float(np.max(times)), "repeats": len(times)}


def plan_torque_direction(*, samples: int = 72, repeats: int = 3) -> dict[str, Any]:
    """HIPPARCOS, five initial states: the direction search, perturbation vs DOP853."""
    scenario = load_scenario(config_path("scenarios/hipparcos_init.yaml"))
    spin = float(scenario.initial_rates[2])
    states = [(wx * DEG_PER_H, wy * DEG_PER_H, spin) for wx, wy in TABLE2_ROWS]
    magnitude = float(np.linalg.norm(scenario.torque_at(0.0)))
    problem = direction.make_problem(states, scenario.initial_attitude, magnitude,
                                     plane=("x", "y"), objective="scan_shift",
                                     window=scenario.duration, aggregate="max",
                                     half_basic_angle=math.radians(29.0))
    inertia = scenario.inertia
    pert_times, found = [], None
    for k in range(repeats):
        body = _new_body(inertia, k + 1)
        start = time.perf_counter()
        found = direction.find_direction(PerturbationModel(body, spin_axis="z"), problem,
                                         samples=samples)
        pert_times.append(time.perf_counter() - start)
    assert found is not None
    angle = found[0]
    # accuracy of the objective, at the optimum and at a few other angles
    probes = [angle, *np.linspace(-math.pi, math.pi, 6, endpoint=False).tolist()]
    reference = NumericalModel(inertia, rtol=_REFERENCE_RTOL,
                               atol_ratio=_ATOL_RATIO, spin_axis="z")
    truth = [direction.direction_objective(reference, problem, a) for a in probes]

    def error(model: Any) -> float:
        return max(abs(direction.direction_objective(model, problem, a) - t)
                   for a, t in zip(probes, truth, strict=True))

    pert_error = error(PerturbationModel(inertia, spin_axis="z"))
    sweep, matched = [], None
    for rtol in RTOLS:
        e = error(NumericalModel(inertia, rtol=rtol, atol_ratio=_ATOL_RATIO, spin_axis="z"))
        sweep.append({"rtol": rtol, "objective_error_rad": e})
        if e <= pert_error:
            matched = rtol
            break
    result: dict[str, Any] = {
        "scenario": scenario.name, "inertia": list(inertia), "window_s": scenario.duration,
        "initial_rates_deg_h": [list(r) for r in TABLE2_ROWS], "samples": samples,
        "perturbation": {"time": _stats(pert_times), "angle_deg": math.degrees(angle),
                         "objective_arcmin": float(found[2].min()) * 10800.0 / math.pi,
                         "evaluations": found[3], "objective_error_rad": pert_error},
        "dop853": {"rtol": matched, "sweep": sweep, "matched": matched is not None},
    }
    if matched is None:
        result["speedup_vs_dop853"] = math.nan
        return result
    numerical = NumericalModel(inertia, rtol=matched, atol_ratio=_ATOL_RATIO, spin_axis="z")
    elapsed, dop = _time(lambda: direction.find_direction(numerical, problem, samples=samples))
    result["dop853"].update(time_s=elapsed, angle_deg=math.degrees(dop[0]),
                            evaluations=dop[3], steps=numerical.steps)
    result["speedup_vs_dop853"] = elapsed / float(np.median(pert_times))
    return result


def plan_burn_duration(*, target_rpm: float = 10.0, tolerance: float = 0.005,
                       repeats: int = 3) -> dict[str, Any]:
    """GEOS-1 from 11.00 rpm to ``target_rpm``: the burn-duration plan, perturbation vs
    DOP853."""
    scenario = load_scenario(config_path("scenarios/geos1_manoeuvre.yaml"))
    inertia, torque = scenario.inertia, scenario.torque_at(0.0)
    target = target_rpm * RPM
    pert_times, planned = [], None
    for k in range(repeats):
        body = _new_body(inertia, k + 1)
        start = time.perf_counter()
        planned = burn.plan_on_perturbation(
            body, scenario.initial_rates, scenario.initial_attitude, torque, target,
            tolerance=tolerance, settings={"spin_axis": "z"})
        pert_times.append(time.perf_counter() - start)
    assert planned is not None
    problem, model, duration, evaluations = planned
    reference = NumericalModel(inertia, rtol=_REFERENCE_RTOL, atol_ratio=_ATOL_RATIO,
                               spin_axis="z")
    change = problem.target_change

    def error(m: Any, d: float) -> float:
        """Relative error of the spin change after a burn of d s."""
        return float(abs(burn.mean_spin_after(m, problem, d)[0]
                         - burn.mean_spin_after(reference, problem, d)[0]) / abs(change))

    pert_error = error(model, duration)
    sweep, matched, tolerance_rtol = [], None, None
    for rtol in RTOLS:
        e = error(NumericalModel(inertia, rtol=rtol, atol_ratio=_ATOL_RATIO, spin_axis="z"),
                  duration)
        sweep.append({"rtol": rtol, "relative_spin_change_error": e})
        if tolerance_rtol is None and e <= 0.25 * tolerance:
            tolerance_rtol = rtol
        if e <= pert_error:
            matched = rtol
            break
    xtol = burn.duration_xtol(problem, tolerance)
    result: dict[str, Any] = {
        "scenario": scenario.name, "inertia": list(inertia),
        "initial_spin_rpm": problem.initial_spin_rate / RPM, "target_spin_rpm": target_rpm,
        "tolerance": tolerance,
        "perturbation": {"time": _stats(pert_times), "duration_s": duration,
                         "rectify_interval_s": model.settings.get("rectify_interval"),
                         "evaluations": evaluations,
                         "relative_spin_change_error": pert_error},
        "dop853": {"rtol": matched, "sweep": sweep, "matched": matched is not None},
    }

    def dop_run(rtol: float) -> dict[str, Any]:
        numerical = NumericalModel(inertia, rtol=rtol, atol_ratio=_ATOL_RATIO, spin_axis="z")
        elapsed, (d, count) = _time(lambda: burn.find_duration(numerical, problem, xtol=xtol))
        return {"rtol": rtol, "time_s": elapsed, "duration_s": d, "evaluations": count,
                "steps": numerical.steps}

    if matched is None:
        result["speedup_vs_dop853"] = math.nan
        return result
    run = dop_run(matched)
    result["dop853"].update(run)
    result["speedup_vs_dop853"] = run["time_s"] / float(np.median(pert_times))
    if tolerance_rtol is not None and tolerance_rtol != matched:
        loose = dop_run(tolerance_rtol)
        loose["speedup_vs_dop853"] = loose["time_s"] / float(np.median(pert_times))
        result["dop853_at_quarter_tolerance"] = loose
    return result


def plan_bench(*, samples: int = 72, repeats: int = 3,
               log: Callable[[str], None] | None = None,
               environment: dict[str, Any] | None = None) -> dict[str, Any]:
    """The two planning keys and their ``_detail`` objects."""
    say = log or (lambda _text: None)
    say("bench: planning: torque direction")
    direction_result = plan_torque_direction(samples=samples, repeats=repeats)
    say("bench: planning: burn duration")
    burn_result = plan_burn_duration(repeats=repeats)
    env = environment or {}
    return {
        KEYS[0]: direction_result["speedup_vs_dop853"],
        f"{KEYS[0]}_detail": {**direction_result, "environment": env},
        KEYS[1]: burn_result["speedup_vs_dop853"],
        f"{KEYS[1]}_detail": {**burn_result, "environment": env},
    }
