"""Propagation: torque schedules, chained rectification, validity and fallback.

:class:`Propagator` holds a validated body and its compiled perturbation solution;
:func:`propagate` is the one-call form behind ``attitude_predictor.propagate``.
A propagation splits the horizon at every torque switch and, inside each
constant-torque piece, restarts ("rectifies", Sec. 2.2) the perturbation solution
from its own predicted state every ``rectify_interval`` seconds. Each segment is
checked for validity; an invalid one is integrated numerically instead.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core import reference
from attitude_predictor.core.perturbation import (
    MAX_ATTITUDE_ORDER,
    MAX_RATE_ORDER,
    CompiledSolution,
    compile_solution,
)
from attitude_predictor.core.rigid_body import (
    IntermediateAxisSpinError,
    PaperFrame,
    RigidBody,
)

__all__ = [
    "METHODS",
    "MIN_NUTATION_RATIO",
    "PropagationResult",
    "Propagator",
    "SegmentReport",
    "TorqueSchedule",
    "normalize_schedule",
    "propagate",
]

FloatArray = NDArray[np.float64]
Method = Literal["perturbation", "numerical"]
METHODS = ("perturbation", "numerical")
TorqueSchedule = list[tuple[float, FloatArray]]

# K = nutation frequency / spin rate below which the solution is not used: the
# constants xi, eta, zeta of eqs. (10)-(12) and kappa grow as 1/K (Iz close to Ix or Iy).
MIN_NUTATION_RATIO = 0.01
_EPS_SAMPLES = 65
_MAX_SEGMENTS = 1_000_000


@dataclass(frozen=True)
class SegmentReport:
    """One rectification segment: [start, end] s after the epoch, how it was computed.

    ``eps``: largest zeroth-order transverse rate over spin rate on the segment;
    ``axial_spin_change``: |Tz| (end - start) / (Iz * spin rate), the relative spin
    change the axial torque makes. Both must be <= eps_max for the perturbation
    solution to be used (inf where it could not be evaluated).
    """

    start: float
    end: float
    method: Method
    eps: float
    axial_spin_change: float = 0.0


@dataclass(frozen=True)
class PropagationResult:
    """States at the requested times, in the user's body frame.

    ``omega`` and ``angular_acceleration`` are body-frame rad/s and rad/s^2;
    ``quaternion`` is (x, y, z, w), Hamilton, rotating body-frame vectors into the
    inertial frame. ``spin_axis`` is the principal spin axis (body frame, pointing so
    that the initial spin rate is positive); ``spin_rate`` is ``omega . spin_axis`` and
    ``spin_angle`` its integral since the epoch. ``eps`` is the largest zeroth-order
    transverse rate over spin rate of any segment; ``valid`` is false when any segment
    fell outside validity (``eps > eps_max``, a relative spin change from the axial torque
    over the segment above ``eps_max``, spin not positive, ``K`` too small) and was
    integrated numerically. ``method_used`` is ``"perturbation"``, ``"numerical"``
    or ``"mixed"``.
    """

    times: FloatArray
    omega: FloatArray
    quaternion: FloatArray
    eps: float
    valid: bool
    method_used: str
    spin_axis: FloatArray
    spin_rate: FloatArray
    spin_angle: FloatArray
    angular_acceleration: FloatArray
    segments: tuple[SegmentReport, ...]


def _vector(value: ArrayLike, name: str) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be 3 numbers, got {value!r}") from exc
    if arr.shape != (3,):
        raise ValueError(f"{name} must be 3 numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def normalize_schedule(torque: ArrayLike | Sequence[tuple[float, ArrayLike]]) -> TorqueSchedule:
    """A constant torque (3-vector, N m) or ``[(t_start, torque), ...]`` as a schedule.

    The schedule starts at t = 0 (zero torque before the first ``t_start``; entries
    at or before 0 set the torque in effect at 0), with strictly ascending start
    times (a later entry at the same time replaces the earlier one).
    """
    arr: NDArray[np.float64] | None
    try:
        arr = np.asarray(torque, dtype=np.float64)
    except (TypeError, ValueError):
        arr = None
    if arr is not None and arr.shape == (3,):
        return [(0.0, _vector(arr, "torque"))]
    if isinstance(torque, (str, bytes)) or not isinstance(torque, Sequence):
        raise ValueError("torque must be a 3-vector or a sequence of (t_start, (Tx, Ty, Tz))")
    schedule: TorqueSchedule = [(0.0, np.zeros(3))]
    previous = -math.inf
    for i, entry in enumerate(torque):
        try:
            start_raw, value = entry
            start = float(start_raw)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"torque schedule entry {i} must be (t_start, (Tx, Ty, Tz)), "
                             f"got {entry!r}") from exc
        if not math.isfinite(start):
            raise ValueError(f"torque schedule entry {i}: t_start must be finite, got {start}")
        if start < previous:
            raise ValueError(f"torque schedule must be sorted by t_start: entry {i} "
                             f"({start} s) comes before {previous} s")
        previous = start
        vec = _vector(value, f"torque schedule entry {i}")
        at = max(start, 0.0)
        if schedule[-1][0] == at:
            schedule[-1] = (at, vec)
        else:
            schedule.append((at, vec))
    return schedule


def _times(times: ArrayLike) -> FloatArray:
    try:
        arr = np.atleast_1d(np.asarray(times, dtype=np.float64))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"times must be numbers, got {times!r}") from exc
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"times must be a non-empty 1-D sequence, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("times must be finite")
    if arr[0] < 0.0:
        raise ValueError(f"times are seconds after the epoch and must be >= 0, got {arr[0]}")
    if np.any(np.diff(arr) < 0.0):
        raise ValueError("times must be non-decreasing")
    return arr


def _positive(value: object, name: str, rule: str, *, allow_inf: bool) -> float:
    """``value`` as a float > 0 (finite unless ``allow_inf``), else a ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be {rule}; got {value!r}")
    number = float(value)
    if not (number > 0.0 and (allow_inf or math.isfinite(number))):
        raise ValueError(f"{name} must be {rule}; got {value!r}")
    return number


