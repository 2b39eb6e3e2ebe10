"""The predictor's parameter table: :class:`PredictorConfig` and its validation.

Every field of :class:`PredictorConfig` carries its metadata (:func:`_meta`): ``kind``,
``description``, the range (``minimum``/``maximum``, inclusive outer bounds for a ROS
descriptor; ``above``: the minimum itself is refused; ``finite``: ``inf`` is refused),
``choices``, ``unit``, ``read_only`` and ``physics`` (a change re-initialises the
predictor). Validation is driven by that table, then by the few coupled rules in
:data:`COUPLED_RULES`. Every refusal is a :class:`ConfigError` (a ``ValueError``) with one
message style: ``"<parameter>: must be <rule>, got <value>"``; a coupled rule names its
partner and says to set both in one call.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.propagation import Method, Propagator
from attitude_predictor.core.rigid_body import InertiaError, RigidBody
from attitude_predictor.core.series.perturbation import MAX_ATTITUDE_ORDER, MAX_RATE_ORDER
from attitude_predictor.core.settings import PropagationSettings

__all__ = [
    "ATTITUDE_PROCESS_NOISE",
    "COUPLED_RULES",
    "MAX_FORECAST_POINTS",
    "PARAMETERS",
    "RATE_PROCESS_NOISE",
    "RECTIFICATIONS",
    "ConfigError",
    "ParameterKind",
    "ParameterSpec",
    "PredictorConfig",
    "forecast_times",
]

FloatArray = NDArray[np.float64]
ParameterKind = Literal["float", "int", "bool", "str", "float_array"]

# Most points of one forecast: each is a trajectory point of ~/forecast (building and
# serialising 10,001 points costs tens of milliseconds; the default is 101).
MAX_FORECAST_POINTS = 10_001
# initial_attitude / imu_to_body typed by hand (0.7071...) are accepted within this.
_PARAMETER_UNIT_TOLERANCE = 1e-3
# Measurement update (``rectification``): see attitude_predictor.core.online.update.
RECTIFICATIONS = ("reset", "weighted", "filter")
# Default process noise of the weighted update: the random walk of what the model does
# not know (unmodelled torque, a slowly drifting gyro bias). 1e-5 rad/s/sqrt(s) lets the
# rates drift 1e-4 rad/s in 100 s; a 10 Hz gyro with 5e-4 rad/s noise is then averaged
# down to ~4e-5 rad/s (steady state P ~ sqrt(q^2 dt R)). A commanded torque is modelled
# (the schedule): it needs no process noise.
RATE_PROCESS_NOISE = 1.0e-5
ATTITUDE_PROCESS_NOISE = 1.0e-5


class ConfigError(ValueError):
    """A parameter value the predictor refuses: ``"<name>: must be <rule>, got <value>"``."""


def _meta(kind: ParameterKind, description: str, *, minimum: float | None = None,
          maximum: float | None = None, read_only: bool = False,
          physics: bool = False, unit: str = "", choices: tuple[str, ...] = (),
          above: bool = False, finite: bool = True, length: tuple[int, ...] = ()
          ) -> dict[str, Any]:
    return {"kind": kind, "description": description, "minimum": minimum,
            "maximum": maximum, "read_only": read_only, "physics": physics, "unit": unit,
            "choices": choices, "above": above, "finite": finite, "length": length}


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter as a ROS node declares it: name, kind, default, description, range.

    ``minimum``/``maximum`` are the inclusive outer bounds for a descriptor's range
    (``None``: unbounded); the exact rule (e.g. strictly positive: ``above``) is checked
    by :class:`PredictorConfig` and stated in its error message. ``unit`` and ``choices``
    ("" / () when none) complete the table.
    """

    name: str
    kind: ParameterKind
    default: Any
    description: str
    minimum: float | None
    maximum: float | None
    read_only: bool
    unit: str = ""
    choices: tuple[str, ...] = ()
    physics: bool = False


def _float(description: str, *, unit: str, minimum: float = 0.0, above: bool = False,
           finite: bool = True, physics: bool = False) -> dict[str, Any]:
    return _meta("float", description, minimum=minimum, maximum=math.inf, unit=unit,
                 above=above, finite=finite, physics=physics)


