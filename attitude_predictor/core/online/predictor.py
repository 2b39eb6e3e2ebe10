"""The on-line predictor: rectification at measurement stamps, torque schedule, forecasts.

:class:`OnlinePredictor` is what ``predictor_node`` and the offline bag replay share. It
is a small facade over one module per job: :mod:`.intake` (records, value and stamp
rules, time-jump confirmation), :mod:`.schedule` (torque schedule, late commands, late
joiners, the history), :mod:`.update` (the measurement updates), :mod:`.order` (orders
and interval of a forecast, its work bound), :mod:`.engine` (running propagations),
:mod:`.monitor` (counters), :mod:`.forecast` (forecast records, throttle). Both callers
hand it records (:class:`~.intake.ImuMeasurement`, :class:`~.intake.TorqueCommand`) and
the same "now" in integer ns (the node clock, or the bag's record time in replay).

Stamp rules for a measurement (integer ns): beyond ``now + future_tolerance``:
``future_stamp``; equal to the last accepted one: ``duplicate_stamp``; older by at most
``time_jump_threshold``: ``out_of_order``; older by more: a time jump, a reset once
confirmed (:class:`~.intake.JumpGuard`), ``unconfirmed_jump`` until then. A command
older than ``now - max_command_latency`` is ``stale_command`` (unless a late joiner in
effect now, :mod:`.schedule`); a not-stale command older than the last measurement by
more than ``time_jump_threshold`` is a jump too.

**Gaps**: a measurement later than the last epoch by more than
``max_propagation_segments`` segments (:mod:`.engine`) is not propagated across the gap
(``resets.gap``): the attitude is taken from the measurement when it carries one;
otherwise :attr:`OnlinePredictor.attitude_known` is false (states and forecasts carry
``attitude_known=False``; the node withholds what needs the attitude) until a
measurement carries an orientation. The rates are rectified and forecast throughout. A
gap within the bound (a dropout of seconds) is bridged.

Bad values and the other rejection reasons: :mod:`.intake`; a propagation that raised
or returned non-finite numbers is ``propagation_failed`` (the last good state is kept).
Memory is bounded: the history keeps what a late command can reach, the schedule at most
``max_commands`` commands.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core.online import intake
from attitude_predictor.core.online.config import PredictorConfig, forecast_times
from attitude_predictor.core.online.engine import Engine
from attitude_predictor.core.online.forecast import (
    Forecast,
    State,
    Throttle,
)
from attitude_predictor.core.online.forecaster import (
    Forecaster,
    ForecastRequest,
    build_forecast,
    state_at,
    states_at,
)
from attitude_predictor.core.online.intake import (
    IMU,
    TORQUE,
    ImuMeasurement,
    JumpGuard,
    Outcome,
    Rejection,
    TorqueCommand,
)
from attitude_predictor.core.online.monitor import RESET_GAP, RESET_TIME_JUMP, Counters, Monitor
from attitude_predictor.core.online.order import OrderChooser
from attitude_predictor.core.online.schedule import History, TorqueSchedule
from attitude_predictor.core.online.update import (
    MeasurementRefused,
    Rectification,
    make_update,
)
from attitude_predictor.core.propagation import PropagationResult
from attitude_predictor.core.records import replaced

__all__ = ["ForecastRequest", "Forecaster", "MeasurementStatus", "OnlinePredictor",
           "Outcome", "build_forecast", "state_at", "states_at"]

FloatArray = NDArray[np.float64]
MeasurementStatus = Literal["none", "ok", "stale", "lost"]


class OnlinePredictor:
    """Rectify at measurement stamps, keep the torque schedule, forecast (module doc).

    Stamps and ``now_ns`` are integer ns on the stamps' clock; rates rad/s, torques N m,
    quaternions (x, y, z, w). The ``add_*`` methods never raise for bad message content;
    they return an :class:`Outcome`. ``now_ns`` must be an integer (``ValueError``
    otherwise: a caller bug, not bad input).
    """

    def __init__(self, config: PredictorConfig) -> None:
        self._monitor = Monitor()
        self._history = History(self._monitor)
        self._schedule = TorqueSchedule()
        self._guard = JumpGuard()
        self._throttle = Throttle()
        self._last_now_ns: int | None = None  # now at the last accepted message
        self._forecast_cache: Forecast | None = None
        self._state_cache: State | None = None
        self._build(config)

    # --- configuration ---------------------------------------------------------------------

    @property
    def config(self) -> PredictorConfig:
        return self._config

    def reconfigure(self, config: PredictorConfig) -> bool:
        """Switch to ``config``; returns True if the state was re-initialised.

        A change of any physics parameter (inertia, spin axis, method, orders,
        rectify interval, eps_max, initial attitude, imu_to_body) re-initialises the
        state: measurements are forgotten (the next one starts over), torque commands,
        planned ones included, and counters are kept. Other changes apply to the current
        state.
        """
        physics_changed = config.physics_key() != self._config.physics_key()
        self._build(config)
        if physics_changed:
            self._monitor.reinitialisations += 1
            self._clear(keep_commands=True)
        return physics_changed

    def reset(self) -> None:
        """Forget every measurement and command and the IMU spacing (counters are kept)."""
        self._clear()
        self._monitor.forget_spacing()

    def warm_up(self) -> None:
        """Compile the solution for every principal axis now (touches no state), and load
        every compiled kernel a measurement, a forecast and a published state use (numba
        loads a cached kernel at its first call, 10-20 ms each, measured): a scratch
        predictor of the same configuration takes two measurements, forecasts and
        predicts a state, at each principal axis until one succeeds."""
        self._engine.warm_up()
        body = self._engine.propagator.body
        cfg = self._config
        rate = min(1.0, 0.5 * cfg.max_abs_rate, cfg.spin_rate_max)
        rate = max(rate, cfg.spin_rate_min)
        epoch = 10**18
        for i in np.argsort(-np.asarray(body.moments)).tolist():  # major axis first
            scratch = OnlinePredictor(cfg)
            omega = tuple(float(v) for v in rate * body.axes[:, i])
            try:
                outcomes = [scratch.add_imu(ImuMeasurement(
                    stamp_ns=epoch + k * 10**7, frame_id=cfg.body_frame_id, rates=omega,
                    orientation_known=False), now_ns=epoch + k * 10**7) for k in range(2)]
                if all(o.accepted for o in outcomes) and scratch.forecast() is not None:
                    scratch.state_at_ns(epoch + 2 * 10**7)
                    return
            except Exception:  # best effort: the first real forecast loads what is left
                continue

    def _build(self, config: PredictorConfig) -> None:
        self._config = config
        self._engine = Engine(config, self._monitor)
        self._orders = OrderChooser(self._engine)
        self._update = make_update(config, self._predict)
        self._step_propagator = (self._engine.plain if config.rectification == "reset"
                                 else self._engine.propagator)
        self._times = forecast_times(config)
        self._min_moment = float(np.min(self._engine.propagator.body.moments))
        self._invalidate()

    def _clear(self, *, keep_commands: bool = False) -> None:
        self._history.clear()
        if not keep_commands:
            self._schedule.clear()
        self._guard.clear()
        self._throttle.last_ns = None
        self._invalidate()

    def _invalidate(self) -> None:
        self._request: ForecastRequest | None = None
        self._forecast_cache = None
        self._state_cache = None
        self._orders.invalidate()

    # --- inputs ----------------------------------------------------------------------------

    def add_imu(self, measurement: ImuMeasurement, *, now_ns: int) -> Outcome:
        """One IMU measurement (see :class:`~.intake.ImuMeasurement` and the module doc)."""
        now_ns = intake.check_now(now_ns)
        cfg, m = self._config, measurement
        tolerance_ns = intake.seconds_to_ns(cfg.future_tolerance)
        stamp = m.stamp_ns
        # (a message in another frame may be another sensor: not part of this stream; one
        # ahead of now by less than a time jump arrived, rejected or not: a clock behind)
        if (intake.in_imu_stream(m, cfg) and isinstance(stamp, int)
                and abs(stamp) < 2**63
                and stamp <= now_ns + intake.seconds_to_ns(cfg.time_jump_threshold)):
            self._monitor.track_spacing(stamp, stale_warn_after=cfg.stale_warn_after)
        checked = intake.check_imu(m, cfg)
        if isinstance(checked, Rejection):
            return self._reject(IMU, checked)
        stamp = checked.stamp_ns
        if stamp > now_ns + tolerance_ns:
            return self._reject(IMU, Rejection(intake.FUTURE_STAMP,
                                               f"{(stamp - now_ns) / 1e9:g} s ahead of now"))
        previous = self._history.last
        reset_reason, detail = None, ""
        if previous is not None:
            last = previous.stamp_ns
            if stamp == last:
                return self._reject(IMU, Rejection(intake.DUPLICATE_STAMP))
            if stamp < last - intake.seconds_to_ns(cfg.time_jump_threshold):
                jump = self._jump(IMU, stamp, now_ns, last)
                if jump is not None:
                    return jump
                reset_reason, previous = RESET_TIME_JUMP, None
                self._monitor.forget_spacing(stamp)  # the new stream starts here
            elif stamp < last:
                return self._reject(IMU, Rejection(
                    intake.OUT_OF_ORDER, f"{(last - stamp) / 1e9:g} s before the last"))
            else:
                self._guard.clear()  # a message in the current time base
                gap = (stamp - last) / 1e9
                if not self._engine.within(previous.omega, gap, cfg.max_propagation_segments):
                    segments = self._engine.segments(previous.omega, gap)
                    reset_reason, previous = RESET_GAP, None
                    self._monitor.resets[RESET_GAP] += 1
                    self._clear(keep_commands=True)
                    detail = (f"{gap:g} s after the last measurement ({segments:.3g} segments, "
                              f"more than max_propagation_segments "
                              f"{cfg.max_propagation_segments}): not bridged, "
                              + ("attitude from the measurement" if checked.orientation
                                 is not None else "attitude unknown until a measurement "
                                 "carries an orientation"))
        try:
            entry = self._update.update(stamp, checked.omega, checked.orientation, previous,
                                        rate_noise=checked.rate_noise,
                                        attitude_noise=checked.attitude_noise,
                                        rate_covariance=checked.rate_covariance,
                                        attitude_covariance=checked.attitude_covariance)
        except MeasurementRefused as refused:  # (the filter's gate): the state is kept
            return self._reject(IMU, Rejection(refused.reason, refused.detail))
        if entry is None:
            return self._reject(IMU, Rejection(intake.PROPAGATION_FAILED,
                                               self._monitor.last_failure or ""))
        if reset_reason == RESET_GAP and checked.orientation is None:
            entry = dataclasses.replace(entry, attitude_known=False)
        entry = _with_covariances(entry, previous, checked.rate_covariance,
                                  checked.attitude_covariance, cfg)
        self._history.append(entry, cfg, self._schedule)
        self._invalidate()
        self._accept(IMU, now_ns)
        if checked.renormalized:
            self._monitor.renormalized += 1
        due = self._throttle.due(stamp, cfg.forecast_rate)
        if due:
            self._throttle.last_ns = stamp
        return Outcome(accepted=True, renormalized=checked.renormalized,
                       reset=reset_reason is not None, forecast_due=due, changed=True,
                       detail=detail, reset_reason=reset_reason)

    def add_torque_command(self, command: TorqueCommand, *, now_ns: int) -> Outcome:
        """A commanded body torque (N m) holding from its stamp until the next command."""
        now_ns = intake.check_now(now_ns)
        cfg = self._config
        checked = intake.check_command(command, cfg, self._min_moment)
        if isinstance(checked, Rejection):
            return self._reject(TORQUE, checked)
        stamp, torque = checked.stamp_ns, checked.torque
        if stamp > now_ns + intake.seconds_to_ns(cfg.max_command_lead):
            return self._reject(TORQUE, Rejection(
                intake.FUTURE_STAMP, f"{(stamp - now_ns) / 1e9:g} s ahead of now"))
        joiner = self._schedule.late_joiner(stamp, now_ns, command.late_joiner, cfg)
        if joiner is None:
            return self._reject(TORQUE, Rejection(
                intake.STALE_COMMAND, f"{(now_ns - stamp) / 1e9:g} s old"))
        reset_reason = None
        last = self._history.last
        threshold = intake.seconds_to_ns(cfg.time_jump_threshold)
        if not joiner and last is not None and stamp < last.stamp_ns - threshold:
            jump = self._jump(TORQUE, stamp, now_ns, last.stamp_ns)
            if jump is not None:
                return jump
            reset_reason = RESET_TIME_JUMP
        kept = self._schedule.find(stamp)
        if kept is not None and np.array_equal(kept, torque):
            self._monitor.duplicates[TORQUE] += 1
            return Outcome(accepted=True, reset=reset_reason is not None,
                           reset_reason=reset_reason, duplicate=True)
        if kept is None:
            if len(self._schedule) >= cfg.max_commands:
                self._history.prune(cfg, self._schedule)
            full = self._schedule.full(stamp, cfg)
            if full is not None:
                return self._reject(TORQUE, Rejection(intake.QUEUE_FULL, full))
        self._schedule.put(stamp, torque)
        repropagated = 0 if joiner else self._history.repropagate_after(
            stamp, budget=cfg.max_propagation_segments,
            weighted=cfg.rectification != "reset", redo=self._redo)
        self._invalidate()
        self._accept(TORQUE, now_ns)
        return Outcome(accepted=True, reset=reset_reason is not None, repropagated=repropagated,
                       changed=True, reset_reason=reset_reason)

    # --- outputs ---------------------------------------------------------------------------

    @property
    def epoch(self) -> float | None:
        """Stamp of the last rectification, s (None before the first measurement)."""
        last = self._history.last
        return None if last is None else last.stamp_ns / 1e9

    @property
    def epoch_ns(self) -> int | None:
        """Stamp of the last rectification, integer ns (None before the first)."""
        last = self._history.last
        return None if last is None else last.stamp_ns

    @property
    def attitude_known(self) -> bool:
        """False after a gap too long to bridge until a measurement carries an orientation
        (and before the first measurement)."""
        last = self._history.last
        return last is not None and last.attitude_known

    def epoch_state(self) -> State | None:
        """The rectified state at :attr:`epoch`."""
        last = self._history.last
        return None if last is None else self.state_at_ns(last.stamp_ns)

    def forecast_due(self, stamp_ns: int) -> bool:
        """Whether a forecast at ``stamp_ns`` respects ``forecast_rate`` (stamp time)."""
        return self._throttle.due(stamp_ns, self._config.forecast_rate)

    def forecast(self) -> Forecast | None:
        """The forecast from the last rectification; None before any, or if it failed."""
        if self._forecast_cache is None:
            request = self.forecast_request()
            if request is None:
                return None
            self._forecast_cache = build_forecast(request, self._engine, self._orders)
        return self._forecast_cache

    def forecaster(self, *, horizon_covariance_only: bool = False) -> Forecaster:
        """A :class:`Forecaster` for this predictor's requests (its counters shared;
        ``horizon_covariance_only``: see :class:`Forecaster`)."""
        return Forecaster(self._monitor, horizon_covariance_only=horizon_covariance_only)

    def forecast_request(self) -> ForecastRequest | None:
        """What the forecast from the last rectification needs, fixed now (None before
        any measurement): :class:`Forecaster` computes the same forecast as
        :meth:`forecast` from it, in another thread if need be, while this predictor
        takes further measurements."""
        last = self._history.last
        if last is None:
            return None
        if self._request is None:  # the same object until the state changes
            self._request = ForecastRequest(last=last, schedule=self._relative(last.stamp_ns),
                                            times=self._times, config=self._config)
        return self._request

    @property
    def automatic_orders(self) -> bool:
        """Whether forecasts choose their orders (a tolerance is set, method perturbation)."""
        return self._orders.automatic

    def state_at(self, t: float) -> State | None:
        """The prediction at absolute time ``t`` s (see :meth:`state_at_ns`)."""
        if not (isinstance(t, (int, float)) and math.isfinite(t) and abs(t) < 1e12):
            return None
        return self.state_at_ns(intake.seconds_to_ns(float(t)))

    def state_at_ns(self, t_ns: int) -> State | None:
        """The prediction at ``t_ns`` (e.g. the node clock's now), integer ns.

        Defined from the last rectification up to ``forecast_horizon`` after it (a time
        up to ``future_tolerance`` before it gives the rectified state); None outside,
        before any measurement, or if the propagation failed.
        """
        cached = self._state_cache
        if cached is not None and cached.stamp_ns == t_ns:
            return cached
        request = self.forecast_request()
        if request is None:
            return None
        state = state_at(request, t_ns, self._engine, self._orders)
        if state is not None:
            self._state_cache = state
        return state

    def last_measurement_age(self, now: float) -> float | None:
        """``now`` (s) minus the last accepted IMU stamp (None before the first)."""
        last = self._history.last
        return None if last is None else now - last.stamp_ns / 1e9

    def measurement_status(self, now: float) -> MeasurementStatus:
        """none (no measurement yet), ok, stale (older than stale_warn_after), lost (error)."""
        age = self.last_measurement_age(now)
        if age is None:
            return "none"
        if age > self._config.stale_error_after:
            return "lost"
        if age > self._config.stale_warn_after:
            return "stale"
        return "ok"

    @property
    def imu_period(self) -> float | None:
        """Running median spacing of IMU stamps, s (None until enough are known)."""
        return self._monitor.imu_period

    def note_lost(self, count: int, *, source: str = IMU,
                  kind: Literal["qos", "sequence"] = "qos") -> None:
        """Add ``count`` messages of input ``source`` that never arrived (``kind`` "qos":
        middleware message-lost events; "sequence": publisher sequence-number jumps)."""
        self._monitor.note_lost(count, source=source, kind=kind)

    def counters(self) -> Counters:
        """A snapshot of the counters."""
        return self._monitor.snapshot()

    @property
    def propagation_failure_count(self) -> int:
        """``counters().propagation_failures`` without the snapshot (per-message checks)."""
        return self._monitor.propagation_failures

    @property
    def last_failure(self) -> str | None:
        return self._monitor.last_failure

    @property
    def history_length(self) -> int:
        return len(self._history)

    @property
    def command_count(self) -> int:
        return len(self._schedule)

    def torque_at(self, t: float) -> FloatArray:
        """The commanded torque in effect at absolute time ``t`` s (zero before any)."""
        return self._schedule.torque_at(intake.seconds_to_ns(t)).copy()

    # --- internals -------------------------------------------------------------------------

    def _reject(self, name: str, rejection: Rejection) -> Outcome:
        self._monitor.reject(name, rejection.reason)
        return Outcome(accepted=False, reason=rejection.reason, detail=rejection.detail)

    def _accept(self, name: str, now_ns: int) -> None:
        self._monitor.accepted[name] += 1
        self._last_now_ns = now_ns

    def _jump(self, name: str, stamp_ns: int, now_ns: int, last_ns: int) -> Outcome | None:
        """A stamp jumped back: None when confirmed (the predictor was reset), else the
        ``unconfirmed_jump`` rejection."""
        if not self._guard.confirm(stamp_ns, now_ns, last_now_ns=self._last_now_ns,
                                   config=self._config):
            return self._reject(name, Rejection(intake.UNCONFIRMED_JUMP, (
                f"{(last_ns - stamp_ns) / 1e9:g} s before the last measurement, "
                f"{self._guard.pending} of {self._config.jump_confirmations} messages "
                "in the new time base")))
        self._monitor.resets[RESET_TIME_JUMP] += 1
        self._clear()
        self._monitor.forget_spacing()
        return None

    def _relative(self, epoch_ns: int) -> list[tuple[float, FloatArray]]:
        return self._schedule.relative(epoch_ns, float(self._times[-1]))

    def _predict(self, previous: Rectification, stamp_ns: int) -> PropagationResult | None:
        dt = (stamp_ns - previous.stamp_ns) / 1e9
        # reset uses only the predicted attitude: no truncation-error estimate (half the work)
        return self._engine.propagate(previous.omega, previous.q,
                                      self._schedule.relative(previous.stamp_ns, dt),
                                      np.array([dt]), propagator=self._step_propagator)

    def _redo(self, entry: Rectification, previous: Rectification) -> Rectification | None:
        try:
            redone = self._update.update(entry.stamp_ns, entry.measured_omega,
                                         entry.measured_q, previous,
                                         rate_noise=entry.rate_noise,
                                         attitude_noise=entry.attitude_noise,
                                         rate_covariance=entry.measured_rate_covariance,
                                         attitude_covariance=entry.measured_attitude_covariance)
        except MeasurementRefused:  # refused now: keep the entry as it was
            return None
        return None if redone is None else _with_covariances(
            redone, previous, entry.measured_rate_covariance,
            entry.measured_attitude_covariance, self._config)


def _with_covariances(entry: Rectification, previous: Rectification | None,
                      rate: FloatArray | None, attitude: FloatArray | None,
                      config: PredictorConfig) -> Rectification:
    """``entry`` with the state's covariances (the forecast's initial uncertainty):
    ``filter``: the blocks of its error-state covariance; ``weighted``: the update's
    variances; ``reset``: the measurement's rates, and the
    measurement's attitude where it gave one, else the previous state's attitude
    covariance grown by its rate covariance times the step squared (first order), and
    ``attitude_measurement_stddev`` squared for an attitude that is ``initial_attitude``."""
    if entry.covariance is not None:  # filter: the blocks of its error-state covariance
        rate_cov, att_cov = entry.covariance[:3, :3], entry.covariance[3:6, 3:6]
    elif entry.rate_variance is not None:  # weighted
        rate_cov = np.diag(entry.rate_variance)
        att_cov = (entry.attitude_variance * np.eye(3) if entry.attitude_variance > 0.0
                   else _attitude_floor(config))
    else:
        rate_cov = rate if rate is not None else np.diag(entry.rate_noise)
        if entry.measured_q is not None and attitude is not None:
            att_cov = attitude
        elif (previous is not None and previous.attitude_covariance is not None
              and previous.rate_covariance is not None):
            dt = (entry.stamp_ns - previous.stamp_ns) / 1e9
            att_cov = previous.attitude_covariance + previous.rate_covariance * dt * dt
        else:
            att_cov = _attitude_floor(config)
    return replaced(entry, rate_covariance=rate_cov, attitude_covariance=att_cov,
                    measured_rate_covariance=rate, measured_attitude_covariance=attitude)


def _attitude_floor(config: PredictorConfig) -> FloatArray:
    """``attitude_measurement_stddev`` squared on the diagonal, rad^2."""
    return np.asarray(config.attitude_measurement_stddev ** 2 * np.eye(3), dtype=np.float64)
