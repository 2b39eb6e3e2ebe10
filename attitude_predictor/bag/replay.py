"""``attitude-predictor replay``: any bag through the predictor, scored against its truth.

* **Input**: a rosbag2 bag (a folder with ``metadata.yaml``, mcap or sqlite3 storage, or
  a bare ``.mcap`` / ``.db3`` file) read with ``rosbags``. The IMU
  (``sensor_msgs/msg/Imu``), torque (``geometry_msgs/msg/WrenchStamped``, optional) and
  truth (``nav_msgs/msg/Odometry``, optional) topics are the given ones, else
  ``/imu``, ``/torque_cmd``, ``/truth`` when present with that type, else the only
  topic of the type (more than one: an error naming them).
* **Predictor**: :class:`attitude_predictor.core.predictor.OnlinePredictor`, the class
  ``predictor_node`` runs, fed through the same message adapters
  (:func:`attitude_predictor.ros.conversions.feed_imu` / ``feed_torque``) in record order
  with "now" = the record time, so the stamp, rejection and forecast-throttling rules
  are the node's. Parameters: the built-in defaults (= ``config/predictor.yaml``), then
  the bag's own ``custom_data`` (inertia and frame ids written by ``record``), then
  ``--params``, then ``--inertia``; ``forecast_horizon`` is extended to the largest
  horizon scored.
* **Scoring** (:mod:`attitude_predictor.evaluation.scoring`): every forecast at every horizon
  against the truth, or, without truth, the rates against the later accepted IMU
  measurements (attitude not scored).
* ``--through-node`` (:mod:`attitude_predictor.bag.through_node`): the same, but through
  a real ``predictor_node`` on sim time; ``--write-bag OUT``: the input bag plus the
  predictor's outputs as a new mcap bag.

Every failure is a :class:`ReplayError` with one line saying what is wrong.
"""

from __future__ import annotations

import math
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import yaml

