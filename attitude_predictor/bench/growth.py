"""(c) Cost growth: time against the number of points and against the horizon.

Points: 10 .. 100,000 over one nutation period (one rectification; the cost of the
points themselves). Horizon: 1 .. 100 nutation periods at 100 points per period, the
perturbation solution restarted from its own state every period (the default
``rectify_interval``: chained rectification), against DOP853 at the rtol matched in the
single-forecast section, with both attitude errors against the tight reference.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import Any

import numpy as np

from attitude_predictor.bench import common

__all__ = ["cost_vs_horizon", "cost_vs_points"]


def cost_vs_points(case: common.Case, counts: Sequence[int], rtol: float, *,
                   repeats: int = 5, min_time: float = 0.05) -> list[dict[str, Any]]:
    """Perturbation and DOP853 (``rtol``) seconds for each number of points."""
    period = common.nutation_period(case)
    propagator = common.forecaster(case)
    omega0, q0, torque = np.array(case.omega0), np.array(case.q0), np.array(case.torque)
    rhs, y0 = common.user_rhs(case), common.initial_vector(omega0, q0)
    rows = []
    for count in counts:
        t = np.linspace(0.0, period, count)
        pert = common.measure(partial(propagator.propagate, omega0, q0, torque, t),
                              repeats=repeats, min_time=min_time)
        dop = common.measure(partial(common.dop853, rhs, y0, t, rtol), repeats=repeats,
                             min_time=min_time)
        rows.append({"points": count, "perturbation_s": pert.median, "dop853_s": dop.median,
                     "perturbation_s_per_point": pert.median / count,
                     "speedup_vs_dop853": dop.median / pert.median})
    return rows


def cost_vs_horizon(case: common.Case, periods: Sequence[int], rtol: float, *,
                    points_per_period: int = 100, repeats: int = 3,
                    min_time: float = 0.05) -> list[dict[str, Any]]:
    """Chained perturbation and DOP853 (``rtol``) over horizons of ``periods`` nutation
    periods: seconds and attitude errors."""
    period = common.nutation_period(case)
    propagator = common.forecaster(case)
    omega0, q0, torque = np.array(case.omega0), np.array(case.q0), np.array(case.torque)
    rhs, y0 = common.user_rhs(case), common.initial_vector(omega0, q0)
    rows = []
    for count in periods:
        t = np.linspace(0.0, count * period, count * points_per_period)
        q_true = common.reference(rhs, y0, t)[:, 3:]
        result = propagator.propagate(omega0, q0, torque, t)
        states, _ = common.dop853(rhs, y0, t, rtol)
        pert = common.measure(partial(propagator.propagate, omega0, q0, torque, t),
                              repeats=repeats, min_time=min_time)
        dop = common.measure(partial(common.dop853, rhs, y0, t, rtol), repeats=repeats,
                             min_time=min_time)
        rows.append({
            "nutation_periods": count, "points": len(t), "segments": len(result.segments),
            "method_used": result.method_used,
            "perturbation_s": pert.median, "dop853_s": dop.median,
            "perturbation_attitude_error_rad": common.attitude_error(q_true, result.quaternion),
            "dop853_attitude_error_rad": common.attitude_error(q_true, states[:, 3:]),
            "speedup_vs_dop853": dop.median / pert.median,
        })
    return rows
