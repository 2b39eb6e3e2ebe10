"""(b) Many forecasts at once: 10,000 initial states x 100 times, vectorised.

The perturbation side maps the states into the paper frame, rectifies all of them
(:meth:`CompiledSolution.rectify_batch`), checks validity (eps over a full nutation
circle), evaluates every state at every time (:meth:`SegmentBatch.evaluate_into`; the
propagator's default orders) and maps rates and attitudes back to the body
frame with the angular acceleration (:func:`kernels.body_frame`, as ``propagate``).
Its competitors: the same fixed-step RK4 vectorised over all states in numpy (the
largest step that matches the accuracy on a subsample), and DOP853 state by state at
the matched rtol, timed on the subsample and extrapolated.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from attitude_predictor.bench import common
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.propagation import Propagator
from attitude_predictor.core.series import kernels

__all__ = ["batch_forecast", "forecast_batch", "random_states"]

FloatArray = common.FloatArray
_EPS_SAMPLES = 65


def random_states(case: common.Case, count: int, *, seed: int = 5) -> tuple[FloatArray,
                                                                           FloatArray]:
    """``count`` initial rates near the case's (spin +-5 %, transverse rate up to 0.03 of
    the spin in any direction) and uniformly random attitudes."""
    rng = np.random.default_rng(seed)
    spin = case.omega0[2] * rng.uniform(0.95, 1.05, count)
    transverse = 0.03 * spin * np.sqrt(rng.uniform(0.0, 1.0, count))
    angle = rng.uniform(0.0, 2.0 * math.pi, count)
    omega = np.column_stack([transverse * np.cos(angle), transverse * np.sin(angle), spin])
    q = rng.normal(size=(count, 4))
    return omega, q / np.linalg.norm(q, axis=1, keepdims=True)


def forecast_batch(propagator: Propagator, omega0: FloatArray, q0: FloatArray,
                   torque: FloatArray, t: FloatArray) -> tuple[FloatArray, FloatArray,
                                                                FloatArray]:
    """Body rates ``(M, N, 3)``, attitudes ``(M, N, 4)`` and eps ``(M,)`` of states that
    share a spin axis (the frame of the first one) and a torque."""
    frame = propagator.frame_for(omega0[0])
    compiled = propagator.compiled(frame)
    if compiled is None:
        raise ValueError("the perturbation solution does not apply to this body (K = 0)")
    frame_q = frame.quaternion
    torque_p = torque @ frame.matrix
    batch = compiled.rectify_batch(omega0 @ frame.matrix, quat.multiply(q0, frame_q), torque_p)
    eps = batch.max_zeroth_order_transverse(2.0 * math.pi, _EPS_SAMPLES) / batch.spin
    paper = np.empty((len(omega0), len(t), 8))
    batch.evaluate_into(t, paper)
    count = paper.shape[0] * paper.shape[1]
    omega, q, acceleration = np.empty((count, 3)), np.empty((count, 4)), np.empty((count, 3))
    kernels.body_frame(paper.reshape(count, 8), np.tile(t, len(omega0)), np.zeros(1),
                       torque_p[None], kernels.pack_frame(frame.matrix, frame_q, frame.moments),
                       omega, q, acceleration)
    shape = paper.shape[:2]
    return omega.reshape(*shape, 3), q.reshape(*shape, 4), eps


def batch_forecast(case: common.Case, *, states: int = 10_000, points: int = 100,
                   subsample: int = 20, repeats: int = 3,
                   attitude_order: int | None = None) -> dict[str, Any]:
    """Throughput and matched-accuracy comparison (JSON-ready); the propagator's default
    orders unless ``attitude_order`` is given."""
    period = common.nutation_period(case)
    t = np.linspace(0.0, period, points)
    omega0, q0 = random_states(case, states)
    torque = np.array(case.torque)
    propagator = common.forecaster(case, **({} if attitude_order is None
                                            else {"attitude_order": attitude_order}))
    _, q, eps = forecast_batch(propagator, omega0, q0, torque, t)

    picks = np.linspace(0, states - 1, min(subsample, states)).astype(int)
    y0 = np.column_stack([omega0, q0])
    rhs = common.user_rhs(case)
    truths = np.array([common.reference(rhs, y0[i], t) for i in picks])
    q_true = truths[..., 3:]
    error = common.attitude_error(q_true, q[picks])

    batch_rhs = common.batch_rhs(case)
    # the step is matched on the subsample; the time is of all the states
    rk = common.matched_rk4(lambda n: common.rk4_batch(batch_rhs, y0[picks], t, n), q_true,
                            error, points - 1, repeats=repeats,
                            timed=lambda n: common.rk4_batch(batch_rhs, y0, t, n))
    dop = _matched_dop853(case, y0[picks], t, q_true, error)

    perturbation = common.measure(lambda: forecast_batch(propagator, omega0, q0, torque, t),
                                  repeats=repeats, number=1, warm=False)  # warm: above
    start = time.perf_counter()
    for i in picks:
        common.dop853(rhs, y0[i], t, dop["rtol"])
    dop_per_state = (time.perf_counter() - start) / len(picks)
    total_points = states * points
    return {
        "case": case.as_dict(),
        "states": states,
        "points_per_state": points,
        "orders": {"rate": propagator.rate_order, "attitude": propagator.attitude_order},
        "eps_max": float(np.max(eps)),
        "eps_median": float(np.median(eps)),
        "subsample": len(picks),
        "perturbation": {"attitude_error_rad": error, "time": perturbation.as_dict(),
                         "points_per_s": total_points / perturbation.median},
        "rk4_vectorised": {**rk, "step_s": period / rk["steps"]},
        "dop853_per_state": {**dop, "time_per_state_s": dop_per_state,
                             "extrapolated_s": dop_per_state * states},
        "speedup_vs_rk4": rk["median_s"] / perturbation.median,
        "speedup_vs_dop853": dop_per_state * states / perturbation.median,
    }


def _matched_dop853(case: common.Case, y0: FloatArray, t: FloatArray, q_true: FloatArray,
                    target: float) -> dict[str, Any]:
    """The loosest rtol of the sweep whose largest error over the subsample is <= target."""
    rhs = common.user_rhs(case)
    for rtol in common.DOP853_RTOLS:
        error = max(common.attitude_error(q_true[i], common.dop853(rhs, y, t, rtol)[0][:, 3:])
                    for i, y in enumerate(y0))
        if error <= target:
            break
    return {"rtol": rtol, "atol": rtol * common.ATOL_PER_RTOL, "attitude_error_rad": error,
            "matched": error <= target}

