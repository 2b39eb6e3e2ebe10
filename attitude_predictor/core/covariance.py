"""Forecast covariance: how uncertain a predicted rate and attitude are.

The inputs' uncertainty is the model of :mod:`attitude_predictor.core.uncertainty`
(initial rates, initial attitude, principal moments, torque magnitude and direction of
every schedule entry). The outputs, per output time, are the covariances of the true
state about the returned nominal prediction:

* ``rate_covariance`` ``(N, 3, 3)`` rad^2/s^2 of ``omega_true - omega_pred``, body frame;
* ``attitude_covariance`` ``(N, 3, 3)`` rad^2 of ``dtheta`` with
  ``q_true = q_pred (x) Exp(dtheta)``, body frame.

Method (README "Forecast uncertainty"):

* **Initial attitude, exactly.** The torque is body-fixed, so the rates and the attitude
  increment ``dq(t) = q0^-1 (x) q(t)`` do not depend on ``q0``. An initial error
  ``q0 (x) Exp(a)`` is therefore ``Exp(C(dq)^T a)`` at time ``t``: its covariance
  ``C(dq)^T P_q0 C(dq)`` is exact, for any size, at no propagation cost.
* **Initial rates and torque by linearisation.** Their columns (``L`` of
  ``omega0_covariance = L L^T``, and per non-zero schedule entry the torque's magnitude
  and two direction columns, :func:`uncertainty.torque_columns`) are carried along the
  nominal by the variational equations of Euler's equations and of the attitude error
  (:func:`attitude_predictor.core.variational.linear_response`, one compiled call):
  the part is ``Phi P0 Phi^T + S Q S^T`` (rates, attitude), exact to first order.
* **Inertia by sigma points.** For each principal moment with a non-zero 1-sigma ``v``
  the solution is run from ``+sqrt(3) v`` and ``-sqrt(3) v``; the second moment of the
  deviations from the nominal run, weight 1/6 each, is ``J P J^T`` for a linear map and
  adds the squared bias ``(3/4) (v'Hv)^2`` of a quadratic one exactly as a Gaussian
  input gives it (the fourth moment of a normal variable is 3 sigma^4): the inertia's
  effect is strongly nonlinear through the nutation frequency.
* **Truncation floor.** The forecast's truncation-error estimate ``e`` (rates, attitude)
  bounds a deterministic error of unknown direction: it enters as ``e^2 I``, which
  covers ``b b^T`` for any such error ``b`` with ``|b| <= e``.
* **Bias across inputs.** The second moment about the nominal of a Gaussian input
  through a map with a diagonal Hessian is ``sum_k M_k + b b^T - sum_k b_k b_k^T``
  (``M_k`` the pair's moment, ``b_k = (d+ + d-) / 6`` its bias, ``b`` their sum): the
  cross products of the inertia pairs' biases are added (the linearised part has none).
  Cross terms between the inertia and the linearised inputs are second order and left
  out.

* **Node grid.** With many output times the inertia points run only at a node grid
  (:func:`node_times`) and their deviations from a nominal run at the same nodes are
  carried to the outputs by cubic Hermite interpolation with the exact derivatives
  (:func:`attitude_predictor.core.sigma_kernels.interpolated_moments`); measured against
  the evaluation at every output: at most 1.5e-3 relative (Frobenius) in the covariance
  where ``covariance_valid``, test_covariance.py.

* **One call.** :func:`propagate`'s covariance (:func:`with_covariance`) is, where it
  can be, one compiled call (:mod:`attitude_predictor.core.covariance_plan`,
  :func:`attitude_predictor.core.sigma_kernels.one_call`:
  the same kernels in the same order as :func:`forecast_covariance`, bit for bit) from
  a plan kept per body, inertia and torque uncertainty, schedule and settings (the sigma
  set, the torque's columns, the points' frame data); the measurement covariances are
  each forecast's own, validated and factored per call. The node grid, a point that
  leaves validity and points whose frames the plan does not cover take the general
  path.

``covariance_valid`` flags the points where the second-order picture breaks (the
covariance is still reported there): the quadratic part of an inertia sigma pair,
``(d+ + d-) / 2``, larger than :data:`NONLINEARITY_LIMIT` times its linear part
``(d+ - d-) / 2``; for the linearised rates the same ratio estimated from Euler's
quadratic term, ``sqrt(3) sigma_w / |w|`` (``sigma_w^2`` the trace of their rate
covariance); a nutation-phase 1-sigma (``K`` times the spin angle: the inertia pairs'
spread and ``K`` times the linearised spin angle's 1-sigma) above
:data:`MAX_PHASE_SIGMA` (the periodic response is no longer near-linear, mixed terms
neither part sees grow) or, the inertia pairs' relative to their phase, above
:data:`MAX_RELATIVE_PHASE_SIGMA` (``K`` so uncertain that the spin-axis type may
change); an attitude 1-sigma above :data:`MAX_ATTITUDE_SIGMA` (the rotation vector is
no longer a small-angle description); a forecast with ``eps`` above :data:`MAX_EPS`.
Limits measured: README "Forecast uncertainty".
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from attitude_predictor.core import dynamics, inputs, sigma_kernels, variational
from attitude_predictor.core import propagation as prop
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core import uncertainty as unc
from attitude_predictor.core.records import replaced
from attitude_predictor.core.settings import DEFAULT_SETTINGS, PropagationSettings

if TYPE_CHECKING:
    from attitude_predictor.core.propagation import PropagationResult

__all__ = [
    "MAX_ATTITUDE_SIGMA",
    "MAX_EPS",
    "MAX_PHASE_SIGMA",
    "MAX_RELATIVE_PHASE_SIGMA",
    "NODES_PER_PERIOD",
    "NONLINEARITY_LIMIT",
    "SIGMA_SCALE",
    "ForecastCovariance",
    "SigmaPoint",
    "error_rotation_vector",
    "factor_columns",
    "forecast_covariance",
    "node_times",
    "sigma_points",
    "with_covariance",
]

FloatArray = NDArray[np.float64]

SIGMA_SCALE = math.sqrt(3.0)  # sigma points at +-sqrt(3) 1-sigma, weight 1/6 each
NONLINEARITY_LIMIT = 0.5  # quadratic over linear part of a sigma pair (see module doc)
MAX_ATTITUDE_SIGMA = 0.5  # rad: beyond this the rotation vector is no small error
# largest eps of the validated domain: consistent at eps 0.118, at eps 0.156 the rate
# covariance measured 25 % over-confident at one nutation period (test_uncertainty_consistency)
MAX_EPS = 0.12
# nutation phase 1-sigma (rad) above which the periodic response is no longer near-linear
MAX_PHASE_SIGMA = 0.3
# relative 1-sigma of the nutation phase (that of K, eq. 3) above which the inertia's
# uncertainty may change the spin-axis type (K^2 within 4 sigma of zero)
MAX_RELATIVE_PHASE_SIGMA = 0.125
# nodes per period of the deviations' fastest frequency (node_times): the cubic Hermite
# error is about (2 pi / 12)^4 / 384 = 2e-4 of a deviation's oscillating part
NODES_PER_PERIOD = 12
_GRADING = np.array([0.125, 0.25, 0.5])  # extra nodes in the first interval (node_times)
# outputs per node from which the grid pays: the chain costs ~140 ns per point and output
# time against ~50-100 ns for the Hermite step and its node derivatives, and the grid
# adds the nominal run; measured (CPU time) no gain at 2 outputs per node, ~1/3 off at 20
_GRID_GAIN = 4


@dataclass(frozen=True)
class SigmaPoint:
    """One perturbed input: initial rates ``(3,)``, inertia (as the body is given, or
    ``None`` for the nominal body) and torque values per schedule entry ``(P, 3)``."""

    omega0: FloatArray
    inertia: FloatArray | None
    torques: FloatArray


@dataclass(frozen=True)
class ForecastCovariance:
    """Covariances about the nominal prediction (module docstring), ``(N, 3, 3)`` each,
    and ``covariance_valid`` ``(N,)``."""

    rate_covariance: FloatArray
    attitude_covariance: FloatArray
    covariance_valid: NDArray[np.bool_]


def error_rotation_vector(q_pred: ArrayLike, q_true: ArrayLike) -> FloatArray:
    """``dtheta`` ``(..., 3)`` rad with ``q_true = q_pred (x) Exp(dtheta)`` (body frame;
    the shorter of the two rotations)."""
    return quat.to_rotation_vector(quat.multiply(
        quat.conjugate(np.asarray(q_pred, dtype=np.float64)),
        np.asarray(q_true, dtype=np.float64)))


def sigma_points(model: unc.UncertaintyModel, inertia: ArrayLike, omega0: ArrayLike,
                 torques: ArrayLike) -> list[SigmaPoint]:
    """The sigma points of rates, inertia and torque (pairs: ``+``, then ``-``), only
    along directions of non-zero 1-sigma. ``torques`` ``(P, 3)``: the schedule's values.
    (:func:`forecast_covariance` runs the inertia's; the rates and torque it
    linearises.)"""
    w0 = np.asarray(omega0, dtype=np.float64)
    values = np.asarray(torques, dtype=np.float64)
    points: list[SigmaPoint] = []
    if model.omega0_covariance is not None:
        eigen, vectors = np.linalg.eigh(model.omega0_covariance)
        for k in range(3):
            if eigen[k] > 0.0:
                step = SIGMA_SCALE * math.sqrt(float(eigen[k])) * vectors[:, k]
                points += [SigmaPoint(w0 + step, None, values),
                           SigmaPoint(w0 - step, None, values)]
    if model.inertia_stddev is not None:
        moments, _ = unc.principal_decomposition(inertia)
        sigma = (moments * model.inertia_stddev[0] if model.inertia_relative
                 else model.inertia_stddev)
        for k in range(3):
            if sigma[k] > 0.0:
                deviates = np.zeros((2, 3))
                deviates[:, k] = (SIGMA_SCALE * sigma[k], -SIGMA_SCALE * sigma[k])
                for body in unc.apply_inertia(inertia, absolute=deviates):
                    points.append(SigmaPoint(w0, body, values))
    torque = model.torque_stddev
    if torque is not None:
        for entry in range(len(values)):
            if not np.any(values[entry] != 0.0):
                continue  # a zero torque stays zero
            # the pairs: magnitude +-, then each direction component +- (one call)
            steps = SIGMA_SCALE * np.array([torque.magnitude, torque.direction,
                                            torque.direction])
            magnitude, direction = np.zeros(6), np.zeros((6, 2))
            magnitude[:2] = (steps[0], -steps[0])
            direction[2:4, 0] = (steps[1], -steps[1])
            direction[4:, 1] = (steps[2], -steps[2])
            keep = np.repeat(steps > 0.0, 2)
            turned = unc.apply_torque(values[entry], magnitude=magnitude[keep],
                                      direction=direction[keep])
            for value in turned:
                perturbed = values.copy()
                perturbed[entry] = value
                points.append(SigmaPoint(w0, None, perturbed))
    return points


def forecast_covariance(
    *,
    model: unc.UncertaintyModel,
    inertia: ArrayLike,
    omega0: ArrayLike,
    q0: ArrayLike,
    schedule: Sequence[tuple[float, FloatArray]],
    times: FloatArray,
    nominal_omega: FloatArray,
    nominal_quaternion: FloatArray,
    rate_error_estimate: FloatArray | None,
    attitude_error_estimate: FloatArray | None,
    settings: PropagationSettings | dict[str, Any],
    spin_axis: FloatArray | None = None,
) -> ForecastCovariance:
    """The covariances of a forecast whose nominal states are ``nominal_omega``
    ``(N, 3)`` and ``nominal_quaternion`` ``(N, 4)`` at ``times`` (module docstring).
    ``schedule``: the normalised torque schedule; ``settings``: :func:`propagate`'s;
    ``spin_axis``: the nominal's principal spin axis (body frame; ``None``: from the
    body and ``omega0``)."""
    n = len(times)
    w0 = np.asarray(omega0, dtype=np.float64)
    start_q = np.asarray(q0, dtype=np.float64)
    values = np.array([v for _, v in schedule])
    starts = np.array([s for s, _ in schedule], dtype=np.float64)
    fixed = _sigma_set(model, np.asarray(inertia, dtype=np.float64), values,
                       _settings(settings))
    covariances = np.zeros((2, n, 3, 3))
    scratch = np.zeros((6, n))
    # the sigma pairs' largest linear and quadratic parts (rates, attitude), and the
    # linearised part's spin-angle variance and rate-covariance trace
    linear, quadratic, extra = scratch[:2], scratch[2:4], scratch[4:]
    rate = sigma_kernels.largest_norm(nominal_omega)
    columns = _columns(fixed, _rate_columns(model), model.torque_stddev)
    big_k = 0.0
    if columns is not None:
        axis = (fixed.bodies[0].frame_for(w0).spin_axis_body if spin_axis is None
                else np.asarray(spin_axis, dtype=np.float64))
        initial, forcing, pieces = columns
        big_k = variational.linear_response(
            times, starts, values, fixed.tensors[0], fixed.inverses[0], fixed.axes[0],
            fixed.ratios, axis, w0, initial, forcing, pieces, covariances, extra)
    if len(fixed.body):
        bodies, torques = _stacked(fixed, values)
        # every run from the forecast's rates (+ 0.0: a signed zero as one_call has it)
        points = np.tile(w0 + 0.0, (len(bodies), 1))
        nodes = _node_times(times, starts, rate, fixed.frequency_factor)
        if nodes is None:
            omega, quaternion, phase = _run_set(
                fixed, bodies=bodies[:-1], omega0=points[:-1],
                torques=torques[:-1], q0=start_q, starts=starts, times=times)
            sigma_kernels.moments(omega, quaternion, nominal_omega, nominal_quaternion,
                                  1.0 / (2.0 * SIGMA_SCALE**2), covariances, linear, quadratic)
        else:
            # the points and the nominal (last) at the nodes, carried to the outputs
            node_omega, node_quaternion, node_phase = _run_set(
                fixed, bodies=bodies, omega0=points, torques=torques, q0=start_q,
                starts=starts, times=nodes)
            sigma_kernels.interpolated_moments(
                nodes, node_omega, node_quaternion, fixed.tensors, fixed.inverses, bodies,
                torques, starts, times, 1.0 / (2.0 * SIGMA_SCALE**2), covariances, linear,
                quadratic)
            phase = node_phase[:-1]
        phase_times = times if nodes is None else nodes
    else:
        phase, phase_times = np.zeros((0, n)), times
    zero = np.zeros(n)
    sigma_kernels.finish(start_q, nominal_quaternion,
            np.zeros((3, 3)) if model.q0_covariance is None else model.q0_covariance,
            zero if rate_error_estimate is None else rate_error_estimate,
            zero if attitude_error_estimate is None else attitude_error_estimate,
            covariances)
    rate_cov, att_cov = covariances[0], covariances[1]
    valid = np.empty(n, dtype=np.bool_)
    # nutation phase 1-sigma: the inertia pairs' linear part, (phi+ - phi-) / 2 =
    # sqrt(3) J v, and K times the linearised spin angle's 1-sigma; relative (the
    # inertia's alone: K is the inertia's) 1/8 puts K^2 4 sigma from 0 (the spin-axis
    # type); on the node grid the pairs' phases grow smoothly (secular) and are linear
    # between the nodes
    sigma_kernels.combined_validity(
        phase, phase_times, times, linear, quadratic, covariances, extra, big_k,
        nominal_omega, NONLINEARITY_LIMIT, MAX_PHASE_SIGMA, MAX_RELATIVE_PHASE_SIGMA,
        MAX_ATTITUDE_SIGMA, valid)
    return ForecastCovariance(rate_covariance=rate_cov, attitude_covariance=att_cov,
                              covariance_valid=valid)


def _columns(sigma: _SigmaSet, rate_columns: FloatArray, torque: unc.TorqueStddev | None
             ) -> tuple[FloatArray, FloatArray, NDArray[np.int64]] | None:
    """The inputs of the linearised part (:func:`variational.linear_response`): per
    column its initial state ``(c, 7)``, forcing ``(c, 3)`` and schedule piece ``(c,)``;
    first the initial-rate columns ``rate_columns`` ``(r, 3)`` (``L`` of
    ``omega0_covariance = L L^T``), then per non-zero schedule entry the torque's
    (:func:`uncertainty.torque_columns` through ``I^-1``, kept on the set); ``None``
    without any."""
    key = None if torque is None else (torque.magnitude, torque.direction)
    last = sigma._last_columns[0] if sigma._last_columns else None  # (one read: threads)
    if last is not None and last[0] is rate_columns and last[1] == key:
        return last[2]  # type: ignore[no-any-return]  # (the last call's model)
    found = sigma._torque_columns.get(key)
    if found is None:
        forcings: list[FloatArray] = []
        entries: list[int] = []
        if torque is not None:
            for entry, value in enumerate(sigma.values):
                for column in unc.torque_columns(value, torque):
                    forcings.append(sigma.inverses[0] @ column)
                    entries.append(entry)
        found = (np.array(forcings, dtype=np.float64).reshape(-1, 3),
                 np.array(entries, dtype=np.int64))
        with _SETS_LOCK:
            sigma._torque_columns[key] = found
    forcing_t, pieces_t = found
    r, count = len(rate_columns), len(rate_columns) + len(pieces_t)
    if count == 0:
        return None
    initial = np.zeros((count, 7))
    initial[:r, :3] = rate_columns
    forcing = np.zeros((count, 3))
    forcing[r:] = forcing_t
    pieces = np.full(count, -1, dtype=np.int64)
    pieces[r:] = pieces_t
    made = (initial, forcing, pieces)
    sigma._last_columns[:] = [(rate_columns, key, made)]
    return made


def _stacked(sigma: _SigmaSet, values: FloatArray
             ) -> tuple[NDArray[np.int64], FloatArray]:
    """Every inertia sigma point of a forecast, and last the nominal: body indices
    ``(S+1,)`` and torques ``(S+1, P, 3)``, kept on the set (every point starts from
    the forecast's initial rates)."""
    found = sigma._stacked.get(b"")
    if found is not None:
        return found
    made = (np.concatenate([sigma.body, [0]]).astype(np.int64),
            np.concatenate([sigma.torques, values[None]]))
    with _SETS_LOCK:
        sigma._stacked[b""] = made
    return made


def node_times(times: FloatArray, starts: FloatArray, nominal_omega: FloatArray,
               frequency_factor: float) -> FloatArray | None:
    """The node grid of the sigma points (module docstring, "Node grid"), or ``None``
    when the outputs are fewer than ``_GRID_GAIN`` per node (the points then run at the
    outputs).

    The fastest body-frame frequency of the deviations is bounded by
    ``max |w| * frequency_factor`` (``1 + K``, ``K`` the largest nutation ratio of the
    body's axes, eq. 3: the spin and the nutation, and their sum); the spacing is
    :data:`NODES_PER_PERIOD` nodes per period of it, the first and last output and
    every torque switch in between are nodes. The first interval is graded
    (``_GRADING``): a deviation that starts from zero (``~ t^2``) has a Hermite error
    ``~ f^(4) t^2 h^2 / 24`` against its own size ``f'' t^2 / 2``, ``h^2`` rather than
    ``h^4`` relative, so that interval is split at 1/8, 1/4 and 1/2."""
    rate = math.sqrt(float(np.einsum("ij,ij->i", nominal_omega, nominal_omega).max()))
    return _node_times(times, starts, rate, frequency_factor)


def _node_times(times: FloatArray, starts: FloatArray, rate: float,
                frequency_factor: float) -> FloatArray | None:
    """:func:`node_times` for the nominal's largest rate ``rate`` rad/s."""
    intervals = sigma_kernels.node_intervals(
        np.ascontiguousarray(times, dtype=np.float64),
        np.ascontiguousarray(starts, dtype=np.float64), float(rate), float(frequency_factor),
        float(NODES_PER_PERIOD), len(_GRADING), float(_GRID_GAIN))
    if not intervals:
        return None
    first, last = float(times[0]), float(times[-1])
    inside = starts[(starts > first) & (starts < last)]
    grid = np.linspace(first, last, intervals + 1)
    grid = np.concatenate([grid, first + (grid[1] - first) * _GRADING, inside])
    grid.sort()
    if len(inside):
        grid = grid[np.concatenate([[True], np.diff(grid) > 0.0])]
    return np.asarray(grid, dtype=np.float64)


_MODELS: OrderedDict[tuple[object, ...], tuple[unc.UncertaintyModel, FloatArray]] = (
    OrderedDict())
_MODELS_KEPT = 64


def _model(*given: Any) -> unc.UncertaintyModel:
    """:meth:`UncertaintyModel.build` of the four inputs, the last few kept (its checks
    cost more than a sigma point): keyed by value."""
    return _built(*given)[0]


def _built(omega0_covariance: Any, q0_covariance: Any, inertia_stddev: Any,
           torque_stddev: Any) -> tuple[unc.UncertaintyModel, FloatArray]:
    """The model and its initial-rate columns (:func:`_rate_columns`), cached."""
    key: tuple[object, ...] | None
    try:
        key = (_key_of(omega0_covariance), _key_of(q0_covariance), _key_of(inertia_stddev),
               _torque_key_of(torque_stddev))
    except (TypeError, ValueError):
        key = None  # build says what is wrong
    with _SETS_LOCK:
        found = None if key is None else _MODELS.get(key)
    if found is not None:
        return found
    model = unc.UncertaintyModel.build(
        omega0_covariance=omega0_covariance, q0_covariance=q0_covariance,
        inertia_stddev=inertia_stddev, torque_stddev=torque_stddev)
    made = (model, _columns_of(model))
    if key is not None:
        with _SETS_LOCK:
            _MODELS[key] = made
            _COLUMNS[id(model)] = made
            while len(_MODELS) > _MODELS_KEPT:
                old, _ = _MODELS.popitem(last=False)[1]
                _COLUMNS.pop(id(old), None)
    return made


def _key_of(value: Any) -> object:
    """An uncertainty input by value: its shape and float64 bytes (``None`` as is; a float
    array and a plain number directly)."""
    if value is None:
        return None
    if type(value) is np.ndarray and value.dtype == np.float64:
        return value.shape, value.tobytes()
    if type(value) is float:
        return (), value
    return np.shape(value), np.asarray(value, dtype=np.float64).tobytes()


def _torque_key_of(torque_stddev: Any) -> object:
    """A torque 1-sigma input by value (a pair of floats as is, anything else by its type
    and repr)."""
    if torque_stddev is None:
        return None
    if type(torque_stddev) is tuple and all(type(v) is float for v in torque_stddev):
        return torque_stddev
    return type(torque_stddev), repr(torque_stddev)


def _rate_columns(model: unc.UncertaintyModel) -> FloatArray:
    """The initial-rate columns ``(r, 3)``: ``L`` with ``omega0_covariance = L L^T``
    (its principal directions times their 1-sigma), r its rank (cached for the models
    :func:`_model` built)."""
    if model.omega0_covariance is None:
        return _NO_COLUMNS
    found = _COLUMNS.get(id(model))
    if found is not None and found[0] is model:
        return found[1]
    return _columns_of(model)


_NO_COLUMNS = np.zeros((0, 3))
# the rate columns of the models _built keeps, by the model's id (the model in the entry)
_COLUMNS: dict[int, tuple[unc.UncertaintyModel, FloatArray]] = {}


def _columns_of(model: unc.UncertaintyModel) -> FloatArray:
    if model.omega0_covariance is None:
        return _NO_COLUMNS
    return factor_columns(model.omega0_covariance)


def factor_columns(covariance: FloatArray) -> FloatArray:
    """The columns ``(r, 3)`` of a (validated, symmetric, positive semi-definite) 3x3
    covariance, ``L`` with ``covariance = L L^T``, ``r`` its rank: the Cholesky
    factorisation with diagonal pivoting (each step on the largest remaining variance,
    stopping where none is left above zero), in plain floats. Any ``L`` serves: the
    linearised covariance ``sum (Phi l)(Phi l)^T`` and its variance sums are the same
    for every factor of the input."""
    a = covariance.ravel().tolist()
    m = [a[0:3], a[3:6], a[6:9]]
    columns: list[list[float]] = []
    remaining = [0, 1, 2]
    while remaining:
        p = remaining[0]
        for i in remaining:
            if m[i][i] > m[p][p]:
                p = i
        pivot = m[p][p]
        if not pivot > 0.0:
            break
        root = math.sqrt(pivot)
        remaining.remove(p)
        column = [0.0, 0.0, 0.0]
        column[p] = root
        for i in remaining:
            column[i] = m[i][p] / root
        for i in remaining:  # the Schur complement of the pivot
            for j in remaining:
                m[i][j] -= column[i] * column[j]
        columns.append(column)
    return np.array(columns, dtype=np.float64).reshape(len(columns), 3)


def with_covariance(
    result: PropagationResult,
    *,
    inertia: ArrayLike,
    omega0: ArrayLike,
    q0: ArrayLike,
    torque: ArrayLike | Sequence[tuple[float, ArrayLike]],
    settings: PropagationSettings | dict[str, Any],
    omega0_covariance: ArrayLike | None = None,
    q0_covariance: ArrayLike | None = None,
    inertia_stddev: ArrayLike | float | None = None,
    torque_stddev: tuple[float, float] | unc.TorqueStddev | None = None,
) -> PropagationResult:
    """``result`` (the nominal forecast of these inputs) with its covariances filled in
    (:func:`forecast_covariance`); the inputs' uncertainty as :func:`propagate` takes it."""
    out = replaced(result)
    _fill(out, inertia=inertia, omega0=omega0, q0=q0, torque=torque, settings=settings,
          omega0_covariance=omega0_covariance, q0_covariance=q0_covariance,
          inertia_stddev=inertia_stddev, torque_stddev=torque_stddev)
    return out


def _fill(result: PropagationResult, *, inertia: ArrayLike, omega0: ArrayLike, q0: ArrayLike,
          torque: ArrayLike | Sequence[tuple[float, ArrayLike]],
          settings: PropagationSettings | dict[str, Any], omega0_covariance: Any,
          q0_covariance: Any, inertia_stddev: Any, torque_stddev: Any) -> None:
    """:func:`with_covariance` into ``result`` itself (:func:`propagate`'s own, new
    result: its fields set directly, as propagation sets them): in one compiled call
    where its plan applies (:mod:`attitude_predictor.core.covariance_plan`), otherwise
    :func:`forecast_covariance`."""
    from attitude_predictor.core import covariance_plan

    start_q = inputs._unit_quaternion(q0, "q0")
    if covariance_plan.fill(result, inertia=inertia, omega0=omega0, q0=start_q,
                            torque=torque, settings=settings,
                            omega0_covariance=omega0_covariance,
                            q0_covariance=q0_covariance, inertia_stddev=inertia_stddev,
                            torque_stddev=torque_stddev):
        return
    model = _model(omega0_covariance, q0_covariance, inertia_stddev, torque_stddev)
    cov = forecast_covariance(
        model=model, inertia=np.asarray(inertia, dtype=np.float64),
        omega0=np.asarray(omega0, dtype=np.float64), q0=start_q,
        schedule=inputs.normalize_schedule(torque), times=result.times,
        nominal_omega=result.omega,
        nominal_quaternion=result.quaternion,
        rate_error_estimate=result.rate_error_estimate,
        attitude_error_estimate=result.attitude_error_estimate, settings=settings,
        spin_axis=result.spin_axis)
    result.__dict__.update(rate_covariance=cov.rate_covariance,
                           attitude_covariance=cov.attitude_covariance,
                           covariance_valid=cov.covariance_valid & (result.eps <= MAX_EPS))


def _settings(settings: PropagationSettings | dict[str, Any]) -> PropagationSettings:
    """The settings as :class:`PropagationSettings` (a mapping: the named ones, the rest
    the defaults)."""
    if isinstance(settings, PropagationSettings):
        return settings
    return PropagationSettings(**{**DEFAULT_SETTINGS.as_kwargs(), **settings})


_BARE: OrderedDict[tuple[object, ...], Any] = OrderedDict()
_BARE_KEPT = 64


def _bare(inertia: ArrayLike, settings: PropagationSettings) -> Any:
    """A :class:`Propagator` without its own error estimate for a sigma point's body,
    the last few kept (a perturbed body outlives a torque change)."""
    from attitude_predictor.core.propagation import Propagator

    tensor = np.asarray(inertia, dtype=np.float64)
    key = (tensor.shape, tensor.tobytes(), settings)
    with _SETS_LOCK:
        found = _BARE.get(key)
        if found is not None:
            _BARE.move_to_end(key)
            return found
    made = Propagator(tensor, settings=settings, error_estimate=False)
    with _SETS_LOCK:
        _BARE[key] = made
        while len(_BARE) > _BARE_KEPT:
            _BARE.popitem(last=False)
    return made


@dataclass(frozen=True)
class _SigmaSet:
    """The inertia sigma points of one body, model and torque values: each point's body
    (index into ``bodies``, 0 the nominal) and torques ``(S, P, 3)``; the bodies'
    propagators (no error estimate of their own), per frame key the points'
    paper-frame data, and per torque 1-sigma the linearised part's torque columns
    (:func:`_columns`)."""

    bodies: list[Any]
    body: NDArray[np.int64]
    torques: FloatArray
    axes: FloatArray  # (B, 3, 3): each body's principal axes
    fixed_index: int | None  # the spin axis when the settings name one
    tensors: FloatArray  # (B, 3, 3): each body's inertia tensor, user body frame
    inverses: FloatArray  # (B, 3, 3): their inverses
    frequency_factor: float  # 1 + the largest nutation ratio K of the bodies' axes
    values: FloatArray  # (P, 3): the schedule's torques
    ratios: FloatArray  # (3,): the nominal body's K (eq. 3) for a spin about each axis
    _frames: dict[bytes, Any]
    _stacked: dict[bytes, tuple[NDArray[np.int64], FloatArray]]
    _torque_columns: dict[Any, tuple[FloatArray, NDArray[np.int64]]]
    _last_columns: list[Any]  # the last call's (rate columns, torque key, columns)


_SETS: OrderedDict[tuple[object, ...], _SigmaSet] = OrderedDict()
_SETS_KEPT = 16
_SETS_LOCK = threading.Lock()


def _sigma_set(model: unc.UncertaintyModel, inertia: FloatArray, values: FloatArray,
               settings: PropagationSettings) -> _SigmaSet:
    """The inertia points of :func:`sigma_points` as a :class:`_SigmaSet`, cached (a
    forecast of the same body, inertia model and torque values reuses it)."""

    key = (inertia.tobytes(), inertia.shape, values.tobytes(), values.shape, settings,
           model.inertia_relative,
           None if model.inertia_stddev is None else model.inertia_stddev.tobytes())
    with _SETS_LOCK:
        found = _SETS.get(key)
        if found is not None:
            _SETS.move_to_end(key)
            return found
    points = sigma_points(replace(model, omega0_covariance=None, torque_stddev=None),
                          inertia, np.zeros(3), values)
    bodies = [_bare(inertia, settings)]
    index = []
    for point in points:
        if point.inertia is None:
            index.append(0)
        else:
            index.append(len(bodies))
            bodies.append(_bare(point.inertia, settings))  # (kept across torques)
    tensors = np.array([b.body.tensor for b in bodies], dtype=np.float64)
    moments = np.asarray(bodies[0].body.moments, dtype=np.float64)
    made = _SigmaSet(bodies=bodies, body=np.array(index, dtype=np.int64),
                     torques=np.array([p.torques for p in points]).reshape(
                         len(points), *values.shape),
                     axes=np.array([b.body.axes for b in bodies]),
                     fixed_index=bodies[0]._fixed_spin_index,
                     tensors=tensors, inverses=np.asarray(np.linalg.inv(tensors), dtype=np.float64),
                     frequency_factor=1.0 + max(
                         float(np.max(dynamics.nutation_ratio(*np.roll(b.body.moments, k))))
                         for b in bodies for k in range(3)),
                     values=values.copy(), ratios=np.array([
                         float(dynamics.nutation_ratio(moments[(k + 1) % 3],
                                                       moments[(k + 2) % 3], moments[k]))
                         for k in range(3)]),
                     _frames={}, _stacked={}, _torque_columns={},
                     _last_columns=[])
    with _SETS_LOCK:
        _SETS[key] = made
        while len(_SETS) > _SETS_KEPT:
            _SETS.popitem(last=False)
    return made


def _frame_data(sigma: _SigmaSet, bodies: NDArray[np.int64], keys: NDArray[np.int64]
                ) -> tuple[list[Any], NDArray[np.bool_]]:
    """Per point: its frame entry (``None``: not a perturbation frame), and whether all
    entries share the nominal's compiled structure (one kernel call)."""
    entries: list[Any] = []
    for b, key in zip(bodies.tolist(), keys.tolist(), strict=True):
        entry = sigma.bodies[b]._frame_entry(int(key[0]), bool(key[1]))
        covered = entry.compiled is not None and entry.frame.spin_kind != "intermediate"
        entries.append(entry if covered else None)
    ints = {id(e.compiled.plan.ints) for e in entries if e is not None}
    together = np.array([e is not None and len(ints) == 1 for e in entries])
    return entries, together


def _frame_arrays(sigma: _SigmaSet, bodies: NDArray[np.int64], index: NDArray[np.int64],
                  positive: NDArray[np.bool_]) -> tuple[Any, ...] | None:
    """The points' (body indices, frame keys) paper-frame data as the kernels take them,
    kept on the set: whether each shares the nominal's compiled structure, that
    structure's integers, and per point its frame matrix, map to the paper frame,
    packed frame and plan numbers (a point that does not share the structure repeats
    the first that does); ``None`` when none does."""
    cache_key = bodies.tobytes() + index.tobytes() + positive.tobytes()
    data = sigma._frames.get(cache_key)
    if data is None:
        entries, together = _frame_data(sigma, bodies, np.column_stack([index, positive]))
        first = next((e for e, ok in zip(entries, together, strict=True) if ok), None)
        rows: list[Any] = [e if ok else first for e, ok in zip(entries, together, strict=True)]
        data = sigma._frames[cache_key] = None if first is None else (
            together, first.compiled.plan.ints,
            np.array([e.frame.matrix for e in rows]),
            np.array([e.to_paper for e in rows]),
            np.array([e.packed for e in rows]),
            np.array([e.compiled.plan.floats for e in rows]),
            np.array([e.compiled.plan.values for e in rows]))
    return data


def _run_set(sigma: _SigmaSet, *, bodies: NDArray[np.int64], omega0: FloatArray,
             torques: FloatArray, q0: FloatArray, starts: FloatArray, times: FloatArray
             ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Rates ``(S, N, 3)``, quaternions ``(S, N, 4)`` and nutation phases ``(S, N)``
    (``K`` times the spin angle, rad; NaN where ``K`` is not real) of the sigma points (body
    index, initial rates ``(S, 3)``, torques ``(S, P, 3)``), each what :func:`propagate`
    gives for it: the points of the perturbation solution run in one compiled call
    (:func:`attitude_predictor.core.sigma_kernels.run_points`); a point outside
    validity, or of a frame the solution does not cover, runs alone with the numerical
    fallback."""
    count, n = len(bodies), len(times)
    if omega0.shape != (count, 3) or torques.shape[0] != count:
        raise ValueError(f"{count} sigma points need {count} initial rates and torques, got "
                         f"shapes {omega0.shape} and {torques.shape}")
    omega, quaternion = np.empty((count, n, 3)), np.empty((count, n, 4))
    phase = np.empty((count, n))
    if sigma.bodies[0].method != "perturbation":
        alone = list(range(count))
    else:
        # each point's frame key, as Propagator._frame_keys with its own body's axes
        index = np.empty(count, dtype=np.int64)
        positive = np.empty(count, dtype=np.bool_)
        sigma_kernels.frame_keys(omega0, sigma.axes, bodies,
                                 -1 if sigma.fixed_index is None else sigma.fixed_index,
                                 index, positive)
        data = _frame_arrays(sigma, bodies, index, positive)
        if data is None:
            alone = list(range(count))
        else:
            together, ints, matrices, to_paper, packed, floats, values = data
            ok = np.empty(count, dtype=np.bool_)
            interval = sigma.bodies[0].rectify_interval
            sigma_kernels.run_points(times, starts, torques, omega0, q0,
                        math.nan if interval is None else interval, sigma.bodies[0].eps_max,
                        prop.MIN_NUTATION_RATIO, prop._EPS_SAMPLES, ints, floats, values,
                        matrices, to_paper, packed, together, omega, quaternion, phase, ok)
            alone = [i for i, good in enumerate(ok.tolist()) if not good]
    for i in alone:
        torque: Any = (torques[i][0] if len(starts) == 1 else
                       [(float(s), v) for s, v in zip(starts, torques[i], strict=True)])
        propagator = sigma.bodies[bodies[i]]
        result = propagator.propagate(omega0[i], q0, torque, times)
        omega[i], quaternion[i] = result.omega, result.quaternion
        ix, iy, iz = (float(m) for m in propagator.frame_for(omega0[i]).moments)
        square = (iz - ix) * (iz - iy) / (ix * iy)
        phase[i] = math.sqrt(square) * result.spin_angle if square > 0.0 else math.nan
    return omega, quaternion, phase
