"""Scoring forecasts against a reference: plain numpy functions, no ROS.

A forecast made at epoch ``e`` is compared at each horizon ``h`` with the reference at
``e + h``:

* the forecast is taken at ``h`` (its point there, or interpolated between the two
  points around it: rates and spin rate linearly, attitude by slerp);
* the reference (truth, or the IMU rates when there is no truth) is interpolated at
  ``e + h`` between the two samples around it (rates linearly, attitude by
  :func:`attitude_predictor.core.quaternion.slerp`); a target outside the reference's
  span, or in a gap longer than :data:`MAX_GAP_FACTOR` times the median spacing, is
  not scored;
* attitude error = rotation angle of ``q_true^-1 q_pred``
  (:func:`~attitude_predictor.core.quaternion.angle_between`), rad; rate error = norm of
  the body-rate difference, rad/s; spin-rate error = ``|spin_pred - omega_true . a|``
  with ``a`` the forecast's principal spin axis (body frame), rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.covariance import error_rotation_vector

__all__ = [
    "MAX_GAP_FACTOR",
    "ForecastRecord",
    "HorizonScore",
    "Reference",
    "Scorer",
    "interpolate_reference",
    "nees",
    "sample_covariance",
    "sample_forecast",
    "spin_axis_from_forecast",
]

FloatArray = NDArray[np.float64]

# A reference gap longer than this many median sample spacings is not interpolated.
MAX_GAP_FACTOR = 5.0
# Relative tolerance for "the horizon is a forecast point".
_ON_GRID = 1e-9


@dataclass(frozen=True)
class ForecastRecord:
    """One forecast: epoch (s), point times after it (s), attitude (N, 4 xyzw), body rates
    (N, 3), spin rate (N,), principal spin axis (3,) in the body frame."""

    epoch: float
    times: FloatArray
    quaternion: FloatArray
    omega: FloatArray
    spin_rate: FloatArray
    spin_axis: FloatArray
    # the forecast covariance (N, 3, 3): rates rad^2/s^2, attitude rad^2 of dtheta with
    # q_true = q (x) Exp(dtheta), body frame; None: the forecast carried none
    rate_covariance: FloatArray | None = None
    attitude_covariance: FloatArray | None = None


@dataclass(frozen=True)
class Reference:
    """Reference samples: times (N,) ascending, body rates (N, 3), attitude (N, 4) or None."""

    times: FloatArray
    omega: FloatArray
    quaternion: FloatArray | None

    @classmethod
    def from_samples(cls, times: Sequence[float], omega: Sequence[Sequence[float]],
                     quaternion: Sequence[Sequence[float]] | None) -> Reference:
        t = np.asarray(times, dtype=np.float64).reshape(-1)
        w = np.asarray(omega, dtype=np.float64).reshape(-1, 3)
        q = None if quaternion is None else np.asarray(quaternion, dtype=np.float64).reshape(-1, 4)
        order = np.argsort(t, kind="stable")
        t, w = t[order], w[order]
        q = None if q is None else q[order]
        keep = np.concatenate([[True], np.diff(t) > 0.0]) if t.size else np.zeros(0, bool)
        return cls(times=t[keep], omega=w[keep], quaternion=None if q is None else q[keep])

    def __len__(self) -> int:
        return int(self.times.size)

    @property
    def max_gap(self) -> float:
        if self.times.size < 2:
            return 0.0
        return MAX_GAP_FACTOR * float(np.median(np.diff(self.times)))


def interpolate_reference(ref: Reference, t: ArrayLike
                          ) -> tuple[NDArray[np.bool_], FloatArray, FloatArray | None]:
    """Reference at times ``t``: (usable mask, rates (M, 3), attitude (M, 4) or None).

    Rows where the mask is false (outside the span, in a long gap) hold NaN.
    """
    times = np.atleast_1d(np.asarray(t, dtype=np.float64))
    n = ref.times.size
    out_w = np.full((times.size, 3), np.nan)
    out_q = None if ref.quaternion is None else np.full((times.size, 4), np.nan)
    if n == 0:
        return np.zeros(times.size, dtype=bool), out_w, out_q
    hi = np.searchsorted(ref.times, times, side="left")
    exact = (hi < n) & (ref.times[np.minimum(hi, n - 1)] == times)
    inside = (times >= ref.times[0]) & (times <= ref.times[-1])
    hi = np.clip(hi, 1, max(n - 1, 1))
    lo = hi - 1
    if n == 1:
        usable = exact
        out_w[usable] = ref.omega[0]
        if out_q is not None and ref.quaternion is not None:
            out_q[usable] = ref.quaternion[0]
        return usable, out_w, out_q
    gap = ref.times[hi] - ref.times[lo]
    usable = inside & ((gap <= ref.max_gap) | exact)
    frac = np.where(gap > 0.0, (times - ref.times[lo]) / np.where(gap > 0.0, gap, 1.0), 0.0)
    frac = np.clip(frac, 0.0, 1.0)
    w = ref.omega[lo] + frac[:, None] * (ref.omega[hi] - ref.omega[lo])
    out_w[usable] = w[usable]
    if out_q is not None and ref.quaternion is not None:
        q = quat.slerp(ref.quaternion[lo], ref.quaternion[hi], frac)
        out_q[usable] = q[usable]
    return usable, out_w, out_q


def sample_forecast(record: ForecastRecord, horizon: float
                    ) -> tuple[FloatArray, FloatArray, float] | None:
    """The forecast at ``horizon`` s after its epoch: (attitude, rates, spin rate), or None
    beyond its last point."""
    times = record.times
    if times.size == 0 or horizon < times[0] or horizon > times[-1] * (1.0 + _ON_GRID):
        return None
    i = int(np.searchsorted(times, horizon, side="left"))
    tol = _ON_GRID * max(1.0, abs(horizon))
    for j in (i - 1, i):
        if 0 <= j < times.size and abs(times[j] - horizon) <= tol:
            return (record.quaternion[j].copy(), record.omega[j].copy(),
                    float(record.spin_rate[j]))
    i = min(max(i, 1), times.size - 1)
    t0, t1 = float(times[i - 1]), float(times[i])
    frac = (horizon - t0) / (t1 - t0)
    q = quat.slerp(record.quaternion[i - 1], record.quaternion[i], frac)
    w = record.omega[i - 1] + frac * (record.omega[i] - record.omega[i - 1])
    s = float(record.spin_rate[i - 1] + frac * (record.spin_rate[i] - record.spin_rate[i - 1]))
    return np.asarray(q, dtype=np.float64), np.asarray(w, dtype=np.float64), s


def sample_covariance(record: ForecastRecord, horizon: float
                      ) -> tuple[FloatArray, FloatArray] | None:
    """The forecast covariances (rates, attitude) at ``horizon`` s after its epoch,
    linear between points (a convex combination: still a covariance); None without them
    or beyond the last point."""
    rate, attitude, times = record.rate_covariance, record.attitude_covariance, record.times
    if (rate is None or attitude is None or times.size == 0 or horizon < times[0]
            or horizon > times[-1] * (1.0 + _ON_GRID)):
        return None
    i = min(max(int(np.searchsorted(times, horizon, side="left")), 1), times.size - 1)
    if times.size == 1:
        return rate[0].copy(), attitude[0].copy()
    t0, t1 = float(times[i - 1]), float(times[i])
    frac = min(max((horizon - t0) / (t1 - t0), 0.0), 1.0) if t1 > t0 else 1.0
    return (np.asarray(rate[i - 1] + frac * (rate[i] - rate[i - 1]), dtype=np.float64),
            np.asarray(attitude[i - 1] + frac * (attitude[i] - attitude[i - 1]),
                       dtype=np.float64))


def nees(error: ArrayLike, covariance: ArrayLike) -> float:
    """Normalised estimation error squared ``e^T P^-1 e`` (``inf`` for a singular P)."""
    e = np.asarray(error, dtype=np.float64)
    try:
        return float(e @ np.linalg.solve(np.asarray(covariance, dtype=np.float64), e))
    except np.linalg.LinAlgError:
        return math.inf


def spin_axis_from_forecast(principal_axes: ArrayLike, omega: ArrayLike,
                            spin_rate: ArrayLike) -> FloatArray:
    """The signed principal axis ``a`` (body frame) with ``omega . a`` closest to the spin
    rate: recovers the spin axis of a forecast that was published without it."""
    axes = np.asarray(principal_axes, dtype=np.float64)
    w = np.asarray(omega, dtype=np.float64).reshape(-1, 3)
    s = np.asarray(spin_rate, dtype=np.float64).reshape(-1)
    best, best_residual = axes[:, 0], math.inf
    for k in range(3):
        for sign in (1.0, -1.0):
            a = sign * axes[:, k]
            residual = float(np.max(np.abs(w @ a - s)))
            if residual < best_residual:
                best, best_residual = a, residual
    return np.asarray(best, dtype=np.float64)


@dataclass
class HorizonScore:
    """Per-forecast errors at one horizon (arrays of equal length, one entry a forecast)."""

    horizon_s: float
    epochs: list[float] = field(default_factory=list)
    attitude_error: list[float] = field(default_factory=list)
    rate_error: list[float] = field(default_factory=list)
    spin_rate_error: list[float] = field(default_factory=list)
    predicted_spin_rate: list[float] = field(default_factory=list)
    reference_spin_rate: list[float] = field(default_factory=list)
    has_attitude: bool = False
    # NEES (3 dof) of the reference about the forecast, where the forecast has a covariance
    rate_nees: list[float] = field(default_factory=list)
    attitude_nees: list[float] = field(default_factory=list)

    @property
    def samples(self) -> int:
        return len(self.epochs)

    @property
    def target_times(self) -> FloatArray:
        return np.asarray(self.epochs, dtype=np.float64) + self.horizon_s

    def summary(self) -> dict[str, float | int | None]:
        """The report's horizon entry (``None`` where there is nothing to say)."""

        def rms(values: list[float]) -> float | None:
            return float(np.sqrt(np.mean(np.square(values)))) if values else None

        def peak(values: list[float]) -> float | None:
            return float(np.max(values)) if values else None

        attitude = self.attitude_error if self.has_attitude else []
        return {
            "horizon_s": self.horizon_s,
            "samples": self.samples,
            "attitude_error_rms_rad": rms(attitude),
            "attitude_error_max_rad": peak(attitude),
            "rate_error_rms_rad_s": rms(self.rate_error),
            "rate_error_max_rad_s": peak(self.rate_error),
            "spin_rate_error_max_rad_s": peak(self.spin_rate_error),
            "attitude_nees_mean": (float(np.mean(self.attitude_nees))
                                   if self.attitude_nees and self.has_attitude else None),
            "rate_nees_mean": float(np.mean(self.rate_nees)) if self.rate_nees else None,
        }


