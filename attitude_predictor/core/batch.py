"""Many propagations at once: :func:`propagate_batch`.

Every sample is what :func:`~attitude_predictor.core.propagation.propagate` gives for
it, computed together: samples are grouped by body and paper frame, their states
mapped into the paper frame at once, and the chained perturbation solution of all of
them runs in one compiled loop over the samples (in parallel on every core:
:func:`_run_samples`). A sample with a segment outside validity (or a body or frame
the perturbation solution does not cover) is propagated on its own by ``propagate``'s
path, with its numerical fallback.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from attitude_predictor.core import inputs
from attitude_predictor.core import propagation as prop
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.rigid_body import AXIS_NAMES, paper_frames, principal_axes
from attitude_predictor.core.series import chain, kernels, structure
from attitude_predictor.core.series.perturbation import body_constants_many
from attitude_predictor.core.settings import DEFAULT_SETTINGS, PropagationSettings

__all__ = ["BatchResult", "propagate_batch", "propagate_batch_schedules"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
_LOG_ROWS = 64
_BLOCK = 2048  # samples per block of the perturbation path
# Samples per shared contracted table, at least, for the batch to make the tables once
# (each costs about one rectification; a sample then takes about 0.55-0.65x of one)
_SAMPLES_PER_TABLE = 4
# samples a thread takes at a time in the parallel loops: handed out as threads come free,
# so a thread whose core is busy with another process does not hold back half the batch
_PARALLEL_CHUNK = 64


@dataclass(frozen=True)
class BatchResult:
    """States of ``N`` samples at ``M`` shared times, as :class:`PropagationResult` per
    sample: ``omega`` ``(N, M, 3)`` rad/s and ``quaternion`` ``(N, M, 4)`` (x, y, z, w,
    body to inertial) in each sample's body frame, ``angular_acceleration`` ``(N, M,
    3)``, ``spin_rate`` and ``spin_angle`` ``(N, M)``, ``eps`` ``(N,)``, ``valid``
    ``(N,)``, ``method_used`` ``(N,)`` strings, ``rate_error_estimate`` (rad/s) and
    ``attitude_error_estimate`` (rad) ``(N, M)``."""

    times: FloatArray
    omega: FloatArray
    quaternion: FloatArray
    angular_acceleration: FloatArray
    spin_rate: FloatArray
    spin_angle: FloatArray
    eps: FloatArray
    valid: NDArray[np.bool_]
    method_used: NDArray[np.str_]
    rate_error_estimate: FloatArray
    attitude_error_estimate: FloatArray

    def __len__(self) -> int:
        return len(self.omega)


def _rows(value: ArrayLike, width: int, count: int | None, name: str) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numbers, got {value!r}") from exc
    if count is not None and arr.shape == (width,):
        arr = np.broadcast_to(arr, (count, width))
    if arr.ndim != 2 or arr.shape[1] != width or (count is not None and len(arr) != count):
        want = f"({count}, {width}) or ({width},)" if count is not None else f"(N, {width})"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(arr), axis=1))[0])
        raise ValueError(f"{name} must be finite; sample {bad} is {arr[bad].tolist()}")
    return np.ascontiguousarray(arr)


def _inertias(inertia: ArrayLike, count: int) -> tuple[FloatArray, NDArray[np.int64]]:
    """The distinct inertias ``(D, 3)`` or ``(D, 3, 3)`` (rows in ascending order, as
    ``np.unique(..., axis=0)`` gives them) and each sample's index among them."""
    arr = np.asarray(inertia, dtype=np.float64)
    if arr.shape in ((3,), (3, 3)):
        return arr[None], np.zeros(count, dtype=np.int64)
    if arr.shape not in ((count, 3), (count, 3, 3)):
        raise ValueError(f"inertia must have shape (3,), (3, 3), ({count}, 3) or "
                         f"({count}, 3, 3), got {arr.shape}")
    flat = np.ascontiguousarray(arr.reshape(count, -1))
    # the rows sorted (the first column first) and each one kept where it differs from
    # the one before: np.unique's result, 3-4x faster than its axis=0 form (measured)
    order = np.lexsort(flat.T[::-1])
    ordered = flat[order]
    new = np.empty(count, dtype=np.bool_)
    new[:1] = True
    np.any(ordered[1:] != ordered[:-1], axis=1, out=new[1:])
    index = np.empty(count, dtype=np.int64)
    index[order] = np.cumsum(new) - 1
    return ordered[new].reshape(-1, *arr.shape[1:]), index


