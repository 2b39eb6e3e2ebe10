"""What the benchmark sections share: cases, timing, the user-written integrators, errors.

The numerical competitors are written the way a user would write them: Euler's
equations and quaternion kinematics in plain numpy (component by component: numpy's
``cross`` alone costs more than the rest of the right-hand side), handed to scipy's
DOP853, or stepped by a fixed-step fourth-order Runge-Kutta loop. Accuracy is the
largest rotation angle between a predicted attitude and a tight DOP853 reference.
"""

from __future__ import annotations

import inspect
import math
import statistics
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from attitude_predictor.core import dynamics
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.propagation import Propagator
from attitude_predictor.core.series.perturbation import body_constants

__all__ = [
    "ATOL_PER_RTOL",
    "CASES",
    "DOP853_RTOLS",
    "REFERENCE_ATOL",
    "REFERENCE_RTOL",
    "RK4_STEPS",
    "Case",
    "Timing",
    "attitude_error",
    "batch_rhs",
    "dop853",
    "forecaster",
    "initial_vector",
    "matched_dop853",
    "matched_rk4",
    "measure",
    "measure_together",
    "nutation_period",
    "reference",
    "rk4",
    "rk4_batch",
    "user_rhs",
]

FloatArray = NDArray[np.float64]
Rhs = Callable[[float, FloatArray], FloatArray]

# The tolerance sweep of the matched-accuracy comparison, loosest first; atol = rtol * 1e-3.
DOP853_RTOLS = tuple(10.0 ** -k for k in range(1, 11))
ATOL_PER_RTOL = 1e-3
# The truth: DOP853 far tighter than anything in the sweep.
REFERENCE_RTOL = 1e-13
REFERENCE_ATOL = 1e-16


@dataclass(frozen=True)
class Case:
    """A body (principal moments = its body axes) and an initial state and torque."""

    name: str
    inertia: tuple[float, float, float]  # kg m^2
    omega0: tuple[float, float, float]  # rad/s, body frame
    torque: tuple[float, float, float]  # N m, body frame
    q0: tuple[float, float, float, float]  # x, y, z, w

    def as_dict(self) -> dict[str, Any]:
        return {"inertia_kg_m2": list(self.inertia), "omega0_rad_s": list(self.omega0),
                "torque_n_m": list(self.torque), "q0_xyzw": list(self.q0)}


