"""``--write-bag``: the input bag plus the predictor's outputs, as an mcap bag.

The outputs are the predictor_node's topics (:data:`OUTPUT_TOPICS`, private topics of
node ``attitude_predictor``), the predicted attitude on ``/tf`` (``inertial_frame_id ->
body_frame_id + "_predicted"``) and the predictor's ``/diagnostics``. Offline they are
built with the node's own message code (:class:`OfflineOutputs`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from attitude_predictor.bag import messages as m
from attitude_predictor.bag.bagwriter import BagWriter
from attitude_predictor.bag.source import BagSource, ReplayError
from attitude_predictor.bag.staging import CUSTOM_PREFIX, StagedOutputs, StagingError
from attitude_predictor.core.online import Forecast, OnlinePredictor, PredictorConfig

__all__ = [
    "ATTITUDE_TOPIC",
    "DIAGNOSTICS_TOPIC",
    "FORECAST_TOPIC",
    "NODE_NAME",
    "ODOMETRY_TOPIC",
    "OUTPUT_TOPICS",
    "PREDICTED_FRAME_SUFFIX",
    "SPIN_RATE_FORECAST_TOPIC",
    "TF_TOPIC",
    "OfflineOutputs",
    "OutputBag",
]

NODE_NAME = "attitude_predictor"
FORECAST_TOPIC = f"/{NODE_NAME}/forecast"
SPIN_RATE_FORECAST_TOPIC = f"/{NODE_NAME}/spin_rate_forecast"
ATTITUDE_TOPIC = f"/{NODE_NAME}/attitude"
ODOMETRY_TOPIC = f"/{NODE_NAME}/odometry"
# The predictor_node's outputs: topic -> type.
OUTPUT_TOPICS = {
    FORECAST_TOPIC: m.MULTI_DOF_JOINT_TRAJECTORY,
    SPIN_RATE_FORECAST_TOPIC: m.JOINT_TRAJECTORY,
    ATTITUDE_TOPIC: m.QUATERNION_STAMPED,
    ODOMETRY_TOPIC: m.ODOMETRY,
}
OUTPUT_DEPTH = 10  # the node's publishers: create_publisher(..., 10)
# --write-bag extras: the predicted attitude as a transform, and the predictor's health.
TF_TOPIC = "/tf"
DIAGNOSTICS_TOPIC = "/diagnostics"
PREDICTED_FRAME_SUFFIX = "_predicted"
DIAGNOSTICS_PERIOD_NS = 1_000_000_000  # the node publishes /diagnostics once a second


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

    def copy(self, connection: Any, timestamp: int, data: bytes) -> None:
        out = self._by_input.get(id(connection))
        if out is not None:
            self._write(out, connection.topic, timestamp, data)

    def write_output(self, topic: str, timestamp: int, data: bytes) -> None:
        """One output message (CDR); an ``~/attitude`` message also goes to ``/tf``."""
        self._write(self._connections[topic], topic, timestamp, data)
        if topic == ATTITUDE_TOPIC:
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
        self._last_forecast = forecast
        self._bag.write_output(FORECAST_TOPIC, timestamp, self._serialize(multi))
        self._bag.write_output(SPIN_RATE_FORECAST_TOPIC, timestamp, self._serialize(spin))

    def advance(self, predictor: OnlinePredictor, timestamp: int) -> None:
        """Publish the states due before record time ``timestamp`` (ns); the first call
        starts the timers there."""
        if self._next_tick is None:
            self._next_tick = timestamp
        if self._next_diagnostics is None:
            self._next_diagnostics = timestamp + DIAGNOSTICS_PERIOD_NS
        cfg = self._config
        while self._next_tick < timestamp:
            tick = self._next_tick
            self._next_tick += self._period_ns
            state = predictor.state_at_ns(tick)
            if state is None:
                continue
            self._bag.write_output(ATTITUDE_TOPIC, tick, self._serialize(
                self._conv.attitude_msg(state, inertial_frame_id=cfg.inertial_frame_id)))
            self._bag.write_output(ODOMETRY_TOPIC, tick, self._serialize(self._conv.odometry_msg(
                state, inertial_frame_id=cfg.inertial_frame_id,
                body_frame_id=cfg.body_frame_id)))
        while self._next_diagnostics < timestamp:
            tick = self._next_diagnostics
            self._next_diagnostics += DIAGNOSTICS_PERIOD_NS
            now = tick * 1e-9
            hardware_id = NODE_NAME  # the node's default hardware_id: its name
            statuses = [
                self._conv.prediction_status(predictor, self._last_forecast, now=now,
                                             hardware_id=hardware_id),
                self._conv.spin_rate_status(predictor, self._last_forecast,
                                            hardware_id=hardware_id),
            ]
            self._bag.write_output(DIAGNOSTICS_TOPIC, tick, self._serialize(
                self._conv.diagnostic_array(now, statuses)))