def propagate_batch(
    inertia: ArrayLike,
    omega0: ArrayLike,
    q0: ArrayLike,
    torque: ArrayLike | Sequence[tuple[float, ArrayLike]],
    times: ArrayLike,
    **settings: Any,
) -> BatchResult:
    """Propagate ``N`` samples to shared ``times`` (each as :func:`propagate` would).

    ``inertia``: ``(3,)`` or ``(3, 3)`` for all samples, or ``(N, 3)`` / ``(N, 3, 3)``;
    ``omega0`` ``(N, 3)`` rad/s; ``q0`` ``(4,)`` or ``(N, 4)`` (x, y, z, w); ``torque``:
    ``(3,)`` for all, ``(N, 3)``, or one schedule ``[(t_start, (Tx, Ty, Tz)), ...]``
    shared by all samples; ``times`` ``(M,)`` s after the epoch. ``settings``: those of
    :func:`propagate` (``method``, ``rate_order``, ``attitude_order``,
    ``rectify_interval``, ``spin_axis``, ``eps_max``), and ``error_estimate`` (default
    True; False: no truncation-error estimate, its arrays NaN, as
    ``Propagator(error_estimate=False)``). Raises ``ValueError`` (naming the
    argument and, for a bad sample, its index) as ``propagate`` does.
    """
    estimate_on = _estimate_setting(settings)
    w0 = _rows(omega0, 3, None, "omega0")
    count = len(w0)
    quaternions = _unit_rows(q0, count)
    t = inputs._times(times)
    starts, torques = _torques(torque, count)
    return _propagate(inertia, w0, quaternions, np.ascontiguousarray(
        np.broadcast_to(starts, (count, len(starts)))), torques, t, settings, estimate_on)


def _estimate_setting(settings: dict[str, Any]) -> bool:
    """Refuse unknown settings; take ``error_estimate`` (default True) out of them."""
    unknown = set(settings) - {*prop.SETTING_NAMES, "error_estimate"}
    if unknown:
        raise ValueError(f"unknown setting(s) {', '.join(sorted(unknown))}; propagate_batch "
                         f"takes {', '.join(prop.SETTING_NAMES)}, error_estimate")
    return bool(settings.pop("error_estimate", True))


def propagate_batch_schedules(
    inertia: ArrayLike,
    omega0: ArrayLike,
    q0: ArrayLike,
    schedules: Sequence[ArrayLike | Sequence[tuple[float, ArrayLike]]],
    times: ArrayLike,
    **settings: Any,
) -> BatchResult:
    """:func:`propagate_batch` with a torque schedule of its own per sample:
    ``schedules[i]`` is sample ``i``'s torque as :func:`propagate` takes it (a 3-vector
    or ``[(t_start, (Tx, Ty, Tz)), ...]``, body frame); the rest as there."""
    estimate_on = _estimate_setting(settings)
    w0 = _rows(omega0, 3, None, "omega0")
    count = len(w0)
    if len(schedules) != count:
        raise ValueError(f"schedules must have one entry per sample ({count}), got "
                         f"{len(schedules)}")
    quaternions = _unit_rows(q0, count)
    t = inputs._times(times)
    normalised = [prop.normalize_schedule(schedule) for schedule in schedules]
    pieces = max(len(schedule) for schedule in normalised) if normalised else 1
    # padded with pieces that never start
    starts = np.full((count, pieces), math.inf)
    torques = np.zeros((count, pieces, 3))
    for i, schedule in enumerate(normalised):
        starts[i, : len(schedule)] = [start for start, _ in schedule]
        torques[i, : len(schedule)] = [value for _, value in schedule]
        torques[i, len(schedule):] = torques[i, len(schedule) - 1]
    return _propagate(inertia, w0, quaternions, starts, torques, t, settings, estimate_on)


