"""Which way to point a torque: the direction in a body plane that minimises an objective.

A torque of fixed magnitude acts along ``cos(angle) a + sin(angle) b`` (``a``, ``b`` the
two body axes of ``plane``) from the epoch to the end of the window; for each possible
initial state the objective (:mod:`~attitude_predictor.planning.objectives`) is taken at
the end of the window, and the states are combined by ``max`` (the worst case, the
paper's minimax for HIPPARCOS) or ``mean`` of the absolute values. The angle is scanned
over the full circle on the perturbation solution, the best sample refined by bounded
Brent minimisation between its neighbours, and the optimum checked by the numerical
reference.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from attitude_predictor.core.rigid_body import AXIS_NAMES
from attitude_predictor.planning.model import (
    Model,
    NumericalModel,
    PerturbationModel,
    States,
    check_settings,
)
from attitude_predictor.planning.objectives import (
    HIPPARCOS_HALF_BASIC_ANGLE,
    OBJECTIVES,
    ObjectiveName,
    evaluate,
)

__all__ = ["Aggregate", "DirectionProblem", "TorqueDirectionResult", "direction_objective",
           "find_direction", "make_problem", "torque_direction"]

FloatArray = NDArray[np.float64]
Aggregate = Literal["max", "mean"]
# The error estimate is validated to bound the true error within a factor of 3; the
# floor covers the numerical reference's own error (rtol 1e-11) and round-off.
_ESTIMATE_FACTOR = 3.0
_ACCURACY_FLOOR = 1e-9


@dataclass(frozen=True)
class TorqueDirectionResult:
    """The best torque direction.

    ``angle`` (rad, from the plane's first axis towards its second, in (-pi, pi] for a
    search over the full circle, else within ``angle_range``),
    ``direction`` (unit 3-vector, body frame), ``objective_value`` (the aggregate at the
    optimum, perturbation solution; rad or rad/s), ``angles`` and ``objective_values``
    (the scan), ``verified``: the numerical reference's aggregate at the optimum,
    ``numerical_objective_value``, is within ``accuracy`` of the predicted one.
    ``accuracy`` is the caller's, or 3 times the perturbation solution's truncation-error
    estimate at the optimum (largest over the states; at least 1e-9). ``values`` and
    ``numerical_values`` are the signed per-state objectives at the optimum.
    """

    angle: float
    direction: tuple[float, float, float]
    objective_value: float
    angles: tuple[float, ...]
    objective_values: tuple[float, ...]
    verified: bool
    objective: str
    aggregate: str
    window: float
    numerical_objective_value: float
    accuracy: float
    values: tuple[float, ...]
    numerical_values: tuple[float, ...]
    evaluations: int


@dataclass(frozen=True)
class DirectionProblem:
    """Validated inputs of a direction search."""

    omegas: FloatArray  # (n, 3)
    q0: FloatArray
    magnitude: float
    axes: tuple[FloatArray, FloatArray]
    objective: ObjectiveName
    window: float
    aggregate: Aggregate
    half_basic_angle: float

    def direction(self, angle: float) -> FloatArray:
        return np.asarray(math.cos(angle) * self.axes[0] + math.sin(angle) * self.axes[1],
                          dtype=np.float64)


def _axis(name: object) -> FloatArray:
    if not (isinstance(name, str) and name in AXIS_NAMES):
        raise ValueError(f"plane must name two different body axes of x, y, z; got {name!r}")
    out = np.zeros(3)
    out[AXIS_NAMES.index(name)] = 1.0
    return out


def make_problem(omega0: ArrayLike | Sequence[ArrayLike], q0: ArrayLike, magnitude: float, *,
                 plane: tuple[str, str], objective: str, window: float, aggregate: str,
                 half_basic_angle: float) -> DirectionProblem:
    """Validate the inputs of :func:`torque_direction` (ValueError naming the argument)."""
    try:
        omegas = np.atleast_2d(np.asarray(omega0, dtype=np.float64))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"omega0 must be a rate vector or a sequence of them, got {omega0!r}"
                         ) from exc
    if omegas.ndim != 2 or omegas.shape[1] != 3 or omegas.shape[0] == 0:
        raise ValueError(f"omega0 must be a rate vector (3 numbers, rad/s) or a sequence of "
                         f"them; got shape {omegas.shape}")
    if not np.all(np.isfinite(omegas)):
        raise ValueError("omega0 must be finite")
    if not (isinstance(plane, (tuple, list)) and len(plane) == 2 and plane[0] != plane[1]):
        raise ValueError(f"plane must name two different body axes, e.g. ('x', 'y'); "
                         f"got {plane!r}")
    axes = (_axis(plane[0]), _axis(plane[1]))
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}; got {objective!r}")
    if aggregate not in ("max", "mean"):
        raise ValueError(f"aggregate must be 'max' or 'mean'; got {aggregate!r}")
    for name, value in (("magnitude", magnitude), ("window", window)):
        if isinstance(value, bool) or not (isinstance(value, (int, float)) and
                                           math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be a finite number > 0; got {value!r}")
    if not (isinstance(half_basic_angle, (int, float)) and math.isfinite(half_basic_angle)):
        raise ValueError(f"half_basic_angle must be a finite angle (rad); "
                         f"got {half_basic_angle!r}")
    return DirectionProblem(omegas=omegas, q0=np.asarray(q0, dtype=np.float64),
                            magnitude=float(magnitude), axes=axes,
                            objective=objective,
                            window=float(window),
                            aggregate=aggregate,  # type: ignore[arg-type]
                            half_basic_angle=float(half_basic_angle))


def _values(model: Model, problem: DirectionProblem, angle: float) -> list[tuple[float, States]]:
    torque = problem.magnitude * problem.direction(angle)
    cases = [(w, [(0.0, torque)]) for w in problem.omegas]
    out = []
    for states in model.states(cases, problem.q0, [problem.window]):
        value = evaluate(problem.objective, body=model.body, q0=problem.q0,
                         omega=states.omega[-1], quaternion=states.quaternion[-1],
                         spin_axis=states.spin_axis,
                         half_basic_angle=problem.half_basic_angle)
        out.append((value, states))
    return out


def _combine(values: Sequence[float], aggregate: Aggregate) -> float:
    magnitudes = [abs(v) for v in values]
    return max(magnitudes) if aggregate == "max" else sum(magnitudes) / len(magnitudes)


def direction_objective(model: Model, problem: DirectionProblem, angle: float) -> float:
    """The aggregate objective of the torque at ``angle`` (rad)."""
    return _combine([v for v, _ in _values(model, problem, angle)], problem.aggregate)


def find_direction(model: Model, problem: DirectionProblem, *, samples: int,
                   angle_range: tuple[float, float] = (-math.pi, math.pi),
                   xatol: float = 1e-7) -> tuple[float, FloatArray, FloatArray, int]:
    """Scan ``samples`` angles over ``angle_range`` (rad; the full circle by default),
    refine the best between its neighbours by bounded Brent minimisation: the angle, the
    scanned angles and values, the number of evaluations."""
    from scipy.optimize import minimize_scalar

    lo, hi = angle_range
    circle = hi - lo >= 2.0 * math.pi
    angles = np.linspace(lo, hi, samples, endpoint=not circle)
    values = np.array([direction_objective(model, problem, float(a)) for a in angles])
    best = int(np.argmin(values))
    step = float(angles[1] - angles[0])
    centre = float(angles[best])
    left, right = centre - step, centre + step
    if not circle:
        left, right = max(left, lo), min(right, hi)
    found = minimize_scalar(lambda a: direction_objective(model, problem, float(a)),
                            bounds=(left, right), method="bounded", options={"xatol": xatol})
    angle = float(found.x) if float(found.fun) <= float(values[best]) else centre
    if circle:
        angle = math.remainder(angle, 2.0 * math.pi)
        if angle == -math.pi:
            angle = math.pi
    return angle, angles, values, samples + int(found.nfev)


def _angle_range(angle_range: tuple[float, float] | None) -> tuple[float, float]:
    if angle_range is None:
        return (-math.pi, math.pi)
    try:
        lo, hi = (float(v) for v in angle_range)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"angle_range must be (low, high) in rad; got {angle_range!r}"
                         ) from exc
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"angle_range must be finite with low < high (rad); "
                         f"got {angle_range!r}")
    return lo, min(hi, lo + 2.0 * math.pi)


def torque_direction(
    inertia: ArrayLike,
    omega0: ArrayLike | Sequence[ArrayLike],
    q0: ArrayLike,
    magnitude: float,
    *,
    plane: tuple[str, str] = ("x", "y"),
    objective: str = "scan_shift",
    window: float,
    aggregate: str = "max",
    half_basic_angle: float = HIPPARCOS_HALF_BASIC_ANGLE,
    samples: int = 72,
    angle_range: tuple[float, float] | None = None,
    accuracy: float | None = None,
    **settings: Any,
) -> TorqueDirectionResult:
    """The direction in the body plane ``plane`` of a constant torque of ``magnitude``
    (N m) that minimises the ``aggregate`` (``"max"`` or ``"mean"``) over the initial
    states ``omega0`` (one rate vector or a sequence, rad/s body frame) of ``objective``
    at the end of ``window`` s: ``"scan_shift"`` (eq. (46), rad; ``half_basic_angle`` rad,
    29 deg by default), ``"spin_axis_drift"`` (rad), ``"transverse_rate"`` (rad/s) or
    ``"nutation"`` (rad), in absolute value.

    ``samples`` angles are scanned over the circle, or over ``angle_range`` (rad, low and
    high) if given; ``accuracy`` (same unit as the
    objective) is what the numerical check must confirm (default: from the perturbation
    solution's own error estimate). ``settings``: ``rate_order``, ``attitude_order``,
    ``rectify_interval``, ``spin_axis``, ``eps_max`` of the perturbation solution.
    """
    settings = check_settings(settings, caller="torque_direction")
    problem = make_problem(omega0, q0, magnitude, plane=plane, objective=objective,
                           window=window, aggregate=aggregate,
                           half_basic_angle=half_basic_angle)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 4:
        raise ValueError(f"samples must be an integer >= 4; got {samples!r}")
    if accuracy is not None and not (isinstance(accuracy, (int, float)) and accuracy > 0):
        raise ValueError(f"accuracy must be None or a number > 0; got {accuracy!r}")
    span = _angle_range(angle_range)
    model = PerturbationModel(inertia, **settings)
    angle, angles, values, evaluations = find_direction(model, problem, samples=samples,
                                                        angle_range=span)
    predicted = _values(model.with_error_estimate(), problem, angle)
    numerical = _values(NumericalModel(inertia, spin_axis=settings.get("spin_axis")),
                        problem, angle)
    pred_values = [v for v, _ in predicted]
    num_values = [v for v, _ in numerical]
    value = _combine(pred_values, problem.aggregate)
    num_value = _combine(num_values, problem.aggregate)
    if accuracy is None:
        spins = [abs(float(np.dot(s.omega[-1], s.spin_axis))) for _, s in predicted]
        bounds = [(s.rate_error[-1] if problem.objective == "transverse_rate"
                   else s.rate_error[-1] / spin if problem.objective == "nutation"
                   else s.attitude_error[-1]) for (_, s), spin in zip(predicted, spins,
                                                                      strict=True)]
        accuracy = max(_ESTIMATE_FACTOR * float(max(bounds)), _ACCURACY_FLOOR)
    direction = problem.direction(angle)
    return TorqueDirectionResult(
        angle=angle, direction=(float(direction[0]), float(direction[1]),
                                float(direction[2])),
        objective_value=value, angles=tuple(float(a) for a in angles),
        objective_values=tuple(float(v) for v in values),
        verified=bool(abs(num_value - value) <= accuracy), objective=problem.objective,
        aggregate=problem.aggregate, window=problem.window,
        numerical_objective_value=num_value, accuracy=float(accuracy),
        values=tuple(pred_values), numerical_values=tuple(num_values),
        evaluations=evaluations + 1)