from attitude_predictor.bag import messages as m
from attitude_predictor.bag.record import CUSTOM_PREFIX
from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.predictor import (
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
from attitude_predictor.evaluation.scoring import ForecastRecord, Reference, Scorer

__all__ = [
    "DEFAULT_HORIZONS",
    "DEFAULT_TOPICS",
    "OUTPUT_TOPICS",
    "ROLE_TYPES",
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
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        at = f" (line {where.line + 1})" if where is not None else ""
        raise ReplayError(f"params file {p} is not valid YAML{at}") from None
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
        with suppress(yaml.YAMLError, TypeError, ValueError):
            values["inertia"] = [float(v) for v in yaml.safe_load(custom[CUSTOM_PREFIX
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

    def messages(self, topics: Sequence[str] | None = None
                 ) -> Iterator[tuple[Any, int, bytes]]:
        """(connection, record time ns, CDR bytes) in record order; ReplayError on a
        corrupt or truncated bag."""
        wanted = None if topics is None else set(topics)
        connections = [c for c in self.reader.connections
                       if wanted is None or c.topic in wanted]
        n = 0
        try:
            for connection, timestamp, data in self.reader.messages(connections=connections):
                n += 1
                yield connection, int(timestamp), bytes(data)
        except ReplayError:
            raise
        except Exception as exc:
            raise ReplayError(f"bag {self.path} is corrupt or truncated: reading stopped after "
                              f"{n} messages: {_one_line(exc)}") from None


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 300 else text[:297] + "..."


def _storage_of(path: Path) -> str:
    if path.is_dir():
        meta = path / "metadata.yaml"
        if not meta.is_file():
            raise ReplayError(f"{path} is not a rosbag2 bag: it has no metadata.yaml")
        try:
            data = yaml.safe_load(meta.read_text(encoding="utf-8"))
            storage = str(data["rosbag2_bagfile_information"]["storage_identifier"])
        except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError) as exc:
            raise ReplayError(f"bag {path}: metadata.yaml is unreadable or incomplete "
                              f"({type(exc).__name__})") from None
        if storage not in ("mcap", "sqlite3"):
            raise ReplayError(f"bag {path}: storage {storage!r} is not supported "
                              "(supported: mcap, sqlite3)")
        return storage
    suffixes = {".mcap": "mcap", ".db3": "sqlite3"}
    if path.suffix not in suffixes:
        raise ReplayError(f"{path}: not a bag folder, .mcap or .db3 file (unknown storage "
                          f"{path.suffix or 'without suffix'!r})")
    return suffixes[path.suffix]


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
        yield BagSource(path=p, storage=storage, reader=reader, topics=topics, counts=counts,
                        custom={str(k): str(v) for k, v in custom.items()},
                        message_count=int(reader.message_count))
    finally:
        with suppress(Exception):  # a reader that failed half-way may not close cleanly
            reader.close()


@dataclass(frozen=True)
class TopicChoice:
    """The topics replayed: IMU (required), torque and truth (None: not in the bag)."""

    imu: str
    torque: str | None
    truth: str | None

    def as_dict(self) -> dict[str, str | None]:
        return {"imu": self.imu, "torque": self.torque, "truth": self.truth}


def _pick(role: str, topics: Mapping[str, str], given: str | None) -> str | None:
    msgtype = ROLE_TYPES[role]
    flag = f"--{role}-topic"
    # the predictor's own odometry (a --write-bag output) is never taken for the truth
    candidates = sorted(t for t, ty in topics.items() if ty == msgtype
                        and not (role == "truth" and t in OUTPUT_TOPICS))
    if given is not None:
        if given not in topics:
            also = f"; {msgtype} topics: {', '.join(candidates)}" if candidates else ""
            raise ReplayError(f"{flag} {given}: no such topic in the bag{also}")
        if topics[given] != msgtype:
            raise ReplayError(f"{flag} {given}: wrong message type {topics[given]}, "
                              f"expected {msgtype}")
        return given
    default = DEFAULT_TOPICS[role]
    if topics.get(default) == msgtype:
        return default
    if len(candidates) == 1:
        return candidates[0]
    if len(candidates) > 1:
        raise ReplayError(f"{len(candidates)} {msgtype} topics and none is {default}: "
                          f"{', '.join(candidates)}; choose one with {flag}")
    if role == "imu":
        wrong = (f"; {default} has type {topics[default]}" if default in topics else "")
        listed = ", ".join(f"{t} ({ty})" for t, ty in sorted(topics.items())) or "none"
        raise ReplayError(f"no {msgtype} topic in the bag{wrong} (topics: {listed})")
    return None


def select_topics(topics: Mapping[str, str], *, imu: str | None = None,
                  torque: str | None = None, truth: str | None = None) -> TopicChoice:
    """Find the topics by name, else by type (module doc); ReplayError lists candidates."""
    imu_topic = _pick("imu", topics, imu)
    assert imu_topic is not None
    return TopicChoice(imu=imu_topic, torque=_pick("torque", topics, torque),
                       truth=_pick("truth", topics, truth))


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
    return values.stamp, [float(v) for v in rates]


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

    Written into a temporary folder beside ``path`` and moved there by :meth:`commit`;
    :meth:`abort` (or an exception in the ``with`` block) leaves nothing behind.
    """

    def __init__(self, path: str | Path, source: BagSource, *, force: bool,
                 notes: list[str] | None = None) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = Path(path)
        if self.path.exists() or self.path.is_symlink():
            if not force:
                raise ReplayError(f"--write-bag {self.path} exists; give --force to replace it")
            if self.path.resolve() == source.path.resolve():
                raise ReplayError("--write-bag must not replace the bag being replayed")
        parent = self.path.parent if str(self.path.parent) else Path(".")
        if not parent.is_dir():
            raise ReplayError(f"--write-bag: folder {parent} does not exist")
        self._staging = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", dir=parent))
        self._writer = Writer(self._staging / self.path.name, version=9,
                              storage_plugin=StoragePlugin.MCAP)
        for key, value in source.custom.items():
            self._writer.set_custom_data(key, value)
        self._writer.open()
        self._connections: dict[str, Any] = {}
        self._by_input: dict[int, Any] = {}
        for conn in source.reader.connections:
            if conn.topic in OUTPUT_TOPICS:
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
            out = self._writer.add_connection(conn.topic, conn.msgtype, msgdef=msgdef,
                                              rihs01=digest, offered_qos_profiles=qos)
            self._connections[conn.topic] = out
            self._by_input[id(conn)] = out
        for topic, msgtype in OUTPUT_TOPICS.items():
            d = m.message_definition(msgtype)
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, msgdef=d.text, rihs01=d.rihs01,
                offered_qos_profiles=[m.offered_qos(reliability="reliable",
                                                    depth=OUTPUT_DEPTH)])
        self.counts: dict[str, int] = {}

    def copy(self, connection: Any, timestamp: int, data: bytes) -> None:
        out = self._by_input.get(id(connection))
        if out is not None:
            self._write(out, connection.topic, timestamp, data)

    def write_output(self, topic: str, timestamp: int, data: bytes) -> None:
        self._write(self._connections[topic], topic, timestamp, data)

    def _write(self, conn: Any, topic: str, timestamp: int, data: bytes) -> None:
        self._writer.write(conn, int(timestamp), data)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def commit(self) -> None:
        try:
            self._writer.close()
            target = self._staging / self.path.name
            if self.path.is_symlink() or self.path.is_file():
                self.path.unlink()
            elif self.path.is_dir():
                shutil.rmtree(self.path)
            target.rename(self.path)
        except OSError as exc:
            raise ReplayError(f"cannot write --write-bag {self.path}: {exc}") from None
        finally:
            shutil.rmtree(self._staging, ignore_errors=True)

    def abort(self) -> None:
        try:
            self._writer.abort()
        finally:
            shutil.rmtree(self._staging, ignore_errors=True)


class OfflineOutputs:
    """The node's outputs for ``--write-bag`` built offline with the node's message code:
    forecasts when published, attitude and odometry on a ``publish_rate`` grid of record
    time (the node's timer on sim time)."""

    def __init__(self, bag: OutputBag, config: PredictorConfig) -> None:
        from attitude_predictor.ros import conversions as conv

        self._conv = conv
        self._bag = bag
        self._config = config
        self._messages = conv.ForecastMessages(body_frame_id=config.body_frame_id,
                                               inertial_frame_id=config.inertial_frame_id)
        self._period_ns = max(1, round(1e9 / config.publish_rate))
        self._next_tick: int | None = None

    @staticmethod
    def _serialize(msg: Any) -> bytes:
        from rclpy.serialization import serialize_message

        return bytes(serialize_message(msg))

    def forecast(self, forecast: Forecast, timestamp: int) -> None:
        multi, spin = self._messages.build(forecast)
        topics = list(OUTPUT_TOPICS)
        self._bag.write_output(topics[0], timestamp, self._serialize(multi))
        self._bag.write_output(topics[1], timestamp, self._serialize(spin))

    def advance(self, predictor: OnlinePredictor, timestamp: int) -> None:
        """Publish the states due before record time ``timestamp`` (ns); the first call
        starts the timer there."""
        if self._next_tick is None:
            self._next_tick = timestamp
        cfg = self._config
        topics = list(OUTPUT_TOPICS)
        while self._next_tick < timestamp:
            tick = self._next_tick
            self._next_tick += self._period_ns
            state = predictor.state_at(tick * 1e-9)
            if state is None:
                continue
            self._bag.write_output(topics[2], tick, self._serialize(
                self._conv.attitude_msg(state, inertial_frame_id=cfg.inertial_frame_id)))
            self._bag.write_output(topics[3], tick, self._serialize(self._conv.odometry_msg(
                state, inertial_frame_id=cfg.inertial_frame_id,
                body_frame_id=cfg.body_frame_id)))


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
        now = timestamp * 1e-9
        topic = connection.topic
        if outputs is not None:
            outputs.advance(predictor, timestamp)  # timer ticks before this message
        if topic == topics.imu:
            msg = decode_message(data, m.IMU, topic, timestamp)
            outcome = conv.feed_imu(predictor, msg, now=now)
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
                             now=now)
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
