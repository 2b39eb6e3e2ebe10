"""Measurement updates (``rectification``): how a measurement and the prediction combine.

Each is a :class:`MeasurementUpdate`: given the measurement (rates, optional
orientation, their noise) and the previous rectification (None: the first, or the first
after a reset), it returns the new :class:`Rectification` or None when the prediction
failed. A new update is one more class and one more entry in
:data:`UPDATES`; the facade does not change.

* ``reset`` (:class:`ResetUpdate`, the paper's rectification): the rates are the
  measured ones; the attitude is the measured orientation when it is used, otherwise
  the prediction from the previous rectification (the first starts from
  ``initial_attitude``).
* ``weighted`` (:class:`WeightedUpdate`): a scalar Kalman update per rate component and
  of the attitude's small-angle error. The prediction's variance grows by the
  propagation's truncation-error estimate squared and the process noise
  (``rate_process_noise``/``attitude_process_noise`` squared times the time step); the
  measurement's variance is the message's covariance diagonal (``rate_measurement_stddev``
  / ``attitude_measurement_stddev`` squared where it is not provided). The first
  measurement is taken as it is.
* ``filter`` (:class:`~.filter.FilterUpdate`): an error-state Kalman filter with the full
  covariance of rates, attitude and (``estimate_gyro_bias``) a constant gyro bias, the
  analytic solution as its prediction, a multiplicative attitude update and a
  chi-square gate on the innovation (a gated measurement raises
  :class:`~.filter.InnovationOutlier`: refused as ``innovation_outlier``).

An entry started without an orientation after a gap too long to bridge has
``attitude_known`` false (its attitude is ``initial_attitude``, not a prediction); so
has every entry continued from it, until a measurement carries an orientation.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.online.config import PredictorConfig
from attitude_predictor.core.propagation import PropagationResult

__all__ = ["UPDATES", "MeasurementRefused", "MeasurementUpdate", "Predict", "Rectification",
           "ResetUpdate", "WeightedUpdate", "make_update"]

FloatArray = NDArray[np.float64]
# The prediction from a rectification to a later stamp (integer ns); None if it failed.
Predict = Callable[["Rectification", int], "PropagationResult | None"]


@dataclass
class Rectification:
    """The state at one measurement stamp (integer ns), and what the update needs again."""

    stamp_ns: int
    omega: FloatArray  # body rates of the state
    measured_q: FloatArray | None  # body attitude from the measurement, if used
    q: FloatArray  # body attitude of the state
    measured_omega: FloatArray  # the measured rates
    rate_noise: FloatArray  # (3,) rad^2/s^2, the measurement's
    attitude_noise: float  # rad^2
    rate_variance: FloatArray | None = None  # weighted: the state's, after the update
    attitude_variance: float = 0.0  # rad^2
    attitude_known: bool = True
    # filter: the error-state covariance (rates, attitude[, gyro bias]) after the update
    covariance: FloatArray | None = None
    gyro_bias: FloatArray | None = None  # filter with estimate_gyro_bias: rad/s
    # the state's covariances (forecast uncertainty), body frame: rates (3, 3) rad^2/s^2,
    # attitude (3, 3) rad^2 of the error rotation; None: not known
    rate_covariance: FloatArray | None = None
    attitude_covariance: FloatArray | None = None
    measured_rate_covariance: FloatArray | None = None  # the measurement's, as given
    measured_attitude_covariance: FloatArray | None = None

    @property
    def stamp(self) -> float:
        """The stamp in float seconds (for display; decisions use ``stamp_ns``)."""
        return self.stamp_ns / 1e9


class MeasurementRefused(Exception):
    """An update that refuses a measurement (the state is kept): ``reason`` (one of
    :data:`~.intake.REASONS`, counted as ``rejected.<reason>``) and ``detail`` (logged)."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


class MeasurementUpdate(Protocol):
    """One measurement update (module doc); may raise :class:`MeasurementRefused`."""

    def update(self, stamp_ns: int, omega: FloatArray, measured_q: FloatArray | None,
               previous: Rectification | None, *, rate_noise: FloatArray,
               attitude_noise: float, rate_covariance: FloatArray | None = None,
               attitude_covariance: FloatArray | None = None) -> Rectification | None:
        """``rate_noise`` (3,) and ``attitude_noise`` (rad^2): the measurement's variances
        per axis and on average; ``rate_covariance`` / ``attitude_covariance``: its full
        3x3 matrices in the body frame, where an update uses them (the filter)."""


