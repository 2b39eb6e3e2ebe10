"""The parameter tables: one mechanism for the three nodes, the shipped files, the README,
whole-call validation (all or nothing), and the values that used to crash a node."""

from __future__ import annotations

import re
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosutil import parameters, process_env, spin_until

from attitude_predictor.ros import params, tables
from attitude_predictor.ros.predictor_node import PredictorNode
from attitude_predictor.ros.simulator_node import SimulatorNode
from attitude_predictor.ros.torque_profile_node import TorqueProfileNode

ROOT = Path(__file__).resolve().parents[2]
TABLES = {"predictor": ("attitude_predictor", tables.predictor_table()),
          "simulator": ("attitude_simulator", tables.SIMULATOR),
          "torque_profile": ("torque_profile", tables.TORQUE_PROFILE)}


@pytest.mark.parametrize("name", sorted(TABLES))
def test_the_shipped_params_file_is_the_table(name: str) -> None:
    node, table = TABLES[name]
    text = (ROOT / "config" / f"{name}.yaml").read_text()
    body = text[text.index(f"\n{node}:") + 1:]  # after the header comments
    assert body == params.yaml_text(node, table), (
        f"config/{name}.yaml disagrees with its table: regenerate it with "
        f"params.yaml_text({node!r}, ...)")


@pytest.mark.parametrize("name", sorted(TABLES))
def test_the_readme_parameter_table_is_the_table(name: str) -> None:
    readme = (ROOT / "README.md").read_text()
    match = re.search(rf"<!-- parameters:{name} -->\n(.*?)<!-- /parameters -->", readme,
                      re.S)
    assert match, f"README has no parameter table for {name}"
    assert match.group(1) == params.markdown_table(TABLES[name][1])


def test_predictor_table_is_the_configuration_metadata_plus_the_node_parameters() -> None:
    import dataclasses

    from attitude_predictor.core.online import PredictorConfig

    names = [p.name for p in tables.predictor_table()]
    fields = [f.name for f in dataclasses.fields(PredictorConfig)]
    assert names == fields + [p.name for p in tables.PREDICTOR_NODE_PARAMETERS]
    defaults = PredictorConfig().as_parameters()
    for p in tables.predictor_table():
        if p.name in defaults:
            assert p.ros_default == defaults[p.name], p.name


@pytest.mark.parametrize("table", [t for _, t in TABLES.values()])
def test_descriptors_range_where_bounded_and_no_dynamic_typing(
        table: tuple[params.Param, ...]) -> None:
    for p in table:
        d = params.descriptor(p)
        assert not d.dynamic_typing, p.name
        bounded = p.minimum is not None and p.maximum is not None
        if p.kind in ("float", "float_array"):
            assert bool(d.floating_point_range) == bounded, p.name
        if p.kind == "int":
            assert bool(d.integer_range) == bounded, p.name
        assert p.name in f"{p.name}: must be {p.rule()}"  # the message style names it


def test_check_value_names_parameter_rule_and_value() -> None:
    p = next(x for x in tables.SIMULATOR if x.name == "imu_rate")
    with pytest.raises(params.ParameterError,
                       match=r"^imu_rate: must be a finite number >= 0 Hz and <= 10000 Hz, "
                             r"got -1.0$"):
        params.check_value(p, -1.0)
    assert params.check_value(p, 5) == 5.0  # an integer for a double


@pytest.fixture
def executor(context: Context) -> Iterator[SingleThreadedExecutor]:
    ex = SingleThreadedExecutor(context=context)
    yield ex
    ex.shutdown()


def _predictor(context: Context, executor: SingleThreadedExecutor,
               **values: Any) -> PredictorNode:
    node = PredictorNode(context=context, parameter_overrides=parameters(values))
    executor.add_node(node)
    return node


@pytest.mark.parametrize("changes", [
    [("rate_order", 1), ("attitude_order", 7)],
    [("attitude_order", 7), ("rate_order", 1)],
    [("stale_warn_after", 10.0), ("stale_error_after", 5.0)],
    [("stale_error_after", 5.0), ("stale_warn_after", 10.0)],
])
def test_a_set_parameters_call_is_applied_all_or_nothing(
        context: Context, executor: SingleThreadedExecutor,
        changes: list[tuple[str, Any]]) -> None:
    node = _predictor(context, executor)
    before = node.config
    results = node.set_parameters([Parameter(n, value=v) for n, v in changes])
    assert not any(r.successful for r in results)
    assert node.config == before
    for name, _ in changes:
        assert node.get_parameter(name).value == getattr(before, name)
    node.destroy_node()


