"""``attitude-predictor replay``: accuracy on recorded bags, any bag, topics, no truth,
the report files, ``--write-bag``, and the node in the loop.

Accuracy bounds, for GEOS-1 at 20 Hz (gyro noise sigma_w = 5e-4 rad/s, orientation
noise sigma_q = 1e-3 rad per axis):

* noise-free bag, ``method: numerical``: the predictor integrates the simulator's own
  equations with DOP853 from the exact state, and the horizons fall on the truth grid
  (no interpolation), so record -> read -> predict -> score adds nothing: measured
  ~1e-12; bound 1e-8 (integrator tolerances, far below any physical error).
* noisy bag, default perturbation predictor: the error is the model's (measured on the
  noise-free bag of the same run) plus the noise, independent, so in quadrature:
  rate rms ~ sqrt(model^2 + 3 sigma_w^2) (the initial rate error keeps its size over
  the horizon: nutation only rotates it); attitude rms ~ sqrt(model^2 + 3 sigma_q^2 +
  3 (sigma_w h)^2) (orientation error at the epoch, rate error integrated over h at
  most). ~150-190 samples per horizon give rms estimates within a few percent; bounds
  [0.6, 1.4] x the expectation leave room for the correlation of nearby samples.
* no truth: forecast rates from one noisy measurement against a later independent one:
  rms ~ sqrt(model^2 + 6 sigma_w^2).
"""

from __future__ import annotations

import json
import math
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from bagtools import (
    DURATION,
    GYRO_STDDEV,
    HORIZONS,
    NOISY,
    ORIENTATION_STDDEV,
    RATE,
    CliResult,
)
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from attitude_predictor.bag import messages as m
from attitude_predictor.bag.record import record_bag
from attitude_predictor.bag.replay import (
    OUTPUT_TOPICS,
    OutputBag,
    build_config,
    open_bag,
    parse_horizons,
    replay_offline,
    select_topics,
)
from attitude_predictor.bag.report import ATTITUDE_PLOT, RATE_PLOT, SPIN_PLOT
from attitude_predictor.bag.staging import REPORT_MARKER
from attitude_predictor.core.scenario import Scenario
from attitude_predictor.core.simulation import ImuModel, ImuNoise, RigidBodySimulator

Cli = Callable[[Sequence[str]], CliResult]
HORIZON_KEYS = {"horizon_s", "samples", "attitude_error_rms_rad", "attitude_error_max_rad",
                "rate_error_rms_rad_s", "rate_error_max_rad_s", "spin_rate_error_max_rad_s",
                "attitude_nees_mean", "rate_nees_mean"}
PNG = b"\x89PNG\r\n\x1a\n"
EXACT_BOUND = 1e-8  # see the module doc
LOW, HIGH = 0.6, 1.4  # see the module doc


def _replay(cli: Cli, bag: Path, report: Path, *extra: str) -> dict[str, Any]:
    result = cli(["replay", str(bag), "--horizons", HORIZONS, "--report", str(report), *extra])
    assert result.code == 0, result.err
    assert "Traceback" not in result.err
    data = json.loads((report / "report.json").read_text())
    assert isinstance(data, dict)
    return data


def _params(tmp_path: Path, **values: Any) -> Path:
    params = tmp_path / "params.yaml"
    params.write_text(json.dumps({"attitude_predictor": {"ros__parameters": values}}))
    return params


def _rows(report: dict[str, Any]) -> dict[float, dict[str, Any]]:
    return {row["horizon_s"]: row for row in report["horizons"]}


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_noise_free_numerical_replay_is_exact(bags: dict[str, Path], tmp_path: Path, cli: Cli,
                                              storage: str) -> None:
    # one forecast a second: DOP853 forecasts are slow, and a few suffice here
    params = _params(tmp_path, method="numerical", forecast_rate=1.0)
    report = _replay(cli, bags[f"exact-{storage}"], tmp_path / "r", "--params", str(params))
    assert report["storage"] == storage
    assert report["predictor"]["method"] == "numerical"
    for row in report["horizons"]:
        assert row["samples"] == round(DURATION - row["horizon_s"]) + 1
        for key in ("attitude_error_max_rad", "rate_error_max_rad_s",
                    "spin_rate_error_max_rad_s"):
            assert row[key] < EXACT_BOUND, (row["horizon_s"], key, row[key])


