"""The on-line predictor: rectification at measurement stamps, torque schedule, forecasts.

One class, :class:`OnlinePredictor`, holds everything ``predictor_node`` and the offline
bag replay share: the stamp rules, the rejection reasons, the torque schedule with its
planned (future) commands, the bounded history that lets a late command re-propagate,
and the forecast. Neither caller holds physics of its own; both feed it the same plain
values (float seconds, tuples) and the same "now" (the node clock, or the bag's record
time in replay), so both publish the same forecasts.

Semantics (issue 3, issue 6):

* **IMU** (:meth:`OnlinePredictor.add_imu`): each accepted measurement rectifies the
  solution at its stamp: the rates are the measured ones; the attitude is the
  measured orientation when it is provided and ``use_orientation`` is true, otherwise
  the prediction from the previous rectification (the first one starts from
  ``initial_attitude``).
* **Torque** (:meth:`OnlinePredictor.add_torque_command`): a command holds from its
  stamp until the next one (zero before the first). A future stamp is a planned
  manoeuvre, kept and used by every forecast that reaches it (up to
  ``max_command_lead`` ahead of now). A stamp in the past by up to
  ``max_command_latency`` rewinds to the latest kept rectification at or before it and
  re-applies the later measurements (only those whose attitude was continued from
  the prediction change). An identical repeat (same stamp, same torque) changes
  nothing; a different torque at an existing stamp replaces it.
* **Stamp rules**: an IMU stamp beyond ``now + future_tolerance`` is ``future_stamp``;
  equal to the last accepted one ``duplicate_stamp``; older by at most
  ``time_jump_threshold`` ``out_of_order``; older by more: the predictor resets (a bag
  loop, a restarted simulator; counted in ``resets``) and takes the message as its
  first. A command older than ``now - max_command_latency`` is ``stale_command``; a
  not-stale command older than the last measurement by more than
  ``time_jump_threshold`` also resets (the clock went back). An IMU stamp more than
  ``forecast_horizon`` after the last accepted one starts the solution over too
  (counted in ``resets``; torque commands are kept): the prediction ends at the
  horizon (:meth:`OnlinePredictor.state_at`), and continuing the attitude across the
  gap would cost time in proportion to it (a stamp jumping from boot time to epoch
  time: hours of propagation for one message).
* **Bad values**: non-finite numbers in any field used, or values that are not numbers
  at all (a string, a wrong length: ``non_finite``), rates above
  ``max_abs_rate`` rad/s or torques above ``max_abs_torque`` N m in any component
  (``absurd_magnitude``), an orientation with norm below :data:`ZERO_QUATERNION_NORM`
  (``zero_quaternion``; a non-unit, non-zero one is renormalised and flagged), a frame
  other than the body frame, or not a string (``wrong_frame``; empty counts as the
  body frame; an IMU in ``imu_frame_id`` is rotated by ``imu_to_body``), too many kept
  commands
  (``queue_full``), a propagation that raised or returned non-finite numbers
  (``propagation_failed``: the last good state is kept).
* **Losses**: messages that never arrived, counted three ways that overlap (each sees
  the same missing messages its own way), so ``lost`` is the largest of them:

  - ``lost_gaps`` (IMU, here): the running median of the spacing of IMU stamps (the
    last :data:`PERIOD_WINDOW` intervals between successive in-order stamps in the
    body or IMU frame, accepted or rejected for their values: those arrived). Once
    :data:`PERIOD_MIN_INTERVALS` intervals are known, an interval longer than
    :data:`GAP_FACTOR` times the median counts ``round(interval / median) - 1`` (at
    least 1) messages lost, unless it is longer than ``stale_warn_after``: that is a
    dropout (``dropouts``, one per pause, reported by the staleness status), not a
    loss. A time jump (reset) forgets the spacing (a restarted sender may run at
    another rate). The median is the spacing of what arrives: a receiver so far
    behind that it never takes two consecutive messages undercounts;
  - ``lost_sequence``: jumps in the publisher's sequence numbers (the node's message
    info; exact while one publisher sends), given with :meth:`OnlinePredictor.note_lost`;
  - ``lost_qos``: the middleware's message-lost events, given the same way.
* **Memory** is bounded: the history keeps what a late command can reach
  (``max_command_latency + future_tolerance`` behind the last stamp, at most
  ``history_limit`` rectifications), the schedule at most ``max_commands`` commands.

Times are float seconds on one clock (header stamps); forecasts are relative to their
epoch (the last rectification). Nothing here returns a non-finite number in a state.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
import statistics
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.propagation import Method, PropagationResult, Propagator
from attitude_predictor.core.rigid_body import (
    AXIS_NAMES,
    InertiaError,
    IntermediateAxisSpinError,
    RigidBody,
)
from attitude_predictor.core.series.perturbation import MAX_ATTITUDE_ORDER, MAX_RATE_ORDER

__all__ = [
    "ABSURD_MAGNITUDE",
    "ATTITUDE_PROCESS_NOISE",
    "AUTO_HALVINGS",
    "AUTO_ORDERS",
    "DUPLICATE_STAMP",
    "FUTURE_STAMP",
    "GAP_FACTOR",
    "IMU",
    "INPUTS",
    "MAX_FORECAST_POINTS",
    "NON_FINITE",
    "OUT_OF_ORDER",
    "PARAMETERS",
    "PERIOD_MIN_INTERVALS",
    "PERIOD_WINDOW",
    "PROPAGATION_FAILED",
    "QUEUE_FULL",
    "RATE_PROCESS_NOISE",
    "REASONS",
    "RECTIFICATIONS",
    "STALE_COMMAND",
    "TORQUE",
    "WRONG_FRAME",
    "ZERO_QUATERNION",
    "ZERO_QUATERNION_NORM",
    "Counters",
    "Forecast",
    "InputCounters",
    "MeasurementStatus",
    "OnlinePredictor",
    "Outcome",
    "ParameterSpec",
    "PredictorConfig",
    "State",
    "forecast_times",
]

FloatArray = NDArray[np.float64]

# --- rejection reasons: the same strings in /diagnostics (rejected.<reason>) and reports ---
NON_FINITE = "non_finite"
ZERO_QUATERNION = "zero_quaternion"
WRONG_FRAME = "wrong_frame"
FUTURE_STAMP = "future_stamp"
OUT_OF_ORDER = "out_of_order"
DUPLICATE_STAMP = "duplicate_stamp"
STALE_COMMAND = "stale_command"
ABSURD_MAGNITUDE = "absurd_magnitude"
QUEUE_FULL = "queue_full"
PROPAGATION_FAILED = "propagation_failed"
REASONS = (NON_FINITE, ZERO_QUATERNION, WRONG_FRAME, FUTURE_STAMP, OUT_OF_ORDER,
           DUPLICATE_STAMP, STALE_COMMAND, ABSURD_MAGNITUDE, QUEUE_FULL, PROPAGATION_FAILED)

# Input names (topic base names) for per-input counters.
IMU = "imu"
TORQUE = "torque_cmd"
INPUTS = (IMU, TORQUE)

# An orientation whose norm is below this is "zero" (no rotation can be recovered);
# above it, a norm off 1 by more than _UNIT_TOLERANCE is renormalised and flagged.
ZERO_QUATERNION_NORM = 1e-6
_UNIT_TOLERANCE = 1e-6
# initial_attitude / imu_to_body typed by hand (0.7071...) are accepted within this.
_PARAMETER_UNIT_TOLERANCE = 1e-3
MAX_FORECAST_POINTS = 100_001
# Stamp-gap loss counting: an IMU interval above GAP_FACTOR x the running median of the
# last PERIOD_WINDOW intervals is a gap (once PERIOD_MIN_INTERVALS are known). 1.5 sits
# halfway between one period (nothing lost) and two (one lost): jitter up to +-50 % of a
# period is not a loss.
GAP_FACTOR = 1.5
PERIOD_WINDOW = 32
PERIOD_MIN_INTERVALS = 8
# Relative slack when comparing a stamp spacing with the forecast period.
_THROTTLE_SLACK = 1e-9

# Measurement update (``rectification``): reset = the paper's restart from the
# measurement; weighted = a scalar Kalman update per rate component (and of the attitude's
# small-angle error), see the module doc.
RECTIFICATIONS = ("reset", "weighted")
# Default process noise of the weighted update: the random walk of what the model does
# not know (unmodelled torque, a slowly drifting gyro bias). 1e-5 rad/s/sqrt(s) lets the
# rates drift 1e-4 rad/s in 100 s; a 10 Hz gyro with 5e-4 rad/s noise is then averaged
# down to ~4e-5 rad/s (steady state P ~ sqrt(q^2 dt R)). A commanded torque is modelled
# (the schedule): it needs no process noise.
RATE_PROCESS_NOISE = 1.0e-5
ATTITUDE_PROCESS_NOISE = 1.0e-5
# Automatic order choice: (rate_order, attitude_order) tried lowest first; when none meets
# the tolerances, the highest is rectified every nutation period / 2, / 4, ... down to
# nutation period / 2**AUTO_HALVINGS (the floor).
AUTO_ORDERS = ((1, 1), (2, 1), (2, 2))
AUTO_HALVINGS = 4
_AUTO_CACHE = 64  # propagators kept for the automatic choice

MeasurementStatus = Literal["none", "ok", "stale", "lost"]
ParameterKind = Literal["float", "int", "bool", "str", "float_array"]


# --- configuration ---------------------------------------------------------------------------


def _meta(kind: ParameterKind, description: str, *, minimum: float | None = None,
          maximum: float | None = None, read_only: bool = False,
          physics: bool = False) -> dict[str, Any]:
    return {"kind": kind, "description": description, "minimum": minimum,
            "maximum": maximum, "read_only": read_only, "physics": physics}


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter as a ROS node declares it: name, kind, default, description, range.

    ``minimum``/``maximum`` are the inclusive outer bounds for a descriptor's range
    (``None``: unbounded); the exact rule (e.g. strictly positive) is checked by
    :class:`PredictorConfig` and stated in its error message.
    """

    name: str
    kind: ParameterKind
    default: Any
    description: str
    minimum: float | None
    maximum: float | None
    read_only: bool


