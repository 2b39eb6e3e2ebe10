"""Accuracy table: the perturbation solution against the numerical reference.

``attitude-predictor accuracy`` prints, for named bodies at eps ~ 0.02 over one
nutation period, the rate error (max |w - w_true| / |w0|) and the attitude error
(rotation angle of q_true^-1 q_pred) of each order, and the chained error over 50
nutation periods. The reference is DOP853 at rtol 1e-13.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from attitude_predictor.core.dynamics import nutation_period, nutation_ratio
from attitude_predictor.core.propagation import Propagator
from attitude_predictor.core.quaternion import angle_between, normalize
from attitude_predictor.core.reference import integrate

__all__ = ["BODIES", "MAX_CHAINED_PERIODS", "AccuracyRow", "accuracy_table", "format_accuracy"]

BODIES = {
    "major (100,120,150)": (100.0, 120.0, 150.0),
    "minor (150,170,100)": (150.0, 170.0, 100.0),
    "thin disc (100,100,200)": (100.0, 100.0, 200.0),
    "K=1/2 (100,120,165.7)": (100.0, 120.0, 165.7),
}
ORDERS = ((0, 0), (1, 1), (2, 1), (2, 2))
# 100 output points per period and a numerical reference over all of them: 1,000 periods
# are 100,001 points and about 20x the default run's work (50 periods).
MAX_CHAINED_PERIODS = 1_000


@dataclass(frozen=True)
class AccuracyRow:
    body: str
    eps: float
    periods: int
    rate_order: int
    attitude_order: int
    rate_error: float
    attitude_error_rad: float


def _case(moments: tuple[float, float, float], periods: int) -> list[AccuracyRow]:
    ix, iy, iz = moments
    period = float(nutation_period(nutation_ratio(ix, iy, iz), 1.0))  # the cases spin at 1 rad/s
    eps = 0.02
    scale = float(np.mean(moments)) / 100.0
    w0 = np.array([eps, -0.5 * eps, 1.0])
    torque = np.array([2.0, -1.0, 0.5]) * eps * scale
    q0 = normalize([0.1, -0.2, 0.3, 0.9])
    t = np.linspace(0.0, periods * period, 100 * periods + 1)
    truth = integrate(np.diag(moments), w0, q0, [(0.0, torque)], t, rtol=1e-13, atol=1e-15)
    rows = []
    body = next(name for name, m in BODIES.items() if m == moments)
    for rate_order, attitude_order in (ORDERS if periods == 1 else ((2, 1), (2, 2))):
        r = Propagator(moments, rate_order=rate_order, attitude_order=attitude_order).propagate(
            w0, q0, torque, t)
        rows.append(AccuracyRow(
            body=body, eps=r.eps, periods=periods, rate_order=rate_order,
            attitude_order=attitude_order,
            rate_error=float(np.max(np.linalg.norm(r.omega - truth.omega, axis=1))
                             / np.linalg.norm(w0)),
            attitude_error_rad=float(np.max(angle_between(truth.quaternion, r.quaternion)))))
    return rows


def accuracy_table(*, chained_periods: int = 50) -> list[AccuracyRow]:
    if not 1 <= chained_periods <= MAX_CHAINED_PERIODS:
        raise ValueError(f"chained_periods must be 1..{MAX_CHAINED_PERIODS}, "
                         f"got {chained_periods}")
    rows: list[AccuracyRow] = []
    for moments in BODIES.values():
        rows += _case(moments, 1)
    for moments in list(BODIES.values())[:2]:
        rows += _case(moments, chained_periods)
    return rows


def format_accuracy(rows: list[AccuracyRow]) -> str:
    lines = [f"{'body':<24} {'eps':>6} {'periods':>7} {'orders r/a':>10} "
             f"{'rate rel. err':>13} {'attitude err rad':>16}"]
    for r in rows:
        lines.append(f"{r.body:<24} {r.eps:6.3f} {r.periods:7d} "
                     f"{f'{r.rate_order}/{r.attitude_order}':>10} {r.rate_error:13.1e} "
                     f"{r.attitude_error_rad:16.1e}")
    return "\n".join(lines)
