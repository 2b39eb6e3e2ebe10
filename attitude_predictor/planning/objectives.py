"""What a plan minimises: functions of a state at the end of a window.

Each objective maps the body rates ``omega`` (rad/s, body frame) and attitude
``quaternion`` (x, y, z, w, body to inertial) at the end of the window, with the
initial attitude ``q0`` and the body's spin axis, to one number:

* ``scan_shift`` (rad): eq. (46), the shift of the following field of view at the end
  of the window out of the scan plane of the preceding one at the epoch,
  ``Delta = 2 {c (beta delta - alpha gamma) - s (alpha beta + gamma delta)}``, with
  ``c, s = cos, sin`` of the basic-angle half-width (29 deg for HIPPARCOS) and
  ``(alpha, beta, gamma, delta) = (w, x, y, z)``, taken relative to the attitude at
  the epoch: the inertial out-of-plane (spin-axis) component of the body vector
  ``(c, -s, 0)`` (body x the bisector of the two fields of view, z the scan axis). Signed;
  planners minimise its absolute value.
* ``spin_axis_drift`` (rad): the angle between the spin axis in inertial space at the end
  of the window and at the epoch.
* ``transverse_rate`` (rad/s): the body rate perpendicular to the spin axis.
* ``nutation`` (rad): the largest angle between the spin axis and the angular momentum
  over the torque-free motion that follows (:func:`nutation_angle`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.rigid_body import RigidBody

__all__ = [
    "OBJECTIVES",
    "ObjectiveName",
    "evaluate",
    "nutation_angle",
    "scan_shift",
    "spin_axis_drift",
    "transverse_rate",
]

FloatArray = NDArray[np.float64]
ObjectiveName = Literal["scan_shift", "spin_axis_drift", "transverse_rate", "nutation"]
OBJECTIVES: tuple[ObjectiveName, ...] = ("scan_shift", "spin_axis_drift", "transverse_rate",
                                        "nutation")
HIPPARCOS_HALF_BASIC_ANGLE = math.radians(29.0)


def scan_shift(q0: FloatArray, q: FloatArray, *,
               half_basic_angle: float = HIPPARCOS_HALF_BASIC_ANGLE) -> float:
    """Eq. (46), rad: the following field of view's shift out of the initial scan plane."""
    relative = quat.multiply(quat.conjugate(q0), q)  # attitude relative to the epoch's
    x, y, z, w = (float(v) for v in relative)
    c, s = math.cos(half_basic_angle), math.sin(half_basic_angle)
    return 2.0 * (c * (x * z - w * y) - s * (w * x + y * z))  # eq. (46)


def spin_axis_drift(q0: FloatArray, q: FloatArray, spin_axis: FloatArray) -> float:
    """Angle (rad) between the inertial spin axis now and at the epoch."""
    a = quat.rotate(q0, spin_axis)
    b = quat.rotate(q, spin_axis)
    return math.atan2(float(np.linalg.norm(np.cross(a, b))), float(np.dot(a, b)))


def transverse_rate(omega: FloatArray, spin_axis: FloatArray) -> float:
    """Body rate perpendicular to the spin axis, rad/s."""
    return float(np.linalg.norm(omega - np.dot(omega, spin_axis) * spin_axis))


def nutation_angle(body: RigidBody, omega: FloatArray, spin_axis: FloatArray) -> float:
    """Largest angle (rad) between the spin axis and the angular momentum in the
    torque-free motion through the state ``omega``.

    Torque-free, ``H^2`` and ``2E`` are constant and the angular momentum in the body
    frame runs on the polhode around the spin axis, crossing both principal planes
    through it; the transverse momentum is largest where it lies along the transverse
    principal axis whose moment is closest to the spin moment ``Is``:
    ``sin^2 theta_max = |2E - H^2/Is| / (H^2 min_i |1/I_i - 1/Is|)`` (i transverse).
    Zero for a pure spin; exact, no propagation needed.
    """
    w_principal = body.axes.T @ omega
    axis_principal = body.axes.T @ spin_axis
    spin = int(np.argmax(np.abs(axis_principal)))
    moments = body.moments
    h = moments * w_principal
    h2 = float(h @ h)
    if h2 == 0.0:
        return 0.0
    i_s = float(moments[spin])
    # 2E - H^2/Is = sum_i I_i w_i^2 (1 - I_i/Is): the spin term cancels exactly, so sum
    # the transverse terms instead of subtracting two nearly equal numbers
    excess = sum(float(moments[i] * w_principal[i] ** 2 * (1.0 - moments[i] / i_s))
                 for i in range(3) if i != spin)
    gaps = [abs(1.0 / float(moments[i]) - 1.0 / i_s) for i in range(3) if i != spin]
    gap = min(gaps)
    if gap == 0.0:  # a transverse moment equal to the spin moment: no torque-free cone
        return math.atan2(math.hypot(*(h[i] for i in range(3) if i != spin)), abs(h[spin]))
    sin2 = min(abs(excess) / (h2 * gap), 1.0)
    return math.asin(math.sqrt(sin2))


def evaluate(name: ObjectiveName, *, body: RigidBody, q0: FloatArray, omega: FloatArray,
             quaternion: FloatArray, spin_axis: FloatArray,
             half_basic_angle: float = HIPPARCOS_HALF_BASIC_ANGLE) -> float:
    """The objective ``name`` of one end state (signed for ``scan_shift``)."""
    functions: dict[str, Callable[[], float]] = {
        "scan_shift": lambda: scan_shift(q0, quaternion, half_basic_angle=half_basic_angle),
        "spin_axis_drift": lambda: spin_axis_drift(q0, quaternion, spin_axis),
        "transverse_rate": lambda: transverse_rate(omega, spin_axis),
        "nutation": lambda: nutation_angle(body, omega, spin_axis),
    }
    if name not in functions:
        raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}; got {name!r}")
    return functions[name]()