@dataclass(frozen=True)
class PredictorConfig:
    """Every predictor parameter (the ROS parameters of ``predictor_node``), validated.

    Construction (also via :meth:`from_mapping` and :meth:`replace`) checks every
    field and raises :class:`ConfigError` whose message starts with the parameter name
    and states the rule, e.g. ``"forecast_step: must be a finite number > 0 s, got
    -1.0"``. Numbers are normalised (ints to floats, arrays to tuples, quaternions to
    unit norm). ``rectify_interval``: ``0`` means one nutation period of each segment,
    ``inf`` never (a ROS double cannot be None).
    """

    inertia: tuple[float, ...] = field(default=(100.0, 150.0, 185.42), metadata=_meta(
        "float_array", "Inertia in the body frame, kg m^2: 3 principal moments or a "
        "row-major 3x3 tensor (9 numbers); positive definite, triangle inequality. "
        "Changing it re-initialises the predictor.", physics=True, unit="kg m^2"))
    spin_axis: str = field(default="auto", metadata=_meta(
        "str", "Principal spin axis: auto (largest rate component) or the body axis x, y "
        "or z (the principal axis closest to it).", physics=True,
        choices=("auto", "x", "y", "z")))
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
        "carry no orientation.", physics=True, length=(4,)))
    imu_to_body: tuple[float, ...] = field(default=(0.0, 0.0, 0.0, 1.0), metadata=_meta(
        "float_array", "Rotation (x y z w) from imu_frame_id to the body frame "
        "(v_body = q v_imu q*); needs imu_frame_id unless identity.", physics=True,
        length=(4,)))
    method: str = field(default="perturbation", metadata=_meta(
        "str", "perturbation (van der Ha, numerical fallback outside validity) or "
        "numerical (DOP853 reference).", physics=True, choices=("perturbation", "numerical")))
    rate_order: int = field(default=2, metadata=_meta(
        "int", f"Order of the rate series, 0..{MAX_RATE_ORDER}.", minimum=0,
        maximum=MAX_RATE_ORDER, physics=True))
    attitude_order: int = field(default=2, metadata=_meta(
        "int", f"Order of the Euler-parameter series, 0..{MAX_ATTITUDE_ORDER}.", minimum=0,
        maximum=MAX_ATTITUDE_ORDER, physics=True))
    rectify_interval: float = field(default=0.0, metadata=_float(
        "Restart the solution from its own state this often inside a forecast, s; "
        "0 = one nutation period, .inf = never; forecast_horizon / rectify_interval at "
        "most max_propagation_segments.", unit="s (0 = one nutation period, .inf = never)",
        finite=False, physics=True))
    eps_max: float = field(default=0.2, metadata=_float(
        "Validity limit on transverse/spin rate; beyond it a segment is integrated "
        "numerically.", unit="", above=True, physics=True))
    forecast_horizon: float = field(default=10.0, metadata=_float(
        "Forecast length, s (> 0).", unit="s", above=True))
    forecast_step: float = field(default=0.1, metadata=_float(
        "Forecast point spacing, s (> 0, <= forecast_horizon, at most "
        f"{MAX_FORECAST_POINTS} points).", unit="s", above=True))
    forecast_rate: float = field(default=10.0, metadata=_float(
        "Most forecasts per second of header-stamp time; 0 = one per accepted "
        "measurement.", unit="Hz"))
    publish_rate: float = field(default=50.0, metadata=_float(
        "Rate of ~/attitude and ~/odometry on the node clock, Hz (> 0).", unit="Hz",
        above=True))
    use_orientation: bool = field(default=True, metadata=_meta(
        "bool", "Rectify the attitude with the IMU orientation when it is provided "
        "(orientation_covariance[0] != -1)."))
    spin_rate_min: float = field(default=0.0, metadata=_float(
        "Lower end of the allowed spin rate, rad/s: the spin-rate status warns "
        "when the forecast leaves [spin_rate_min, spin_rate_max] (despin warning).",
        unit="rad/s"))
    spin_rate_max: float = field(default=math.inf, metadata=_float(
        "Upper end of the allowed spin rate, rad/s (> spin_rate_min; .inf = "
        "no upper limit).", unit="rad/s", finite=False))
    max_command_latency: float = field(default=0.5, metadata=_float(
        "A torque command stamped up to this long before now re-propagates from "
        "its stamp; older ones are rejected (stale_command), s.", unit="s"))
    max_command_lead: float = field(default=3600.0, metadata=_float(
        "A planned torque command may be stamped up to this far ahead of now, s.",
        unit="s"))
    future_tolerance: float = field(default=0.5, metadata=_float(
        "IMU stamps further ahead of now than this are rejected (future_stamp), s.",
        unit="s"))
    time_jump_threshold: float = field(default=1.0, metadata=_float(
        "A stamp older than the last by more than this is a time jump (bag loop, "
        "restarted simulator): a reset once confirmed (jump_confirmations); less is "
        "out_of_order; s, >= max_command_latency + future_tolerance.", unit="s",
        above=True))
    jump_confirmations: int = field(default=3, metadata=_meta(
        "int", "A time jump resets the predictor when the node clock went back with the "
        "stamps, or after this many consecutive messages in the new time base (the "
        "ones before are rejected: unconfirmed_jump).", minimum=1, maximum=1000))
    max_propagation_segments: int = field(default=256, metadata=_meta(
        "int", "Work bound per message, in segments (the shortest of rectify_interval, one "
        "nutation period and one rotation): a forecast, the bridge to a measurement "
        "(beyond it: gap reset) and a late command's re-propagation stay within it.",
        minimum=1, maximum=1_000_000))
    max_abs_rate: float = field(default=100.0, metadata=_float(
        "Measured rate components above this are rejected (absurd_magnitude), "
        "rad/s.", unit="rad/s", above=True))
    max_abs_torque: float = field(default=1.0e4, metadata=_float(
        "Torque components above this are rejected (absurd_magnitude), N m; so is a "
        "torque that would drive a rate beyond max_abs_rate within forecast_horizon.",
        unit="N m", above=True))
    stale_warn_after: float = field(default=1.0, metadata=_float(
        "Diagnostics WARN when the last measurement is older than this, s.", unit="s",
        above=True))
    stale_error_after: float = field(default=5.0, metadata=_float(
        "Diagnostics ERROR when the last measurement is older than this, s "
        "(>= stale_warn_after).", unit="s", finite=False))
    history_limit: int = field(default=1000, metadata=_meta(
        "int", "Most rectifications kept for late commands.", minimum=1,
        maximum=1_000_000))
    max_commands: int = field(default=4096, metadata=_meta(
        "int", "Most torque commands kept (planned ones included); more are rejected "
        "(queue_full).", minimum=1, maximum=1_000_000))
    qos_depth: int = field(default=100, metadata=_meta(
        "int", "Depth of the imu subscription (sensor-data QoS) and of torque_cmd: "
        "messages held while the node is busy (100: 0.1 s of a 1 kHz IMU).",
        minimum=1, maximum=100_000, read_only=True))
    rectification: str = field(default="reset", metadata=_meta(
        "str", "Measurement update: reset (restart from the measurement, the paper's "
        "rectification), weighted (per-component Kalman blend of the prediction and "
        "the measurement) or filter (error-state Kalman filter with the full covariance, "
        "see attitude_predictor.core.online.update).",
        choices=RECTIFICATIONS))
    rate_process_noise: float = field(default=RATE_PROCESS_NOISE, metadata=_float(
        "weighted, filter: random-walk density of the rates the model misses "
        "(unmodelled torque), rad/s/sqrt(s), >= 0.", unit="rad/s/sqrt(s)"))
    rate_measurement_stddev: float = field(default=1.0e-3, metadata=_float(
        "weighted, filter: gyro noise stddev used when angular_velocity_covariance is "
        "not provided (covariance[0] == -1 or all zero), rad/s, > 0.", unit="rad/s",
        above=True))
    attitude_process_noise: float = field(default=ATTITUDE_PROCESS_NOISE, metadata=_float(
        "weighted, filter: random-walk density of the attitude the model misses, "
        "rad/sqrt(s), >= 0.", unit="rad/sqrt(s)"))
    attitude_measurement_stddev: float = field(default=1.0e-2, metadata=_float(
        "weighted, filter: orientation noise stddev used when orientation_covariance is "
        "all zero, rad, > 0.", unit="rad", above=True))
    gate_probability: float = field(default=0.999, metadata=_meta(
        "float", "filter: probability of the chi-square gate on the innovation; a "
        "measurement beyond its quantile is refused (innovation_outlier); 1 = no gate.",
        minimum=0.0, maximum=1.0, above=True))
    estimate_gyro_bias: bool = field(default=False, metadata=_meta(
        "bool", "filter: estimate a constant gyro bias (needs orientation measurements "
        "for the spin-axis component). Changing it re-initialises the predictor.",
        physics=True))
    gyro_bias_stddev: float = field(default=1.0e-3, metadata=_float(
        "filter: initial 1-sigma of each gyro bias component, rad/s, > 0.", unit="rad/s",
        above=True))
    inertia_stddev: tuple[float, ...] = field(default=(0.0,), metadata=_meta(
        "float_array", "Forecast uncertainty: inertia 1-sigma, one relative number (each "
        "principal moment independently) or 3 kg m^2 (one per principal moment); "
        "0 = exact. Non-zero uncertainty inputs give the forecast a covariance.",
        unit="1 or kg m^2", length=(1, 3)))
    torque_magnitude_stddev: float = field(default=0.0, metadata=_float(
        "Forecast uncertainty: relative 1-sigma of each commanded torque's magnitude "
        "(scaled by 1 + e), >= 0.", unit="1"))
    torque_direction_stddev: float = field(default=0.0, metadata=_float(
        "Forecast uncertainty: 1-sigma of each of the two components perpendicular to a "
        "commanded torque of the small rotation that turns it, rad, >= 0.", unit="rad"))
    attitude_tolerance_rad: float = field(default=0.0, metadata=_float(
        "Automatic order choice: largest estimated attitude error of a forecast, "
        "rad; 0 = off (use rate_order, attitude_order, rectify_interval).",
        unit="rad (0 = off)"))
    rate_tolerance_rad_s: float = field(default=0.0, metadata=_float(
        "Automatic order choice: largest estimated rate error of a forecast, "
        "rad/s; 0 = off.", unit="rad/s (0 = off)"))

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _check_field(f.name, f.metadata,
                                                          getattr(self, f.name)))
        for rule in COUPLED_RULES:
            rule(self)
        try:
            self.make_propagator()
        except ValueError as exc:  # anything the Propagator refuses that we did not name
            raise ConfigError(f"method: {exc}") from None

    # --- construction helpers --------------------------------------------------------------

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any],
                     base: PredictorConfig | None = None) -> PredictorConfig:
        """A config from ``{parameter name: value}`` (a ROS parameter set, a YAML mapping).

        Names not given keep ``base``'s values (defaults when ``base`` is None); an
        unknown name raises :class:`ConfigError`. The mapping is validated as a whole.
        """
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ConfigError(f"{unknown[0]}: unknown parameter (known: "
                              f"{', '.join(sorted(known))})")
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

    def uncertainty(self) -> dict[str, Any]:
        """The inertia and torque arguments of ``propagate()`` these parameters give
        (empty: none): ``inertia_stddev`` (None when all zero), ``torque_stddev``."""
        out: dict[str, Any] = {}
        if any(self.inertia_stddev):
            out["inertia_stddev"] = (self.inertia_stddev[0] if len(self.inertia_stddev) == 1
                                     else self.inertia_stddev)
        if self.torque_magnitude_stddev or self.torque_direction_stddev:
            out["torque_stddev"] = (self.torque_magnitude_stddev, self.torque_direction_stddev)
        return out

    def propagation_settings(self, method: Method | None = None) -> PropagationSettings:
        """The :class:`PropagationSettings` of this configuration (``method`` overrides)."""
        return PropagationSettings(
            method=method or _method(self.method), rate_order=self.rate_order,
            attitude_order=self.attitude_order,
            rectify_interval=self.propagator_rectify_interval,
            spin_axis=self.spin_axis, eps_max=self.eps_max)

    def make_propagator(self, method: Method | None = None) -> Propagator:
        """The :class:`Propagator` for these settings (``method`` overrides)."""
        return Propagator(self.inertia, settings=self.propagation_settings(method))