def test_the_set_parameters_service_is_all_or_nothing(
        context: Context, executor: SingleThreadedExecutor) -> None:
    node = _predictor(context, executor)
    client_node = Node("params_client", context=context)
    executor.add_node(client_node)
    client = client_node.create_client(SetParameters, "/attitude_predictor/set_parameters")
    spin_until(executor, client.service_is_ready, "the set_parameters service")
    request = SetParameters.Request()
    request.parameters = [Parameter("rate_order", value=1).to_parameter_msg(),
                          Parameter("attitude_order", value=7).to_parameter_msg()]
    future = client.call_async(request)
    spin_until(executor, future.done, "the set_parameters response")
    response = future.result()
    assert response is not None and len(response.results) == 2
    assert not any(r.successful for r in response.results)
    assert node.config.rate_order == 2 and node.config.attitude_order == 2
    request.parameters = [Parameter("rate_order", value=1).to_parameter_msg(),
                          Parameter("attitude_order", value=1).to_parameter_msg()]
    future = client.call_async(request)
    spin_until(executor, future.done, "the set_parameters response")
    response = future.result()
    assert response is not None and all(r.successful for r in response.results)
    assert (node.config.rate_order, node.config.attitude_order) == (1, 1)
    assert isinstance(request.parameters[0], ParameterMsg)
    client_node.destroy_node()
    node.destroy_node()


def test_a_one_at_a_time_set_refused_by_a_partner_names_it(
        context: Context, executor: SingleThreadedExecutor) -> None:
    node = _predictor(context, executor)
    result = node.set_parameters([Parameter("stale_error_after", value=0.5)])[0]
    assert not result.successful
    assert "stale_warn_after" in result.reason and "set them in one call" in result.reason
    both = node.set_parameters([Parameter("stale_warn_after", value=0.2),
                                Parameter("stale_error_after", value=0.5)])
    assert all(r.successful for r in both)
    assert (node.config.stale_warn_after, node.config.stale_error_after) == (0.2, 0.5)
    node.destroy_node()


def test_publish_rate_too_small_at_runtime_is_refused_and_the_node_keeps_publishing(
        context: Context) -> None:
    from test_predictor_node import Q0, T0, Harness  # the predictor harness on sim time

    h = Harness(context, publish_rate=20.0)
    try:
        h.send_imu(T0, orientation=Q0)

        def advance_until(done: Callable[[], bool], what: str) -> None:
            for _ in range(200):  # sim time moves only after the node took the last tick
                if done():
                    return
                h.set_clock(h.now + 0.05)
                h.spin_until(lambda: True, what)
            assert done(), what

        advance_until(lambda: len(h.odometry) >= 1, "odometry before the change")
        result = h.node.set_parameters([Parameter("publish_rate", value=1e-12)])[0]
        assert not result.successful and result.reason.startswith("publish_rate: must be")
        assert h.node.config.publish_rate == 20.0
        count = len(h.odometry)
        advance_until(lambda: len(h.odometry) >= count + 1, "odometry after the refusal")
        result = h.node.set_parameters([Parameter("publish_rate", value=25)])[0]
        assert result.successful and h.node.config.publish_rate == 25.0
    finally:
        h.close()


def test_publish_rate_too_small_at_start_is_one_line_and_exit_2() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "attitude_predictor.ros.predictor_node", "--ros-args", "-p",
         "publish_rate:=1e-12"], env=process_env(), capture_output=True, text=True,
        timeout=120)
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and "publish_rate" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


def test_preview_horizons_empty_in_a_params_file_means_none(
        context: Context, executor: SingleThreadedExecutor, tmp_path: Path) -> None:
    node = _predictor(context, executor, preview_horizons=None)  # how rclpy reads []
    assert node.get_parameter("preview_horizons").value == []
    # the node's own publishers (the graph, by node name, would also show other
    # processes' nodes of the same name)
    names = [p.topic_name for p in node.publishers]
    assert any(n.endswith("/attitude") for n in names), names
    assert not any("preview" in n for n in names), names
    node.destroy_node()


