"""Which topics of a bag the replay reads: the IMU, the torque commands, the truth.

Given topics first (``none``: no torque / no truth), else the default names, else the
only topic of the type (several: an error naming them). The truth is ``/truth`` by name
or the topic given: another Odometry topic (wheel odometry, a filter's estimate, the
predictor's own output) is never taken for the truth; a note names it and says how to
use it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from attitude_predictor.bag import messages as m
from attitude_predictor.bag.output import OUTPUT_TOPICS
from attitude_predictor.bag.source import ReplayError

__all__ = ["DEFAULT_TOPICS", "NONE", "ROLE_TYPES", "TopicChoice", "select_topics"]

ROLE_TYPES = {"imu": m.IMU, "torque": m.WRENCH_STAMPED, "truth": m.ODOMETRY}
DEFAULT_TOPICS = {"imu": "/imu", "torque": "/torque_cmd", "truth": "/truth"}
NONE = "none"  # --torque-topic none / --truth-topic none


@dataclass(frozen=True)
class TopicChoice:
    """The topics replayed: IMU (required), torque and truth (None: not used), how each
    was chosen, and the notes on topics that were not taken."""

    imu: str
    torque: str | None
    truth: str | None
    chosen_by: dict[str, str] = field(default_factory=dict, compare=False)
    notes: tuple[str, ...] = field(default=(), compare=False)

    def as_dict(self) -> dict[str, str | None]:
        return {"imu": self.imu, "torque": self.torque, "truth": self.truth}

    def used(self, topics: Mapping[str, str]) -> dict[str, dict[str, str | None]]:
        """``report.json`` ``topics_used``: per role the topic, its type and how chosen."""
        return {role: {"topic": topic, "type": topics.get(topic) if topic else None,
                       "chosen_by": self.chosen_by.get(role, "")}
                for role, topic in self.as_dict().items()}

    def describe(self) -> str:
        """One line: ``topics used: imu /imu (default name), torque none (...), ...``."""
        parts = [f"{role} {topic or 'none'} ({self.chosen_by.get(role, '')})"
                 for role, topic in self.as_dict().items()]
        return "topics used: " + ", ".join(parts)


def _pick(role: str, topics: Mapping[str, str], given: str | None
          ) -> tuple[str | None, str, str | None]:
    """(topic or None, how it was chosen, a note about a topic not taken)."""
    msgtype = ROLE_TYPES[role]
    flag = f"--{role}-topic"
    # the predictor's own odometry (a --write-bag output) is never taken for the truth
    candidates = sorted(t for t, ty in topics.items() if ty == msgtype
                        and not (role == "truth" and t in OUTPUT_TOPICS))
    if given is not None:
        if given == NONE and role != "imu":
            if role == "truth":
                return None, f"{flag} none: rates scored against later IMU measurements", None
            return None, f"{flag} none: zero torque", None
        if given not in topics:
            also = f"; {msgtype} topics: {', '.join(candidates)}" if candidates else ""
            none = f"; or {flag} none" if role != "imu" else ""
            raise ReplayError(f"{flag} {given}: no such topic in the bag{also}{none}")
        if topics[given] != msgtype:
            raise ReplayError(f"{flag} {given}: wrong message type {topics[given]}, "
                              f"expected {msgtype}")
        return given, flag, None
    default = DEFAULT_TOPICS[role]
    if topics.get(default) == msgtype:
        return default, "default name", None
    if role == "truth":
        note = None
        if candidates:
            note = (f"not scoring against {', '.join(candidates)} ({msgtype}, not named "
                    f"{default}): to use one as the truth give --truth-topic "
                    f"{candidates[0]}; scoring rates against later IMU measurements")
        return None, f"no {default} topic: rates scored against later IMU measurements", note
    if len(candidates) == 1:
        return candidates[0], "the only topic of its type", None
    if len(candidates) > 1:
        raise ReplayError(f"{len(candidates)} {msgtype} topics and none is {default}: "
                          f"{', '.join(candidates)}; choose one with {flag}")
    if role == "imu":
        wrong = (f"; {default} has type {topics[default]}" if default in topics else "")
        listed = ", ".join(f"{t} ({ty})" for t, ty in sorted(topics.items())) or "none"
        raise ReplayError(f"no {msgtype} topic in the bag{wrong} (topics: {listed})")
    return None, f"no {msgtype} topic: zero torque", None


def select_topics(topics: Mapping[str, str], *, imu: str | None = None,
                  torque: str | None = None, truth: str | None = None,
                  serialization: Mapping[str, str] | None = None) -> TopicChoice:
    """Find the topics (module doc); ReplayError lists candidates. ``serialization``
    (topic -> format): a chosen topic in another format than CDR is refused."""
    chosen: dict[str, str | None] = {}
    how: dict[str, str] = {}
    notes: list[str] = []
    for role, given in (("imu", imu), ("torque", torque), ("truth", truth)):
        topic, by, note = _pick(role, topics, given)
        chosen[role], how[role] = topic, by
        if note:
            notes.append(note)
        fmt = (serialization or {}).get(topic or "", "cdr")
        if topic is not None and fmt != "cdr":
            raise ReplayError(f"topic {topic} is in serialization format {fmt!r}; only "
                              "'cdr' (the ROS 2 default) can be read")
    imu_topic = chosen["imu"]
    assert imu_topic is not None
    return TopicChoice(imu=imu_topic, torque=chosen["torque"], truth=chosen["truth"],
                       chosen_by=how, notes=tuple(notes))
