"""The forecast covariance in one compiled call, from a plan kept per body.

:func:`fill` computes what :func:`attitude_predictor.core.covariance.forecast_covariance`
computes, bit for bit, in one call of
:func:`attitude_predictor.core.sigma_kernels.one_call`, where a plan applies: what does
not change between the forecasts of one body, inertia and torque uncertainty, torque
schedule and settings (the inertia sigma set, the torque's linearised columns, the
points' paper-frame data, the limits) is made once (:func:`plan_for`) and kept; the
measurement covariances are each forecast's own (a filter's change at every step),
validated as the uncertainty model validates them and factored per call
(:func:`measurement_inputs`). Where it does not apply (a numerical body, points whose
frames the plan does not cover, the node grid of dense outputs, a point outside
validity) :func:`fill` says so and the caller takes the general path, which stays the
readable definition (``test/core/test_covariance.py`` compares them). The sigma sets,
models and their caches are the covariance module's, shared with its general path.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from attitude_predictor.core import covariance as cov
from attitude_predictor.core import inputs, sigma_kernels
from attitude_predictor.core import propagation as prop
from attitude_predictor.core import uncertainty as unc
from attitude_predictor.core.settings import PropagationSettings

if TYPE_CHECKING:
    from attitude_predictor.core.propagation import PropagationResult

__all__ = ["Plan", "fill", "measurement_inputs", "plan_for"]

FloatArray = NDArray[np.float64]


def fill(result: PropagationResult, *, inertia: ArrayLike, omega0: ArrayLike,
         q0: FloatArray, torque: Any, settings: PropagationSettings | dict[str, Any],
         omega0_covariance: Any, q0_covariance: Any, inertia_stddev: Any,
         torque_stddev: Any) -> bool:
    """``result``'s covariances (the nominal forecast of these inputs; ``q0`` the unit
    initial attitude) in one call, set into it; False, ``result`` untouched, where the
    one call does not apply (the general path then computes them)."""
    plan = plan_for(inertia, torque, settings, omega0_covariance, q0_covariance,
                    inertia_stddev, torque_stddev, omega0)
    measured = None if plan is None else measurement_inputs(plan, omega0_covariance,
                                                            q0_covariance)
    if plan is None or measured is None:
        return False
    n = len(result.times)
    covariances = np.zeros((2, n, 3, 3))
    valid = np.empty(n, dtype=np.bool_)
    rate_estimate, attitude_estimate = (result.rate_error_estimate,
                                        result.attitude_error_estimate)
    contiguous = np.ascontiguousarray  # (a view of the result may be strided: one
    outcome = sigma_kernels.one_call(  # specialisation of the kernel, not two)
        contiguous(result.times), contiguous(result.spin_axis), plan.omega0(omega0), q0,
        contiguous(result.omega), contiguous(result.quaternion),
        np.zeros(n) if rate_estimate is None else contiguous(rate_estimate),
        np.zeros(n) if attitude_estimate is None else contiguous(attitude_estimate),
        measured[0], measured[1], covariances, valid, *plan.arguments)
    if outcome == 1:  # the points' frames moved: a new plan next time
        with cov._SETS_LOCK:
            _PLANS.pop(plan.key, None)
    if outcome != 0:
        return False
    if not result.eps <= cov.MAX_EPS:
        valid[:] = False
    result.__dict__.update(rate_covariance=covariances[0], attitude_covariance=covariances[1],
                           covariance_valid=valid)
    return True


@dataclass(frozen=True)
class Plan:
    """The inputs of :func:`sigma_kernels.one_call` that one body, inertia and torque
    uncertainty, torque schedule and settings share (``arguments``, from ``starts`` on),
    made once (:func:`plan_for`) for the inertia points' frame keys at the
    ``omega0`` it was made from; ``key`` its entry in the plans kept. The measurement
    covariances are the forecast's own (a filter's change at every step): the plan
    knows only whether they are given, and ``initial`` holds the torque's columns after
    ``rate_rows`` rows for the initial-rate columns (:func:`measurement_inputs`)."""

    key: tuple[object, ...]
    schedule: list[tuple[float, FloatArray]]
    initial: FloatArray
    rate_rows: int
    arguments: tuple[Any, ...]

    @staticmethod
    def omega0(value: ArrayLike) -> FloatArray:
        """The forecast's initial rates as the kernel takes them."""
        return inputs._vector(value, "omega0")


