"""Message types, definitions, type hashes and QoS profiles of the bags, and CDR codecs.

Everything here works on the ``rosbags`` Jazzy typestore (no rclpy):

* :func:`message_definition` gives what ``ros2 bag record`` (Jazzy) stores for a type:
  the concatenated ``.msg`` text of the installed interface and its dependencies (the
  rosbag2 ``LocalMessageDefinitionSource`` layout: root text, then each dependency
  after a ``====...`` line and ``MSG: pkg/Type``) and the ``RIHS01_...`` type hash from
  the interface's installed type description (``share/<pkg>/msg/<Type>.json``). Where
  the interface is not installed it falls back to the typestore's own text and hash
  (the same hash; the text without comments).
* QoS profiles as an endpoint reports them (durations infinite, liveliness automatic)
  with the history, depth, reliability and durability the publisher offers.
* The recorded topics' messages from the simulation's plain samples: the builders
  ``simulator_node`` and ``torque_profile_node`` publish with (``ros/messages.py``),
  here on the typestore; and :func:`decode` for any CDR message of a known type.
"""

from __future__ import annotations

import functools
import json
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.typesys import Stores, get_typestore

from attitude_predictor.core.simulation import ImuSample, TorqueCommand, TruthSample
from attitude_predictor.ros import messages as builders

__all__ = [
    "CLOCK",
    "DIAGNOSTIC_ARRAY",
    "IMU",
    "INFINITE_DURATION",
    "JOINT_TRAJECTORY",
    "MULTI_DOF_JOINT_TRAJECTORY",
    "ODOMETRY",
    "QUATERNION_STAMPED",
    "TF_MESSAGE",
    "WRENCH_STAMPED",
    "MessageDecodeError",
    "MessageDefinition",
    "decode",
    "imu_message",
    "installed_type_hash",
    "message_definition",
    "offered_qos",
    "qos_profiles_yaml",
    "seconds_to_stamp_ns",
    "serialize",
    "stamp_ns",
    "stamp_seconds",
    "tf_message",
    "torque_message",
    "truth_message",
    "typestore",
    "typestore_types",
]

WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
IMU = "sensor_msgs/msg/Imu"
ODOMETRY = "nav_msgs/msg/Odometry"
MULTI_DOF_JOINT_TRAJECTORY = "trajectory_msgs/msg/MultiDOFJointTrajectory"
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
QUATERNION_STAMPED = "geometry_msgs/msg/QuaternionStamped"
CLOCK = "rosgraph_msgs/msg/Clock"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"

# RMW_DURATION_INFINITE as rosbag2 (metadata version 9) writes it.
INFINITE_DURATION = QosTime(sec=9223372036, nsec=854775807)

_DELIMITER = "=" * 80 + "\n"
# rosbag2's LocalMessageDefinitionSource: field types of a .msg ("pkg/Type" in "pkg/Type[] x").
_MSG_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset({"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
                         "uint16", "int32", "uint32", "int64", "uint64", "string"})
_MAX_DEPTH = 50


class MessageDecodeError(ValueError):
    """Bytes that are not a CDR message of the stated type."""


@dataclass(frozen=True)
class MessageDefinition:
    """What a bag stores for a type: ``ros2msg`` text and the ``RIHS01_`` hash.

    ``source`` is ``"installed"`` (the interface files under ``share/``) or
    ``"typestore"`` (the rosbags Jazzy typestore, when the interface is not installed).
    """

    msgtype: str
    text: str
    rihs01: str
    source: str


@functools.cache
def typestore() -> Any:
    """The rosbags typestore of ROS 2 Jazzy (shared, built once)."""
    return get_typestore(Stores.ROS2_JAZZY)


# --- definitions and hashes --------------------------------------------------------------------


def _share_dir(package: str) -> Path | None:
    try:
        from ament_index_python.packages import get_package_share_directory

        path = Path(get_package_share_directory(package))
        if path.is_dir():
            return path
    except Exception:  # not installed, no AMENT_PREFIX_PATH, no ament_index_python
        pass
    candidate = Path(sys.prefix) / "share" / package
    return candidate if candidate.is_dir() else None


def _split_type(name: str) -> tuple[str, str, str]:
    parts = name.split("/")
    if len(parts) == 2:
        return parts[0], "msg", parts[1]
    if len(parts) == 3:
        return parts[0], parts[1], parts[2]
    raise ValueError(f"not a message type name: {name!r}")


def _interface_file(name: str, suffix: str) -> Path | None:
    package, namespace, type_name = _split_type(name)
    share = _share_dir(package)
    if share is None:
        return None
    path = share / namespace / f"{type_name}{suffix}"
    return path if path.is_file() else None


def _dependencies(text: str, package: str) -> list[str]:
    found: set[str] = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        name = match.group(1)
        if name in _PRIMITIVES:
            continue
        found.add(name if "/" in name else f"{package}/{name}")
    return sorted(found)  # std::set order


def _installed_text(msgtype: str) -> str | None:
    """The root .msg text with its dependencies, as rosbag2 (Jazzy) records it."""
    seen: set[str] = set()

    def expand(name: str, depth: int) -> str:
        if depth <= 0:
            raise ValueError(f"message definition of {msgtype} nests too deep")
        path = _interface_file(name, ".msg")
        if path is None:
            raise FileNotFoundError(name)
        text = path.read_text(encoding="utf-8")
        result = text
        for dependency in _dependencies(text, _split_type(name)[0]):
            if dependency not in seen:
                seen.add(dependency)
                result += "\n" + _DELIMITER + f"MSG: {dependency}\n" + expand(dependency,
                                                                              depth - 1)
        return result

    try:
        return expand(msgtype, _MAX_DEPTH)
    except (FileNotFoundError, OSError, ValueError):
        return None


