"""The uncertainty input model: how the inputs of a propagation are perturbed.

One definition of every input's uncertainty, used by the Monte Carlo dispersion
and by anything that propagates a covariance. Conventions:

* **Initial rates** ``omega0``: a 3x3 covariance, rad^2/s^2, body frame;
  ``omega_true = omega0 + d`` with ``d ~ N(0, omega0_covariance)``.
* **Initial attitude** ``q0``: a 3x3 covariance, rad^2, of the error rotation
  vector ``dtheta`` in the body frame: ``q_true = q0 (x) Exp(dtheta)``, Hamilton
  product, quaternions (x, y, z, w) body-to-inertial, ``Exp(v)`` the rotation by
  ``|v|`` about ``v / |v|``.
* **Inertia**: either three standard deviations in kg m^2, one per principal moment
  (``inertia_stddev`` of 3 numbers; the moments as given when the inertia is three
  moments, else the principal moments in ascending order), or one relative 1-sigma
  ``r`` applied independently to each principal moment (``I_k (1 + e_k)``,
  ``e_k ~ N(0, r^2)``), for any inertia. A tensor keeps its principal axes:
  ``I_true = R diag(m_true) R^T``.
* **Torque** ``(magnitude, direction)``: the magnitude is scaled by ``(1 + e)``,
  ``e ~ N(0, magnitude^2)``, and the direction is turned by the small rotation
  ``Exp(a u1 + b u2)`` whose components ``a``, ``b`` along two unit vectors
  perpendicular to the nominal direction are independent, each of 1-sigma
  ``direction`` rad. Drawn independently for every schedule entry; a zero torque
  stays zero.

The ``apply_*`` functions take the deviates (any distribution: the dispersion's
uniform or truncated normal draws go through the same code); the ``draw_*``
functions draw normal deviates from a :class:`numpy.random.Generator`, vectorised
over ``count`` samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.checks import largest_asymmetry

__all__ = [
    "TorqueStddev",
    "UncertaintyError",
    "UncertaintyModel",
    "apply_attitude",
    "apply_inertia",
    "apply_torque",
    "draw_attitude",
    "draw_inertia",
    "draw_rates",
    "draw_torque",
    "perpendicular_basis",
    "principal_decomposition",
    "torque_columns",
]

FloatArray = NDArray[np.float64]


class UncertaintyError(ValueError):
    """An uncertainty input that breaks its definition (shape, sign, symmetry)."""


@dataclass(frozen=True)
class TorqueStddev:
    """Torque uncertainty: ``magnitude`` relative 1-sigma, ``direction`` rad 1-sigma."""

    magnitude: float = 0.0
    direction: float = 0.0

    def __post_init__(self) -> None:
        for name in ("magnitude", "direction"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise UncertaintyError(f"torque_stddev.{name} must be a finite number >= 0, "
                                       f"got {value!r}")


def _covariance(value: ArrayLike, name: str) -> FloatArray:
    try:
        cov = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise UncertaintyError(f"{name} must be a 3x3 matrix of numbers, got {value!r}") from exc
    entries = cov.ravel().tolist() if cov.shape == (3, 3) else []
    if not entries or not all(math.isfinite(v) for v in entries):
        raise UncertaintyError(f"{name} must be a finite 3x3 matrix, got shape {cov.shape}")
    scale = max(abs(v) for v in entries) or 1.0
    if largest_asymmetry(entries) > 1e-9 * scale:
        raise UncertaintyError(f"{name} must be symmetric, got {cov.tolist()}")
    # positive definite by the leading minors of the lower triangle (what eigvalsh
    # reads; exact to rounding, far inside the tolerance), else the eigenvalues decide
    a, b, c, d, e, f = (entries[0], entries[3], entries[4], entries[6], entries[7],
                        entries[8])
    minor = a * c - b * b
    definite = a > 0.0 and minor > 0.0 and (
        a * (c * f - e * e) - b * (b * f - e * d) + d * (b * e - c * d)) > 0.0
    if not definite and float(np.min(np.linalg.eigvalsh(cov))) < -1e-9 * scale:
        raise UncertaintyError(f"{name} must be positive semi-definite, got {cov.tolist()}")
    return np.asarray(0.5 * (cov + cov.T), dtype=np.float64)


@dataclass(frozen=True)
class UncertaintyModel:
    """All uncertainty inputs; each ``None`` means that input is exact.

    ``inertia_stddev``: 3 numbers (kg m^2, per principal moment) or, with
    ``inertia_relative=True``, one number (relative 1-sigma per principal moment).
    """

    omega0_covariance: FloatArray | None = None
    q0_covariance: FloatArray | None = None
    inertia_stddev: FloatArray | None = None
    inertia_relative: bool = False
    torque_stddev: TorqueStddev | None = None

    @classmethod
    def build(cls, *, omega0_covariance: ArrayLike | None = None,
              q0_covariance: ArrayLike | None = None,
              inertia_stddev: ArrayLike | float | None = None,
              torque_stddev: tuple[float, float] | TorqueStddev | None = None
              ) -> UncertaintyModel:
        """Validate the inputs as the public API spells them: a single number for
        ``inertia_stddev`` is relative, three numbers are kg m^2 per principal moment."""
        rates = None if omega0_covariance is None else _covariance(
            omega0_covariance, "omega0_covariance")
        attitude = None if q0_covariance is None else _covariance(q0_covariance, "q0_covariance")
        inertia: FloatArray | None = None
        relative = False
        if inertia_stddev is not None:
            arr = np.atleast_1d(np.asarray(inertia_stddev, dtype=np.float64))
            if arr.shape not in ((1,), (3,)) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise UncertaintyError("inertia_stddev must be one relative 1-sigma or 3 "
                                       f"standard deviations (kg m^2), all >= 0; got "
                                       f"{inertia_stddev!r}")
            relative = arr.shape == (1,)
            inertia = arr
        torque: TorqueStddev | None = None
        if isinstance(torque_stddev, TorqueStddev):
            torque = torque_stddev
        elif torque_stddev is not None:
            try:
                magnitude, direction = torque_stddev
            except (TypeError, ValueError) as exc:
                raise UncertaintyError("torque_stddev must be a pair (magnitude, direction), "
                                       f"got {torque_stddev!r}") from exc
            torque = TorqueStddev(float(magnitude), float(direction))
        return cls(rates, attitude, inertia, relative, torque)


def principal_decomposition(inertia: ArrayLike) -> tuple[FloatArray, FloatArray | None]:
    """Principal moments and axes: 3 moments are returned as given with axes ``None``;
    a 3x3 tensor (or 9 numbers) gives ascending moments and the axes as columns."""
    arr = np.asarray(inertia, dtype=np.float64)
    if arr.shape == (3,):
        return arr.copy(), None
    if arr.shape not in ((3, 3), (9,)):
        raise UncertaintyError(f"inertia must be 3 moments or a 3x3 tensor, got shape "
                               f"{arr.shape}")
    tensor = arr.reshape(3, 3)
    moments, axes = np.linalg.eigh(0.5 * (tensor + tensor.T))
    return np.asarray(moments, dtype=np.float64), np.asarray(axes, dtype=np.float64)


def apply_inertia(inertia: ArrayLike, *, absolute: ArrayLike | None = None,
                  relative: ArrayLike | None = None) -> FloatArray:
    """Perturbed inertias: principal moments ``(n, 3)`` for 3 given moments, tensors
    ``(n, 3, 3)`` (same principal axes) for a tensor. ``absolute``: ``(n, 3)`` kg m^2
    added to the moments; ``relative``: ``(n, 3)`` ``e`` with ``m (1 + e)``."""
    moments, axes = principal_decomposition(inertia)
    out: FloatArray | None = None
    for deviates, is_relative in ((absolute, False), (relative, True)):
        if deviates is None:
            continue
        d = np.asarray(deviates, dtype=np.float64)
        base = moments if out is None else out
        out = base * (1.0 + d) if is_relative else base + d
    if out is None:
        out = moments[None, :].copy()
    if axes is None:
        return np.asarray(out, dtype=np.float64)
    return np.asarray(np.einsum("ij,nj,kj->nik", axes, out, axes), dtype=np.float64)


def perpendicular_basis(direction: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Two unit vectors ``(..., 3)`` perpendicular to ``direction`` and to each other
    (``u1 x u2`` along ``direction``); any basis for a zero vector."""
    d = np.asarray(direction, dtype=np.float64)
    norm = np.linalg.norm(d, axis=-1, keepdims=True)
    unit = np.where(norm > 0, d / np.where(norm > 0, norm, 1.0), np.array([0.0, 0.0, 1.0]))
    # the body axis least aligned with the direction as a helper
    helper = np.zeros_like(unit)
    np.put_along_axis(helper, np.argmin(np.abs(unit), axis=-1)[..., None], 1.0, axis=-1)
    u1 = np.cross(unit, helper)
    u1 /= np.linalg.norm(u1, axis=-1, keepdims=True)
    return np.asarray(u1, dtype=np.float64), np.asarray(np.cross(unit, u1), dtype=np.float64)