def test_record_then_replay_accuracy_on_both_storages(bags: dict[str, Path], tmp_path: Path,
                                                      cli: Cli) -> None:
    model = _rows(_replay(cli, bags["exact-mcap"], tmp_path / "model"))
    reports = {s: _replay(cli, bags[f"noisy-{s}"], tmp_path / s) for s in ("mcap", "sqlite3")}
    assert reports["mcap"]["horizons"] == reports["sqlite3"]["horizons"]  # same content
    assert reports["mcap"]["messages"] == reports["sqlite3"]["messages"]
    rows = _rows(reports["mcap"])
    for h in parse_horizons(HORIZONS):
        row, exact = rows[h], model[h]
        rate = math.hypot(exact["rate_error_rms_rad_s"], math.sqrt(3) * GYRO_STDDEV)
        attitude = math.sqrt(exact["attitude_error_rms_rad"] ** 2
                             + 3 * ORIENTATION_STDDEV ** 2 + 3 * (GYRO_STDDEV * h) ** 2)
        assert LOW * rate < row["rate_error_rms_rad_s"] < HIGH * rate, (h, row)
        assert LOW * attitude < row["attitude_error_rms_rad"] < HIGH * attitude, (h, row)
        assert row["attitude_error_max_rad"] >= row["attitude_error_rms_rad"]
        # epochs whose target lies inside the truth: 10 Hz forecasts over DURATION - h
        assert row["samples"] == round((DURATION - h) * 10) + 1


def test_report_files_and_keys(bags: dict[str, Path], tmp_path: Path, cli: Cli) -> None:
    out = tmp_path / "report"
    result = cli(["replay", str(bags["noisy-mcap"]), "--horizons", "1,5,12", "--report",
                  str(out)])
    assert result.code == 0
    report = json.loads((out / "report.json").read_text())
    for key in ("bag", "storage", "messages", "predictor", "horizons"):
        assert key in report
    assert report["bag"] == str(bags["noisy-mcap"])
    assert report["storage"] == "mcap" and report["reference"] == "truth"
    samples = int(DURATION * RATE) + 1
    assert report["messages"] == {
        "/imu": {"count": samples, "accepted": samples, "rejected": {}},
        "/torque_cmd": {"count": 1, "accepted": 1, "rejected": {}},
        "/truth": {"count": samples, "accepted": samples, "rejected": {}},
    }
    assert report["predictor"]["forecast_horizon"] == 12.0  # extended to the largest
    assert report["predictor"]["inertia"] == [100.0, 150.0, 185.42]  # from the bag
    assert report["predictor"]["spin_rate_max"] == "inf"  # strict JSON
    assert [row["horizon_s"] for row in report["horizons"]] == [1.0, 5.0, 12.0]
    for row in report["horizons"]:
        assert set(row) == HORIZON_KEYS
        # offline forecasts carry a covariance: the NEES means are numbers
        assert row["rate_nees_mean"] > 0 and row["attitude_nees_mean"] > 0
    for name in (ATTITUDE_PLOT, RATE_PLOT, SPIN_PLOT):
        assert (out / name).read_bytes()[:8] == PNG
    assert report["plots"] == [ATTITUDE_PLOT, RATE_PLOT, SPIN_PLOT]
    md = (out / "report.md").read_text()
    assert "| horizon s |" in md and "`/imu`" in md
    # the stdout table: a header, a row per horizon, a closing line
    lines = result.out.splitlines()
    assert lines[0].split()[:2] == ["horizon", "s"]
    assert [float(line.split()[0]) for line in lines[1:4]] == [1.0, 5.0, 12.0]
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [ATTITUDE_PLOT, RATE_PLOT, SPIN_PLOT, "report.json", "report.md", REPORT_MARKER])


