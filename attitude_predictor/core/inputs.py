"""The inputs of a propagation, checked and normalised: rate and torque vectors, the
initial quaternion, the torque schedule, the output times. Every error is a
``ValueError`` (a :class:`~attitude_predictor.core.quaternion.QuaternionError` for the
quaternion) that names the argument, the rule and the value.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.series import kernels

__all__ = ["TorqueSchedule", "normalize_schedule"]

FloatArray = NDArray[np.float64]
TorqueSchedule = list[tuple[float, FloatArray]]


def _vector(value: ArrayLike, name: str) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be 3 numbers, got {value!r}") from exc
    if arr.shape != (3,):
        raise ValueError(f"{name} must be 3 numbers, got shape {arr.shape}")
    x, y, z = arr.tolist()
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    # contiguous (a column of a matrix is not): the compiled kernels then have one
    # specialisation for every caller, loaded once from the cache
    return np.ascontiguousarray(arr)


def _unit_quaternion(q: ArrayLike, name: str) -> FloatArray:
    """:func:`quaternion.as_unit`, with the common case (4 numbers near unit norm) fast."""
    try:
        arr = np.asarray(q, dtype=np.float64)
    except (TypeError, ValueError):
        arr = None  # as_unit raises
    if arr is not None and arr.shape == (4,):
        x, y, z, w = arr.tolist()
        norm = math.sqrt(x * x + y * y + z * z + w * w)
        if abs(norm - 1.0) <= _UNIT_TOLERANCE:  # False for a non-finite component
            return np.array((x / norm, y / norm, z / norm, w / norm))
    if arr is not None and arr.shape != (4,):
        raise quat.QuaternionError(f"{name} must be one quaternion of 4 components "
                                   f"(x, y, z, w), got shape {arr.shape}")
    return quat.as_unit(q, name=name, tolerance=_UNIT_TOLERANCE)


def normalize_schedule(torque: ArrayLike | Sequence[tuple[float, ArrayLike]]) -> TorqueSchedule:
    """A constant torque (3-vector, N m) or ``[(t_start, torque), ...]`` as a schedule.

    The schedule starts at t = 0 (zero torque before the first ``t_start``; entries
    at or before 0 set the torque in effect at 0), with strictly ascending start
    times (a later entry at the same time replaces the earlier one).
    """
    arr: NDArray[np.float64] | None
    try:
        arr = np.asarray(torque, dtype=np.float64)
    except (TypeError, ValueError):
        arr = None
    if arr is not None and arr.shape == (3,):
        return [(0.0, _vector(arr, "torque"))]
    if isinstance(torque, (str, bytes)) or not isinstance(torque, Sequence):
        raise ValueError("torque must be a 3-vector or a sequence of (t_start, (Tx, Ty, Tz))")
    schedule: TorqueSchedule = [(0.0, np.zeros(3))]
    previous = -math.inf
    for i, entry in enumerate(torque):
        try:
            start_raw, value = entry
            if isinstance(start_raw, (bool, np.bool_)) or not isinstance(
                    start_raw, (int, float, np.integer, np.floating)):
                raise TypeError(f"t_start is {type(start_raw).__name__}")
            start = float(start_raw)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"torque schedule entry {i} must be (t_start, (Tx, Ty, Tz)) with "
                             f"t_start a number of seconds, got {entry!r}") from exc
        if not math.isfinite(start):
            raise ValueError(f"torque schedule entry {i}: t_start must be finite, got {start}")
        if start < previous:
            raise ValueError(f"torque schedule must be sorted by t_start: entry {i} "
                             f"({start} s) comes before {previous} s")
        previous = start
        vec = _vector(value, f"torque schedule entry {i}")
        at = max(start, 0.0)
        if schedule[-1][0] == at:
            schedule[-1] = (at, vec)
        else:
            schedule.append((at, vec))
    return schedule


def _times(times: ArrayLike) -> FloatArray:
    if times is None or isinstance(times, (str, bytes, bool, np.bool_)):
        raise ValueError("times must be numbers (s after the epoch, >= 0, non-decreasing), "
                         f"got {times!r}")
    try:
        arr = np.asarray(times, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError("times must be numbers (s after the epoch, >= 0, non-decreasing), "
                         f"got {times!r}") from exc
    arr = np.ascontiguousarray(arr if arr.ndim == 1 else np.atleast_1d(arr))
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"times must be a non-empty 1-D sequence, got shape {arr.shape}")
    problem = kernels.check_times(arr)
    if problem == 1:
        bad = arr[~np.isfinite(arr)]
        raise ValueError(f"times must be finite, got {float(bad[0]) if bad.size else arr}")
    if problem == 2:
        raise ValueError(f"times are seconds after the epoch and must be >= 0, got {arr[0]}")
    if problem == 3:
        raise ValueError("times must be non-decreasing")
    return arr


_UNIT_TOLERANCE = 1e-6  # as quaternion.as_unit