def _unit_rows(q0: ArrayLike, count: int) -> FloatArray:
    quaternions = _rows(q0, 4, count, "q0")
    norms = np.sqrt(np.sum(quaternions * quaternions, axis=1))
    if np.any(np.abs(norms - 1.0) > inputs._UNIT_TOLERANCE):
        bad = int(np.flatnonzero(np.abs(norms - 1.0) > inputs._UNIT_TOLERANCE)[0])
        raise ValueError(f"q0 must be unit quaternions (x, y, z, w); sample {bad} has norm "
                         f"{norms[bad]}")
    return np.asarray(quaternions / norms[:, None], dtype=np.float64)


def _propagate(inertia: ArrayLike, w0: FloatArray, quaternions: FloatArray,
               starts: FloatArray, torques: FloatArray, t: FloatArray,
               settings: dict[str, Any], estimate_on: bool) -> BatchResult:
    """The batch of validated states, each sample's schedule ``starts`` ``(N, P)`` (``inf``:
    a piece that never starts) and ``torques`` ``(N, P, 3)`` (body frame)."""
    count = len(w0)
    bodies, body_index = _inertias(inertia, count)
    given = PropagationSettings(**{**DEFAULT_SETTINGS.as_kwargs(), **settings})
    n_times = len(t)
    omega = np.empty((count, n_times, 3))
    quaternion = np.empty((count, n_times, 4))
    acceleration = np.empty((count, n_times, 3))
    spin_rate, spin_angle = np.empty((count, n_times)), np.empty((count, n_times))
    estimate = np.zeros((count, n_times, 2)) if estimate_on else np.full((count, n_times, 2),
                                                                          np.nan)
    eps = np.empty(count)
    valid = np.zeros(count, dtype=np.bool_)
    methods = np.full(count, "perturbation", dtype=object)
    # every body's principal frame at once (validated as RigidBody.from_inertia)
    _, moments, axes = principal_axes(bodies)
    if given.method == "perturbation":
        alone: list[int] = []
        previous = numba.set_parallel_chunksize(_PARALLEL_CHUNK)
        # blocks of samples: each body's series values (36 kB with the estimate's orders)
        # are filled, used and dropped block by block, so memory stays bounded
        try:
            for lo in range(0, count, _BLOCK):
                block = slice(lo, min(lo + _BLOCK, count))
                alone.extend(lo + i for i in _perturbation_samples(
                    given, estimate_on, t, starts[block], torques[block], w0[block],
                    quaternions[block],
                    moments, axes, body_index[block], omega[block], quaternion[block],
                    acceleration[block], spin_rate[block], spin_angle[block],
                    estimate[block], eps[block], valid[block]))
        finally:
            numba.set_parallel_chunksize(previous)
    else:
        alone = list(range(count))
    propagators: dict[int, prop.Propagator] = {}
    for i in alone:
        used = int(np.count_nonzero(np.isfinite(starts[i])))
        sample_torque = ([(float(starts[i, k]), torques[i, k]) for k in range(used)]
                         if used > 1 else torques[i][0])
        b = int(body_index[i])
        if b not in propagators:
            propagators[b] = (prop._propagator(bodies[b], given) if estimate_on else
                              prop.Propagator(bodies[b], settings=given, error_estimate=False))
        result = propagators[b].propagate(w0[i], quaternions[i], sample_torque, t)
        omega[i], quaternion[i] = result.omega, result.quaternion
        acceleration[i] = result.angular_acceleration
        spin_rate[i], spin_angle[i] = result.spin_rate, result.spin_angle
        eps[i], valid[i], methods[i] = result.eps, result.valid, result.method_used
        if result.rate_error_estimate is not None:
            estimate[i, :, 0] = result.rate_error_estimate
        if result.attitude_error_estimate is not None:
            estimate[i, :, 1] = result.attitude_error_estimate
    return BatchResult(times=t, omega=omega, quaternion=quaternion,
                       angular_acceleration=acceleration, spin_rate=spin_rate,
                       spin_angle=spin_angle, eps=eps, valid=valid,
                       method_used=methods.astype(str),
                       rate_error_estimate=estimate[..., 0],
                       attitude_error_estimate=estimate[..., 1])


