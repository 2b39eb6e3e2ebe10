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
from attitude_predictor.core.series import chain, kernels
from attitude_predictor.core.series.perturbation import compile_solutions

__all__ = ["BatchResult", "propagate_batch"]

FloatArray = NDArray[np.float64]
_LOG_ROWS = 64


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


def _inertias(inertia: ArrayLike, count: int) -> tuple[list[Any], NDArray[np.int64]]:
    """The distinct inertias and each sample's index among them."""
    arr = np.asarray(inertia, dtype=np.float64)
    if arr.shape in ((3,), (3, 3)):
        return [arr], np.zeros(count, dtype=np.int64)
    if arr.shape not in ((count, 3), (count, 3, 3)):
        raise ValueError(f"inertia must have shape (3,), (3, 3), ({count}, 3) or "
                         f"({count}, 3, 3), got {arr.shape}")
    flat = np.ascontiguousarray(arr.reshape(count, -1))
    distinct, index = np.unique(flat, axis=0, return_inverse=True)
    shape = arr.shape[1:]
    return [row.reshape(shape) for row in distinct], np.asarray(index, dtype=np.int64).ravel()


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
    unknown = set(settings) - {*prop.SETTING_NAMES, "error_estimate"}
    if unknown:
        raise ValueError(f"unknown setting(s) {', '.join(sorted(unknown))}; propagate_batch "
                         f"takes {', '.join(prop.SETTING_NAMES)}, error_estimate")
    estimate_on = bool(settings.pop("error_estimate", True))
    w0 = _rows(omega0, 3, None, "omega0")
    count = len(w0)
    quaternions = _rows(q0, 4, count, "q0")
    norms = np.sqrt(np.sum(quaternions * quaternions, axis=1))
    if np.any(np.abs(norms - 1.0) > inputs._UNIT_TOLERANCE):
        bad = int(np.flatnonzero(np.abs(norms - 1.0) > inputs._UNIT_TOLERANCE)[0])
        raise ValueError(f"q0 must be unit quaternions (x, y, z, w); sample {bad} has norm "
                         f"{norms[bad]}")
    quaternions = quaternions / norms[:, None]
    t = inputs._times(times)
    starts, torques = _torques(torque, count)
    bodies, body_index = _inertias(inertia, count)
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
    alone: list[int] = []
    # samples by (body, frame): the entries; entries by their structures: one kernel call
    # the bodies' series, new ones filled together (before the entries ask one by one)
    propagators = ([prop._propagator(bodies[0], settings)] if len(bodies) == 1 and estimate_on
                   else [prop.Propagator(body, **settings, error_estimate=estimate_on)
                         for body in bodies])
    # each body's samples (one sort, not a scan per body) and their frame keys
    order_of_samples = np.argsort(body_index, kind="stable")
    members_of = np.split(order_of_samples,
                          np.flatnonzero(np.diff(body_index[order_of_samples])) + 1)
    frames: list[list[tuple[NDArray[np.int64], NDArray[np.int64], Any]]] = []
    moments: list[tuple[float, float, float]] = []
    for propagator, members in zip(propagators, members_of, strict=True):
        body_frames: list[tuple[NDArray[np.int64], NDArray[np.int64], Any]] = []
        frames.append(body_frames)
        if propagator.method != "perturbation":
            continue
        keys = propagator._frame_keys(w0[members])
        distinct = keys if len(keys) == 1 else np.unique(keys, axis=0)
        for key in distinct:
            group = members if len(distinct) == 1 else members[np.all(keys == key, axis=1)]
            frame = propagator.body.paper_frame(int(key[0]), 1.0 if key[1] else -1.0)
            body_frames.append((key, group, frame))
            if frame.spin_kind in ("major", "minor"):
                ix, iy, iz = (float(m) for m in frame.moments)
                moments.append((ix, iy, iz))
    for order in _orders(settings)[:2 if estimate_on else 1]:
        compile_solutions(moments, *order)
    entries: list[tuple[Any, NDArray[np.int64]]] = []
    for propagator, members, body_frames in zip(propagators, members_of, frames, strict=True):
        if propagator.method != "perturbation":
            alone.extend(members.tolist())
            continue
        for key, group, frame in body_frames:
            entry = propagator._frame_entry(int(key[0]), bool(key[1]), frame)
            if entry.compiled is None or entry.frame.spin_kind == "intermediate":
                alone.extend(group.tolist())
                continue
            higher = propagator._higher(entry.compiled) if estimate_on else entry.compiled
            entries.append(((propagator, entry, higher), group))
    calls: dict[tuple[int, int, float, float], list[int]] = {}
    for e, ((propagator, entry, higher), _) in enumerate(entries):
        interval = (math.nan if propagator.rectify_interval is None
                    else propagator.rectify_interval)
        calls.setdefault((id(entry.compiled.plan.ints), id(higher.plan.ints), interval,
                          propagator.eps_max), []).append(e)
    for (_, _, interval, eps_max), members_of_call in calls.items():
        samples = np.concatenate([entries[e][1] for e in members_of_call])
        which = np.concatenate([np.full(len(entries[e][1]), j, dtype=np.int64)
                                for j, e in enumerate(members_of_call)])
        states = np.zeros((len(samples), 8))
        torques_p = np.empty((len(samples), len(starts), 3))
        floats, values, h_floats, h_values = [], [], [], []
        offset = 0
        for e in members_of_call:
            (propagator, entry, higher), group = entries[e]
            matrix = entry.frame.matrix
            span = slice(offset, offset + len(group))
            states[span, :3] = w0[group] @ matrix
            states[span, 3:7] = quaternions[group] @ entry.to_paper.T
            torques_p[span] = torques[group] @ matrix
            offset += len(group)
            floats.append(entry.compiled.plan.floats)
            values.append(entry.compiled.plan.values)
            h_floats.append(higher.plan.floats)
            h_values.append(higher.plan.values)
        _, first, first_higher = entries[members_of_call[0]][0]
        plan, h_plan = first.compiled.plan, first_higher.plan
        paper = np.empty((len(samples), n_times, 8))
        group_estimate = np.zeros((len(samples), n_times, 2))
        group_eps, ok = np.empty(len(samples)), np.empty(len(samples), dtype=np.bool_)
        _run_samples(t, starts, torques_p, interval, eps_max, prop.MIN_NUTATION_RATIO,
                     prop._EPS_SAMPLES, plan.ints, np.array(floats), np.array(values),
                     h_plan.ints, np.array(h_floats), np.array(h_values), estimate_on, which,
                     states, paper, group_estimate, group_eps, ok)
        offset = 0
        for e in members_of_call:
            (_, entry, _), group = entries[e]
            span = slice(offset, offset + len(group))
            offset += len(group)
            _to_body(entry, t, starts, torques_p[span], paper[span], omega, quaternion,
                     acceleration, group)
        spin_rate[samples], spin_angle[samples] = paper[..., 2], paper[..., 7]
        if estimate_on:
            estimate[samples] = group_estimate
        eps[samples], valid[samples] = group_eps, True
        alone.extend(samples[~ok].tolist())
    schedule = [(float(s), v) for s, v in zip(starts, torques[0], strict=True)]
    for i in alone:
        sample_torque = ([(s, torques[i][k]) for k, (s, _) in enumerate(schedule)]
                         if len(schedule) > 1 else torques[i][0])
        result = propagators[body_index[i]].propagate(
            w0[i], quaternions[i], sample_torque, t)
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


