"""The batch propagation the dispersion runs on: ``propagate_batch``.

A local stand-in with the signature and result of ``attitude_predictor.propagate_batch``
(``inertia`` ``(N, 3)`` moments or ``(N, 3, 3)`` tensors, one body per sample;
``omega0`` ``(N, 3)``; ``q0`` ``(N, 4)``; ``torque`` ``(N, 3)`` constant per sample or
one schedule ``[(t_start, (Tx, Ty, Tz)), ...]`` shared by all; ``times`` ``(M,)``
shared). It loops over :class:`~attitude_predictor.core.propagation.Propagator`; the
package-level batch path replaces it (this module is the only place that knows).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from attitude_predictor.core.propagation import Propagator

__all__ = ["BatchResult", "propagate_batch"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class BatchResult:
    """``omega`` ``(N, M, 3)``, ``quaternion`` ``(N, M, 4)``, ``eps``/``valid``/
    ``method_used`` ``(N,)`` (method names as ``PropagationResult.method_used``)."""

    times: FloatArray
    omega: FloatArray
    quaternion: FloatArray
    eps: FloatArray
    valid: NDArray[np.bool_]
    method_used: NDArray[np.str_]


def propagate_batch(inertia: ArrayLike, omega0: ArrayLike, q0: ArrayLike,
                    torque: ArrayLike | Sequence[tuple[float, ArrayLike]], times: ArrayLike,
                    **settings: Any) -> BatchResult:
    """One propagation per sample, each with its own body (see the module docstring)."""
    bodies = np.asarray(inertia, dtype=np.float64)
    w0 = np.asarray(omega0, dtype=np.float64)
    quats = np.asarray(q0, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    n, m = len(w0), len(t)
    per_sample = not isinstance(torque, Sequence) or isinstance(torque, np.ndarray)
    torques = np.asarray(torque, dtype=np.float64) if per_sample else None
    if torques is not None and torques.shape != (n, 3):
        raise ValueError(f"torque must be (N, 3) = ({n}, 3) or a shared schedule, got shape "
                         f"{torques.shape}")
    settings.setdefault("error_estimate", False)
    omega, quaternion = np.empty((n, m, 3)), np.empty((n, m, 4))
    eps, valid = np.empty(n), np.empty(n, dtype=np.bool_)
    methods = np.empty(n, dtype="<U12")
    for i in range(n):
        result = Propagator(bodies[i], **settings).propagate(
            w0[i], quats[i], torques[i] if torques is not None else torque, t)
        omega[i], quaternion[i] = result.omega, result.quaternion
        eps[i], valid[i], methods[i] = result.eps, result.valid, result.method_used
    return BatchResult(t, omega, quaternion, eps, valid, methods)
