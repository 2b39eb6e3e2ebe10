"""The batch propagation the dispersion runs on: the package's ``propagate_batch``.

One body per sample (``inertia`` ``(N, 3)`` moments or ``(N, 3, 3)`` tensors), ``omega0``
``(N, 3)``, ``q0`` ``(N, 4)``, ``torque`` ``(N, 3)`` constant per sample or one schedule
shared by all, ``times`` ``(M,)`` shared. This module is the one place that knows.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from attitude_predictor.core.batch import BatchResult
from attitude_predictor.core.batch import propagate_batch as _propagate_batch

__all__ = ["BatchResult", "propagate_batch"]


def propagate_batch(inertia: ArrayLike, omega0: ArrayLike, q0: ArrayLike,
                    torque: ArrayLike | Sequence[tuple[float, ArrayLike]], times: ArrayLike,
                    **settings: Any) -> BatchResult:
    """:func:`attitude_predictor.propagate_batch`, one body per sample (moments are passed
    as diagonal tensors: ``(3, 3)`` would be one tensor shared by three samples)."""
    bodies = np.asarray(inertia, dtype=np.float64)
    if bodies.ndim == 2:
        bodies = bodies[:, :, None] * np.eye(3)[None]
    return _propagate_batch(bodies, omega0, q0, torque, times, **settings)
