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

import math
import sys
from pathlib import Path
from typing import Any

from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from attitude_predictor.core.scenario import Scenario, ScenarioError, load_scenario
from attitude_predictor.core.simulation import TorqueCommand, scenario_commands
from attitude_predictor.resources import config_dir
from attitude_predictor.ros.conversions import seconds_to_stamp, vector3
from attitude_predictor.ros.simulator_node import ParameterError, declare_parameters, run_node

__all__ = ["NODE_NAME", "TorqueProfileNode", "main", "resolve_scenario"]

NODE_NAME = "torque_profile"
_POLL_PERIOD = 0.01  # s of node-clock time between reads of a clock not yet running
_STARTUP_ONLY = ("scenario", "variant", "start_time")


def resolve_scenario(value: str) -> Path:
    """A scenario path: as given (absolute or from the working directory), else under the
    package's ``config/`` folder (``scenarios/geos1_manoeuvre.yaml`` works anywhere)."""
    if not value:
        raise ParameterError("parameter scenario is empty: give the path of a scenario file, "
                             "e.g. scenarios/geos1_manoeuvre.yaml")
    path = Path(value).expanduser()
    if path.is_file() or path.is_absolute():
        return path
    try:
        packaged = config_dir() / path
    except FileNotFoundError:
        return path
    return packaged if packaged.is_file() else path


def _descriptor(description: str, *, read_only: bool = False, dynamic: bool = False,
                low: float | None = None, high: float | None = None) -> ParameterDescriptor:
    d = ParameterDescriptor(description=description, read_only=read_only,
                            dynamic_typing=dynamic)
    if low is not None and high is not None:
        d.floating_point_range = [FloatingPointRange(from_value=low, to_value=high, step=0.0)]
    return d


_PARAMETERS: dict[str, tuple[Any, ParameterDescriptor]] = {
    "scenario": ("scenarios/geos1_manoeuvre.yaml", _descriptor(
        "Scenario YAML file: a path, or one under the package's config folder "
        "(start-up only).")),
    "variant": ("", _descriptor(
        "Name of one of the scenario's variants; empty: the scenario itself (start-up only).")),
    "start_time": (-1.0, _descriptor(
        "Node-clock time of scenario t = 0, s; < 0: the clock's time at start "
        "(start-up only).", dynamic=True, low=-1.0, high=2.0**31 - 1.0)),
    "lead_time": (0.0, _descriptor(
        "Publish each command this many seconds before its stamp (a planned manoeuvre).",
        dynamic=True, low=0.0, high=1.0e6)),
    "body_frame_id": ("base_link", _descriptor(
        "Body frame: frame_id of the commands.", read_only=True)),
}


def _seconds(value: Any, name: str, low: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
            float(value)) or float(value) < low:
        raise ParameterError(f"parameter {name} must be a finite number >= {low:g}, "
                             f"got {value!r}")
    return float(value)


class TorqueProfileNode(Node):
    """The ``torque_profile`` node. Raises :class:`ParameterError` for bad parameters."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        declare_parameters(self, _PARAMETERS)
        self.scenario = self._load(self.get_parameter("scenario").value,
                                   self.get_parameter("variant").value)
        start = self.get_parameter("start_time").value
        _seconds(start, "start_time", -math.inf)
        self.lead_time = _seconds(self.get_parameter("lead_time").value, "lead_time", 0.0)
        self.frame_id = str(self.get_parameter("body_frame_id").value)
        self._origin: float | None = float(start) if float(start) >= 0.0 else None
        self.commands: tuple[TorqueCommand, ...] = ()
        if self._origin is not None:
            self.commands = scenario_commands(self.scenario, start_time=self._origin)
        self.published = 0
        qos = QoSProfile(depth=max(1, len(self.scenario.torque_schedule)),
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._pub = self.create_publisher(WrenchStamped, "torque_cmd", qos)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._timer = self.create_timer(_POLL_PERIOD, self._on_tick)  # until the clock runs
        self.get_logger().info(
            f"scenario {self.scenario.name!r}: {len(self.scenario.torque_schedule)} command(s)"
            + ("" if self._origin is None else f", t = 0 at {self._origin:.3f} s"))

    @property
    def done(self) -> bool:
        """Every command of the schedule has been published."""
        return self._origin is not None and self.published >= len(self.commands)

    @staticmethod
    def _load(path_value: Any, variant: Any) -> Scenario:
        if not isinstance(path_value, str):
            raise ParameterError(f"parameter scenario must be a path, got {path_value!r}")
        try:
            scenario = load_scenario(resolve_scenario(path_value))
        except ScenarioError as exc:
            raise ParameterError(f"parameter scenario: {exc}") from exc
        if variant:
            if variant not in scenario.variants:
                known = ", ".join(sorted(scenario.variants)) or "none"
                raise ParameterError(f"parameter variant: scenario {scenario.name!r} has no "
                                     f"variant {variant!r} (known: {known})")
            scenario = scenario.variants[variant]
        return scenario

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name in _STARTUP_ONLY and p.value != self.get_parameter(p.name).value:
                return SetParametersResult(
                    successful=False,
                    reason=f"{p.name} is a start-up setting: restart the node to change it")
            if p.name == "lead_time":
                try:
                    self.lead_time = _seconds(p.value, "lead_time", 0.0)
                except ParameterError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
                if not self.done:  # wake up now: the next command may be due earlier
                    self.destroy_timer(self._timer)
                    self._timer = self.create_timer(_POLL_PERIOD, self._on_tick)
        return SetParametersResult(successful=True)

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
            msg = WrenchStamped()
            msg.header.stamp = seconds_to_stamp(command.time)
            msg.header.frame_id = self.frame_id
            msg.wrench.torque = vector3(command.torque.tolist())
            self._pub.publish(msg)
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
    return run_node(TorqueProfileNode, "torque_profile_node", args)


if __name__ == "__main__":
    sys.exit(main())
