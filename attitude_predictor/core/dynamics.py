"""Rigid-body dynamics: Euler's equations and quaternion kinematics, defined once.

These functions work on components (numbers, or arrays of the same shape) and are
numba ``register_jitable``: the numerical reference, the compiled integrator and
:meth:`RigidBody.angular_acceleration` call these definitions.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba.extending import register_jitable

from attitude_predictor.core import quaternion as quat

__all__ = ["angular_acceleration", "nutation_period", "nutation_ratio", "quaternion_rate"]


@register_jitable(inline="always")
def angular_acceleration(tensor: Any, inverse: Any, tx: Any, ty: Any, tz: Any, wx: Any,
                         wy: Any, wz: Any) -> tuple[Any, Any, Any]:
    """Euler's equations ``w' = I^-1 (T - w x (I w))`` (eq. 2), rad/s^2, for the 3x3
    inertia ``tensor``, its ``inverse``, torque ``(tx, ty, tz)`` N m and rates
    ``(wx, wy, wz)`` rad/s, all in one body frame."""
    hx = tensor[0, 0] * wx + tensor[0, 1] * wy + tensor[0, 2] * wz
    hy = tensor[1, 0] * wx + tensor[1, 1] * wy + tensor[1, 2] * wz
    hz = tensor[2, 0] * wx + tensor[2, 1] * wy + tensor[2, 2] * wz
    rx = tx - (wy * hz - wz * hy)
    ry = ty - (wz * hx - wx * hz)
    rz = tz - (wx * hy - wy * hx)
    return (inverse[0, 0] * rx + inverse[0, 1] * ry + inverse[0, 2] * rz,
            inverse[1, 0] * rx + inverse[1, 1] * ry + inverse[1, 2] * rz,
            inverse[2, 0] * rx + inverse[2, 1] * ry + inverse[2, 2] * rz)


@register_jitable(inline="always")
def quaternion_rate(qx: Any, qy: Any, qz: Any, qw: Any, wx: Any, wy: Any,
                    wz: Any) -> tuple[Any, Any, Any, Any]:
    """``q' = 1/2 q (x) (w, 0)`` (eq. 33, scalar last) for a body-to-inertial ``q`` and
    body rates ``w``."""
    dx, dy, dz, dw = quat.product(qx, qy, qz, qw, wx, wy, wz, 0.0)
    return 0.5 * dx, 0.5 * dy, 0.5 * dz, 0.5 * dw


@register_jitable(inline="always")
def nutation_ratio(ix: Any, iy: Any, iz: Any) -> Any:
    """``K = sqrt((Iz - Iy) / Ix * (Iz - Ix) / Iy)`` (eq. 3): the nutation frequency over the
    spin rate for a spin about the axis of moment ``iz`` (``ix``, ``iy`` the transverse
    moments, either order; numbers or arrays). The same for a major- and a minor-axis
    spin; for the intermediate axis the product is negative and this is its square root's
    magnitude (a divergence rate, not a frequency: callers check the axis first)."""
    return np.sqrt(np.abs((iz - iy) / ix * (iz - ix) / iy))


@register_jitable(inline="always")
def nutation_period(big_k: Any, spin: Any) -> Any:
    """``2 pi / (K spin)``, s: one nutation period (``tau = 2 pi``, eq. 17) at the spin
    rate ``spin`` rad/s for ``K`` the nutation frequency over the spin rate (eq. 3)."""
    return 2.0 * math.pi / (big_k * spin)
