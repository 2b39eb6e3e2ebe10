"""(a) One forecast: rectify + 100 points over a nutation period + body-frame mapping.

The perturbation forecast is :meth:`Propagator.propagate` on a ready propagator (as
the node holds one): input checks, frame mapping both ways, rectification, the
validity check, the time inversion and evaluation at every point, angular
acceleration. Its competitors get the same initial state and the same 100 output
times: scipy's DOP853 (``t_eval``) at the loosest rtol of the sweep whose attitude
error is no larger than the perturbation solution's, and a fixed-step RK4 loop with
the largest step that matches (outputs by cubic Hermite interpolation of the steps, or
steps landing on the outputs, whichever is faster).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from attitude_predictor.bench import common
from attitude_predictor.core.propagation import Propagator

__all__ = ["POINTS", "single_forecast"]

POINTS = 100


def single_forecast(case: common.Case, *, points: int = POINTS, repeats: int = 7,
                    min_time: float = 0.05, attitude_order: int | None = None) -> dict[str, Any]:
    """Timings, errors and speedups of one case (JSON-ready); the propagator's default
    orders unless ``attitude_order`` is given."""
    period = common.nutation_period(case)
    t = np.linspace(0.0, period, points)
    omega0, q0 = np.array(case.omega0), np.array(case.q0)
    torque = np.array(case.torque)
    propagator = common.forecaster(case, **({} if attitude_order is None
                                            else {"attitude_order": attitude_order}))
    result = propagator.propagate(omega0, q0, torque, t)
    rhs = common.user_rhs(case)
    y0 = common.initial_vector(omega0, q0)
    truth = common.reference(rhs, y0, t)
    q_true = truth[:, 3:]
    error = common.attitude_error(q_true, result.quaternion)
    dop = common.matched_dop853(rhs, y0, t, q_true, error)
    # interleaved, so that the ratio is of one moment of this machine
    timed = common.measure_together(
        {"perturbation": lambda: propagator.propagate(omega0, q0, torque, t),
         "dop853": lambda: common.dop853(rhs, y0, t, dop["rtol"])},
        repeats=repeats, min_time=min_time)
    perturbation, dop_time = timed["perturbation"], timed["dop853"]
    rk = common.matched_rk4(lambda n: common.rk4(rhs, y0, t, n), q_true, error, points - 1,
                            repeats=max(3, repeats // 2))
    return {
        "case": case.as_dict(),
        "points": points,
        "orders": {"rate": propagator.rate_order, "attitude": propagator.attitude_order},
        "nutation_period_s": period,
        "eps": result.eps,
        "method_used": result.method_used,
        "perturbation": {
            "attitude_error_rad": error,
            "rate_error_rad_s": float(np.max(np.abs(result.omega - truth[:, :3]))),
            "time": perturbation.as_dict(),
            "breakdown_s": _breakdown(propagator, omega0, q0, torque, t, repeats, min_time),
        },
        "dop853": {**dop, "time": dop_time.as_dict()},
        "rk4": {**rk, "step_s": period / rk["steps"]},
        "speedup_vs_dop853": dop_time.median / perturbation.median,
        "speedup_vs_rk4": rk["median_s"] / perturbation.median,
    }


def _breakdown(propagator: Propagator, omega0: Any, q0: Any, torque: Any, t: Any,
               repeats: int, min_time: float) -> dict[str, float]:
    """Median seconds of the core steps alone (paper frame), for the profile, and of
    ``propagate`` with the propagator's default settings."""
    frame = propagator.frame_for(omega0)
    compiled = propagator.compiled(frame)
    assert compiled is not None
    w, q = omega0 @ frame.matrix, frame.quaternion_to_paper(q0)
    tq = torque @ frame.matrix
    segment = compiled.rectify(w, q, tq)
    defaults = Propagator(propagator.body.tensor, attitude_order=propagator.attitude_order)
    return {
        "rectify": common.measure(lambda: compiled.rectify(w, q, tq), repeats=repeats,
                                  min_time=min_time).median,
        "evaluate": common.measure(lambda: segment.evaluate(t), repeats=repeats,
                                   min_time=min_time).median,
        # Propagator's own defaults (with the truncation-error estimate where it has one)
        "propagate_default_settings": common.measure(
            lambda: defaults.propagate(omega0, q0, torque, t), repeats=repeats,
            min_time=min_time).median,
    }