class ResetUpdate:
    """The paper's rectification: restart from the measurement (module doc)."""

    def __init__(self, config: PredictorConfig, predict: Predict) -> None:
        self._initial = np.array(config.initial_attitude, dtype=np.float64)
        self._predict = predict

    def update(self, stamp_ns: int, omega: FloatArray, measured_q: FloatArray | None,
               previous: Rectification | None, *, rate_noise: FloatArray,
               attitude_noise: float, rate_covariance: FloatArray | None = None,
               attitude_covariance: FloatArray | None = None) -> Rectification | None:
        known = True
        if measured_q is not None:
            q = measured_q
        elif previous is None:
            q = self._initial
        else:
            result = self._predict(previous, stamp_ns)
            if result is None:
                return None
            q, known = result.quaternion[-1], previous.attitude_known
        return Rectification(stamp_ns=stamp_ns, omega=omega, measured_q=measured_q,
                             q=np.asarray(q, dtype=np.float64), measured_omega=omega,
                             rate_noise=rate_noise, attitude_noise=attitude_noise,
                             attitude_known=known)


class WeightedUpdate:
    """Scalar Kalman update per rate component and of the attitude (module doc)."""

    def __init__(self, config: PredictorConfig, predict: Predict) -> None:
        self._config = config
        self._initial = np.array(config.initial_attitude, dtype=np.float64)
        self._predict = predict

    def update(self, stamp_ns: int, omega: FloatArray, measured_q: FloatArray | None,
               previous: Rectification | None, *, rate_noise: FloatArray,
               attitude_noise: float, rate_covariance: FloatArray | None = None,
               attitude_covariance: FloatArray | None = None) -> Rectification | None:
        cfg = self._config
        r, ra = rate_noise, attitude_noise
        if previous is None or previous.rate_variance is None:  # the first: take it as is
            q0 = measured_q if measured_q is not None else self._initial
            return Rectification(stamp_ns=stamp_ns, omega=omega.copy(), measured_q=measured_q,
                                 q=np.asarray(q0, dtype=np.float64), measured_omega=omega,
                                 rate_noise=r, attitude_noise=ra, rate_variance=r.copy(),
                                 attitude_variance=ra if measured_q is not None else 0.0)
        result = self._predict(previous, stamp_ns)
        if result is None:
            return None
        dt = (stamp_ns - previous.stamp_ns) / 1e9
        w_pred, q_pred = result.omega[-1], result.quaternion[-1]
        rate_est = (0.0 if result.rate_error_estimate is None
                    else float(result.rate_error_estimate[-1]))
        att_est = (0.0 if result.attitude_error_estimate is None
                   else float(result.attitude_error_estimate[-1]))
        p_rate = previous.rate_variance + rate_est ** 2 + cfg.rate_process_noise ** 2 * dt
        gain = p_rate / (p_rate + r)
        w = w_pred + gain * (omega - w_pred)
        p_att = (previous.attitude_variance + att_est ** 2
                 + cfg.attitude_process_noise ** 2 * dt)
        q = q_pred
        known = previous.attitude_known
        if measured_q is not None and not known:  # nothing to blend with: take it
            q, p_att, known = measured_q, ra, True
        elif measured_q is not None:
            k_att = p_att / (p_att + ra)
            if not math.isfinite(k_att):
                return None
            error = quat.to_rotation_vector(quat.multiply(quat.conjugate(q_pred), measured_q))
            q = quat.normalize(quat.multiply(q_pred, quat.from_rotation_vector(k_att * error)))
            p_att = (1.0 - k_att) * p_att
            known = True
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(q))):
            return None
        return Rectification(stamp_ns=stamp_ns, omega=np.asarray(w, dtype=np.float64),
                             measured_q=measured_q, q=np.asarray(q, dtype=np.float64),
                             measured_omega=omega, rate_noise=r, attitude_noise=ra,
                             rate_variance=np.asarray((1.0 - gain) * p_rate,
                                                      dtype=np.float64),
                             attitude_variance=float(p_att), attitude_known=known)


def _filter(config: PredictorConfig, predict: Predict) -> MeasurementUpdate:
    from attitude_predictor.core.online.filter import FilterUpdate  # (it imports this module)

    return FilterUpdate(config, predict)


UPDATES: dict[str, Callable[[PredictorConfig, Predict], MeasurementUpdate]] = {
    "reset": ResetUpdate, "weighted": WeightedUpdate, "filter": _filter}


def make_update(config: PredictorConfig, predict: Predict) -> MeasurementUpdate:
    """The update ``config.rectification`` names."""
    return UPDATES[config.rectification](config, predict)


