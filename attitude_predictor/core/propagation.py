"""Propagation: torque schedules, chained rectification, validity and fallback.

:class:`Propagator` holds a validated body and its compiled perturbation solution;
:func:`propagate` is the one-call form behind ``attitude_predictor.propagate``.
A propagation splits the horizon at every torque switch and, inside each
constant-torque piece, restarts ("rectifies", Sec. 2.2) the perturbation solution
from its own predicted state every ``rectify_interval`` seconds. Each segment is
checked for validity; an invalid one is integrated numerically instead.

The chain works in the paper frame on one ``(N, 8)`` array (rates, quaternion, spin
angle) that each perturbation segment fills in place; one compiled loop maps it to
the body frame at the end. The paper frame of each spin axis and sign is built once
per :class:`Propagator`, so a call costs little more than its compiled loops.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from attitude_predictor.core import budget as work
from attitude_predictor.core import dop853, reference
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.inputs import (
    _UNIT_TOLERANCE,
    TorqueSchedule,
    _times,
    _unit_quaternion,
    _vector,
    normalize_schedule,
)
from attitude_predictor.core.results import (
    PropagationResult,
    SegmentLog,
    SegmentReport,
    perturbation_segments,
)
from attitude_predictor.core.rigid_body import (
    IntermediateAxisSpinError,
    PaperFrame,
    RigidBody,
)
from attitude_predictor.core.series import chain, kernels
from attitude_predictor.core.series.perturbation import (
    CompiledSolution,
    compile_solution,
)
from attitude_predictor.core.settings import (
    DEFAULT_SETTINGS,
    METHODS,
    SETTING_NAMES,
    Method,
    PropagationSettings,
)

__all__ = [
    "DEFAULT_SETTINGS",
    "METHODS",
    "MIN_NUTATION_RATIO",
    "SETTING_NAMES",
    "Method",
    "PropagationResult",
    "PropagationSettings",
    "Propagator",
    "SegmentLog",
    "SegmentReport",
    "TorqueSchedule",
    "normalize_schedule",
    "propagate",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
IntArray = NDArray[np.int64]

# K = nutation frequency / spin rate below which the solution is not used: the
# constants xi, eta, zeta of eqs. (10)-(12) and kappa grow as 1/K (Iz close to Ix or Iy).
MIN_NUTATION_RATIO = 0.01
_EPS_SAMPLES = 65
_LOG_ROWS = 256  # segments per compiled call
_TABLES_KEPT = 16  # torques whose contracted tables a propagator keeps per frame entry


# the unit quaternions e_x, e_y, e_z, e_w as plain numbers
_UNITS = ((1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0))


@dataclass(frozen=True)
class _Frame:
    """A paper frame with what a propagation needs of it, built once per spin axis/sign."""

    frame: PaperFrame
    compiled: CompiledSolution | None  # None: K = 0, intermediate axis or numerical method
    to_paper: FloatArray  # (4, 4): q_paper = to_paper @ q_body = q_body (x) frame quaternion
    packed: FloatArray  # (16,): the frame as kernels.body_frame takes it
    spin_axis_body: FloatArray  # (3,)

    @classmethod
    def build(cls, frame: PaperFrame, compiled: CompiledSolution | None) -> _Frame:
        fx, fy, fz, fw = frame.quaternion.tolist()
        # column i: e_i (x) frame quaternion, so to_paper @ q = q (x) frame quaternion
        to_paper = np.ascontiguousarray(  # (row-major, as every matrix the kernels take)
            np.array([quat.product(*unit, fx, fy, fz, fw) for unit in _UNITS]).T)
        return cls(frame=frame, compiled=compiled, to_paper=to_paper,
                   packed=kernels.pack_frame(frame.matrix, np.array([fx, fy, fz, fw]),
                                             frame.moments),
                   spin_axis_body=frame.spin_axis_body)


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
        method: Method = DEFAULT_SETTINGS.method,
        rate_order: int = DEFAULT_SETTINGS.rate_order,
        attitude_order: int = DEFAULT_SETTINGS.attitude_order,
        rectify_interval: float | None = DEFAULT_SETTINGS.rectify_interval,
        spin_axis: str | None = DEFAULT_SETTINGS.spin_axis,
        eps_max: float = DEFAULT_SETTINGS.eps_max,
        max_steps: int = reference.DEFAULT_MAX_STEPS,
        error_estimate: bool = True,
        settings: PropagationSettings | None = None,
    ) -> None:
        """``settings``, when given, replaces the six keyword settings before it."""
        if settings is None:
            settings = PropagationSettings(
                method=method, rate_order=rate_order, attitude_order=attitude_order,
                rectify_interval=rectify_interval, spin_axis=spin_axis, eps_max=eps_max)
        elif not isinstance(settings, PropagationSettings):
            raise ValueError(f"settings must be a PropagationSettings, got {settings!r}")
        if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
            raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
        self.body = RigidBody.from_inertia(inertia)
        self.settings = settings
        self.method: Method = settings.method
        self.rate_order = settings.rate_order
        self.attitude_order = settings.attitude_order
        self.rectify_interval = settings.rectify_interval
        self.spin_axis = settings.spin_axis
        self.eps_max = settings.eps_max
        self.max_steps = max_steps
        self.error_estimate = bool(error_estimate)
        self._frames: dict[tuple[int, bool, str, int, int], _Frame] = {}
        self._higher_solutions: dict[int, CompiledSolution | None] = {}
        # chain.forecast's inputs: interval, eps_max, smallest K, validity samples, estimate
        # switch
        self._inputs = np.zeros(chain.INPUTS_SIZE)
        self._inputs[:] = (math.nan if self.rectify_interval is None else self.rectify_interval,
                             self.eps_max, MIN_NUTATION_RATIO, _EPS_SAMPLES,
                             1.0 if self.error_estimate else 0.0)
        # the principal spin axis when spin_axis names one (as RigidBody.spin_index)
        self._fixed_spin_index = (None if self.spin_axis is None
                                  else self.body.spin_index(np.zeros(3), self.spin_axis))
        # per frame entry (by id): chain.checked_forecast's inputs, and the arguments of
        # the one-call path (inputs, both plans, the packed frame)
        self._checked_inputs: dict[int, FloatArray] = {}
        self._arguments: dict[int, tuple[Any, ...]] = {}
        # per frame entry (by id) and body-frame torque (its bytes): the one-call path's
        # contracted tables (chain.make_tables), made by the kernel on the first call of
        # that torque into arrays of that call alone, kept once made (never written again)
        self._tables: dict[int, dict[bytes, tuple[ComplexArray, IntArray]]] = {}
        # the entry of the last one-call forecast: a call of plain arrays tries it first
        self._recent: _Frame | None = None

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
        recent = self._recent
        plain = None if recent is None else _plain_arrays(omega0, q0, torque, times)
        if plain is not None and recent is not None:
            # one compiled call checks the inputs and the frame, then forecasts; where
            # it declines, the checks and the paths below say or do what applies
            result = self._forecast(recent, *plain, checked=False)
            if result is not None:
                return result
        w0 = _vector(omega0, "omega0")
        q_start = _unit_quaternion(q0, "q0")
        schedule = normalize_schedule(torque)
        t = _times(times)
        entry = self._frame(w0)
        if len(schedule) == 1 and entry.compiled is not None:
            self._recent = entry
            result = self._forecast(entry, w0, q_start, schedule[0][1], t)
            if result is not None:
                return result
        frame = entry.frame
        starts = [s for s, _ in schedule]
        torques_p = np.array([v for _, v in schedule]) @ frame.matrix  # (pieces, 3)
        schedule_p = list(zip(starts, torques_p, strict=True))
        if self.method == "numerical":
            return self._numerical(entry, w0, q_start, schedule_p, t, torques_p)
        # self.compiled raises the error of a spin about the intermediate axis
        compiled = self.compiled(frame) if frame.spin_kind == "intermediate" else entry.compiled
        w_paper = w0 @ frame.matrix
        if compiled is not None and w_paper[2] > 0.0:
            work.check_segments(spin=float(w_paper[2]), big_k=compiled.constants.big_k,
                                iz=compiled.constants.iz, schedule=schedule_p,
                                t_end=float(t[-1]), rectify_interval=self.rectify_interval)
        paper, segments, estimate = self._chain(frame, compiled, w0 @ frame.matrix,
                                                entry.to_paper @ q_start, schedule_p, t)
        return self._result(entry, t, paper, np.array(starts), torques_p, segments,
                            estimate=estimate)

    # --- internals -------------------------------------------------------------------------

    def _forecast(self, entry: _Frame, w0: FloatArray, q0: FloatArray, torque: FloatArray,
                  t: FloatArray, *, checked: bool = True) -> PropagationResult | None:
        """A constant-torque perturbation propagation in one compiled call
        (:func:`chain.forecast`; inputs not ``checked``: :func:`chain.checked_forecast`,
        which also checks that ``entry`` is their frame); None where it does not apply
        (inputs or frame not as checked, a segment outside validity, a budget exceeded,
        a spin not positive): the general path then says or does it."""
        arguments = self._arguments.get(id(entry))
        if arguments is None:
            arguments = self._forecast_arguments(entry)
        kernel: Callable[..., int] = chain.forecast if checked else chain.checked_forecast
        kept = self._tables.get(id(entry))
        if kept is None:
            kept = self._tables[id(entry)] = {}
        key = torque.tobytes()
        tables_made = kept.get(key)
        fresh = tables_made is None
        if tables_made is None:
            tables_made = (np.empty(self._tables_size(arguments), dtype=np.complex128),
                           np.zeros(1, dtype=np.int64))
        n = len(t)
        block = np.empty(chain.BLOCK_COLUMNS * n)
        progress = np.empty(chain.PROGRESS_SIZE)
        rows = _LOG_ROWS
        while True:
            log = np.empty((rows, 4))
            done = kernel(t, w0, q0, torque, *arguments, *tables_made, block, log, progress)
            status = int(progress[2])
            if status != chain.LOG_FULL or rows > work.MAX_SEGMENTS:
                break
            rows = min(16 * rows, work.MAX_SEGMENTS + 1)
        if fresh and tables_made[1][0] == 1:
            if len(kept) >= _TABLES_KEPT:  # (a node whose torque changes often)
                kept.clear()
            kept[key] = tables_made
        if status == chain.NOT_NORMALISED:
            raise quat.QuaternionError("cannot normalise a zero or non-finite quaternion")
        if status != chain.DONE or done > work.MAX_SEGMENTS:
            return None
        paper, omega, q_body, acceleration, estimate = chain.block_views(block, n)
        segments, eps = perturbation_segments(log[:done])
        on = self.error_estimate
        # the dataclass's fields set directly (its frozen constructor is a large part of
        # a short forecast's Python)
        result: PropagationResult = _new_object(PropagationResult)
        result.__dict__.update(
            times=t, omega=omega, quaternion=q_body, eps=eps, valid=True,
            method_used="perturbation",
            spin_axis=entry.spin_axis_body, spin_rate=paper[:, 2], spin_angle=paper[:, 7],
            angular_acceleration=acceleration, segments=segments,
            rate_error_estimate=estimate[:, 0] if on else None,
            attitude_error_estimate=estimate[:, 1] if on else None, rate_covariance=None,
            attitude_covariance=None, covariance_valid=None)
        return result

    def _tables_size(self, arguments: tuple[Any, ...]) -> int:
        """Complex numbers of the contracted tables of :meth:`_forecast`'s ``arguments``."""
        return int(chain.tables_size(arguments[1], arguments[4], self.error_estimate))

    def _forecast_arguments(self, entry: _Frame) -> tuple[Any, ...]:
        """:meth:`_forecast`'s kernel arguments of a frame entry (after the state, before the
        output block), kept per entry."""
        compiled = entry.compiled
        assert compiled is not None
        higher = self._higher_of(entry) if self.error_estimate else compiled
        assert higher is not None
        plan, h_plan = compiled.plan, higher.plan
        arguments = self._arguments[id(entry)] = (
            self._checked_inputs[id(entry)], plan.ints, plan.floats, plan.values, h_plan.ints,
            h_plan.floats, h_plan.values, entry.packed)
        return arguments

    def _higher_of(self, entry: _Frame) -> CompiledSolution | None:
        """:meth:`_higher` of a frame's solution, kept per frame."""
        higher = self._higher_solutions.get(id(entry))
        if higher is None:
            higher = self._higher_solutions[id(entry)] = self._higher(entry.compiled)
        return higher

    def _frame(self, w0: FloatArray) -> _Frame:
        """The paper frame for a state (as :meth:`RigidBody.frame_for`), cached."""
        principal = (w0 @ self.body.axes).tolist()  # as RigidBody.spin_index, frame_for
        index = self._fixed_spin_index
        if index is None:
            magnitudes = [abs(v) for v in principal]
            index = magnitudes.index(max(magnitudes))
        return self._frame_entry(index, principal[index] >= 0.0)

    def _frame_keys(self, w0: FloatArray) -> NDArray[np.int64]:
        """``(N, 2)``: :meth:`_frame`'s spin index and sign (1: positive) of states
        ``(N, 3)``."""
        principal = w0 @ self.body.axes
        index = (np.full(len(w0), self._fixed_spin_index, dtype=np.int64)
                 if self._fixed_spin_index is not None
                 else np.argmax(np.abs(principal), axis=1))
        positive = principal[np.arange(len(w0)), index] >= 0.0
        return np.column_stack([index, positive.astype(np.int64)])

    def _frame_entry(self, index: int, positive: bool,
                     frame: PaperFrame | None = None) -> _Frame:
        """The cached entry of a spin index and sign (``frame``: its paper frame, if the
        caller has it)."""
        key = (index, positive, self.method, self.rate_order, self.attitude_order)
        entry = self._frames.get(key)
        if entry is None:
            if frame is None:
                frame = self.body.paper_frame(index, 1.0 if positive else -1.0)
            compiled = (None if self.method == "numerical" or frame.spin_kind == "intermediate"
                        else self.compiled(frame))
            entry = self._frames[key] = _Frame.build(frame, compiled)
            inputs = np.empty(chain.CHECKED_INPUTS_SIZE)
            inputs[: chain.INPUTS_SIZE] = self._inputs
            inputs[chain.INPUTS_SIZE:] = (
                _UNIT_TOLERANCE, -1 if self._fixed_spin_index is None else self._fixed_spin_index,
                index, 1.0 if positive else 0.0, *self.body.axes.ravel().tolist())
            self._checked_inputs[id(entry)] = inputs
        return entry

    def _chain(
        self,
        frame: PaperFrame,
        compiled: CompiledSolution | None,
        w: FloatArray,
        q: FloatArray,
        schedule: TorqueSchedule,
        t: FloatArray,
    ) -> tuple[FloatArray, list[SegmentReport], FloatArray | None]:
        """Paper-frame states ``(N, 8)``: rates, quaternion, spin angle; the segments; and
        the error estimate ``(N, 2)`` (rates rad/s, attitude rad) or None.

        Each constant-torque piece is one compiled call (:func:`chain.run`) over its
        perturbation segments; a segment outside validity is integrated numerically to
        the end of its piece."""
        n = len(t)
        paper = np.empty((n, 8))
        higher = self._higher(compiled) if self.error_estimate else None
        estimate = np.zeros((n, 2)) if self.error_estimate else None
        # the companion chain (rates, quaternion), the estimate's offset and its last value
        companion = np.zeros(chain.COMPANION_SIZE)
        companion[:3], companion[3:7] = w, q
        t_end = float(t[-1])
        segments: list[SegmentReport] = []
        budget = self.max_steps
        state = np.empty(8)
        state[:3], state[3:7], state[7] = w, q, 0.0
        progress = np.zeros(chain.PROGRESS_SIZE)
        interval = math.nan if self.rectify_interval is None else self.rectify_interval
        log = np.empty((_LOG_ROWS, 4))
        plan = None if compiled is None else compiled.plan
        h_plan = plan if higher is None else higher.plan
        # a piece's contracted tables (chain.make_tables): made by its first call
        tables = (np.empty(0, dtype=np.complex128) if plan is None or h_plan is None else
                  np.empty(chain.tables_size(plan.ints, h_plan.ints, higher is not None),
                           dtype=np.complex128))
        made = False
        piece = 0
        while True:
            start = float(progress[0])
            while piece + 1 < len(schedule) and schedule[piece + 1][0] <= start:
                piece += 1
                made = False
            torque = schedule[piece][1]
            piece_end = schedule[piece + 1][0] if piece + 1 < len(schedule) else math.inf
            limit = min(piece_end, t_end)
            eps = axial = math.inf
            if plan is not None and h_plan is not None:
                done = chain.run(t, t_end, limit, interval, self.eps_max, MIN_NUTATION_RATIO,
                                 _EPS_SAMPLES, torque, plan.ints, plan.floats, plan.values,
                                 h_plan.ints, h_plan.floats, h_plan.values, higher is not None,
                                 tables, made, state, progress, paper,
                                 paper[:, :2] if estimate is None else estimate, companion,
                                 log)
                made = True
                segments.extend(SegmentReport(start=a, end=b, method="perturbation", eps=e,
                                              axial_spin_change=x)
                                for a, b, e, x in log[:done].tolist())
                self._check_segments(segments)
                status = int(progress[2])
                if status == chain.DONE:
                    return paper, segments, estimate
                if status != chain.INVALID:
                    continue
                eps, axial = float(progress[3]), float(progress[4])
            start, lower = float(progress[0]), int(progress[1])
            # numerical: rows [lower, upper) lie in [start, limit) (the last: [start, limit])
            final = limit >= t_end
            upper = n if final else int(np.searchsorted(t, limit, side="left"))
            rows = paper[lower:upper]
            local = np.append(t[lower:upper] - start, limit - start)
            sol = dop853.integrate_segment(
                frame.tensor, state[:3], state[3:7], torque, limit - start, local,
                max_steps=budget, probe=work.probe_of(limit - start, budget),
                inverse=frame.inverse)
            budget -= sol.steps
            rows[:, :3], rows[:, 3:7] = sol.omega[:-1], sol.quaternion[:-1]
            rows[:, 7] = state[7] + sol.rate_integral[:-1, 2]
            state[:3], state[3:7] = sol.omega[-1], sol.quaternion[-1]
            state[7] += float(sol.rate_integral[-1, 2])
            if estimate is not None:  # the reference adds ~rtol only; the companion restarts
                chain.numerical_segment(companion, state, estimate[lower:upper])
            segments.append(SegmentReport(start=start, end=limit, method="numerical", eps=eps,
                                          axial_spin_change=axial))
            self._check_segments(segments)
            progress[0], progress[1] = limit, upper
            if final:
                return paper, segments, estimate

    @staticmethod
    def _check_segments(segments: list[SegmentReport]) -> None:
        if len(segments) > work.MAX_SEGMENTS:
            raise work.SegmentBudgetExceeded(
                f"propagation needs more than {work.MAX_SEGMENTS} segments: horizon too "
                "long for the rectify_interval")

    def _higher(self, compiled: CompiledSolution | None) -> CompiledSolution | None:
        """The estimate's reference: two orders higher in rates (with no axial torque the
        odd orders of the rates vanish, eqs. (19)-(21), so one order up can be exactly the
        same), one order higher in attitude."""
        if compiled is None:
            return None
        bc = compiled.constants
        return compile_solution(bc.ix, bc.iy, bc.iz, compiled.rate_order + 2,
                                compiled.attitude_order + 1)

    def _numerical(self, entry: _Frame, w0: FloatArray, q0: FloatArray,
                   schedule: TorqueSchedule, t: FloatArray,
                   torques: FloatArray) -> PropagationResult:
        frame = entry.frame
        sol = dop853.integrate(frame.tensor, w0 @ frame.matrix, entry.to_paper @ q0, schedule,
                               t, max_steps=self.max_steps,
                               probe=work.probe_of(float(t[-1]), self.max_steps),
                               inverse=frame.inverse)
        spin = sol.omega[:, 2]
        transverse = np.hypot(sol.omega[:, 0], sol.omega[:, 1])
        positive = spin > 0.0
        ratio = np.full(len(t), math.inf)
        ratio[positive] = transverse[positive] / spin[positive]
        eps = float(np.max(ratio))
        paper = np.column_stack([sol.omega, sol.quaternion, sol.rate_integral[:, 2]])
        return self._result(entry, t, paper, np.array([s for s, _ in schedule]), torques,
                            [SegmentReport(0.0, float(t[-1]), "numerical", eps)], valid=True,
                            estimate=np.zeros((len(t), 2)) if self.error_estimate else None)

    def _result(
        self,
        entry: _Frame,
        t: FloatArray,
        paper: FloatArray,
        starts: FloatArray,
        torques: FloatArray,
        segments: list[SegmentReport],
        *,
        eps: float | None = None,
        valid: bool | None = None,
        estimate: FloatArray | None = None,
    ) -> PropagationResult:
        """The result from paper-frame states ``(N, 8)`` and the paper-frame schedule
        (``starts`` ``(P,)``, ``torques`` ``(P, 3)``)."""
        n = len(t)
        omega, q_body, acceleration = np.empty((n, 3)), np.empty((n, 4)), np.empty((n, 3))
        if not kernels.body_frame(paper, t, starts, torques, entry.packed, omega, q_body,
                                  acceleration):
            raise quat.QuaternionError("cannot normalise a zero or non-finite quaternion")
        methods = {s.method for s in segments}
        return PropagationResult(
            times=t,
            omega=omega,
            quaternion=q_body,
            eps=max(s.eps for s in segments) if eps is None else eps,
            valid=(methods == {"perturbation"}) if valid is None else valid,
            method_used=methods.pop() if len(methods) == 1 else "mixed",
            spin_axis=entry.spin_axis_body,
            spin_rate=paper[:, 2],
            spin_angle=paper[:, 7],
            angular_acceleration=acceleration,
            segments=tuple(segments),
            rate_error_estimate=None if estimate is None else estimate[:, 0],
            attitude_error_estimate=None if estimate is None else estimate[:, 1],
        )

