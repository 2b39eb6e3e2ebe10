"""Intake: the input records, their value rules, the stamp rules and the rejection reasons.

Stamps are integer nanoseconds on the stamps' clock (a ``builtin_interfaces/Time`` is an
int32 ``sec`` and a uint32 ``nanosec``: :func:`stamp_ns` converts it once); ``now`` is the
node clock (or a bag's record time) in integer nanoseconds too. Float seconds appear only
as offsets from a rectification epoch, where the physics needs them.

Value rules (:func:`check_imu`, :func:`check_command`): non-finite numbers in any field
used, or values that are not numbers (``non_finite``); a stamp that is not an integer
(``non_finite``); rates above ``max_abs_rate`` or torques above ``max_abs_torque`` in
any component, or a torque whose angular acceleration would change a rate by more than
``max_abs_rate`` within ``forecast_horizon`` (``absurd_magnitude``: beyond what the
predictor would accept as a measured rate one horizon later); an orientation with norm
below :data:`ZERO_QUATERNION_NORM` (``zero_quaternion``; a non-unit one is renormalised
and flagged); a frame other than the body frame (``wrong_frame``; empty counts as the
body frame; an IMU in ``imu_frame_id`` is rotated by ``imu_to_body``).

Time jumps (:class:`JumpGuard`): a stamp older than the last accepted one by more than
``time_jump_threshold`` is a jump. It resets the predictor only once confirmed: by the
clock (``now`` went back by more than ``time_jump_threshold`` since the last accepted
message: a restarted simulator on sim time, a bag played with ``--clock``), or by
``jump_confirmations`` consecutive messages in the new time base (each within
``time_jump_threshold`` after the one before, not older than it). Until then the
message is rejected (``unconfirmed_jump``) and the state is kept; a message in the old
time base in between starts the count over.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.online.config import PredictorConfig

__all__ = [
    "ABSURD_MAGNITUDE",
    "DUPLICATE_STAMP",
    "FUTURE_STAMP",
    "IMU",
    "INNOVATION_OUTLIER",
    "INPUTS",
    "NON_FINITE",
    "OUT_OF_ORDER",
    "PROPAGATION_FAILED",
    "QUEUE_FULL",
    "REASONS",
    "STALE_COMMAND",
    "TORQUE",
    "UNCONFIRMED_JUMP",
    "WRONG_FRAME",
    "ZERO_QUATERNION",
    "ZERO_QUATERNION_NORM",
    "CheckedCommand",
    "CheckedImu",
    "ImuMeasurement",
    "JumpGuard",
    "Outcome",
    "Rejection",
    "TorqueCommand",
    "check_command",
    "check_imu",
    "check_now",
    "seconds_to_ns",
    "stamp_ns",
]

FloatArray = NDArray[np.float64]
NS = 1_000_000_000

# --- rejection reasons: the same strings in /diagnostics (rejected.<reason>) and reports ---
NON_FINITE = "non_finite"
ZERO_QUATERNION = "zero_quaternion"
WRONG_FRAME = "wrong_frame"
FUTURE_STAMP = "future_stamp"
OUT_OF_ORDER = "out_of_order"
DUPLICATE_STAMP = "duplicate_stamp"
STALE_COMMAND = "stale_command"
ABSURD_MAGNITUDE = "absurd_magnitude"
QUEUE_FULL = "queue_full"
PROPAGATION_FAILED = "propagation_failed"
UNCONFIRMED_JUMP = "unconfirmed_jump"
INNOVATION_OUTLIER = "innovation_outlier"  # the filter's chi-square gate
REASONS = (NON_FINITE, ZERO_QUATERNION, WRONG_FRAME, FUTURE_STAMP, OUT_OF_ORDER,
           DUPLICATE_STAMP, STALE_COMMAND, ABSURD_MAGNITUDE, QUEUE_FULL, PROPAGATION_FAILED,
           UNCONFIRMED_JUMP, INNOVATION_OUTLIER)

# Input names (topic base names) for per-input counters.
IMU = "imu"
TORQUE = "torque_cmd"
INPUTS = (IMU, TORQUE)

# An orientation whose norm is below this is "zero" (no rotation can be recovered);
# above it, a norm off 1 by more than _UNIT_TOLERANCE is renormalised and flagged.
ZERO_QUATERNION_NORM = 1e-6
_UNIT_TOLERANCE = 1e-6
# builtin_interfaces/Time holds int32 seconds: a stamp outside cannot stamp an output.
_TIME_MIN_NS = -(2**31) * NS
_TIME_END_NS = 2**31 * NS


# --- stamps ------------------------------------------------------------------------------------


def stamp_ns(sec: Any, nanosec: Any) -> int | None:
    """``builtin_interfaces/Time`` fields -> integer nanoseconds (None: not a valid stamp).

    ``nanosec`` is uint32 (up to 4.29 s beyond ``sec``); a stamp that normalises outside
    the int32 seconds of a Time could not stamp a forecast: None (``non_finite``).
    """
    if not (_is_integer(sec) and _is_integer(nanosec)):
        return None
    total = int(sec) * NS + int(nanosec)
    return total if _TIME_MIN_NS <= total < _TIME_END_NS else None


def seconds_to_ns(t: float) -> int:
    """Float seconds -> integer nanoseconds (rounded; ValueError if not finite)."""
    if not math.isfinite(t):
        raise ValueError(f"cannot convert non-finite time {t!r} to nanoseconds")
    return round(t * 1e9)


def check_now(now_ns: Any) -> int:
    """``now_ns`` as an int; ValueError (a caller bug, not bad input) if it is not an
    int64 (a clock's nanoseconds)."""
    if not (_is_integer(now_ns) and -(2**63) <= now_ns < 2**63):
        raise ValueError(f"now_ns must be an integer time in nanoseconds (int64), got "
                         f"{now_ns!r:.80}")
    return int(now_ns)


def _is_stamp(value: Any) -> bool:
    """An integer stamp a Time can hold (int32 seconds)."""
    return _is_integer(value) and _TIME_MIN_NS <= value < _TIME_END_NS


def _is_integer(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


# --- records -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class ImuMeasurement:
    """What the predictor uses of one IMU message.

    ``stamp_ns``: header stamp, integer ns (None: the message had no valid stamp).
    ``rates`` body (or ``imu_frame_id``) rates, rad/s; ``orientation`` (x y z w), used
    when ``orientation_known`` (``orientation_covariance[0] != -1``) and
    ``use_orientation``; the covariances (row-major 3x3, as sent) are used by the
    ``weighted`` update only (empty: not given).
    """

    stamp_ns: int | None
    rates: Sequence[float] | FloatArray
    orientation: Sequence[float] | FloatArray | None = None
    orientation_known: bool = True
    frame_id: str = ""
    angular_velocity_covariance: Sequence[float] | FloatArray = ()
    orientation_covariance: Sequence[float] | FloatArray = ()


@dataclass(frozen=True)
class TorqueCommand:
    """A commanded body torque (N m) holding from ``stamp_ns`` until the next command.

    ``late_joiner``: delivered by transient-local durability to a node that started
    after it was published (see :mod:`attitude_predictor.core.online.schedule`).
    """

    stamp_ns: int | None
    torque: Sequence[float] | FloatArray
    frame_id: str = ""
    late_joiner: bool = False


@dataclass(frozen=True)
class Rejection:
    """A refused input: the reason (one of :data:`REASONS`) and a detail for the log."""

    reason: str
    detail: str = ""


@dataclass(frozen=True)
class CheckedImu:
    """An IMU measurement that passed the value rules, in the body frame."""

    stamp_ns: int
    omega: FloatArray
    orientation: FloatArray | None  # unit, body attitude; None: not used
    renormalized: bool
    rate_noise: FloatArray  # (3,) rad^2/s^2 (weighted update)
    attitude_noise: float  # rad^2
    # the measurement's covariances, body frame (forecast uncertainty): (3, 3) rad^2/s^2
    # and (3, 3) rad^2 of the body-frame error rotation; parameters where not provided
    rate_covariance: FloatArray | None = None
    attitude_covariance: FloatArray | None = None


@dataclass(frozen=True)
class CheckedCommand:
    """A torque command that passed the value rules."""

    stamp_ns: int
    torque: FloatArray


@dataclass(frozen=True)
class Outcome:
    """What became of one input: accepted, or the rejection ``reason`` (one of REASONS).

    ``renormalized``: a non-unit orientation was scaled to unit norm (warn, throttled).
    ``reset``: the predictor started over with this message (a confirmed time jump, or
    a gap too long to bridge: ``reset_reason``; ``detail`` says).
    ``forecast_due``: a forecast should be published now (throttled by header stamps).
    ``repropagated``: rectifications recomputed because of a late command.
    ``changed``: the state or schedule changed (false for an identical repeat).
    ``duplicate``: an identical repeat of a kept command (not counted as accepted again).
    """

    accepted: bool
    reason: str | None = None
    renormalized: bool = False
    reset: bool = False
    forecast_due: bool = False
    repropagated: int = 0
    changed: bool = False
    detail: str = ""
    reset_reason: str | None = None
    duplicate: bool = False


# --- value rules -------------------------------------------------------------------------------


def in_imu_stream(m: ImuMeasurement, config: PredictorConfig) -> bool:
    """Whether the message is of this IMU stream (body frame, or the mounted IMU's)."""
    frame = m.frame_id if isinstance(m.frame_id, str) else None
    return frame in ("", config.body_frame_id) or (
        bool(config.imu_frame_id) and frame == config.imu_frame_id)


def check_imu(m: ImuMeasurement, config: PredictorConfig) -> CheckedImu | Rejection:
    """The value rules of one IMU measurement (module doc); stamps are judged later."""
    frame = m.frame_id if isinstance(m.frame_id, str) else None
    rotate = bool(config.imu_frame_id) and frame == config.imu_frame_id
    w = _floats(m.rates, 3)
    use_q = m.orientation is not None and m.orientation_known is True and (
        config.use_orientation)
    q_in = _floats(m.orientation, 4) if use_q else None
    if w is None or (use_q and q_in is None) or not _is_stamp(m.stamp_ns):
        return Rejection(NON_FINITE)
    if not in_imu_stream(m, config):
        return Rejection(WRONG_FRAME, f"frame_id {m.frame_id!r:.80}")
    largest = max(abs(v) for v in w.tolist())  # (finite: checked above)
    if largest > config.max_abs_rate:
        return Rejection(ABSURD_MAGNITUDE, f"rate {largest:g} rad/s")
    renormalized = False
    if q_in is not None:
        scale = float(np.max(np.abs(q_in)))
        if scale > 1e150:  # scaled, or the sum of squares overflows to inf
            q_in = q_in / scale
            renormalized = True
        norm = float(np.linalg.norm(q_in))
        if norm < ZERO_QUATERNION_NORM:
            return Rejection(ZERO_QUATERNION)
        if abs(norm - 1.0) > _UNIT_TOLERANCE:
            renormalized = True
        q_in = q_in / norm
    rate_noise, rate_matrix = measurement_noise(m.angular_velocity_covariance,
                                                config.rate_measurement_stddev)
    attitude_diagonal, attitude_matrix = measurement_noise(
        m.orientation_covariance, config.attitude_measurement_stddev)
    attitude_noise = sum(attitude_diagonal.tolist()) / 3.0
    if rotate:
        w = quat.rotate(config.imu_to_body, w)
        matrix = quat.to_matrix(config.imu_to_body)
        rate_noise = np.einsum("ij,j,ij->i", matrix, rate_noise, matrix)  # diag(M R M^T)
        # REP-145: both covariances are about the message frame's axes
        rate_matrix = matrix @ rate_matrix @ matrix.T
        attitude_matrix = matrix @ attitude_matrix @ matrix.T
        if q_in is not None:
            q_in = quat.multiply(q_in, quat.conjugate(config.imu_to_body))
    assert m.stamp_ns is not None
    return CheckedImu(stamp_ns=int(m.stamp_ns), omega=np.asarray(w, dtype=np.float64),
                      orientation=None if q_in is None else np.asarray(q_in, np.float64),
                      renormalized=renormalized, rate_noise=rate_noise,
                      attitude_noise=attitude_noise, rate_covariance=rate_matrix,
                      attitude_covariance=attitude_matrix)


def check_command(c: TorqueCommand, config: PredictorConfig,
                  min_moment: float) -> CheckedCommand | Rejection:
    """The value rules of one torque command (module doc); ``min_moment``: the body's
    smallest principal moment, kg m^2."""
    t = _floats(c.torque, 3)
    if t is None or not _is_stamp(c.stamp_ns):
        return Rejection(NON_FINITE)
    if (c.frame_id if isinstance(c.frame_id, str) else None) not in ("", config.body_frame_id):
        return Rejection(WRONG_FRAME, f"frame_id {c.frame_id!r:.80}")
    largest = float(np.max(np.abs(t)))
    if largest > config.max_abs_torque:
        return Rejection(ABSURD_MAGNITUDE, f"torque {largest:g} N m")
    if largest / min_moment * config.forecast_horizon > config.max_abs_rate:
        return Rejection(ABSURD_MAGNITUDE, (
            f"torque {largest:g} N m would change a rate by "
            f"{largest / min_moment * config.forecast_horizon:g} rad/s within "
            f"forecast_horizon {config.forecast_horizon:g} s (max_abs_rate "
            f"{config.max_abs_rate:g} rad/s)"))
    assert c.stamp_ns is not None
    return CheckedCommand(stamp_ns=int(c.stamp_ns), torque=t)


def _floats(values: Sequence[float] | FloatArray | None, n: int) -> FloatArray | None:
    """``values`` as n finite floats, or None if it is not that (numbers only: no
    strings, booleans or objects, whatever numpy could make of them)."""
    if (type(values) is tuple and len(values) == n  # the codec's: Python floats
            and all(type(v) is float and v - v == 0.0 for v in values)):  # (inf, nan: not 0)
        return np.array(values)
    if values is None or isinstance(values, (str, bytes)):
        return None
    try:
        raw = np.asarray(values)
    except (TypeError, ValueError, OverflowError):  # ragged, or not array-like
        return None
    if raw.dtype.kind not in "iuf" or raw.size != n:
        return None
    try:
        arr = raw.astype(np.float64).reshape(-1)
    except OverflowError:  # a Python int beyond float range
        return None
    if not np.all(np.isfinite(arr)):
        return None
    return arr


def measurement_noise(covariance: Sequence[float] | FloatArray | None,
                      stddev: float) -> tuple[FloatArray, FloatArray]:
    """A row-major 3x3 measurement covariance as (its diagonal, the symmetric positive
    semi-definite matrix), parsed once. Where it is not provided (REP-145: ``[0] ==
    -1``), all zero or not 9 finite numbers: ``stddev**2`` on the diagonal. A diagonal
    entry that is not positive, or so large that it carries no information (its square
    root overflows a rotation), is ``stddev**2``; a matrix that is asymmetric or has an
    eigenvalue below zero is replaced by its diagonal.

    The arrays are read-only: a covariance given as a tuple (the codec's, an Imu
    message's) is parsed once and its arrays shared while the same values come again
    (a sensor sends the same covariance in every message)."""
    key = ((covariance, stddev) if type(covariance) is tuple
           and all(type(v) is float for v in covariance) else None)  # (1 == 1.0 == True)
    if key is not None:
        found = _NOISE_PARSED.get(key)
        if found is not None:
            return found
    parsed = _parsed_noise(covariance, stddev)
    for array in parsed:
        array.setflags(write=False)
    if key is not None:
        if len(_NOISE_PARSED) >= _NOISE_KEPT:
            _NOISE_PARSED.clear()
        _NOISE_PARSED[key] = parsed
    return parsed


# Parsed covariances, by (values, stddev): at most this many kept (a few sensors' worth)
_NOISE_KEPT = 16
_NOISE_PARSED: dict[tuple[Any, float], tuple[FloatArray, FloatArray]] = {}


def _parsed_noise(covariance: Sequence[float] | FloatArray | None,
                  stddev: float) -> tuple[FloatArray, FloatArray]:
    variance = stddev * stddev
    values = (_floats(covariance, 9)
              if covariance is not None and len(covariance) else None)
    if values is None or values[0] == -1.0 or not np.any(values):
        return np.full(3, variance), variance * np.eye(3)
    diagonal = values[[0, 4, 8]]
    diagonal = np.where((diagonal > 0.0) & (diagonal < _MAX_VARIANCE), diagonal, variance)
    matrix = values.reshape(3, 3)
    scale = float(np.max(np.abs(np.diag(matrix))))
    if (not (0.0 < scale < _MAX_VARIANCE) or np.max(np.abs(matrix - matrix.T)) > 1e-9 * scale
            or float(np.min(np.linalg.eigvalsh(matrix))) < -1e-12 * scale
            or np.any(np.diag(matrix) <= 0.0)):
        return diagonal, np.diag(diagonal)
    return diagonal, np.asarray(0.5 * (matrix + matrix.T), dtype=np.float64)


# A variance at or above this (1e12 rad^2, 1e6 rad/s stddev) carries no information: the
# weighted gain would be ~0 and p + r overflows for 1e308. Treated as not provided.
_MAX_VARIANCE = 1e12


# --- time jumps --------------------------------------------------------------------------------


class JumpGuard:
    """Confirms time jumps (module doc). Holds the pending new time base, if any."""

    def __init__(self) -> None:
        self._pending_ns: int | None = None  # last stamp seen in the pending time base
        self._count = 0

    def clear(self) -> None:
        self._pending_ns = None
        self._count = 0

    @property
    def pending(self) -> int:
        """Messages seen so far in an unconfirmed new time base."""
        return self._count

    def confirm(self, stamp_ns: int, now_ns: int, *, last_now_ns: int | None,
                config: PredictorConfig) -> bool:
        """A jumping message: True when the jump is confirmed (reset now), else counted."""
        threshold = seconds_to_ns(config.time_jump_threshold)
        if last_now_ns is not None and now_ns < last_now_ns - threshold:
            self.clear()
            return True  # the clock went back with the stamps
        pending = self._pending_ns
        if pending is None or not pending <= stamp_ns <= pending + threshold:
            self._count = 0
        self._pending_ns = stamp_ns
        self._count += 1
        if self._count >= config.jump_confirmations:
            self.clear()
            return True
        return False
