"""Propagations for the on-line predictor: one place that runs them, bounds and counts them.

:meth:`Engine.propagate` runs the configured :class:`Propagator` (the numerical reference,
flagged not valid, for a spin about the intermediate axis) and returns None, counting a
failure, when the propagation raises what bad physics input can raise
(:data:`PROPAGATION_ERRORS`: ``ValueError`` and its core subclasses, the numerical
reference's :class:`StepBudgetExceeded`, floating-point errors) or returns non-finite
numbers. Anything else is a programming error and propagates.

Work is stated in **segments** (:meth:`Engine.segment_length`): the shortest of the
configured ``rectify_interval``, one nutation period and one rotation of the state (the
perturbation solution restarts once per segment; the numerical reference's steps grow
with the rotations). ``max_propagation_segments`` bounds every propagation the
predictor starts for one message.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.checks import all_finite
from attitude_predictor.core.dynamics import nutation_period, nutation_ratio
from attitude_predictor.core.online.config import PredictorConfig
from attitude_predictor.core.online.monitor import Monitor
from attitude_predictor.core.propagation import PropagationResult, Propagator
from attitude_predictor.core.reference import StepBudgetExceeded
from attitude_predictor.core.rigid_body import IntermediateAxisSpinError

__all__ = ["PROPAGATION_ERRORS", "Engine"]

FloatArray = NDArray[np.float64]
Schedule = Sequence[tuple[float, FloatArray]]
# What a propagation may legitimately raise on bad physics input (module doc).
PROPAGATION_ERRORS: tuple[type[Exception], ...] = (ValueError, ArithmeticError,
                                                   StepBudgetExceeded)


class Engine:
    """The propagators of one configuration (failures counted in the monitor)."""

    def __init__(self, config: PredictorConfig, monitor: Monitor) -> None:
        self.config = config
        self.monitor = monitor
        self.propagator = config.make_propagator()
        # the same solution without the truncation-error estimate (half the work): for
        # the per-message prediction of an update that does not use the estimate (reset)
        self.plain = Propagator(config.inertia, settings=config.propagation_settings(),
                                error_estimate=False)
        # Spin about the intermediate axis (picked by "auto") is outside the theory:
        # such propagations use the numerical reference, flagged not valid.
        self._fallback = (config.make_propagator("numerical")
                          if config.method == "perturbation" else None)
        # the largest nutation ratio K over the principal axes (at least 1): a segment is
        # never shorter than 2 pi / (k_max |omega|) (or rectify_interval), a cheap bound
        moments = sorted(float(m) for m in self.propagator.body.moments)
        ratios = [math.sqrt(abs((iz - ix) * (iz - iy) / (ix * iy)))
                  for iz, ix, iy in ((moments[k], *(moments[:k] + moments[k + 1:]))
                                     for k in range(3))]
        self._k_max = max(1.0, *ratios)
        # per principal spin axis: :meth:`_nutation_axis` (for :meth:`nutation_period`)
        self._nutation_axes: dict[int, tuple[float | None, FloatArray]] = {}

    def fail(self, message: str) -> None:
        self.monitor.note_failure(message)

    def propagate(self, omega: FloatArray, q: FloatArray, schedule: Schedule,
                  times: FloatArray, *,
                  propagator: Propagator | None = None) -> PropagationResult | None:
        """One propagation (module doc); None, counted, if it failed."""
        try:
            try:
                result = (propagator or self.propagator).propagate(omega, q, schedule, times)
            except IntermediateAxisSpinError:
                if self._fallback is None:
                    raise
                result = dataclasses.replace(
                    self._fallback.propagate(omega, q, schedule, times), valid=False)
        except PROPAGATION_ERRORS as exc:  # bad physics input: keep the last good state
            self.fail(f"{type(exc).__name__}: {exc}")
            return None
        arrays = (result.omega, result.quaternion, result.angular_acceleration,
                  result.spin_rate, result.spin_angle, result.spin_axis)
        if not all_finite(arrays):
            self.fail("propagation returned non-finite numbers")
            return None
        return result

    def nutation_period(self, omega: FloatArray) -> float:
        """2 pi / (K spin rate) of the state (inf when it has none: K = 0, no spin)."""
        try:
            index = self.propagator.body.spin_index(omega, self.config.spin_axis)
        except ValueError:
            return math.inf
        axis = self._nutation_axes.get(index)
        if axis is None:
            axis = self._nutation_axes[index] = self._nutation_axis(index)
        ratio, spin_axis = axis
        if ratio is None:
            return math.inf
        spin = abs(float(np.dot(omega, spin_axis)))
        rate = ratio * spin
        if not rate > 0.0:  # (a subnormal spin underflows the product to 0)
            return math.inf
        return float(nutation_period(rate / spin, spin))

    def _nutation_axis(self, index: int) -> tuple[float | None, FloatArray]:
        """K of the paper frame about principal axis ``index`` and its spin axis in the
        body frame; K None where that axis has no nutation (degenerate body, the
        intermediate axis, K = 0)."""
        body = self.propagator.body
        try:
            frame = body.paper_frame(index, 1.0)
        except ValueError:  # degenerate body: no nutation period
            return None, np.zeros(3)
        ix, iy, iz = (float(m) for m in frame.moments)
        if (iz - ix) * (iz - iy) <= 0.0:  # the intermediate axis (or K = 0): no nutation
            return None, frame.spin_axis_body
        return float(nutation_ratio(ix, iy, iz)), frame.spin_axis_body

    def nutation_period_below(self, omega: FloatArray, length: float) -> bool:
        """Whether :meth:`nutation_period` of the state is below ``length`` s (a cheap
        lower bound on the period first, ``2 pi / (K_max |omega|)``: the common case
        costs no frame)."""
        if self._shortest_nutation_period(omega) >= length:
            return False
        return self.nutation_period(omega) < length

    def _shortest_nutation_period(self, omega: FloatArray) -> float:
        """A lower bound on :meth:`nutation_period` from the rate alone,
        ``2 pi / (K_max |omega|)`` (K <= K_max, spin <= |omega|); inf at rest."""
        x, y, z = omega.tolist()
        rate = math.sqrt(x * x + y * y + z * z)
        return float(nutation_period(self._k_max, rate)) if rate > 0.0 else math.inf

    def segment_length(self, omega: FloatArray) -> float:
        """The work unit at this state, s (module doc); inf for a body at rest."""
        rate = float(np.linalg.norm(omega))
        rotation = 2.0 * math.pi / rate if rate > 0.0 else math.inf
        interval = self.config.rectify_interval
        configured = interval if interval > 0.0 else math.inf
        return min(configured, self.nutation_period(omega), rotation)

    def segments(self, omega: FloatArray, span_s: float) -> float:
        """How many segments a propagation over ``span_s`` from this state costs."""
        length = self.segment_length(omega)
        return 0.0 if math.isinf(length) else span_s / length

    def within(self, omega: FloatArray, span_s: float, bound: int) -> bool:
        """Whether a propagation over ``span_s`` takes at most ``bound`` segments (a cheap
        lower bound on the segment length first: the common case costs no frame)."""
        interval = self.config.rectify_interval
        shortest = min(interval if interval > 0.0 else math.inf,
                       self._shortest_nutation_period(omega))
        if math.isinf(shortest) or span_s <= bound * shortest:
            return True
        return self.segments(omega, span_s) <= bound

    def warm_up(self) -> None:
        """Compile the solution for every principal axis now, not at the first measurement.

        An axis that cannot be propagated (intermediate, degenerate) is skipped.
        """
        body = self.propagator.body
        for propagator in (self.propagator, self.plain):
            for i in range(3):
                try:
                    propagator.propagate(body.axes[:, i], quat.IDENTITY, np.zeros(3),
                                         np.array([0.0, 0.01]))
                except PROPAGATION_ERRORS:  # intermediate axis or degenerate body
                    continue