def _method(name: str) -> Method:
    return "numerical" if name == "numerical" else "perturbation"


# --- table-driven field rules ------------------------------------------------------------------


def _is_number(value: Any) -> bool:
    return (isinstance(value, (int, float, np.integer, np.floating))
            and not isinstance(value, (bool, np.bool_)))


def _choice_words(choices: tuple[str, ...]) -> str:
    return choices[0] if len(choices) == 1 else f"{', '.join(choices[:-1])} or {choices[-1]}"


def _check_field(name: str, meta: Mapping[str, Any], value: Any) -> Any:
    """``value`` checked against its row of the table and normalised."""
    kind: ParameterKind = meta["kind"]
    if kind == "bool":
        if not isinstance(value, (bool, np.bool_)):
            raise ConfigError(f"{name}: must be true or false, got {value!r}")
        return bool(value)
    if kind == "str":
        if isinstance(value, bool):
            raise ConfigError(f"{name}: must be a string, got {value!r} (YAML reads a bare "
                              "y, n, yes, no, on, off as true/false: quote it)")
        if not isinstance(value, str):
            raise ConfigError(f"{name}: must be a string, got {value!r}")
        choices = meta["choices"]
        if choices and value not in choices:
            raise ConfigError(f"{name}: must be {_choice_words(choices)}, got {value!r}")
        return value
    if kind == "int":
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            raise ConfigError(f"{name}: must be an integer, got {value!r}")
        low, high = meta["minimum"], meta["maximum"]
        if not low <= value <= high:
            raise ConfigError(f"{name}: must be an integer {low}..{high}, got {value}")
        return int(value)
    if kind == "float":
        if not _is_number(value):
            raise ConfigError(f"{name}: must be a number, got {value!r}")
        number = float(value)
        _check_range(name, meta, number)
        return number
    return _check_array(name, meta, value)


