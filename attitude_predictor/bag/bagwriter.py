"""A rosbags ``Writer`` that writes what ``ros2 bag record`` (Jazzy) writes.

On top of ``rosbags.rosbag2.Writer`` (metadata version 9):

* ``ros_distro`` is :data:`ROS_DISTRO` (``jazzy``, the distribution whose message
  definitions and type hashes the bags carry) in ``metadata.yaml``, in the metadata
  stored inside the storage file (the mcap ``rosbag2`` metadata record, the sqlite3
  ``metadata`` table) and in the sqlite3 ``schema`` table;
* every mcap channel carries the rosbag2 channel metadata: ``offered_qos_profiles``
  (the QoS YAML) and ``topic_type_hash`` (the ``RIHS01_`` type description hash of the
  channel's type), as rosbag2's mcap storage plugin writes them.
"""

from __future__ import annotations

from io import BytesIO
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import StoragePlugin, Writer

__all__ = ["ROS_DISTRO", "BagWriter"]

ROS_DISTRO = "jazzy"
_ROSBAGS_DISTRO = "rosbags"  # what rosbags writes


def _distro(text: str) -> str:
    return text.replace(f"ros_distro: {_ROSBAGS_DISTRO}", f"ros_distro: {ROS_DISTRO}")


class BagWriter(Writer):
    """``Writer(path, version=9, storage_plugin=...)`` with the fields above."""

    def __init__(self, path: str | Path, *, storage_plugin: StoragePlugin) -> None:
        super().__init__(Path(path), version=9, storage_plugin=storage_plugin)

    def open(self) -> None:
        super().open()
        storage: Any = self.storage  # rosbags' storage writers (private API, pinned)
        if self.storage_plugin == StoragePlugin.SQLITE3:
            storage.cursor.execute("UPDATE schema SET ros_distro = ?", (ROS_DISTRO,))
        else:
            storage.add_connection = _mcap_channel_adder(storage)
        close = storage.close

        def close_with_distro(version: int, metadata: str) -> None:
            close(version, _distro(metadata))

        storage.close = close_with_distro

    def close(self) -> None:
        super().close()
        text = self.metapath.read_text(encoding="utf-8")
        self.metapath.write_text(_distro(text), encoding="utf-8")


def _mcap_channel_adder(storage: Any) -> Any:
    """``McapWriter.add_connection`` with ``topic_type_hash`` in the channel metadata."""
    from rosbags.rosbag2.storage_mcap import Channel, write_channel, write_string

    def add_connection(connection: Any, offered_qos_profiles: str) -> None:
        metadata = BytesIO()  # an mcap string map, keys in order (a std::map in rosbag2)
        write_string(metadata, "offered_qos_profiles")
        write_string(metadata, offered_qos_profiles)
        write_string(metadata, "topic_type_hash")
        write_string(metadata, str(connection.digest or ""))
        storage.channels.append(Channel(connection.id, connection.msgtype, connection.topic,
                                        connection.ext.serialization_format,
                                        metadata.getvalue()))
        storage.channel_stats[connection.id] = 0
        write_channel(storage.chunk.bio, storage.channels[-1], storage.schemas)

    return add_connection
