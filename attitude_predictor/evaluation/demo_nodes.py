# rclpy is partly annotated and the message packages not at all:
# mypy: disable-error-code="import-untyped,no-untyped-call"
"""The closed loop of the demo: simulator, torque profile and predictor_node in one
process on sim time, and what it records (forecasts, spin-rate forecasts, truth,
diagnostics) for :mod:`attitude_predictor.evaluation.demo` to score.
"""

from __future__ import annotations

import functools
import math
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core.scenario import Scenario

__all__ = ["DemoError", "Recorder", "run_nodes"]

FloatArray = NDArray[np.float64]
_NS = 1_000_000_000
_WALL_LIMIT = 300.0  # s: give up (a hung executor, a starved machine) after this


class DemoError(RuntimeError):
    """The demo could not run: bad input (code 2) or a run that did not complete (1)."""

    def __init__(self, message: str, code: int = 2) -> None:
        super().__init__(message)
        self.code = code


class Recorder:
    """Keeps what the demo scores: forecasts, spin-rate forecasts, truth, diagnostics."""

    def __init__(self) -> None:
        self.truth_ns: list[int] = []
        self.truth_q: list[list[float]] = []
        self.truth_w: list[list[float]] = []
        # forecast: epoch ns, offsets s (N,), quaternions (N, 4), rates (N, 3)
        self.forecasts: list[tuple[int, FloatArray, FloatArray, FloatArray]] = []
        self.spin: list[tuple[int, FloatArray, FloatArray]] = []  # epoch ns, offsets, rates
        self.warnings: list[tuple[float, float]] = []  # (stamp, predicted crossing stamp), s
        # preview horizon -> (stamp ns, quaternion, rates, sqrt trace P_att, sqrt trace P_rate)
        self.previews: dict[float, list[tuple[int, FloatArray, FloatArray, float, float]]] = {}

    def on_preview(self, horizon: float, msg: Any) -> None:
        s = msg.header.stamp
        o, w = msg.pose.pose.orientation, msg.twist.twist.angular
        pose, twist = list(msg.pose.covariance), list(msg.twist.covariance)
        att = math.sqrt(max(0.0, pose[21] + pose[28] + pose[35]))  # trace: frame-invariant
        rate = math.sqrt(max(0.0, twist[21] + twist[28] + twist[35]))
        self.previews.setdefault(horizon, []).append(
            (s.sec * _NS + s.nanosec, np.array([o.x, o.y, o.z, o.w]), np.array([w.x, w.y, w.z]),
             att, rate))

    def on_truth(self, msg: Any) -> None:
        s = msg.header.stamp
        o, w = msg.pose.pose.orientation, msg.twist.twist.angular
        self.truth_ns.append(s.sec * _NS + s.nanosec)
        self.truth_q.append([o.x, o.y, o.z, o.w])
        self.truth_w.append([w.x, w.y, w.z])

    def on_forecast(self, msg: Any) -> None:
        s = msg.header.stamp
        points = msg.points
        offsets = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9
                            for p in points])
        q = np.array([[p.transforms[0].rotation.x, p.transforms[0].rotation.y,
                       p.transforms[0].rotation.z, p.transforms[0].rotation.w] for p in points])
        w = np.array([[p.velocities[0].angular.x, p.velocities[0].angular.y,
                       p.velocities[0].angular.z] for p in points])
        self.forecasts.append((s.sec * _NS + s.nanosec, offsets, q, w))

    def on_spin(self, msg: Any) -> None:
        s = msg.header.stamp
        offsets = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9
                            for p in msg.points])
        rates = np.array([p.velocities[0] for p in msg.points])
        self.spin.append((s.sec * _NS + s.nanosec, offsets, rates))

    def on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            if status.name != "attitude_predictor: spin rate" or status.level != b"\x01":
                continue
            values = {kv.key: kv.value for kv in status.values}
            try:  # when the spin rate is predicted to cross (s, the clock of the stamps)
                crossing = float(values.get("predicted_crossing_stamp", "nan"))
            except ValueError:
                crossing = math.nan
            s = msg.header.stamp
            self.warnings.append((s.sec + s.nanosec * 1e-9, crossing))


