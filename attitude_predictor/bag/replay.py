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
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from attitude_predictor.bag import messages as m
from attitude_predictor.bag.bagwriter import BagWriter
from attitude_predictor.bag.staging import CUSTOM_PREFIX, StagedOutputs, StagingError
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
ROLE_TYPES = {"imu": m.IMU, "torque": m.WRENCH_STAMPED, "truth": m.ODOMETRY}
DEFAULT_TOPICS = {"imu": "/imu", "torque": "/torque_cmd", "truth": "/truth"}
NODE_NAME = "attitude_predictor"
# The predictor_node's outputs: topic -> type (private topics of node attitude_predictor).
OUTPUT_TOPICS = {
    f"/{NODE_NAME}/forecast": m.MULTI_DOF_JOINT_TRAJECTORY,
    f"/{NODE_NAME}/spin_rate_forecast": m.JOINT_TRAJECTORY,
    f"/{NODE_NAME}/attitude": m.QUATERNION_STAMPED,
    f"/{NODE_NAME}/odometry": m.ODOMETRY,
}
OUTPUT_DEPTH = 10  # the node's publishers: create_publisher(..., 10)
# --write-bag extras: the predicted attitude as a transform, and the predictor's health.
TF_TOPIC = "/tf"
DIAGNOSTICS_TOPIC = "/diagnostics"
PREDICTED_FRAME_SUFFIX = "_predicted"
DIAGNOSTICS_PERIOD_NS = 1_000_000_000  # the node publishes /diagnostics once a second
NONE = "none"  # --torque-topic none / --truth-topic none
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


class ReplayError(ValueError):
    """A bag, topic, parameter or output that cannot be replayed; one line, no traceback."""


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
        longest = max(horizons)
        if longest > config.forecast_horizon:
            config = config.replace(forecast_horizon=longest)
    except ValueError as exc:
        raise ReplayError(f"invalid predictor parameter: {exc}") from None
    return config


# --- the bag -----------------------------------------------------------------------------------


@dataclass
class BagSource:
    """An open bag: its path, storage, topics (name -> type), counts and connections."""

    path: Path
    storage: str
    reader: Any
    topics: dict[str, str]
    counts: dict[str, int]
    custom: dict[str, str]
    message_count: int

    serialization: dict[str, str] = field(default_factory=dict)
    read: dict[str, int] = field(default_factory=dict)

    def messages(self, topics: Sequence[str] | None = None
                 ) -> Iterator[tuple[Any, int, bytes]]:
        """(connection, record time ns, CDR bytes) in record order; ReplayError on a
        corrupt or truncated bag, or when fewer messages come than the bag's counts say
        (the messages read per topic are in :attr:`read`)."""
        wanted = None if topics is None else set(topics)
        connections = [c for c in self.reader.connections
                       if wanted is None or c.topic in wanted]
        read = self.read = {c.topic: 0 for c in connections}
        n = 0
        try:
            for connection, timestamp, data in self.reader.messages(connections=connections):
                n += 1
                read[connection.topic] += 1
                yield connection, int(timestamp), bytes(data)
        except ReplayError:
            raise
        except Exception as exc:
            raise ReplayError(f"bag {self.path} is corrupt or truncated: reading stopped after "
                              f"{n} messages: {_one_line(exc)}") from None
        short = [f"{read[t]} of {self.counts[t]} {t}" for t in sorted(read)
                 if read[t] < self.counts.get(t, 0)]
        if short:
            raise ReplayError(f"bag {self.path} is corrupt: read only {', '.join(short)} "
                              "messages that its index lists")


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 300 else text[:297] + "..."


