"""The compiled half of the forecast covariance (:mod:`attitude_predictor.core.covariance`).

* :func:`run_points` runs the sigma points of one body set through the compiled chain
  (one call per set, every point and output time), with each point's nutation phase;
* :func:`moments` accumulates, per output time, the second moments of the points'
  deviations from the nominal run (rates, and attitude as the rotation vector of
  ``q_pred^-1 (x) q_point``) and the per-pair biases;
* :func:`finish` adds the exact initial-attitude term ``C(dq)^T P_q0 C(dq)`` and the
  truncation floor.

The weights, the bias terms and the validity flags are defined in the covariance
module's documentation; these kernels only evaluate them.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.series import chain, kernels

__all__ = ["finish", "moments", "run_points"]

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
    t_end = t[-1]
    pieces = starts.shape[0]
    estimate = np.empty((n, 2))
    paper = np.empty((n, 8))
    torque_p = np.empty((pieces, 3))
    acceleration = np.empty((n, 3))
    zero = np.zeros((1, 3))
    first = np.zeros(1)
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
        progress = np.zeros(5)
        inherited = np.zeros(2)
        log = np.empty((_LOG_ROWS, 4))
        piece = 0
        good = False
        f, v = floats[s], values[s]
        while True:
            start = progress[0]
            while piece + 1 < pieces and starts[piece + 1] <= start:
                piece += 1
            limit = min(starts[piece + 1] if piece + 1 < pieces else math.inf, t_end)
            chain.run(t, t_end, limit, interval, eps_max, min_k, eps_samples, torque_p[piece],
                      ints, f, v, ints, f, v, False, state, progress, paper, estimate,
                      inherited, log)
            status = int(progress[2])
            if status == chain.DONE:
                good = True
                break
            if status == chain.INVALID:
                break
        if good:
            ok[s] = kernels.body_frame(paper, t, first, zero, packed[s], omega[s],
                                       quaternion[s], acceleration)
            for i in range(n):
                phase[s, i] = f[0] * paper[i, 7]  # K (floats[0]) times the spin angle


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
            for k in range(2):
                lin = quad = 0.0
                for j in range(3):
                    lin += (0.5 * (d[k, 0, j] - d[k, 1, j]))**2
                    quad += (0.5 * (d[k, 0, j] + d[k, 1, j]))**2
                    for l in range(3):
                        # the pair's second moment, less its own bias term (added back
                        # with the others' below)
                        b_j = weight * (d[k, 0, j] + d[k, 1, j])
                        b_l = weight * (d[k, 0, l] + d[k, 1, l])
                        covariances[k, i, j, l] += weight * (d[k, 0, j] * d[k, 0, l]
                                                             + d[k, 1, j] * d[k, 1, l]) - b_j * b_l
                    bias[k, j] += weight * (d[k, 0, j] + d[k, 1, j])
                linear[k, i] = max(linear[k, i], math.sqrt(lin))
                quadratic[k, i] = max(quadratic[k, i], math.sqrt(quad))
        for k in range(2):  # the mean's square, all pairs' bias terms together
            for j in range(3):
                for l in range(3):
                    covariances[k, i, j, l] += bias[k, j] * bias[k, l]


@numba.njit(cache=True, nogil=True)
def finish(q0: FloatArray, nominal_quaternion: FloatArray, q0_covariance: FloatArray,
            rate_estimate: FloatArray, attitude_estimate: FloatArray,
            covariances: FloatArray) -> None:  # pragma: no cover (compiled)
    """Adds to ``covariances`` ``(2, N, 3, 3)`` the initial attitude's part
    ``C(dq)^T P_q0 C(dq)``, ``dq = q0^-1 (x) q(t)`` (module docstring), and the
    truncation floors ``e^2 I``; symmetrises."""
    c = np.empty((3, 3))
    for i in range(nominal_quaternion.shape[0]):
        x, y, z, w = quat.product(-q0[0], -q0[1], -q0[2], q0[3], nominal_quaternion[i, 0],
                                  nominal_quaternion[i, 1], nominal_quaternion[i, 2],
                                  nominal_quaternion[i, 3])
        c[0, 0] = 1 - 2 * (y * y + z * z)
        c[0, 1], c[0, 2] = 2 * (x * y - z * w), 2 * (x * z + y * w)
        c[1, 1] = 1 - 2 * (x * x + z * z)
        c[1, 0], c[1, 2] = 2 * (x * y + z * w), 2 * (y * z - x * w)
        c[2, 2] = 1 - 2 * (x * x + y * y)
        c[2, 0], c[2, 1] = 2 * (x * z - y * w), 2 * (y * z + x * w)
        for j in range(3):
            for k in range(3):
                total = 0.0
                for a in range(3):
                    for b in range(3):
                        total += c[a, j] * q0_covariance[a, b] * c[b, k]
                covariances[1, i, j, k] += total
        for j in range(3):
            covariances[0, i, j, j] += rate_estimate[i] ** 2
            covariances[1, i, j, j] += attitude_estimate[i] ** 2
        for kind in range(2):
            for j in range(3):
                for k in range(j + 1, 3):
                    mean = 0.5 * (covariances[kind, i, j, k] + covariances[kind, i, k, j])
                    covariances[kind, i, j, k] = covariances[kind, i, k, j] = mean