def _perturbation_samples(
    settings: PropagationSettings, estimate_on: bool, t: FloatArray, starts: FloatArray,
    torques: FloatArray, w0: FloatArray, quaternions: FloatArray, moments: FloatArray,
    axes: FloatArray, body_index: NDArray[np.int64], omega: FloatArray,
    quaternion: FloatArray, acceleration: FloatArray, spin_rate: FloatArray,
    spin_angle: FloatArray, estimate: FloatArray, eps: FloatArray, valid: NDArray[np.bool_],
) -> list[int]:
    """The perturbation solution of every sample it covers, written into the outputs;
    returns the samples left to :func:`propagate`'s path (their frame is not a major or
    minor axis spin, or a segment fell outside validity).

    Per sample, as :class:`~attitude_predictor.core.propagation.Propagator` does it for
    one: the spin index and sign (``_frame_keys``), the paper frame, the body constants
    and the series' values (:func:`structure.fill_many`), all as array operations over
    the samples' distinct (body, spin axis) pairs; then one compiled chain per group of
    samples sharing the structures, which also maps each sample back to its body frame."""
    count, n_times = len(w0), len(t)
    sample_axes = axes[body_index]
    principal = np.einsum("ni,nij->nj", w0, sample_axes)
    if settings.spin_axis is None:
        spin_index = np.argmax(np.abs(principal), axis=1)
    else:  # the principal axis closest to the named body axis (RigidBody.spin_index)
        row = AXIS_NAMES.index(settings.spin_axis)
        spin_index = np.argmax(np.abs(axes[:, row, :]), axis=1)[body_index]
    positive = principal[np.arange(count), spin_index] >= 0.0
    frames = paper_frames(moments[body_index], sample_axes, spin_index, positive)
    covered = np.flatnonzero(frames.kind <= 1)  # major or minor axis spin
    alone = np.flatnonzero(frames.kind > 1).tolist()
    if not len(covered):
        return alone
    # the series of each distinct (body, spin axis): the paper moments depend on nothing else
    pair = body_index[covered] * 3 + spin_index[covered]
    _, first, which = np.unique(pair, return_index=True, return_inverse=True)
    floats, kappa = body_constants_many(frames.moments[covered[first]])
    sign = floats[:, 3].astype(np.int64)
    orders = _orders(settings.as_kwargs())[: 2 if estimate_on else 1]
    filled = [structure.fill_many(floats[:, 2], kappa, floats[:, 1], sign, *order)
              for order in orders]
    if not estimate_on:
        filled.append(filled[0])
    (low, low_of, low_values), (high, high_of, high_values) = filled
    # samples by the pair of structures their body uses: one compiled chain each
    group_of = (low_of * len(high) + high_of)[which.ravel()]
    interval = math.nan if settings.rectify_interval is None else settings.rectify_interval
    frame = frames.matrix[covered]
    states = np.zeros((len(covered), 8))
    # the products as the single path forms them (vector @ matrix, _Frame.to_paper @ q)
    states[:, :3] = np.matmul(w0[covered, None, :], frame)[:, 0]
    fq = frames.quaternion[covered]
    unit = np.eye(4)
    to_paper = np.stack([np.stack(quat.product(unit[i, 0], unit[i, 1], unit[i, 2], unit[i, 3],
                                               fq[:, 0], fq[:, 1], fq[:, 2], fq[:, 3]),
                                  axis=-1) for i in range(4)], axis=-1)
    states[:, 3:7] = np.matmul(to_paper, quaternions[covered, :, None])[:, :, 0]
    torques_p = np.ascontiguousarray(np.matmul(torques[covered], frame))
    packed = np.concatenate([frame.reshape(-1, 9), fq, frames.moments[covered]], axis=1)
    failed: list[NDArray[np.int64]] = []
    for group in np.unique(group_of).tolist():
        members = np.flatnonzero(group_of == group)  # indices into covered
        g_low, g_high = divmod(group, len(high))
        bodies = which.ravel()[members]  # each member's distinct body
        used, local = np.unique(bodies, return_inverse=True)
        values_low = _rows_of(low_of, g_low, used, low_values[g_low])
        values_high = _rows_of(high_of, g_high, used, high_values[g_high])
        samples = covered[members]
        # a run of consecutive samples (the usual case) is written in place, no copies
        span = (slice(int(samples[0]), int(samples[-1]) + 1)
                if int(samples[-1]) - int(samples[0]) + 1 == len(samples) else None)
        paper = np.empty((len(members), n_times, 8))
        group_estimate = (estimate[span] if span is not None and estimate_on
                          else np.zeros((len(members), n_times, 2)))
        group_eps, ok = np.empty(len(members)), np.empty(len(members), dtype=np.bool_)
        sample_starts = np.ascontiguousarray(starts[covered[members]])
        body_floats = np.ascontiguousarray(floats[used])  # (both orders: the same body)
        if span is not None:
            o, q, a = omega[span], quaternion[span], acceleration[span]
        else:
            o, q, a = (np.empty((len(members), n_times, 3)),
                       np.empty((len(members), n_times, 4)),
                       np.empty((len(members), n_times, 3)))
        local = np.ascontiguousarray(local.ravel(), dtype=np.int64)
        member_torques = torques_p[members]
        tables, table_of = _shared_tables(member_torques, local, low[g_low].ints, body_floats,
                                          values_low, high[g_high].ints, values_high,
                                          estimate_on)
        _run_samples(t, sample_starts, member_torques, interval, settings.eps_max,
                     prop.MIN_NUTATION_RATIO, prop._EPS_SAMPLES, low[g_low].ints,
                     body_floats, values_low, high[g_high].ints, body_floats,
                     values_high, estimate_on, local, tables, table_of,
                     np.ascontiguousarray(states[members]), paper, group_estimate, group_eps,
                     ok, np.ascontiguousarray(packed[members]), o, q, a)
        if span is None:
            omega[samples], quaternion[samples], acceleration[samples] = o, q, a
            if estimate_on:
                estimate[samples] = group_estimate
        rows = samples if span is None else span
        spin_rate[rows], spin_angle[rows] = paper[..., 2], paper[..., 7]
        eps[rows], valid[rows] = group_eps, True
        failed.append(samples[~ok])
    return sorted(alone + np.concatenate(failed).tolist())


