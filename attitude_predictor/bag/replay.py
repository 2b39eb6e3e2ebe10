"""``attitude-predictor replay``: any bag through the predictor, scored against its truth.

* **Input**: a rosbag2 bag (a folder with ``metadata.yaml``, mcap or sqlite3 storage, or
  a bare ``.mcap`` / ``.db3`` file) read with ``rosbags``. The IMU
  (``sensor_msgs/msg/Imu``), torque (``geometry_msgs/msg/WrenchStamped``, optional) and
  truth (``nav_msgs/msg/Odometry``, optional) topics are the given ones (``none``:
  no torque / no truth), else ``/imu``, ``/torque_cmd`` when present with that type,
  else the only topic of the type (more than one: an error naming them). The truth is
  ``/truth`` by name or the topic given: another Odometry topic (wheel odometry, a
  filter's estimate) is never taken for the truth; a note names it and says how to
  use it. Only CDR serialization is read; every message of the topics read must
  arrive (a shortfall against the bag's own counts is a corrupt bag).
* **Predictor**: :class:`attitude_predictor.core.online.OnlinePredictor`, the class
  ``predictor_node`` runs, fed through the same message adapters
  (:func:`attitude_predictor.ros.conversions.feed_imu` / ``feed_torque``) in record order
  with "now" = the record time (integer ns), so the stamp, rejection and forecast-throttling rules
  are the node's. Parameters: the built-in defaults (= ``config/predictor.yaml``), then
  the bag's own ``custom_data`` (inertia and frame ids written by ``record``), then
  ``--params``, then ``--inertia``; ``forecast_horizon`` is extended to the largest
  horizon scored.
* **Scoring** (:mod:`attitude_predictor.evaluation.scoring`): every forecast at every horizon
  against the truth, or, without truth, the rates against the later accepted IMU
  measurements (attitude not scored).
* ``--through-node`` (:mod:`attitude_predictor.bag.through_node`): the same, but through
  a real ``predictor_node`` on sim time; ``--write-bag OUT``: the input bag plus the
  predictor's outputs as a new mcap bag: ``/attitude_predictor/{forecast,
  spin_rate_forecast,attitude,odometry}``, the predicted attitude on ``/tf`` (inertial
  frame -> ``<body_frame_id>_predicted``) and the predictor's ``/diagnostics``.

Every failure is a :class:`ReplayError` with one line saying what is wrong.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Mapping, Sequence
from contextlib import suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from attitude_predictor.bag import messages as m
from attitude_predictor.bag.output import (
    DIAGNOSTICS_TOPIC,
    NODE_NAME,
    OUTPUT_TOPICS,
    PREDICTED_FRAME_SUFFIX,
    TF_TOPIC,
    OfflineOutputs,
    OutputBag,
)
from attitude_predictor.bag.source import BagSource, ReplayError, decode_message, open_bag
from attitude_predictor.bag.staging import CUSTOM_PREFIX
from attitude_predictor.bag.topics import (
    DEFAULT_TOPICS,
    NONE,
    ROLE_TYPES,
    TopicChoice,
    select_topics,
)
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.online import (
    IMU,
    NON_FINITE,
    TORQUE,
    ZERO_QUATERNION,
    ZERO_QUATERNION_NORM,
    Counters,
    Forecast,
    InputCounters,
    OnlinePredictor,
    PredictorConfig,
)
from attitude_predictor.core.yamlio import YamlError, load_ros_params_yaml, load_yaml
from attitude_predictor.evaluation.scoring import ForecastRecord, Reference, Scorer

__all__ = [
    "DEFAULT_HORIZONS",
    "DEFAULT_TOPICS",
    "DIAGNOSTICS_TOPIC",
    "NODE_NAME",
    "NONE",
    "OUTPUT_TOPICS",
    "PREDICTED_FRAME_SUFFIX",
    "REJECTION_FIXES",
    "ROLE_TYPES",
    "TF_TOPIC",
    "BagSource",
    "OutputBag",
    "Progress",
    "ReplayError",
    "ReplayResult",
    "TopicChoice",
    "TruthCollector",
    "build_config",
    "decode_message",
    "forecast_record",
    "imu_rejection_error",
    "load_params",
    "open_bag",
    "parse_horizons",
    "replay_offline",
    "select_topics",
]

DEFAULT_HORIZONS = (1.0, 10.0, 60.0)
# What to set when every IMU message is refused for a reason (the predictor's parameters).
REJECTION_FIXES = {
    "wrong_frame": "set imu_frame_id (and imu_to_body) to the IMU's frame, or body_frame_id "
                   "to the frame the messages are in",
    "absurd_magnitude": "raise max_abs_rate if the rates are real",
    "future_stamp": "raise future_tolerance, or check the stamps against the record time",
    "non_finite": "the IMU messages hold NaN or inf: the bag's data is unusable",
    "zero_quaternion": "the orientation is a zero quaternion: set orientation_covariance[0] "
                       "to -1 in the source, or use an IMU topic with orientation",
    "out_of_order": "the stamps go backwards: check the IMU driver's clock",
    "duplicate_stamp": "every stamp repeats: check the IMU driver's clock",
}
_PROGRESS_EVERY = 200  # messages between progress updates


# --- progress ----------------------------------------------------------------------------------


class Progress:
    """A one-line progress bar on ``stream`` (stderr), shown only when it is a terminal."""

    def __init__(self, total: int, *, label: str, stream: TextIO | None = None,
                 enabled: bool | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = (self.stream.isatty() if enabled is None else enabled) and total > 0
        self.total, self.label, self.done = total, label, 0
        self._shown = -1

    def update(self, done: int) -> None:
        self.done = done
        if not self.enabled:
            return
        fraction = min(1.0, done / self.total)
        permille = int(1000 * fraction)
        if permille == self._shown:
            return
        self._shown = permille
        bar = "#" * int(30 * fraction)
        self.stream.write(f"\r{self.label} [{bar:<30}] {100 * fraction:5.1f}% "
                          f"{done}/{self.total}")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


# --- options -----------------------------------------------------------------------------------


def parse_horizons(text: str) -> list[float]:
    """``"1,10,60"`` -> ``[1.0, 10.0, 60.0]`` (positive, finite, sorted, unique)."""
    parts = [p for p in text.replace(",", " ").split() if p]
    if not parts:
        raise ReplayError("--horizons: give at least one horizon in seconds, e.g. 1,10,60")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ReplayError(f"--horizons: not a list of numbers: {text!r}") from None
    bad = [v for v in values if not (math.isfinite(v) and v > 0.0)]
    if bad:
        raise ReplayError(f"--horizons: horizons must be finite and > 0 s, got {bad[0]:g}")
    return sorted(set(values))


def load_params(path: str | Path) -> dict[str, Any]:
    """The ``attitude_predictor`` (or ``/**``) ``ros__parameters`` of a ROS params file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ReplayError(f"cannot read params file {p}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ReplayError(f"params file {p} is not a text file") from None
    try:  # typed as rcl types a params file; bounded size, nesting, no aliases
        data = load_ros_params_yaml(text, source=f"params file {p}")
    except YamlError as exc:
        raise ReplayError(str(exc)) from None
    if not isinstance(data, dict):
        raise ReplayError(f"params file {p}: expected 'attitude_predictor: ros__parameters: "
                          "{...}'")
    values: dict[str, Any] = {}
    found = False
    for key in sorted(data, key=lambda k: 0 if k == "/**" else 1):
        name = str(key)
        if name in ("/**", NODE_NAME, f"/{NODE_NAME}") or name.endswith(f"/{NODE_NAME}"):
            section = data[key]
            params = section.get("ros__parameters") if isinstance(section, dict) else None
            if not isinstance(params, dict):
                raise ReplayError(f"params file {p}: {name} has no 'ros__parameters' mapping")
            values.update(params)
            found = True
    if not found:
        raise ReplayError(f"params file {p} has no 'attitude_predictor' (or '/**') section; "
                          f"it has: {', '.join(map(str, data)) or 'nothing'}")
    return values


def build_config(*, params: Mapping[str, Any] | None, inertia: Sequence[float] | None,
                 bag_custom: Mapping[str, str] | None, horizons: Sequence[float],
                 notes: list[str] | None = None) -> PredictorConfig:
    """The predictor configuration (precedence in the module doc); raises ReplayError."""
    known = set(PredictorConfig().as_parameters())
    values: dict[str, Any] = {}
    custom = dict(bag_custom or {})
    if CUSTOM_PREFIX + "inertia" in custom:
        with suppress(TypeError, ValueError):  # YamlError is a ValueError
            values["inertia"] = [float(v) for v in load_yaml(custom[CUSTOM_PREFIX
                                                                    + "inertia"])]
    for frame in ("body_frame_id", "inertial_frame_id"):
        if CUSTOM_PREFIX + frame in custom:
            values[frame] = custom[CUSTOM_PREFIX + frame]
    if values and notes is not None:
        notes.append(f"using {', '.join(sorted(values))} from the bag's metadata")
    for name, value in (params or {}).items():
        if name in known:
            values[name] = value
        elif name != "use_sim_time" and notes is not None:
            notes.append(f"ignoring unknown parameter {name!r} (as predictor_node does)")
    if inertia is not None:
        values["inertia"] = list(inertia)
    try:
        config = PredictorConfig.from_mapping(values)
    except ValueError as exc:
        raise ReplayError(f"invalid predictor parameter: {exc}") from None
    longest = max(horizons)
    if longest > config.forecast_horizon:
        try:
            config = config.replace(forecast_horizon=longest)
        except ValueError as exc:
            origin = ("--params" if "forecast_step" in values else "the default")
            raise ReplayError(
                f"--horizons: the longest horizon, {longest:g} s, needs forecasts that far "
                f"ahead, which at forecast_step {config.forecast_step:g} s ({origin}) is not "
                f"allowed ({exc}); give shorter --horizons or a larger forecast_step in "
                "--params") from None
    return config


def imu_rejection_error(imu_topic: str, summary: Mapping[str, Any]) -> str | None:
    """The one-line error when no IMU message was accepted (None when some were):
    the main rejection reason, its count and the parameter that fixes it."""
    if summary.get("accepted", 0) or not summary.get("count", 0):
        return None
    rejected = dict(summary.get("rejected") or {})
    if not rejected:
        return (f"none of the {summary['count']} {imu_topic} messages was accepted by the "
                "predictor")
    reason, count = max(rejected.items(), key=lambda kv: kv[1])
    others = ", ".join(f"{k} {v}" for k, v in sorted(rejected.items()) if k != reason)
    fix = REJECTION_FIXES.get(reason, f"see rejected.{reason} in the README's table of "
                                      "what the predictor refuses")
    return (f"every {imu_topic} message was refused: {reason} {count} of "
            f"{summary['count']}{f' (also {others})' if others else ''}; {fix} "
            "(--params FILE)")


# --- the reference -----------------------------------------------------------------------------


@dataclass
class TruthCollector:
    """Truth (``nav_msgs/Odometry``) samples: stamp, body rates, attitude; bad ones counted."""

    times: list[float] = field(default_factory=list)
    omega: list[list[float]] = field(default_factory=list)
    quaternion: list[list[float]] = field(default_factory=list)
    count: int = 0
    rejected: dict[str, int] = field(default_factory=dict)

    def add(self, msg: Any) -> None:
        self.count += 1
        t = m.stamp_seconds(msg.header.stamp)
        w = msg.twist.twist.angular
        q = msg.pose.pose.orientation
        rates = [float(w.x), float(w.y), float(w.z)]
        att = np.array([float(q.x), float(q.y), float(q.z), float(q.w)])
        if not (math.isfinite(t) and all(map(math.isfinite, rates))
                and np.all(np.isfinite(att))):
            self.rejected[NON_FINITE] = self.rejected.get(NON_FINITE, 0) + 1
            return
        norm = float(np.linalg.norm(att))
        if norm < ZERO_QUATERNION_NORM:
            self.rejected[ZERO_QUATERNION] = self.rejected.get(ZERO_QUATERNION, 0) + 1
            return
        self.times.append(t)
        self.omega.append(rates)
        self.quaternion.append((att / norm).tolist())

    def reference(self) -> Reference:
        return Reference.from_samples(self.times, self.omega, self.quaternion)

    def summary(self) -> dict[str, Any]:
        return {"count": self.count, "accepted": len(self.times), "rejected": dict(self.rejected)}


def imu_body_rates(msg: Any, config: PredictorConfig) -> tuple[float, list[float]]:
    """(stamp, body-frame rates) of an IMU message (rotated by ``imu_to_body`` when the
    message is in ``imu_frame_id``), for scoring against later measurements."""
    from attitude_predictor.ros import conversions as conv

    values = conv.imu_input(msg)
    rates = np.asarray(values.rates, dtype=np.float64)
    if config.imu_frame_id and values.frame_id == config.imu_frame_id:
        rates = quat.rotate(config.imu_to_body, rates)
    stamp = math.nan if values.stamp_ns is None else values.stamp_ns / 1e9
    return stamp, [float(v) for v in rates]


def forecast_record(forecast: Forecast) -> ForecastRecord:
    """The arrays of a core :class:`Forecast` that are scored."""
    return ForecastRecord(epoch=forecast.epoch, times=forecast.times,
                          quaternion=forecast.quaternion, omega=forecast.omega,
                          spin_rate=forecast.spin_rate, spin_axis=forecast.spin_axis,
                          rate_covariance=forecast.rate_covariance,
                          attitude_covariance=forecast.attitude_covariance)


def input_summary(counters: InputCounters) -> dict[str, Any]:
    return {"count": counters.count, "accepted": counters.accepted,
            "rejected": dict(sorted(counters.rejected.items()))}


# --- offline replay ----------------------------------------------------------------------------


@dataclass
class ReplayResult:
    """What a replay gives the report: per-topic counts, scorer, reference, the config."""

    config: PredictorConfig
    topics: TopicChoice
    messages: dict[str, Any]
    scorer: Scorer
    reference: Reference
    reference_kind: str  # "truth" or "imu"
    first_axis: np.ndarray[Any, np.dtype[np.float64]] | None
    origin: float
    mode: str
    records: list[ForecastRecord] = field(default_factory=list)


def replay_offline(
    source: BagSource,
    topics: TopicChoice,
    config: PredictorConfig,
    *,
    horizons: Sequence[float],
    output: OutputBag | None = None,
    keep_records: bool = False,
    progress: Progress | None = None,
    on_forecast: Callable[[ForecastRecord], None] | None = None,
) -> ReplayResult:
    """Feed the bag through an :class:`OnlinePredictor` and collect what is scored."""
    from attitude_predictor.ros import conversions as conv

    predictor = OnlinePredictor(config)
    predictor.warm_up()
    scorer = Scorer(horizons)
    truth = TruthCollector()
    imu_times: list[float] = []
    imu_rates: list[list[float]] = []
    records: list[ForecastRecord] = []
    outputs = OfflineOutputs(output, config) if output is not None else None
    first_axis = None
    origin: float | None = None
    wanted = None if output is not None else [t for t in topics.as_dict().values() if t]
    done = 0
    for connection, timestamp, data in source.messages(wanted):
        done += 1
        if progress is not None and done % _PROGRESS_EVERY == 0:
            progress.update(done)
        if origin is None:
            origin = timestamp * 1e-9
        if output is not None:
            output.copy(connection, timestamp, data)
        topic = connection.topic
        if outputs is not None:
            outputs.advance(predictor, timestamp)  # timer ticks before this message
        if topic == topics.imu:
            msg = decode_message(data, m.IMU, topic, timestamp)
            outcome = conv.feed_imu(predictor, msg, now_ns=timestamp)
            if outcome.accepted:
                stamp, rates = imu_body_rates(msg, config)
                imu_times.append(stamp)
                imu_rates.append(rates)
                if outcome.forecast_due:
                    forecast = predictor.forecast()
                    if forecast is not None:
                        record = forecast_record(forecast)
                        if first_axis is None:
                            first_axis = record.spin_axis
                        scorer.add(record)
                        if keep_records:
                            records.append(record)
                        if on_forecast is not None:
                            on_forecast(record)
                        if outputs is not None:
                            outputs.forecast(forecast, timestamp)
        elif topic == topics.torque:
            conv.feed_torque(predictor, decode_message(data, m.WRENCH_STAMPED, topic, timestamp),
                             now_ns=timestamp)
        elif topic == topics.truth:
            truth.add(decode_message(data, m.ODOMETRY, topic, timestamp))
    if progress is not None:
        progress.update(done)
    return replay_result(config, topics, counters=predictor.counters(), truth=truth,
                         imu_times=imu_times, imu_rates=imu_rates, scorer=scorer,
                         first_axis=first_axis, origin=origin, mode="offline",
                         records=records)


def replay_result(
    config: PredictorConfig,
    topics: TopicChoice,
    *,
    counters: Counters,
    truth: TruthCollector,
    imu_times: list[float],
    imu_rates: list[list[float]],
    scorer: Scorer,
    first_axis: np.ndarray[Any, np.dtype[np.float64]] | None,
    origin: float | None,
    mode: str,
    records: list[ForecastRecord],
) -> ReplayResult:
    """The :class:`ReplayResult` of a finished replay (offline or through the node).

    Per-topic counts from the predictor's ``counters`` (and the truth collector); the
    reference is the truth when the bag had any, else the accepted IMU rates.
    """
    messages: dict[str, Any] = {topics.imu: input_summary(counters.inputs[IMU])}
    if topics.torque is not None:
        messages[topics.torque] = input_summary(counters.inputs[TORQUE])
    if topics.truth is not None:
        messages[topics.truth] = truth.summary()
    if topics.truth is not None and truth.times:
        reference, kind = truth.reference(), "truth"
    else:
        reference, kind = Reference.from_samples(imu_times, imu_rates, None), "imu"
    return ReplayResult(config=config, topics=topics, messages=messages, scorer=scorer,
                        reference=reference, reference_kind=kind, first_axis=first_axis,
                        origin=origin if origin is not None else 0.0, mode=mode,
                        records=records)
