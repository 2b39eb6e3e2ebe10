"""``predictor_node`` (node name ``attitude_predictor``): rectify on every measurement, forecast.

A thin adapter over :class:`attitude_predictor.core.online.OnlinePredictor` (the
class the bag replay uses too): it turns messages into the predictor's records, passes
the node clock's now (integer ns), and publishes what the predictor returns. Every
callback has one last-resort guard: an exception is logged and counted
(``callback_errors`` in /diagnostics), never lets the callback fail.

Topics (relative names):

* in ``torque_cmd`` (``geometry_msgs/WrenchStamped``): commanded body torque, N m, in
  effect from ``header.stamp`` (force ignored). Two subscriptions: reliable volatile
  (depth ``qos_depth``; every publisher matches, ``ros2 topic pub`` and controllers) and
  reliable transient-local (depth 1000; matches only transient-local publishers such as
  ``torque_profile_node`` and receives the commands they kept, so a node started after
  the plan still gets it). Commands of the second route are late-joiner commands for the
  predictor: the one in effect now is accepted although older than
  ``max_command_latency``; a command arriving by both routes counts once.
* in ``imu`` (``sensor_msgs/Imu``, sensor-data QoS: best effort, depth ``qos_depth``;
  matches best-effort and reliable publishers): body rates; the orientation is used
  when ``orientation_covariance[0] != -1`` and ``use_orientation`` is true.
* out ``~/forecast`` (``trajectory_msgs/MultiDOFJointTrajectory``): stamp = rectification
  epoch, frame = inertial frame, joint = body frame; per point ``transforms[0].rotation``
  attitude, ``velocities[0].angular`` body rates, ``accelerations[0].angular`` angular
  acceleration, at 0, step, ..., horizon. At most ``forecast_rate`` per second of header
  stamps (0: every accepted measurement).
* out ``~/spin_rate_forecast`` (``trajectory_msgs/JointTrajectory``, joint ``spin``):
  spin angle since the epoch, spin rate and its derivative about the principal spin axis.
* out ``~/attitude`` (``geometry_msgs/QuaternionStamped``) and ``~/odometry``
  (``nav_msgs/Odometry``): the prediction at the node clock's now, at ``publish_rate`` (a
  node-clock timer: sim time works). The odometry holds the attitude
  (``pose.pose.orientation``) and body rates (``twist.twist.angular``), ``child_frame_id``
  = body frame; position and linear velocity are zero and unknown: their diagonal
  covariance entries are :data:`attitude_predictor.ros.conversions.UNKNOWN_VARIANCE`
  (1e12 m^2, m^2/s^2: a standard deviation of 1000 km, finite so that filters that
  take the covariance as it is read the position as unknown). The orientation
  covariance diagonal (``pose.covariance[21, 28, 35]``) is the square of the attitude
  truncation-error estimate at now (rad^2), the angular-rate diagonal
  (``twist.covariance[21, 28, 35]``) the square of the rate estimate (rad^2/s^2): how far
  the series may be from the exact solution (0 at the rectification and on numerical
  segments; measurement noise not included). Nothing is published before the first
  measurement or more than ``forecast_horizon`` after the last one, nor while the
  attitude is unknown (after a gap too long to bridge, until a measurement carries an
  orientation: ``~/forecast`` is withheld too, ``~/spin_rate_forecast`` continues;
  /diagnostics says so).
* out ``~/preview/horizon_<H in ms>ms`` (``nav_msgs/Odometry``, one per entry H of
  ``preview_horizons``): at ``publish_rate``, the prediction for now + H, stamped with the
  time it predicts (plot it over ``truth``: the difference is the prediction error H
  ahead); published only while now + H lies within the forecast horizon of the last
  rectification.
* out ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``) every ``diagnostics_period``
  (node clock): ``<name>: prediction`` and ``<name>: spin rate``, ``<name>`` the node
  name prefixed with its namespace when that is not ``/`` (``attitude_predictor:
  prediction``; ``sat_a/attitude_predictor: prediction``); ``hardware_id`` the
  parameter ``hardware_id`` (empty: the node name). The prediction
  status carries the last forecast's largest error estimates
  (``attitude_error_estimate_rad``, ``rate_error_estimate_rad_s``) and the orders and
  rectify interval it used (``order_used``, ``rectify_interval_used``).

Measurement update (``rectification``): ``reset`` restarts from each measurement (the
paper); ``weighted`` blends prediction and measurement per rate component with the
measurement's ``angular_velocity_covariance`` / ``orientation_covariance`` diagonals
(REP-145; not provided or all zero: ``rate_measurement_stddev`` /
``attitude_measurement_stddev``); ``filter`` is an error-state Kalman filter on the
analytic solution (full covariance, multiplicative attitude update, optional gyro bias,
chi-square gate: ``innovation_outlier``), see :mod:`attitude_predictor.core.online.update`.
Automatic order choice: ``attitude_tolerance_rad`` / ``rate_tolerance_rad_s`` > 0.

Losses (messages that never reached a callback): ``lost.sequence`` from the message
info's publication sequence numbers, ``lost.qos`` from the middleware's message-lost
events, ``lost.gaps`` from the IMU stamps; ``lost`` in /diagnostics is the largest (the
counters and their limits: README "Losses" and :mod:`attitude_predictor.core.online.monitor`).

Hot path: ``imu`` and ``torque_cmd`` are raw subscriptions whose CDR bytes
:mod:`attitude_predictor.ros.codec` reads straight into the predictor's records; the
trajectories, odometry and attitude are written into serialised templates and published
as bytes; a callback also takes what else is queued on its input (up to ``qos_depth``),
so a backlog costs one executor round. Forecasts and the published states
(:mod:`attitude_predictor.ros.deferred`) are computed and published one at a time, each
from the state fixed when it became due (the forecast of the measurement that made it
due): on the executor thread once nothing is queued on ``imu``, taking the queue again
before each and between its steps (the computation, each message), or
(``forecast_thread``) on a thread of the node's while the executor
thread goes on rectifying (:meth:`PredictorNode.destroy_node` stops it). At most
``qos_depth`` forecasts wait (more: the oldest is dropped,
:attr:`PredictorNode.forecasts_dropped`); :attr:`PredictorNode.publications_pending`
says what still waits. ``latency_probe`` (:data:`LatencyProbe`) is the public timing
hook.

No TF is broadcast (there is no tf2 on PyPI); the odometry carries the attitude.

Parameters: :data:`TABLE` (:mod:`attitude_predictor.ros.params`; defaults and ranges);
``config/predictor.yaml``. Frame ids and ``qos_depth`` are read-only; any other change is
validated as a whole configuration (a set-parameters call all or nothing) and refused
with the reason, keeping the old one; a physics change (e.g. ``inertia``) re-initialises
the predictor. Bad parameters at start: one line on stderr naming the parameter and the
rule, exit code 2.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, KeyValue  # type: ignore[import-untyped, unused-ignore]
from geometry_msgs.msg import QuaternionStamped, WrenchStamped  # type: ignore[import-untyped, unused-ignore]
from nav_msgs.msg import Odometry  # type: ignore[import-untyped, unused-ignore]
from rclpy.event_handler import (
    QoSMessageLostInfo,
    SubscriptionEventCallbacks,
    UnsupportedEventTypeError,
)
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu  # type: ignore[import-untyped, unused-ignore]
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory  # type: ignore[import-untyped, unused-ignore]

from attitude_predictor import compile_cache
from attitude_predictor.core.online import (
    IMU,
    TORQUE,
    Forecast,
    ForecastRequest,
    OnlinePredictor,
    Outcome,
    PredictorConfig,
)
from attitude_predictor.ros import codec, params, tables
from attitude_predictor.ros import conversions as conv
from attitude_predictor.ros.deferred import DeferredPublication
from attitude_predictor.ros.executor import (
    SWITCH_INTERVAL_S,
    WithMessageInfo,
    configure_process,
    make_executor,
    settle_start_up_heap,
)
from attitude_predictor.ros.runner import log_line, run
from attitude_predictor.ros.timers import PeriodicTimer

__all__ = [
    "LATE_JOINER_QOS",
    "NODE_NAME",
    "SWITCH_INTERVAL_S",
    "TABLE",
    "ConfigurationError",
    "LatencyProbe",
    "NodeSettings",
    "PredictorNode",
    "WithMessageInfo",
    "configure_process",
    "main",
    "make_executor",
    "preview_topic",
    "previews_out_of_reach",
    "settle_start_up_heap",
    "status_prefix",
]

NODE_NAME = "attitude_predictor"
TABLE = tables.predictor_table()
#: QoS of the second torque_cmd subscription: the planned commands a transient-local
#: publisher (torque_profile_node) keeps reach a node that starts after it.
LATE_JOINER_QOS = QoSProfile(  # type: ignore[no-untyped-call, unused-ignore]
    history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL)
_CONFIG_NAMES = frozenset(f.name for f in dataclasses.fields(PredictorConfig))
_COMPILE_REPORTED: list[bool] = []  # the compile-at-start line is logged once
_LOG_EVERY_S = 10.0  # one log line per reason per this many (wall) seconds

#: The error class of every parameter refusal (one class for all nodes).
ConfigurationError = params.ParameterError


LatencyProbe = Callable[[str, int | None], None]
"""``probe(event, stamp_ns)``: called on the executor thread right after an IMU message of
header stamp ``stamp_ns`` is rectified (``event`` ``"rectified"``, also for a rejected one)
and right after its forecast was handed to the middleware (``"forecast"``; on the forecast
thread with ``forecast_thread``). It reads its own clock; keep it short (it runs on the
hot path)."""


@dataclass(frozen=True)
class NodeSettings:
    """The predictor's configuration and the node's own parameters, validated together."""

    config: PredictorConfig
    preview_horizons: tuple[float, ...]
    hardware_id: str
    diagnostics_period: float
    forecast_thread: bool = False


def _settings(values: Mapping[str, Any]) -> NodeSettings:
    horizons = tuple(values["preview_horizons"])
    if len({round(h * 1000.0) for h in horizons}) != len(horizons):
        raise params.ParameterError(
            f"preview_horizons: must be distinct to the millisecond (one topic each), got "
            f"{list(horizons)!r}")
    return NodeSettings(
        config=PredictorConfig.from_mapping({k: values[k] for k in _CONFIG_NAMES}),
        preview_horizons=horizons, hardware_id=values["hardware_id"],
        diagnostics_period=values["diagnostics_period"],
        forecast_thread=values["forecast_thread"])


def _volatile_publisher(info: Any) -> None:
    """A volatile publisher does not match the transient-local route: expected, it reaches
    the volatile one (this handler replaces rclpy's warning)."""


def status_prefix(node: Node) -> str:
    """``<name>`` of the diagnostic statuses: the node name, prefixed with its namespace
    when that is not ``/`` (``sat_a/attitude_predictor``)."""
    namespace = node.get_namespace().strip("/")
    return f"{namespace}/{node.get_name()}" if namespace else node.get_name()


def previews_out_of_reach(horizons: tuple[float, ...], forecast_horizon: float
                         ) -> tuple[float, ...]:
    """The entries of ``horizons`` (s) at or beyond ``forecast_horizon`` (s): a preview
    for now + H is published while now + H is within the forecast horizon of the last
    measurement, which for H >= forecast_horizon needs a clock at or behind its stamp."""
    return tuple(h for h in horizons if h >= forecast_horizon)


def preview_topic(horizon: float) -> str:
    """``~/preview/horizon_<H in ms>ms`` for a horizon of ``horizon`` seconds."""
    return f"~/preview/horizon_{round(horizon * 1000.0)}ms"


class PredictorNode(Node):
    """The ``attitude_predictor`` node. Keyword arguments go to :class:`rclpy.node.Node`.

    Raises :class:`ConfigurationError` when a parameter (override) is invalid.
    """

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._params = params.NodeParameters(
            self, TABLE, build=_settings, apply=self._apply_parameters,
            couplings=tables.PREDICTOR_COUPLINGS)
        settings = self._params.settings
        config = settings.config
        self._config = config
        self._settings = settings
        self._predictor = OnlinePredictor(config)
        self._encoder = codec.ForecastEncoder(body_frame_id=config.body_frame_id,
                                              inertial_frame_id=config.inertial_frame_id,
                                              spin_joint=conv.SPIN_JOINT)
        self._state_encoder = codec.StateEncoder(body_frame_id=config.body_frame_id,
                                                 inertial_frame_id=config.inertial_frame_id)
        self.latency_probe: LatencyProbe | None = None  # see LatencyProbe (benchmarks)
        self._last_forecast: Forecast | None = None
        self._last_log: dict[str, float] = {}
        self._last_failures = 0
        self._last_lost = 0
        self._last_sequence: dict[str, int | None] = {IMU: None, TORQUE: None}
        self._subscriptions_by_input: dict[str, Any] = {}
        self.message_lost_events = True  # False: the middleware does not give them
        self.callback_errors = 0  # exceptions caught by the last-resort guard
        self.late_joiner_commands = 0  # torque_cmd messages taken by the transient-local route
        self.status_prefix = status_prefix(self)

        depth = config.qos_depth
        sensor_qos = QoSProfile(  # type: ignore[no-untyped-call, unused-ignore]
            history=HistoryPolicy.KEEP_LAST, depth=depth,
            reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
        command_qos = QoSProfile(  # type: ignore[no-untyped-call, unused-ignore]
            history=HistoryPolicy.KEEP_LAST, depth=depth,
            reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        self._forecast_pub = self.create_publisher(MultiDOFJointTrajectory, "~/forecast", 10)
        self._spin_pub = self.create_publisher(JointTrajectory, "~/spin_rate_forecast", 10)
        self._attitude_pub = self.create_publisher(QuaternionStamped, "~/attitude", 10)
        self._odometry_pub = self.create_publisher(Odometry, "~/odometry", 10)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._preview_pubs = {h: self.create_publisher(Odometry, preview_topic(h), 10)
                              for h in settings.preview_horizons}
        self._subscribe(Imu, "imu", self._on_imu_message, sensor_qos, IMU)
        self._subscribe(WrenchStamped, "torque_cmd", self._on_torque_message, command_qos,
                        TORQUE)
        # The plan's route: a transient-local subscription matches only transient-local
        # publishers (request vs offer) and receives what they kept for late joiners.
        self._late_subscription = self.create_subscription(
            WrenchStamped, "torque_cmd",
            lambda msg: self._guarded(self._on_late_torque_message, msg), LATE_JOINER_QOS,
            event_callbacks=SubscriptionEventCallbacks(incompatible_qos=_volatile_publisher))
        if not self.message_lost_events:
            self._log().info("the middleware gives no message-lost events: losses are "
                             "counted from sequence numbers and imu stamp gaps only "
                             "(lost.qos stays 0)")
        self._publish_timer = PeriodicTimer(
            self, 1.0 / config.publish_rate, lambda: self._guarded(self._on_publish))
        self._diagnostics_timer = PeriodicTimer(
            self, settings.diagnostics_period, lambda: self._guarded(self._on_diagnostics))
        # (the node publishes a forecast's covariance at its horizon alone: diagnostics)
        self._forecasts = DeferredPublication(
            self._predictor.forecaster(horizon_covariance_only=True), depth, guarded=self._guarded,
            publish_forecast=self._publish_forecast, publish_states=self._on_publish_states,
            take_inputs=lambda limit: self._drain(IMU, self._on_imu_message, limit=limit),
            threaded=settings.forecast_thread)
        # last: the endpoints above are being discovered (in the middleware's threads)
        # while the compiled kernels load (about a second at start-up)
        started = time.perf_counter()
        self._predictor.warm_up()
        self._forecasts.warm_up(config)
        compiled, folder = compile_cache.compiled_kernels()
        if compiled and not _COMPILE_REPORTED:
            _COMPILE_REPORTED.append(True)  # once per process
            self._log().info(
                f"compile cache stale or unwritable ({folder}): {compiled} kernels "
                f"compiled at start ({time.perf_counter() - started:.1f} s); "
                "python -m attitude_predictor.compile_cache rebuilds it")
        log_line(self._log(), f"ready: rectifying {self._subscriptions_by_input[IMU].topic_name}"
                 f" (kernels loaded in {time.perf_counter() - started:.2f} s)", warn=False)
        self._report_previews_out_of_reach()

    def destroy_node(self) -> None:
        """Stop the forecast thread (after the job it runs), then destroy the node."""
        self._forecasts.close()
        super().destroy_node()  # type: ignore[no-untyped-call, unused-ignore]

    @property
    def publications_pending(self) -> int:
        """Forecasts and published states that became due and are not yet published
        (waiting, or being computed; with ``forecast_thread`` on the node's thread)."""
        return self._forecasts.pending

    @property
    def forecasts_dropped(self) -> int:
        """Forecasts dropped unpublished: more than ``qos_depth`` were waiting (the oldest
        waiting one goes; only with ``forecast_rate`` 0 and a backlog)."""
        return self._forecasts.dropped

    @property
    def previews_out_of_reach(self) -> tuple[float, ...]:
        """The preview horizons H (s) at or beyond ``forecast_horizon``: now + H lies within
        the forecast horizon of the last rectification only while the node clock is at or
        behind that measurement's stamp, so their topics stay (nearly) silent."""
        return previews_out_of_reach(self._settings.preview_horizons,
                                    self._config.forecast_horizon)

    def _report_previews_out_of_reach(self) -> None:
        out = self.previews_out_of_reach
        if out:  # (the defaults do this: a 10 s preview, a 10 s horizon)
            log_line(self._log(), (
                f"preview_horizons {list(out)} s >= forecast_horizon "
                f"{self._config.forecast_horizon:g} s: "
                f"{', '.join(preview_topic(h)[2:] for h in out)} published only while "
                "now + H lies within forecast_horizon of the last measurement, not once "
                "the clock is past its stamp; raise forecast_horizon to see them"),
                warn=False)

    # --- access for tests and tools --------------------------------------------------------

    @property
    def predictor(self) -> OnlinePredictor:
        return self._predictor

    @property
    def config(self) -> PredictorConfig:
        return self._config

    def _log(self) -> Any:
        return self.get_logger()  # type: ignore[no-untyped-call, unused-ignore]

    def now_seconds(self) -> float:
        return float(self.get_clock().now().nanoseconds) * 1e-9

    def now_ns(self) -> int:
        return int(self.get_clock().now().nanoseconds)

    def _guarded(self, callback: Callable[..., None], *args: Any) -> None:
        """Run ``callback`` behind the node's one last-resort guard (module doc)."""
        try:
            callback(*args)
        except Exception as exc:  # last resort: no exception may leave a callback
            self.callback_errors += 1
            name = getattr(callback, "__name__", "callback")
            self._log_throttled(f"callback.{name}", (
                f"{name} failed ({type(exc).__name__}: {_one_line(str(exc))[:300]}); "
                f"{self.callback_errors} callback errors so far"))

    # --- inputs ----------------------------------------------------------------------------

    def _subscribe(self, msg_type: Any, topic: str, callback: Any, qos: QoSProfile,
                   source: str) -> None:
        """A subscription with a message-lost event handler where the middleware has one.

        Raw: the callback gets the CDR bytes, decoded by :mod:`attitude_predictor.ros.codec`
        straight into the predictor's record (no message object is built).
        """
        def guarded(msg: Any, info: Any) -> None:
            self._guarded(callback, msg, info)
            self._drain(source, callback)
            self._forecasts.run()  # forecasts and states once nothing is queued

        handler: Any = WithMessageInfo(guarded)  # (rclpy's stubs: one parameter)

        if self.message_lost_events:
            def on_lost(info: QoSMessageLostInfo) -> None:
                self._predictor.note_lost(int(info.total_count_change), source=source)

            events = SubscriptionEventCallbacks(
                message_lost=lambda info: self._guarded(on_lost, info))
            try:
                self._subscriptions_by_input[source] = self.create_subscription(
                    msg_type, topic, handler, qos, event_callbacks=events, raw=True)
                return
            except UnsupportedEventTypeError:
                self.message_lost_events = False
        self._subscriptions_by_input[source] = self.create_subscription(
            msg_type, topic, handler, qos, raw=True)

    def _drain(self, source: str, callback: Callable[[Any, Any], None], *,
               limit: int | None = None) -> None:
        """Take what else is queued on this input now (at most ``qos_depth`` messages, or
        ``limit``) in the same callback, in order: a node that fell behind catches up
        without paying an executor round per message (rclpy's ``SingleThreadedExecutor``
        costs a few hundred microseconds of CPU per callback, more than the rectification
        itself). Each message gets its own guard, sequence check and outcome, as from the
        executor."""
        subscription = self._subscriptions_by_input.get(source)
        if subscription is None:
            return
        for _ in range(self._config.qos_depth if limit is None else limit):
            try:
                with subscription.handle:
                    taken = subscription.handle.take_message(subscription.msg_type, True)
            except Exception:  # destroyed meanwhile (InvalidHandle): the executor's turn
                return
            if taken is None:
                return
            self._guarded(callback, taken[0], taken[1])

    def _track_sequence(self, source: str, info: Any) -> None:
        """Count a jump in the publication sequence number as lost messages.

        Not while several publishers are matched (the message info names no publisher:
        their numbers interleave); none matched is the one that just left, whose last
        messages are still queued. A number that goes back (a restarted publisher)
        starts over; a middleware that does not fill it in (None) gives nothing.
        """
        seq = info.get("publication_sequence_number") if isinstance(info, dict) else None
        if (isinstance(seq, bool) or not isinstance(seq, int) or not 0 < seq < 2**63
                or self._subscriptions_by_input[source].get_publisher_count() > 1):
            self._last_sequence[source] = None
            return
        last = self._last_sequence[source]
        self._last_sequence[source] = seq
        if last is not None and seq > last + 1:
            self._predictor.note_lost(seq - last - 1, source=source, kind="sequence")

    def _on_imu_message(self, msg: bytes, info: Any) -> None:
        self._track_sequence(IMU, info)
        self._on_imu(msg)

    def _on_torque_message(self, msg: bytes, info: Any) -> None:
        self._track_sequence(TORQUE, info)
        self._on_torque(msg)

    def _on_late_torque_message(self, msg: WrenchStamped) -> None:
        self.late_joiner_commands += 1
        self._on_torque(msg, late_joiner=True)

    def _on_imu(self, msg: Imu | bytes) -> None:
        """An Imu message (or its CDR bytes): rectify, then forecast when one is due."""
        measurement = conv.imu_input(msg)
        outcome = self._predictor.add_imu(measurement, now_ns=self.now_ns())
        probe = self.latency_probe
        if probe is not None:
            probe("rectified", measurement.stamp_ns)
        if outcome.reason is not None or outcome.renormalized or outcome.reset:
            self._report("imu", outcome)
        if outcome.accepted and outcome.forecast_due:
            request = self._predictor.forecast_request()
            if request is not None:  # computed and published once nothing is queued
                self._forecasts.submit(request, measurement.stamp_ns)
        self._report_failures()

    def _publish_forecast(self, forecast: Forecast, stamp_ns: int | None) -> Iterator[None]:
        """Publish one forecast: the one of the IMU message of header stamp ``stamp_ns``
        (in steps: :mod:`attitude_predictor.ros.deferred`)."""
        self._last_forecast = forecast
        multi, spin = self._encoder.encode(forecast)  # bytes: no message objects
        if forecast.attitude_known:  # its rotations would be placeholders
            self._forecast_pub.publish(multi)
        probe = self.latency_probe
        if probe is not None:
            probe("forecast", stamp_ns)
        yield
        self._spin_pub.publish(spin)

    def _on_torque(self, msg: WrenchStamped | bytes, *, late_joiner: bool = False) -> None:
        """A torque command; ``late_joiner``: delivered by transient-local durability
        (a subscription of that durability) to this node after it was published."""
        outcome = conv.feed_torque(self._predictor, msg, now_ns=self.now_ns(),
                                   late_joiner=late_joiner)
        self._report("torque_cmd", outcome)
        self._report_failures()

    def _report(self, source: str, outcome: Outcome) -> None:
        if outcome.reason is not None:
            counts = self._predictor.counters().inputs[source].rejected
            detail = f" ({outcome.detail})" if outcome.detail else ""
            self._log_throttled(
                f"{source}.{outcome.reason}",
                f"rejected {source} message: {outcome.reason}{detail}; "
                f"{counts.get(outcome.reason, 0)} so far")
        if outcome.renormalized:
            self._log_throttled("renormalized", "imu orientation was not a unit quaternion: "
                                "renormalised (counted in renormalized)")
        if outcome.reset:
            self._log_throttled(f"reset.{outcome.reset_reason}", f"{source} stamp " + (
                outcome.detail or "jumped back by more than time_jump_threshold, confirmed")
                + f": predictor reset ({outcome.reset_reason})", warn=False)

    def _report_failures(self) -> None:
        failures = self._predictor.propagation_failure_count
        if failures != self._last_failures:
            self._last_failures = failures
            self._log_throttled("propagation_failed", "propagation failed, last good state "
                                f"kept: {self._predictor.last_failure}")

    def _log_throttled(self, key: str, text: str, *, warn: bool = True) -> None:
        now = time.monotonic()
        last = self._last_log.get(key)
        if last is not None and now - last < _LOG_EVERY_S:
            return
        self._last_log[key] = now
        log_line(self._log(), text, warn=warn)

    # --- timers ----------------------------------------------------------------------------

    def _on_publish(self) -> None:
        """The publish timer: the states at now and now + H from the state fixed now,
        computed and published after the forecasts that wait."""
        request = self._predictor.forecast_request()
        if request is not None:
            self._forecasts.submit_states(request, self.now_ns())
        # on sim time no input is taken here: a timer does not know whether the clock
        # messages that precede the queued measurements have been taken (the imu
        # callbacks do that); on the system clock the measurements queued meanwhile are
        # taken between the jobs' steps
        clock = self.get_clock()
        self._forecasts.run(take_inputs=not getattr(clock, "ros_time_is_active", True))

    def _on_publish_states(self, request: ForecastRequest, now_ns: int) -> Iterator[None]:
        """~/attitude, ~/odometry at ``now_ns`` and the previews, the prediction for now + H
        on each preview topic while now + H lies within the forecast horizon of the last
        rectification (all from one propagation); in steps, the computation and then each
        message (:mod:`attitude_predictor.ros.deferred`)."""
        publishers = list(self._preview_pubs.items())
        states = self._forecasts.states_at_ns(
            request, [now_ns] + [now_ns + round(h * 1e9) for h, _ in publishers])
        state = states[0]
        if state is None:
            return
        if not state.attitude_known:  # /diagnostics says why (attitude_known false)
            self._log_throttled("attitude_unknown", "attitude unknown after a gap too long "
                                "to bridge: ~/attitude, ~/odometry and ~/forecast withheld "
                                "until a measurement carries an orientation", warn=False)
            return
        encoder = self._state_encoder  # bytes: no message objects
        yield
        self._attitude_pub.publish(encoder.attitude(state))
        yield
        self._odometry_pub.publish(encoder.odometry(state))
        for (_, publisher), preview in zip(publishers, states[1:], strict=True):
            if preview is not None:  # None beyond the horizon
                yield
                publisher.publish(encoder.odometry(preview))

    def _on_diagnostics(self) -> None:
        now = self.now_seconds()
        counters = self._predictor.counters()
        if counters.lost != self._last_lost:
            self._last_lost = counters.lost
            self._log_throttled("lost", f"input messages lost: {counters.lost} so far "
                                f"(by sequence number {counters.lost_sequence}, by imu stamp "
                                f"gaps {counters.lost_gaps}, by QoS events "
                                f"{counters.lost_qos})")
        hardware_id = self._settings.hardware_id or self.get_name()
        statuses = [
            conv.prediction_status(self._predictor, self._last_forecast, now=now,
                                   hardware_id=hardware_id),
            conv.spin_rate_status(self._predictor, self._last_forecast,
                                  hardware_id=hardware_id),
        ]
        statuses[0].values.append(KeyValue(key="callback_errors",
                                           value=str(self.callback_errors)))
        for status in statuses:  # "<name>: prediction", "<name>: spin rate"
            status.name = f"{self.status_prefix}:{status.name.split(':', 1)[-1]}"
        self._diagnostics_pub.publish(conv.diagnostic_array(now, statuses))

    # --- parameters ------------------------------------------------------------------------

    def set_parameters(self, parameter_list: list[Parameter]) -> list[Any]:
        """Set ``parameter_list`` all or none, validated as one configuration."""
        return self._params.set_all(parameter_list)

    def _apply_parameters(self, settings: NodeSettings, changed: frozenset[str]) -> None:
        old = self._config
        config = settings.config
        self._settings = settings
        self._config = config
        if self._predictor.reconfigure(config):
            self._forecasts.clear()  # forecasts of the forgotten state are not published
            self._last_forecast = None
            self._predictor.warm_up()
            self._log().info(
                f"parameters {', '.join(sorted(changed))} changed: predictor re-initialised")
        if config.publish_rate != old.publish_rate:
            timer = PeriodicTimer(self, 1.0 / config.publish_rate,
                                  lambda: self._guarded(self._on_publish))
            self._publish_timer.destroy()
            self._publish_timer = timer
        if config.forecast_horizon != old.forecast_horizon:
            self._report_previews_out_of_reach()
        if "diagnostics_period" in changed:
            timer = PeriodicTimer(self, settings.diagnostics_period,
                                  lambda: self._guarded(self._on_diagnostics))
            self._diagnostics_timer.destroy()
            self._diagnostics_timer = timer


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def main(args: list[str] | None = None) -> int:
    """Run the node: ``ros2 run attitude_predictor predictor_node [--ros-args ...]``."""
    configure_process()
    return run(PredictorNode, NODE_NAME, args, executor=make_executor,
               before_spin=settle_start_up_heap)


if __name__ == "__main__":
    sys.exit(main())
