"""Parametrised torque schedules optimised on the perturbation solution.

A :class:`ScheduleTemplate` is a set of :class:`Pulse` s, each a constant body torque
``magnitude * (cos(direction) a + sin(direction) b)`` (``a``, ``b`` the body axes of its
``plane``) from ``start`` for ``duration`` seconds. Any of the four numbers may instead be
the *name* of a free parameter; pulses that overlap add. :func:`optimise` finds the free
parameters within their bounds that minimise an objective at the horizon (by default the
end of the last pulse): scipy's differential evolution (a coarse global search, seeded,
so the answer repeats) refined by bounded Nelder-Mead (the objectives have kinks: absolute
values, maxima over states), on the perturbation solution; the optimum is then
checked by the numerical reference.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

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
    evaluate,
)

__all__ = ["ObjectiveFunction", "OptimisationResult", "Pulse", "ScheduleTemplate", "optimise"]

FloatArray = NDArray[np.float64]
Value = float | str
# A user objective: (omega rad/s body, quaternion x y z w) at the horizon -> a number.
ObjectiveFunction = Callable[[FloatArray, FloatArray], float]
_ESTIMATE_FACTOR = 3.0  # as planning.direction: the error estimate's validated factor
_ACCURACY_FLOOR = 1e-9


@dataclass(frozen=True)
class Pulse:
    """A constant body torque: ``magnitude`` N m along angle ``direction`` (rad) in the
    body plane ``plane`` (from its first axis towards its second), from ``start`` s for
    ``duration`` s. A ``str`` in place of a number names a free parameter."""

    start: Value
    duration: Value
    magnitude: Value
    direction: Value = 0.0
    plane: tuple[str, str] = ("x", "y")

    def __post_init__(self) -> None:
        for name in ("start", "duration", "magnitude", "direction"):
            value = getattr(self, name)
            if isinstance(value, str):
                if not value:
                    raise ValueError(f"Pulse.{name}: a parameter name must not be empty")
            elif isinstance(value, bool) or not (isinstance(value, (int, float))
                                                 and math.isfinite(value)):
                raise ValueError(f"Pulse.{name} must be a finite number or a parameter name; "
                                 f"got {value!r}")
        if not (len(self.plane) == 2 and all(a in AXIS_NAMES for a in self.plane)
                and self.plane[0] != self.plane[1]):
            raise ValueError(f"Pulse.plane must name two different body axes of x, y, z; "
                             f"got {self.plane!r}")


@dataclass(frozen=True)
class ScheduleTemplate:
    """Pulses with named free parameters; :meth:`schedule` fills them in."""

    pulses: tuple[Pulse, ...]

    def __post_init__(self) -> None:
        if not self.pulses or not all(isinstance(p, Pulse) for p in self.pulses):
            raise ValueError("ScheduleTemplate.pulses must be a non-empty tuple of Pulse")

    @property
    def parameters(self) -> tuple[str, ...]:
        """The free parameter names, in order of first appearance."""
        names: list[str] = []
        for pulse in self.pulses:
            for value in (pulse.start, pulse.duration, pulse.magnitude, pulse.direction):
                if isinstance(value, str) and value not in names:
                    names.append(value)
        return tuple(names)

    def schedule(self, values: Mapping[str, float]
                 ) -> list[tuple[float, tuple[float, float, float]]]:
        """The piecewise-constant torque schedule ``[(t_start, (Tx, Ty, Tz)), ...]`` (body
        frame, N m; the last entry zero) for these parameter values."""
        missing = [n for n in self.parameters if n not in values]
        if missing:
            raise ValueError(f"no value for the schedule parameter(s) {', '.join(missing)}")

        def number(v: Value) -> float:
            return float(values[v]) if isinstance(v, str) else float(v)

        events: list[tuple[float, FloatArray]] = []
        for pulse in self.pulses:
            start, duration = number(pulse.start), number(pulse.duration)
            if duration <= 0.0:
                continue
            angle = number(pulse.direction)
            vector = np.zeros(3)
            a, b = (AXIS_NAMES.index(axis) for axis in pulse.plane)
            vector[a] += math.cos(angle)
            vector[b] += math.sin(angle)
            torque = number(pulse.magnitude) * vector
            events += [(max(start, 0.0), torque), (max(start + duration, 0.0), -torque)]
        times = sorted({t for t, _ in events})
        out: list[tuple[float, tuple[float, float, float]]] = []
        current = np.zeros(3)
        for t in times:
            current = current + sum((v for s, v in events if s == t), np.zeros(3))
            out.append((t, (float(current[0]), float(current[1]), float(current[2]))))
        if out:  # exact zero after the last pulse (no round-off from the sums)
            out[-1] = (out[-1][0], (0.0, 0.0, 0.0))
        return out or [(0.0, (0.0, 0.0, 0.0))]

    def end(self, values: Mapping[str, float]) -> float:
        """The end of the last pulse, s."""
        return max(self.schedule(values)[-1][0], 0.0)


@dataclass(frozen=True)
class OptimisationResult:
    """An optimised schedule.

    ``parameters``: the free parameters at the optimum; ``schedule``: the torque
    schedule they give; ``horizon`` (s): where the objective was taken;
    ``objective_value``: the objective there on the perturbation solution (the
    aggregate over the initial states), ``numerical_objective_value`` the same from the
    numerical reference; ``verified``: the two agree within ``accuracy`` (the caller's,
    or 3 times the perturbation solution's error estimate, at least 1e-9);
    ``evaluations``: objective evaluations on the perturbation solution; ``success``,
    ``message``: from scipy.optimize.
    """

    parameters: Mapping[str, float]
    schedule: tuple[tuple[float, tuple[float, float, float]], ...]
    horizon: float
    objective_value: float
    numerical_objective_value: float
    accuracy: float
    verified: bool
    evaluations: int
    success: bool
    message: str


def _objective(objective: str | ObjectiveFunction, half_basic_angle: float
               ) -> Callable[[Model, FloatArray, States], float]:
    if callable(objective):
        user = objective
        return lambda _m, _q0, s: abs(float(user(s.omega[-1], s.quaternion[-1])))
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)} or a callable "
                         f"(omega, quaternion) -> float; got {objective!r}")
    name = objective

    def value(model: Model, q0: FloatArray, s: States) -> float:
        return abs(evaluate(name, body=model.body, q0=q0,
                            omega=s.omega[-1], quaternion=s.quaternion[-1],
                            spin_axis=s.spin_axis, half_basic_angle=half_basic_angle))
    return value


def optimise(
    schedule_template: ScheduleTemplate,
    objective: str | ObjectiveFunction,
    bounds: Mapping[str, tuple[float, float]],
    *,
    inertia: ArrayLike,
    omega0: ArrayLike | Sequence[ArrayLike],
    q0: ArrayLike = (0.0, 0.0, 0.0, 1.0),
    horizon: float | None = None,
    aggregate: str = "max",
    half_basic_angle: float = HIPPARCOS_HALF_BASIC_ANGLE,
    accuracy: float | None = None,
    seed: int = 0,
    maxiter: int = 30,
    **settings: Any,
) -> OptimisationResult:
    """The free parameters of ``schedule_template`` within ``bounds`` (name -> (low,
    high)) that minimise ``objective`` at ``horizon`` s (None: the end of the last pulse)
    over the initial states ``omega0`` (one rate vector or a sequence; ``aggregate`` of
    the absolute values: ``"max"`` or ``"mean"``).

    ``objective``: ``"scan_shift"``, ``"spin_axis_drift"``, ``"transverse_rate"``,
    ``"nutation"`` (:mod:`~attitude_predictor.planning.objectives`) or a callable
    ``(omega, quaternion) -> float`` of the state at the horizon. ``seed``, ``maxiter``:
    of the differential evolution (coarse, tol 1e-3; Nelder-Mead refines its best).
    ``settings``: of the perturbation solution.
    """
    from scipy.optimize import differential_evolution, minimize

    settings = check_settings(settings, caller="optimise")
    if not isinstance(schedule_template, ScheduleTemplate):
        raise ValueError("schedule_template must be a ScheduleTemplate")
    names = schedule_template.parameters
    if set(bounds) != set(names):
        raise ValueError(f"bounds must give (low, high) for exactly the free parameters "
                         f"{', '.join(names) or '(none)'}; got {', '.join(bounds) or '(none)'}")
    limits = []
    for name in names:
        lo, hi = (float(v) for v in bounds[name])
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"bounds[{name!r}] must be finite with low < high; "
                             f"got {bounds[name]!r}")
        limits.append((lo, hi))
    if aggregate not in ("max", "mean"):
        raise ValueError(f"aggregate must be 'max' or 'mean'; got {aggregate!r}")
    if horizon is not None and not (isinstance(horizon, (int, float)) and horizon > 0):
        raise ValueError(f"horizon must be None or a number > 0 (s); got {horizon!r}")
    omegas = np.atleast_2d(np.asarray(omega0, dtype=np.float64))
    if omegas.ndim != 2 or omegas.shape[1] != 3:
        raise ValueError(f"omega0 must be a rate vector or a sequence of them; "
                         f"got shape {omegas.shape}")
    q_start = np.asarray(q0, dtype=np.float64)
    value_of = _objective(objective, half_basic_angle)
    model = PerturbationModel(inertia, **settings)
    count = 0

    def run(m: Model, values: Mapping[str, float]) -> tuple[list[float], list[States], float]:
        schedule = schedule_template.schedule(values)
        at = float(horizon) if horizon is not None else max(schedule[-1][0], 1e-9)
        states = m.states([(w, schedule) for w in omegas], q_start, [at])
        return [value_of(m, q_start, s) for s in states], states, at

    def combine(values: list[float]) -> float:
        return max(values) if aggregate == "max" else sum(values) / len(values)

    def cost(x: FloatArray) -> float:
        nonlocal count
        count += 1
        return combine(run(model, dict(zip(names, x.tolist(), strict=True)))[0])

    rough = differential_evolution(cost, limits, seed=seed, maxiter=maxiter, popsize=10,
                                   tol=1e-3, polish=False)
    found = minimize(cost, rough.x, method="Nelder-Mead", bounds=limits,
                     options={"xatol": 1e-10, "fatol": 1e-15, "maxiter": 200 * len(names)})
    if not float(found.fun) <= float(rough.fun):
        found = rough
    best = dict(zip(names, (float(v) for v in found.x), strict=True))
    predicted, states, at = run(model.with_error_estimate(), best)
    numerical, _, _ = run(NumericalModel(inertia, spin_axis=settings.get("spin_axis")), best)
    value, num_value = combine(predicted), combine(numerical)
    if accuracy is None:
        bound = max(float(s.attitude_error[-1]) + float(s.rate_error[-1]) / max(
            abs(float(np.dot(s.omega[-1], s.spin_axis))), 1e-300) for s in states)
        accuracy = max(_ESTIMATE_FACTOR * bound, _ACCURACY_FLOOR)
    return OptimisationResult(
        parameters=MappingProxyType(best), schedule=tuple(schedule_template.schedule(best)),
        horizon=at, objective_value=value, numerical_objective_value=num_value,
        accuracy=float(accuracy), verified=bool(abs(num_value - value) <= accuracy),
        evaluations=count, success=bool(found.success), message=str(found.message))
