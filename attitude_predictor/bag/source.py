"""Reading a rosbag2 bag for the replay: storage, serialization, counts, messages.

Every failure is a :class:`ReplayError` with one line saying what is wrong: a missing,
unreadable or unsupported bag (a ROS 1 ``.bag`` gets the ``rosbags-convert`` command;
only CDR serialization is read), and a bag that yields fewer messages than its own index
lists (corrupt).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from attitude_predictor.bag import messages as m
from attitude_predictor.bag.staging import raise_if_terminated
from attitude_predictor.core.yamlio import YamlError, load_yaml

__all__ = ["BagSource", "ReplayError", "decode_message", "open_bag"]


class ReplayError(ValueError):
    """A bag, topic, parameter or output that cannot be replayed; one line, no traceback."""


@dataclass
class BagSource:
    """An open bag: its path, storage, topics (name -> type), counts and connections."""

    path: Path
    storage: str
    reader: Any
    topics: dict[str, str]
    counts: dict[str, int]
    custom: dict[str, str]
    message_count: int

    serialization: dict[str, str] = field(default_factory=dict)
    read: dict[str, int] = field(default_factory=dict)

    def messages(self, topics: Sequence[str] | None = None
                 ) -> Iterator[tuple[Any, int, bytes]]:
        """(connection, record time ns, CDR bytes) in record order; ReplayError on a
        corrupt or truncated bag, or when fewer messages come than the bag's counts say
        (the messages read per topic are in :attr:`read`)."""
        wanted = None if topics is None else set(topics)
        connections = [c for c in self.reader.connections
                       if wanted is None or c.topic in wanted]
        read = self.read = {c.topic: 0 for c in connections}
        n = 0
        try:
            for connection, timestamp, data in self.reader.messages(connections=connections):
                raise_if_terminated()
                n += 1
                read[connection.topic] += 1
                yield connection, int(timestamp), bytes(data)
        except ReplayError:
            raise
        except Exception as exc:
            raise ReplayError(f"bag {self.path} is corrupt or truncated: reading stopped after "
                              f"{n} messages: {_one_line(exc)}") from None
        short = [f"{read[t]} of {self.counts[t]} {t}" for t in sorted(read)
                 if read[t] < self.counts.get(t, 0)]
        if short:
            raise ReplayError(f"bag {self.path} is corrupt: read only {', '.join(short)} "
                              "messages that its index lists")


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 300 else text[:297] + "..."


def _storage_of(path: Path) -> str:
    if path.is_dir():
        meta = path / "metadata.yaml"
        if not meta.is_file():
            raise ReplayError(f"{path} is not a rosbag2 bag: it has no metadata.yaml")
        try:
            data = load_yaml(meta.read_text(encoding="utf-8"), source=str(meta))
            storage = str(data["rosbag2_bagfile_information"]["storage_identifier"])
        except (OSError, UnicodeDecodeError, YamlError, KeyError, TypeError) as exc:
            raise ReplayError(f"bag {path}: metadata.yaml is unreadable or incomplete "
                              f"({type(exc).__name__})") from None
        if storage not in ("mcap", "sqlite3"):
            raise ReplayError(f"bag {path}: storage {storage!r} is not supported "
                              "(supported: mcap, sqlite3)")
        _check_serialization(path, data)
        return storage
    suffixes = {".mcap": "mcap", ".db3": "sqlite3"}
    if path.suffix == ".bag":
        raise ReplayError(f"{path} is a ROS 1 bag; convert it to rosbag2 first: "
                          f"rosbags-convert --src {path} --dst {path.with_suffix('')}")
    if path.suffix not in suffixes:
        raise ReplayError(f"{path}: not a bag folder, .mcap or .db3 file (unknown storage "
                          f"{path.suffix or 'without suffix'!r})")
    return suffixes[path.suffix]


def _check_serialization(path: Path, data: Any) -> None:
    """A bag whose topics are not CDR: say so (rosbags refuses to open it)."""
    try:
        entries = data["rosbag2_bagfile_information"]["topics_with_message_count"] or []
        formats = {str(e["topic_metadata"]["name"]):
                   str(e["topic_metadata"].get("serialization_format", "cdr"))
                   for e in entries}
    except (KeyError, TypeError, AttributeError):
        return  # incomplete metadata: the reader says what is missing
    other = sorted({f for f in formats.values() if f != "cdr"})
    if other:
        topics = ", ".join(sorted(t for t, f in formats.items() if f != "cdr"))
        raise ReplayError(f"bag {path}: serialization format {', '.join(map(repr, other))} "
                          f"(topics {topics}) is not supported; only 'cdr' (the ROS 2 "
                          "default) can be read")


@contextmanager
def open_bag(path: str | Path) -> Iterator[BagSource]:
    """Open a bag for reading; ReplayError if it is missing, unreadable or unsupported."""
    from rosbags.rosbag2 import Reader

    p = Path(path)
    if not p.exists():
        raise ReplayError(f"bag {p} does not exist")
    storage = _storage_of(p)
    try:
        reader = Reader(p)
        reader.open()
    except Exception as exc:
        raise ReplayError(f"cannot open bag {p} (corrupt or truncated?): "
                          f"{_one_line(exc)}") from None
    try:
        topics = {c.topic: c.msgtype for c in reader.connections}
        counts: dict[str, int] = {}
        for c in reader.connections:
            counts[c.topic] = counts.get(c.topic, 0) + int(c.msgcount)
        custom = dict(getattr(reader.storage.metadata, "custom", None) or {})
        serialization = {c.topic: str(getattr(c.ext, "serialization_format", "cdr"))
                         for c in reader.connections}
        yield BagSource(path=p, storage=storage, reader=reader, topics=topics, counts=counts,
                        custom={str(k): str(v) for k, v in custom.items()},
                        message_count=int(reader.message_count),
                        serialization=serialization)
    finally:
        with suppress(Exception):  # a reader that failed half-way may not close cleanly
            reader.close()


def decode_message(data: bytes, msgtype: str, topic: str, timestamp: int) -> Any:
    try:
        return m.decode(data, msgtype)
    except m.MessageDecodeError as exc:
        raise ReplayError(f"message on {topic} at record time {timestamp * 1e-9:.9f} s is "
                          f"corrupt: {exc}") from None