def apply_torque(torque: ArrayLike, *, magnitude: ArrayLike | None = None,
                 direction: ArrayLike | None = None) -> FloatArray:
    """Perturbed torques ``(n, 3)`` of one nominal torque ``(3,)`` (or per sample
    ``(n, 3)``): ``magnitude`` ``(n,)`` the ``e`` of ``(1 + e)``; ``direction`` ``(n, 2)``
    the rotation components (rad) along :func:`perpendicular_basis`. Zero stays zero."""
    t = np.asarray(torque, dtype=np.float64)
    sizes = [np.shape(a)[0] for a in (magnitude, direction) if a is not None]
    n = sizes[0] if sizes else (t.shape[0] if t.ndim == 2 else 1)
    out = np.broadcast_to(t, (n, 3)).copy()
    if direction is not None:
        d = np.asarray(direction, dtype=np.float64)
        u1, u2 = perpendicular_basis(out)
        rotation = d[:, :1] * u1 + d[:, 1:2] * u2
        out = quat.rotate(quat.from_rotation_vector(rotation), out)
    if magnitude is not None:
        out = out * (1.0 + np.asarray(magnitude, dtype=np.float64))[:, None]
    return np.asarray(out, dtype=np.float64)


def torque_columns(torque: ArrayLike, stddev: TorqueStddev) -> FloatArray:
    """The first-order torque errors ``(k, 3)`` per 1-sigma of one nominal torque
    ``(3,)``: :func:`apply_torque` linearised, ``dT = e T + a u1 x T + b u2 x T`` (the
    rotation ``Exp(a u1 + b u2)`` to first order), so that ``sum dT dT^T`` is the
    torque's covariance; only the columns of non-zero 1-sigma, none for a zero
    torque."""
    t = np.asarray(torque, dtype=np.float64)
    if not np.any(t != 0.0):
        return np.zeros((0, 3))
    u1, u2 = perpendicular_basis(t)
    columns = [stddev.magnitude * t] if stddev.magnitude > 0.0 else []
    if stddev.direction > 0.0:
        columns += [stddev.direction * np.cross(u1, t), stddev.direction * np.cross(u2, t)]
    return np.asarray(np.array(columns).reshape(-1, 3), dtype=np.float64)


