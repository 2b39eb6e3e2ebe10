"""Staged outputs: every output of a command is written aside and committed all or none.

One helper for ``record``, ``replay --write-bag`` and ``replay --report``:

* :meth:`StagedOutputs.add` checks an output before any work is done: it may not
  overlap an input or another output (equal, or one inside the other, after resolving
  symlinks); its folder must exist and be writable; an existing path is replaced only
  with ``force`` (bags) and only when it is an output of this tool (:func:`is_our_bag`:
  a bag whose ``custom_data`` has ``attitude_predictor.*`` keys; :func:`is_our_report`:
  a folder with the :data:`REPORT_MARKER` file, or an empty folder). It returns the
  staging path to write into: a hidden folder beside the output
  (``.<name>.staging-XXXX``).
* :meth:`StagedOutputs.commit` moves every staged output into place (an existing one
  is first moved aside and deleted only after all are in place; a failure rolls back
  what was moved). SIGINT and termination signals that arrive meanwhile wait until it
  is done; the run then completes.
* :meth:`StagedOutputs.abort` (also on any exception inside ``with``) deletes the
  staging folders: a failed or interrupted run leaves nothing.

:func:`termination_as_interrupt` makes SIGTERM and SIGHUP raise ``KeyboardInterrupt``
as SIGINT does, so a killed run unwinds through the same clean-up.
"""

from __future__ import annotations

import os
import shutil
import signal
import sys
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import FrameType, TracebackType
from typing import Any, Literal

from attitude_predictor.core.yamlio import YamlError, load_yaml

__all__ = [
    "CUSTOM_PREFIX",
    "REPORT_MARKER",
    "StagedOutputs",
    "StagingError",
    "is_our_bag",
    "is_our_report",
    "overlaps",
    "raise_if_terminated",
    "termination_as_interrupt",
    "was_interrupted",
]

# custom_data key prefix (metadata.yaml) of the bags this tool writes.
CUSTOM_PREFIX = "attitude_predictor."
# The file that marks a report folder as written by ``replay --report``.
REPORT_MARKER = ".attitude_predictor_report"
_TERMINATION = (signal.SIGTERM, signal.SIGHUP)
_STAGING_INFIX = ".staging-"

Kind = Literal["bag", "report"]


class StagingError(ValueError):
    """An output that may not or cannot be written; one line naming the flag and path."""


def _resolved(path: Path) -> Path:
    return Path(os.path.realpath(path))


def overlaps(a: str | Path, b: str | Path) -> bool:
    """True when ``a`` and ``b`` are the same path or one lies inside the other."""
    ra, rb = _resolved(Path(a)), _resolved(Path(b))
    return ra == rb or ra in rb.parents or rb in ra.parents


def is_our_bag(path: str | Path) -> bool:
    """A bag folder this tool wrote: metadata.yaml with ``attitude_predictor.*`` custom data."""
    meta = Path(path) / "metadata.yaml"
    if Path(path).is_symlink() or not meta.is_file():
        return False
    try:
        with meta.open(encoding="utf-8") as stream:
            data = load_yaml(stream.read(1_000_000), source=str(meta))
        custom = data["rosbag2_bagfile_information"].get("custom_data") or {}
    except (OSError, UnicodeDecodeError, YamlError, KeyError, TypeError, AttributeError):
        return False
    return isinstance(custom, dict) and any(str(k).startswith(CUSTOM_PREFIX) for k in custom)


def is_our_report(path: str | Path) -> bool:
    """A report folder this tool wrote (it holds :data:`REPORT_MARKER`)."""
    p = Path(path)
    return p.is_dir() and not p.is_symlink() and (p / REPORT_MARKER).is_file()


@dataclass
class _Output:
    path: Path
    flag: str
    staging: Path  # the hidden folder beside ``path``
    target: Path  # what is written (inside ``staging``) and moved to ``path``


