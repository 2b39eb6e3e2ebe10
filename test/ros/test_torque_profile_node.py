"""torque_profile_node: each scenario command once, stamped with its scheduled time.

Launch-free: one rclpy Context per test, a SingleThreadedExecutor; the test owns time
(it publishes /clock, the node runs with use_sim_time).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from rosutil import parameters, spin_once, spin_until

from attitude_predictor.core.scenario import load_scenario
from attitude_predictor.ros.conversions import seconds_to_stamp, stamp_to_seconds
from attitude_predictor.ros.simulator_node import ParameterError
from attitude_predictor.ros.torque_profile_node import TorqueProfileNode

GEOS1 = Path(__file__).resolve().parents[2] / "config" / "scenarios" / "geos1_manoeuvre.yaml"


class Harness:
    def __init__(self, ctx: Context, **params: Any) -> None:
        self.profile = TorqueProfileNode(context=ctx, parameter_overrides=parameters(
            dict(use_sim_time=True) | params))
        self.node = Node("torque_profile_test", context=ctx)
        self.got: list[WrenchStamped] = []
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(WrenchStamped, "torque_cmd", self.got.append, qos)
        self.clock = self.node.create_publisher(Clock, "/clock", 10)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.profile)
        self.executor.add_node(self.node)
        self.spin_until(lambda: self.node.count_subscribers("/clock") >= 1
                        and self.profile.count_subscribers("torque_cmd") > 0, "discovery")

    def spin_until(self, done: Callable[[], bool], what: str) -> None:
        spin_until(self.executor, done, what)

    def set_clock(self, t: float) -> None:
        self.clock.publish(Clock(clock=seconds_to_stamp(t)))
        self.spin_until(lambda: self.profile.get_clock().now().nanoseconds >= round(t * 1e9),
                        f"clock at {t} s")
        for _ in range(5):  # let a due timer fire and its message arrive
            spin_once(self.executor)

    def close(self) -> None:
        self.executor.shutdown()
        self.profile.destroy_node()
        self.node.destroy_node()


def _torque(msg: WrenchStamped) -> list[float]:
    t = msg.wrench.torque
    return [t.x, t.y, t.z]


def test_commands_go_out_once_lead_time_ahead_of_their_stamps(context: Context) -> None:
    scenario = load_scenario(GEOS1)
    h = Harness(context, scenario=str(GEOS1), start_time=10.0, lead_time=0.5)
    try:
        h.set_clock(9.0)
        assert h.got == []
        h.set_clock(9.6)
        h.spin_until(lambda: len(h.got) == 1, "the first command")
        h.set_clock(100.0)
        h.set_clock(190.0)
        assert len(h.got) == 1 and not h.profile.done
        h.set_clock(190.6)
        h.spin_until(lambda: len(h.got) == 2, "the second command")
        assert h.profile.done
        h.set_clock(300.0)
    finally:
        h.close()
    assert [stamp_to_seconds(m.header.stamp) for m in h.got] == [10.0, 191.0]
    assert [m.header.frame_id for m in h.got] == ["base_link", "base_link"]
    assert _torque(h.got[0]) == list(scenario.torque_schedule[0][1])
    assert _torque(h.got[1]) == [0.0, 0.0, 0.0]
    assert all(m.wrench.force.x == m.wrench.force.y == m.wrench.force.z == 0.0 for m in h.got)


def test_negative_start_time_starts_at_the_first_clock_reading(context: Context) -> None:
    h = Harness(context, scenario=str(GEOS1), variant="manoeuvre_1")
    try:
        h.set_clock(50.25)
        h.spin_until(lambda: len(h.got) == 1, "the command")
        assert h.profile.done  # manoeuvre_1 has a single command
    finally:
        h.close()
    assert stamp_to_seconds(h.got[0].header.stamp) == 50.25


@pytest.mark.parametrize("params, words", [
    (dict(scenario="no/such/file.yaml"), ["scenario", "cannot read"]),
    (dict(scenario=""), ["scenario", "empty"]),
    (dict(scenario=str(GEOS1), variant="manoeuvre_9"), ["variant", "manoeuvre_1"]),
    (dict(scenario=str(GEOS1), lead_time=-1), ["lead_time"]),
])
def test_bad_parameters_are_refused(context: Context, params: dict[str, Any],
                                    words: list[str]) -> None:
    with pytest.raises(ParameterError) as info:
        TorqueProfileNode(context=context, parameter_overrides=parameters(params))
    for word in words:
        assert word in str(info.value)


def test_packaged_scenario_name_resolves_and_runtime_changes_are_checked(
        context: Context) -> None:
    node = TorqueProfileNode(context=context, parameter_overrides=[
        Parameter("scenario", value="scenarios/hipparcos_init.yaml")])
    try:
        assert node.scenario.name == "hipparcos_init"
        (refused,) = node.set_parameters([Parameter("scenario", value=str(GEOS1))])
        assert not refused.successful and "start-up setting" in refused.reason
        (bad,) = node.set_parameters([Parameter("lead_time", value="soon")])
        assert not bad.successful and "lead_time" in bad.reason
        (ok,) = node.set_parameters([Parameter("lead_time", value=2)])
        assert ok.successful and node.lead_time == 2.0
    finally:
        node.destroy_node()
