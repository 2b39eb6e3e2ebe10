"""The parameter tables of the three nodes, one row per parameter (:class:`~attitude_predictor.
ros.params.Param`): the predictor's is its configuration's field metadata
(:class:`~attitude_predictor.core.online.PredictorConfig`) plus the node's own parameters;
the simulator's and the torque profile's are written here. Declaration, validation, the
shipped ``config/*.yaml`` and the README tables all come from them
(:mod:`attitude_predictor.ros.params`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from attitude_predictor.core.online import PredictorConfig
from attitude_predictor.ros.params import MAX_TIME, Param

__all__ = [
    "PREDICTOR_COUPLINGS",
    "PREDICTOR_NODE_PARAMETERS",
    "SIMULATOR",
    "SIMULATOR_COUPLINGS",
    "TORQUE_PROFILE",
    "predictor_table",
]


# --- the predictor's table -------------------------------------------------------------------

# Units of the predictor's fields (the metadata states them in the descriptions).
_PREDICTOR_UNITS = {
    "inertia": "kg m^2", "rectify_interval": "s", "forecast_horizon": "s",
    "forecast_step": "s", "forecast_rate": "Hz", "publish_rate": "Hz",
    "spin_rate_min": "rad/s", "spin_rate_max": "rad/s", "max_command_latency": "s",
    "max_command_lead": "s", "future_tolerance": "s", "time_jump_threshold": "s",
    "max_abs_rate": "rad/s", "max_abs_torque": "N m", "stale_warn_after": "s",
    "stale_error_after": "s", "rate_process_noise": "rad/s/sqrt(s)",
    "rate_measurement_stddev": "rad/s", "attitude_process_noise": "rad/sqrt(s)",
    "attitude_measurement_stddev": "rad", "attitude_tolerance_rad": "rad",
    "rate_tolerance_rad_s": "rad/s"}
_PREDICTOR_CHOICES = {"spin_axis": ("auto", "x", "y", "z"),
                      "method": ("perturbation", "numerical"),
                      "rectification": ("reset", "weighted")}
# (inertia: the configuration states its own rule, "3 principal moments or ...")
_PREDICTOR_SIZES = {"initial_attitude": (4,), "imu_to_body": (4,), "inertia_stddev": (1, 3)}
# Node-level limits beyond the configuration's own rules: a timer period must fit the
# middleware's int64 nanoseconds and stay a useful output rate.
_PREDICTOR_NODE_LIMITS: dict[str, dict[str, Any]] = {
    "publish_rate": {"minimum": 1.0e-3, "maximum": 1.0e4, "open_minimum": False}}

#: The predictor node's own parameters (not part of the predictor's configuration).
PREDICTOR_NODE_PARAMETERS: tuple[Param, ...] = (
    Param("preview_horizons", "float_array", (1.0, 10.0),
          "Publish on ~/preview/horizon_<H in ms>ms, at publish_rate, the prediction for "
          "now + H for each H (nav_msgs/Odometry stamped with the time it predicts); "
          "empty: none.", unit="s", minimum=1.0e-3, maximum=1.0e6, startup_only=True),
    Param("hardware_id", "str", "",
          "hardware_id of the /diagnostics statuses; empty: the node's name.",
          read_only=True),
    Param("diagnostics_period", "float", 1.0,
          "Period of /diagnostics on the node clock (sim time: seconds of sim time).",
          unit="s", minimum=0.01, maximum=3600.0),
    Param("forecast_thread", "bool", False,
          "Compute and publish forecasts and the published states on a thread of the "
          "node's (the compiled kernels release the GIL); false: on the executor thread "
          "once no measurement is queued. Equal latency on 2 cores (README).",
          read_only=True),
)
PREDICTOR_COUPLINGS: tuple[frozenset[str], ...] = (
    frozenset({"stale_warn_after", "stale_error_after"}),
    frozenset({"spin_rate_min", "spin_rate_max"}),
    frozenset({"forecast_step", "forecast_horizon"}),
    frozenset({"time_jump_threshold", "max_command_latency", "future_tolerance"}),
    frozenset({"rate_order", "attitude_order", "method"}),
    frozenset({"imu_frame_id", "imu_to_body"}),
    frozenset({"spin_axis", "inertia", "method"}),
)


def predictor_table() -> tuple[Param, ...]:
    """The predictor node's parameters: the configuration's fields, then the node's own."""
    out = []
    for f in dataclasses.fields(PredictorConfig):
        meta = f.metadata
        limits = _PREDICTOR_NODE_LIMITS.get(f.name, {})
        out.append(Param(
            name=f.name, kind=meta["kind"], default=f.default,
            description=meta["description"], unit=meta.get("unit", _PREDICTOR_UNITS.get(
                f.name, "")),
            minimum=limits.get("minimum", meta["minimum"]),
            maximum=limits.get("maximum", meta["maximum"]),
            open_minimum=limits.get("open_minimum", False),
            sizes=_PREDICTOR_SIZES.get(f.name, ()),
            choices=tuple(meta.get("choices", _PREDICTOR_CHOICES.get(f.name, ()))),
            read_only=meta["read_only"], startup_only=meta["read_only"],
            physics=meta["physics"]))
    return (*out, *PREDICTOR_NODE_PARAMETERS)


