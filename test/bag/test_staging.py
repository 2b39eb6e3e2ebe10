"""The staged-output helper: overlap rule, all-or-none commit, signals during a commit."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import types
from pathlib import Path

import pytest

from attitude_predictor.bag import staging
from attitude_predictor.bag.staging import (
    REPORT_MARKER,
    StagedOutputs,
    StagingError,
    overlaps,
    termination_as_interrupt,
    was_interrupted,
)


def test_overlap_is_equal_or_inside_either_way(tmp_path: Path) -> None:
    a = tmp_path / "B"
    assert overlaps(a, a) and overlaps(a, a / "x.mcap") and overlaps(a / "x" / "y", a)
    assert not overlaps(a, tmp_path / "B2") and not overlaps(a / "x", a / "y")
    link = tmp_path / "link"
    a.mkdir()
    link.symlink_to(a)
    assert overlaps(link / "out", a)  # through a symlink


def test_commit_is_all_or_none(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    old_report = tmp_path / "report"
    old_report.mkdir()
    (old_report / REPORT_MARKER).write_text("")
    (old_report / "report.json").write_text("old")
    staged = StagedOutputs(inputs=[tmp_path / "input"])
    report = staged.add(old_report, flag="--report", kind="report")
    (report / "report.json").write_text("new")
    bag = staged.add(tmp_path / "bag", flag="--write-bag", kind="bag")
    bag.mkdir()
    rename = os.rename

    def failing(src: str | Path, dst: str | Path) -> None:
        if Path(dst) == tmp_path / "bag":
            raise OSError(28, "No space left on device")
        rename(src, dst)

    monkeypatch.setattr(staging.os, "rename", failing)
    with pytest.raises(StagingError, match="nothing was written"):
        staged.commit()
    assert (old_report / "report.json").read_text() == "old"  # rolled back
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]  # no staging left
    monkeypatch.setattr(staging.os, "rename", rename)
    with StagedOutputs() as again:
        report = again.add(old_report, flag="--report", kind="report")
        (report / "report.json").write_text("new")
        again.commit()
    assert (old_report / "report.json").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


def test_a_signal_during_the_commit_waits_for_it(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    staged = StagedOutputs()
    for name in ("a", "b"):
        staged.add(tmp_path / name, flag=name, kind="bag").mkdir()
    rename = os.rename
    sent = []

    def signalling(src: str | Path, dst: str | Path) -> None:
        if not sent:
            sent.append(True)
            os.kill(os.getpid(), signal.SIGTERM)
        rename(src, dst)

    monkeypatch.setattr(staging.os, "rename", signalling)
    with termination_as_interrupt():
        staged.commit()  # both in place; the signal did not cut the commit in half
        with pytest.raises(KeyboardInterrupt):  # outside a commit it interrupts
            os.kill(os.getpid(), signal.SIGHUP)
    assert sent and sorted(p.name for p in tmp_path.iterdir()) == ["a", "b"]
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


def test_an_interrupt_re_raised_as_another_error_is_still_an_interrupt() -> None:
    # pybind11 turns an exception during an extension module's initialisation (rclpy's,
    # when SIGTERM lands in its import) into ImportError("initialization failed") with
    # the interrupt as its cause; the run was interrupted and must exit as interrupted
    try:
        try:
            raise KeyboardInterrupt("signal SIGTERM")
        except KeyboardInterrupt as interrupt:
            raise ImportError("initialization failed") from interrupt
    except ImportError as exc:
        re_raised = exc
    with termination_as_interrupt():
        assert was_interrupted(re_raised)
        assert not was_interrupted(ImportError("no module named rclpy"))
        # a termination signal raised inside, whatever exception finally surfaced
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGTERM)
        assert was_interrupted(RuntimeError("swallowed by C code"))
    with termination_as_interrupt():  # each run starts uninterrupted
        assert not was_interrupted(RuntimeError("an ordinary failure"))


def test_a_swallowed_termination_is_raised_again_at_the_next_item() -> None:
    # llvmlite's object-cache callback (a ctypes callback, during a numba cache load)
    # prints an interrupt raised inside it as "Exception ignored" and goes on: the run's
    # loops raise it again at their next item, and only inside termination_as_interrupt
    with termination_as_interrupt():
        staging.raise_if_terminated()  # nothing was raised yet: no effect
        with contextlib.suppress(KeyboardInterrupt):  # swallowed, as by the C callback
            os.kill(os.getpid(), signal.SIGHUP)
        with pytest.raises(KeyboardInterrupt, match="SIGHUP"):
            staging.raise_if_terminated()
        # the C callback's "Exception ignored" report of it is not printed; others are
        reported: list[BaseException] = []
        previous, sys.unraisablehook = sys.unraisablehook, lambda info: reported.append(
            info.exc_value)
        try:
            with termination_as_interrupt():
                with contextlib.suppress(KeyboardInterrupt):
                    os.kill(os.getpid(), signal.SIGTERM)
                for exc in (KeyboardInterrupt("signal SIGTERM"), ValueError("other")):
                    sys.unraisablehook(types.SimpleNamespace(exc_value=exc))
        finally:
            sys.unraisablehook = previous
        assert [type(e) for e in reported] == [ValueError]
    staging.raise_if_terminated()  # outside: no effect
    with termination_as_interrupt():  # a new run starts uninterrupted
        staging.raise_if_terminated()


def test_finalisers_of_an_interrupted_run_do_not_report() -> None:
    # an interrupt cuts llvmlite's objects short; their __del__ may fail as the process
    # winds down (seen once at exit: "Exception ignored in ObjectRef.__del__"), after the
    # block; a run that ends so was interrupted, not crashed
    def finaliser() -> None:
        """Stands for an object's __del__ in the report."""

    finaliser.__name__ = "__del__"
    reported: list[BaseException] = []
    previous, sys.unraisablehook = sys.unraisablehook, lambda info: reported.append(
        info.exc_value)
    try:
        def report(exc: BaseException, where: object) -> None:
            sys.unraisablehook(types.SimpleNamespace(exc_value=exc, object=where))

        with termination_as_interrupt():  # not interrupted: every report goes through
            report(RuntimeError("inside"), finaliser)
        report(RuntimeError("after"), finaliser)
        with contextlib.suppress(KeyboardInterrupt), termination_as_interrupt():
            os.kill(os.getpid(), signal.SIGHUP)
        report(RuntimeError("after the interrupt"), finaliser)  # dropped
        report(ValueError("not a finaliser"), None)  # still reported
        with termination_as_interrupt():  # a new run: reported again, one filter deep
            report(RuntimeError("new run"), finaliser)
        report(RuntimeError("new run, after"), finaliser)
    finally:
        sys.unraisablehook = previous
    assert [str(e) for e in reported] == ["inside", "after", "not a finaliser", "new run",
                                          "new run, after"]