@dataclass(frozen=True)
class PredictorConfig:
    """Every predictor parameter (the ROS parameters of ``predictor_node``), validated.

    Construction (also via :meth:`from_mapping` and :meth:`replace`) checks every
    field and raises ``ValueError`` whose message starts with the parameter name and
    states the rule, e.g. ``"forecast_step: must be > 0 s, got -1.0"``. Numbers are
    normalised (ints to floats, arrays to tuples, quaternions to unit norm).
    ``rectify_interval``: ``0`` means one nutation period of each segment, ``inf``
    never (a ROS double cannot be None).
    """

    inertia: tuple[float, ...] = field(default=(100.0, 150.0, 185.42), metadata=_meta(
        "float_array", "Inertia in the body frame, kg m^2: 3 principal moments or a "
        "row-major 3x3 tensor (9 numbers); positive definite, triangle inequality. "
        "Changing it re-initialises the predictor.", physics=True))
    spin_axis: str = field(default="auto", metadata=_meta(
        "str", "Principal spin axis: auto (largest rate component) or the body axis x, y "
        "or z (the principal axis closest to it).", physics=True))
    body_frame_id: str = field(default="base_link", metadata=_meta(
        "str", "Body frame: frame of torque commands and IMU rates (empty frame_id counts "
        "as this), child_frame_id of the odometry.", read_only=True))
    inertial_frame_id: str = field(default="inertial", metadata=_meta(
        "str", "Inertial frame the attitude rotates body vectors into (REP-105 defines "
        "none for space; this name is ours).", read_only=True))
    imu_frame_id: str = field(default="", metadata=_meta(
        "str", "Frame of a mounted IMU whose messages are rotated by imu_to_body; empty: "
        "the IMU publishes in the body frame.", read_only=True))
    initial_attitude: tuple[float, ...] = field(default=(0.0, 0.0, 0.0, 1.0), metadata=_meta(
        "float_array", "Attitude (x y z w) the prediction starts from when measurements "
        "carry no orientation.", physics=True))
    imu_to_body: tuple[float, ...] = field(default=(0.0, 0.0, 0.0, 1.0), metadata=_meta(
        "float_array", "Rotation (x y z w) from imu_frame_id to the body frame "
        "(v_body = q v_imu q*); needs imu_frame_id unless identity.", physics=True))
    method: str = field(default="perturbation", metadata=_meta(
        "str", "perturbation (van der Ha, numerical fallback outside validity) or "
        "numerical (DOP853 reference).", physics=True))
    rate_order: int = field(default=2, metadata=_meta(
        "int", f"Order of the rate series, 0..{MAX_RATE_ORDER}.", minimum=0,
        maximum=MAX_RATE_ORDER, physics=True))
    attitude_order: int = field(default=2, metadata=_meta(
        "int", f"Order of the Euler-parameter series, 0..{MAX_ATTITUDE_ORDER}.", minimum=0,
        maximum=MAX_ATTITUDE_ORDER, physics=True))
    rectify_interval: float = field(default=0.0, metadata=_meta(
        "float", "Restart the solution from its own state this often inside a forecast, s; "
        "0 = one nutation period, .inf = never.", minimum=0.0, maximum=math.inf,
        physics=True))
    eps_max: float = field(default=0.2, metadata=_meta(
        "float", "Validity limit on transverse/spin rate; beyond it a segment is "
        "integrated numerically.", minimum=0.0, maximum=math.inf, physics=True))
    forecast_horizon: float = field(default=10.0, metadata=_meta(
        "float", "Forecast length, s (> 0).", minimum=0.0, maximum=math.inf))
    forecast_step: float = field(default=0.1, metadata=_meta(
        "float", "Forecast point spacing, s (> 0, <= forecast_horizon, at most "
        f"{MAX_FORECAST_POINTS} points).", minimum=0.0, maximum=math.inf))
    forecast_rate: float = field(default=10.0, metadata=_meta(
        "float", "Most forecasts per second of header-stamp time; 0 = one per accepted "
        "measurement.", minimum=0.0, maximum=math.inf))
    publish_rate: float = field(default=50.0, metadata=_meta(
        "float", "Rate of ~/attitude and ~/odometry on the node clock, Hz (> 0).",
        minimum=0.0, maximum=math.inf))
    use_orientation: bool = field(default=True, metadata=_meta(
        "bool", "Rectify the attitude with the IMU orientation when it is provided "
        "(orientation_covariance[0] != -1)."))
    spin_rate_min: float = field(default=0.0, metadata=_meta(
        "float", "Lower end of the allowed spin rate, rad/s: the spin-rate status warns "
        "when the forecast leaves [spin_rate_min, spin_rate_max] (despin warning).",
        minimum=0.0, maximum=math.inf))
    spin_rate_max: float = field(default=math.inf, metadata=_meta(
        "float", "Upper end of the allowed spin rate, rad/s (> spin_rate_min; .inf = "
        "no upper limit).", minimum=0.0, maximum=math.inf))
    max_command_latency: float = field(default=0.5, metadata=_meta(
        "float", "A torque command stamped up to this long before now re-propagates from "
        "its stamp; older ones are rejected (stale_command), s.", minimum=0.0,
        maximum=math.inf))
    max_command_lead: float = field(default=3600.0, metadata=_meta(
        "float", "A planned torque command may be stamped up to this far ahead of now, s.",
        minimum=0.0, maximum=math.inf))
    future_tolerance: float = field(default=0.5, metadata=_meta(
        "float", "IMU stamps further ahead of now than this are rejected (future_stamp), s.",
        minimum=0.0, maximum=math.inf))
    time_jump_threshold: float = field(default=1.0, metadata=_meta(
        "float", "A stamp older than the last by more than this resets the predictor "
        "(bag loop, restarted simulator); less is out_of_order; s, >= "
        "max_command_latency + future_tolerance.", minimum=0.0, maximum=math.inf))
    max_abs_rate: float = field(default=100.0, metadata=_meta(
        "float", "Measured rate components above this are rejected (absurd_magnitude), "
        "rad/s.", minimum=0.0, maximum=math.inf))
    max_abs_torque: float = field(default=1.0e4, metadata=_meta(
        "float", "Torque components above this are rejected (absurd_magnitude), N m.",
        minimum=0.0, maximum=math.inf))
    stale_warn_after: float = field(default=1.0, metadata=_meta(
        "float", "Diagnostics WARN when the last measurement is older than this, s.",
        minimum=0.0, maximum=math.inf))
    stale_error_after: float = field(default=5.0, metadata=_meta(
        "float", "Diagnostics ERROR when the last measurement is older than this, s "
        "(>= stale_warn_after).", minimum=0.0, maximum=math.inf))
    history_limit: int = field(default=1000, metadata=_meta(
        "int", "Most rectifications kept for late commands.", minimum=1,
        maximum=1_000_000))
    max_commands: int = field(default=4096, metadata=_meta(
        "int", "Most torque commands kept (planned ones included); more are rejected "
        "(queue_full).", minimum=1, maximum=1_000_000))
    qos_depth: int = field(default=10, metadata=_meta(
        "int", "Depth of the imu subscription (sensor-data QoS) and of torque_cmd.",
        minimum=1, maximum=100_000, read_only=True))
    rectification: str = field(default="reset", metadata=_meta(
        "str", "Measurement update: reset (restart from the measurement, the paper's "
        "rectification) or weighted (per-component Kalman blend of the prediction and "
        "the measurement, see the module doc)."))
    rate_process_noise: float = field(default=RATE_PROCESS_NOISE, metadata=_meta(
        "float", "weighted: random-walk density of the rates the model misses "
        "(unmodelled torque), rad/s/sqrt(s), >= 0.", minimum=0.0, maximum=math.inf))
    rate_measurement_stddev: float = field(default=1.0e-3, metadata=_meta(
        "float", "weighted: gyro noise stddev used when angular_velocity_covariance is "
        "not provided (covariance[0] == -1 or all zero), rad/s, > 0.", minimum=0.0,
        maximum=math.inf))
    attitude_process_noise: float = field(default=ATTITUDE_PROCESS_NOISE, metadata=_meta(
        "float", "weighted: random-walk density of the attitude the model misses, "
        "rad/sqrt(s), >= 0.", minimum=0.0, maximum=math.inf))
    attitude_measurement_stddev: float = field(default=1.0e-2, metadata=_meta(
        "float", "weighted: orientation noise stddev used when orientation_covariance is "
        "all zero, rad, > 0.", minimum=0.0, maximum=math.inf))
    attitude_tolerance_rad: float = field(default=0.0, metadata=_meta(
        "float", "Automatic order choice: largest estimated attitude error of a forecast, "
        "rad; 0 = off (use rate_order, attitude_order, rectify_interval).", minimum=0.0,
        maximum=math.inf))
    rate_tolerance_rad_s: float = field(default=0.0, metadata=_meta(
        "float", "Automatic order choice: largest estimated rate error of a forecast, "
        "rad/s; 0 = off.", minimum=0.0, maximum=math.inf))

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            kind: ParameterKind = f.metadata["kind"]
            value = _coerce(f.name, kind, getattr(self, f.name))
            object.__setattr__(self, f.name, value)
        self._check()

    # --- construction helpers --------------------------------------------------------------

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any],
                     base: PredictorConfig | None = None) -> PredictorConfig:
        """A config from ``{parameter name: value}`` (a ROS parameter set, a YAML mapping).

        Names not given keep ``base``'s values (defaults when ``base`` is None); an
        unknown name raises ``ValueError``.
        """
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"{unknown[0]}: unknown parameter (known: {', '.join(sorted(known))})")
        start = base if base is not None else cls()
        return dataclasses.replace(start, **dict(values))

    def replace(self, **changes: Any) -> PredictorConfig:
        """A validated copy with ``changes``."""
        return PredictorConfig.from_mapping(changes, base=self)

    def as_parameters(self) -> dict[str, Any]:
        """``{name: value}`` with lists for arrays (YAML/JSON/ROS-friendly)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    @property
    def propagator_rectify_interval(self) -> float | None:
        """``rectify_interval`` as :class:`Propagator` takes it (None: nutation period)."""
        return None if self.rectify_interval == 0.0 else self.rectify_interval

    def physics_key(self) -> tuple[Any, ...]:
        """The fields whose change invalidates the predictor's state."""
        return tuple(getattr(self, f.name) for f in dataclasses.fields(self)
                     if f.metadata["physics"])

    def make_propagator(self, method: Method | None = None) -> Propagator:
        """The :class:`Propagator` for these settings (``method`` overrides)."""
        return Propagator(
            self.inertia, method=method or _method(self.method), rate_order=self.rate_order,
            attitude_order=self.attitude_order,
            rectify_interval=self.propagator_rectify_interval,
            spin_axis=self.spin_axis, eps_max=self.eps_max)

    # --- validation ------------------------------------------------------------------------

    def _check(self) -> None:
        try:
            body = RigidBody.from_inertia(self.inertia)
        except InertiaError as exc:
            raise ValueError(f"inertia: {exc}") from None
        if len(self.inertia) not in (3, 9):
            raise ValueError(f"inertia: must be 3 or 9 numbers, got {len(self.inertia)}")
        if self.spin_axis not in ("auto", *AXIS_NAMES):
            raise ValueError(f"spin_axis: must be auto, x, y or z, got {self.spin_axis!r}")
        if self.method not in ("perturbation", "numerical"):
            raise ValueError(f"method: must be perturbation or numerical, got {self.method!r}")
        if self.spin_axis != "auto" and self.method == "perturbation":
            frame = body.paper_frame(body.spin_index(np.zeros(3), self.spin_axis))
            if frame.spin_kind == "intermediate":
                raise ValueError(
                    f"spin_axis: {self.spin_axis} is the intermediate principal axis "
                    f"(moments {body.moments.tolist()} kg m^2): spin about it is unstable and "
                    "outside the perturbation theory; choose another axis or method numerical")
        for name in ("body_frame_id", "inertial_frame_id"):
            if not getattr(self, name):
                raise ValueError(f"{name}: must not be empty")
        if self.body_frame_id == self.inertial_frame_id:
            raise ValueError(f"inertial_frame_id: must differ from body_frame_id "
                             f"({self.body_frame_id!r})")
        if self.imu_frame_id in (self.body_frame_id, self.inertial_frame_id):
            raise ValueError(f"imu_frame_id: must differ from the body and inertial frames, "
                             f"got {self.imu_frame_id!r}")
        object.__setattr__(self, "initial_attitude", _unit_parameter(
            "initial_attitude", self.initial_attitude))
        object.__setattr__(self, "imu_to_body", _unit_parameter("imu_to_body", self.imu_to_body))
        if not self.imu_frame_id and quat.angle_between(quat.IDENTITY, self.imu_to_body) > 1e-12:
            raise ValueError("imu_to_body: a rotation other than identity needs imu_frame_id "
                             "(the frame of the IMU messages it applies to)")
        for name, top in (("rate_order", MAX_RATE_ORDER), ("attitude_order", MAX_ATTITUDE_ORDER)):
            value = getattr(self, name)
            if not 0 <= value <= top:
                raise ValueError(f"{name}: must be an integer 0..{top}, got {value}")
        if math.isnan(self.rectify_interval) or self.rectify_interval < 0.0:
            raise ValueError("rectify_interval: must be >= 0 s (0 = one nutation period, "
                             f".inf = never), got {self.rectify_interval}")
        _positive("eps_max", self.eps_max, "")
        _positive("forecast_horizon", self.forecast_horizon, " s")
        _positive("forecast_step", self.forecast_step, " s")
        if self.forecast_step > self.forecast_horizon:
            raise ValueError(f"forecast_step: must be <= forecast_horizon "
                             f"({self.forecast_horizon} s), got {self.forecast_step}")
        if self.forecast_horizon / self.forecast_step + 1 > MAX_FORECAST_POINTS:
            raise ValueError(f"forecast_step: gives more than {MAX_FORECAST_POINTS} points "
                             f"over forecast_horizon {self.forecast_horizon} s, "
                             f"got {self.forecast_step}")
        _non_negative("forecast_rate", self.forecast_rate, " Hz")
        _positive("publish_rate", self.publish_rate, " Hz")
        _non_negative("spin_rate_min", self.spin_rate_min, " rad/s")
        if math.isnan(self.spin_rate_max) or self.spin_rate_max <= self.spin_rate_min:
            raise ValueError(f"spin_rate_max: must be > spin_rate_min ({self.spin_rate_min} "
                             f"rad/s), got {self.spin_rate_max}")
        for name in ("max_command_latency", "max_command_lead", "future_tolerance"):
            _non_negative(name, getattr(self, name), " s")
        _positive("time_jump_threshold", self.time_jump_threshold, " s")
        if self.time_jump_threshold < self.max_command_latency + self.future_tolerance:
            raise ValueError(
                "time_jump_threshold: must be >= max_command_latency + future_tolerance "
                f"({self.max_command_latency + self.future_tolerance} s) so that a late command "
                f"is not taken for a time jump, got {self.time_jump_threshold}")
        _positive("max_abs_rate", self.max_abs_rate, " rad/s")
        _positive("max_abs_torque", self.max_abs_torque, " N m")
        _positive("stale_warn_after", self.stale_warn_after, " s")
        if math.isnan(self.stale_error_after) or self.stale_error_after < self.stale_warn_after:
            raise ValueError(f"stale_error_after: must be >= stale_warn_after "
                             f"({self.stale_warn_after} s), got {self.stale_error_after}")
        for name in ("history_limit", "max_commands", "qos_depth"):
            spec = _FIELD_META[name]
            value = getattr(self, name)
            if not spec["minimum"] <= value <= spec["maximum"]:
                raise ValueError(f"{name}: must be an integer {spec['minimum']}.."
                                 f"{spec['maximum']}, got {value}")
        if self.rectification not in RECTIFICATIONS:
            raise ValueError(f"rectification: must be reset or weighted, got "
                             f"{self.rectification!r}")
        _non_negative("rate_process_noise", self.rate_process_noise, " rad/s/sqrt(s)")
        _positive("rate_measurement_stddev", self.rate_measurement_stddev, " rad/s")
        _non_negative("attitude_process_noise", self.attitude_process_noise, " rad/sqrt(s)")
        _positive("attitude_measurement_stddev", self.attitude_measurement_stddev, " rad")
        _non_negative("attitude_tolerance_rad", self.attitude_tolerance_rad,
                      " rad (0 = off)")
        _non_negative("rate_tolerance_rad_s", self.rate_tolerance_rad_s, " rad/s (0 = off)")
        try:
            self.make_propagator()
        except ValueError as exc:  # anything the Propagator refuses that we did not name
            raise ValueError(f"method: {exc}") from None