# --- the simulator's and the torque profile's tables -----------------------------------------

SIMULATOR: tuple[Param, ...] = (
    Param("inertia", "float_array", (100.0, 150.0, 185.42),
          "Inertia in the body frame: 3 principal moments or 9 tensor numbers (row-major). "
          "A change takes effect at once; the state is kept.", unit="kg m^2", sizes=(3, 9),
          physics=True),
    Param("initial_rates", "float_array", (0.0, 0.0, 1.1519173063162573),
          "Body rates at start_time, body frame.", unit="rad/s", sizes=(3,),
          startup_only=True, physics=True),
    Param("initial_attitude", "float_array", (0.0, 0.0, 0.0, 1.0),
          "Attitude at start_time, quaternion x y z w rotating body into inertial.",
          sizes=(4,), startup_only=True, physics=True),
    Param("body_frame_id", "str", "base_link",
          "Body frame: frame_id of imu, child_frame_id of truth.", read_only=True,
          startup_only=True),
    Param("inertial_frame_id", "str", "inertial",
          "Inertial frame: frame_id of truth (REP-105 defines none for space).",
          read_only=True, startup_only=True),
    Param("imu_rate", "float", 50.0, "IMU rate, of simulation time (0: no imu).", unit="Hz",
          minimum=0.0, maximum=10_000.0),
    Param("truth_rate", "float", 50.0, "Truth rate, of simulation time (0: no truth).",
          unit="Hz", minimum=0.0, maximum=10_000.0),
    Param("clock_rate", "float", 100.0,
          "Least /clock rate with publish_clock, of simulation time.", unit="Hz",
          minimum=0.001, maximum=10_000.0),
    Param("angular_velocity_stddev", "float", 0.0005,
          "Gyro white noise per axis (covariance diagonal = its square).", unit="rad/s",
          minimum=0.0, maximum=10.0),
    Param("gyro_bias", "float_array", (0.0, 0.0, 0.0),
          "Constant gyro bias, body frame (not in the covariance).", unit="rad/s",
          sizes=(3,)),
    Param("orientation_stddev", "float", 0.001,
          "Orientation noise per axis of a small random rotation; < 0: the IMU gives no "
          "orientation (orientation_covariance[0] = -1).", unit="rad", minimum=-1.0,
          maximum=math.pi),
    Param("seed", "int", 0, "Seed of the IMU noise: the same seed gives the same noise.",
          minimum=0, maximum=2**31 - 1, startup_only=True),
    Param("publish_clock", "bool", False,
          "Own simulation time: run at real_time_factor and publish /clock.",
          startup_only=True),
    Param("real_time_factor", "float", 1.0,
          "Simulation seconds per wall second with publish_clock.", minimum=0.001,
          maximum=10_000.0),
    Param("start_time", "float", 1.0,
          "Simulation time of the first step with publish_clock (> 0 advised: ROS reads a "
          "zero time as 'no clock yet').", unit="s", minimum=0.0, maximum=MAX_TIME,
          startup_only=True),
    Param("max_abs_torque", "float", 1.0e4,
          "Torque components above this are refused (absurd_magnitude), as the predictor "
          "does.", unit="N m", minimum=0.0, maximum=1.0e9, open_minimum=True),
)
SIMULATOR_COUPLINGS: tuple[frozenset[str], ...] = (
    frozenset({"imu_rate", "truth_rate"}),)

TORQUE_PROFILE: tuple[Param, ...] = (
    Param("scenario", "str", "scenarios/geos1_manoeuvre.yaml",
          "Scenario YAML file: a path, or one under the package's config folder.",
          startup_only=True),
    Param("variant", "str", "",
          "Name of one of the scenario's variants; empty: the scenario itself.",
          startup_only=True),
    Param("start_time", "float", -1.0,
          "Node-clock time of scenario t = 0; < 0: the clock's time at start.", unit="s",
          minimum=-1.0, maximum=MAX_TIME, startup_only=True),
    Param("lead_time", "float", 0.0,
          "Publish each command this many seconds before its stamp (a planned manoeuvre).",
          unit="s", minimum=0.0, maximum=1.0e6),
    Param("body_frame_id", "str", "base_link", "Body frame: frame_id of the commands.",
          read_only=True, startup_only=True),
)