def _check_range(name: str, meta: Mapping[str, Any], number: float) -> None:
    low = meta["minimum"]
    above, finite = meta["above"], meta["finite"]
    unit = f" {meta['unit']}" if meta["unit"] else ""
    ok = not math.isnan(number) and (number > low if above else number >= low)
    if finite:
        ok = ok and math.isfinite(number)
    if not ok:
        words = "a finite number" if finite else "a number"
        raise ConfigError(f"{name}: must be {words} {'>' if above else '>='} {low:g}{unit}, "
                          f"got {number}")
    high = meta["maximum"]
    if high is not None and number > high:
        raise ConfigError(f"{name}: must be a number <= {high:g}{unit}, got {number}")


def _check_array(name: str, meta: Mapping[str, Any], value: Any) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise ConfigError(f"{name}: must be a list of numbers, got {value!r}")
    items = list(value)
    if not all(_is_number(v) for v in items):
        raise ConfigError(f"{name}: must be a list of numbers, got {items!r}")
    numbers = tuple(float(v) for v in items)
    if not all(math.isfinite(v) for v in numbers):
        raise ConfigError(f"{name}: must be finite numbers, got {list(numbers)}")
    if meta["length"] == (4,):
        return _unit_quaternion(name, numbers)
    if meta["length"] and len(numbers) not in meta["length"]:
        raise ConfigError(f"{name}: must be {' or '.join(map(str, meta['length']))} numbers, "
                          f"got {len(numbers)}")
    if name == "inertia_stddev" and min(numbers) < 0.0:
        raise ConfigError(f"{name}: must be numbers >= 0, got {list(numbers)}")
    return numbers


