"""The batch propagation the dispersion runs on: the package's ``propagate_batch``.

One body per sample (``inertia`` ``(N, 3)`` moments or ``(N, 3, 3)`` tensors), ``omega0``
``(N, 3)``, ``q0`` ``(N, 4)``, ``torque`` ``(N, 3)`` constant per sample or one schedule
shared by all (or a schedule per sample: :func:`propagate_batch_schedules`), ``times``
``(M,)`` shared. This module is the one place that knows.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from attitude_predictor.core.batch import BatchResult
from attitude_predictor.core.batch import propagate_batch as _propagate_batch
from attitude_predictor.core.batch import propagate_batch_schedules as _per_sample

__all__ = ["BatchResult", "propagate_batch", "propagate_batch_schedules"]


def propagate_batch(inertia: ArrayLike, omega0: ArrayLike, q0: ArrayLike,
                    torque: ArrayLike | Sequence[tuple[float, ArrayLike]], times: ArrayLike,
                    **settings: Any) -> BatchResult:
    """:func:`attitude_predictor.propagate_batch`, one body per sample (moments are passed
    as diagonal tensors: ``(3, 3)`` would be one tensor shared by three samples)."""
    return _propagate_batch(_tensors(inertia), omega0, q0, torque, times, **settings)


def propagate_batch_schedules(inertia: ArrayLike, omega0: ArrayLike, q0: ArrayLike,
                              schedules: Sequence[Sequence[tuple[float, ArrayLike]]],
                              times: ArrayLike, **settings: Any) -> BatchResult:
    """:func:`propagate_batch` with a torque schedule per sample."""
    return _per_sample(_tensors(inertia), omega0, q0, schedules, times, **settings)


def _tensors(inertia: ArrayLike) -> ArrayLike:
    bodies = np.asarray(inertia, dtype=np.float64)
    return bodies[:, :, None] * np.eye(3)[None] if bodies.ndim == 2 else bodies
