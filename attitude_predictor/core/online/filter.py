"""The ``filter`` measurement update: an error-state Kalman filter on the analytic solution.

State (README "Filter update"): the body rates ``omega``, the attitude ``q`` and, with
``estimate_gyro_bias``, a constant gyro bias ``b``; the error state is
``x = (d_omega, d_theta[, d_b])`` with ``omega_true = omega + d_omega``,
``q_true = q (x) Exp(d_theta)`` (``d_theta`` body frame, the convention of the forecast
covariance) and ``b_true = b + d_b``; its covariance ``P`` (6x6 or 9x9) is kept in the
:class:`~.update.Rectification` and is what the next prediction starts from.

**Prediction.** The nominal state is the torque-driven analytic solution (the predictor's
own propagation from the previous rectification). The error state is carried by the
linearisation of Euler's equations (eq. 2) and of the attitude kinematics about the
nominal (:mod:`attitude_predictor.core.variational`, shared with the forecast
covariance)::

    d_omega' = A(omega) d_omega,  A = I^-1 ([I omega]x - [omega]x I)
    d_theta' = -[omega]x d_theta + d_omega,   d_b' = 0

in substeps no longer than ``0.1 / |F|`` (``F`` the error-state matrix: the transition
matrix of each substep is its 4th-order exponential series, relative error < 1e-5), the
rates of the substeps from an RK4 of eq. (2) between the previous state and the nominal
solution. Added to ``P``: the random walks ``rate_process_noise``/``attitude_process_noise``
(squared, times the time step), the propagation's truncation-error estimate ``e`` as
``e^2 I`` (the floor of the forecast covariance), and the inertia and torque
uncertainty of :mod:`attitude_predictor.core.uncertainty` (``inertia_stddev``: one
relative 1-sigma for every principal moment or three in kg m^2;
``torque_magnitude_stddev`` relative, ``torque_direction_stddev`` rad): their
sensitivities are integrated over the interval and enter as ``S Sigma S^T``, i.e. as
errors constant over one measurement interval, independent between intervals.

**Update.** Measurement ``z_omega = omega + b + noise`` (the gyro, ``R`` the message's
covariance as the other updates read it) and, when the measurement carries an
orientation, ``q_meas = q_true (x) Exp(noise)`` (innovation ``Log(q^-1 (x) q_meas)``,
multiplicative: the correction is ``q (x) Exp(d_theta)``, then the error state is reset
with its Jacobian). Joseph form. The innovation's squared Mahalanobis distance is
tested against the chi-square quantile of ``gate_probability`` (3 or 6 degrees of
freedom): above it the measurement is refused (``innovation_outlier``) and the state
kept. The first measurement initialises the state (rates from the gyro, bias 0 with
1-sigma ``gyro_bias_stddev``, attitude from the orientation or ``initial_attitude``).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numba
import numpy as np
from numpy.typing import NDArray
from scipy import stats

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.checks import all_finite
from attitude_predictor.core.online.config import PredictorConfig
from attitude_predictor.core.online.intake import INNOVATION_OUTLIER
from attitude_predictor.core.online.update import MeasurementRefused, Predict, Rectification
from attitude_predictor.core.rigid_body import RigidBody
from attitude_predictor.core.uncertainty import perpendicular_basis
from attitude_predictor.core.variational import (
    acceleration,
    error_matrix,
    parameter_sensitivities,
    skew_matrix,
)

__all__ = ["FilterUpdate", "InnovationOutlier", "gate_threshold", "skew"]

FloatArray = NDArray[np.float64]
_STEP = 0.1  # largest |F| h of one substep (module doc)
_MAX_SUBSTEPS = 10_000


class InnovationOutlier(MeasurementRefused):
    """A measurement the chi-square gate refused: ``detail`` says by how much."""

    def __init__(self, detail: str) -> None:
        super().__init__(INNOVATION_OUTLIER, detail)


@lru_cache(maxsize=16)
def gate_threshold(probability: float, dof: int) -> float:
    """The chi-square quantile of ``probability`` for ``dof`` degrees of freedom (inf for 1)."""
    if probability >= 1.0:
        return math.inf
    return float(stats.chi2.ppf(probability, dof))


def _principal_sigmas(stddev: tuple[float, ...], body: RigidBody) -> FloatArray:
    """1-sigma (kg m^2) of each principal moment of ``body`` (ascending, as
    ``body.axes``): one relative number times each moment, or three per principal moment as
    the inertia gives them (body axes, matched to the principal axes they coincide with)."""
    if len(stddev) == 1:
        return np.asarray(stddev[0] * body.moments, dtype=np.float64)
    given = np.asarray(stddev, dtype=np.float64)
    return np.asarray([given[int(np.argmax(np.abs(body.axes[:, k])))] for k in range(3)],
                      dtype=np.float64)


def skew(v: FloatArray) -> FloatArray:
    """``[v]x``: ``skew(v) @ u == cross(v, u)``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class FilterUpdate:
    """The error-state Kalman update (module doc)."""

    def __init__(self, config: PredictorConfig, predict: Predict) -> None:
        self._config = config
        self._predict = predict
        self._initial = np.array(config.initial_attitude, dtype=np.float64)
        body = RigidBody.from_inertia(config.inertia)
        self._tensor = np.ascontiguousarray(body.tensor)
        self._inverse = np.ascontiguousarray(body.inverse_tensor)
        self._axes = np.ascontiguousarray(body.axes)
        self._n = 9 if config.estimate_gyro_bias else 6
        self._inertia_sigma = _principal_sigmas(config.inertia_stddev, body)
        self._model = (bool(np.any(self._inertia_sigma > 0.0))
                       or config.torque_magnitude_stddev > 0.0
                       or config.torque_direction_stddev > 0.0)

    def update(self, stamp_ns: int, omega: FloatArray, measured_q: FloatArray | None,
               previous: Rectification | None, *, rate_noise: FloatArray,
               attitude_noise: float, rate_covariance: FloatArray | None = None,
               attitude_covariance: FloatArray | None = None) -> Rectification | None:
        """Predict to ``stamp_ns`` and correct (module doc); None when the prediction
        failed; raises :class:`InnovationOutlier` for a gated measurement. The
        measurement covariance ``R`` is the full 3x3 ``rate_covariance`` and
        ``attitude_covariance`` (body frame) where given, else ``diag(rate_noise)`` and
        ``attitude_noise I``."""
        r_rate = (np.diag(rate_noise) if rate_covariance is None
                  else np.asarray(rate_covariance, dtype=np.float64))
        r_att = (attitude_noise * np.eye(3) if attitude_covariance is None
                 else np.asarray(attitude_covariance, dtype=np.float64))
        if previous is None or previous.covariance is None:
            w, q, bias, p = self.initial(omega, measured_q, r_rate, r_att)
            return self._entry(stamp_ns, w, q, bias, p, omega, measured_q, rate_noise,
                               attitude_noise, known=True)
        result = self._predict(previous, stamp_ns)
        if result is None:
            return None
        dt = (stamp_ns - previous.stamp_ns) / 1e9
        w1, q1 = result.omega[-1], result.quaternion[-1]
        torque = self.torque_from(w1, result.angular_acceleration[-1])
        rate_est = (0.0 if result.rate_error_estimate is None
                    else float(result.rate_error_estimate[-1]))
        att_est = (0.0 if result.attitude_error_estimate is None
                   else float(result.attitude_error_estimate[-1]))
        p = self.predict_covariance(previous.covariance, previous.omega, w1, torque, dt,
                                    rate_floor=rate_est, attitude_floor=att_est)
        bias = (np.zeros(3) if previous.gyro_bias is None else previous.gyro_bias)
        known = previous.attitude_known
        if measured_q is not None and not known:  # nothing to correct: take it
            q1 = measured_q
            p[3:6, :] = 0.0
            p[:, 3:6] = 0.0
            p[3:6, 3:6] = r_att
            known = True
        w, q, bias, p = self.correct(w1, q1, bias, p, omega, measured_q, r_rate, r_att)
        if not all_finite((w, q, p)):
            return None
        return self._entry(stamp_ns, w, q, bias, p, omega, measured_q, rate_noise,
                           attitude_noise, known=known)

    def _entry(self, stamp_ns: int, w: FloatArray, q: FloatArray, bias: FloatArray,
               p: FloatArray, omega: FloatArray, measured_q: FloatArray | None,
               rate_noise: FloatArray, attitude_noise: float, *,
               known: bool) -> Rectification:
        return Rectification(
            stamp_ns=stamp_ns, omega=w, measured_q=measured_q, q=q, measured_omega=omega,
            rate_noise=rate_noise, attitude_noise=attitude_noise,
            rate_variance=np.asarray(np.diag(p)[:3], dtype=np.float64),
            attitude_variance=float(np.trace(p[3:6, 3:6]) / 3.0), attitude_known=known,
            covariance=p, gyro_bias=bias if self._n == 9 else None)

    # --- pieces ------------------------------------------------------------------------

    def predict_covariance(self, p: FloatArray, w0: FloatArray, w1: FloatArray,
                           torque: FloatArray, dt: float, *, rate_floor: float = 0.0,
                           attitude_floor: float = 0.0) -> FloatArray:
        """``P`` carried from rates ``w0`` over ``dt`` s to the nominal ``w1`` (module doc)."""
        cfg = self._config
        size = float(np.linalg.norm(torque)) if self._model else 0.0
        direction = (np.array(perpendicular_basis(torque))
                     if size > 0.0 and cfg.torque_direction_stddev > 0.0 else np.zeros((2, 3)))
        out = np.array(p, dtype=np.float64)
        _carry(out, np.asarray(w0, dtype=np.float64), np.asarray(w1, dtype=np.float64),
               np.asarray(torque, dtype=np.float64), float(dt), self._tensor, self._inverse,
               self._axes, self._inertia_sigma,
               cfg.torque_magnitude_stddev if size > 0.0 else 0.0,
               cfg.torque_direction_stddev * size, direction, cfg.rate_process_noise ** 2,
               cfg.attitude_process_noise ** 2, rate_floor ** 2,
               attitude_floor ** 2)
        return out

    def torque_from(self, w: FloatArray, acceleration: FloatArray) -> FloatArray:
        """The torque of eq. (2) that gives ``acceleration`` at rates ``w``."""
        return _torque(np.asarray(w, dtype=np.float64),
                       np.asarray(acceleration, dtype=np.float64), self._tensor)

    # --- first measurement -------------------------------------------------------------

    def initial(self, omega: FloatArray, measured_q: FloatArray | None,
                rate_covariance: FloatArray, attitude_covariance: FloatArray
                ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Rates, attitude, bias and ``P`` from the first measurement (module doc; the
        measurement's 3x3 covariances, body frame)."""
        n = self._n
        p = np.zeros((n, n))
        p[:3, :3] = rate_covariance
        bias = np.zeros(3)
        if n == 9:
            s2 = self._config.gyro_bias_stddev ** 2
            p[:3, :3] += s2 * np.eye(3)
            p[6:, 6:] = s2 * np.eye(3)
            p[:3, 6:] = p[6:, :3] = -s2 * np.eye(3)  # omega = z - b: errors anti-correlated
        q = self._initial if measured_q is None else measured_q
        if measured_q is not None:
            p[3:6, 3:6] = attitude_covariance
        return omega.copy(), np.asarray(q, dtype=np.float64), bias, p

    # --- the update --------------------------------------------------------------------

    def correct(self, w: FloatArray, q: FloatArray, bias: FloatArray, p: FloatArray,
                omega: FloatArray, measured_q: FloatArray | None, rate_covariance: FloatArray,
                attitude_covariance: FloatArray
                ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The Kalman update of the predicted state by one measurement (module doc) with
        the measurement's full 3x3 covariances (body frame) as ``R``; raises
        :class:`InnovationOutlier` when the gate refuses it."""
        rows = 6 if measured_q is not None else 3
        state = np.empty(10)
        state[:3], state[3:7], state[7:] = w, q, bias
        p = np.array(p, dtype=np.float64)
        noise = np.zeros((rows, rows))
        noise[:3, :3] = rate_covariance
        if measured_q is not None:
            noise[3:, 3:] = attitude_covariance
        distance = _correct(p, state, np.asarray(omega, dtype=np.float64),
                            np.zeros(4) if measured_q is None else measured_q,
                            measured_q is not None, noise, self._n == 9)
        limit = gate_threshold(self._config.gate_probability, rows)
        if not distance <= limit:  # (NaN: the innovation covariance was not positive)
            raise InnovationOutlier(
                f"innovation chi-square {distance:.4g} above {limit:.4g} (gate_probability "
                f"{self._config.gate_probability:g}, {rows} degrees of freedom)")
        return state[:3].copy(), state[3:7].copy(), state[7:].copy(), p


# --- compiled kernels --------------------------------------------------------------------------


@numba.njit(cache=True, nogil=True)
def _carry(p: FloatArray, w0: FloatArray, w1: FloatArray, torque: FloatArray, dt: float,
           tensor: FloatArray, inverse: FloatArray, axes: FloatArray,
           inertia_sigma: FloatArray, magnitude_sigma: float, direction_size: float,
           direction: FloatArray, rate_q: float, attitude_q: float, rate_floor: float,
           attitude_floor: float) -> None:  # pragma: no cover (compiled)
    """The prediction of ``P`` in place (module doc): substeps of the 4th-order series of
    ``exp(F h)`` along an RK4 of eq. (2) from ``w0`` pinned to the nominal ``w1``."""
    n = p.shape[0]
    f0 = error_matrix(w0, n, tensor, inverse)
    scale = math.sqrt(float(np.sum(f0 * f0))) + 1e-300  # Frobenius >= spectral norm
    steps = max(1, min(_MAX_SUBSTEPS, math.ceil(scale * dt / _STEP)))
    h = dt / steps
    rates = np.empty((steps + 1, 3))
    rates[0] = w0
    w = w0.copy()
    for k in range(steps):
        a1 = acceleration(w, torque, tensor, inverse)
        a2 = acceleration(w + 0.5 * h * a1, torque, tensor, inverse)
        a3 = acceleration(w + 0.5 * h * a2, torque, tensor, inverse)
        a4 = acceleration(w + h * a3, torque, tensor, inverse)
        w = w + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        rates[k + 1] = w
    drift = w1 - rates[steps]
    for k in range(steps + 1):
        rates[k] += (k / steps) * drift
    model = np.any(inertia_sigma > 0.0) or magnitude_sigma > 0.0 or direction_size > 0.0
    sens = np.zeros((n, 6))
    eye = np.eye(n)
    for k in range(steps):
        mid = 0.5 * (rates[k] + rates[k + 1])
        fh = error_matrix(mid, n, tensor, inverse) * h
        f2 = fh @ fh
        phi = eye + fh + f2 / 2.0 + f2 @ fh / 6.0 + f2 @ f2 / 24.0
        p[:, :] = phi @ p @ phi.T
        for i in range(3):
            p[i, i] += rate_q * h
            p[3 + i, 3 + i] += attitude_q * h
        if model:
            g = parameter_sensitivities(mid, torque, tensor, inverse, axes, inertia_sigma,
                                        magnitude_sigma, direction_size, direction)
            sens = phi @ sens
            sens[:3] += g * h
            sens[3:6] += 0.5 * g * h * h
    if model:
        p += sens @ sens.T
    for i in range(3):
        p[i, i] += rate_floor
        p[3 + i, 3 + i] += attitude_floor
    p[:, :] = 0.5 * (p + p.T)


@numba.njit(cache=True, nogil=True)
def _torque(w: FloatArray, acceleration: FloatArray,
            tensor: FloatArray) -> FloatArray:  # pragma: no cover (compiled)
    return np.asarray(tensor @ acceleration + np.cross(w, tensor @ w))


@numba.njit(cache=True, nogil=True)
def _correct(p: FloatArray, state: FloatArray, omega: FloatArray, measured_q: FloatArray,
             with_attitude: bool, noise: FloatArray,
             bias: bool) -> float:  # pragma: no cover (compiled)
    """The Kalman update (module doc) of ``state`` (rates, q, bias: 10) and ``p`` in
    place: ``H`` selects the rates (plus the bias with ``bias``) and, ``with_attitude``,
    the attitude error, innovation ``Log(q^-1 (x) measured_q)``; ``noise`` is ``R``
    (3x3 or 6x6, rates then attitude).
    Returns the innovation's chi-square; when the gate is to refuse it the caller
    discards ``state`` and ``p`` (NaN: ``S`` not positive definite, both untouched)."""
    n, rows = p.shape[0], 6 if with_attitude else 3
    innovation = np.empty(rows)
    for i in range(3):
        innovation[i] = omega[i] - state[i] - (state[7 + i] if bias else 0.0)
    if with_attitude:
        x, y, z, w = quat.product(-state[3], -state[4], -state[5], state[6], measured_q[0],
                                  measured_q[1], measured_q[2], measured_q[3])
        innovation[3], innovation[4], innovation[5] = quat.log_components(x, y, z, w)
    h = np.zeros((rows, n))
    for i in range(3):
        h[i, i] = 1.0
        if bias:
            h[i, 6 + i] = 1.0
        if with_attitude:
            h[3 + i, 3 + i] = 1.0
    ph = p @ h.T
    s = h @ ph + noise
    s = 0.5 * (s + s.T)
    for i in range(rows):  # a cheap test before the factorisation
        if not s[i, i] > 0.0:
            return math.nan
    try:
        chol = np.linalg.cholesky(s)
    except Exception:
        return math.nan
    white = np.linalg.solve(chol, innovation)
    distance = float(white @ white)
    gain = np.linalg.solve(s, ph.T).T  # P H^T S^-1
    dx = gain @ innovation
    keep = np.eye(n) - gain @ h
    new = keep @ p @ keep.T + gain @ noise @ gain.T  # Joseph form
    reset = np.eye(n)  # the error state about the corrected attitude
    reset[3:6, 3:6] -= 0.5 * skew_matrix(dx[3:6])
    new = reset @ new @ reset.T
    p[:, :] = 0.5 * (new + new.T)
    for i in range(3):
        state[i] += dx[i]
        if bias:
            state[7 + i] += dx[6 + i]
    angle = math.sqrt(dx[3] ** 2 + dx[4] ** 2 + dx[5] ** 2)  # q (x) Exp(dx_theta)
    half = 0.5 * angle
    c = math.sin(half) / angle if angle > 1e-12 else 0.5
    x, y, z, w = quat.product(state[3], state[4], state[5], state[6], c * dx[3], c * dx[4],
                              c * dx[5], math.cos(half))
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    state[3], state[4], state[5], state[6] = x / norm, y / norm, z / norm, w / norm
    return distance