def _method(name: str) -> Method:
    return "numerical" if name == "numerical" else "perturbation"


def _coerce(name: str, kind: ParameterKind, value: Any) -> Any:
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer,
                                                             np.floating)):
            raise ValueError(f"{name}: must be a number, got {value!r}")
        return float(value)
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ValueError(f"{name}: must be an integer, got {value!r}")
        return int(value)
    if kind == "bool":
        if not isinstance(value, (bool, np.bool_)):
            raise ValueError(f"{name}: must be true or false, got {value!r}")
        return bool(value)
    if kind == "str":
        if isinstance(value, bool):
            raise ValueError(f"{name}: must be a string, got {value!r} (YAML reads a bare "
                             "y, n, yes, no, on, off as true/false: quote it)")
        if not isinstance(value, str):
            raise ValueError(f"{name}: must be a string, got {value!r}")
        return value
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise ValueError(f"{name}: must be a list of numbers, got {value!r}")
    items = list(value)
    if any(isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating))
           for v in items):
        raise ValueError(f"{name}: must be a list of numbers, got {items!r}")
    numbers = tuple(float(v) for v in items)
    if not all(math.isfinite(v) for v in numbers):
        raise ValueError(f"{name}: must be finite numbers, got {list(numbers)}")
    return numbers