_new_object = object.__new__
_FLOAT64 = np.dtype(np.float64)
# ndarray.flags bits: C-contiguous, aligned and writeable (as the compiled kernels take them)
_KERNEL_LAYOUT = 0x0001 | 0x0100 | 0x0400


def _plain_arrays(omega0: object, q0: object, torque: object, times: object
                  ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray] | None:
    """The four arguments if they are arrays the one-call kernel takes as they are
    (float64, shapes (3,), (4,), (3,) and (N,), C-contiguous, aligned and writeable); a
    schedule of one entry from t <= 0 is its torque (as :func:`normalize_schedule` has
    it: the torque in effect from 0 on)."""
    if type(torque) is list and len(torque) == 1:
        entry = torque[0]
        if (type(entry) is tuple and len(entry) == 2 and type(entry[0]) in (float, int)
                and -math.inf < entry[0] <= 0.0):
            torque = entry[1]
    if (type(omega0) is type(q0) is type(torque) is type(times) is np.ndarray
            and omega0.dtype is q0.dtype is torque.dtype is times.dtype is _FLOAT64
            and (omega0.shape, q0.shape, torque.shape) == ((3,), (4,), (3,))
            and times.ndim == 1
            and (omega0.flags.num & q0.flags.num & torque.flags.num & times.flags.num
                 & _KERNEL_LAYOUT) == _KERNEL_LAYOUT):
        return omega0, q0, torque, times
    return None


