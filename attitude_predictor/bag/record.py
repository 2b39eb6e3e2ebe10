"""``attitude-predictor record``: simulate a scenario and write a rosbag2 bag.

Simulator and torque profile run in one process, as fast as the integrator goes, and
their messages are written with the ``rosbags`` library (metadata version 9, mcap or
sqlite3 storage):

* ``/torque_cmd`` (``geometry_msgs/msg/WrenchStamped``): the scenario's torque schedule,
  each command stamped with the time it takes effect (as ``torque_profile_node``);
  offered reliable, transient local (as that node).
* ``/imu`` (``sensor_msgs/msg/Imu``): the IMU model of :mod:`attitude_predictor.core.
  simulation` (as ``simulator_node``); offered with the sensor-data profile.
* ``/truth`` (``nav_msgs/msg/Odometry``): the true attitude and body rates; reliable.
* ``/tf`` (``tf2_msgs/msg/TFMessage``): the true attitude as the transform inertial
  frame -> body frame, at the truth samples (as a tf2 broadcaster: reliable, depth 100).

Bag time (the record timestamp) = header stamp = simulation time, to the nanosecond;
no ``/clock`` is recorded (``ros2 bag play --clock`` publishes its own). Bags are
written by :class:`~attitude_predictor.bag.bagwriter.BagWriter` (``ros_distro: jazzy``,
mcap channels with ``topic_type_hash``) into a staging folder beside ``OUT`` and moved
into place when complete (:mod:`~attitude_predictor.bag.staging`): a failed or
interrupted run leaves no partial bag. An existing ``OUT`` is refused unless ``force``
is set, and then replaced only if it is a bag this tool wrote.

Limits (refused before any work): rates up to :data:`MAX_RATE` Hz, at most
:data:`MAX_MESSAGES` messages, stamps below 2^31 s (``builtin_interfaces/Time.sec`` is
an int32), orientation noise up to pi rad.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import StoragePlugin

from attitude_predictor.bag import messages as m
from attitude_predictor.bag.bagwriter import BagWriter
from attitude_predictor.bag.staging import (
    CUSTOM_PREFIX,
    StagedOutputs,
    StagingError,
    raise_if_terminated,
)
from attitude_predictor.core.scenario import Scenario
from attitude_predictor.core.simulation import (
    ImuModel,
    ImuNoise,
    ImuSample,
    TorqueCommand,
    TruthSample,
    scenario_commands,
    simulate,
    simulator_from_scenario,
)

__all__ = [
    "CUSTOM_PREFIX",
    "IMU_TOPIC",
    "MAX_MESSAGES",
    "MAX_RATE",
    "MAX_STAMP",
    "STORAGES",
    "TF_TOPIC",
    "TORQUE_TOPIC",
    "TRUTH_TOPIC",
    "RecordError",
    "RecordSettings",
    "RecordSummary",
    "record_bag",
]

IMU_TOPIC = "/imu"
TORQUE_TOPIC = "/torque_cmd"
TRUTH_TOPIC = "/truth"
TF_TOPIC = "/tf"
STORAGES: dict[str, StoragePlugin] = {"mcap": StoragePlugin.MCAP,
                                      "sqlite3": StoragePlugin.SQLITE3}
Storage = Literal["mcap", "sqlite3"]

# What the nodes offer. simulator_node publishes imu with the system-default profile
# (REP-2003), which rmw_fastrtps_cpp offers as reliable, transient-local, keep last 1
# (Fast DDS's own defaults: what a subscriber sees in the graph).
_IMU_DEPTH = 1
_TRUTH_DEPTH = 50
_TF_DEPTH = 100  # tf2_ros.TransformBroadcaster
# Bounds of a recording: the simulator samples one second of each grid at a time, so
# memory grows with the rate; the bag grows with the message count (~0.4 kB each).
MAX_RATE = 10_000.0  # Hz, IMU and truth
MAX_MESSAGES = 50_000_000
MAX_STAMP = 2.0**31 - 1.0  # s: builtin_interfaces/Time.sec is an int32


class RecordError(ValueError):
    """Settings or an output path that cannot give a bag."""


@dataclass(frozen=True)
class RecordSettings:
    """The simulator and IMU settings (defaults = ``config/simulator.yaml``)."""

    imu_rate: float = 50.0
    truth_rate: float = 50.0
    noise: ImuNoise = field(default_factory=lambda: ImuNoise(
        angular_velocity_stddev=0.0005, orientation_stddev=0.001))
    seed: int = 0
    start_time: float = 1.0
    body_frame_id: str = "base_link"
    inertial_frame_id: str = "inertial"

    def __post_init__(self) -> None:
        for name in ("imu_rate", "truth_rate"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise RecordError(f"{name.replace('_', '-')} must be a finite number > 0 Hz, "
                                  f"got {value}")
            if value > MAX_RATE:
                raise RecordError(f"{name.replace('_', '-')} {value:g} Hz is above the limit "
                                  f"of {MAX_RATE:g} Hz")
        if not (math.isfinite(self.start_time) and 0.0 <= self.start_time < MAX_STAMP):
            raise RecordError(f"start-time must be a finite number in [0, {MAX_STAMP:.0f}) s "
                              f"(the int32 seconds of a ROS stamp), got {self.start_time}")
        sigma = self.noise.orientation_stddev
        if sigma > math.pi:
            raise RecordError(f"orientation-stddev must be at most pi rad (< 0: no "
                              f"orientation), got {sigma:g}")
        if self.noise.angular_velocity_stddev > 1e150:
            raise RecordError(f"angular-velocity-stddev {self.noise.angular_velocity_stddev:g} "
                              "rad/s is too large (its square, the covariance, overflows)")
        if not self.body_frame_id or not self.inertial_frame_id:
            raise RecordError("frame ids must not be empty")
        if self.body_frame_id == self.inertial_frame_id:
            raise RecordError(f"body and inertial frame ids must differ, both are "
                              f"{self.body_frame_id!r}")


@dataclass(frozen=True)
class RecordSummary:
    """What was written: path, storage, message counts per topic, simulated span."""

    path: Path
    storage: str
    counts: dict[str, int]
    start_time: float
    end_time: float


def record_bag(
    out: str | Path,
    scenario: Scenario,
    *,
    storage: str = "mcap",
    duration: float | None = None,
    settings: RecordSettings | None = None,
    force: bool = False,
    progress: Callable[[float], None] | None = None,
) -> RecordSummary:
    """Simulate ``scenario`` for ``duration`` s (default: the scenario's) into bag ``out``.

    ``progress`` is called with the fraction done. Raises :class:`RecordError` for an
    unknown storage, a bad duration, or an existing ``out`` without ``force``.
    """
    if storage not in STORAGES:
        raise RecordError(f"unknown storage {storage!r}; choose one of {', '.join(STORAGES)}")
    cfg = settings if settings is not None else RecordSettings()
    span = scenario.duration if duration is None else float(duration)
    if not (math.isfinite(span) and span > 0.0):
        raise RecordError(f"duration must be a finite number > 0 s, got {span}")
    if cfg.start_time + span >= MAX_STAMP:
        raise RecordError(f"start-time + duration = {cfg.start_time + span:.0f} s is beyond "
                          f"the last ROS stamp, {MAX_STAMP:.0f} s (int32 seconds)")
    messages = (math.floor(span * cfg.imu_rate) + 1) + 2 * (math.floor(span * cfg.truth_rate)
                                                           + 1)
    if messages > MAX_MESSAGES:
        raise RecordError(f"the bag would hold ~{messages:.3g} messages, above the limit of "
                          f"{MAX_MESSAGES:.3g}; lower --duration or the rates")
    out_path = Path(out)
    staged = StagedOutputs()
    try:
        target = staged.add(out_path, flag="OUT", kind="bag", force=force)
    except StagingError as exc:
        raise RecordError(str(exc)) from None

    simulator = simulator_from_scenario(scenario, start_time=cfg.start_time)
    imu = ImuModel(cfg.noise, seed=cfg.seed)
    commands = [c for c in scenario_commands(scenario, start_time=cfg.start_time)
                if c.time <= cfg.start_time + span]
    defs = {t: m.message_definition(t)
            for t in (m.WRENCH_STAMPED, m.IMU, m.ODOMETRY, m.TF_MESSAGE)}

    with staged:
        writer = BagWriter(target, storage_plugin=STORAGES[storage])
        custom = {
            "tool": "record",
            "scenario": scenario.name,
            "inertia": json.dumps(list(scenario.inertia)),
            "spin_axis": scenario.spin_axis,
            "imu_rate": repr(cfg.imu_rate),
            "truth_rate": repr(cfg.truth_rate),
            "noise": json.dumps(asdict(cfg.noise)),
            "seed": str(cfg.seed),
            "body_frame_id": cfg.body_frame_id,
            "inertial_frame_id": cfg.inertial_frame_id,
        }
        for key, value in custom.items():
            writer.set_custom_data(CUSTOM_PREFIX + key, value)
        writer.open()
        try:
            def connect(topic: str, msgtype: str, qos: Qos) -> Connection:
                d = defs[msgtype]
                return writer.add_connection(topic, msgtype, msgdef=d.text, rihs01=d.rihs01,
                                             offered_qos_profiles=[qos])

            torque_conn = connect(TORQUE_TOPIC, m.WRENCH_STAMPED, m.offered_qos(
                reliability="reliable", durability="transient_local",
                depth=max(1, len(scenario.torque_schedule))))
            imu_conn = connect(IMU_TOPIC, m.IMU, m.offered_qos(
                reliability="reliable", durability="transient_local", depth=_IMU_DEPTH))
            truth_conn = connect(TRUTH_TOPIC, m.ODOMETRY, m.offered_qos(
                reliability="reliable", depth=_TRUTH_DEPTH))
            tf_conn = connect(TF_TOPIC, m.TF_MESSAGE, m.offered_qos(
                reliability="reliable", depth=_TF_DEPTH))
            counts = {TORQUE_TOPIC: 0, IMU_TOPIC: 0, TRUTH_TOPIC: 0, TF_TOPIC: 0}
            last = cfg.start_time
            for event in simulate(simulator, imu, duration=span, imu_rate=cfg.imu_rate,
                                  truth_rate=cfg.truth_rate, commands=commands):
                raise_if_terminated()
                if isinstance(event, TorqueCommand):
                    msg, msgtype, conn, topic = (
                        m.torque_message(event, frame_id=cfg.body_frame_id),
                        m.WRENCH_STAMPED, torque_conn, TORQUE_TOPIC)
                elif isinstance(event, ImuSample):
                    msg, msgtype, conn, topic = (
                        m.imu_message(event, frame_id=cfg.body_frame_id), m.IMU, imu_conn,
                        IMU_TOPIC)
                else:
                    assert isinstance(event, TruthSample)
                    msg, msgtype, conn, topic = (
                        m.truth_message(event, frame_id=cfg.inertial_frame_id,
                                        child_frame_id=cfg.body_frame_id),
                        m.ODOMETRY, truth_conn, TRUTH_TOPIC)
                stamp = m.stamp_ns(msg.header.stamp)
                writer.write(conn, stamp, m.serialize(msg, msgtype))
                counts[topic] += 1
                if isinstance(event, TruthSample):
                    tf = m.tf_message(stamp, event.quaternion, frame_id=cfg.inertial_frame_id,
                                      child_frame_id=cfg.body_frame_id)
                    writer.write(tf_conn, stamp, m.serialize(tf, m.TF_MESSAGE))
                    counts[TF_TOPIC] += 1
                if progress is not None and event.time > last:
                    last = event.time
                    progress((event.time - cfg.start_time) / span)
        except BaseException:
            writer.abort()
            raise
        writer.close()
        try:
            staged.commit()
        except StagingError as exc:
            raise RecordError(str(exc)) from None
    return RecordSummary(path=out_path, storage=storage, counts=counts,
                         start_time=cfg.start_time, end_time=cfg.start_time + span)
