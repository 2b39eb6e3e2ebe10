"""The compiled half of the forecast covariance (:mod:`attitude_predictor.core.covariance`).

* :func:`run_points` runs the (inertia) sigma points of one body set through the compiled chain
  (one call per set, every point and output time), with each point's nutation phase;
* :func:`interpolated_moments` the same from the points' states at a node grid (cubic
  Hermite of their deviations from the nominal run);
* :func:`moments` accumulates, per output time, the second moments of the points'
  deviations from the nominal run (rates, and attitude as the rotation vector of
  ``q_pred^-1 (x) q_point``) and the per-pair biases;
* :func:`finish` adds the exact initial-attitude term ``C(dq)^T P_q0 C(dq)`` and the
  truncation floor;
* :func:`combined_validity` evaluates the ``covariance_valid`` flags (:func:`validity`:
  the same for sigma points alone);
* :func:`one_call` is the whole covariance of a forecast in one call (the linearised
  part and all of the above) for the common case, whose inputs the covariance module
  prepares once per body, model and schedule.

The weights, the bias terms and the validity flags are defined in the covariance
module's documentation; these kernels only evaluate them.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core import dynamics
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.series import chain, kernels
from attitude_predictor.core.variational import linear_response

__all__ = ["combined_validity", "finish", "frame_keys", "interpolated_moments",
           "largest_norm", "moments", "node_intervals", "one_call", "run_points",
           "validity"]

FloatArray = NDArray[np.float64]
_LOG_ROWS = 64  # segments per compiled call (the chain's log)


@numba.njit(cache=True, nogil=True)
def run_points(t: FloatArray, starts: FloatArray, torques: FloatArray, omega0: FloatArray,
                q0: FloatArray, interval: float, eps_max: float, min_k: float,
                eps_samples: int, ints: Any, floats: Any, values: Any, matrices: Any,
                to_paper: Any, packed: Any, run: Any, omega: FloatArray,
                quaternion: FloatArray, phase: FloatArray,
                ok: Any) -> None:  # pragma: no cover (compiled)
    """Every sigma point ``s`` with ``run[s]``, one after the other (a forecast's few
    points are cheaper on one core than starting parallel threads): into its paper
    frame (``matrices``, ``to_paper``), the chain (:func:`chain.run` per torque piece, no
    error estimate of its own), back to the body frame (:func:`kernels.body_frame`,
    ``packed``). ``ok[s]``: run, and every segment was valid."""
    n = t.shape[0]
    pieces = starts.shape[0]
    estimate = np.empty((n, 2))
    paper = np.empty((n, 8))
    torque_p = np.empty((pieces, 3))
    acceleration = np.empty((n, 3))
    zero = np.zeros((1, 3))
    first = np.zeros(1)
    no_tables = np.empty(0, dtype=np.complex128)  # (each piece's made in the chain)
    for s in range(omega0.shape[0]):
        ok[s] = False
        if not run[s]:
            continue
        m = matrices[s]
        state = np.zeros(8)
        for j in range(3):
            state[j] = omega0[s, 0] * m[0, j] + omega0[s, 1] * m[1, j] + omega0[s, 2] * m[2, j]
        for j in range(4):
            state[3 + j] = (to_paper[s, j, 0] * q0[0] + to_paper[s, j, 1] * q0[1]
                            + to_paper[s, j, 2] * q0[2] + to_paper[s, j, 3] * q0[3])
        for p in range(pieces):
            for j in range(3):
                torque_p[p, j] = (torques[s, p, 0] * m[0, j] + torques[s, p, 1] * m[1, j]
                                  + torques[s, p, 2] * m[2, j])
        inherited = np.zeros(2)
        log = np.empty((_LOG_ROWS, 4))
        f, v = floats[s], values[s]
        good, _ = chain.run_schedule(t, starts, torque_p, interval, eps_max, min_k,
                                     eps_samples, ints, f, v, ints, f, v, False, no_tables,
                                     state, paper, estimate, inherited, log)
        if good:
            ok[s] = kernels.body_frame(paper, t, first, zero, packed[s], omega[s],
                                       quaternion[s], acceleration)
            for i in range(n):
                phase[s, i] = f[0] * paper[i, 7]  # K (floats[0]) times the spin angle


@numba.njit(cache=True, nogil=True, inline="always")
def _accumulate(d: FloatArray, i: int, weight: float, covariances: FloatArray,
                linear: FloatArray, quadratic: FloatArray,
                bias: FloatArray) -> None:  # pragma: no cover (compiled)
    """One pair's deviations ``d`` ``(2 kinds, 2 sides, 3)`` at output ``i`` into the
    moments (:func:`moments`); ``bias`` ``(2, 3)`` collects the pairs' bias terms."""
    for k in range(2):
        lin = quad = 0.0
        for j in range(3):
            lin += (0.5 * (d[k, 0, j] - d[k, 1, j]))**2
            quad += (0.5 * (d[k, 0, j] + d[k, 1, j]))**2
            for l in range(3):
                # the pair's second moment, less its own bias term (added back with the
                # others' in _close)
                b_j = weight * (d[k, 0, j] + d[k, 1, j])
                b_l = weight * (d[k, 0, l] + d[k, 1, l])
                covariances[k, i, j, l] += weight * (d[k, 0, j] * d[k, 0, l]
                                                     + d[k, 1, j] * d[k, 1, l]) - b_j * b_l
            bias[k, j] += weight * (d[k, 0, j] + d[k, 1, j])
        linear[k, i] = max(linear[k, i], math.sqrt(lin))
        quadratic[k, i] = max(quadratic[k, i], math.sqrt(quad))