def _check_orders(rate_order: int, attitude_order: int) -> None:
    for name, value, top in (("rate_order", rate_order, MAX_RATE_ORDER),
                             ("attitude_order", attitude_order, MAX_ATTITUDE_ORDER)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not (
                0 <= value <= top):
            raise ValueError(f"{name} must be an integer 0..{top}, got {value!r}")


class Propagator:
    """A validated body and settings; :meth:`propagate` runs one propagation.

    Building one validates the inertia (:class:`~attitude_predictor.core.rigid_body.
    InertiaError`) and the settings (``ValueError``); the perturbation series is
    compiled lazily per spin axis and cached.
    """

    def __init__(
        self,
        inertia: ArrayLike,
        *,
        method: Method = "perturbation",
        rate_order: int = 2,
        attitude_order: int = 1,
        rectify_interval: float | None = None,
        spin_axis: str | None = None,
        eps_max: float = 0.2,
        max_steps: int = reference.DEFAULT_MAX_STEPS,
    ) -> None:
        if not (isinstance(method, str) and method in METHODS):
            raise ValueError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
        _check_orders(rate_order, attitude_order)
        if not (spin_axis is None or (isinstance(spin_axis, str)
                                      and spin_axis in ("auto", "x", "y", "z"))):
            raise ValueError(f"spin_axis must be None, auto, x, y or z; got {spin_axis!r}")
        if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
            raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
        self.body = RigidBody.from_inertia(inertia)
        self.method: Method = method
        self.rate_order = int(rate_order)
        self.attitude_order = int(attitude_order)
        self.rectify_interval = (None if rectify_interval is None else _positive(
            rectify_interval, "rectify_interval", "> 0 s, None (one nutation period) or inf",
            allow_inf=True))
        self.spin_axis = None if spin_axis == "auto" else spin_axis
        self.eps_max = _positive(eps_max, "eps_max", "a finite number > 0", allow_inf=False)
        self.max_steps = max_steps

    def frame_for(self, omega0: ArrayLike) -> PaperFrame:
        return self.body.frame_for(_vector(omega0, "omega0"), self.spin_axis)

    def compiled(self, frame: PaperFrame) -> CompiledSolution | None:
        """The compiled solution for a frame; None where K = 0 (Iz equals Ix or Iy)."""
        if frame.spin_kind == "degenerate":
            return None
        if frame.spin_kind == "intermediate":
            ix, iy, iz = frame.moments
            raise IntermediateAxisSpinError(
                f"spin about the intermediate principal axis (moments {ix:g} <= {iz:g} <= "
                f"{iy:g} kg m^2) is unstable and outside the perturbation theory; "
                "use method='numerical'")
        ix, iy, iz = (float(m) for m in frame.moments)
        return compile_solution(ix, iy, iz, self.rate_order, self.attitude_order)

    def propagate(
        self,
        omega0: ArrayLike,
        q0: ArrayLike,
        torque: ArrayLike | Sequence[tuple[float, ArrayLike]],
        times: ArrayLike,
    ) -> PropagationResult:
        """Propagate the state ``(omega0, q0)`` at the epoch to ``times`` s after it."""
        w0 = _vector(omega0, "omega0")
        q_start = quat.as_unit(q0, name="q0")
        schedule = normalize_schedule(torque)
        t = _times(times)
        frame = self.body.frame_for(w0, self.spin_axis)
        if self.method == "numerical":
            return self._numerical(frame, w0, q_start, schedule, t)
        compiled = self.compiled(frame)
        w_p = frame.vector_to_paper(w0)
        q_p = frame.quaternion_to_paper(q_start)
        schedule_p = [(s, frame.vector_to_paper(v)) for s, v in schedule]
        w_out, q_out, angle, segments = self._chain(frame, compiled, w_p, q_p, schedule_p, t)
        return self._result(frame, t, w_out, q_out, angle, schedule, segments)

    # --- internals -------------------------------------------------------------------------

    def _chain(
        self,
        frame: PaperFrame,
        compiled: CompiledSolution | None,
        w: FloatArray,
        q: FloatArray,
        schedule: TorqueSchedule,
        t: FloatArray,
    ) -> tuple[FloatArray, FloatArray, FloatArray, list[SegmentReport]]:
        n = len(t)
        w_out, q_out, angle_out = np.empty((n, 3)), np.empty((n, 4)), np.empty(n)
        t_end = float(t[-1])
        tensor = np.diag(frame.moments)
        segments: list[SegmentReport] = []
        budget = self.max_steps
        start, angle, piece = 0.0, 0.0, 0
        while True:
            while piece + 1 < len(schedule) and schedule[piece + 1][0] <= start:
                piece += 1
            torque = schedule[piece][1]
            piece_end = schedule[piece + 1][0] if piece + 1 < len(schedule) else math.inf
            limit = min(piece_end, t_end)
            segment = None
            eps = axial = math.inf
            stop = limit
            if compiled is not None and w[2] > 0.0 and (
                    compiled.constants.big_k >= MIN_NUTATION_RATIO):
                segment = compiled.rectify(w, q, torque)
                interval = (segment.nutation_period if self.rectify_interval is None
                            else self.rectify_interval)
                stop = min(start + interval, limit)
                tau_end = compiled.constants.big_k * segment.spin * (stop - start)
                grid = np.linspace(0.0, min(tau_end, 2.0 * math.pi), _EPS_SAMPLES)
                eps = float(np.max(segment.zeroth_order_transverse(grid))) / segment.spin
                # The axial torque's relative spin change over the segment, |Tz| dt/(Iz Omega)
                # = |zeta| tau_end of eqs. (11), (20): the other small quantity of the
                # expansion; eps (transverse) does not see it.
                axial = abs(float(torque[2])) * (stop - start) / (
                    compiled.constants.iz * segment.spin)
                if not (eps <= self.eps_max and axial <= self.eps_max
                        and np.all(np.isfinite(segment.state_coefficients))):
                    segment, stop = None, limit
            final = stop >= t_end
            upper = np.searchsorted(t, stop, side="right" if final else "left")
            lower = np.searchsorted(t, start, side="left")
            local = np.append(t[lower:upper] - start, stop - start)
            if segment is not None:
                w_seg, q_seg, tau = segment.evaluate(local)
                a_seg = tau / compiled.constants.big_k if compiled else tau  # int w_z dt, eq. (8)
                method: Method = "perturbation"
            else:
                sol = reference.integrate_segment(tensor, w, q, torque, stop - start, local,
                                                  max_steps=budget)
                budget -= sol.steps
                w_seg, q_seg, a_seg = sol.omega, sol.quaternion, sol.rate_integral[:, 2]
                method = "numerical"
            w_out[lower:upper], q_out[lower:upper] = w_seg[:-1], q_seg[:-1]
            angle_out[lower:upper] = angle + a_seg[:-1]
            segments.append(SegmentReport(start=start, end=stop, method=method, eps=eps,
                                          axial_spin_change=axial))
            if len(segments) > _MAX_SEGMENTS:
                raise ValueError(f"propagation needs more than {_MAX_SEGMENTS} segments: "
                                 "horizon too long for the rectify_interval")
            w, q, angle, start = w_seg[-1], q_seg[-1], angle + float(a_seg[-1]), stop
            if final:
                return w_out, q_out, angle_out, segments

    def _numerical(self, frame: PaperFrame, w0: FloatArray, q0: FloatArray,
                   schedule: TorqueSchedule, t: FloatArray) -> PropagationResult:
        sol = reference.integrate(
            np.diag(frame.moments), frame.vector_to_paper(w0), frame.quaternion_to_paper(q0),
            [(s, frame.vector_to_paper(v)) for s, v in schedule], t, max_steps=self.max_steps)
        spin = sol.omega[:, 2]
        transverse = np.hypot(sol.omega[:, 0], sol.omega[:, 1])
        positive = spin > 0.0
        ratio = np.full(len(t), math.inf)
        ratio[positive] = transverse[positive] / spin[positive]
        eps = float(np.max(ratio))
        return self._result(frame, t, sol.omega, sol.quaternion, sol.rate_integral[:, 2],
                            schedule, [SegmentReport(0.0, float(t[-1]), "numerical", eps)],
                            valid=True)

    def _result(
        self,
        frame: PaperFrame,
        t: FloatArray,
        w_p: FloatArray,
        q_p: FloatArray,
        angle: FloatArray,
        schedule: TorqueSchedule,
        segments: list[SegmentReport],
        *,
        eps: float | None = None,
        valid: bool | None = None,
    ) -> PropagationResult:
        omega = frame.vector_from_paper(w_p)
        q_body = quat.normalize(frame.quaternion_from_paper(q_p))
        starts = np.array([s for s, _ in schedule])
        index = np.searchsorted(starts, t, side="right") - 1
        torques = np.array([v for _, v in schedule])[index]
        methods = {s.method for s in segments}
        return PropagationResult(
            times=t,
            omega=omega,
            quaternion=q_body,
            eps=max(s.eps for s in segments) if eps is None else eps,
            valid=(methods == {"perturbation"}) if valid is None else valid,
            method_used=methods.pop() if len(methods) == 1 else "mixed",
            spin_axis=frame.spin_axis_body,
            spin_rate=np.asarray(w_p[:, 2], dtype=np.float64),
            spin_angle=angle,
            angular_acceleration=self.body.angular_acceleration(omega, torques),
            segments=tuple(segments),
        )


def propagate(
    inertia: ArrayLike,
    omega0: ArrayLike,
    q0: ArrayLike,
    torque: ArrayLike | Sequence[tuple[float, ArrayLike]],
    times: ArrayLike,
    *,
    method: Method = "perturbation",
    rate_order: int = 2,
    attitude_order: int = 1,
    rectify_interval: float | None = None,
    spin_axis: str | None = None,
    eps_max: float = 0.2,
) -> PropagationResult:
    """Predict rates and attitude of a rigid body under body-fixed torque.

    ``inertia``: 3 principal moments or a 3x3 tensor (kg m^2) in the body frame.
    ``omega0``: body rates (rad/s) and ``q0``: attitude (x, y, z, w) at the epoch.
    ``torque``: a 3-vector (N m, body frame) or ``[(t_start, (Tx, Ty, Tz)), ...]``,
    zero before the first ``t_start``. ``times``: seconds after the epoch, >= 0,
    non-decreasing. ``method="numerical"`` integrates Euler's equations (DOP853)
    instead. ``rectify_interval``: restart the solution from its own state this often
    (``None``: one nutation period; ``math.inf``: never). ``spin_axis``: ``None``/
    ``"auto"`` (largest rate component) or ``"x"``/``"y"``/``"z"``. Segments with
    ``eps > eps_max`` fall back to the numerical propagator.

    Raises ``ValueError`` (and its subclasses ``InertiaError``, ``QuaternionError``,
    ``IntermediateAxisSpinError``) for bad input, ``StepBudgetExceeded`` if the
    numerical propagator runs away.
    """
    return Propagator(
        inertia, method=method, rate_order=rate_order, attitude_order=attitude_order,
        rectify_interval=rectify_interval, spin_axis=spin_axis, eps_max=eps_max,
    ).propagate(omega0, q0, torque, times)