def _shared_tables(torques: FloatArray, bodies: NDArray[np.int64], ints: NDArray[np.int64],
                   floats: FloatArray, values: ComplexArray, h_ints: NDArray[np.int64],
                   h_values: ComplexArray, estimate_on: bool
                   ) -> tuple[ComplexArray, NDArray[np.int64]]:
    """The contracted tables (:func:`chain.make_tables`) the samples of a group share: one
    per distinct (body, paper-frame torque) of a one-piece schedule (``torques`` ``(S, 1,
    3)``), and each sample's (``-1``: its own, made in its chain: schedules of several
    pieces, or too few samples per table to pay). The same tables a sample would make
    itself: the same numbers."""
    count = len(bodies)
    none = np.full(count, -1, dtype=np.int64)
    if torques.shape[1] != 1 or not count:
        return np.empty((0, 0), dtype=np.complex128), none
    first = torques[0, 0]
    if bodies[0] == bodies[-1] and np.all(bodies == bodies[0]) and np.all(torques == first):
        keys, table_of = np.concatenate([[float(bodies[0])], first])[None], np.zeros(
            count, dtype=np.int64)  # one body, one torque: the usual case, without the
        # np.unique below (2.9 ms a block of 2,048 samples, measured: ~4 % of the block)
    elif _SAMPLES_PER_TABLE * (int(bodies.max()) + 1) > count:
        # (``bodies`` index the group's distinct bodies, each present: there are at least
        # as many tables as bodies, too many to pay; a body per sample, as a dispersion's)
        return np.empty((0, 0), dtype=np.complex128), none
    else:
        keys, table_of = np.unique(np.column_stack([bodies.astype(np.float64),
                                                    torques[:, 0]]), axis=0,
                                   return_inverse=True)
        table_of = np.ascontiguousarray(table_of.ravel(), dtype=np.int64)
        if _SAMPLES_PER_TABLE * len(keys) > count:
            return np.empty((0, 0), dtype=np.complex128), none
    tables = np.empty((len(keys), chain.tables_size(ints, h_ints, estimate_on)),
                      dtype=np.complex128)
    for k, key in enumerate(keys):
        body = int(key[0])
        chain.make_tables(np.ascontiguousarray(key[1:]), ints, floats[body], values[body],
                          h_ints, floats[body], h_values[body], estimate_on, tables[k])
    return tables, table_of


