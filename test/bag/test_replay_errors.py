"""Each failure: one line on stderr, a non-zero exit, no traceback, and
no report (nor --write-bag output) left behind."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest
import yaml
from bagtools import CliResult
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from attitude_predictor.bag import messages as m

Cli = Callable[[Sequence[str]], CliResult]
PREFIX = "attitude-predictor replay: error: "


def _copy(bags: dict[str, Path], kind: str, tmp_path: Path) -> Path:
    dst = tmp_path / "bag"
    shutil.copytree(bags[kind], dst)
    return dst


def _storage_file(bag: Path) -> Path:
    [path] = [p for p in bag.iterdir() if p.suffix in (".mcap", ".db3")]
    return path


def corrupt_mcap(bags: dict[str, Path], tmp_path: Path) -> tuple[Path, list[str]]:
    bag = _copy(bags, "noisy-mcap", tmp_path)
    path = _storage_file(bag)
    data = bytearray(path.read_bytes())
    start = len(data) // 3  # inside the chunk: record opcodes and lengths overwritten
    data[start:start + 4096] = b"\xff" * 4096
    path.write_bytes(bytes(data))
    return bag, []


def truncated_mcap(bags: dict[str, Path], tmp_path: Path) -> tuple[Path, list[str]]:
    bag = _copy(bags, "noisy-mcap", tmp_path)
    path = _storage_file(bag)
    os.truncate(path, path.stat().st_size * 6 // 10)
    return bag, []


def truncated_sqlite3(bags: dict[str, Path], tmp_path: Path) -> tuple[Path, list[str]]:
    bag = _copy(bags, "noisy-sqlite3", tmp_path)
    path = _storage_file(bag)
    os.truncate(path, path.stat().st_size // 2)
    return bag, []


def missing_topic(bags: dict[str, Path], tmp_path: Path) -> tuple[Path, list[str]]:
    return bags["noisy-mcap"], ["--imu-topic", "/gyro"]


def wrong_message_type(bags: dict[str, Path], tmp_path: Path) -> tuple[Path, list[str]]:
    return bags["noisy-mcap"], ["--imu-topic", "/truth"]


def no_imu_topic(bags: dict[str, Path], tmp_path: Path) -> tuple[Path, list[str]]:
    bag = tmp_path / "bag"
    store = get_typestore(Stores.ROS2_JAZZY)
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        writer.write(conn, 1, store.serialize_cdr(store.types["std_msgs/msg/String"](
            data="hi"), "std_msgs/msg/String"))
    return bag, []


def empty_bag(bags: dict[str, Path], tmp_path: Path) -> tuple[Path, list[str]]:
    bag = tmp_path / "bag"
    store = get_typestore(Stores.ROS2_JAZZY)
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.add_connection("/imu", m.IMU, typestore=store)
    return bag, []


def unknown_storage(bags: dict[str, Path], tmp_path: Path) -> tuple[Path, list[str]]:
    bag = _copy(bags, "noisy-mcap", tmp_path)
    meta = bag / "metadata.yaml"
    data = yaml.safe_load(meta.read_text())
    data["rosbag2_bagfile_information"]["storage_identifier"] = "hdf5"
    meta.write_text(yaml.safe_dump(data))
    return bag, []


def not_a_bag(bags: dict[str, Path], tmp_path: Path) -> tuple[Path, list[str]]:
    path = tmp_path / "notes.txt"
    path.write_text("hello")
    return path, []


def missing_params_file(bags: dict[str, Path], tmp_path: Path) -> tuple[Path, list[str]]:
    return bags["noisy-mcap"], ["--params", str(tmp_path / "none.yaml")]


def invalid_yaml_params(bags: dict[str, Path], tmp_path: Path) -> tuple[Path, list[str]]:
    path = tmp_path / "p.yaml"
    path.write_text("attitude_predictor:\n  ros__parameters: [unclosed\n")
    return bags["noisy-mcap"], ["--params", str(path)]


def params_without_section(bags: dict[str, Path], tmp_path: Path) -> tuple[Path, list[str]]:
    path = tmp_path / "p.yaml"
    path.write_text("attitude_simulator:\n  ros__parameters:\n    seed: 1\n")
    return bags["noisy-mcap"], ["--params", str(path)]


def params_bad_value(bags: dict[str, Path], tmp_path: Path) -> tuple[Path, list[str]]:
    path = tmp_path / "p.yaml"
    path.write_text("attitude_predictor:\n  ros__parameters:\n    forecast_step: -1.0\n")
    return bags["noisy-mcap"], ["--params", str(path)]


def params_unreadable(bags: dict[str, Path], tmp_path: Path) -> tuple[Path, list[str]]:
    return bags["noisy-mcap"], ["--params", str(tmp_path)]  # a folder


CASES = {
    corrupt_mcap: "is corrupt or truncated: reading stopped after",
    truncated_mcap: "corrupt or truncated",
    truncated_sqlite3: "corrupt or truncated",
    missing_topic: "--imu-topic /gyro: no such topic in the bag; sensor_msgs/msg/Imu "
                   "topics: /imu",
    wrong_message_type: "--imu-topic /truth: wrong message type nav_msgs/msg/Odometry, "
                        "expected sensor_msgs/msg/Imu",
    no_imu_topic: "no sensor_msgs/msg/Imu topic in the bag (topics: /chatter "
                  "(std_msgs/msg/String))",
    empty_bag: "is empty: it holds no messages",
    unknown_storage: "storage 'hdf5' is not supported (supported: mcap, sqlite3)",
    not_a_bag: "not a bag folder, .mcap or .db3 file",
    missing_params_file: "cannot read params file",
    invalid_yaml_params: "is not valid YAML",
    params_without_section: "has no 'attitude_predictor' (or '/**') section",
    params_bad_value: "invalid predictor parameter: forecast_step: must be a finite number > 0",
    params_unreadable: "cannot read params file",
}


@pytest.mark.parametrize("make", list(CASES), ids=[f.__name__ for f in CASES])
def test_errors_are_one_line_and_leave_nothing(make: Callable[..., tuple[Path, list[str]]],
                                               bags: dict[str, Path], tmp_path: Path,
                                               cli: Cli) -> None:
    bag, extra = make(bags, tmp_path)
    report = tmp_path / "report"
    written = tmp_path / "written"
    result = cli(["replay", str(bag), "--horizons", "1,5", "--report", str(report),
                  "--write-bag", str(written), *extra])
    assert result.code == 2, result
    assert "Traceback" not in result.err + result.out
    [line] = result.err_lines
    assert line.startswith(PREFIX), line
    assert CASES[make] in line, line
    assert not report.exists()
    assert not written.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging


def test_an_unwritable_report_is_reported_and_nothing_is_left(
        bags: dict[str, Path], tmp_path: Path, cli: Cli) -> None:
    blocker = tmp_path / "report"
    blocker.write_text("a file, not a folder")
    result = cli(["replay", str(bags["noisy-mcap"]), "--horizons", "1", "--report",
                  str(blocker)])
    assert result.code == 2
    [line] = result.err_lines
    assert line.startswith(PREFIX) and "is not a folder" in line
    assert blocker.read_text() == "a file, not a folder"


def test_write_bag_refuses_to_overwrite(bags: dict[str, Path], tmp_path: Path,
                                        cli: Cli) -> None:
    out = tmp_path / "out"
    out.mkdir()
    result = cli(["replay", str(bags["noisy-mcap"]), "--horizons", "1", "--write-bag",
                  str(out)])
    assert result.code == 2
    assert result.err_lines == [f"{PREFIX}--write-bag {out} exists; give --force to "
                                "replace it"]
    assert list(out.iterdir()) == []


def test_the_console_script_prints_no_traceback(bags: dict[str, Path],
                                                tmp_path: Path) -> None:
    """Through the real entry point, in a fresh interpreter, for a truncated bag."""
    bag, _ = truncated_mcap(bags, tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "attitude_predictor.cli", "replay", str(bag)],
        capture_output=True, text=True, timeout=120, env=dict(os.environ))
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert proc.stdout == ""


def test_a_long_horizon_blames_horizons_not_forecast_step() -> None:
    """--horizons 20000 with the default forecast_step (0.1 s) would need 200,001 forecast
    points: the error names --horizons, the flag the user gave."""
    from attitude_predictor.bag.replay import ReplayError, build_config

    with pytest.raises(ReplayError, match=r"^--horizons: the longest horizon, 20000 s"):
        build_config(params=None, inertia=[100.0, 120.0, 150.0], bag_custom=None,
                     horizons=[20000.0])
