"""``attitude-predictor record``: what a real Jazzy ``ros2 bag info`` / ``play`` needs.

Neither can run here, so the test checks what they read: a complete metadata.yaml of
version 9 (every field rosbag2's YAML decoder reads), the offered QoS profiles, message
definitions and RIHS01 type hashes equal to the installed interfaces', sqlite3 tables as
rosbag2 has them, and the mcap read back by an independent reader (``mcap`` +
``mcap_ros2.decoder``) whose values are the simulation's.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from ament_index_python.packages import get_package_share_directory
from bagtools import DURATION, GEOS, GYRO_STDDEV, NOISY, RATE, CliResult
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from attitude_predictor.bag import messages as m
from attitude_predictor.bag.record import IMU_TOPIC, TF_TOPIC, TORQUE_TOPIC, TRUTH_TOPIC
from attitude_predictor.core.scenario import Scenario
from attitude_predictor.core.simulation import (
    ImuModel,
    ImuSample,
    TorqueCommand,
    TruthSample,
    scenario_commands,
    simulate,
    simulator_from_scenario,
)

STORAGES = ("mcap", "sqlite3")
CLOCK_TOPIC = "/clock"  # not recorded: ros2 bag play --clock publishes its own
TYPES = {TORQUE_TOPIC: m.WRENCH_STAMPED, IMU_TOPIC: m.IMU, TRUTH_TOPIC: m.ODOMETRY,
         TF_TOPIC: m.TF_MESSAGE}
SAMPLES = int(DURATION * RATE) + 1  # both ends of the grid
QOS_KEYS = {"history", "depth", "reliability", "durability", "deadline", "lifespan",
            "liveliness", "liveliness_lease_duration", "avoid_ros_namespace_conventions"}
INFINITE = {"sec": 9223372036, "nsec": 854775807}  # RMW_DURATION_INFINITE in version 9


def _metadata(bag: Path) -> dict[str, Any]:
    data = yaml.safe_load((bag / "metadata.yaml").read_text())
    info = data["rosbag2_bagfile_information"]
    assert isinstance(info, dict)
    return info


def _installed(msgtype: str) -> tuple[str, str]:
    """(.msg text, RIHS01 hash) straight from the installed interface files; for a type
    not installed (tf2_msgs is not on PyPI), the rosbags Jazzy typestore's text and hash
    (that hash is computed from the type description as rosidl computes it)."""
    package, _, name = msgtype.split("/")
    if msgtype == m.TF_MESSAGE:
        store = get_typestore(Stores.ROS2_JAZZY)
        text = str(store.generate_msgdef(msgtype, ros_version=2)[0])
        return text.split("=" * 80 + "\n")[0], str(store.hash_rihs01(msgtype))
    share = Path(get_package_share_directory(package)) / "msg"
    text = (share / f"{name}.msg").read_text()
    description = json.loads((share / f"{name}.json").read_text())
    hashes = {h["type_name"]: h["hash_string"] for h in description["type_hashes"]}
    return text, hashes[msgtype]


def _simulated(geos: Scenario) -> list[Any]:
    """The events record_bag wrote for NOISY (same seed, same grid)."""
    sim = simulator_from_scenario(geos, start_time=NOISY.start_time)
    commands = [c for c in scenario_commands(geos, start_time=NOISY.start_time)
                if c.time <= NOISY.start_time + DURATION]
    return list(simulate(sim, ImuModel(NOISY.noise, seed=NOISY.seed), duration=DURATION,
                         imu_rate=RATE, truth_rate=RATE, commands=commands))


@pytest.mark.parametrize("storage", STORAGES)
def test_metadata_version_9_is_complete(bags: dict[str, Path], storage: str) -> None:
    bag = bags[f"noisy-{storage}"]
    info = _metadata(bag)
    assert info["version"] == 9
    assert info["storage_identifier"] == storage
    # every key rosbag2's decoder reads for version 9 (rosbag2_storage/yaml.hpp)
    for key in ("duration", "starting_time", "message_count", "topics_with_message_count",
                "compression_format", "compression_mode", "relative_file_paths", "files",
                "custom_data", "ros_distro"):
        assert key in info, key
    start_ns = int(NOISY.start_time * 1e9)
    assert info["starting_time"]["nanoseconds_since_epoch"] == start_ns
    assert info["duration"]["nanoseconds"] == int(DURATION * 1e9)
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["ros_distro"] == "jazzy"
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in info["topics_with_message_count"]}
    assert counts == {TORQUE_TOPIC: 1, IMU_TOPIC: SAMPLES, TRUTH_TOPIC: SAMPLES,
                      TF_TOPIC: SAMPLES}
    assert info["message_count"] == sum(counts.values())
    for entry in info["topics_with_message_count"]:
        topic = entry["topic_metadata"]
        assert set(topic) == {"name", "type", "serialization_format", "offered_qos_profiles",
                              "type_description_hash"}
        assert topic["type"] == TYPES[topic["name"]]
        assert topic["serialization_format"] == "cdr"
    suffix = ".mcap" if storage == "mcap" else ".db3"
    assert info["relative_file_paths"] == [f"{bag.name}{suffix}"]
    assert (bag / info["relative_file_paths"][0]).is_file()
    [file] = info["files"]
    assert file["path"] == info["relative_file_paths"][0]
    assert file["message_count"] == info["message_count"]
    assert file["starting_time"]["nanoseconds_since_epoch"] == start_ns
    assert file["duration"]["nanoseconds"] == int(DURATION * 1e9)
    custom = info["custom_data"]
    assert custom["attitude_predictor.scenario"] == "geos1_manoeuvre"
    assert json.loads(custom["attitude_predictor.inertia"]) == [100.0, 150.0, 185.42]
    assert all(isinstance(v, str) for v in custom.values())  # a string map in rosbag2


@pytest.mark.parametrize("storage", STORAGES)
def test_offered_qos_profiles_are_the_publishers(bags: dict[str, Path], storage: str) -> None:
    info = _metadata(bags[f"noisy-{storage}"])
    profiles = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
                for t in info["topics_with_message_count"]}
    expected = {  # simulator_node (imu: system default as Fast DDS offers it; truth depth
        # 50), torque_profile_node
        IMU_TOPIC: ("reliable", "transient_local", 1),
        TRUTH_TOPIC: ("reliable", "volatile", 50),
        TORQUE_TOPIC: ("reliable", "transient_local", 2),
        TF_TOPIC: ("reliable", "volatile", 100),  # tf2_ros.TransformBroadcaster
    }
    for topic, (reliability, durability, depth) in expected.items():
        [qos] = profiles[topic]
        assert set(qos) == QOS_KEYS
        assert (qos["reliability"], qos["durability"], qos["depth"]) == (
            reliability, durability, depth)
        assert qos["history"] == "keep_last"
        assert qos["liveliness"] == "automatic"
        for key in ("deadline", "lifespan", "liveliness_lease_duration"):
            assert qos[key] == INFINITE
        assert qos["avoid_ros_namespace_conventions"] is False


@pytest.mark.parametrize("storage", STORAGES)
def test_definitions_and_type_hashes_equal_the_installed(bags: dict[str, Path],
                                                         storage: str) -> None:
    with Reader(bags[f"noisy-{storage}"]) as reader:
        connections = {c.topic: c for c in reader.connections}
    assert set(connections) == set(TYPES)
    for topic, msgtype in TYPES.items():
        conn = connections[topic]
        text, rihs01 = _installed(msgtype)
        assert conn.digest == rihs01
        # rosbag2's layout: the root .msg verbatim, then each dependency after a delimiter
        definition = conn.msgdef.data
        assert definition.startswith(text)
        sections = definition.split("=" * 80 + "\n")
        assert sections[0].rstrip("\n") == text.rstrip("\n")
        # independent check: the stored text, parsed by rosbags' own .msg parser into an
        # empty typestore, hashes to the installed interface's RIHS01
        store = get_typestore(Stores.EMPTY)
        types = get_types_from_msg(sections[0], msgtype)
        for section in sections[1:]:
            header, body = section.split("\n", 1)
            assert header.startswith("MSG: ")
            name = header[5:].strip()
            package, short = name.split("/")[0], name.split("/")[-1]
            types.update(get_types_from_msg(body, f"{package}/msg/{short}"))
        store.register(types)
        assert store.hash_rihs01(msgtype) == rihs01


def test_sqlite3_tables_as_rosbag2_has_them(bags: dict[str, Path]) -> None:
    bag = bags["noisy-sqlite3"]
    db = sqlite3.connect(bag / f"{bag.name}.db3")
    try:
        [(version, distro)] = db.execute(
            "SELECT schema_version, ros_distro FROM schema").fetchall()
        assert version == 4 and distro == "jazzy"
        topics = db.execute("SELECT name, type, serialization_format, offered_qos_profiles, "
                            "type_description_hash FROM topics").fetchall()
        definitions = {row[0]: row[1:] for row in db.execute(
            "SELECT topic_type, encoding, encoded_message_definition, type_description_hash "
            "FROM message_definitions")}
        [(stored_metadata,)] = db.execute("SELECT metadata FROM metadata").fetchall()
    finally:
        db.close()
    assert {t[0]: t[1] for t in topics} == TYPES
    for _name, msgtype, fmt, qos_text, rihs01 in topics:
        assert fmt == "cdr"
        assert rihs01 == _installed(msgtype)[1]
        [qos] = yaml.safe_load(qos_text)
        assert set(qos) == QOS_KEYS
        encoding, text, definition_hash = definitions[msgtype]
        assert encoding == "ros2msg" and definition_hash == rihs01
        assert text.startswith(_installed(msgtype)[0])
    assert yaml.safe_load(stored_metadata)["version"] == 9
    assert yaml.safe_load(stored_metadata)["ros_distro"] == "jazzy"


def test_mcap_reads_back_with_an_independent_reader(bags: dict[str, Path],
                                                    geos: Scenario) -> None:
    bag = bags["noisy-mcap"]
    with (bag / f"{bag.name}.mcap").open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        stored = {record.name: record.metadata for record in reader.iter_metadata()}
        assert yaml.safe_load(stored["rosbag2"]["serialized_metadata"])["ros_distro"] == "jazzy"
        summary = reader.get_summary()
        assert summary is not None
        schemas = {s.name: s for s in summary.schemas.values()}
        schemas_by_id = {s.id: s.name for s in summary.schemas.values()}
        assert set(schemas) == set(TYPES.values())
        for msgtype, schema in schemas.items():
            assert schema.encoding == "ros2msg"
            assert schema.data.decode().startswith(_installed(msgtype)[0])
        info = _metadata(bag)
        profiles = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
                    for t in info["topics_with_message_count"]}
        offered = {IMU_TOPIC: m.offered_qos(reliability="reliable",
                                            durability="transient_local", depth=1),
                   TRUTH_TOPIC: m.offered_qos(reliability="reliable", depth=50),
                   TORQUE_TOPIC: m.offered_qos(reliability="reliable",
                                               durability="transient_local", depth=2),
                   TF_TOPIC: m.offered_qos(reliability="reliable", depth=100)}
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            text = channel.metadata["offered_qos_profiles"]
            assert yaml.safe_load(text) == profiles[channel.topic]
            assert text == m.qos_profiles_yaml([offered[channel.topic]])
            # as rosbag2's mcap plugin: the channel's type hash, the installed interface's
            assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}
            assert channel.metadata["topic_type_hash"] == _installed(
                schemas_by_id[channel.schema_id])[1]
        decoded: dict[str, list[tuple[int, int, Any]]] = {t: [] for t in TYPES}
        for _, channel, message, value in reader.iter_decoded_messages():
            decoded[channel.topic].append((message.log_time, message.publish_time, value))
    events = _simulated(geos)
    expected = {
        TORQUE_TOPIC: [e for e in events if isinstance(e, TorqueCommand)],
        IMU_TOPIC: [e for e in events if isinstance(e, ImuSample)],
        TRUTH_TOPIC: [e for e in events if isinstance(e, TruthSample)],
        TF_TOPIC: [e for e in events if isinstance(e, TruthSample)],
    }
    for topic, values in decoded.items():
        assert len(values) == len(expected[topic])
        for (log_time, publish_time, value), event in zip(values, expected[topic],
                                                          strict=True):
            header = value.transforms[0].header if topic == TF_TOPIC else value.header
            stamp = header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
            assert log_time == publish_time == stamp == round(event.time * 1e9)
            if isinstance(event, TorqueCommand):
                t = value.wrench.torque
                assert [t.x, t.y, t.z] == event.torque.tolist()
            elif topic == TF_TOPIC:  # inertial -> body: the true attitude
                [tf] = value.transforms
                assert (tf.header.frame_id, tf.child_frame_id) == (
                    NOISY.inertial_frame_id, NOISY.body_frame_id)
                assert tf.header.stamp.sec * 1_000_000_000 + tf.header.stamp.nanosec == stamp
                r, p = tf.transform.rotation, tf.transform.translation
                assert [r.x, r.y, r.z, r.w] == event.quaternion.tolist()
                assert [p.x, p.y, p.z] == [0.0, 0.0, 0.0]
            elif isinstance(event, ImuSample):
                w = value.angular_velocity
                assert [w.x, w.y, w.z] == event.angular_velocity.tolist()
                assert event.orientation is not None
                o = value.orientation
                assert [o.x, o.y, o.z, o.w] == event.orientation.tolist()
                assert value.angular_velocity_covariance[0] == pytest.approx(
                    GYRO_STDDEV ** 2, rel=1e-12)
                assert value.linear_acceleration_covariance[0] == -1.0  # REP-145
            else:
                w, q = value.twist.twist.angular, value.pose.pose.orientation
                assert [w.x, w.y, w.z] == event.omega.tolist()
                assert [q.x, q.y, q.z, q.w] == event.quaternion.tolist()
                assert value.child_frame_id == NOISY.body_frame_id
                assert value.header.frame_id == NOISY.inertial_frame_id


@pytest.mark.parametrize("storage", STORAGES)
def test_bag_time_is_the_header_stamp(bags: dict[str, Path], storage: str) -> None:
    with Reader(bags[f"noisy-{storage}"]) as reader:
        seen = 0
        previous = -1
        for conn, timestamp, data in reader.messages():
            msg = m.decode(data, conn.msgtype)
            header = msg.transforms[0].header if conn.msgtype == m.TF_MESSAGE else msg.header
            assert timestamp == m.stamp_ns(header.stamp)
            assert timestamp >= previous  # record order is time order
            previous = timestamp
            seen += 1
    assert seen == 3 * SAMPLES + 1
    with Reader(bags[f"noisy-{storage}"]) as reader:
        assert CLOCK_TOPIC not in {c.topic for c in reader.connections}


def test_messages_are_the_nodes_messages(geos: Scenario) -> None:
    """The CDR record writes decodes (rclpy) to what simulator_node publishes for the same
    sample: the types and field contents are the nodes'."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Imu

    from attitude_predictor.ros import simulator_node as node

    events = _simulated(geos)[:8]
    for event in events:
        if isinstance(event, ImuSample):
            ours = deserialize_message(m.serialize(m.imu_message(
                event, frame_id="base_link"), m.IMU), Imu)
            assert ours == node.imu_message(event, "base_link")
        elif isinstance(event, TruthSample):
            from nav_msgs.msg import Odometry

            ours = deserialize_message(m.serialize(m.truth_message(
                event, frame_id="inertial", child_frame_id="base_link"), m.ODOMETRY), Odometry)
            assert ours == node.truth_message(event, frame_id="inertial",
                                              child_frame_id="base_link")
    no_orientation = ImuModel(seed=0).measure_one(TruthSample(1.0, np.ones(3), np.array(
        [0.0, 0.0, 0.0, 1.0])))
    ours = deserialize_message(m.serialize(m.imu_message(no_orientation, frame_id="b"),
                                           m.IMU), Imu)
    assert ours == node.imu_message(no_orientation, "b")
    assert ours.orientation_covariance[0] == -1.0