class StagedOutputs:
    """The outputs of one command, checked first, staged, and committed all or none."""

    def __init__(self, *, inputs: Sequence[str | Path] = ()) -> None:
        self._inputs = [Path(p) for p in inputs]
        self._outputs: list[_Output] = []
        self.committed = False

    def add(self, path: str | Path, *, flag: str, kind: Kind, force: bool = False) -> Path:
        """Check output ``path`` (named ``flag`` in messages) and return where to write it.

        ``kind="bag"``: the target does not exist yet (a bag writer creates it);
        ``kind="report"``: the target is an empty folder. An existing report folder of
        this tool (or an empty one) is replaced without ``force``.
        """
        out = Path(path)
        if not out.name or out.name in (".", ".."):
            raise StagingError(f"{flag} {out}: give a name for the new {kind} folder, not "
                               f"{str(out)!r}")
        for source in self._inputs:
            if overlaps(out, source):
                raise StagingError(f"{flag} {out} overlaps the input {source}; write it "
                                   "somewhere else")
        for other in self._outputs:
            if overlaps(out, other.path):
                raise StagingError(f"{flag} {out} overlaps {other.flag} {other.path}; "
                                   "give them separate places")
        self._check_existing(out, flag, kind, force)
        parent = out.parent if str(out.parent) else Path(".")
        if not parent.is_dir():
            raise StagingError(f"{flag} {out}: folder {parent} does not exist")
        try:
            staging = Path(tempfile.mkdtemp(prefix=f".{out.name}{_STAGING_INFIX}",
                                            dir=parent))
        except OSError as exc:
            raise StagingError(f"{flag} {out}: cannot write in {parent}: "
                               f"{exc.strerror or exc}") from None
        target = staging / out.name
        if kind == "report":
            target.mkdir()
            (target / REPORT_MARKER).write_text(
                "written by attitude-predictor replay --report; replaced by the next "
                "report written here\n", encoding="utf-8")
        self._outputs.append(_Output(out, flag, staging, target))
        return target

    @staticmethod
    def _check_existing(out: Path, flag: str, kind: Kind, force: bool) -> None:
        if not (out.exists() or out.is_symlink()):
            return
        if kind == "report":
            if out.is_symlink() or not out.is_dir():
                raise StagingError(f"{flag} {out}: report folder {out} exists and is not a "
                                   "folder")
            if is_our_report(out) or not any(out.iterdir()):
                return
            raise StagingError(f"{flag} {out}: the folder exists and is not a report of this "
                               "tool; give an empty or new folder")
        if not force:
            raise StagingError(f"{flag} {out} exists; give --force to replace it")
        if not is_our_bag(out):
            raise StagingError(f"{flag} {out} exists and is not a bag written by this tool; "
                               "--force replaces only those; give a new path")

    # --- commit / abort -----------------------------------------------------------------------

    def commit(self) -> None:
        """Move every staged output into place, all or none; StagingError if it fails."""
        with _signals_held():
            moved: list[tuple[_Output, Path | None]] = []
            try:
                for out in self._outputs:
                    old = None
                    if out.path.exists() or out.path.is_symlink():
                        old = out.staging / f"{out.path.name}.replaced"
                        os.rename(out.path, old)
                    try:
                        os.rename(out.target, out.path)
                    except OSError:
                        if old is not None:
                            os.rename(old, out.path)
                        raise
                    moved.append((out, old))
            except OSError as exc:
                for out, old in reversed(moved):
                    os.rename(out.path, out.target)
                    if old is not None:
                        os.rename(old, out.path)
                self.abort()
                raise StagingError(f"cannot put the outputs in place ({exc}); nothing was "
                                   "written") from None
            self.committed = True
            self.abort()  # the staging folders, with what was replaced

    def abort(self) -> None:
        """Delete the staging folders (and everything staged in them)."""
        for out in self._outputs:
            shutil.rmtree(out.staging, ignore_errors=True)
        self._outputs = [] if self.committed else self._outputs

    def __enter__(self) -> StagedOutputs:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if not self.committed:
            self.abort()


