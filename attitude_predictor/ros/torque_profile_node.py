# rclpy is partly annotated and the message packages not at all:
# mypy: disable-error-code="import-untyped,no-untyped-call"
"""``torque_profile_node`` (node ``torque_profile``): a scenario's torques on ``torque_cmd``.

Reads the scenario file (parameter ``scenario``, the schema of
:mod:`attitude_predictor.core.scenario`; optional ``variant``) and publishes each entry
of its ``torque_schedule`` once, as ``geometry_msgs/WrenchStamped`` (torque in N m,
body frame ``body_frame_id``, force zero) on ``torque_cmd`` (reliable, transient local
so that a subscriber joining later still gets the planned commands).

Timing, all on the node clock (sim time works):

* scenario time ``t`` is stamped ``start_time + t``. With ``start_time < 0`` (the
  default) the origin is the node clock's time at its first valid reading (with sim
  time: the first ``/clock`` message), so the profile starts when the node does.
* an entry is published when the node clock reaches ``stamp - lead_time``: with
  ``lead_time > 0`` commands arrive ahead of their stamp, as planned manoeuvres the
  predictor queues and the simulator applies exactly at the stamp. An entry already
  due at start-up is published at once (still stamped with its scheduled time).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from attitude_predictor.core.scenario import Scenario, ScenarioError, load_scenario
from attitude_predictor.core.simulation import TorqueCommand, scenario_commands
from attitude_predictor.resources import given_or_packaged
from attitude_predictor.ros import messages, params, tables
from attitude_predictor.ros.params import ParameterError
from attitude_predictor.ros.runner import run

__all__ = ["NODE_NAME", "TorqueProfileNode", "main", "resolve_scenario"]

NODE_NAME = "torque_profile"
_POLL_PERIOD = 0.01  # s of node-clock time between reads of a clock not yet running


def resolve_scenario(value: str) -> Path:
    """A scenario path: as given (absolute or from the working directory), else under the
    package's ``config/`` folder (``scenarios/geos1_manoeuvre.yaml`` works anywhere)."""
    if not value:
        raise ParameterError("scenario: must be the path of a scenario file (e.g. "
                             "scenarios/geos1_manoeuvre.yaml), got '' (empty)")
    return given_or_packaged(value)


@dataclass(frozen=True)
class ProfileSettings:
    """The validated parameters of the torque profile node."""

    scenario: Scenario
    start_time: float
    lead_time: float
    body_frame_id: str


def _settings(values: Mapping[str, Any]) -> ProfileSettings:
    return ProfileSettings(scenario=_load(values["scenario"], values["variant"]),
                           start_time=values["start_time"], lead_time=values["lead_time"],
                           body_frame_id=values["body_frame_id"])


def _load(path_value: str, variant: str) -> Scenario:
    try:
        scenario = load_scenario(resolve_scenario(path_value))
    except ScenarioError as exc:
        raise ParameterError(f"scenario: {exc}") from exc
    if variant:
        if variant not in scenario.variants:
            known = ", ".join(sorted(scenario.variants)) or "none"
            raise ParameterError(f"variant: must be a variant of scenario {scenario.name!r} "
                                 f"(known: {known}), got {variant!r}")
        scenario = scenario.variants[variant]
    return scenario


class TorqueProfileNode(Node):
    """The ``torque_profile`` node. Raises :class:`ParameterError` for bad parameters."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._params = params.NodeParameters(self, tables.TORQUE_PROFILE, build=_settings,
                                             apply=self._apply)
        settings = self._params.settings
        self.scenario = settings.scenario
        start = settings.start_time
        self.lead_time = settings.lead_time
        self.frame_id = settings.body_frame_id
        self._origin: float | None = start if start >= 0.0 else None
        self.commands: tuple[TorqueCommand, ...] = ()
        if self._origin is not None:
            self.commands = scenario_commands(self.scenario, start_time=self._origin)
        self.published = 0
        qos = QoSProfile(depth=max(1, len(self.scenario.torque_schedule)),
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._pub = self.create_publisher(WrenchStamped, "torque_cmd", qos)
        self._timer = self.create_timer(_POLL_PERIOD, self._on_tick)  # until the clock runs
        self.get_logger().info(
            f"scenario {self.scenario.name!r}: {len(self.scenario.torque_schedule)} command(s)"
            + ("" if self._origin is None else f", t = 0 at {self._origin:.3f} s"))

    @property
    def done(self) -> bool:
        """Every command of the schedule has been published."""
        return self._origin is not None and self.published >= len(self.commands)

    def set_parameters(self, parameter_list: list[Parameter]) -> list[Any]:
        """Set ``parameter_list`` all or none, validated as one configuration."""
        return self._params.set_all(parameter_list)

    def _apply(self, settings: ProfileSettings, changed: frozenset[str]) -> None:
        if "lead_time" in changed:
            self.lead_time = settings.lead_time
            if not self.done:  # wake up now: the next command may be due earlier
                self.destroy_timer(self._timer)
                self._timer = self.create_timer(_POLL_PERIOD, self._on_tick)

    def _on_tick(self) -> None:
        now = self.get_clock().now().nanoseconds * 1e-9
        if now <= 0.0:
            return  # sim time before the first /clock message
        if self._origin is None:
            self._origin = now
            self.commands = scenario_commands(self.scenario, start_time=now)
            self.get_logger().info(f"t = 0 at {now:.3f} s (clock time at start)")
        while self.published < len(self.commands):
            command = self.commands[self.published]
            if command.time - self.lead_time > now:
                break
            self._pub.publish(messages.torque_message(messages.rclpy_types, command,
                                                      frame_id=self.frame_id))
            self.published += 1
            self.get_logger().info(
                f"torque {command.torque.tolist()} N m from {command.time:.3f} s")
        self.destroy_timer(self._timer)
        if self.done:
            self.get_logger().info("all commands published")
            return
        # sleep until the next command is due (node clock: sim time works)
        due = self.commands[self.published].time - self.lead_time
        self._timer = self.create_timer(max(due - now, 1e-6), self._on_tick)


def main(args: list[str] | None = None) -> int:
    return run(TorqueProfileNode, "torque_profile_node", args)


if __name__ == "__main__":
    sys.exit(main())