def _unit(q: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    x, y, z, w = (v / math.sqrt(sum(c * c for c in q)) for v in q)
    return x, y, z, w


_Q0 = _unit((0.1, -0.2, 0.3, 0.9))
CASES = (
    # spin about the major axis (Iz largest) and about the minor axis (Iz smallest);
    # transverse rate / spin rate about 0.02 (eps of the result: 0.025..0.03 with torque)
    Case("major", (100.0, 120.0, 150.0), (0.02, -0.01, 1.0), (0.1, -0.05, 0.02), _Q0),
    Case("minor", (150.0, 170.0, 100.0), (0.02, -0.01, 1.0), (0.1, -0.05, 0.02), _Q0),
)


def forecaster(case: Case, **settings: Any) -> Propagator:
    """The :class:`Propagator` the bench times: the state forecast alone, without the
    truncation-error estimate where the propagator offers one (timed apart)."""
    if "error_estimate" in inspect.signature(Propagator).parameters:
        settings.setdefault("error_estimate", False)
    return Propagator(case.inertia, **settings)


def nutation_period(case: Case) -> float:
    """2 pi / (K Omega), s: one nutation period of the case's initial state (eq. 3)."""
    propagator = Propagator(case.inertia)
    frame = propagator.frame_for(case.omega0)
    spin = float(np.asarray(case.omega0) @ frame.matrix[:, 2])
    ix, iy, iz = (float(m) for m in frame.moments)
    return float(dynamics.nutation_period(body_constants(ix, iy, iz).big_k, spin))


@dataclass(frozen=True)
class Timing:
    """Seconds per call: median and spread over repeats of ``number`` calls each."""

    median: float
    minimum: float
    maximum: float
    q25: float
    q75: float
    repeats: int
    number: int

    def as_dict(self) -> dict[str, float | int]:
        return {"median_s": self.median, "min_s": self.minimum, "max_s": self.maximum,
                "q25_s": self.q25, "q75_s": self.q75, "repeats": self.repeats,
                "calls_per_repeat": self.number}


def _calls_lasting(fn: Callable[[], object], min_time: float) -> int:
    """How many calls of ``fn`` last about ``min_time`` (at least 1), from one call."""
    start = time.perf_counter()
    fn()
    return max(1, int(min_time / max(time.perf_counter() - start, 1e-9)))


def _timing(samples: list[float], number: int) -> Timing:
    """The :class:`Timing` of repeats' seconds per call ``samples``."""
    quartiles = statistics.quantiles(samples, n=4) if len(samples) > 1 else samples * 3
    return Timing(median=statistics.median(samples), minimum=min(samples),
                  maximum=max(samples), q25=quartiles[0], q75=quartiles[2],
                  repeats=len(samples), number=number)


def measure(fn: Callable[[], object], *, repeats: int = 7, min_time: float = 0.05,
            number: int | None = None, warm: bool = True) -> Timing:
    """Time ``fn``: median of ``repeats`` repeats of ``number`` calls (default: as many as
    last ``min_time``), after one warm-up call (caches, compiled code) unless ``warm`` is
    False."""
    if warm:
        fn()
    if number is None:
        number = _calls_lasting(fn, min_time)
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        samples.append((time.perf_counter() - start) / number)
    return _timing(samples, number)


def measure_together(fns: Mapping[str, Callable[[], object]], *, repeats: int = 7,
                     min_time: float = 0.05) -> dict[str, Timing]:
    """:func:`measure` of several functions interleaved: each repeat times every one in
    turn (as many calls each as last about ``min_time``, set after a warm-up call), so a
    change of the machine's speed during the run reaches all of them alike; the ratios
    of their medians are what this machine gives at one time."""
    numbers: dict[str, int] = {}
    for name, fn in fns.items():
        fn()
        numbers[name] = _calls_lasting(fn, min_time)
    samples: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            start = time.perf_counter()
            for _ in range(numbers[name]):
                fn()
            samples[name].append((time.perf_counter() - start) / numbers[name])
    return {name: _timing(values, numbers[name]) for name, values in samples.items()}


def user_rhs(case: Case) -> Rhs:
    """``d(omega, q)/dt`` for one state: Euler's equations (eq. 2) and ``q' = q (x) w / 2``."""
    ix, iy, iz = case.inertia
    tx, ty, tz = case.torque

    def rhs(_t: float, y: FloatArray) -> FloatArray:
        wx, wy, wz, qx, qy, qz, qw = y
        return np.array([
            (tx - (iz - iy) * wy * wz) / ix,
            (ty - (ix - iz) * wz * wx) / iy,
            (tz - (iy - ix) * wx * wy) / iz,
            0.5 * (qw * wx + qy * wz - qz * wy),
            0.5 * (qw * wy + qz * wx - qx * wz),
            0.5 * (qw * wz + qx * wy - qy * wx),
            -0.5 * (qx * wx + qy * wy + qz * wz),
        ])

    return rhs


def batch_rhs(case: Case) -> Callable[[FloatArray], FloatArray]:
    """:func:`user_rhs` for states ``(M, 7)`` at once (the case's body and torque)."""
    ix, iy, iz = case.inertia
    tx, ty, tz = case.torque

    def rhs(y: FloatArray) -> FloatArray:
        wx, wy, wz, qx, qy, qz, qw = y.T
        return np.stack([
            (tx - (iz - iy) * wy * wz) / ix,
            (ty - (ix - iz) * wz * wx) / iy,
            (tz - (iy - ix) * wx * wy) / iz,
            0.5 * (qw * wx + qy * wz - qz * wy),
            0.5 * (qw * wy + qz * wx - qx * wz),
            0.5 * (qw * wz + qx * wy - qy * wx),
            -0.5 * (qx * wx + qy * wy + qz * wz),
        ], axis=1)

    return rhs


def initial_vector(omega0: Any, q0: Any) -> FloatArray:
    return np.concatenate([np.asarray(omega0, dtype=np.float64), np.asarray(q0, dtype=np.float64)])


def dop853(rhs: Rhs, y0: FloatArray, t: FloatArray, rtol: float,
           atol: float | None = None) -> tuple[FloatArray, int]:
    """States ``(N, 7)`` at ``t`` (``solve_ivp``, DOP853, ``t_eval``) and the RHS calls."""
    sol = solve_ivp(rhs, (0.0, float(t[-1])), y0, method="DOP853", t_eval=t, rtol=rtol,
                    atol=rtol * ATOL_PER_RTOL if atol is None else atol)
    if not sol.success:
        raise RuntimeError(f"DOP853 failed at rtol {rtol:g}: {sol.message}")
    return np.asarray(sol.y.T, dtype=np.float64), int(sol.nfev)


def reference(rhs: Rhs, y0: FloatArray, t: FloatArray) -> FloatArray:
    """The tight DOP853 truth ``(N, 7)``."""
    return dop853(rhs, y0, t, REFERENCE_RTOL, REFERENCE_ATOL)[0]


def attitude_error(q_true: FloatArray, q: FloatArray) -> float:
    """Largest rotation angle (rad) between attitudes ``(..., 4)``; ``q`` is normalised."""
    unit = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return float(np.max(quat.angle_between(q_true, unit)))


def matched_dop853(rhs: Rhs, y0: FloatArray, t: FloatArray, q_true: FloatArray,
                   target: float) -> dict[str, Any]:
    """The loosest rtol of :data:`DOP853_RTOLS` whose attitude error is <= ``target``.

    Returns ``rtol``, ``atol``, ``attitude_error_rad``, ``rhs_calls`` and ``matched``
    (False: no rtol in the sweep was accurate enough; the tightest is reported).
    """
    tried = []
    for rtol in DOP853_RTOLS:
        states, calls = dop853(rhs, y0, t, rtol)
        error = attitude_error(q_true, states[:, 3:])
        tried.append({"rtol": rtol, "attitude_error_rad": error})
        if error <= target:
            return {"rtol": rtol, "atol": rtol * ATOL_PER_RTOL, "attitude_error_rad": error,
                    "rhs_calls": calls, "matched": True, "sweep": tried}
    return {"rtol": rtol, "atol": rtol * ATOL_PER_RTOL, "attitude_error_rad": error,
            "rhs_calls": calls, "matched": False, "sweep": tried}


def rk4(rhs: Rhs, y0: FloatArray, t: FloatArray, steps: int) -> FloatArray:
    """Fixed-step RK4: ``steps`` equal steps over ``[0, t[-1]]``, states at ``t`` ``(N, 7)``
    by cubic Hermite interpolation of the step ends (values and derivatives: the order
    of RK4 itself, and no extra RHS calls but the last)."""
    h = float(t[-1]) / steps
    ys = np.empty((steps + 1, len(y0)))
    fs = np.empty_like(ys)
    ys[0] = y = y0
    clock = 0.0
    for i in range(steps):
        fs[i] = k1 = rhs(clock, y)
        k2 = rhs(clock + 0.5 * h, y + 0.5 * h * k1)
        k3 = rhs(clock + 0.5 * h, y + 0.5 * h * k2)
        k4 = rhs(clock + h, y + h * k3)
        ys[i + 1] = y = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        clock += h
    fs[steps] = rhs(clock, y)
    return np.asarray(_outputs(ys[None], fs[None], h, t)[0], dtype=np.float64)


def rk4_batch(rhs: Callable[[FloatArray], FloatArray], y0: FloatArray, t: FloatArray,
              steps: int) -> FloatArray:
    """:func:`rk4` for states ``(M, 7)`` at once: ``(M, N, 7)``."""
    h = float(t[-1]) / steps
    ys = np.empty((len(y0), steps + 1, y0.shape[1]))
    fs = np.empty_like(ys)
    ys[:, 0] = y = y0
    for i in range(steps):
        fs[:, i] = k1 = rhs(y)
        k2 = rhs(y + 0.5 * h * k1)
        k3 = rhs(y + 0.5 * h * k2)
        k4 = rhs(y + h * k3)
        ys[:, i + 1] = y = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    fs[:, steps] = rhs(y)
    return _outputs(ys, fs, h, t)


def _outputs(ys: FloatArray, fs: FloatArray, h: float, t: FloatArray) -> FloatArray:
    """The states at ``t``: the step ends themselves when the steps land on the (uniform)
    times, else :func:`_hermite`."""
    steps, intervals = ys.shape[1] - 1, len(t) - 1
    if intervals and steps % intervals == 0:
        return np.asarray(ys[:, :: steps // intervals], dtype=np.float64)
    return _hermite(ys, fs, h, t)


def _hermite(ys: FloatArray, fs: FloatArray, h: float, t: FloatArray) -> FloatArray:
    """Cubic Hermite interpolation of states ``ys`` and derivatives ``fs`` ``(M, S + 1, 7)``
    on the uniform step grid ``0, h, ..`` at the times ``t``: ``(M, N, 7)``."""
    steps = ys.shape[1] - 1
    index = np.minimum((t / h).astype(int), steps - 1)
    s = (t / h - index)[None, :, None]
    y0, y1 = ys[:, index], ys[:, index + 1]
    f0, f1 = fs[:, index] * h, fs[:, index + 1] * h
    s2, s3 = s * s, s * s * s
    return np.asarray((2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * f0
                      + (3 * s2 - 2 * s3) * y1 + (s3 - s2) * f1, dtype=np.float64)


# RK4 step counts tried over the horizon, fewest (largest step) first.
RK4_STEPS = tuple(sorted({round(4 * 1.25**k) for k in range(40)}))


def matched_rk4(run: Callable[[int], FloatArray], q_true: FloatArray, target: float,
                intervals: int, *, timed: Callable[[int], object] | None = None,
                repeats: int = 3) -> dict[str, Any]:
    """RK4 at matched accuracy, the faster of two ways to the output times: the fewest
    steps of :data:`RK4_STEPS` with Hermite interpolation, and the fewest steps landing
    on the ``intervals`` output intervals (1, 2, 3, .. steps each). ``run(steps)`` returns
    states ``(..., 7)`` at the output times; ``timed(steps)`` (default ``run``) is what is
    timed."""
    candidates: list[dict[str, Any]] = []
    for label, counts in (("hermite", RK4_STEPS),
                          ("steps_on_outputs", [intervals * m for m in range(1, 65)])):
        for steps in counts:
            error = attitude_error(q_true, run(steps)[..., 3:])
            if error <= target:
                break
        timing = measure(partial(timed or run, steps), repeats=repeats, min_time=0.02)
        candidates.append({"outputs": label, "steps": steps, "attitude_error_rad": error,
                           "matched": error <= target, "time": timing})
    best = min(candidates, key=lambda c: (not c["matched"], c["time"].median))
    other = [dict(c, time=c["time"].as_dict()) for c in candidates if c is not best]
    return {**best, "time": best["time"].as_dict(), "median_s": best["time"].median,
            "alternative": other[0]}
