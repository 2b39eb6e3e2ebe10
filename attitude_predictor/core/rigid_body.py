"""Rigid body model: inertia validation, principal frame, spin axis, frame mapping.

The user gives the inertia in *their* body frame (three principal moments, or a
symmetric 3x3 tensor). The perturbation solution works in the paper's frame:
principal axes, ``z`` along the spin axis and pointing so that the spin rate is
positive, equatorial axes ordered so that ``Iy >= Ix`` (van der Ha, Sec. 2.1).
:class:`PaperFrame` maps vectors and quaternions between the two, so callers never
see the internal frame.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from attitude_predictor.core import dynamics
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.checks import largest_asymmetry

__all__ = [
    "AXIS_NAMES",
    "SPIN_KINDS",
    "InertiaError",
    "IntermediateAxisSpinError",
    "PaperFrame",
    "PaperFrames",
    "RigidBody",
    "SpinKind",
    "paper_frames",
    "principal_axes",
]

FloatArray = NDArray[np.float64]
SpinKind = Literal["major", "minor", "intermediate", "degenerate"]
SPIN_KINDS: tuple[SpinKind, ...] = ("major", "minor", "intermediate", "degenerate")
AXIS_NAMES = ("x", "y", "z")

# Relative tolerance for symmetry of the tensor and for the triangle inequality:
# a thin disc (Iz = Ix + Iy exactly) is a valid body.
_RELATIVE_TOLERANCE = 1e-9


class InertiaError(ValueError):
    """The inertia cannot belong to a rigid body; the message names the violated condition."""


class IntermediateAxisSpinError(ValueError):
    """Spin about the intermediate principal axis: unstable, and outside the theory."""


@dataclass(frozen=True)
class PaperFrame:
    """The paper's principal frame for one choice of spin axis and spin sign.

    ``matrix`` has the paper's x, y, z axes as columns, in the user's body frame:
    ``v_body = matrix @ v_paper``.
    """

    matrix: FloatArray
    moments: FloatArray  # (Ix, Iy, Iz) in the paper frame, Iy >= Ix
    spin_index: int  # index of the spin axis among RigidBody.moments (ascending)
    spin_kind: SpinKind

    @property
    def quaternion(self) -> FloatArray:
        """Rotation from paper-frame vectors to body-frame vectors, (x, y, z, w)."""
        return quat.from_matrix(self.matrix)

    @functools.cached_property
    def tensor(self) -> FloatArray:
        """The inertia tensor in the paper frame, ``diag(moments)`` (kg m^2)."""
        return np.diag(self.moments)

    @functools.cached_property
    def inverse(self) -> FloatArray:
        """The inverse of :attr:`tensor` (the numerical integrator's)."""
        return np.asarray(np.linalg.inv(self.tensor), dtype=np.float64)

    @property
    def spin_axis_body(self) -> FloatArray:
        """Unit vector of the paper's +z axis in the user's body frame."""
        return np.asarray(self.matrix[:, 2], dtype=np.float64)

    def vector_to_paper(self, v_body: ArrayLike) -> FloatArray:
        return np.asarray(np.asarray(v_body, dtype=np.float64) @ self.matrix, dtype=np.float64)

    def vector_from_paper(self, v_paper: ArrayLike) -> FloatArray:
        return np.asarray(np.asarray(v_paper, dtype=np.float64) @ self.matrix.T, dtype=np.float64)

    def quaternion_to_paper(self, q_body: ArrayLike) -> FloatArray:
        """Attitude of the paper frame, given the attitude of the user's body frame."""
        return quat.multiply(q_body, self.quaternion)

    def quaternion_from_paper(self, q_paper: ArrayLike) -> FloatArray:
        """Attitude of the user's body frame, given the attitude of the paper frame."""
        return quat.multiply(q_paper, quat.conjugate(self.quaternion))


def _as_tensor(inertia: ArrayLike) -> FloatArray:
    try:
        arr = np.asarray(inertia, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InertiaError(f"inertia must be numbers, got {inertia!r}") from exc
    if arr.shape == (3,):
        tensor = np.diag(arr)
    elif arr.shape in ((3, 3), (9,)):
        tensor = arr.reshape(3, 3)
    else:
        raise InertiaError(
            "inertia must be 3 principal moments or a 3x3 tensor (9 numbers), "
            f"got shape {arr.shape}"
        )
    entries = tensor.ravel().tolist()  # (the checks in plain floats: 9 numbers)
    if not all(math.isfinite(v) for v in entries):
        raise InertiaError(f"inertia must be finite, got {tensor.tolist()}")
    scale = max(abs(v) for v in entries)
    if scale == 0.0:
        raise InertiaError("inertia must be positive definite, got all zeros")
    if largest_asymmetry(entries) > _RELATIVE_TOLERANCE * scale:
        raise InertiaError(f"inertia tensor must be symmetric, got {tensor.tolist()}")
    return np.asarray(0.5 * (tensor + tensor.T), dtype=np.float64)


@dataclass(frozen=True)
class RigidBody:
    """A validated rigid body. Build it with :meth:`from_inertia`."""

    tensor: FloatArray  # (3, 3) kg m^2, user body frame
    moments: FloatArray  # (3,) principal moments, ascending
    axes: FloatArray  # (3, 3) principal axes as columns, right-handed, user body frame

    @classmethod
    def from_inertia(cls, inertia: ArrayLike) -> RigidBody:
        """Validate ``inertia`` (3 moments or a 3x3 tensor, kg m^2) and find its principal frame.

        Raises :class:`InertiaError` naming the violated condition: shape, finiteness,
        symmetry, positive definiteness, or the triangle inequality ``I_i <= I_j + I_k``.
        """
        tensor = _as_tensor(inertia)
        moments, axes = np.linalg.eigh(tensor)
        if moments[0] <= 0.0:
            raise InertiaError(
                f"inertia must be positive definite; principal moments are {moments.tolist()}"
            )
        total = float(np.sum(moments))
        for i in range(3):
            if moments[i] > total - moments[i] + _RELATIVE_TOLERANCE * total:
                raise InertiaError(
                    "inertia violates the triangle inequality: principal moment "
                    f"{moments[i]:g} exceeds the sum of the other two ({total - moments[i]:g})"
                )
        if np.linalg.det(axes) < 0:
            axes[:, 0] *= -1.0
        return cls(tensor=tensor, moments=moments, axes=np.asarray(axes, dtype=np.float64))

    @property
    def inverse_tensor(self) -> FloatArray:
        return np.asarray(np.linalg.inv(self.tensor), dtype=np.float64)

    def angular_acceleration(self, omega: ArrayLike, torque: ArrayLike) -> FloatArray:
        """Euler's equations in the body frame: ``I w' = T - w x (I w)`` (eq. 2), rad/s^2."""
        w = np.asarray(omega, dtype=np.float64)
        t = np.broadcast_to(np.asarray(torque, dtype=np.float64), w.shape)
        return np.asarray(np.stack(dynamics.angular_acceleration(
            self.tensor, self.inverse_tensor, t[..., 0], t[..., 1], t[..., 2], w[..., 0],
            w[..., 1], w[..., 2]), axis=-1), dtype=np.float64)

    def spin_index(self, omega_body: ArrayLike, spin_axis: str | None = None) -> int:
        """Index (into :attr:`moments`) of the spin axis.

        ``None`` or ``"auto"`` picks the principal axis with the largest rate component;
        ``"x"``, ``"y"`` or ``"z"`` names a body axis, and the principal axis closest to
        it is taken.
        """
        if spin_axis is None or spin_axis == "auto":
            w_principal = np.asarray(omega_body, dtype=np.float64) @ self.axes
            return int(np.argmax(np.abs(w_principal)))
        if spin_axis not in AXIS_NAMES:
            raise ValueError(f"spin_axis must be one of auto, x, y, z; got {spin_axis!r}")
        body_axis = AXIS_NAMES.index(spin_axis)
        return int(np.argmax(np.abs(self.axes[body_axis, :])))

    def paper_frame(self, spin_index: int, spin_sign: float = 1.0) -> PaperFrame:
        """The paper's frame with z along principal axis ``spin_index`` times ``spin_sign``."""
        others = [i for i in range(3) if i != spin_index]  # ascending moments: Iy >= Ix
        ez = self.axes[:, spin_index] * (1.0 if spin_sign >= 0 else -1.0)
        ex = self.axes[:, others[0]].copy()
        ey = self.axes[:, others[1]].copy()
        matrix = np.column_stack([ex, ey, ez])
        if np.linalg.det(matrix) < 0:
            matrix[:, 0] *= -1.0
        ix, iy, iz = (self.moments[others[0]], self.moments[others[1]], self.moments[spin_index])
        return PaperFrame(
            matrix=np.asarray(matrix, dtype=np.float64),
            moments=np.array([ix, iy, iz]),
            spin_index=spin_index,
            spin_kind=_spin_kind(float(ix), float(iy), float(iz)),
        )

    def frame_for(self, omega_body: ArrayLike, spin_axis: str | None = None) -> PaperFrame:
        """Paper frame for a state: spin axis as :meth:`spin_index`, z so that spin > 0."""
        index = self.spin_index(omega_body, spin_axis)
        spin = float(np.asarray(omega_body, dtype=np.float64) @ self.axes[:, index])
        return self.paper_frame(index, 1.0 if spin >= 0 else -1.0)


def _spin_kind(ix: float, iy: float, iz: float) -> SpinKind:
    scale = _RELATIVE_TOLERANCE * max(ix, iy, iz)
    if iz > iy + scale:
        return "major"
    if iz < ix - scale:
        return "minor"
    if abs(iz - iy) <= scale or abs(iz - ix) <= scale:
        return "degenerate"
    return "intermediate"


# --- many bodies at once ---------------------------------------------------------------
# The same arithmetic as RigidBody.from_inertia, RigidBody.paper_frame and _spin_kind, as
# array operations over bodies (numpy's eigh of a stack runs LAPACK per matrix, as for one).


def principal_axes(inertia: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Validated tensors ``(D, 3, 3)``, ascending principal moments ``(D, 3)`` and
    right-handed principal axes ``(D, 3, 3)`` (columns) of ``D`` bodies, each as
    :meth:`RigidBody.from_inertia` gives them; ``inertia`` ``(D, 3)`` moments or ``(D, 3,
    3)`` tensors. Raises that method's :class:`InertiaError` for the first bad body."""
    arr = np.asarray(inertia, dtype=np.float64)
    if arr.ndim == 2 and arr.shape[1] == 3:
        tensors = arr[:, :, None] * np.eye(3)[None]
    elif arr.ndim == 3 and arr.shape[1:] == (3, 3):
        tensors = arr
    else:
        raise InertiaError(f"inertia must be (D, 3) moments or (D, 3, 3) tensors, got shape "
                           f"{arr.shape}")
    finite = np.all(np.isfinite(tensors), axis=(1, 2))
    scale = np.max(np.abs(np.where(finite[:, None, None], tensors, 0.0)), axis=(1, 2))
    asymmetry = np.max(np.abs(tensors - np.swapaxes(tensors, 1, 2)), axis=(1, 2))
    bad = ~finite | (scale == 0.0) | (asymmetry > _RELATIVE_TOLERANCE * scale)
    if np.any(bad):
        RigidBody.from_inertia(arr[int(np.flatnonzero(bad)[0])])  # raises its message
    tensors = 0.5 * (tensors + np.swapaxes(tensors, 1, 2))
    moments, axes = np.linalg.eigh(tensors)
    total = np.sum(moments, axis=1)
    bad = (moments[:, 0] <= 0.0) | np.any(
        moments > total[:, None] - moments + _RELATIVE_TOLERANCE * total[:, None], axis=1)
    if np.any(bad):
        RigidBody.from_inertia(arr[int(np.flatnonzero(bad)[0])])  # raises its message
    flip = np.linalg.det(axes) < 0
    axes[flip, :, 0] *= -1.0
    return (np.ascontiguousarray(tensors), np.ascontiguousarray(moments),
            np.ascontiguousarray(axes))


@dataclass(frozen=True)
class PaperFrames:
    """:class:`PaperFrame` of ``S`` states as arrays: ``matrix`` ``(S, 3, 3)``, ``moments``
    ``(S, 3)``, ``quaternion`` ``(S, 4)`` (paper to body), ``kind`` ``(S,)`` (index into
    :data:`SPIN_KINDS`)."""

    matrix: FloatArray
    moments: FloatArray
    quaternion: FloatArray
    kind: NDArray[np.int64]


_OTHERS = np.array([[1, 2], [0, 2], [0, 1]], dtype=np.int64)  # ascending: Iy >= Ix


def paper_frames(moments: FloatArray, axes: FloatArray, spin_index: NDArray[np.int64],
                 positive: NDArray[np.bool_]) -> PaperFrames:
    """:meth:`RigidBody.paper_frame` of ``S`` states: principal ``moments`` ``(S, 3)`` and
    ``axes`` ``(S, 3, 3)`` of each state's body, its spin index ``(S,)`` and whether the
    spin along that axis is positive ``(S,)``."""
    rows = np.arange(len(spin_index))
    others = _OTHERS[spin_index]
    ez = axes[rows, :, spin_index] * np.where(positive, 1.0, -1.0)[:, None]
    matrix = np.stack([axes[rows, :, others[:, 0]], axes[rows, :, others[:, 1]], ez], axis=2)
    flip = np.linalg.det(matrix) < 0
    matrix[flip, :, 0] *= -1.0
    ix, iy, iz = (moments[rows, others[:, 0]], moments[rows, others[:, 1]],
                  moments[rows, spin_index])
    scale = _RELATIVE_TOLERANCE * np.maximum(np.maximum(ix, iy), iz)
    kind = np.where(iz > iy + scale, 0, np.where(
        iz < ix - scale, 1, np.where((np.abs(iz - iy) <= scale) | (np.abs(iz - ix) <= scale),
                                     3, 2)))
    return PaperFrames(matrix=np.ascontiguousarray(matrix),
                       moments=np.ascontiguousarray(np.stack([ix, iy, iz], axis=1)),
                       quaternion=quat.from_matrix(matrix), kind=kind.astype(np.int64))
