"""Hamilton quaternion algebra on ``(x, y, z, w)`` arrays.

Every quaternion here is scalar-last ``(x, y, z, w)``, Hamilton product, and
rotates body-frame vectors into the inertial frame: ``v_I = q (x) v_B (x) q*``.
The paper's Euler parameters (alpha, beta, gamma, delta) of eq. (30) are
``(w, x, y, z)`` of the same rotation.

All functions accept a single quaternion ``(4,)`` or a stack ``(..., 4)``.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numba.extending import register_jitable
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "IDENTITY",
    "QuaternionError",
    "angle_between",
    "angle_of",
    "as_unit",
    "conjugate",
    "from_matrix",
    "from_rotation_vector",
    "log_components",
    "multiply",
    "normalize",
    "product",
    "rotate",
    "rotation_angle",
    "slerp",
    "to_matrix",
    "to_rotation_vector",
]

FloatArray = NDArray[np.float64]

IDENTITY: FloatArray = np.array([0.0, 0.0, 0.0, 1.0])


class QuaternionError(ValueError):
    """A quaternion that cannot stand for a rotation (wrong shape, non-finite, zero norm)."""


def as_unit(q: ArrayLike, *, name: str = "quaternion", tolerance: float = 1e-6) -> FloatArray:
    """Return ``q`` as a float array, checked to be a finite unit quaternion.

    A norm within ``tolerance`` of 1 is renormalised silently; anything else raises
    :class:`QuaternionError` naming ``name``.
    """
    try:
        arr = np.asarray(q, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise QuaternionError(f"{name} must be 4 numbers (x, y, z, w), got {q!r}") from exc
    if arr.shape[-1:] != (4,):
        raise QuaternionError(f"{name} must have 4 components (x, y, z, w), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise QuaternionError(f"{name} has a non-finite component: {arr.tolist()}")
    norm = np.linalg.norm(arr, axis=-1)
    if np.any(np.abs(norm - 1.0) > tolerance):
        raise QuaternionError(
            f"{name} must be a unit quaternion (x, y, z, w); its norm is {np.ravel(norm).tolist()}"
        )
    return np.asarray(arr / norm[..., None], dtype=np.float64)


def normalize(q: ArrayLike) -> FloatArray:
    """Scale to unit norm; raises :class:`QuaternionError` on a zero or non-finite norm."""
    arr = np.asarray(q, dtype=np.float64)
    norm = np.linalg.norm(arr, axis=-1)
    if not np.all(np.isfinite(norm)) or np.any(norm == 0.0):
        raise QuaternionError("cannot normalise a zero or non-finite quaternion")
    return np.asarray(arr / norm[..., None], dtype=np.float64)


def conjugate(q: ArrayLike) -> FloatArray:
    """The inverse rotation of a unit quaternion."""
    arr = np.array(q, dtype=np.float64)
    arr[..., :3] *= -1.0
    return arr


@register_jitable(inline="always")
def product(px: Any, py: Any, pz: Any, pw: Any, qx: Any, qy: Any, qz: Any,
            qw: Any) -> tuple[Any, Any, Any, Any]:
    """Hamilton product ``p (x) q`` by components (x, y, z, w): the one definition, for
    numbers or arrays, in Python and in compiled loops."""
    return (pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
            pw * qw - px * qx - py * qy - pz * qz)


@register_jitable(inline="always")
def rotation_angle(px: float, py: float, pz: float, pw: float, qx: float, qy: float,
                   qz: float, qw: float) -> float:
    """Rotation angle (rad, in [0, pi]) of ``p^-1 (x) q`` for unit ``p``, ``q`` (as
    :func:`angle_between`)."""
    dx, dy, dz, dw = product(-px, -py, -pz, pw, qx, qy, qz, qw)
    return angle_of(dx, dy, dz, dw)


@register_jitable(inline="always")
def angle_of(x: float, y: float, z: float, w: float) -> float:
    """Rotation angle (rad, in [0, pi]) of the unit quaternion ``(x, y, z, w)``."""
    return 2.0 * math.atan2(math.sqrt(x * x + y * y + z * z), abs(w))


@register_jitable(inline="always")
def log_components(x: float, y: float, z: float, w: float) -> tuple[float, float, float]:
    """The rotation vector (axis times angle, rad, the shorter rotation) of a unit
    quaternion by components: ``Exp``'s inverse, the one definition for Python and
    compiled loops."""
    if w < 0.0:
        x, y, z, w = -x, -y, -z, -w
    sine = math.sqrt(x * x + y * y + z * z)
    scale = 2.0 * math.atan2(sine, w) / sine if sine > 1e-12 else 2.0
    return x * scale, y * scale, z * scale


def to_rotation_vector(q: ArrayLike) -> FloatArray:
    """:func:`log_components` of quaternions ``(..., 4)``: rotation vectors ``(..., 3)``,
    the inverse of :func:`from_rotation_vector` (angles up to pi)."""
    d = np.asarray(q, dtype=np.float64)
    d = np.where(d[..., 3:4] < 0.0, -d, d)
    sine = np.linalg.norm(d[..., :3], axis=-1)
    safe = np.where(sine > 1e-12, sine, 1.0)
    scale = np.where(sine > 1e-12, 2.0 * np.arctan2(sine, d[..., 3]) / safe, 2.0)
    return np.asarray(d[..., :3] * scale[..., None], dtype=np.float64)


def multiply(p: ArrayLike, q: ArrayLike) -> FloatArray:
    """Hamilton product ``p (x) q`` (apply ``q`` first, then ``p``)."""
    a = np.asarray(p, dtype=np.float64)
    b = np.asarray(q, dtype=np.float64)
    return np.stack(product(a[..., 0], a[..., 1], a[..., 2], a[..., 3],
                            b[..., 0], b[..., 1], b[..., 2], b[..., 3]), axis=-1)


def to_matrix(q: ArrayLike) -> FloatArray:
    """Rotation matrix ``C`` with ``v_I = C @ v_B`` for a unit quaternion."""
    a = np.asarray(q, dtype=np.float64)
    x, y, z, w = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    m = np.empty((*a.shape[:-1], 3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - z * w)
    m[..., 0, 2] = 2 * (x * z + y * w)
    m[..., 1, 0] = 2 * (x * y + z * w)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - x * w)
    m[..., 2, 0] = 2 * (x * z - y * w)
    m[..., 2, 1] = 2 * (y * z + x * w)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


@register_jitable(inline="always")
def _shepperd(c00: float, c01: float, c02: float, c10: float, c11: float, c12: float,
              c20: float, c21: float, c22: float) -> tuple[float, float, float, float]:
    """Shepperd's method: the quaternion (x, y, z, w; unit, w >= 0) of a rotation matrix,
    from the largest of 4 w^2, 4 x^2, 4 y^2, 4 z^2 (up to 1 +): the stable branch."""
    trace = c00 + c11 + c22
    i = 0
    largest = trace
    if c00 > largest:
        i, largest = 1, c00
    if c11 > largest:
        i, largest = 2, c11
    if c22 > largest:
        i = 3
    if i == 0:
        w = 0.5 * math.sqrt(1.0 + trace)
        x, y, z = (c21 - c12) / (4 * w), (c02 - c20) / (4 * w), (c10 - c01) / (4 * w)
    elif i == 1:
        x = 0.5 * math.sqrt(1.0 + 2 * c00 - trace)
        y, z, w = (c01 + c10) / (4 * x), (c02 + c20) / (4 * x), (c21 - c12) / (4 * x)
    elif i == 2:
        y = 0.5 * math.sqrt(1.0 + 2 * c11 - trace)
        x, z, w = (c01 + c10) / (4 * y), (c12 + c21) / (4 * y), (c02 - c20) / (4 * y)
    else:
        z = 0.5 * math.sqrt(1.0 + 2 * c22 - trace)
        x, y, w = (c02 + c20) / (4 * z), (c12 + c21) / (4 * z), (c10 - c01) / (4 * z)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if w < 0:
        norm = -norm
    return x / norm, y / norm, z / norm, w / norm


@numba.njit(cache=True, nogil=True)
def _from_matrices(c: FloatArray, out: FloatArray) -> None:  # pragma: no cover (compiled)
    for n in range(c.shape[0]):
        out[n, 0], out[n, 1], out[n, 2], out[n, 3] = _shepperd(
            c[n, 0, 0], c[n, 0, 1], c[n, 0, 2], c[n, 1, 0], c[n, 1, 1], c[n, 1, 2],
            c[n, 2, 0], c[n, 2, 1], c[n, 2, 2])


def from_matrix(m: ArrayLike) -> FloatArray:
    """Unit quaternion (w >= 0) of a proper rotation matrix (Shepperd's method); a stack
    ``(..., 3, 3)`` gives ``(..., 4)``."""
    c = np.asarray(m, dtype=np.float64)
    if c.ndim < 2 or c.shape[-2:] != (3, 3):
        raise ValueError(f"rotation matrix must be 3x3, got shape {c.shape}")
    flat = np.ascontiguousarray(c.reshape(-1, 3, 3))
    out = np.empty((len(flat), 4))
    _from_matrices(flat, out)
    if not np.all(np.isfinite(out)):
        raise QuaternionError("cannot normalise a zero or non-finite quaternion")
    return out.reshape(*c.shape[:-2], 4)


def from_rotation_vector(v: ArrayLike) -> FloatArray:
    """Quaternion of a rotation by ``|v|`` radians about ``v / |v|``."""
    vec = np.asarray(v, dtype=np.float64)
    angle = np.linalg.norm(vec, axis=-1)
    half = 0.5 * angle
    # sin(a/2)/a, with its limit 1/2 at a = 0.
    scale = np.where(angle > 1e-12, np.sin(half) / np.where(angle > 1e-12, angle, 1.0), 0.5)
    return np.concatenate([vec * scale[..., None], np.cos(half)[..., None]], axis=-1)


def rotate(q: ArrayLike, v: ArrayLike) -> FloatArray:
    """Rotate body-frame vectors ``v`` into the inertial frame with ``q``."""
    return np.asarray(np.einsum("...ij,...j->...i", to_matrix(q), np.asarray(v, dtype=np.float64)),
                      dtype=np.float64)


def angle_between(q_true: ArrayLike, q_pred: ArrayLike) -> FloatArray:
    """Rotation angle (rad, in [0, pi]) of ``q_true^-1 (x) q_pred``."""
    d = multiply(conjugate(q_true), q_pred)
    vec = np.linalg.norm(d[..., :3], axis=-1)
    return np.asarray(2.0 * np.arctan2(vec, np.abs(d[..., 3])), dtype=np.float64)


def slerp(q0: ArrayLike, q1: ArrayLike, fraction: ArrayLike) -> FloatArray:
    """Spherical linear interpolation from ``q0`` (fraction 0) to ``q1`` (fraction 1)."""
    a = np.asarray(q0, dtype=np.float64)
    b = np.asarray(q1, dtype=np.float64)
    s = np.asarray(fraction, dtype=np.float64)
    dot = np.sum(a * b, axis=-1)
    b = np.where((dot < 0)[..., None], -b, b)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    small = sin_theta < 1e-9
    safe = np.where(small, 1.0, sin_theta)
    wa = np.where(small, 1.0 - s, np.sin((1.0 - s) * theta) / safe)
    wb = np.where(small, s, np.sin(s * theta) / safe)
    return normalize(wa[..., None] * a + wb[..., None] * b)