def _rows_of(assigned: NDArray[np.int64], structure_index: int, bodies: NDArray[np.int64],
             values: ComplexArray) -> ComplexArray:
    """The rows of ``values`` (a structure's members, ascending body order) of ``bodies``
    (ascending distinct-body indices, all served by that structure); no copy when they
    are all of its members."""
    members = np.flatnonzero(assigned == structure_index)
    if len(members) == len(bodies):
        return values
    return np.ascontiguousarray(values[np.searchsorted(members, bodies)])


def _orders(settings: dict[str, Any]) -> list[tuple[int, int]]:
    """The order pairs a propagation compiles: its own and the error estimate's."""
    rate = int(settings.get("rate_order", 2))
    attitude = int(settings.get("attitude_order", 2))
    return [(rate, attitude), (rate + 2, attitude + 1)]


def _torques(torque: ArrayLike | Sequence[tuple[float, ArrayLike]],
             count: int) -> tuple[FloatArray, FloatArray]:
    """Schedule start times ``(P,)`` and each sample's torques ``(N, P, 3)`` (body frame)."""
    try:
        arr: FloatArray | None = np.asarray(torque, dtype=np.float64)
    except (TypeError, ValueError):
        arr = None
    if arr is not None and arr.ndim == 2 and arr.shape == (count, 3):
        rows = _rows(arr, 3, count, "torque")
        return np.zeros(1), np.ascontiguousarray(rows[:, None, :])
    schedule = prop.normalize_schedule(torque)
    starts = np.array([s for s, _ in schedule])
    values = np.array([v for _, v in schedule])
    return starts, np.ascontiguousarray(np.broadcast_to(values, (count, *values.shape)))


@numba.njit(parallel=True, cache=True, nogil=True)
def _run_samples(t: FloatArray, starts: FloatArray, torques: FloatArray, interval: float,
                 eps_max: float, min_k: float, eps_samples: int, ints: Any, floats: Any,
                 values: Any, h_ints: Any, h_floats: Any, h_values: Any, estimate_on: bool,
                 body: Any, tables: Any, table_of: Any,
                 states: FloatArray,
                 paper: FloatArray, estimate: FloatArray, eps: FloatArray,
                 ok: Any, packed: FloatArray, omega: FloatArray, quaternion: FloatArray,
                 acceleration: FloatArray) -> None:  # pragma: no cover (compiled)
    """The chain of every sample (:func:`chain.run` per torque piece of its schedule
    ``starts[s]``, ``torques[s]``), in parallel; ``floats``, ``values`` (and the higher
    order's) hold one row per body, ``body[s]`` that of sample ``s``; ``ok[s]``: every
    segment of sample ``s`` was a valid perturbation segment; ``estimate[s]``: the error
    estimate as :func:`chain.run` makes it (the companion chain at its points, the rows
    between interpolated); ``estimate_on`` False: none (``estimate`` unused). Each
    sample's paper-frame states ``paper[s]`` then go to its body frame ``packed[s]``
    (:func:`kernels.body_frame`, into ``omega[s]``, ``quaternion[s]``,
    ``acceleration[s]``) while they are in the cache: one pass over the samples.
    ``tables[table_of[s]]``: sample ``s``'s contracted tables (:func:`_shared_tables`;
    ``table_of[s] < 0``: made in its chain)."""
    # one companion chain per sample, allocated before the parallel loop: allocated inside
    # it, numba 0.68's parallel lowering wrote out of bounds (seen with NUMBA_BOUNDSCHECK=1)
    companions = np.zeros((states.shape[0], chain.COMPANION_SIZE))
    no_tables = np.empty(0, dtype=np.complex128)
    for s in numba.prange(states.shape[0]):
        state = states[s].copy()
        companion = companions[s]
        companion[:7] = state[:7]
        log = np.empty((_LOG_ROWS, 4))
        given = tables[table_of[s]] if table_of[s] >= 0 else no_tables
        good, largest = chain.run_schedule(
            t, starts[s], torques[s], interval, eps_max, min_k, eps_samples, ints,
            floats[body[s]], values[body[s]], h_ints, h_floats[body[s]], h_values[body[s]],
            estimate_on, given, state, paper[s], estimate[s], companion, log)
        eps[s] = largest
        ok[s] = good
        kernels.body_frame(paper[s], t, starts[s], torques[s], packed[s], omega[s],
                           quaternion[s], acceleration[s])
