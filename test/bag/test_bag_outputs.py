"""Outputs that never destroy data, and bags that are read whole or refused.

* an output may not overlap an input (equal, or either inside the other); ``--force``
  replaces only a bag this tool wrote;
* every output is checked before the work and all are committed together or none;
* SIGTERM and SIGHUP stop ``record`` and ``replay --write-bag`` as SIGINT does: exit
  130, nothing left (no output, no staging folder);
* a bag that yields fewer messages than its own counts is corrupt (exit 2);
* ``record`` refuses what it cannot write (limits named) in one line.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest
from bagtools import GEOS, CliResult

from attitude_predictor.bag.record import MAX_MESSAGES, MAX_RATE

Cli = Callable[[Sequence[str]], CliResult]
REPLAY = "attitude-predictor replay: error: "
RECORD = "attitude-predictor record: error: "


def _tree(path: Path) -> dict[str, bytes]:
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*"))
            if p.is_file()}


def _hidden(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if p.name.startswith(".")]


def _copy(bags: dict[str, Path], kind: str, dst: Path) -> Path:
    shutil.copytree(bags[kind], dst)
    return dst


def test_write_bag_inside_the_input_is_refused(bags: dict[str, Path], tmp_path: Path,
                                               cli: Cli) -> None:
    bag = _copy(bags, "noisy-mcap", tmp_path / "B")
    before = _tree(bag)
    inside = cli(["replay", str(bag), "--write-bag", str(bag / "a.mcap.mcap"), "--force"])
    assert inside.code == 2
    [line] = inside.err_lines
    assert line.startswith(REPLAY) and "overlaps the input" in line
    # the input is a file inside the output folder
    [mcap] = [p for p in bag.iterdir() if p.suffix == ".mcap"]
    around = cli(["replay", str(mcap), "--write-bag", str(bag), "--force"])
    assert around.code == 2 and "overlaps the input" in around.err
    assert _tree(bag) == before
    assert _hidden(tmp_path) == [] and _hidden(bag) == []


def test_force_replaces_only_our_outputs(bags: dict[str, Path], tmp_path: Path,
                                         cli: Cli) -> None:
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "thesis.tex").write_text("years of work")
    replay = cli(["replay", str(bags["noisy-mcap"]), "--horizons", "1", "--write-bag",
                  str(notes), "--force"])
    assert replay.code == 2
    assert replay.err_lines == [f"{REPLAY}--write-bag {notes} exists and is not a bag "
                                "written by this tool; --force replaces only those; give "
                                "a new path"]
    record = cli(["record", str(notes), "--scenario", str(GEOS), "--duration", "1",
                  "--force"])
    assert record.code == 2 and "is not a bag written by this tool" in record.err
    assert (notes / "thesis.tex").read_text() == "years of work"
    # a foreign bag is not ours either
    foreign = Path(__file__).parent / "data" / "mcap_talker"
    theirs = tmp_path / "theirs"
    shutil.copytree(foreign, theirs)
    again = cli(["record", str(theirs), "--scenario", str(GEOS), "--duration", "1",
                 "--force"])
    assert again.code == 2 and _tree(theirs) == _tree(foreign)
    # our own bag is replaced, and a report folder of ours too
    ours = tmp_path / "ours"
    assert cli(["record", str(ours), "--scenario", str(GEOS), "--duration", "1"]).code == 0
    out = tmp_path / "wb"
    report = tmp_path / "report"
    for _ in range(2):
        done = cli(["replay", str(ours), "--horizons", "0.5", "--write-bag", str(out),
                    "--force", "--report", str(report)])
        assert done.code == 0, done.err
    assert cli(["record", str(ours), "--scenario", str(GEOS), "--duration", "2",
                "--force"]).code == 0
    assert _hidden(tmp_path) == []
    # a folder that is not a report is not written into
    blocked = cli(["replay", str(ours), "--horizons", "0.5", "--report", str(notes)])
    assert blocked.code == 2 and "is not a report of this tool" in blocked.err
    assert sorted(p.name for p in notes.iterdir()) == ["thesis.tex"]


def test_all_outputs_or_none(bags: dict[str, Path], tmp_path: Path, cli: Cli) -> None:
    out = tmp_path / "wb.mcap"
    result = cli(["replay", str(bags["noisy-mcap"]), "--horizons", "1", "--write-bag",
                  str(out), "--report", "/proc/nope"])
    assert result.code == 2
    [line] = result.err_lines
    assert line.startswith(REPLAY) and "--report /proc/nope" in line
    assert not out.exists() and _hidden(tmp_path) == []
    unwritable = cli(["replay", str(bags["noisy-mcap"]), "--write-bag", "/proc/x.mcap"])
    assert unwritable.code == 2
    [line] = unwritable.err_lines
    assert line.startswith(REPLAY) and "--write-bag /proc/x.mcap: cannot write in /proc" in line
    report = tmp_path / "rep"
    same = cli(["replay", str(bags["noisy-mcap"]), "--write-bag", str(report / "wb"),
                "--report", str(report)])
    assert same.code == 2 and "overlaps --report" in same.err
    assert not out.exists() and not report.exists() and _hidden(tmp_path) == []


def _corrupt_mid_file(bags: dict[str, Path], tmp_path: Path) -> Path:
    bag = _copy(bags, "noisy-mcap", tmp_path / "bag")
    [path] = [p for p in bag.iterdir() if p.suffix == ".mcap"]
    data = bytearray(path.read_bytes())
    start = len(data) // 2
    for k in range(start, start + 4000):
        data[k] ^= 0x5A
    path.write_bytes(bytes(data))
    return bag


def test_a_partly_readable_bag_is_corrupt(bags: dict[str, Path], tmp_path: Path,
                                          cli: Cli) -> None:
    bag = _corrupt_mid_file(bags, tmp_path)
    report = tmp_path / "r"
    result = cli(["replay", str(bag), "--horizons", "1", "--report", str(report)])
    assert result.code == 2, result
    [line] = result.err_lines
    assert line.startswith(REPLAY) and "corrupt" in line, line
    assert not report.exists()


@pytest.mark.parametrize(("extra", "message"), [
    (["--imu-rate", "1e9"], f"imu-rate 1e+09 Hz is above the limit of {MAX_RATE:g} Hz"),
    (["--truth-rate", "1e5"], f"truth-rate 100000 Hz is above the limit of {MAX_RATE:g} Hz"),
    (["--duration", "1e6", "--imu-rate", "1e4"], f"above the limit of {MAX_MESSAGES:.3g}"),
    (["--start-time", "3e9"], "the int32 seconds of a ROS stamp"),
    (["--start-time", "2147483646", "--duration", "5"], "beyond the last ROS stamp"),
    (["--orientation-stddev", "1e300"], "orientation-stddev must be at most pi rad"),
    (["--angular-velocity-stddev", "1e300"], "angular-velocity-stddev 1e+300 rad/s is too"),
])
def test_record_refuses_in_one_line(tmp_path: Path, cli: Cli, extra: list[str],
                                    message: str) -> None:
    out = tmp_path / "bag"
    result = cli(["record", str(out), "--scenario", str(GEOS), "--duration", "1", *extra])
    assert result.code == 2, result
    [line] = result.err_lines
    assert line.startswith(RECORD) and message in line, line
    assert list(tmp_path.iterdir()) == []


def test_record_into_the_current_folder_is_one_line(tmp_path: Path, cli: Cli,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    result = cli(["record", ".", "--scenario", str(GEOS), "--duration", "1", "--force"])
    assert result.code == 2
    [line] = result.err_lines
    assert line == f"{RECORD}OUT .: give a name for the new bag folder, not '.'"
    assert list(tmp_path.iterdir()) == []


def _wait_for(condition: Callable[[], bool], proc: subprocess.Popen[str], what: str) -> None:
    deadline = time.monotonic() + 120.0  # a safety net only
    while not condition():
        assert proc.poll() is None, f"exited before {what}: {proc.communicate()}"
        assert time.monotonic() < deadline, f"no {what}"
        time.sleep(0.05)


def _run_and_signal(args: list[str], folder: Path, signum: int,
                    started: Callable[[], bool]) -> tuple[int, str]:
    proc = subprocess.Popen([sys.executable, "-m", "attitude_predictor.cli", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))
    try:
        _wait_for(started, proc, "staging folder")
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, err


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_a_terminated_record_leaves_nothing(tmp_path: Path, signum: int) -> None:
    out = tmp_path / "bag"

    def writing() -> bool:  # the staged bag has its storage file: the work is under way
        return any(p.is_file() for h in _hidden(tmp_path) for p in h.rglob("*.mcap"))

    code, err = _run_and_signal(["record", str(out), "--scenario", str(GEOS),
                                 "--duration", "100000"], tmp_path, signum, writing)
    assert code == 130, err
    assert "Traceback" not in err and "interrupted; no bag was written" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_a_terminated_replay_leaves_nothing(bags: dict[str, Path], tmp_path: Path,
                                            signum: int) -> None:
    work = tmp_path / "work"
    work.mkdir()
    out, report = work / "wb", work / "report"

    def writing() -> bool:
        return any(p.is_file() for h in _hidden(work) for p in h.rglob("*.mcap"))

    # --through-node: slow per message, so the signal comes mid-replay
    code, err = _run_and_signal(["replay", str(bags["noisy-mcap"]), "--through-node",
                                 "--write-bag", str(out), "--report", str(report)],
                                work, signum, writing)
    assert code == 130, err
    assert "Traceback" not in err and "interrupted; nothing was written" in err
    assert list(work.iterdir()) == []