class Scorer:
    """Collects forecast samples at the horizons, then scores them against a reference.

    Forecasts come before the reference is complete (truth arrives later in a bag), so
    :meth:`add` keeps only the forecast at each horizon and :meth:`score` compares.
    """

    def __init__(self, horizons: Iterable[float]) -> None:
        self.horizons = [float(h) for h in horizons]
        self._epochs: list[float] = []
        self._axes: list[FloatArray] = []
        self._samples: list[list[tuple[FloatArray, FloatArray, float] | None]] = []
        self._covariances: list[list[tuple[FloatArray, FloatArray] | None]] = []
        self.forecasts = 0

    def add(self, record: ForecastRecord) -> None:
        self.forecasts += 1
        self._epochs.append(record.epoch)
        self._axes.append(np.asarray(record.spin_axis, dtype=np.float64))
        self._samples.append([sample_forecast(record, h) for h in self.horizons])
        self._covariances.append([sample_covariance(record, h) for h in self.horizons])

    def score(self, reference: Reference) -> list[HorizonScore]:
        scores = []
        epochs = np.asarray(self._epochs, dtype=np.float64)
        for k, h in enumerate(self.horizons):
            result = HorizonScore(horizon_s=h, has_attitude=reference.quaternion is not None)
            rows = [i for i, s in enumerate(self._samples) if s[k] is not None]
            if rows:
                usable, w_ref, q_ref = interpolate_reference(reference, epochs[rows] + h)
                for j, i in enumerate(rows):
                    if not usable[j]:
                        continue
                    sample = self._samples[i][k]
                    assert sample is not None
                    q_pred, w_pred, s_pred = sample
                    s_ref = float(w_ref[j] @ self._axes[i])
                    result.epochs.append(float(epochs[i]))
                    result.rate_error.append(float(np.linalg.norm(w_pred - w_ref[j])))
                    result.spin_rate_error.append(abs(s_pred - s_ref))
                    result.predicted_spin_rate.append(s_pred)
                    result.reference_spin_rate.append(s_ref)
                    if q_ref is not None:
                        result.attitude_error.append(float(quat.angle_between(q_ref[j],
                                                                              q_pred)))
                    covariances = self._covariances[i][k]
                    if covariances is not None:
                        result.rate_nees.append(nees(w_ref[j] - w_pred, covariances[0]))
                        if q_ref is not None:
                            result.attitude_nees.append(nees(
                                error_rotation_vector(q_pred, q_ref[j]), covariances[1]))
            scores.append(result)
        return scores