def propagate(
    inertia: ArrayLike,
    omega0: ArrayLike,
    q0: ArrayLike,
    torque: ArrayLike | Sequence[tuple[float, ArrayLike]],
    times: ArrayLike,
    *,
    method: Method = DEFAULT_SETTINGS.method,
    rate_order: int = DEFAULT_SETTINGS.rate_order,
    attitude_order: int = DEFAULT_SETTINGS.attitude_order,
    rectify_interval: float | None = DEFAULT_SETTINGS.rectify_interval,
    spin_axis: str | None = DEFAULT_SETTINGS.spin_axis,
    eps_max: float = DEFAULT_SETTINGS.eps_max,
    omega0_covariance: ArrayLike | None = None,
    q0_covariance: ArrayLike | None = None,
    inertia_stddev: ArrayLike | float | None = None,
    torque_stddev: tuple[float, float] | None = None,
) -> PropagationResult:
    """Predict rates and attitude of a rigid body under body-fixed torque.

    ``inertia``: 3 principal moments or a 3x3 tensor (kg m^2) in the body frame.
    ``omega0``: body rates (rad/s) and ``q0``: attitude (x, y, z, w) at the epoch.
    ``torque``: a 3-vector (N m, body frame) or ``[(t_start, (Tx, Ty, Tz)), ...]``,
    zero before the first ``t_start``. ``times``: seconds after the epoch, >= 0,
    non-decreasing. ``method="numerical"`` integrates Euler's equations (compiled DOP853)
    instead. ``rectify_interval``: restart the solution from its own state this often
    (``None``: one nutation period; ``math.inf``: never). ``spin_axis``: ``None``/
    ``"auto"`` (largest rate component) or ``"x"``/``"y"``/``"z"``. Segments with
    ``eps > eps_max`` fall back to the numerical propagator.

    Forecast uncertainty (all ``None``: none computed): ``omega0_covariance`` 3x3
    rad^2/s^2 (body frame), ``q0_covariance`` 3x3 rad^2 of ``dtheta`` with
    ``q_true = q0 (x) Exp(dtheta)`` (body frame), ``inertia_stddev`` three kg m^2 (one
    per principal moment) or one relative 1-sigma, ``torque_stddev`` ``(magnitude,
    direction)`` (relative, rad; per schedule entry). They give the result's
    ``rate_covariance``, ``attitude_covariance`` and ``covariance_valid``
    (:mod:`attitude_predictor.core.covariance`).

    Raises ``ValueError`` (and its subclasses ``InertiaError``, ``QuaternionError``,
    ``IntermediateAxisSpinError``, ``UncertaintyError``) for bad input,
    ``StepBudgetExceeded`` if the numerical propagator runs away.
    """
    # a repeat call: the propagator of these very arguments (their types in the key, so
    # that an argument the settings would refuse never meets one they accepted)
    arguments = (method, rate_order, attitude_order, rectify_interval, spin_axis, eps_max)
    types = tuple(map(type, arguments))
    propagator: Propagator | None = None
    last = _LAST_CALL[0]
    if last is not None and inertia is last[0] and arguments == last[1] and types == last[2]:
        propagator = last[3]  # the very tuple of numbers of the last call: the same inertia
    else:
        try:
            tensor = np.asarray(inertia, dtype=np.float64)
            found = (tensor.shape, tensor.tobytes(), arguments, types)
            propagator = _REPEATS.get(found)
            key: tuple[object, ...] | None = found
        except (TypeError, ValueError):
            key = None
        if propagator is None:
            propagator = _propagator(inertia, PropagationSettings(
                method=method, rate_order=rate_order, attitude_order=attitude_order,
                rectify_interval=rectify_interval, spin_axis=spin_axis, eps_max=eps_max))
            if key is not None:
                with _PROPAGATORS_LOCK:
                    _REPEATS[key] = propagator
                    while len(_REPEATS) > _PROPAGATORS_KEPT:
                        del _REPEATS[next(iter(_REPEATS))]
        if isinstance(inertia, tuple) and all(type(v) in (float, int) for v in inertia):
            _LAST_CALL[0] = (inertia, arguments, types, propagator)
    result = propagator.propagate(omega0, q0, torque, times)
    if (omega0_covariance is None and q0_covariance is None and inertia_stddev is None
            and torque_stddev is None):
        return result
    from attitude_predictor.core import covariance

    # (the result is this call's own: its covariances are filled in, not copied)
    covariance._fill(result, inertia=inertia, omega0=omega0, q0=q0, torque=torque,
                     settings=propagator.settings, omega0_covariance=omega0_covariance,
                     q0_covariance=q0_covariance, inertia_stddev=inertia_stddev,
                     torque_stddev=torque_stddev)
    return result