def _unit_quaternion(name: str, q: tuple[float, ...]) -> tuple[float, ...]:
    if len(q) != 4:
        raise ConfigError(f"{name}: must be 4 numbers (x y z w), got {len(q)}")
    norm = math.sqrt(sum(v * v for v in q))
    if abs(norm - 1.0) > _PARAMETER_UNIT_TOLERANCE:
        raise ConfigError(f"{name}: must be a unit quaternion (x y z w, norm within "
                          f"{_PARAMETER_UNIT_TOLERANCE} of 1), got norm {norm:.6g}")
    return tuple(v / norm for v in q)


# --- coupled rules -----------------------------------------------------------------------------


def _coupled(name: str, rule: str, value: Any, partners: str) -> ConfigError:
    return ConfigError(f"{name}: must be {rule}, got {value}; set {partners} in one call "
                       "to change them together")


def _inertia_rules(c: PredictorConfig) -> None:
    try:
        body = RigidBody.from_inertia(c.inertia)
    except InertiaError as exc:
        raise ConfigError(f"inertia: {exc}") from None
    if len(c.inertia) not in (3, 9):
        raise ConfigError(f"inertia: must be 3 or 9 numbers, got {len(c.inertia)}")
    if c.spin_axis != "auto" and c.method == "perturbation":
        frame = body.paper_frame(body.spin_index(np.zeros(3), c.spin_axis))
        if frame.spin_kind == "intermediate":
            raise ConfigError(
                f"spin_axis: {c.spin_axis} is the intermediate principal axis "
                f"(moments {body.moments.tolist()} kg m^2): spin about it is unstable and "
                "outside the perturbation theory; choose another axis or method numerical "
                "(set spin_axis, inertia and method in one call to change them together)")


