"""Replay never scores against a topic it guessed, says which topics it used, and
explains bags it cannot replay (foreign bags from rosbag2's own tests, ROS 1 bags,
every IMU message refused)."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest
from bagtools import CliResult
from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from attitude_predictor.bag import messages as m

Cli = Callable[[Sequence[str]], CliResult]
PREFIX = "attitude-predictor replay: error: "
DATA = Path(__file__).parent / "data"  # rosbag2's test bags (data/README.md)


def _with_odometry(src: Path, dst: Path, *, truth_as: str | None) -> None:
    """``src`` with its /truth renamed to ``truth_as`` (None: dropped), plus a wheel
    odometry topic (a copy of the truth with its attitude far off)."""
    with Reader(src) as reader, Writer(dst, version=9,
                                       storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}
        for c in reader.connections:
            if c.topic == "/truth" and truth_as is None:
                continue
            topic = truth_as if c.topic == "/truth" else c.topic
            conns[c.id] = writer.add_connection(topic, c.msgtype, msgdef=c.msgdef.data,
                                                rihs01=c.digest)
        truth = next(c for c in reader.connections if c.topic == "/truth")
        odom = writer.add_connection("/wheel/odom", m.ODOMETRY, msgdef=truth.msgdef.data,
                                     rihs01=truth.digest)
        for c, t, data in reader.messages():
            if c.id in conns:
                writer.write(conns[c.id], t, data)
            if c.topic == "/truth":
                msg = m.decode(data, m.ODOMETRY)
                msg.pose.pose.orientation.x, msg.pose.pose.orientation.w = 1.0, 0.0
                writer.write(odom, t, m.serialize(msg, m.ODOMETRY))
        for key, value in (reader.storage.metadata.custom or {}).items():
            writer.set_custom_data(key, value)


def _replay(cli: Cli, bag: Path, tmp_path: Path, *extra: str) -> tuple[CliResult, dict]:
    report = tmp_path / f"r{len(list(tmp_path.iterdir()))}"
    result = cli(["replay", str(bag), "--horizons", "1,5", "--report", str(report), *extra])
    assert result.code == 0, result.err
    return result, json.loads((report / "report.json").read_text())


def test_other_odometry_is_named_and_never_taken(bags: dict[str, Path], tmp_path: Path,
                                                 cli: Cli) -> None:
    bag = tmp_path / "robot"
    _with_odometry(bags["noisy-mcap"], bag, truth_as=None)
    result, report = _replay(cli, bag, tmp_path)
    assert report["reference"] == "imu" and report["topics"]["truth"] is None
    assert report["topics_used"]["truth"] == {
        "topic": None, "type": None,
        "chosen_by": "no /truth topic: rates scored against later IMU measurements"}
    assert report["topics_used"]["imu"] == {"topic": "/imu", "type": m.IMU,
                                            "chosen_by": "default name"}
    assert ("note: not scoring against /wheel/odom (nav_msgs/msg/Odometry, not named /truth): "
            "to use one as the truth give --truth-topic /wheel/odom") in result.err
    assert "topics used: imu /imu (default name), torque /torque_cmd (default name), truth " \
           "none" in result.out
    assert all(row["attitude_error_rms_rad"] is None for row in report["horizons"])
    # named, it is used (and its attitude is far off: ~pi rad)
    _, named = _replay(cli, bag, tmp_path, "--truth-topic", "/wheel/odom")
    assert named["reference"] == "truth"
    assert named["horizons"][0]["attitude_error_rms_rad"] > 2.0


def test_truth_topic_none_scores_against_later_imu(bags: dict[str, Path], tmp_path: Path,
                                                   cli: Cli) -> None:
    bag = tmp_path / "flight"
    _with_odometry(bags["noisy-mcap"], bag, truth_as="/truth")
    _, with_truth = _replay(cli, bag, tmp_path)
    assert with_truth["reference"] == "truth" and with_truth["topics"]["truth"] == "/truth"
    _, report = _replay(cli, bag, tmp_path, "--truth-topic", "none")
    assert report["reference"] == "imu"
    assert report["topics"] == {"imu": "/imu", "torque": "/torque_cmd", "truth": None}
    assert report["topics_used"]["truth"]["chosen_by"] == (
        "--truth-topic none: rates scored against later IMU measurements")
    assert "/truth" not in report["messages"]
    for row in report["horizons"]:
        assert row["attitude_error_rms_rad"] is None and row["rate_error_rms_rad_s"] > 0
    _, no_torque = _replay(cli, bag, tmp_path, "--torque-topic", "none")
    assert no_torque["topics"]["torque"] is None


@pytest.mark.parametrize(("params", "reason", "fix"), [
    ({"body_frame_id": "imu_link"}, "wrong_frame 401 of 401", "set imu_frame_id"),
    ({"max_abs_rate": 0.1}, "absurd_magnitude 401 of 401", "raise max_abs_rate"),
])
def test_every_imu_message_refused_is_an_error(bags: dict[str, Path], tmp_path: Path,
                                               cli: Cli, params: dict[str, object],
                                               reason: str, fix: str) -> None:
    path = tmp_path / "p.yaml"
    path.write_text(json.dumps({"attitude_predictor": {"ros__parameters": params}}))
    report, written = tmp_path / "r", tmp_path / "wb"
    result = cli(["replay", str(bags["noisy-mcap"]), "--params", str(path), "--report",
                  str(report), "--write-bag", str(written)])
    assert result.code == 2
    [line] = result.err_lines
    assert line.startswith(f"{PREFIX}every /imu message was refused: {reason}"), line
    assert fix in line
    assert not report.exists() and not written.exists()


def test_a_ros1_bag_gets_a_conversion_hint(tmp_path: Path, cli: Cli) -> None:
    bag = tmp_path / "flight.bag"
    bag.write_bytes(b"#ROSBAG V2.0\n")
    result = cli(["replay", str(bag)])
    assert result.code == 2
    assert result.err_lines == [f"{PREFIX}{bag} is a ROS 1 bag; convert it to rosbag2 first: "
                                f"rosbags-convert --src {bag} --dst {tmp_path / 'flight'}"]


@pytest.mark.parametrize(("name", "message"), [
    ("mcap_talker", "no sensor_msgs/msg/Imu topic in the bag (topics: /parameter_events "
                    "(rcl_interfaces/msg/ParameterEvent), /rosout (rcl_interfaces/msg/Log), "
                    "/topic (std_msgs/msg/String))"),
    ("sqlite3_talker", "no sensor_msgs/msg/Imu topic in the bag"),
    ("mcap_wrong_rmw_test", "serialization format 'wrong_format' (topics /array_topic, "
                            "/test_topic) is not supported; only 'cdr'"),
])
def test_rosbag2_test_bags_get_a_clear_line(name: str, message: str, tmp_path: Path,
                                             cli: Cli) -> None:
    bag = tmp_path / name
    shutil.copytree(DATA / name, bag)
    result = cli(["replay", str(bag), "--report", str(tmp_path / "r")])
    assert result.code == 2
    [line] = result.err_lines
    assert line.startswith(PREFIX) and message in line, line
    assert "Traceback" not in result.err and not (tmp_path / "r").exists()
    if name.endswith("talker"):  # a wrong topic named on a foreign bag: its type
        wrong = cli(["replay", str(bag), "--imu-topic", "/topic"])
        assert wrong.err_lines == [f"{PREFIX}--imu-topic /topic: wrong message type "
                                   "std_msgs/msg/String, expected sensor_msgs/msg/Imu"]