def installed_type_hash(msgtype: str) -> str | None:
    """The ``RIHS01_`` hash in the installed type description, or None if not installed."""
    path = _interface_file(msgtype, ".json")
    if path is None:
        return None
    try:
        description = json.loads(path.read_text(encoding="utf-8"))
        for entry in description["type_hashes"]:
            if entry["type_name"] == msgtype:
                return str(entry["hash_string"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return None


@functools.cache
def message_definition(msgtype: str) -> MessageDefinition:
    """The definition text and type hash a Jazzy ``ros2 bag record`` stores for ``msgtype``."""
    text = _installed_text(msgtype)
    rihs01 = installed_type_hash(msgtype)
    if text is not None and rihs01 is not None:
        return MessageDefinition(msgtype, text, rihs01, "installed")
    store = typestore()
    if msgtype not in store.types:
        raise ValueError(f"unknown message type {msgtype!r}")
    generated, _ = store.generate_msgdef(msgtype, ros_version=2)
    return MessageDefinition(msgtype, str(generated), str(store.hash_rihs01(msgtype)),
                             "typestore")


# --- QoS -----------------------------------------------------------------------------------------

_RELIABILITY = {"reliable": QosReliability.RELIABLE, "best_effort": QosReliability.BEST_EFFORT}
_DURABILITY = {"volatile": QosDurability.VOLATILE,
               "transient_local": QosDurability.TRANSIENT_LOCAL}


def offered_qos(*, reliability: str, durability: str = "volatile", depth: int) -> Qos:
    """A publisher's offered profile (keep last ``depth``; durations infinite, liveliness
    automatic, as an endpoint reports rclpy's defaults)."""
    return Qos(
        history=QosHistory.KEEP_LAST, depth=int(depth), reliability=_RELIABILITY[reliability],
        durability=_DURABILITY[durability], deadline=INFINITE_DURATION,
        lifespan=INFINITE_DURATION, liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=INFINITE_DURATION, avoid_ros_namespace_conventions=False)


def qos_profiles_yaml(profiles: Sequence[Qos]) -> str:
    """The profiles as the YAML text of metadata version 9 (the mcap channel metadata)."""
    from io import StringIO

    from rosbags.rosbag2.metadata import dump_qos_v9
    from ruamel.yaml import YAML

    stream = StringIO()
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    yaml.dump(dump_qos_v9(list(profiles)), stream)
    return stream.getvalue().strip()


# --- stamps --------------------------------------------------------------------------------------


def seconds_to_stamp_ns(t: float) -> int:
    """Float seconds -> integer nanoseconds (the rounding of ``conversions.seconds_to_stamp``)."""
    return builders.stamp_ns_of(t)


def stamp_ns(stamp: Any) -> int:
    """``builtin_interfaces/Time`` -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def stamp_seconds(stamp: Any) -> float:
    """``builtin_interfaces/Time`` -> float seconds (as the nodes compute it)."""
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


# --- the recorded messages: the nodes' builders (ros/messages.py) on the typestore ---------------


def typestore_types(name: str) -> Any:
    """The typestore's message class of ``name`` (``"pkg/msg/Type"``)."""
    return typestore().types[name]


def torque_message(command: TorqueCommand, *, frame_id: str) -> Any:
    """``geometry_msgs/WrenchStamped`` as ``torque_profile_node`` publishes it."""
    return builders.torque_message(typestore_types, command, frame_id=frame_id)


def imu_message(sample: ImuSample, *, frame_id: str) -> Any:
    """``sensor_msgs/Imu`` as ``simulator_node`` publishes it."""
    return builders.imu_message(typestore_types, sample, frame_id=frame_id)


def truth_message(sample: TruthSample, *, frame_id: str, child_frame_id: str) -> Any:
    """``nav_msgs/Odometry`` as ``simulator_node`` publishes the truth."""
    return builders.truth_message(typestore_types, sample, frame_id=frame_id,
                                  child_frame_id=child_frame_id)


def tf_message(stamp_ns_: int, quaternion: Sequence[float] | Any, *, frame_id: str,
               child_frame_id: str) -> Any:
    """``tf2_msgs/TFMessage`` with one transform ``frame_id -> child_frame_id``: the
    attitude as rotation, zero translation, stamped ``stamp_ns_`` (integer ns)."""
    return builders.tf_message(typestore_types, stamp_ns_, quaternion, frame_id=frame_id,
                               child_frame_id=child_frame_id)


# --- CDR -----------------------------------------------------------------------------------------


def serialize(message: Any, msgtype: str) -> bytes:
    """CDR (little endian) bytes of a typestore message."""
    return bytes(typestore().serialize_cdr(message, msgtype))


def decode(data: bytes | memoryview, msgtype: str) -> Any:
    """A typestore message from CDR bytes; :class:`MessageDecodeError` if they are not one."""
    try:
        return typestore().deserialize_cdr(data, msgtype)
    except Exception as exc:  # rosbags raises assorted errors on bad bytes
        raise MessageDecodeError(f"cannot decode as {msgtype}: {type(exc).__name__}: "
                                 f"{exc}") from None