def _record_args(out: Path, *extra: str) -> list[str]:
    return ["record", str(out), "--scenario", str(GEOS), "--duration", "1",
            "--imu-rate", "10", "--truth-rate", "10", *extra]


def test_record_cli_refuses_to_overwrite_without_force(
        tmp_path: Path, cli: Callable[[Sequence[str]], CliResult]) -> None:
    out = tmp_path / "bag"
    first = cli(_record_args(out))
    assert first.code == 0 and "wrote" in first.out
    before = (out / "metadata.yaml").read_text()
    again = cli(_record_args(out, "--seed", "9"))
    assert again.code == 2
    assert again.err_lines == [f"attitude-predictor record: error: OUT {out} exists; give "
                               "--force to replace it"]
    assert (out / "metadata.yaml").read_text() == before
    forced = cli(_record_args(out, "--seed", "9", "--force", "--storage", "sqlite3"))
    assert forced.code == 0
    assert _metadata(out)["storage_identifier"] == "sqlite3"
    assert sorted(p.name for p in out.iterdir()) == ["bag.db3", "metadata.yaml"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]  # no staging left


@pytest.mark.parametrize(("extra", "message"), [
    (["--storage", "rosbag1"], "unknown storage 'rosbag1'"),
    (["--duration", "-3"], "--duration must be a finite number > 0 s"),
    (["--imu-rate", "0"], "imu-rate must be a finite number > 0 Hz"),
    (["--variant", "nope"], "has no variant 'nope' (known: manoeuvre_1, manoeuvre_2)"),
    (["--angular-velocity-stddev", "-1"], "angular_velocity_stddev must be"),
])
def test_record_cli_errors_are_one_line(tmp_path: Path, cli: Callable[[Sequence[str]], CliResult],
                                        extra: list[str], message: str) -> None:
    out = tmp_path / "bag"
    result = cli(_record_args(out, *extra))
    assert result.code == 2
    [line] = result.err_lines
    assert line.startswith("attitude-predictor record: error: ") and message in line
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_record_cli_missing_scenario(tmp_path: Path,
                                     cli: Callable[[Sequence[str]], CliResult]) -> None:
    result = cli(["record", str(tmp_path / "bag"), "--scenario", str(tmp_path / "none.yaml")])
    assert result.code == 2
    [line] = result.err_lines
    assert "none.yaml" in line and "Traceback" not in result.err