# propagate()'s repeat calls: the raw arguments -> the propagator (first in, first out)
_REPEATS: dict[tuple[object, ...], Propagator] = {}
# the last call's inertia when it was a tuple of numbers (immutable), its settings
# arguments and their types, and its propagator
_LAST_CALL: list[tuple[tuple[float, ...], tuple[object, ...], tuple[type, ...],
                       Propagator] | None] = [None]
_PROPAGATORS: OrderedDict[tuple[object, ...], Propagator] = OrderedDict()
_PROPAGATORS_KEPT = 32
_PROPAGATORS_LOCK = threading.Lock()


def _propagator(inertia: ArrayLike,
                given: PropagationSettings | dict[str, Any]) -> Propagator:
    """A :class:`Propagator` for these arguments: the last few are kept (building one,
    and its frames, costs more than a propagation). ``given``: the settings, or some of
    them by name (the rest :data:`DEFAULT_SETTINGS`); validated before the look-up, and
    keyed by the inertia's value and the normalised settings."""
    settings = (given if isinstance(given, PropagationSettings)
                else PropagationSettings(**{**DEFAULT_SETTINGS.as_kwargs(), **given}))
    try:
        tensor = np.asarray(inertia, dtype=np.float64)
        key: tuple[object, ...] | None = (tensor.shape, tensor.tobytes(), settings)
        hash(key)
    except (TypeError, ValueError):
        key = None  # the constructor says what is wrong
    if key is not None:
        with _PROPAGATORS_LOCK:
            if key in _PROPAGATORS:
                _PROPAGATORS.move_to_end(key)
                return _PROPAGATORS[key]
    propagator = Propagator(inertia, settings=settings)
    if key is not None:
        with _PROPAGATORS_LOCK:
            _PROPAGATORS[key] = propagator
            while len(_PROPAGATORS) > _PROPAGATORS_KEPT:
                _PROPAGATORS.popitem(last=False)
    return propagator