_START = 1.0  # s: simulation time of the first step
_ORIGIN = 3.0  # s: scenario t = 0 (a lead-in of measurements before the manoeuvre)
_MAX_LAG = 0.5  # s of simulation time the simulator may run ahead of the predictor


def run_nodes(scenario: Scenario, path: Path, *, variant: str, span: float, rtf: float,
               domain_id: int | None, horizons: Sequence[float], threshold: float,
               imu_rate: float,
               forecast_rate: float, simulator_parameters: dict[str, Any],
               predictor_parameters: dict[str, Any]) -> tuple[Recorder, float, str]:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.impl.logging_severity import LoggingSeverity
    from rclpy.logging import set_logger_level
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.utilities import try_shutdown
    from rosgraph_msgs.msg import Clock
    from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

    from attitude_predictor.ros.conversions import seconds_to_stamp
    from attitude_predictor.ros.predictor_node import ConfigurationError, PredictorNode
    from attitude_predictor.ros.simulator_node import ParameterError, SimulatorNode
    from attitude_predictor.ros.torque_profile_node import TorqueProfileNode

    end = _ORIGIN + span
    horizon = max(horizons)
    # Truth at >= 10 Hz on a grid holding the IMU's (forecast epochs) and the 0.1 s
    # forecast points: scoring matches stamps, no interpolation.
    truth_rate = imu_rate * math.ceil(10.0 / imu_rate - 1e-9)
    # Every forecast knows the manoeuvre plan: commands go out a horizon ahead of their stamp.
    command_lead = horizon + (_ORIGIN - _START)

    def params(values: dict[str, Any]) -> list[Parameter]:
        return [Parameter(k, value=v) for k, v in values.items()]

    ctx = Context()
    try:
        rclpy.init(context=ctx, domain_id=domain_id)
    except Exception as exc:  # rcl's errors have no Python type of their own
        raise DemoError(f"cannot start ROS: {exc}") from exc
    # The report says what happened and how fast: node logs only from WARN (the simulator
    # from ERROR: it is held back on purpose and would say it cannot keep up).
    for name, level in (("attitude_simulator", LoggingSeverity.ERROR),
                        ("torque_profile", LoggingSeverity.WARN),
                        ("attitude_predictor", LoggingSeverity.WARN)):
        set_logger_level(name, level)
    nodes: list[Node] = []
    executor = SingleThreadedExecutor(context=ctx)
    recorder_executor = SingleThreadedExecutor(context=ctx)
    sim_executor = SingleThreadedExecutor(context=ctx)
    stop = threading.Event()
    thread: threading.Thread | None = None
    try:
        try:
            sim = SimulatorNode(context=ctx, parameter_overrides=params(dict(
                inertia=list(scenario.inertia), initial_rates=list(scenario.initial_rates),
                initial_attitude=list(scenario.initial_attitude), publish_clock=True,
                real_time_factor=rtf, start_time=_START, imu_rate=imu_rate,
                truth_rate=truth_rate, clock_rate=truth_rate) | simulator_parameters))
            nodes.append(sim)
            nodes.append(TorqueProfileNode(context=ctx, parameter_overrides=params(dict(
                scenario=str(path.resolve()), variant=variant, start_time=_ORIGIN,
                lead_time=command_lead, use_sim_time=True))))
            predictor = PredictorNode(context=ctx, parameter_overrides=params(dict(
                inertia=list(scenario.inertia), spin_axis=scenario.spin_axis,
                initial_attitude=list(scenario.initial_attitude), use_sim_time=True,
                forecast_horizon=horizon, forecast_step=0.1, forecast_rate=forecast_rate,
                spin_rate_min=threshold, publish_rate=1.0, qos_depth=200,
                preview_horizons=[float(h) for h in horizons])
                | predictor_parameters))
            nodes.append(predictor)
        except (ParameterError, ConfigurationError, ValueError) as exc:
            raise DemoError(str(exc)) from exc
        rec = Recorder()
        listener = Node("demo_recorder", context=ctx)
        nodes.append(listener)
        listener.create_subscription(Odometry, "truth", rec.on_truth, 1000)
        listener.create_subscription(MultiDOFJointTrajectory, "/attitude_predictor/forecast",
                                     rec.on_forecast, 1000)
        listener.create_subscription(JointTrajectory, "/attitude_predictor/spin_rate_forecast",
                                     rec.on_spin, 1000)
        listener.create_subscription(DiagnosticArray, "/diagnostics", rec.on_diagnostics, 100)
        for h in horizons:
            listener.create_subscription(
                Odometry, f"/attitude_predictor/preview/horizon_{round(h * 1000.0)}ms",
                functools.partial(rec.on_preview, h), 1000)
        # The recorder spins in its own executor and thread: an executor takes one message
        # per subscription per wake-up, and the nodes' executor is busy.
        recorder_executor.add_node(listener)

        def spin_recorder() -> None:
            while not stop.is_set() and ctx.ok():
                recorder_executor.spin_once(timeout_sec=0.02)

        thread = threading.Thread(target=spin_recorder, name="demo_recorder", daemon=True)
        thread.start()
        for node in nodes[1:-1]:
            executor.add_node(node)
        # Upload the manoeuvre plan before the run: a /clock just before the start lets the
        # torque profile publish what is due and the predictor queue it before the first
        # measurement (the simulator is not spinning yet), so every forecast knows the plan.
        clock_pub = listener.create_publisher(Clock, "/clock", 10)
        before = _START - 0.5
        due = sum(1 for t, _ in scenario.torque_schedule
                  if _ORIGIN + t - command_lead <= before)
        wall0 = time.monotonic()
        while predictor.predictor.command_count < due:
            if time.monotonic() - wall0 > _WALL_LIMIT:
                raise DemoError("the predictor never received the torque plan", code=1)
            clock_pub.publish(Clock(clock=seconds_to_stamp(before)))
            executor.spin_once(timeout_sec=0.01)
        listener.destroy_publisher(clock_pub)
        # The simulator has its own executor so that it can be held back: it runs at
        # real_time_factor, but never more than _MAX_LAG s of simulation time ahead of the
        # predictor's last measurement (a slow machine lowers the speed, loses nothing).
        sim_executor.add_node(sim)
        wall0 = time.monotonic()
        while sim.sim_time < end:
            if time.monotonic() - wall0 > _WALL_LIMIT:
                raise DemoError(f"gave up after {_WALL_LIMIT:g} s of wall time at simulation "
                                f"time {sim.sim_time - _ORIGIN:.1f} s", code=1)
            epoch = predictor.predictor.epoch
            if sim.sim_time - (_START if epoch is None else epoch) <= _MAX_LAG:
                sim_executor.spin_once(timeout_sec=0.0)
            executor.spin_once(timeout_sec=0.002)
        wall = time.monotonic() - wall0
        cfg, noise = predictor.config, sim.settings
        setup = (f"predictor {cfg.method} (rate_order {cfg.rate_order}, attitude_order "
                 f"{cfg.attitude_order}); IMU {noise.imu_rate:g} Hz, gyro noise "
                 f"{noise.angular_velocity_stddev:g} rad/s, orientation noise "
                 + (f"{noise.orientation_stddev:g} rad" if noise.orientation_stddev >= 0
                    else "none (rates only)"))
        sim_executor.remove_node(sim)  # stop the simulation; deliver what is in flight
        last_truth = round((sim.sim_time - 1.0 / truth_rate) * _NS)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and not (rec.truth_ns and rec.truth_ns[-1] >= (
                last_truth)):
            executor.spin_once(timeout_sec=0.01)
        for _ in range(20):
            executor.spin_once(timeout_sec=0.01)
    finally:
        stop.set()
        if thread is not None:
            thread.join()
        executor.shutdown()
        sim_executor.shutdown()
        recorder_executor.shutdown()
        for node in nodes:
            node.destroy_node()
        try_shutdown(context=ctx)
    return rec, wall, setup


# --- command line (``attitude-predictor demo``) ------------------------------------------
