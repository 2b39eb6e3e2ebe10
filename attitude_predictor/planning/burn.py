"""How long to fire: the burn duration that leaves a target spin rate.

A constant body torque acts from the epoch for ``d`` seconds, then none. The spin rate
the spacecraft *keeps* is the mean spin rate over one nutation period after the burn
(torque-free, the spin rate oscillates about it for an asymmetric body): the spin angle
gained over that period divided by its length ``2 pi / (K |spin|)``, ``K = sqrt(kx ky)``
(eqs. (7)-(9)). The duration is the root of that mean minus the target, found by Brent's
method on the perturbation solution from a start at eq. (45) (``Delta w_z = J Tx Ty t /
Omega^2``, plus ``Tz t / Iz`` for an axial torque), then checked by the numerical
reference.

The perturbation solution's spin change at eps ~ 0.2 (GEOS-1) is ~2 % off with one
rectification per nutation period and converges about linearly in the rectification
interval; unless ``rectify_interval`` is given, the interval is halved from one nutation
period until two successive intervals agree on the spin change to within a third of the
tolerance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from attitude_predictor.core.dynamics import nutation_period, nutation_ratio
from attitude_predictor.core.propagation import Propagator
from attitude_predictor.planning.model import (
    Model,
    NumericalModel,
    PerturbationModel,
    check_settings,
)
from attitude_predictor.planning.objectives import nutation_angle

__all__ = [
    "BurnDurationResult",
    "BurnProblem",
    "burn_duration",
    "duration_xtol",
    "find_duration",
    "make_problem",
    "mean_spin_after",
    "plan_on_perturbation",
]

FloatArray = NDArray[np.float64]
_MIN_INTERVAL_FRACTION = 1.0 / 1024.0  # of a nutation period: the finest interval tried


@dataclass(frozen=True)
class BurnDurationResult:
    """A planned burn. Rates are rad/s about the spin axis, in the sense of the initial spin.

    ``duration`` (s) of the torque; ``predicted_spin_rate``: the mean spin rate over one
    nutation period after the burn from the perturbation solution, ``achieved_spin_rate``
    the same from the numerical reference; ``residual_nutation_rad``: the largest angle
    between spin axis and angular momentum in the torque-free motion after the burn (the
    numerical reference's end state, :func:`~attitude_predictor.planning.objectives.
    nutation_angle`); ``verified``: the achieved spin change is within ``tolerance``
    (relative) of the target change. ``rectify_interval`` is the interval the prediction
    used (s), ``evaluations`` the number of perturbation evaluations, ``durations`` and
    ``spin_rates`` the predicted mean spin rate against duration (a scan for plots; empty
    unless asked for).
    """

    duration: float
    predicted_spin_rate: float
    achieved_spin_rate: float
    residual_nutation_rad: float
    verified: bool
    initial_spin_rate: float
    target_spin_rate: float
    tolerance: float
    achieved_relative_error: float
    rectify_interval: float | None
    eps: float
    evaluations: int
    durations: tuple[float, ...] = ()
    spin_rates: tuple[float, ...] = ()


@dataclass(frozen=True)
class BurnProblem:
    """The validated inputs of a burn, in the user's body frame."""

    omega0: FloatArray
    q0: FloatArray
    torque: FloatArray
    target_spin_rate: float
    initial_spin_rate: float
    big_k: float  # nutation frequency over spin rate
    spin_change_rate: float  # eq. (45) + axial: rad/s per s of burn, first guess

    @property
    def target_change(self) -> float:
        return self.target_spin_rate - self.initial_spin_rate

    @property
    def first_guess(self) -> float:
        return self.target_change / self.spin_change_rate


def _problem(propagator: Propagator, omega0: ArrayLike, q0: ArrayLike, torque: ArrayLike,
             target_spin_rate: float) -> BurnProblem:
    w0 = np.asarray(omega0, dtype=np.float64)
    t = np.asarray(torque, dtype=np.float64)
    if t.shape != (3,) or not np.all(np.isfinite(t)):
        raise ValueError(f"torque must be 3 finite numbers (N m, body frame), got {torque!r}")
    frame = propagator.frame_for(w0)
    ix, iy, iz = (float(m) for m in frame.moments)
    if isinstance(target_spin_rate, bool) or not (
            isinstance(target_spin_rate, (int, float)) and math.isfinite(target_spin_rate)
            and target_spin_rate > 0.0):
        raise ValueError("target_spin_rate must be a finite number > 0 (rad/s, in the sense "
                         f"of the initial spin); got {target_spin_rate!r}")
    spin = float(frame.vector_to_paper(w0)[2])
    if not spin > 0.0:
        raise ValueError(f"omega0 must have a spin rate about a principal axis; got "
                         f"{w0.tolist()} rad/s")
    tp = frame.vector_to_paper(t)
    big_k = float(nutation_ratio(ix, iy, iz))
    if big_k == 0.0:
        raise ValueError(f"inertia {ix:g}, {iy:g}, {iz:g} kg m^2: the spin moment equals a "
                         "transverse one, there is no nutation period to average over")
    j = (iy - ix) / (iz * (iz - ix) * (iz - iy))  # eq. (45), corrected (docs/derivation.md)
    rate = j * float(tp[0] * tp[1]) / spin**2 + float(tp[2]) / iz  # eq. (45) + axial torque
    change = float(target_spin_rate) - spin
    if change == 0.0:
        raise ValueError(f"target_spin_rate {target_spin_rate!r} rad/s equals the initial spin "
                         "rate: the duration is 0")
    if rate * change <= 0.0:
        raise ValueError(
            f"this torque changes the spin rate at {rate:+.3e} rad/s^2 (eq. (45) plus the "
            f"axial torque), the wrong way for a change of {change:+.4g} rad/s from "
            f"{spin:.6g} to {target_spin_rate:.6g} rad/s")
    return BurnProblem(omega0=w0, q0=np.asarray(q0, dtype=np.float64), torque=t,
                       target_spin_rate=float(target_spin_rate), initial_spin_rate=spin,
                       big_k=big_k, spin_change_rate=rate)


def mean_spin_after(model: Model, problem: BurnProblem, duration: float
                    ) -> tuple[float, FloatArray, FloatArray]:
    """Mean spin rate over one nutation period after a burn of ``duration`` s; and the
    rates and attitude at the burn end."""
    burn = [(0.0, problem.torque), (duration, np.zeros(3))]
    end = model.states([(problem.omega0, burn)], problem.q0, [duration])[0]
    w_end, q_end = end.omega[-1], end.quaternion[-1]
    spin_end = float(np.dot(w_end, end.spin_axis))
    period = float(nutation_period(problem.big_k, abs(spin_end)))
    free = model.states([(w_end, [(0.0, np.zeros(3))])], q_end, [0.0, period])[0]
    return float((free.spin_angle[-1] - free.spin_angle[0]) / period), w_end, q_end


def find_duration(model: Model, problem: BurnProblem, *, xtol: float
                  ) -> tuple[float, int]:
    """The root of mean spin after the burn minus the target (Brent), and the evaluations."""
    from scipy.optimize import brentq

    count = 0

    def miss(d: float) -> float:
        nonlocal count
        count += 1
        return mean_spin_after(model, problem, d)[0] - problem.target_spin_rate

    sign = math.copysign(1.0, problem.target_change)
    guess = problem.first_guess
    lo, hi = 0.5 * guess, 1.5 * guess
    f_lo, f_hi = miss(lo), miss(hi)
    for _ in range(40):  # widen the bracket: the mean moves monotonically with d
        if f_lo * sign < 0.0 <= f_hi * sign or f_lo * sign > 0.0 >= f_hi * sign:
            break
        if f_lo * sign >= 0.0:  # even the short burn overshoots
            lo, f_lo = 0.5 * lo, miss(0.5 * lo)
        else:
            hi, f_hi = 2.0 * hi, miss(2.0 * hi)
    else:
        raise ValueError("no burn duration between "
                         f"{lo:g} and {hi:g} s reaches the target spin rate")
    root = float(brentq(miss, lo, hi, xtol=xtol, rtol=1e-12))
    return root, count


def _choose_interval(problem: BurnProblem, inertia: ArrayLike, tolerance: float,
                     settings: dict[str, Any]) -> tuple[float | None, int]:
    """Halve the rectification interval until the spin change at eq. (45)'s duration
    agrees with the next finer to a third of ``tolerance`` of the target change (the
    error falls about linearly with the interval, so the difference is about the finer
    one's error)."""
    period = float(nutation_period(problem.big_k, abs(problem.initial_spin_rate)))
    duration = problem.first_guess
    count = 1

    def change(interval: float | None) -> float:
        model = PerturbationModel(inertia, rectify_interval=interval, **settings)
        return mean_spin_after(model, problem, duration)[0] - problem.initial_spin_rate

    interval: float | None = None
    coarse = change(None)
    step = period
    while step > period * _MIN_INTERVAL_FRACTION:
        step *= 0.5
        fine = change(step)
        count += 1
        if abs(fine - coarse) <= tolerance * abs(problem.target_change) / 3.0:
            return step, count
        coarse, interval = fine, step
    return interval, count


def plan_on_perturbation(inertia: ArrayLike, omega0: ArrayLike, q0: ArrayLike,
                         torque: ArrayLike, target_spin_rate: float, *, tolerance: float,
                         settings: dict[str, Any]
                         ) -> tuple[BurnProblem, PerturbationModel, float, int]:
    """The planning part of :func:`burn_duration` (no verification): the problem, the
    perturbation model with the chosen settings, the duration, the evaluations."""
    settings = dict(settings)
    probe = Propagator(inertia, error_estimate=False, **settings)
    problem = _problem(probe, omega0, q0, torque, target_spin_rate)
    count = 0
    if "rectify_interval" not in settings:
        interval, count = _choose_interval(problem, inertia, tolerance, settings)
        settings["rectify_interval"] = interval
    model = PerturbationModel(inertia, **settings)
    duration, evaluations = find_duration(model, problem, xtol=duration_xtol(problem,
                                                                              tolerance))
    return problem, model, duration, count + evaluations


def duration_xtol(problem: BurnProblem, tolerance: float) -> float:
    """The root's tolerance in s: a thousandth of the spin-change tolerance."""
    return abs(problem.first_guess) * tolerance * 1e-3


def burn_duration(
    inertia: ArrayLike,
    omega0: ArrayLike,
    q0: ArrayLike,
    torque: ArrayLike,
    target_spin_rate: float,
    *,
    tolerance: float = 0.005,
    scan: int = 0,
    **settings: Any,
) -> BurnDurationResult:
    """The duration of a constant ``torque`` (N m, body frame) after which the spacecraft
    keeps ``target_spin_rate`` (rad/s about the spin axis, the sense of the initial spin):
    the mean spin rate over one nutation period after the burn, torque-free.

    ``inertia``, ``omega0``, ``q0``: as :func:`attitude_predictor.propagate`.
    ``tolerance``: the relative accuracy of the spin change the plan must reach (verified
    against the numerical reference). ``scan``: also tabulate the predicted mean spin rate
    at this many durations from 0 to 1.5 times the answer (for plots). ``settings``:
    ``rate_order``, ``attitude_order``, ``rectify_interval``, ``spin_axis``, ``eps_max``
    of the perturbation solution; without ``rectify_interval`` the planner chooses one
    for the tolerance (module docstring).

    Raises ``ValueError`` for bad input, a torque that cannot reach the target, or no
    duration that does.
    """
    settings = check_settings(settings, caller="burn_duration")
    if isinstance(tolerance, bool) or not (isinstance(tolerance, (int, float))
                                           and 0.0 < tolerance < 1.0):
        raise ValueError(f"tolerance must be a relative accuracy in (0, 1); got {tolerance!r}")
    if isinstance(scan, bool) or not isinstance(scan, int) or scan < 0:
        raise ValueError(f"scan must be an integer >= 0 (durations to tabulate); got {scan!r}")
    problem, model, duration, evaluations = plan_on_perturbation(
        inertia, omega0, q0, torque, target_spin_rate, tolerance=tolerance, settings=settings)
    settings = model.settings
    predicted, _, _ = mean_spin_after(model, problem, duration)
    end = model.propagator.propagate(problem.omega0, problem.q0,
                                     [(0.0, problem.torque), (duration, np.zeros(3))],
                                     [duration])
    reference = NumericalModel(inertia, spin_axis=settings.get("spin_axis"))
    achieved, w_end, _ = mean_spin_after(reference, problem, duration)
    axis = reference.body.frame_for(problem.omega0, _axis_name(settings)).spin_axis_body
    error = ((achieved - problem.initial_spin_rate) - problem.target_change) / abs(
        problem.target_change)
    durations: tuple[float, ...] = ()
    rates: tuple[float, ...] = ()
    if scan:
        grid = np.linspace(0.0, 1.5 * duration, scan)
        durations = tuple(float(d) for d in grid)
        rates = tuple(mean_spin_after(model, problem, float(d))[0] for d in grid)
    return BurnDurationResult(
        duration=duration, predicted_spin_rate=predicted, achieved_spin_rate=achieved,
        residual_nutation_rad=nutation_angle(reference.body, w_end, axis),
        verified=bool(abs(error) <= tolerance), initial_spin_rate=problem.initial_spin_rate,
        target_spin_rate=problem.target_spin_rate, tolerance=float(tolerance),
        achieved_relative_error=error, rectify_interval=settings["rectify_interval"],
        eps=end.eps, evaluations=evaluations + 1, durations=durations,
        spin_rates=rates)


def _axis_name(settings: dict[str, Any]) -> str | None:
    axis = settings.get("spin_axis")
    return None if axis in (None, "auto") else str(axis)


def make_problem(inertia: ArrayLike, omega0: ArrayLike, q0: ArrayLike, torque: ArrayLike,
                 target_spin_rate: float, **settings: Any) -> BurnProblem:
    """The validated problem (for the benchmark, which solves it with other models)."""
    return _problem(Propagator(inertia, error_estimate=False, **settings), omega0, q0,
                    torque, target_spin_rate)