def _unit_parameter(name: str, q: tuple[float, ...]) -> tuple[float, ...]:
    if len(q) != 4:
        raise ValueError(f"{name}: must be 4 numbers (x y z w), got {len(q)}")
    norm = math.sqrt(sum(v * v for v in q))
    if abs(norm - 1.0) > _PARAMETER_UNIT_TOLERANCE:
        raise ValueError(f"{name}: must be a unit quaternion (x y z w, norm within "
                         f"{_PARAMETER_UNIT_TOLERANCE} of 1), got norm {norm:.6g}")
    return tuple(v / norm for v in q)


def _positive(name: str, value: float, unit: str) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name}: must be a finite number > 0{unit}, got {value}")


def _non_negative(name: str, value: float, unit: str) -> None:
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{name}: must be a finite number >= 0{unit}, got {value}")


_FIELD_META: dict[str, Mapping[str, Any]] = {
    f.name: f.metadata for f in dataclasses.fields(PredictorConfig)}

PARAMETERS: tuple[ParameterSpec, ...] = tuple(
    ParameterSpec(name=f.name, kind=f.metadata["kind"], default=f.default,
                  description=f.metadata["description"], minimum=f.metadata["minimum"],
                  maximum=f.metadata["maximum"], read_only=f.metadata["read_only"])
    for f in dataclasses.fields(PredictorConfig))


def forecast_times(config: PredictorConfig) -> FloatArray:
    """0, step, 2 step, ..., horizon (the horizon appended when not a multiple of step)."""
    ratio = config.forecast_horizon / config.forecast_step
    n = round(ratio)
    if abs(ratio - n) > 1e-9 * max(1.0, ratio):
        n = math.floor(ratio)
    times = config.forecast_step * np.arange(n + 1, dtype=np.float64)
    if config.forecast_horizon - times[-1] > 1e-9 * config.forecast_horizon:
        times = np.append(times, config.forecast_horizon)
    else:
        times[-1] = config.forecast_horizon
    return times


# --- results ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Outcome:
    """What became of one input: accepted, or the rejection ``reason`` (one of REASONS).

    ``renormalized``: a non-unit orientation was scaled to unit norm (warn, throttled).
    ``reset``: the predictor started over with this message: it came after a time jump
    back, or more than ``forecast_horizon`` after the last measurement (``detail`` says).
    ``forecast_due``: a forecast should be published now (throttled by header stamps).
    ``repropagated``: rectifications recomputed because of a late command.
    ``changed``: the state or schedule changed (false for an identical repeat).
    """

    accepted: bool
    reason: str | None = None
    renormalized: bool = False
    reset: bool = False
    forecast_due: bool = False
    repropagated: int = 0
    changed: bool = False
    detail: str = ""


@dataclass(frozen=True)
class State:
    """The prediction at ``stamp``: attitude (x y z w), body rates and their derivative.

    ``rate_error_estimate`` (rad/s) and ``attitude_error_estimate`` (rad): the estimated
    truncation error there (see :class:`Forecast`), 0 at the rectification itself.
    """

    stamp: float
    quaternion: FloatArray
    omega: FloatArray
    angular_acceleration: FloatArray
    rate_error_estimate: float = 0.0
    attitude_error_estimate: float = 0.0


@dataclass(frozen=True)
class Forecast:
    """A forecast from the rectification ``epoch`` (absolute s) at ``times`` s after it.

    Arrays as :class:`~attitude_predictor.core.propagation.PropagationResult`;
    ``spin_acceleration`` is the derivative of ``spin_rate``. ``spin_rate_crossing`` is
    the first time (s after the epoch, linearly interpolated between points) the spin
    rate leaves [spin_rate_min, spin_rate_max], ``None`` if it stays inside;
    ``crossing_bound`` says which bound ("min" or "max"). ``eps`` is never NaN: a
    validity the propagator could not measure (a vanishing spin rate) is ``inf``.

    ``rate_error_estimate`` (rad/s) and ``attitude_error_estimate`` (rad), per point: the
    propagation's truncation-error estimate (the difference to the solution one order
    higher, accumulated over rectification segments; 0 on numerical segments). Zeros
    when the propagation gives none. ``rate_order``, ``attitude_order`` and
    ``rectify_interval`` (s; ``inf`` never, the nutation period for the default) are
    what the forecast was computed with (the automatic choice when tolerances are set).
    """

    epoch: float
    times: FloatArray
    quaternion: FloatArray
    omega: FloatArray
    angular_acceleration: FloatArray
    spin_axis: FloatArray
    spin_angle: FloatArray
    spin_rate: FloatArray
    spin_acceleration: FloatArray
    eps: float
    valid: bool
    method_used: str
    spin_rate_crossing: float | None
    crossing_bound: str | None
    rate_error_estimate: FloatArray | None = None
    attitude_error_estimate: FloatArray | None = None
    rate_order: int = 0
    attitude_order: int = 0
    rectify_interval: float = 0.0


@dataclass(frozen=True)
class InputCounters:
    """Messages of one input: accepted, rejected by reason (only reasons seen), and lost.

    ``count`` is what arrived (accepted + rejected). Losses never arrived: ``lost_gaps``
    inferred from gaps in the stamps (IMU only), ``lost_sequence`` from jumps in the
    publisher's sequence numbers, ``lost_qos`` reported by the middleware (message-lost
    events); ``dropouts`` are pauses longer than ``stale_warn_after`` (not counted as
    losses). See the module doc.
    """

    accepted: int
    rejected: Mapping[str, int]
    lost_gaps: int = 0
    lost_qos: int = 0
    dropouts: int = 0
    lost_sequence: int = 0

    @property
    def count(self) -> int:
        return self.accepted + sum(self.rejected.values())

    @property
    def lost(self) -> int:
        """Best estimate of the messages lost: the counts overlap, the largest one."""
        return max(self.lost_gaps, self.lost_qos, self.lost_sequence)