def test_simulator_refuses_absurd_torques_and_keeps_running(
        context: Context, executor: SingleThreadedExecutor) -> None:
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu

    sim = SimulatorNode(context=context, parameter_overrides=parameters(
        {"publish_clock": True, "real_time_factor": 1.0}))
    probe = Node("sim_probe", context=context)
    executor.add_node(sim)
    executor.add_node(probe)
    pub = probe.create_publisher(WrenchStamped, "torque_cmd",
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    imu: list[Imu] = []
    probe.create_subscription(Imu, "imu", imu.append, 10)
    spin_until(executor, lambda: len(imu) >= 1 and pub.get_subscription_count() >= 1,
               "the simulator")
    for magnitude in (1e300, 1e7):
        msg = WrenchStamped()
        msg.header.stamp = imu[-1].header.stamp
        msg.wrench.torque.x = magnitude
        pub.publish(msg)
    spin_until(executor, lambda: sim.rejected["absurd_magnitude"] == 2, "the refusals")
    count = len(imu)
    spin_until(executor, lambda: len(imu) >= count + 25, "imu after the refusals")
    assert sim.restarts == 0
    probe.destroy_node()
    sim.destroy_node()


def test_simulator_restarts_instead_of_stopping_for_good(
        context: Context, executor: SingleThreadedExecutor,
        monkeypatch: pytest.MonkeyPatch) -> None:
    from sensor_msgs.msg import Imu

    from attitude_predictor.core.simulation import RigidBodySimulator, SimulationError

    sim = SimulatorNode(context=context, parameter_overrides=parameters(
        {"publish_clock": True}))
    probe = Node("sim_probe", context=context)
    executor.add_node(sim)
    executor.add_node(probe)
    imu: list[Imu] = []
    probe.create_subscription(Imu, "imu", imu.append, 10)
    spin_until(executor, lambda: len(imu) >= 1, "imu")
    original = RigidBodySimulator.advance
    calls = {"n": 0}

    def failing_once(self: RigidBodySimulator, times: Any) -> Any:
        calls["n"] += 1
        if calls["n"] == 1:
            raise SimulationError("step budget exceeded (injected)")
        return original(self, times)

    monkeypatch.setattr(RigidBodySimulator, "advance", failing_once)
    spin_until(executor, lambda: sim.restarts == 1, "the restart")
    count = len(imu)
    spin_until(executor, lambda: len(imu) >= count + 10, "imu after the restart")
    probe.destroy_node()
    sim.destroy_node()


def test_torque_profile_uses_the_same_mechanism(context: Context) -> None:
    node = TorqueProfileNode(context=context)
    result = node.set_parameters([Parameter("lead_time", value=-1.0)])[0]
    assert (not result.successful and result.reason.startswith("Parameter lead_time")) or \
        result.reason.startswith("lead_time:")
    result = node.set_parameters([Parameter("variant", value="x")])[0]
    assert not result.successful and result.reason.startswith("variant: is a start-up")
    assert node.set_parameters([Parameter("lead_time", value=2)])[0].successful
    assert node.lead_time == 2.0
    node.destroy_node()


def test_torque_profile_imports_nothing_from_the_simulator() -> None:
    import ast

    source = (ROOT / "attitude_predictor" / "ros" / "torque_profile_node.py").read_text()
    modules = {n.module for n in ast.walk(ast.parse(source))
               if isinstance(n, ast.ImportFrom)}
    assert "attitude_predictor.ros.simulator_node" not in modules


_unused: Callable[..., Any] = Odometry


@pytest.mark.parametrize("name", sorted(TABLES))
def test_the_shipped_params_file_reads_the_same_with_pyyaml(name: str) -> None:
    import yaml

    node, table = TABLES[name]
    data = yaml.safe_load((ROOT / "config" / f"{name}.yaml").read_text())[node][
        "ros__parameters"]
    for p in table:  # e.g. 1e-05 is a string to PyYAML (the replay's reader): 1.0e-05
        assert params.check_value(p, data[p.name]) == params.check_value(p, p.default)
