"""The truncation-error estimate of a chained perturbation propagation.

The estimate at a point is the distance between the propagated state and the state of
a *companion chain*: the solution of higher order (rates two orders up, attitude one)
restarted at the same segment boundaries from its **own** states, not from the
propagated ones. The difference of two chains contains everything the lower order
misses, including what a per-segment comparison does not see:

* the rates' error feeding the attitude: a restart from rates that are off by
  ``d_omega`` turns the attitude at ``|d_omega|`` rad per second (the axial torque's
  spin change, neglected at ``rate_order=0``, does this on every segment);
* secular growth over chained segments (the errors are not simply added).

Why two orders up in the rates: without axial torque the odd orders of the rates
vanish (eqs. 19-21), so one order up can be exactly the same solution.
On numerical segments the companion restarts from the numerical state, and the
estimate carries the value it had at the segment's start.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.series.perturbation import CompiledSolution

__all__ = ["ChainEstimate"]

FloatArray = NDArray[np.float64]


class ChainEstimate:
    """The companion chain of one propagation; fills the ``(N, 2)`` estimate (rates
    rad/s, attitude rad) segment by segment, in the paper frame."""

    def __init__(self, higher: CompiledSolution, omega: FloatArray,
                 quaternion: FloatArray) -> None:
        self._higher = higher
        self._omega = np.array(omega, dtype=np.float64)
        self._quaternion = np.array(quaternion, dtype=np.float64)
        self._offset = np.zeros(2)  # carried over numerical segments and failed restarts
        self._last = np.zeros(2)  # the estimate at the current segment start

    def perturbation(self, omega: FloatArray, quaternion: FloatArray, torque: FloatArray,
                     start: float, times: FloatArray, rows: FloatArray, stop: float,
                     end: FloatArray, out: FloatArray) -> None:
        """One perturbation segment of the propagation, which started from ``(omega,
        quaternion)`` and gave ``rows`` ``(n, 8)`` at ``times`` and ``end`` ``(1, 8)`` at
        ``stop``: fill ``out`` ``(n, 2)``."""
        w, q = self._omega, self._quaternion
        if not (w[2] > 0.0 and np.all(np.isfinite(w)) and np.all(np.isfinite(q))):
            self._restart(omega, quaternion)
            w, q = self._omega, self._quaternion
        segment = self._higher.rectify(w, q, torque)
        if not segment.finite:
            self._restart(omega, quaternion)
            segment = self._higher.rectify(self._omega, self._quaternion, torque)
        both = np.empty((len(times) + 1, 8))
        segment.evaluate_into(np.ascontiguousarray(np.append(times, stop)), both,
                              time_offset=start)
        lower = np.vstack([rows[:, :7], end[:, :7]])
        distance = np.column_stack([
            np.linalg.norm(both[:, :3] - lower[:, :3], axis=1),
            quat.angle_between(both[:, 3:7], lower[:, 3:7]),
        ]) + self._offset
        out[:] = distance[:-1]
        self._last = distance[-1]
        self._omega, self._quaternion = both[-1, :3].copy(), both[-1, 3:7].copy()

    def numerical(self, omega: FloatArray, quaternion: FloatArray, out: FloatArray) -> None:
        """One numerical segment ending in ``(omega, quaternion)``: the estimate keeps
        its value from the segment start (the reference adds only ~rtol); the companion
        restarts from the end state."""
        out[:] = self._last
        self._restart(omega, quaternion)

    def _restart(self, omega: FloatArray, quaternion: FloatArray) -> None:
        self._offset = self._last.copy()
        self._omega = np.array(omega, dtype=np.float64)
        self._quaternion = np.array(quaternion, dtype=np.float64)