def _storage_of(path: Path) -> str:
    if path.is_dir():
        meta = path / "metadata.yaml"
        if not meta.is_file():
            raise ReplayError(f"{path} is not a rosbag2 bag: it has no metadata.yaml")
        try:
            data = load_yaml(meta.read_text(encoding="utf-8"), source=str(meta))
            storage = str(data["rosbag2_bagfile_information"]["storage_identifier"])
        except (OSError, UnicodeDecodeError, YamlError, KeyError, TypeError) as exc:
            raise ReplayError(f"bag {path}: metadata.yaml is unreadable or incomplete "
                              f"({type(exc).__name__})") from None
        if storage not in ("mcap", "sqlite3"):
            raise ReplayError(f"bag {path}: storage {storage!r} is not supported "
                              "(supported: mcap, sqlite3)")
        _check_serialization(path, data)
        return storage
    suffixes = {".mcap": "mcap", ".db3": "sqlite3"}
    if path.suffix == ".bag":
        raise ReplayError(f"{path} is a ROS 1 bag; convert it to rosbag2 first: "
                          f"rosbags-convert --src {path} --dst {path.with_suffix('')}")
    if path.suffix not in suffixes:
        raise ReplayError(f"{path}: not a bag folder, .mcap or .db3 file (unknown storage "
                          f"{path.suffix or 'without suffix'!r})")
    return suffixes[path.suffix]


def _check_serialization(path: Path, data: Any) -> None:
    """A bag whose topics are not CDR: say so (rosbags refuses to open it)."""
    try:
        entries = data["rosbag2_bagfile_information"]["topics_with_message_count"] or []
        formats = {str(e["topic_metadata"]["name"]):
                   str(e["topic_metadata"].get("serialization_format", "cdr"))
                   for e in entries}
    except (KeyError, TypeError, AttributeError):
        return  # incomplete metadata: the reader says what is missing
    other = sorted({f for f in formats.values() if f != "cdr"})
    if other:
        topics = ", ".join(sorted(t for t, f in formats.items() if f != "cdr"))
        raise ReplayError(f"bag {path}: serialization format {', '.join(map(repr, other))} "
                          f"(topics {topics}) is not supported; only 'cdr' (the ROS 2 "
                          "default) can be read")


@contextmanager
def open_bag(path: str | Path) -> Iterator[BagSource]:
    """Open a bag for reading; ReplayError if it is missing, unreadable or unsupported."""
    from rosbags.rosbag2 import Reader

    p = Path(path)
    if not p.exists():
        raise ReplayError(f"bag {p} does not exist")
    storage = _storage_of(p)
    try:
        reader = Reader(p)
        reader.open()
    except Exception as exc:
        raise ReplayError(f"cannot open bag {p} (corrupt or truncated?): "
                          f"{_one_line(exc)}") from None
    try:
        topics = {c.topic: c.msgtype for c in reader.connections}
        counts: dict[str, int] = {}
        for c in reader.connections:
            counts[c.topic] = counts.get(c.topic, 0) + int(c.msgcount)
        custom = dict(getattr(reader.storage.metadata, "custom", None) or {})
        serialization = {c.topic: str(getattr(c.ext, "serialization_format", "cdr"))
                         for c in reader.connections}
        yield BagSource(path=p, storage=storage, reader=reader, topics=topics, counts=counts,
                        custom={str(k): str(v) for k, v in custom.items()},
                        message_count=int(reader.message_count),
                        serialization=serialization)
    finally:
        with suppress(Exception):  # a reader that failed half-way may not close cleanly
            reader.close()


@dataclass(frozen=True)
class TopicChoice:
    """The topics replayed: IMU (required), torque and truth (None: not used), how each
    was chosen, and the notes on topics that were not taken."""

    imu: str
    torque: str | None
    truth: str | None
    chosen_by: dict[str, str] = field(default_factory=dict, compare=False)
    notes: tuple[str, ...] = field(default=(), compare=False)

    def as_dict(self) -> dict[str, str | None]:
        return {"imu": self.imu, "torque": self.torque, "truth": self.truth}

    def used(self, topics: Mapping[str, str]) -> dict[str, dict[str, str | None]]:
        """``report.json`` ``topics_used``: per role the topic, its type and how chosen."""
        return {role: {"topic": topic, "type": topics.get(topic) if topic else None,
                       "chosen_by": self.chosen_by.get(role, "")}
                for role, topic in self.as_dict().items()}

    def describe(self) -> str:
        """One line: ``topics used: imu /imu (default name), torque none (...), ...``."""
        parts = [f"{role} {topic or 'none'} ({self.chosen_by.get(role, '')})"
                 for role, topic in self.as_dict().items()]
        return "topics used: " + ", ".join(parts)