@dataclass(frozen=True)
class Counters:
    """A snapshot of every counter (cumulative over resets and re-initialisations)."""

    inputs: Mapping[str, InputCounters]
    resets: int
    reinitialisations: int
    propagation_failures: int
    renormalized: int
    history_truncated: int
    forecasts: int

    @property
    def accepted(self) -> int:
        return sum(c.accepted for c in self.inputs.values())

    @property
    def lost(self) -> int:
        """Messages lost (best estimate, see :attr:`InputCounters.lost`), all inputs."""
        return sum(c.lost for c in self.inputs.values())

    @property
    def lost_gaps(self) -> int:
        return sum(c.lost_gaps for c in self.inputs.values())

    @property
    def lost_qos(self) -> int:
        return sum(c.lost_qos for c in self.inputs.values())

    @property
    def lost_sequence(self) -> int:
        return sum(c.lost_sequence for c in self.inputs.values())

    @property
    def dropouts(self) -> int:
        return sum(c.dropouts for c in self.inputs.values())

    @property
    def rejected(self) -> dict[str, int]:
        """Rejections by reason, summed over inputs, every reason present (0 if none)."""
        out = dict.fromkeys(REASONS, 0)
        for c in self.inputs.values():
            for reason, n in c.rejected.items():
                out[reason] = out.get(reason, 0) + n
        return out


@dataclass(frozen=True)
class _Choice:
    """A forecast's propagation and the settings it used (automatic order choice)."""

    stamp: float
    propagator: Propagator
    rate_order: int
    attitude_order: int
    rectify_interval: float  # s actually used (nutation period for the default)
    result: PropagationResult


@dataclass
class _Rectification:
    stamp: float
    omega: FloatArray  # body rates (body frame), the measurement
    measured_q: FloatArray | None  # body attitude from the measurement, if used
    q: FloatArray  # body attitude of the state
    # weighted rectification: the measured rates (omega is then the blended state),
    # the measurement variances and the state's variances after the update
    measured_omega: FloatArray | None = None
    rate_noise: FloatArray | None = None  # (3,) rad^2/s^2
    attitude_noise: float = 0.0  # rad^2
    rate_variance: FloatArray | None = None  # (3,) rad^2/s^2
    attitude_variance: float = 0.0  # rad^2


# --- the predictor ---------------------------------------------------------------------------