def apply_attitude(q0: ArrayLike, dtheta: ArrayLike) -> FloatArray:
    """``q0 (x) Exp(dtheta)`` for ``dtheta`` ``(n, 3)`` rad in the body frame: ``(n, 4)``."""
    d = np.asarray(dtheta, dtype=np.float64)
    q = quat.multiply(np.asarray(q0, dtype=np.float64), quat.from_rotation_vector(d))
    return np.asarray(q, dtype=np.float64)


def _normal_3(rng: np.random.Generator, covariance: FloatArray, count: int) -> FloatArray:
    """``count`` draws of N(0, covariance) (semi-definite allowed, via eigh)."""
    values, vectors = np.linalg.eigh(covariance)
    root = vectors * np.sqrt(np.clip(values, 0.0, None))
    return np.asarray(rng.standard_normal((count, 3)) @ root.T, dtype=np.float64)


def draw_rates(rng: np.random.Generator, omega0: ArrayLike, covariance: ArrayLike,
               count: int) -> FloatArray:
    """``count`` initial rates ``(count, 3)``: ``omega0 + N(0, covariance)``."""
    cov = _covariance(covariance, "omega0_covariance")
    return np.asarray(np.asarray(omega0, dtype=np.float64) + _normal_3(rng, cov, count),
                      dtype=np.float64)


def draw_attitude(rng: np.random.Generator, q0: ArrayLike, covariance: ArrayLike,
                  count: int) -> FloatArray:
    """``count`` attitudes ``q0 (x) Exp(dtheta)``, ``dtheta ~ N(0, covariance)``."""
    return apply_attitude(q0, _normal_3(rng, _covariance(covariance, "q0_covariance"), count))


def draw_inertia(rng: np.random.Generator, inertia: ArrayLike, stddev: ArrayLike | float,
                 count: int, *, relative: bool) -> FloatArray:
    """``count`` inertias (as :func:`apply_inertia`) with normal deviates: ``stddev``
    3 numbers in kg m^2 or (``relative``) one relative 1-sigma per principal moment."""
    sigma = np.asarray(stddev, dtype=np.float64)
    deviates = rng.standard_normal((count, 3)) * sigma
    if relative:
        return apply_inertia(inertia, relative=deviates)
    return apply_inertia(inertia, absolute=deviates)


def draw_torque(rng: np.random.Generator, torque: ArrayLike, stddev: TorqueStddev,
                count: int) -> FloatArray:
    """``count`` torques ``(count, 3)`` of one nominal torque (one schedule entry)."""
    magnitude = rng.standard_normal(count) * stddev.magnitude
    direction = rng.standard_normal((count, 2)) * stddev.direction
    return apply_torque(torque, magnitude=magnitude, direction=direction)