def _pick(role: str, topics: Mapping[str, str], given: str | None
          ) -> tuple[str | None, str, str | None]:
    """(topic or None, how it was chosen, a note about a topic not taken)."""
    msgtype = ROLE_TYPES[role]
    flag = f"--{role}-topic"
    # the predictor's own odometry (a --write-bag output) is never taken for the truth
    candidates = sorted(t for t, ty in topics.items() if ty == msgtype
                        and not (role == "truth" and t in OUTPUT_TOPICS))
    if given is not None:
        if given == NONE and role != "imu":
            if role == "truth":
                return None, f"{flag} none: rates scored against later IMU measurements", None
            return None, f"{flag} none: zero torque", None
        if given not in topics:
            also = f"; {msgtype} topics: {', '.join(candidates)}" if candidates else ""
            none = f"; or {flag} none" if role != "imu" else ""
            raise ReplayError(f"{flag} {given}: no such topic in the bag{also}{none}")
        if topics[given] != msgtype:
            raise ReplayError(f"{flag} {given}: wrong message type {topics[given]}, "
                              f"expected {msgtype}")
        return given, flag, None
    default = DEFAULT_TOPICS[role]
    if topics.get(default) == msgtype:
        return default, "default name", None
    if role == "truth":
        note = None
        if candidates:
            note = (f"not scoring against {', '.join(candidates)} ({msgtype}, not named "
                    f"{default}): to use one as the truth give --truth-topic "
                    f"{candidates[0]}; scoring rates against later IMU measurements")
        return None, f"no {default} topic: rates scored against later IMU measurements", note
    if len(candidates) == 1:
        return candidates[0], "the only topic of its type", None
    if len(candidates) > 1:
        raise ReplayError(f"{len(candidates)} {msgtype} topics and none is {default}: "
                          f"{', '.join(candidates)}; choose one with {flag}")
    if role == "imu":
        wrong = (f"; {default} has type {topics[default]}" if default in topics else "")
        listed = ", ".join(f"{t} ({ty})" for t, ty in sorted(topics.items())) or "none"
        raise ReplayError(f"no {msgtype} topic in the bag{wrong} (topics: {listed})")
    return None, f"no {msgtype} topic: zero torque", None


def select_topics(topics: Mapping[str, str], *, imu: str | None = None,
                  torque: str | None = None, truth: str | None = None,
                  serialization: Mapping[str, str] | None = None) -> TopicChoice:
    """Find the topics (module doc); ReplayError lists candidates. ``serialization``
    (topic -> format): a chosen topic in another format than CDR is refused."""
    chosen: dict[str, str | None] = {}
    how: dict[str, str] = {}
    notes: list[str] = []
    for role, given in (("imu", imu), ("torque", torque), ("truth", truth)):
        topic, by, note = _pick(role, topics, given)
        chosen[role], how[role] = topic, by
        if note:
            notes.append(note)
        fmt = (serialization or {}).get(topic or "", "cdr")
        if topic is not None and fmt != "cdr":
            raise ReplayError(f"topic {topic} is in serialization format {fmt!r}; only "
                              "'cdr' (the ROS 2 default) can be read")
    imu_topic = chosen["imu"]
    assert imu_topic is not None
    return TopicChoice(imu=imu_topic, torque=chosen["torque"], truth=chosen["truth"],
                       chosen_by=how, notes=tuple(notes))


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
                          spin_rate=forecast.spin_rate, spin_axis=forecast.spin_axis)


def input_summary(counters: InputCounters) -> dict[str, Any]:
    return {"count": counters.count, "accepted": counters.accepted,
            "rejected": dict(sorted(counters.rejected.items()))}


# --- the output bag ----------------------------------------------------------------------------