class OnlinePredictor:
    """Rectify at measurement stamps, keep the torque schedule, forecast. See the module doc.

    All ``stamp``/``now`` arguments are float seconds on the stamps' clock; rates rad/s,
    torques N m, quaternions (x, y, z, w). The ``add_*`` methods never raise for bad
    message content; they return an :class:`Outcome`. ``now`` must be finite
    (``ValueError`` otherwise: a caller bug, not bad input).
    """

    def __init__(self, config: PredictorConfig) -> None:
        self._config = config
        self._build(config)
        self._accepted = dict.fromkeys(INPUTS, 0)
        self._rejected: dict[str, dict[str, int]] = {name: {} for name in INPUTS}
        self._resets = 0
        self._reinitialisations = 0
        self._failures = 0
        self._renormalized = 0
        self._lost_gaps = dict.fromkeys(INPUTS, 0)
        self._lost_qos = dict.fromkeys(INPUTS, 0)
        self._lost_sequence = dict.fromkeys(INPUTS, 0)
        self._dropouts = dict.fromkeys(INPUTS, 0)
        self._intervals: deque[float] = deque(maxlen=PERIOD_WINDOW)
        self._period: float | None = None
        self._seen_stamp: float | None = None
        self._truncated = 0
        self._forecasts = 0
        self.last_failure: str | None = None
        self._history: list[_Rectification] = []
        self._pruned = False
        self._cmd_stamps: list[float] = []
        self._cmd_torques: list[FloatArray] = []
        self._last_forecast_stamp: float | None = None
        self._forecast_cache: Forecast | None = None
        self._state_cache: State | None = None
        self._choice: _Choice | None = None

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
        self._config = config
        if physics_changed:
            self._reinitialisations += 1
            self._clear(keep_commands=True)
        self._forecast_cache = None
        self._state_cache = None
        self._choice = None
        return physics_changed

    def reset(self) -> None:
        """Forget every measurement and command and the IMU spacing (counters are kept)."""
        self._clear()
        self._forget_spacing()

    def warm_up(self) -> None:
        """Compile the solution for every principal axis now, not at the first measurement.

        Touches no state or counter; an axis that cannot be propagated (intermediate) is
        skipped.
        """
        body = self._propagator.body
        for i in range(3):
            try:
                self._propagator.propagate(body.axes[:, i], quat.IDENTITY, np.zeros(3),
                                           np.array([0.0, 0.01]))
            except Exception:  # intermediate axis or degenerate body: nothing to warm
                continue

    def _build(self, config: PredictorConfig) -> None:
        self._propagator = config.make_propagator()
        # Spin about the intermediate axis (picked by "auto") is outside the theory:
        # such propagations use the numerical reference, flagged not valid.
        self._fallback = (config.make_propagator("numerical")
                          if config.method == "perturbation" else None)
        self._times = forecast_times(config)
        self._auto: dict[tuple[int, int, float], Propagator] = {}
        self._choice = None

    def _clear(self, *, keep_commands: bool = False) -> None:
        self._history = []
        self._pruned = False
        if not keep_commands:
            self._cmd_stamps = []
            self._cmd_torques = []
        self._last_forecast_stamp = None
        self._forecast_cache = None
        self._state_cache = None
        self._choice = None

    # --- inputs ----------------------------------------------------------------------------

    def add_imu(
        self,
        *,
        stamp: float,
        rates: Sequence[float] | FloatArray,
        orientation: Sequence[float] | FloatArray | None = None,
        orientation_known: bool = True,
        frame_id: str = "",
        now: float,
        angular_velocity_covariance: Sequence[float] | FloatArray | None = None,
        orientation_covariance: Sequence[float] | FloatArray | None = None,
    ) -> Outcome:
        """One IMU measurement (body rates, optional orientation) stamped ``stamp``.

        ``orientation`` is used when it is given, ``orientation_known`` (the message's
        ``orientation_covariance[0] != -1``) and ``use_orientation`` are true. The
        covariances (row-major 3x3, the message's) are used by the ``weighted``
        rectification only; missing, not provided (``[0] == -1``), all zero or not
        finite: ``rate_measurement_stddev`` / ``attitude_measurement_stddev``.
        """
        _check_now(now)
        cfg = self._config
        stamp = _stamp(stamp)
        frame = _frame(frame_id)
        rotate = bool(cfg.imu_frame_id) and frame == cfg.imu_frame_id
        frame_ok = frame in ("", cfg.body_frame_id) or rotate
        if frame_ok:  # another frame may be another sensor: not part of this stream
            self._track_spacing(stamp, now)
        w = _floats(rates, 3)
        use_q = orientation is not None and orientation_known and cfg.use_orientation
        q_in = _floats(orientation, 4) if use_q and orientation is not None else None
        if (w is None or (use_q and q_in is None) or not math.isfinite(stamp)):
            return self._reject(IMU, NON_FINITE)
        if not frame_ok:
            return self._reject(IMU, WRONG_FRAME, f"frame_id {frame_id!r:.80}")
        if np.max(np.abs(w)) > cfg.max_abs_rate:
            return self._reject(IMU, ABSURD_MAGNITUDE, f"rate {np.max(np.abs(w)):g} rad/s")
        renormalized = False
        if q_in is not None:
            scale = float(np.max(np.abs(q_in)))
            if scale > 1e150:  # scaled, or the sum of squares overflows to inf
                q_in = q_in / scale
                renormalized = True
            norm = float(np.linalg.norm(q_in))
            if norm < ZERO_QUATERNION_NORM:
                return self._reject(IMU, ZERO_QUATERNION)
            if abs(norm - 1.0) > _UNIT_TOLERANCE:
                renormalized = True
            q_in = q_in / norm
        if stamp > now + cfg.future_tolerance:
            return self._reject(IMU, FUTURE_STAMP, f"{stamp - now:g} s ahead of now")
        reset = False
        detail = ""
        if self._history:
            last = self._history[-1].stamp
            if stamp == last:
                return self._reject(IMU, DUPLICATE_STAMP)
            if stamp < last - cfg.time_jump_threshold:
                self._time_jump()
                self._seen_stamp = stamp  # the new stream starts here
                reset = True
            elif stamp < last:
                return self._reject(IMU, OUT_OF_ORDER, f"{last - stamp:g} s before the last")
            elif stamp - last > cfg.forecast_horizon:  # nothing to continue from (module doc)
                self._resets += 1
                self._clear(keep_commands=True)
                reset = True
                detail = (f"{stamp - last:g} s after the last measurement (more than "
                          f"forecast_horizon {cfg.forecast_horizon:g} s): started over")
        rate_noise = _variances(angular_velocity_covariance, cfg.rate_measurement_stddev)
        attitude_noise = float(np.mean(_variances(orientation_covariance,
                                                  cfg.attitude_measurement_stddev)))
        if rotate:
            w = quat.rotate(cfg.imu_to_body, w)
            m = quat.to_matrix(cfg.imu_to_body)
            rate_noise = np.einsum("ij,j,ij->i", m, rate_noise, m)  # diag(M R M^T)
            if q_in is not None:
                q_in = quat.multiply(q_in, quat.conjugate(cfg.imu_to_body))
        entry = self._rectify(stamp, w, q_in, self._history[-1] if self._history else None,
                              rate_noise=rate_noise, attitude_noise=attitude_noise)
        if entry is None:
            return self._reject(IMU, PROPAGATION_FAILED, self.last_failure or "")
        self._history.append(entry)
        self._prune()
        self._invalidate()
        self._accepted[IMU] += 1
        if renormalized:
            self._renormalized += 1
        due = self.forecast_due(stamp)
        if due:
            self._last_forecast_stamp = stamp
        return Outcome(accepted=True, renormalized=renormalized, reset=reset, forecast_due=due,
                       changed=True, detail=detail)

    def add_torque_command(
        self,
        *,
        stamp: float,
        torque: Sequence[float] | FloatArray,
        frame_id: str = "",
        now: float,
    ) -> Outcome:
        """A commanded body torque (N m) holding from ``stamp`` until the next command."""
        _check_now(now)
        cfg = self._config
        stamp = _stamp(stamp)
        t = _floats(torque, 3)
        if t is None or not math.isfinite(stamp):
            return self._reject(TORQUE, NON_FINITE)
        if _frame(frame_id) not in ("", cfg.body_frame_id):
            return self._reject(TORQUE, WRONG_FRAME, f"frame_id {frame_id!r:.80}")
        if np.max(np.abs(t)) > cfg.max_abs_torque:
            return self._reject(TORQUE, ABSURD_MAGNITUDE, f"torque {np.max(np.abs(t)):g} N m")
        if stamp > now + cfg.max_command_lead:
            return self._reject(TORQUE, FUTURE_STAMP, f"{stamp - now:g} s ahead of now")
        if now - stamp > cfg.max_command_latency:
            return self._reject(TORQUE, STALE_COMMAND, f"{now - stamp:g} s old")
        reset = False
        if self._history and stamp < self._history[-1].stamp - cfg.time_jump_threshold:
            self._time_jump()
            reset = True
        i = bisect.bisect_left(self._cmd_stamps, stamp)
        if i < len(self._cmd_stamps) and self._cmd_stamps[i] == stamp:
            if np.array_equal(self._cmd_torques[i], t):
                self._accepted[TORQUE] += 1
                return Outcome(accepted=True, reset=reset)
            self._cmd_torques[i] = t
        else:
            if len(self._cmd_stamps) >= cfg.max_commands:
                self._prune()
                i = bisect.bisect_left(self._cmd_stamps, stamp)
            if len(self._cmd_stamps) >= cfg.max_commands:
                return self._reject(TORQUE, QUEUE_FULL, f"{cfg.max_commands} commands kept")
            self._cmd_stamps.insert(i, stamp)
            self._cmd_torques.insert(i, t)
        repropagated = self._repropagate_after(stamp)
        self._invalidate()
        self._accepted[TORQUE] += 1
        return Outcome(accepted=True, reset=reset, repropagated=repropagated, changed=True)

    # --- outputs ---------------------------------------------------------------------------

    @property
    def epoch(self) -> float | None:
        """Stamp of the last rectification (None before the first measurement)."""
        return self._history[-1].stamp if self._history else None

    def epoch_state(self) -> State | None:
        """The rectified state at :attr:`epoch`."""
        if not self._history:
            return None
        return self.state_at(self._history[-1].stamp)

    def forecast_due(self, stamp: float) -> bool:
        """Whether a forecast at ``stamp`` respects ``forecast_rate`` (header-stamp time)."""
        rate = self._config.forecast_rate
        last = self._last_forecast_stamp
        if rate == 0.0 or last is None or stamp < last:
            return True
        period = 1.0 / rate
        return stamp - last >= period * (1.0 - _THROTTLE_SLACK)

    def forecast(self) -> Forecast | None:
        """The forecast from the last rectification; None before any, or if it failed."""
        if not self._history:
            return None
        if self._forecast_cache is not None:
            return self._forecast_cache
        entry = self._history[-1]
        cfg = self._config
        choice = self._choose(entry)
        if choice is None:
            return None
        result = choice.result
        zeros = np.zeros(len(result.times))
        spin_acc = np.asarray(result.angular_acceleration @ result.spin_axis, dtype=np.float64)
        crossing, bound = _crossing(result.times, result.spin_rate, cfg.spin_rate_min,
                                    cfg.spin_rate_max)
        self._forecasts += 1
        self._forecast_cache = Forecast(
            epoch=entry.stamp, times=result.times, quaternion=result.quaternion,
            omega=result.omega, angular_acceleration=result.angular_acceleration,
            spin_axis=result.spin_axis, spin_angle=result.spin_angle,
            spin_rate=result.spin_rate, spin_acceleration=spin_acc,
            eps=math.inf if math.isnan(result.eps) else result.eps,  # NaN: validity unknown
            valid=result.valid, method_used=result.method_used,
            spin_rate_crossing=crossing, crossing_bound=bound,
            rate_error_estimate=(zeros if result.rate_error_estimate is None
                                 else result.rate_error_estimate),
            attitude_error_estimate=(zeros if result.attitude_error_estimate is None
                                     else result.attitude_error_estimate),
            rate_order=choice.rate_order, attitude_order=choice.attitude_order,
            rectify_interval=choice.rectify_interval)
        return self._forecast_cache

    @property
    def automatic_orders(self) -> bool:
        """Whether forecasts choose their orders (a tolerance is set, method perturbation)."""
        cfg = self._config
        return cfg.method == "perturbation" and (cfg.attitude_tolerance_rad > 0.0
                                                 or cfg.rate_tolerance_rad_s > 0.0)

    def state_at(self, t: float) -> State | None:
        """The prediction at absolute time ``t`` (e.g. the node clock's now).

        Defined from the last rectification up to ``forecast_horizon`` after it (a ``t``
        up to ``future_tolerance`` before it gives the rectified state); None outside,
        before any measurement, or if the propagation failed.
        """
        if not self._history or not math.isfinite(t):
            return None
        cached = self._state_cache
        if cached is not None and cached.stamp == t:
            return cached
        entry = self._history[-1]
        dt = t - entry.stamp
        if dt < -self._config.future_tolerance or dt > self._config.forecast_horizon:
            return None
        dt = max(dt, 0.0)
        if dt == 0.0:
            body = self._propagator.body
            torque = self._torque_at(entry.stamp)
            acc = body.angular_acceleration(entry.omega, torque)
            state = State(stamp=t, quaternion=entry.q.copy(), omega=entry.omega.copy(),
                          angular_acceleration=np.asarray(acc, dtype=np.float64))
        else:
            propagator = None
            if self.automatic_orders:
                choice = self._choose(entry)
                if choice is None:
                    return None
                propagator = choice.propagator
            result = self._propagate(entry.omega, entry.q, entry.stamp, np.array([dt]),
                                     propagator=propagator)
            if result is None:
                return None
            rate_est, att_est = result.rate_error_estimate, result.attitude_error_estimate
            state = State(stamp=t, quaternion=result.quaternion[-1],
                          omega=result.omega[-1],
                          angular_acceleration=result.angular_acceleration[-1],
                          rate_error_estimate=0.0 if rate_est is None else float(rate_est[-1]),
                          attitude_error_estimate=(0.0 if att_est is None
                                                   else float(att_est[-1])))
        if not _finite_state(state):
            self._fail("non-finite state")
            return None
        self._state_cache = state
        return state

    def last_measurement_age(self, now: float) -> float | None:
        """``now`` minus the last accepted IMU stamp (None before the first)."""
        return None if not self._history else now - self._history[-1].stamp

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
        return self._period

    def note_lost(self, count: int, *, source: str = IMU,
                  kind: Literal["qos", "sequence"] = "qos") -> None:
        """Add ``count`` messages of input ``source`` that never arrived.

        ``kind`` "qos": the middleware's message-lost events (``total_count_change``);
        "sequence": a jump in the publisher's sequence numbers. A count that is not a
        positive integer, an unknown input or kind, is ignored.
        """
        counts = {"qos": self._lost_qos, "sequence": self._lost_sequence}.get(kind)
        if (counts is None or source not in counts or isinstance(count, bool)
                or not isinstance(count, (int, np.integer))):
            return
        if count > 0:
            counts[source] += int(count)

    def counters(self) -> Counters:
        """A snapshot of the counters."""
        return Counters(
            inputs={name: InputCounters(self._accepted[name], dict(self._rejected[name]),
                                        lost_gaps=self._lost_gaps[name],
                                        lost_qos=self._lost_qos[name],
                                        dropouts=self._dropouts[name],
                                        lost_sequence=self._lost_sequence[name])
                    for name in INPUTS},
            resets=self._resets, reinitialisations=self._reinitialisations,
            propagation_failures=self._failures, renormalized=self._renormalized,
            history_truncated=self._truncated, forecasts=self._forecasts)

    @property
    def history_length(self) -> int:
        return len(self._history)

    @property
    def command_count(self) -> int:
        return len(self._cmd_stamps)

    def torque_at(self, t: float) -> FloatArray:
        """The commanded torque in effect at absolute time ``t`` (zero before any)."""
        return self._torque_at(t).copy()

    # --- internals -------------------------------------------------------------------------

    def _reject(self, name: str, reason: str, detail: str = "") -> Outcome:
        counts = self._rejected[name]
        counts[reason] = counts.get(reason, 0) + 1
        return Outcome(accepted=False, reason=reason, detail=detail)

    def _time_jump(self) -> None:
        self._resets += 1
        self._clear()
        self._forget_spacing()

    def _forget_spacing(self) -> None:
        self._intervals.clear()
        self._period = None
        self._seen_stamp = None

    def _track_spacing(self, stamp: float, now: float) -> None:
        """Stamp-gap loss counting on one IMU message (see the module doc)."""
        if not math.isfinite(stamp) or stamp > now + self._config.future_tolerance:
            return  # no stamp, or one the predictor refuses: not part of the stream
        last = self._seen_stamp
        if last is not None and stamp <= last:
            return  # duplicate, out of order, or from before a time jump
        self._seen_stamp = stamp
        if last is None:
            return
        interval = stamp - last
        period = self._period
        if period is not None and interval > GAP_FACTOR * period:
            if interval > self._config.stale_warn_after:
                self._dropouts[IMU] += 1
                return  # a pause is not the sender's period
            self._lost_gaps[IMU] += max(1, round(interval / period) - 1)
        self._intervals.append(interval)
        if len(self._intervals) >= PERIOD_MIN_INTERVALS:
            self._period = statistics.median(self._intervals)

    def _invalidate(self) -> None:
        self._forecast_cache = None
        self._state_cache = None
        self._choice = None

    def _fail(self, message: str) -> None:
        self._failures += 1
        self.last_failure = message

    def _torque_at(self, t: float) -> FloatArray:
        i = bisect.bisect_right(self._cmd_stamps, t) - 1
        return self._cmd_torques[i] if i >= 0 else np.zeros(3)

    def _schedule(self, epoch: float, span: float) -> list[tuple[float, FloatArray]]:
        """Commands relative to ``epoch`` over ``[0, span]``: in effect at 0, then switches."""
        schedule = [(0.0, self._torque_at(epoch))]
        start = bisect.bisect_right(self._cmd_stamps, epoch)
        stop = bisect.bisect_right(self._cmd_stamps, epoch + span)
        schedule.extend((self._cmd_stamps[k] - epoch, self._cmd_torques[k])
                        for k in range(start, stop))
        return schedule

    def _choose(self, entry: _Rectification) -> _Choice | None:
        """The forecast from ``entry`` and what it was computed with (cached per epoch).

        Without tolerances: the configured orders and interval. With them: the first of
        :data:`AUTO_ORDERS` whose largest estimated errors meet both tolerances, else
        the highest orders rectified every nutation period / 2, / 4, ... (down to
        / 2**AUTO_HALVINGS) until they do; when none does, the one tried with the
        smallest estimate relative to the tolerances (the estimate sums the errors of
        every segment, so more restarts do not always lower it).
        """
        cached = self._choice
        if cached is not None and cached.stamp == entry.stamp:
            return cached
        cfg = self._config
        nutation = self._nutation_period(entry.omega)
        configured = nutation if cfg.rectify_interval == 0.0 else cfg.rectify_interval
        if not self.automatic_orders:
            result = self._propagate(entry.omega, entry.q, entry.stamp, self._times)
            if result is None:
                return None
            self._choice = _Choice(entry.stamp, self._propagator, cfg.rate_order,
                                   cfg.attitude_order, configured, result)
            return self._choice
        candidates: list[tuple[int, int, float]] = [
            (r, a, cfg.rectify_interval) for r, a in AUTO_ORDERS]
        start = min(configured, nutation)
        if math.isfinite(start) and start > 0.0:
            top_r, top_a = AUTO_ORDERS[-1]
            candidates.extend((top_r, top_a, start / 2.0 ** k)
                              for k in range(1, AUTO_HALVINGS + 1))
        best: _Choice | None = None
        best_score = math.inf
        for rate_order, attitude_order, interval in candidates:
            propagator = self._auto_propagator(rate_order, attitude_order, interval)
            result = self._propagate(entry.omega, entry.q, entry.stamp, self._times,
                                     propagator=propagator)
            if result is None:
                continue
            choice = _Choice(entry.stamp, propagator, rate_order, attitude_order,
                             configured if interval == 0.0 else interval, result)
            score = self._tolerance_score(result)
            if score <= 1.0:
                best = choice
                break
            if best is None or score < best_score:
                best, best_score = choice, score
        self._choice = best
        return best

    def _tolerance_score(self, result: PropagationResult) -> float:
        """The largest estimate over its tolerance (<= 1: both tolerances met)."""
        cfg = self._config
        score = 0.0
        for tolerance, estimate in ((cfg.rate_tolerance_rad_s, result.rate_error_estimate),
                                    (cfg.attitude_tolerance_rad,
                                     result.attitude_error_estimate)):
            if tolerance > 0.0 and estimate is not None and len(estimate):
                score = max(score, float(np.max(estimate)) / tolerance)
        return score

    def _auto_propagator(self, rate_order: int, attitude_order: int,
                         interval: float) -> Propagator:
        key = (rate_order, attitude_order, interval)
        propagator = self._auto.get(key)
        if propagator is None:
            if len(self._auto) >= _AUTO_CACHE:
                self._auto.clear()  # halved nutation periods change with the spin rate
            cfg = self._config.replace(rate_order=rate_order, attitude_order=attitude_order,
                                       rectify_interval=interval)
            propagator = self._auto[key] = cfg.make_propagator()
        return propagator

    def _nutation_period(self, omega: FloatArray) -> float:
        """2 pi / (K spin rate) of the state (inf when it has none: K = 0, no spin)."""
        body = self._propagator.body
        try:
            frame = body.paper_frame(body.spin_index(omega, self._config.spin_axis),
                                     1.0)
        except Exception:  # degenerate body: no nutation period
            return math.inf
        ix, iy, iz = (float(m) for m in frame.moments)
        product = (iz - ix) * (iz - iy) / (ix * iy)
        spin = abs(float(np.dot(omega, frame.spin_axis_body)))
        rate = math.sqrt(product) * spin if product > 0.0 else 0.0
        if not rate > 0.0:  # (a subnormal spin underflows the product to 0)
            return math.inf
        return 2.0 * math.pi / rate

    def _propagate(self, omega: FloatArray, q: FloatArray, epoch: float,
                   times: FloatArray, *,
                   propagator: Propagator | None = None) -> PropagationResult | None:
        schedule = self._schedule(epoch, float(times[-1]))
        try:
            try:
                result = (propagator or self._propagator).propagate(omega, q, schedule, times)
            except IntermediateAxisSpinError:
                if self._fallback is None:
                    raise
                result = dataclasses.replace(
                    self._fallback.propagate(omega, q, schedule, times), valid=False)
        except Exception as exc:  # never let bad physics input take the caller down
            self._fail(f"{type(exc).__name__}: {exc}")
            return None
        arrays = (result.omega, result.quaternion, result.angular_acceleration,
                  result.spin_rate, result.spin_angle, result.spin_axis)
        if not all(np.all(np.isfinite(a)) for a in arrays):
            self._fail("propagation returned non-finite numbers")
            return None
        return result

    def _rectify(self, stamp: float, omega: FloatArray, measured_q: FloatArray | None,
                 previous: _Rectification | None, *, rate_noise: FloatArray | None = None,
                 attitude_noise: float = 0.0) -> _Rectification | None:
        omega = np.asarray(omega, dtype=np.float64)
        if self._config.rectification == "weighted":
            return self._weighted(stamp, omega, measured_q, previous,
                                  rate_noise=rate_noise, attitude_noise=attitude_noise)
        if measured_q is not None:
            q = measured_q
        elif previous is None:
            q = np.array(self._config.initial_attitude, dtype=np.float64)
        else:
            result = self._propagate(previous.omega, previous.q, previous.stamp,
                                     np.array([stamp - previous.stamp]))
            if result is None:
                return None
            q = result.quaternion[-1]
        return _Rectification(stamp=stamp, omega=omega, measured_q=measured_q,
                              q=np.asarray(q, dtype=np.float64), measured_omega=omega,
                              rate_noise=rate_noise, attitude_noise=attitude_noise)

    def _weighted(self, stamp: float, z: FloatArray, measured_q: FloatArray | None,
                  previous: _Rectification | None, *, rate_noise: FloatArray | None,
                  attitude_noise: float) -> _Rectification | None:
        """The weighted update (module doc): scalar Kalman per rate component, attitude."""
        cfg = self._config
        r = (np.full(3, cfg.rate_measurement_stddev ** 2) if rate_noise is None
             else np.asarray(rate_noise, dtype=np.float64))
        ra = attitude_noise if attitude_noise > 0.0 else cfg.attitude_measurement_stddev ** 2
        if previous is None or previous.rate_variance is None:  # the first: take it as is
            q0 = (measured_q if measured_q is not None
                  else np.array(cfg.initial_attitude, dtype=np.float64))
            return _Rectification(stamp=stamp, omega=z.copy(), measured_q=measured_q,
                                  q=np.asarray(q0, dtype=np.float64), measured_omega=z,
                                  rate_noise=r, attitude_noise=ra, rate_variance=r.copy(),
                                  attitude_variance=ra if measured_q is not None else 0.0)
        dt = stamp - previous.stamp
        result = self._propagate(previous.omega, previous.q, previous.stamp, np.array([dt]))
        if result is None:
            return None
        w_pred, q_pred = result.omega[-1], result.quaternion[-1]
        rate_est = (0.0 if result.rate_error_estimate is None
                    else float(result.rate_error_estimate[-1]))
        att_est = (0.0 if result.attitude_error_estimate is None
                   else float(result.attitude_error_estimate[-1]))
        p_rate = previous.rate_variance + rate_est ** 2 + cfg.rate_process_noise ** 2 * dt
        gain = p_rate / (p_rate + r)
        w = w_pred + gain * (z - w_pred)
        p_att = (previous.attitude_variance + att_est ** 2
                 + cfg.attitude_process_noise ** 2 * dt)
        q = q_pred
        if measured_q is not None:
            k_att = p_att / (p_att + ra)
            error = _rotation_vector(quat.multiply(quat.conjugate(q_pred), measured_q))
            q = quat.normalize(quat.multiply(q_pred, quat.from_rotation_vector(k_att * error)))
            p_att = (1.0 - k_att) * p_att
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(q))):
            self._fail("weighted update gave non-finite numbers")
            return None
        return _Rectification(stamp=stamp, omega=np.asarray(w, dtype=np.float64),
                              measured_q=measured_q, q=np.asarray(q, dtype=np.float64),
                              measured_omega=z, rate_noise=r, attitude_noise=ra,
                              rate_variance=np.asarray((1.0 - gain) * p_rate,
                                                       dtype=np.float64),
                              attitude_variance=float(p_att))

    def _repropagate_after(self, stamp: float) -> int:
        """Recompute the rectifications after ``stamp`` whose attitude was predicted."""
        history = self._history
        if not history or stamp >= history[-1].stamp:
            return 0
        j = bisect.bisect_right([e.stamp for e in history], stamp)
        if j == 0:  # older than anything kept: recompute from the oldest kept state
            if self._pruned:  # (only a loss if older rectifications were dropped)
                self._truncated += 1
            j = 1
        count = 0
        weighted = self._config.rectification == "weighted"
        for k in range(j, len(history)):
            entry = history[k]
            if entry.measured_q is not None and not weighted:
                continue
            # weighted: every state blends the prediction from the one before
            measured = entry.measured_omega if entry.measured_omega is not None else entry.omega
            redone = self._rectify(entry.stamp, measured, entry.measured_q, history[k - 1],
                                   rate_noise=entry.rate_noise,
                                   attitude_noise=entry.attitude_noise)
            if redone is None:  # keep the old attitude; counted in propagation_failures
                continue
            history[k] = redone
            count += 1
        return count

    def _prune(self) -> None:
        history = self._history
        cfg = self._config
        if history:
            reach = history[-1].stamp - cfg.max_command_latency - cfg.future_tolerance
            # keep the latest rectification at or before `reach`, and everything after
            drop = bisect.bisect_right([e.stamp for e in history], reach) - 1
            drop = max(drop, len(history) - cfg.history_limit)
            if drop > 0:
                del history[:drop]
                self._pruned = True
            oldest = history[0].stamp
        else:  # nothing tells which commands a first measurement will need
            return
        keep_from = bisect.bisect_right(self._cmd_stamps, oldest) - 1
        if keep_from > 0:
            del self._cmd_stamps[:keep_from]
            del self._cmd_torques[:keep_from]