# --- signals -------------------------------------------------------------------------------------

_held: list[int] = []
_holding = [False]
_inside = [False]  # within termination_as_interrupt (raise_if_terminated applies)
_raised: list[int] = []  # signals raised as KeyboardInterrupt inside termination_as_interrupt


def _raise_interrupt(signum: int, frame: FrameType | None) -> None:
    if _holding[0]:
        _held.append(signum)
        return
    _raised.append(signum)
    raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")


def raise_if_terminated() -> None:
    """Raise again the ``KeyboardInterrupt`` of a termination signal that did not stop the
    run: one raised while C code calls back into Python (llvmlite's object-cache callback
    during a numba cache load, measured) is printed as "Exception ignored" and lost, and
    the run would go on. A long loop calls this once per item; outside
    :func:`termination_as_interrupt`, or with the signals held, it does nothing."""
    if _inside[0] and _raised and not _holding[0]:
        raise KeyboardInterrupt(f"signal {signal.Signals(_raised[-1]).name}")


def was_interrupted(exc: BaseException) -> bool:
    """Whether ``exc`` is, or was caused by, an interruption (SIGINT, SIGTERM, SIGHUP).

    An interrupt that lands inside an extension module is often re-raised as another
    exception (pybind11 turns one during a module's initialisation into ``ImportError:
    initialization failed``); the run was still interrupted, and says so. True when
    ``KeyboardInterrupt`` is in the exception's cause or context chain, or when a
    termination signal was raised since :func:`termination_as_interrupt` was entered."""
    seen: set[int] = set()
    current: BaseException | None = exc
    while current is not None and id(current) not in seen:
        if isinstance(current, KeyboardInterrupt):
            return True
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return bool(_raised)


@contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT and the termination signals that arrive inside wait until it is done.

    The commit is then complete, and the run ends as it would have a moment later
    (a held signal is not raised: "nothing was written" would be untrue)."""
    _holding[0] = True
    try:
        with _swap_handler(signal.SIGINT):
            yield
    finally:
        _holding[0] = False
        _held.clear()


@contextmanager
def _swap_handler(signum: int) -> Iterator[None]:
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous: Any = signal.signal(signum, _raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signum, previous)


@contextmanager
def termination_as_interrupt() -> Iterator[None]:
    """Inside: SIGTERM and SIGHUP raise ``KeyboardInterrupt`` (as SIGINT does).

    Once a termination signal has been raised, ``sys.unraisablehook`` drops the reports
    of that interrupt and of finalisers (``__del__``), inside and, since the run then
    ends, after the block too; every other report goes through. Only in the main thread
    (elsewhere signals cannot be handled; nothing changes)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _raised.clear()
    previous = {s: signal.signal(s, _raise_interrupt) for s in _TERMINATION}
    hook = getattr(sys.unraisablehook, "_unfiltered", sys.unraisablehook)

    def unraisable(info: Any) -> None:
        if _raised and (isinstance(info.exc_value, KeyboardInterrupt)
                        or getattr(getattr(info, "object", None), "__name__", "") == "__del__"):
            # our termination's interrupt, lost in a C callback (raise_if_terminated
            # raises it again), or a finaliser of an object the interrupt cut short
            # (llvmlite's ObjectRef.__del__, seen at exit): the run ends as interrupted,
            # and an "Exception ignored" report would read as a crash
            return
        hook(info)

    unraisable._unfiltered = hook  # type: ignore[attr-defined]
    sys.unraisablehook = unraisable
    _inside[0] = True
    try:
        yield
    finally:
        _inside[0] = False
        if not _raised:  # interrupted: the filter stays while the process winds down
            sys.unraisablehook = hook
        for s, handler in previous.items():
            signal.signal(s, handler)