class OutputBag:
    """``--write-bag``: the input bag's topics plus the predictor's outputs, as mcap.

    The outputs: :data:`OUTPUT_TOPICS` (input topics of those names are replaced),
    ``/tf`` (each ``~/attitude`` as the transform ``inertial_frame_id -> body_frame_id +
    "_predicted"``) and ``/diagnostics``, added to the input's ``/tf`` (e.g. the true
    attitude of a recorded bag) and ``/diagnostics``. Written into a staging folder
    (:class:`~attitude_predictor.bag.staging.StagedOutputs`; ``staged`` when the
    caller commits several outputs together, else one of its own committed by
    :meth:`commit`); :meth:`abort` (or an exception) leaves nothing behind.
    """

    def __init__(self, path: str | Path, source: BagSource, *, force: bool,
                 notes: list[str] | None = None, config: PredictorConfig | None = None,
                 staged: StagedOutputs | None = None) -> None:
        from rosbags.rosbag2 import StoragePlugin

        self.path = Path(path)
        cfg = config if config is not None else PredictorConfig()
        self._inertial = cfg.inertial_frame_id
        self._predicted_frame = cfg.body_frame_id + PREDICTED_FRAME_SUFFIX
        self._own = staged is None
        self._staged = staged if staged is not None else StagedOutputs(inputs=[source.path])
        try:
            target = self._staged.add(self.path, flag="--write-bag", kind="bag", force=force)
        except StagingError as exc:
            raise ReplayError(str(exc)) from None
        self._writer = BagWriter(target, storage_plugin=StoragePlugin.MCAP)
        for key, value in source.custom.items():
            self._writer.set_custom_data(key, value)
        self._writer.set_custom_data(CUSTOM_PREFIX + "tool", "replay --write-bag")
        self._writer.open()
        self._connections: dict[str, Any] = {}
        self._by_input: dict[int, Any] = {}
        merged = {TF_TOPIC: m.TF_MESSAGE, DIAGNOSTICS_TOPIC: m.DIAGNOSTIC_ARRAY}
        for conn in source.reader.connections:
            if conn.topic in OUTPUT_TOPICS or merged.get(conn.topic, conn.msgtype) != \
                    conn.msgtype:
                continue  # replaced by this run's outputs
            if conn.topic in self._connections:
                self._by_input[id(conn)] = self._connections[conn.topic]
                continue
            msgdef, digest = conn.msgdef.data, conn.digest
            if not msgdef or not digest:
                try:
                    d = m.message_definition(conn.msgtype)
                except ValueError:
                    if notes is not None:
                        notes.append(f"--write-bag: {conn.topic} left out: no definition of "
                                     f"{conn.msgtype} in the bag or the typestore")
                    continue
                msgdef, digest = msgdef or d.text, digest or d.rihs01
            qos = list(getattr(conn.ext, "offered_qos_profiles", []) or [])
            fmt = str(getattr(conn.ext, "serialization_format", "cdr"))
            out = self._writer.add_connection(conn.topic, conn.msgtype, msgdef=msgdef,
                                              rihs01=digest, offered_qos_profiles=qos,
                                              serialization_format=fmt)
            self._connections[conn.topic] = out
            self._by_input[id(conn)] = out
        depths = {TF_TOPIC: 100}  # tf2_ros.TransformBroadcaster
        for topic, msgtype in {**OUTPUT_TOPICS, **merged}.items():
            if topic in self._connections:
                continue  # /tf, /diagnostics of the input: ours join them
            d = m.message_definition(msgtype)
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, msgdef=d.text, rihs01=d.rihs01,
                offered_qos_profiles=[m.offered_qos(reliability="reliable",
                                                    depth=depths.get(topic, OUTPUT_DEPTH))])
        self.counts: dict[str, int] = {}
        self._attitude_topic = next(t for t, ty in OUTPUT_TOPICS.items()
                                    if ty == m.QUATERNION_STAMPED)

    def copy(self, connection: Any, timestamp: int, data: bytes) -> None:
        out = self._by_input.get(id(connection))
        if out is not None:
            self._write(out, connection.topic, timestamp, data)

    def write_output(self, topic: str, timestamp: int, data: bytes) -> None:
        """One output message (CDR); an ``~/attitude`` message also goes to ``/tf``."""
        self._write(self._connections[topic], topic, timestamp, data)
        if topic == self._attitude_topic:
            msg = m.decode(data, m.QUATERNION_STAMPED)
            q = msg.quaternion
            tf = m.tf_message(m.stamp_ns(msg.header.stamp), (q.x, q.y, q.z, q.w),
                              frame_id=self._inertial, child_frame_id=self._predicted_frame)
            self._write(self._connections[TF_TOPIC], TF_TOPIC, timestamp,
                        m.serialize(tf, m.TF_MESSAGE))

    def _write(self, conn: Any, topic: str, timestamp: int, data: bytes) -> None:
        self._writer.write(conn, int(timestamp), data)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def commit(self) -> None:
        """Finish the bag; move it into place unless the caller's ``staged`` does."""
        try:
            self._writer.close()
            if self._own:
                self._staged.commit()
        except (OSError, StagingError) as exc:
            self._staged.abort()
            raise ReplayError(f"cannot write --write-bag {self.path}: {exc}") from None

    def abort(self) -> None:
        try:
            self._writer.abort()
        finally:
            if self._own:
                self._staged.abort()