_PLANS: OrderedDict[tuple[object, ...], Plan | None] = OrderedDict()
_PLANS_KEPT = 16
_MISSING = object()
# the limits one_call takes, in its order
_LIMITS = np.array([1.0 / (2.0 * cov.SIGMA_SCALE**2), cov.NONLINEARITY_LIMIT,
                    cov.MAX_PHASE_SIGMA, cov.MAX_RELATIVE_PHASE_SIGMA,
                    cov.MAX_ATTITUDE_SIGMA, cov.NODES_PER_PERIOD, len(cov._GRADING),
                    cov._GRID_GAIN], dtype=np.float64)


def _schedule_key(torque: Any) -> object:
    """A torque or schedule by value when it is plain numbers (a 3-vector as a float
    array or a tuple or list of numbers, or ``(t_start, torque)`` pairs of them);
    ``None`` otherwise (the plan is not kept)."""
    vector = _vector_key(torque)
    if vector is not None or type(torque) is not list:
        return vector
    key: list[object] = []
    for entry in torque:
        if type(entry) is not tuple or len(entry) != 2 or type(entry[0]) is not float:
            return None
        value = _vector_key(entry[1])
        if value is None:
            return None
        key.extend((entry[0], value))
    return tuple(key)


_NUMBERS = (float, int)  # (not bool: its type is not int)


def _vector_key(value: Any) -> object:
    """A 3-vector by value (a float array, or 3 plain numbers); ``None`` otherwise."""
    if type(value) is np.ndarray and value.dtype == np.float64:
        return value.shape, value.tobytes()
    if (type(value) in (tuple, list) and len(value) == 3 and type(value[0]) in _NUMBERS
            and type(value[1]) in _NUMBERS and type(value[2]) in _NUMBERS):
        return tuple(value)  # (0 and 0.0 are one key: equal, and of equal hash)
    return None


def plan_for(inertia: ArrayLike, torque: Any, settings: PropagationSettings | dict[str, Any],
             omega0_covariance: Any, q0_covariance: Any, inertia_stddev: Any,
             torque_stddev: Any, omega0: ArrayLike) -> Plan | None:
    """The plan of these inputs, kept (the last few); ``None`` where the one call does
    not apply (inputs not plain arrays, a body whose propagation is numerical, points
    whose frames the nominal's compiled structure does not cover): the general path."""
    try:
        torque_key = _schedule_key(torque)
        tensor = np.asarray(inertia, dtype=np.float64)
        key: tuple[object, ...] = (
            omega0_covariance is None, q0_covariance is None, cov._key_of(inertia_stddev),
            cov._torque_key_of(torque_stddev), tensor.shape, tensor.tobytes(), torque_key,
            cov._settings(settings))
        found = _PLANS.get(key, _MISSING)  # (one lookup: first in, first out)
    except (TypeError, ValueError):
        return None  # the general path says what is wrong
    if found is not _MISSING:
        return found  # type: ignore[return-value]
    if torque_key is None:
        return None
    plan, kept = _made_plan(key, tensor, torque, key[-1], omega0_covariance,
                            q0_covariance, inertia_stddev, torque_stddev, omega0)
    if kept:  # (not a refusal that depends on this forecast's rates: their frames)
        with cov._SETS_LOCK:
            _PLANS[key] = plan
            while len(_PLANS) > _PLANS_KEPT:
                _PLANS.popitem(last=False)
    return plan