@numba.njit(cache=True, nogil=True, inline="always")
def _close(i: int, covariances: FloatArray, bias: FloatArray) -> None:  # pragma: no cover
    """The mean's square, all pairs' bias terms together, at output ``i``."""
    for k in range(2):
        for j in range(3):
            for l in range(3):
                covariances[k, i, j, l] += bias[k, j] * bias[k, l]


@numba.njit(cache=True, nogil=True)
def moments(omega: FloatArray, quaternion: FloatArray, nominal_omega: FloatArray,
             nominal_quaternion: FloatArray, weight: float, covariances: FloatArray,
             linear: FloatArray, quadratic: FloatArray) -> None:  # pragma: no cover
    """The weighted second moments ``(2, N, 3, 3)`` (rates, attitude) of the sigma
    points' deviations from the nominal (attitude: :func:`error_rotation_vector`), and
    per pair the norms of the linear ``(d+ - d-) / 2`` and quadratic ``(d+ + d-) / 2``
    parts, the largest over the pairs ``(2, N)``."""
    d = np.empty((2, 2, 3))
    bias = np.empty((2, 3))
    for i in range(omega.shape[1]):
        bias[:] = 0.0
        px, py, pz, pw = (-nominal_quaternion[i, 0], -nominal_quaternion[i, 1],
                          -nominal_quaternion[i, 2], nominal_quaternion[i, 3])
        for pair in range(omega.shape[0] // 2):
            for side in range(2):
                s = 2 * pair + side
                for j in range(3):
                    d[0, side, j] = omega[s, i, j] - nominal_omega[i, j]
                x, y, z, w = quat.product(px, py, pz, pw, quaternion[s, i, 0],
                                          quaternion[s, i, 1], quaternion[s, i, 2],
                                          quaternion[s, i, 3])
                d[1, side, 0], d[1, side, 1], d[1, side, 2] = quat.log_components(x, y, z, w)
            _accumulate(d, i, weight, covariances, linear, quadratic, bias)
        _close(i, covariances, bias)


@numba.njit(cache=True, nogil=True)
def finish(q0: FloatArray, nominal_quaternion: FloatArray, q0_covariance: FloatArray,
            rate_estimate: FloatArray, attitude_estimate: FloatArray,
            covariances: FloatArray) -> None:  # pragma: no cover (compiled)
    """Adds to ``covariances`` ``(2, N, 3, 3)`` the initial attitude's part
    ``C(dq)^T P_q0 C(dq)``, ``dq = q0^-1 (x) q(t)`` (module docstring), and the
    truncation floors ``e^2 I``; symmetrises."""
    c = np.empty((3, 3))
    pc = np.empty((3, 3))
    attitude = False
    for a in range(3):
        for b in range(3):
            attitude = attitude or q0_covariance[a, b] != 0.0
    for i in range(nominal_quaternion.shape[0]):
        if attitude:
            x, y, z, w = quat.product(-q0[0], -q0[1], -q0[2], q0[3], nominal_quaternion[i, 0],
                                      nominal_quaternion[i, 1], nominal_quaternion[i, 2],
                                      nominal_quaternion[i, 3])
            c[0, 0] = 1 - 2 * (y * y + z * z)
            c[0, 1], c[0, 2] = 2 * (x * y - z * w), 2 * (x * z + y * w)
            c[1, 1] = 1 - 2 * (x * x + z * z)
            c[1, 0], c[1, 2] = 2 * (x * y + z * w), 2 * (y * z - x * w)
            c[2, 2] = 1 - 2 * (x * x + y * y)
            c[2, 0], c[2, 1] = 2 * (x * z - y * w), 2 * (y * z + x * w)
            for a in range(3):  # P C, then C^T (P C)
                for k in range(3):
                    pc[a, k] = (q0_covariance[a, 0] * c[0, k] + q0_covariance[a, 1] * c[1, k]
                                + q0_covariance[a, 2] * c[2, k])
            for j in range(3):
                for k in range(3):
                    covariances[1, i, j, k] += (c[0, j] * pc[0, k] + c[1, j] * pc[1, k]
                                                + c[2, j] * pc[2, k])
        for j in range(3):
            covariances[0, i, j, j] += rate_estimate[i] ** 2
            covariances[1, i, j, j] += attitude_estimate[i] ** 2
        for kind in range(2):
            for j in range(3):
                for k in range(j + 1, 3):
                    mean = 0.5 * (covariances[kind, i, j, k] + covariances[kind, i, k, j])
                    covariances[kind, i, j, k] = covariances[kind, i, k, j] = mean


@numba.njit(cache=True, nogil=True, inline="always")
def _node_deviation(node_omega: FloatArray, node_quaternion: FloatArray, tensors: FloatArray,
                    inverses: FloatArray, bodies: Any, torques: FloatArray, s: int, j: int,
                    piece: int, nominal_rate: FloatArray, f: FloatArray,
                    g: FloatArray) -> None:  # pragma: no cover (compiled)
    """Point ``s``'s deviation ``f[s, j]`` ``(7,)`` (``dw``, ``e``) from the nominal (the
    last run) at node ``j`` and its time derivative ``g[s, j]`` with torque piece ``piece``;
    ``nominal_rate`` ``(3,)``: the nominal's ``w'`` there (:func:`interpolated_moments`)."""
    last = node_omega.shape[0] - 1
    b = bodies[s]
    sx, sy, sz = node_omega[s, j, 0], node_omega[s, j, 1], node_omega[s, j, 2]
    nx, ny, nz = node_omega[last, j, 0], node_omega[last, j, 1], node_omega[last, j, 2]
    ax, ay, az = dynamics.angular_acceleration(
        tensors[b], inverses[b], torques[s, piece, 0], torques[s, piece, 1],
        torques[s, piece, 2], sx, sy, sz)
    f[s, j, 0], f[s, j, 1], f[s, j, 2] = sx - nx, sy - ny, sz - nz
    g[s, j, 0], g[s, j, 1] = ax - nominal_rate[0], ay - nominal_rate[1]
    g[s, j, 2] = az - nominal_rate[2]
    ex, ey, ez, ew = quat.product(
        -node_quaternion[last, j, 0], -node_quaternion[last, j, 1],
        -node_quaternion[last, j, 2], node_quaternion[last, j, 3], node_quaternion[s, j, 0],
        node_quaternion[s, j, 1], node_quaternion[s, j, 2], node_quaternion[s, j, 3])
    px, py, pz, pw = quat.product(ex, ey, ez, ew, sx, sy, sz, 0.0)
    qx, qy, qz, qw = quat.product(nx, ny, nz, 0.0, ex, ey, ez, ew)
    f[s, j, 3], f[s, j, 4], f[s, j, 5], f[s, j, 6] = ex, ey, ez, ew
    g[s, j, 3], g[s, j, 4] = 0.5 * (px - qx), 0.5 * (py - qy)
    g[s, j, 5], g[s, j, 6] = 0.5 * (pz - qz), 0.5 * (pw - qw)


@numba.njit(cache=True, nogil=True)
def interpolated_moments(nodes: FloatArray, node_omega: FloatArray,
                         node_quaternion: FloatArray, tensors: FloatArray,
                         inverses: FloatArray, bodies: Any, torques: FloatArray,
                         starts: FloatArray, times: FloatArray, weight: float,
                         covariances: FloatArray, linear: FloatArray,
                         quadratic: FloatArray) -> None:  # pragma: no cover (compiled)
    """:func:`moments` at the output ``times`` from the sigma points' states at the
    ``nodes`` (covariance module docstring, "Node grid"). The last row of ``node_omega``
    ``(S+1, M, 3)``, ``node_quaternion`` ``(S+1, M, 4)``, ``bodies`` and ``torques``
    ``(S+1, P, 3)`` is the nominal run; per point its deviation from it, the rates
    ``dw = w_s - w_n`` and the error quaternion ``e = q_n^-1 (x) q_s``, is interpolated
    by cubic Hermite with the exact time derivatives at the nodes, ``dw' = w_s' - w_n'``
    (Euler's equations, eq. 2, with each run's inertia and torque) and
    ``e' = 1/2 (e (x) w_s - w_n (x) e)`` (eq. 33 of both); the attitude deviation is the
    rotation vector of ``e / |e|``. Every node interval lies within one torque piece (the
    switches are nodes), whose torque the derivatives at both of its ends use."""
    last = node_omega.shape[0] - 1
    m = nodes.shape[0]
    pieces = starts.shape[0]
    # per interval k its torque piece: the derivative at its left end (right[:, k]) and at
    # its right end (left[:, k + 1]) use it; they differ only at a switch
    piece_of = np.zeros(m - 1, dtype=np.int64)
    piece = 0
    for k in range(m - 1):
        mid = 0.5 * (nodes[k] + nodes[k + 1])
        while piece + 1 < pieces and starts[piece + 1] <= mid:
            piece += 1
        piece_of[k] = piece
    f = np.empty((last, m, 7))
    right = np.empty((last, m, 7))
    left = np.empty((last, m, 7))
    rate = np.empty(3)
    bn = bodies[last]
    for j in range(m):
        for side in range(2):
            p = piece_of[min(j, m - 2)] if side == 0 else piece_of[max(j - 1, 0)]
            if side == 1 and p == piece_of[min(j, m - 2)]:
                for s in range(last):
                    for c in range(7):
                        left[s, j, c] = right[s, j, c]
                continue
            g = right if side == 0 else left
            rate[0], rate[1], rate[2] = dynamics.angular_acceleration(
                tensors[bn], inverses[bn], torques[last, p, 0], torques[last, p, 1],
                torques[last, p, 2], node_omega[last, j, 0], node_omega[last, j, 1],
                node_omega[last, j, 2])
            for s in range(last):
                _node_deviation(node_omega, node_quaternion, tensors, inverses, bodies,
                                torques, s, j, p, rate, f, g)
    d = np.empty((2, 2, 3))
    bias = np.empty((2, 3))
    k = 0
    for i in range(times.shape[0]):
        t = times[i]
        while k + 2 < m and nodes[k + 1] < t:
            k += 1
        h = nodes[k + 1] - nodes[k]
        u = (t - nodes[k]) / h if h > 0.0 else 0.0
        h00 = (1.0 + 2.0 * u) * (1.0 - u) ** 2
        h10 = h * u * (1.0 - u) ** 2
        h01 = u * u * (3.0 - 2.0 * u)
        h11 = h * u * u * (u - 1.0)
        bias[:] = 0.0
        for pair in range(last // 2):
            for side in range(2):
                s = 2 * pair + side
                for j in range(3):
                    d[0, side, j] = (h00 * f[s, k, j] + h10 * right[s, k, j]
                                     + h01 * f[s, k + 1, j] + h11 * left[s, k + 1, j])
                x = (h00 * f[s, k, 3] + h10 * right[s, k, 3] + h01 * f[s, k + 1, 3]
                     + h11 * left[s, k + 1, 3])
                y = (h00 * f[s, k, 4] + h10 * right[s, k, 4] + h01 * f[s, k + 1, 4]
                     + h11 * left[s, k + 1, 4])
                z = (h00 * f[s, k, 5] + h10 * right[s, k, 5] + h01 * f[s, k + 1, 5]
                     + h11 * left[s, k + 1, 5])
                w = (h00 * f[s, k, 6] + h10 * right[s, k, 6] + h01 * f[s, k + 1, 6]
                     + h11 * left[s, k + 1, 6])
                norm = math.sqrt(x * x + y * y + z * z + w * w)
                d[1, side, 0], d[1, side, 1], d[1, side, 2] = quat.log_components(
                    x / norm, y / norm, z / norm, w / norm)
            _accumulate(d, i, weight, covariances, linear, quadratic, bias)
        _close(i, covariances, bias)


@numba.njit(cache=True, nogil=True)
def frame_keys(omega0: FloatArray, axes: FloatArray, bodies: Any, fixed_index: int,
               index: Any, positive: Any) -> None:  # pragma: no cover (compiled)
    """Each point's paper-frame key, as ``Propagator._frame_keys`` with its own body's
    principal axes ``axes[bodies[s]]`` (columns): the spin axis (``fixed_index``, or with
    -1 the axis of the largest rate component) into ``index`` and whether the rate
    along it is >= 0 into ``positive``."""
    for s in range(omega0.shape[0]):
        a = axes[bodies[s]]
        best, value = 0, -1.0
        along = 0.0
        for j in range(3):
            p = omega0[s, 0] * a[0, j] + omega0[s, 1] * a[1, j] + omega0[s, 2] * a[2, j]
            if (fixed_index < 0 and abs(p) > value) or j == fixed_index:
                best, value, along = j, abs(p), p
        index[s] = best
        positive[s] = along >= 0.0


@numba.njit(cache=True, nogil=True)
def largest_norm(vectors: FloatArray) -> float:  # pragma: no cover (compiled)
    """The largest Euclidean norm of the rows of ``vectors`` ``(N, 3)``."""
    largest = 0.0
    for i in range(vectors.shape[0]):
        largest = max(largest, vectors[i, 0] ** 2 + vectors[i, 1] ** 2 + vectors[i, 2] ** 2)
    return math.sqrt(largest)


@numba.njit(cache=True, nogil=True)
def validity(phase: FloatArray, phase_times: FloatArray, times: FloatArray,
             linear: FloatArray, quadratic: FloatArray, covariances: FloatArray,
             nonlinearity: float, max_phase: float, max_relative: float,
             max_attitude: float, valid: Any) -> None:  # pragma: no cover (compiled)
    """:func:`combined_validity` of sigma points alone (no linearised part)."""
    n = times.shape[0]
    combined_validity(phase, phase_times, times, linear, quadratic, covariances,
                      np.zeros((2, n)), 0.0, np.zeros((n, 3)), nonlinearity, max_phase,
                      max_relative, max_attitude, valid)


@numba.njit(cache=True, nogil=True)
def combined_validity(phase: FloatArray, phase_times: FloatArray, times: FloatArray,
                      linear: FloatArray, quadratic: FloatArray, covariances: FloatArray,
                      linearised: FloatArray, big_k: float, nominal_omega: FloatArray,
                      nonlinearity: float, max_phase: float, max_relative: float,
                      max_attitude: float, valid: Any) -> None:  # pragma: no cover
    """``covariance_valid`` ``(N,)`` (covariance module docstring): the sigma pairs'
    quadratic part at most ``nonlinearity`` times the linear part (``linear``,
    ``quadratic`` ``(2, N)``; a quadratic part under 1e-12 of the state is rounding); the
    nutation-phase 1-sigma, from the linear part of each pair of ``phase`` ``(S, M)`` (at
    ``phase_times``, linear in time between them) and the linearised part's, ``big_k``
    (the nominal's ``K``, eq. 3) times the spin angle's 1-sigma (``linearised[0]``
    ``(N,)`` its variance), at most ``max_phase`` (False for NaN); the pairs'
    phase 1-sigma relative to their mean phase at most ``max_relative``; the linearised
    rates' second-order estimate, ``sqrt(3 linearised[1]) / |w|`` (``linearised[1]`` the
    trace of their rate covariance, ``nominal_omega`` ``(N, 3)``), at most
    ``nonlinearity``; the attitude covariance's trace (a bound on its largest eigenvalue)
    at most ``max_attitude^2``."""
    pairs = phase.shape[0] // 2
    m = phase_times.shape[0]
    spread = np.empty(m)
    centre = np.empty(m)
    for j in range(m):
        total = mean = 0.0
        for p in range(pairs):
            total += (0.5 * (phase[2 * p, j] - phase[2 * p + 1, j]))**2
            mean += 0.5 * (phase[2 * p, j] + phase[2 * p + 1, j])
        spread[j] = math.sqrt(total / 3.0)
        centre[j] = abs(mean / pairs) if pairs else 0.0
    k = 0
    for i in range(times.shape[0]):
        ok = True
        for kind in range(2):
            ok = ok and quadratic[kind, i] <= nonlinearity * linear[kind, i] + 1e-12
        sp = 0.0
        if pairs:
            t = times[i]
            while k + 2 < m and phase_times[k + 1] < t:
                k += 1
            if m == 1 or phase_times[k + 1] <= phase_times[k]:
                sp, ce = spread[k], centre[k]
            else:
                u = (t - phase_times[k]) / (phase_times[k + 1] - phase_times[k])
                u = min(max(u, 0.0), 1.0)
                sp = spread[k] + u * (spread[k + 1] - spread[k])
                ce = centre[k] + u * (centre[k + 1] - centre[k])
            ok = ok and (sp / ce if ce > 0.0 else 0.0) <= max_relative
        ok = ok and math.sqrt(sp * sp + big_k * big_k * linearised[0, i]) <= max_phase
        if linearised[1, i] > 0.0:
            w = math.sqrt(nominal_omega[i, 0] ** 2 + nominal_omega[i, 1] ** 2
                          + nominal_omega[i, 2] ** 2)
            ok = ok and math.sqrt(3.0 * linearised[1, i]) <= nonlinearity * w
        trace = covariances[1, i, 0, 0] + covariances[1, i, 1, 1] + covariances[1, i, 2, 2]
        valid[i] = ok and trace <= max_attitude**2


@numba.njit(cache=True, nogil=True)
def node_intervals(times: FloatArray, starts: FloatArray, rate: float,
                   frequency_factor: float, nodes_per_period: float, grading: int,
                   grid_gain: float) -> int:  # pragma: no cover (compiled)
    """The number of equal intervals of the sigma points' node grid (the covariance
    module's ``node_times``: ``nodes_per_period`` per period of ``rate *
    frequency_factor``, plus ``grading`` nodes in the first interval and the torque
    switches inside), or 0 when the output ``times`` are fewer than ``grid_gain`` per
    node: no grid, the points run at the outputs."""
    n = times.shape[0]
    if n < 3:
        return 0
    first, last = times[0], times[n - 1]
    fastest = rate * frequency_factor
    if not (last > first and math.isfinite(fastest) and fastest > 0.0):
        return 0
    intervals = math.ceil((last - first) * fastest * nodes_per_period / (2.0 * math.pi))
    if grid_gain * (intervals + 1 + grading) > n:
        return 0  # (before the switches inside are counted)
    inside = 0
    for s in starts:
        if first < s < last:
            inside += 1
    return 0 if grid_gain * (intervals + 1 + grading + inside) > n else intervals


@numba.njit(cache=True, nogil=True)
def one_call(times: FloatArray, spin_axis: FloatArray, omega0: FloatArray, q0: FloatArray,
             nominal_omega: FloatArray, nominal_quaternion: FloatArray,
             rate_estimate: FloatArray, attitude_estimate: FloatArray,
             initial: FloatArray, q0_covariance: FloatArray, covariances: FloatArray,
             valid: Any, starts: FloatArray, values: FloatArray, tensors: FloatArray,
             inverses: FloatArray, axes: FloatArray, ratios: FloatArray,
             forcing: FloatArray, pieces: Any, bodies: Any, torques: FloatArray,
             fixed_index: int, index: Any, positive: Any, interval: float,
             eps_max: float, min_k: float, eps_samples: int, ints: Any, floats: Any,
             plan_values: Any, matrices: Any, to_paper: Any, packed: Any,
             frequency_factor: float, limits: FloatArray) -> int:  # pragma: no cover
    """The covariance module's ``forecast_covariance`` in one call for a set whose
    inertia points all share the nominal's compiled structure: the same kernels, whose
    sums in the same order (:func:`run_points`, :func:`variational.linear_response` when
    there are columns, :func:`moments`, :func:`finish`, :func:`combined_validity`)
    into ``covariances`` ``(2, N, 3, 3)`` (zero on entry) and ``valid`` ``(N,)``. The
    arguments from ``starts`` on are the set's (the covariance module's plan), those
    before the forecast's: among them the linearised part's initial columns
    ``initial`` ``(c, 7)`` (the initial-rate columns of its measurement covariance,
    then the torque's) and the initial attitude's covariance.

    ``index``/``positive``: the points' frame keys the set's data were made for;
    ``limits``: the sigma weight, the nonlinearity, phase, relative-phase and attitude
    limits, nodes per period, the grading's node count and the grid's gain. Returns 0
    when done, 1 when a point's frame key differs from the data's, 2 when a point left
    validity (it needs the numerical fallback), 3 when the outputs call for the node
    grid: then ``covariances`` is to be discarded and the general path taken."""
    n = times.shape[0]
    count = bodies.shape[0]
    if count and node_intervals(times, starts, largest_norm(nominal_omega),
                                frequency_factor, limits[5], int(limits[6]), limits[7]):
        return 3
    points = np.empty((count, 3))
    for s in range(count):
        for j in range(3):
            points[s, j] = omega0[j] + 0.0  # (as the general path has it, signed zeros)
    if count:
        found = np.empty(count, dtype=np.int64)
        sign = np.empty(count, dtype=np.bool_)
        frame_keys(points, axes, bodies, fixed_index, found, sign)
        for s in range(count):
            if found[s] != index[s] or sign[s] != positive[s]:
                return 1
    # the points first (a point outside validity ends the call before any other work;
    # they touch no covariance), then the sums in the general path's order
    omega = np.empty((count, n, 3))
    quaternion = np.empty((count, n, 4))
    phase = np.empty((count, n))
    if count:
        ok = np.empty(count, dtype=np.bool_)
        run = np.ones(count, dtype=np.bool_)
        run_points(times, starts, torques, points, q0, interval, eps_max, min_k, eps_samples,
                   ints, floats, plan_values, matrices, to_paper, packed, run, omega,
                   quaternion, phase, ok)
        for s in range(count):
            if not ok[s]:
                return 2
    extra = np.zeros((2, n))
    big_k = 0.0
    if forcing.shape[0]:
        big_k = linear_response(times, starts, values, tensors[0], inverses[0], axes[0],
                                ratios, spin_axis, omega0, initial, forcing, pieces,
                                covariances, extra)
    linear = np.zeros((2, n))
    quadratic = np.zeros((2, n))
    if count:
        moments(omega, quaternion, nominal_omega, nominal_quaternion, limits[0], covariances,
                linear, quadratic)
    finish(q0, nominal_quaternion, q0_covariance, rate_estimate, attitude_estimate,
           covariances)
    combined_validity(phase, times, times, linear, quadratic, covariances, extra, big_k,
                      nominal_omega, limits[1], limits[2], limits[3], limits[4], valid)
    return 0