def _check_now(now: float) -> None:
    if not (_is_real(now) and math.isfinite(_stamp(now))):
        raise ValueError(f"now must be a finite time in seconds, got {now!r:.80}")


def _is_real(value: Any) -> bool:
    return (isinstance(value, (int, float, np.integer, np.floating))
            and not isinstance(value, (bool, np.bool_)))


def _stamp(stamp: Any) -> float:
    """A stamp as float seconds; NaN (a non_finite rejection) if it is not a real number."""
    if not _is_real(stamp):
        return math.nan
    try:
        return float(stamp)
    except OverflowError:  # an int beyond float range
        return math.nan


def _frame(frame_id: Any) -> str | None:
    """``frame_id`` if it is a string, else None (a wrong_frame rejection)."""
    return frame_id if isinstance(frame_id, str) else None


def _floats(values: Sequence[float] | FloatArray | None, n: int) -> FloatArray | None:
    """``values`` as n finite floats, or None if it is not that (numbers only: no
    strings, booleans or objects, whatever numpy could make of them)."""
    if values is None or isinstance(values, (str, bytes)):
        return None
    try:
        raw = np.asarray(values)
    except (TypeError, ValueError, OverflowError):  # ragged, or not array-like
        return None
    if raw.dtype.kind not in "iuf" or raw.size != n:
        return None
    arr = raw.astype(np.float64).reshape(-1)
    if not np.all(np.isfinite(arr)):
        return None
    return arr