def _orders(settings: dict[str, Any]) -> list[tuple[int, int]]:
    """The order pairs a propagation compiles: its own and the error estimate's."""
    rate = int(settings.get("rate_order", 2))
    attitude = int(settings.get("attitude_order", 2))
    return [(rate, attitude), (rate + 2, attitude + 1)]


def _to_body(entry: Any, t: FloatArray, starts: FloatArray, torques_p: FloatArray,
             paper: FloatArray, omega: FloatArray, quaternion: FloatArray,
             acceleration: FloatArray, group: NDArray[np.int64]) -> None:
    """Paper-frame states ``(G, M, 8)`` of one frame's samples into the body-frame outputs
    (one call for all when they share the torque, else one per sample)."""
    count, n_times = paper.shape[0], paper.shape[1]
    flat = count * n_times
    o, q, a = np.empty((flat, 3)), np.empty((flat, 4)), np.empty((flat, 3))
    shared = bool(np.all(torques_p == torques_p[:1]))
    spans = [(0, count)] if shared else [(i, i + 1) for i in range(count)]
    for lo, hi in spans:
        sl = slice(lo * n_times, hi * n_times)
        kernels.body_frame(paper[lo:hi].reshape(-1, 8), np.tile(t, hi - lo), starts,
                           np.ascontiguousarray(torques_p[lo]), entry.packed, o[sl], q[sl],
                           a[sl])
    omega[group] = o.reshape(count, n_times, 3)
    quaternion[group] = q.reshape(count, n_times, 4)
    acceleration[group] = a.reshape(count, n_times, 3)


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
                 body: Any,
                 states: FloatArray,
                 paper: FloatArray, estimate: FloatArray, eps: FloatArray,
                 ok: Any) -> None:  # pragma: no cover (compiled)
    """The chain of every sample (:func:`chain.run` per torque piece), in parallel;
    ``floats``, ``values`` (and the higher order's) hold one row per body, ``body[s]``
    that of sample ``s``; ``ok[s]``: every segment of sample ``s`` was a valid
    perturbation segment; ``estimate_on`` False: no error estimate (``estimate`` unused)."""
    t_end = t[-1]
    pieces = starts.shape[0]
    # one companion chain per sample, allocated before the parallel loop: allocated inside
    # it, numba 0.68's parallel lowering wrote out of bounds (seen with NUMBA_BOUNDSCHECK=1)
    companions = np.zeros((states.shape[0], chain.COMPANION_SIZE))
    for s in numba.prange(states.shape[0]):
        state = states[s].copy()
        progress = np.zeros(5)
        companion = companions[s]
        companion[:7] = state[:7]
        log = np.empty((_LOG_ROWS, 4))
        piece = 0
        largest = -math.inf
        good = False
        while True:
            start = progress[0]
            while piece + 1 < pieces and starts[piece + 1] <= start:
                piece += 1
            limit = min(starts[piece + 1] if piece + 1 < pieces else math.inf, t_end)
            done = chain.run(t, t_end, limit, interval, eps_max, min_k, eps_samples,
                             torques[s, piece], ints, floats[body[s]], values[body[s]],
                             h_ints, h_floats[body[s]], h_values[body[s]], estimate_on,
                             state, progress, paper[s], estimate[s], companion, log)
            for i in range(done):
                largest = max(largest, log[i, 2])
            status = int(progress[2])
            if status == chain.DONE:
                good = True
                break
            if status == chain.INVALID:
                break
        eps[s] = largest
        ok[s] = good
