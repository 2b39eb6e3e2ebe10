"""Numerical reference: Euler's equations and quaternion kinematics, SciPy's DOP853.

The truth in the tests and the simulator's integrator; the fallback outside the
perturbation solution's validity runs the compiled integrator of the same method,
:mod:`attitude_predictor.core.dop853`, checked against this one. It works in whatever
frame the inertia tensor is given in, so it needs neither a principal frame nor a spin
axis.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core import dynamics
from attitude_predictor.core import quaternion as quat

__all__ = [
    "DEFAULT_ATOL",
    "DEFAULT_MAX_STEPS",
    "DEFAULT_RTOL",
    "SegmentSolution",
    "StepBudgetExceeded",
    "integrate",
    "integrate_segment",
]

FloatArray = NDArray[np.float64]

DEFAULT_MAX_STEPS = 200_000
DEFAULT_RTOL = 1e-11
DEFAULT_ATOL = 1e-13


class StepBudgetExceeded(RuntimeError):
    """The integrator needed more steps than its budget (stiff, chaotic or absurd input)."""


@dataclass(frozen=True)
class SegmentSolution:
    """States at the requested times and at the end of one integration."""

    omega: FloatArray  # (N, 3) rad/s
    quaternion: FloatArray  # (N, 4) x y z w, unit
    rate_integral: FloatArray  # (N, 3) int_0^t omega dt, rad (spin angle about an axis)
    end_omega: FloatArray
    end_quaternion: FloatArray
    end_rate_integral: FloatArray
    steps: int


def _rhs(tensor: FloatArray, torque: FloatArray) -> Callable[[float, FloatArray], FloatArray]:
    inverse = np.linalg.inv(tensor)
    tx, ty, tz = (float(v) for v in torque)

    def f(_t: float, y: FloatArray) -> FloatArray:
        wx, wy, wz = float(y[0]), float(y[1]), float(y[2])
        return np.array((*dynamics.angular_acceleration(tensor, inverse, tx, ty, tz, wx, wy, wz),
                         *dynamics.quaternion_rate(float(y[3]), float(y[4]), float(y[5]),
                                                   float(y[6]), wx, wy, wz), wx, wy, wz))

    return f


def _solution(states: FloatArray, end: FloatArray, steps: int) -> SegmentSolution:
    return SegmentSolution(
        omega=states[:, :3].copy(), quaternion=quat.normalize(states[:, 3:7]),
        rate_integral=states[:, 7:].copy(), end_omega=end[:3].copy(),
        end_quaternion=quat.normalize(end[3:7]), end_rate_integral=end[7:].copy(), steps=steps)


def integrate_segment(
    tensor: FloatArray,
    omega0: FloatArray,
    q0: FloatArray,
    torque: FloatArray,
    duration: float,
    times: FloatArray,
    *,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    max_steps: int = DEFAULT_MAX_STEPS,
) -> SegmentSolution:
    """Integrate one constant-torque segment of length ``duration`` from its start.

    ``times`` (sorted, within [0, duration]) are where the state is reported, from
    the integrator's dense output. Raises :class:`StepBudgetExceeded` past ``max_steps``.
    """
    y0 = np.concatenate([omega0, q0, np.zeros(3)])
    n = len(times)
    out = np.empty((n, 10))
    out[:] = y0
    if duration <= 0.0:
        return _solution(out, y0, 0)
    from scipy.integrate import DOP853  # the independent solver; imported when used

    solver = DOP853(_rhs(tensor, torque), 0.0, y0, duration, rtol=rtol, atol=atol)
    steps = 0
    i = int(np.searchsorted(times, 0.0, side="right"))
    while solver.status == "running":
        if steps >= max_steps:
            raise StepBudgetExceeded(
                f"numerical propagation needed more than {max_steps} steps for {duration:g} s"
            )
        message = solver.step()
        steps += 1
        if solver.status == "failed":
            raise StepBudgetExceeded(f"numerical propagation failed: {message}")
        j = int(np.searchsorted(times, solver.t, side="right"))
        if j > i:
            out[i:j] = solver.dense_output()(times[i:j]).T
            i = j
    out[i:] = solver.y
    return _solution(out, np.asarray(solver.y, dtype=np.float64), steps)


def integrate(
    tensor: FloatArray,
    omega0: FloatArray,
    q0: FloatArray,
    schedule: Sequence[tuple[float, FloatArray]],
    times: FloatArray,
    *,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    max_steps: int = DEFAULT_MAX_STEPS,
) -> SegmentSolution:
    """Integrate a piecewise-constant torque schedule, restarting at every switch.

    ``schedule`` is ``[(t_start, torque), ...]`` with ``t_start`` ascending and the
    first at or before 0; ``times`` are sorted, >= 0; the end state is at ``times[-1]``.
    ``max_steps`` is the budget for the whole call.
    """
    times = np.asarray(times, dtype=np.float64)
    n = len(times)
    states = np.empty((n, 10))
    w, q = np.asarray(omega0, dtype=np.float64), np.asarray(q0, dtype=np.float64)
    integral = np.zeros(3)
    end_time = float(times[-1]) if n else 0.0
    budget = max_steps
    start = 0.0
    for k, (_, torque) in enumerate(schedule):
        stop = schedule[k + 1][0] if k + 1 < len(schedule) else end_time
        stop = min(max(stop, start), end_time)
        final = stop >= end_time
        lower = int(np.searchsorted(times, start, side="left"))
        upper = int(np.searchsorted(times, stop, side="right" if final else "left"))
        seg = integrate_segment(tensor, w, q, np.asarray(torque, dtype=np.float64), stop - start,
                                times[lower:upper] - start, rtol=rtol, atol=atol,
                                max_steps=budget)
        budget -= seg.steps
        states[lower:upper, :3], states[lower:upper, 3:7] = seg.omega, seg.quaternion
        states[lower:upper, 7:] = integral + seg.rate_integral
        w, q, start = seg.end_omega, seg.end_quaternion, stop
        integral = integral + seg.end_rate_integral
        if final:
            break
    return _solution(states, np.concatenate([w, q, integral]), max_steps - budget)