def _variances(covariance: Sequence[float] | FloatArray | None, stddev: float) -> FloatArray:
    """The diagonal of a row-major 3x3 covariance; ``stddev**2`` where it is not
    provided (REP-145: ``[0] == -1``), all zero, not 9 finite numbers, or not positive."""
    fallback = np.full(3, stddev * stddev)
    values = _floats(covariance, 9)
    if values is None or values[0] == -1.0 or not np.any(values):
        return fallback
    diagonal = values[[0, 4, 8]]
    return np.where(diagonal > 0.0, diagonal, fallback)


def _rotation_vector(q: FloatArray) -> FloatArray:
    """The rotation vector (axis times angle, rad, angle <= pi) of a unit quaternion."""
    v, w = np.asarray(q[:3], dtype=np.float64), float(q[3])
    if w < 0.0:
        v, w = -v, -w
    s = float(np.linalg.norm(v))
    if s < 1e-12:
        return np.asarray(2.0 * v, dtype=np.float64)
    return np.asarray(v * (2.0 * math.atan2(s, w) / s), dtype=np.float64)


def _finite_state(state: State) -> bool:
    return bool(np.all(np.isfinite(state.quaternion)) and np.all(np.isfinite(state.omega))
                and np.all(np.isfinite(state.angular_acceleration)))


def _crossing(times: FloatArray, rate: FloatArray, low: float,
              high: float) -> tuple[float | None, str | None]:
    outside = (rate < low) | (rate > high)
    if not np.any(outside):
        return None, None
    i = int(np.argmax(outside))
    bound_name = "min" if rate[i] < low else "max"
    if i == 0:
        return 0.0, bound_name
    bound = low if bound_name == "min" else high
    r0, r1 = float(rate[i - 1]), float(rate[i])
    t0, t1 = float(times[i - 1]), float(times[i])
    fraction = (bound - r0) / (r1 - r0) if r1 != r0 else 1.0
    return t0 + min(max(fraction, 0.0), 1.0) * (t1 - t0), bound_name