def _write_direct_bag(path: Path, geos: Scenario, *, truth: bool = True) -> None:
    """A bag written here with the rosbags API alone, with other topic names and frames."""
    store = get_typestore(Stores.ROS2_JAZZY)
    T = store.types
    sim = RigidBodySimulator(geos.inertia, initial_rates=geos.initial_rates)
    imu = ImuModel(ImuNoise(angular_velocity_stddev=GYRO_STDDEV), seed=5)
    torque = np.array(geos.torque_schedule[0][1])

    def header(ns: int, frame: str) -> Any:
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=ns // 10**9, nanosec=ns % 10**9), frame_id=frame)

    def vec(v: Any) -> Any:
        return T["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def quat(q: Any) -> Any:
        return T["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]),
                                                 z=float(q[2]), w=float(q[3]))

    t0 = 1_700_000_000 * 10**9  # epoch-like stamps, as flight data has
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        c_cmd = writer.add_connection("/sat/thruster", m.WRENCH_STAMPED, typestore=store)
        c_imu = writer.add_connection("/sat/gyro", m.IMU, typestore=store)
        c_odom = writer.add_connection("/sat/odom", m.ODOMETRY, typestore=store) if truth \
            else None
        writer.add_connection("/sat/status", "std_msgs/msg/String", typestore=store)
        cmd = T[m.WRENCH_STAMPED](header=header(t0, ""), wrench=T["geometry_msgs/msg/Wrench"](
            force=vec([0, 0, 0]), torque=vec(torque)))
        writer.write(c_cmd, t0, store.serialize_cdr(cmd, m.WRENCH_STAMPED))
        sim.command(0.0, torque)
        for k in range(int(10 * RATE) + 1):
            t = k / RATE
            state = sim.advance_to(t)
            ns = t0 + round(t * 1e9)
            sample = imu.measure_one(state)
            msg = T[m.IMU](
                header=header(ns, "base_link"), orientation=quat([0, 0, 0, 1]),
                orientation_covariance=np.array([-1.0] + [0.0] * 8),
                angular_velocity=vec(sample.angular_velocity),
                angular_velocity_covariance=np.zeros(9), linear_acceleration=vec([0, 0, 0]),
                linear_acceleration_covariance=np.array([-1.0] + [0.0] * 8))
            writer.write(c_imu, ns + 1000, store.serialize_cdr(msg, m.IMU))  # 1 us latency
            if c_odom is not None:
                odom = T[m.ODOMETRY](
                    header=header(ns, "inertial"), child_frame_id="base_link",
                    pose=T["geometry_msgs/msg/PoseWithCovariance"](
                        pose=T["geometry_msgs/msg/Pose"](
                            position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                            orientation=quat(state.quaternion)), covariance=np.zeros(36)),
                    twist=T["geometry_msgs/msg/TwistWithCovariance"](
                        twist=T["geometry_msgs/msg/Twist"](linear=vec([0, 0, 0]),
                                                           angular=vec(state.omega)),
                        covariance=np.zeros(36)))
                writer.write(c_odom, ns + 2000, store.serialize_cdr(odom, m.ODOMETRY))


def test_a_bag_written_with_the_rosbags_api_replays(tmp_path: Path, geos: Scenario,
                                                    cli: Cli) -> None:
    """Other topic names (IMU and torque found by type, the truth named), epoch stamps, no
    orientation, no custom data: the inertia comes from --inertia. Attitude continues
    from the prediction from the identity (initial_attitude), which is the true start."""
    bag = tmp_path / "direct"
    _write_direct_bag(bag, geos)
    report = _replay(cli, bag, tmp_path / "r", "--inertia", *map(str, geos.inertia),
                     "--truth-topic", "/sat/odom")
    assert report["topics"] == {"imu": "/sat/gyro", "torque": "/sat/thruster",
                                "truth": "/sat/odom"}
    assert report["topics_used"] == {
        "imu": {"topic": "/sat/gyro", "type": m.IMU, "chosen_by": "the only topic of its type"},
        "torque": {"topic": "/sat/thruster", "type": m.WRENCH_STAMPED,
                   "chosen_by": "the only topic of its type"},
        "truth": {"topic": "/sat/odom", "type": m.ODOMETRY, "chosen_by": "--truth-topic"}}
    assert report["reference"] == "truth"
    assert report["messages"]["/sat/gyro"]["accepted"] == int(10 * RATE) + 1
    row = _rows(report)[1.0]
    rate = math.sqrt(3) * GYRO_STDDEV  # model error at 1 s ~2e-6 rad/s: negligible
    assert LOW * rate < row["rate_error_rms_rad_s"] < HIGH * rate
    # attitude integrated from noisy rates through 10 s: bounded by the model error plus
    # sigma_w sqrt(3) * 10 s of drift (0.01 rad) at most
    assert row["attitude_error_max_rad"] < 0.1


def test_topic_detection_by_type_and_ambiguity(tmp_path: Path, bags: dict[str, Path],
                                               geos: Scenario) -> None:
    with open_bag(bags["noisy-mcap"]) as source:
        assert select_topics(source.topics).as_dict() == {
            "imu": "/imu", "torque": "/torque_cmd", "truth": "/truth"}
    topics = {"/a/imu": m.IMU, "/b/imu": m.IMU, "/odom": m.ODOMETRY, "/chatter": "x/msg/Y"}
    with pytest.raises(ValueError, match=r"2 sensor_msgs/msg/Imu topics and none is /imu: "
                                         r"/a/imu, /b/imu; choose one with --imu-topic"):
        select_topics(topics)
    chosen = select_topics(topics, imu="/b/imu")
    # an Odometry topic not named /truth is never taken for the truth; a note names it
    assert chosen.as_dict() == {"imu": "/b/imu", "torque": None, "truth": None}
    assert chosen.notes == ("not scoring against /odom (nav_msgs/msg/Odometry, not named "
                            "/truth): to use one as the truth give --truth-topic /odom; "
                            "scoring rates against later IMU measurements",)
    assert select_topics(topics, imu="/b/imu", truth="/odom").truth == "/odom"
    with pytest.raises(ValueError, match="no sensor_msgs/msg/Imu topic in the bag"):
        select_topics({"/chatter": "x/msg/Y"})
    both = {"/imu": m.IMU, "/truth": m.ODOMETRY, "/attitude_predictor/odometry": m.ODOMETRY}
    assert select_topics(both).truth == "/truth"  # the default name wins over the type
    # a bag the replay wrote, without truth: its odometry is a prediction, not the truth
    assert select_topics({"/imu": m.IMU, "/attitude_predictor/odometry": m.ODOMETRY}).truth \
        is None


def _without_truth(src: Path, dst: Path) -> None:
    with Reader(src) as reader, Writer(dst, version=9,
                                       storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}
        for c in reader.connections:
            if c.topic != "/truth":
                conns[c.id] = writer.add_connection(
                    c.topic, c.msgtype, msgdef=c.msgdef.data, rihs01=c.digest,
                    offered_qos_profiles=c.ext.offered_qos_profiles)
        for c, t, data in reader.messages([c for c in reader.connections if c.id in conns]):
            writer.write(conns[c.id], t, data)
        for key, value in (reader.storage.metadata.custom or {}).items():
            writer.set_custom_data(key, value)


def test_a_bag_without_truth_is_scored_against_later_imu(bags: dict[str, Path],
                                                         tmp_path: Path, cli: Cli) -> None:
    bag = tmp_path / "flight"
    _without_truth(bags["noisy-mcap"], bag)
    model = _rows(_replay(cli, bags["exact-mcap"], tmp_path / "model"))
    report = _replay(cli, bag, tmp_path / "r")
    assert report["reference"] == "imu" and report["topics"]["truth"] is None
    assert "/truth" not in report["messages"]
    for h, row in _rows(report).items():
        assert row["attitude_error_rms_rad"] is None and row["attitude_error_max_rad"] is None
        expected = math.hypot(model[h]["rate_error_rms_rad_s"], math.sqrt(6) * GYRO_STDDEV)
        assert LOW * expected < row["rate_error_rms_rad_s"] < HIGH * expected, (h, row)
    assert ATTITUDE_PLOT not in report["plots"]
    assert not (tmp_path / "r" / ATTITUDE_PLOT).exists()


def test_write_bag_reads_back_with_the_predictors_topics(bags: dict[str, Path],
                                                         tmp_path: Path, cli: Cli) -> None:
    out = tmp_path / "with_outputs"
    report = _replay(cli, bags["noisy-sqlite3"], tmp_path / "r", "--write-bag", str(out),
                     "--params", str(_params(tmp_path, forecast_rate=2.0)))
    assert report["forecasts"] == 2 * DURATION + 1
    with Reader(out) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert reader.storage.metadata.custom["attitude_predictor.scenario"] == \
            "geos1_manoeuvre"
        epochs = []
        for conn, t, data in reader.messages([c for c in reader.connections
                                              if c.topic.endswith("/forecast")]):
            msg = m.decode(data, conn.msgtype)
            epochs.append(m.stamp_ns(msg.header.stamp))
            assert t == epochs[-1]  # recorded when the IMU message that made it was
            assert len(msg.points) == 101 and msg.joint_names == ["base_link"]
    assert topics == {"/torque_cmd": m.WRENCH_STAMPED, "/imu": m.IMU, "/truth": m.ODOMETRY,
                      "/tf": m.TF_MESSAGE, "/diagnostics": m.DIAGNOSTIC_ARRAY, **OUTPUT_TOPICS}
    # /tf: the recorded truth (inertial -> base_link) and the prediction (-> base_link_
    # predicted, one per ~/attitude message, the same stamp and rotation)
    samples = int(DURATION * RATE) + 1
    assert counts["/tf"] == samples + counts["/attitude_predictor/attitude"]
    # /diagnostics once a second of bag time (the node's timer), from 1 s after the first
    # message to before the last one
    assert counts["/diagnostics"] == DURATION - 1
    assert counts["/imu"] == int(DURATION * RATE) + 1
    assert counts["/attitude_predictor/forecast"] == report["forecasts"]
    assert counts["/attitude_predictor/spin_rate_forecast"] == report["forecasts"]
    # attitude and odometry at publish_rate 50 Hz over the bag (the node's timer)
    assert counts["/attitude_predictor/attitude"] == pytest.approx(50 * DURATION, abs=2)
    # the input messages are copied byte for byte
    with Reader(bags["noisy-sqlite3"]) as src, Reader(out) as dst:
        a = [(c.topic, t, d) for c, t, d in src.messages()]
        b = [(c.topic, t, d) for c, t, d in dst.messages()
             if c.topic in ("/imu", "/truth", "/torque_cmd", "/tf")]
        tf_in = [x for x in a if x[0] == "/tf"]
        a = [x for x in a if x[0] != "/tf"]
        tf_out = [x for x in b if x[0] == "/tf"]
        b = [x for x in b if x[0] != "/tf"]
        assert a == b
        truth_tf = [x for x in tf_out
                    if m.decode(x[2], m.TF_MESSAGE).transforms[0].child_frame_id == "base_link"]
        assert truth_tf == tf_in
        attitudes = [(t, m.decode(d, c.msgtype)) for c, t, d in dst.messages(
            [c for c in dst.connections if c.topic == "/attitude_predictor/attitude"])]
        predicted = [(t, m.decode(d, m.TF_MESSAGE).transforms[0]) for _, t, d in tf_out
                     if (t, d) not in {(x[1], x[2]) for x in truth_tf}]
        assert len(predicted) == len(attitudes)
        for (t, tf), (ta, att) in zip(predicted, attitudes, strict=True):
            assert t == ta and tf.header.frame_id == "inertial"
            assert tf.child_frame_id == "base_link_predicted"
            assert m.stamp_ns(tf.header.stamp) == m.stamp_ns(att.header.stamp) == t
            assert tf.transform.rotation == att.quaternion
    # and an independent mcap reader decodes the predictor's topics
    written = [*OUTPUT_TOPICS, "/tf", "/diagnostics"]
    with (out / f"{out.name}.mcap").open("rb") as stream:
        seen: dict[str, int] = {}
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        for channel in summary.channels.values():  # as rosbag2's mcap plugin writes them
            assert channel.metadata["topic_type_hash"] == m.message_definition(
                summary.schemas[channel.schema_id].name).rihs01
        levels = []
        for _, channel, message, value in reader.iter_decoded_messages(topics=written):
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
            if channel.topic.endswith("spin_rate_forecast"):
                assert value.joint_names == ["spin"] and len(value.points) == 101
            if channel.topic == "/diagnostics":
                stamp = value.header.stamp.sec * 10**9 + value.header.stamp.nanosec
                assert message.log_time == stamp  # bag time = header stamp
                names = [status.name for status in value.status]
                assert names == ["attitude_predictor: prediction",
                                 "attitude_predictor: spin rate"]
                keys = {kv.key: kv.value for kv in value.status[0].values}
                assert int(keys["accepted.imu"]) > 0 and keys["rejected.wrong_frame"] == "0"
                levels.append(value.status[0].level)
    assert seen == {t: counts[t] for t in written}
    assert levels and set(levels) <= {0, 1}  # OK, or WARN (numerical fallback) at worst


def test_offline_and_through_node_forecasts_agree(tmp_path: Path, geos: Scenario) -> None:
    """The same bag through the predictor class offline and through a real predictor_node
    on sim time: every forecast equal to 1e-9 (the only difference allowed is the
    nanosecond rounding of stamps and time_from_start)."""
    from attitude_predictor.bag.through_node import replay_through_node

    bag = tmp_path / "short"
    record_bag(bag, geos, duration=5.0, settings=NOISY)
    horizons = [1.0, 5.0]
    results = {}
    with open_bag(bag) as source:
        topics = select_topics(source.topics)
        config = build_config(params=None, inertia=None, bag_custom=source.custom,
                              horizons=horizons)
        for mode, run in (("offline", replay_offline), ("node", replay_through_node)):
            output = OutputBag(tmp_path / f"out-{mode}", source, force=False)
            results[mode] = run(source, topics, config, horizons=horizons, output=output,
                                keep_records=True)
            output.commit()
    offline, node = results["offline"], results["node"]
    assert node.mode == "through_node"
    assert len(offline.records) == len(node.records) == 51  # 10 Hz over 5 s, both ends
    for a, b in zip(offline.records, node.records, strict=True):
        assert abs(a.epoch - b.epoch) <= 1e-9
        np.testing.assert_allclose(b.times, a.times, rtol=0, atol=1e-9)
        np.testing.assert_allclose(b.quaternion, a.quaternion, rtol=0, atol=1e-9)
        np.testing.assert_allclose(b.omega, a.omega, rtol=0, atol=1e-9)
        np.testing.assert_allclose(b.spin_rate, a.spin_rate, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(b.spin_axis, a.spin_axis)
    assert node.messages == offline.messages
    scores = [r.scorer.score(r.reference) for r in (offline, node)]
    for x, y in zip(*scores, strict=True):
        assert x.summary() == pytest.approx(y.summary(), rel=0, abs=1e-9)
    # what the node published, as --write-bag holds it, is what offline built
    forecasts = {}
    for mode in ("offline", "node"):
        with Reader(tmp_path / f"out-{mode}") as reader:
            conns = [c for c in reader.connections if c.topic.endswith("/forecast")]
            forecasts[mode] = [(t, m.decode(d, c.msgtype)) for c, t, d in
                               reader.messages(conns)]
    assert len(forecasts["offline"]) == len(forecasts["node"]) == 51
    for mode in ("offline", "node"):  # the predictor's health and attitude for viewers
        with Reader(tmp_path / f"out-{mode}") as reader:
            counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts["/diagnostics"] >= 4  # once a second over 5 s
        assert counts["/tf"] == counts["/truth"] + counts["/attitude_predictor/attitude"]
    for (ta, a), (tb, b) in zip(forecasts["offline"], forecasts["node"], strict=True):
        assert ta == tb and m.stamp_ns(a.header.stamp) == m.stamp_ns(b.header.stamp)
        assert a.points[-1].transforms[0].rotation == b.points[-1].transforms[0].rotation


def test_through_node_cli(bags: dict[str, Path], tmp_path: Path, cli: Cli) -> None:
    """The CLI flag, end to end on a short bag: same table as offline."""
    bag = tmp_path / "short"
    with Reader(bags["noisy-mcap"]) as reader, Writer(
            bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data,
                                             rihs01=c.digest) for c in reader.connections}
        for c, t, data in reader.messages(stop=int(4.05e9)):
            writer.write(conns[c.id], t, data)
    offline = _replay(cli, bag, tmp_path / "a", "--inertia", "100", "150", "185.42")
    node = _replay(cli, bag, tmp_path / "b", "--inertia", "100", "150", "185.42",
                   "--through-node")
    assert node["mode"] == "through_node" and offline["mode"] == "offline"
    assert node["messages"] == offline["messages"]
    for a, b in zip(offline["horizons"], node["horizons"], strict=True):
        for key, value in a.items():
            if value is None:  # e.g. no sample at 5 and 10 s in a 4 s bag
                assert b[key] is None
            else:
                assert b[key] == pytest.approx(value, rel=0, abs=1e-9)
    assert offline["horizons"][0]["samples"] > 0
    shutil.rmtree(bag)