def _frame_rules(c: PredictorConfig) -> None:
    for name in ("body_frame_id", "inertial_frame_id"):
        if not getattr(c, name):
            raise ConfigError(f"{name}: must not be empty, got ''")
    if c.body_frame_id == c.inertial_frame_id:
        raise ConfigError(f"inertial_frame_id: must differ from body_frame_id "
                          f"({c.body_frame_id!r}), got {c.inertial_frame_id!r}")
    if c.imu_frame_id in (c.body_frame_id, c.inertial_frame_id):
        raise ConfigError(f"imu_frame_id: must differ from the body and inertial frames, "
                          f"got {c.imu_frame_id!r}")
    if not c.imu_frame_id and quat.angle_between(quat.IDENTITY, c.imu_to_body) > 1e-12:
        raise ConfigError("imu_to_body: a rotation other than identity needs imu_frame_id "
                          "(the frame of the IMU messages it applies to), got "
                          f"{list(c.imu_to_body)}")


def _forecast_rules(c: PredictorConfig) -> None:
    if c.forecast_step > c.forecast_horizon:
        raise _coupled("forecast_step", f"<= forecast_horizon ({c.forecast_horizon} s)",
                       c.forecast_step, "forecast_step and forecast_horizon")
    if c.forecast_horizon / c.forecast_step + 1 > MAX_FORECAST_POINTS:
        raise _coupled("forecast_step", f"at most {MAX_FORECAST_POINTS} points over "
                       f"forecast_horizon {c.forecast_horizon} s", c.forecast_step,
                       "forecast_step and forecast_horizon")
    interval = c.rectify_interval
    if 0.0 < interval < math.inf and c.forecast_horizon / interval > c.max_propagation_segments:
        raise _coupled("rectify_interval", f">= forecast_horizon / max_propagation_segments "
                       f"({c.forecast_horizon / c.max_propagation_segments:g} s)", interval,
                       "rectify_interval, forecast_horizon and max_propagation_segments")


def _ordering_rules(c: PredictorConfig) -> None:
    if c.spin_rate_max <= c.spin_rate_min:
        raise _coupled("spin_rate_max", f"> spin_rate_min ({c.spin_rate_min} rad/s)",
                       c.spin_rate_max, "spin_rate_min and spin_rate_max")
    reach = c.max_command_latency + c.future_tolerance
    if c.time_jump_threshold < reach:
        raise _coupled("time_jump_threshold", ">= max_command_latency + future_tolerance "
                       f"({reach} s) so that a late command is not taken for a time jump",
                       c.time_jump_threshold,
                       "time_jump_threshold, max_command_latency and future_tolerance")
    if c.stale_error_after < c.stale_warn_after:
        raise _coupled("stale_error_after", f">= stale_warn_after ({c.stale_warn_after} s)",
                       c.stale_error_after, "stale_warn_after and stale_error_after")


COUPLED_RULES: tuple[Callable[[PredictorConfig], None], ...] = (
    _inertia_rules, _frame_rules, _forecast_rules, _ordering_rules)

PARAMETERS: tuple[ParameterSpec, ...] = tuple(
    ParameterSpec(name=f.name, kind=f.metadata["kind"], default=f.default,
                  description=f.metadata["description"], minimum=f.metadata["minimum"],
                  maximum=f.metadata["maximum"], read_only=f.metadata["read_only"],
                  unit=f.metadata["unit"], choices=f.metadata["choices"],
                  physics=f.metadata["physics"])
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