def _made_plan(key: tuple[object, ...], tensor: FloatArray, torque: Any,
               settings: Any, omega0_covariance: Any, q0_covariance: Any,
               inertia_stddev: Any, torque_stddev: Any,
               omega0: ArrayLike) -> tuple[Plan | None, bool]:
    """:func:`plan_for`'s plan, made (the model, the sigma set, the columns, the
    points' frame data for ``omega0``'s frame keys), and whether to keep it (``None``
    for a numerical body is kept; for points whose frames at ``omega0`` the plan cannot
    cover, not)."""
    model = cov._model(None, None, inertia_stddev, torque_stddev)
    schedule = inputs.normalize_schedule(torque)
    values = np.array([v for _, v in schedule])
    starts = np.array([s for s, _ in schedule], dtype=np.float64)
    fixed = cov._sigma_set(model, tensor, values, settings)
    if fixed.bodies[0].method != "perturbation":
        return None, True
    # the initial-rate columns' rows (3: a rank-deficient covariance leaves zero rows,
    # which add nothing), filled per forecast, then the torque's
    rate_rows = 0 if omega0_covariance is None else 3
    columns = cov._columns(fixed, np.zeros((rate_rows, 3)), model.torque_stddev)
    initial, forcing, pieces = columns if columns is not None else (
        np.zeros((0, 7)), np.zeros((0, 3)), np.zeros(0, dtype=np.int64))
    bodies, torques = cov._stacked(fixed, values)
    bodies, torques = bodies[:-1], torques[:-1]
    count = len(bodies)
    w0 = inputs._vector(omega0, "omega0")
    index = np.zeros(count, dtype=np.int64)
    positive = np.zeros(count, dtype=np.bool_)
    data: Any = (np.zeros(0, dtype=np.bool_), np.zeros(0, dtype=np.int64),
                 np.zeros((0, 3, 3)), np.zeros((0, 4, 4)), np.zeros((0, 16)),
                 np.zeros((0, 1)), np.zeros((0, 1), dtype=np.complex128))  # (no points)
    if count:
        points = np.tile(w0, (count, 1))
        fixed_index = -1 if fixed.fixed_index is None else fixed.fixed_index
        sigma_kernels.frame_keys(points, fixed.axes, bodies, fixed_index, index, positive)
        data = cov._frame_arrays(fixed, bodies, index, positive)
        if data is None or not bool(np.all(data[0])):
            return None, False
    together, ints, matrices, to_paper, packed, floats, plan_values = data
    del together
    interval = fixed.bodies[0].rectify_interval
    arguments = (
        starts, values, fixed.tensors, fixed.inverses, fixed.axes, fixed.ratios, forcing,
        pieces, bodies, torques, -1 if fixed.fixed_index is None else fixed.fixed_index,
        index, positive, math.nan if interval is None else interval,
        fixed.bodies[0].eps_max, prop.MIN_NUTATION_RATIO, prop._EPS_SAMPLES, ints, floats,
        plan_values, matrices, to_paper, packed, fixed.frequency_factor, _LIMITS)
    return Plan(key=key, schedule=schedule, initial=initial.copy(), rate_rows=rate_rows,
                arguments=arguments), True


def measurement_inputs(plan: Plan, omega0_covariance: Any, q0_covariance: Any
                       ) -> tuple[FloatArray, FloatArray] | None:
    """The forecast's linearised initial columns (the plan's, the initial-rate rows
    filled: ``L`` of ``omega0_covariance = L L^T`` as the covariance module makes it)
    and its initial attitude covariance, validated as :meth:`UncertaintyModel.build`
    validates them; the last values' kept (a reset's state covariance repeats); ``None``
    when one is not valid (the general path says why)."""
    try:
        key = (cov._key_of(omega0_covariance), cov._key_of(q0_covariance))
        last = _LAST_MEASUREMENT[0]  # (one read: threads)
        if last is not None and last[0] is plan and last[1] == key:
            return last[2]
        rates = None if omega0_covariance is None else unc._covariance(
            omega0_covariance, "omega0_covariance")
        attitude = (np.zeros((3, 3)) if q0_covariance is None
                    else unc._covariance(q0_covariance, "q0_covariance"))
    except (TypeError, ValueError):
        return None
    initial = plan.initial
    if rates is not None:
        initial = initial.copy()
        columns = cov.factor_columns(rates)
        initial[:plan.rate_rows, :3] = 0.0
        initial[:len(columns), :3] = columns
    made = (initial, attitude)
    _LAST_MEASUREMENT[0] = (plan, key, made)
    return made


# the last forecast's measurement inputs (measurement_inputs): its plan, key and values
_LAST_MEASUREMENT: list[tuple[Plan, tuple[object, ...],
                              tuple[FloatArray, FloatArray]] | None] = [None]