class OfflineOutputs:
    """The node's outputs for ``--write-bag`` built offline with the node's message code:
    forecasts when published, attitude and odometry on a ``publish_rate`` grid of record
    time (the node's timer on sim time), ``/diagnostics`` once a second."""

    def __init__(self, bag: OutputBag, config: PredictorConfig) -> None:
        from attitude_predictor.ros import conversions as conv

        self._conv = conv
        self._bag = bag
        self._config = config
        self._messages = conv.ForecastMessages(body_frame_id=config.body_frame_id,
                                               inertial_frame_id=config.inertial_frame_id)
        self._period_ns = max(1, round(1e9 / config.publish_rate))
        self._next_tick: int | None = None
        self._next_diagnostics: int | None = None
        self._last_forecast: Forecast | None = None

    @staticmethod
    def _serialize(msg: Any) -> bytes:
        from rclpy.serialization import serialize_message

        return bytes(serialize_message(msg))

    def forecast(self, forecast: Forecast, timestamp: int) -> None:
        multi, spin = self._messages.build(forecast)
        topics = list(OUTPUT_TOPICS)
        self._last_forecast = forecast
        self._bag.write_output(topics[0], timestamp, self._serialize(multi))
        self._bag.write_output(topics[1], timestamp, self._serialize(spin))

    def advance(self, predictor: OnlinePredictor, timestamp: int) -> None:
        """Publish the states due before record time ``timestamp`` (ns); the first call
        starts the timers there."""
        if self._next_tick is None:
            self._next_tick = timestamp
        if self._next_diagnostics is None:
            self._next_diagnostics = timestamp + DIAGNOSTICS_PERIOD_NS
        cfg = self._config
        topics = list(OUTPUT_TOPICS)
        while self._next_tick < timestamp:
            tick = self._next_tick
            self._next_tick += self._period_ns
            state = predictor.state_at_ns(tick)
            if state is None:
                continue
            self._bag.write_output(topics[2], tick, self._serialize(
                self._conv.attitude_msg(state, inertial_frame_id=cfg.inertial_frame_id)))
            self._bag.write_output(topics[3], tick, self._serialize(self._conv.odometry_msg(
                state, inertial_frame_id=cfg.inertial_frame_id,
                body_frame_id=cfg.body_frame_id)))
        while self._next_diagnostics < timestamp:
            tick = self._next_diagnostics
            self._next_diagnostics += DIAGNOSTICS_PERIOD_NS
            now = tick * 1e-9
            hardware_id = cfg.body_frame_id
            statuses = [
                self._conv.prediction_status(predictor, self._last_forecast, now=now,
                                             hardware_id=hardware_id),
                self._conv.spin_rate_status(predictor, self._last_forecast,
                                            hardware_id=hardware_id),
            ]
            self._bag.write_output(DIAGNOSTICS_TOPIC, tick, self._serialize(
                self._conv.diagnostic_array(now, statuses)))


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


def decode_message(data: bytes, msgtype: str, topic: str, timestamp: int) -> Any:
    try:
        return m.decode(data, msgtype)
    except m.MessageDecodeError as exc:
        raise ReplayError(f"message on {topic} at record time {timestamp * 1e-9:.9f} s is "
                          f"corrupt: {exc}") from None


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
