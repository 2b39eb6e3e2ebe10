"""(d) predictor_node latency, in process: IMU in, rectified state and forecast out.

A feeder thread publishes ``sensor_msgs/Imu`` on ``imu`` at a fixed rate (stamps on the
schedule, published when the wall clock reaches them: no orientation, so each
rectification also propagates the attitude from the previous one), the node
(``attitude_predictor``, default forecast: 101 points at ``forecast_rate`` 10 Hz) spins
in a single-threaded executor in another thread. Probes on the node record, per
message, the time the callback starts (receipt), the time the predictor has the
rectified state, and the time ``~/forecast`` has been handed to the middleware, plus
the callback's CPU time. The first ``warm_up_s`` are left out of the statistics.
"""

from __future__ import annotations

import statistics
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from attitude_predictor.bench import common

__all__ = ["node_latency"]

_NS = 1e-9


@dataclass
class _Record:
    stamp_ns: int
    published: int  # perf_counter_ns when the feeder published it
    receipt: int = 0
    rectified: int = 0
    forecast: int = 0  # 0: no forecast for this message
    build: int = 0  # ns spent building the forecast messages
    done: int = 0
    cpu: int = 0  # thread CPU ns of the callback


@dataclass
class _Probe:
    published: dict[int, int] = field(default_factory=dict)
    records: list[_Record] = field(default_factory=list)
    current: _Record | None = None


def _percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def _summary(values_ms: list[float]) -> dict[str, float]:
    return {"p50_ms": _percentile(values_ms, 50), "p99_ms": _percentile(values_ms, 99),
            "max_ms": max(values_ms) if values_ms else float("nan"), "count": len(values_ms)}


def node_latency(*, rate_hz: float, duration_s: float, method: str = "perturbation",
                 case: common.Case = common.CASES[0], warm_up_s: float = 0.3,
                 parameters: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run the node for ``duration_s`` at ``rate_hz``; latency statistics (JSON-ready).
    ``parameters``: further node parameters (e.g. ``{"rectification": "filter"}``)."""
    import rclpy  # ROS only here: the other sections run without it
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.utilities import try_shutdown
    from sensor_msgs.msg import Imu  # type: ignore[import-untyped, unused-ignore]

    from attitude_predictor.core.propagation import Propagator
    from attitude_predictor.ros.predictor_node import PredictorNode

    probe = _Probe()

    class TimedNode(PredictorNode):
        """The node with probes around its IMU callback, rectification and publishing."""

        def __init__(self, **kwargs: Any) -> None:
            super().__init__(**kwargs)
            predictor, forecast_pub = self.predictor, self._forecast_pub
            add_imu, publish = predictor.add_imu, forecast_pub.publish
            build = self._messages.build

            def timed_add_imu(measurement: Any, **kw: Any) -> Any:
                outcome = add_imu(measurement, **kw)
                if probe.current is not None:
                    probe.current.rectified = time.perf_counter_ns()
                return outcome

            def timed_publish(msg: Any) -> None:
                publish(msg)
                if probe.current is not None:
                    probe.current.forecast = time.perf_counter_ns()

            def timed_build(forecast: Any) -> Any:
                start = time.perf_counter_ns()
                messages = build(forecast)
                if probe.current is not None:
                    probe.current.build = time.perf_counter_ns() - start
                return messages

            predictor.add_imu = timed_add_imu  # type: ignore[method-assign]
            forecast_pub.publish = timed_publish  # type: ignore[method-assign]
            self._messages.build = timed_build  # type: ignore[method-assign]

        def _on_imu(self, msg: Any) -> None:
            receipt, cpu = time.perf_counter_ns(), time.thread_time_ns()
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            record = _Record(stamp_ns=stamp, published=probe.published.get(stamp, 0),
                             receipt=receipt)
            probe.current = record
            super()._on_imu(msg)
            probe.current = None
            record.done = time.perf_counter_ns()
            record.cpu = time.thread_time_ns() - cpu
            probe.records.append(record)

    count = round(rate_hz * duration_s)
    period = 1.0 / rate_hz
    truth = Propagator(case.inertia).propagate(case.omega0, case.q0, case.torque,
                                               np.arange(count) * period)
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    nodes: list[Any] = []
    try:
        overrides = {"inertia": [float(v) for v in case.inertia], "method": method,
                     "initial_attitude": [float(v) for v in case.q0], **(parameters or {})}
        node = TimedNode(context=context, parameter_overrides=[
            Parameter(name, value=value)  # type: ignore[no-untyped-call, unused-ignore]
            for name, value in overrides.items()])
        feeder = rclpy.create_node("bench_imu_feeder", context=context)
        nodes = [node, feeder]
        qos = QoSProfile(  # type: ignore[no-untyped-call, unused-ignore]
            depth=10, history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.BEST_EFFORT)
        publisher = feeder.create_publisher(Imu, "imu", qos)
        executor.add_node(node)
        spinner.start()
        deadline = time.monotonic() + 5.0  # wait for discovery
        while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        cpu_start = time.process_time()
        wall_start = time.perf_counter()
        epoch = node.get_clock().now().nanoseconds
        msg = Imu()
        msg.orientation_covariance[0] = -1.0  # no orientation: rates only
        for k in range(count):
            due = wall_start + k * period
            pause = due - time.perf_counter()
            if pause > 0.0:
                time.sleep(pause)
            stamp = epoch + round(k * period * 1e9)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            wx, wy, wz = truth.omega[k].tolist()
            msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = wx, wy, wz
            probe.published[stamp] = time.perf_counter_ns()
            publisher.publish(msg)
        time.sleep(0.2)  # let the last ones arrive
        wall = time.perf_counter() - wall_start
        cpu_total = time.process_time() - cpu_start
        counters = node.predictor.counters()
    finally:
        executor.shutdown()
        if spinner.is_alive():
            spinner.join(timeout=5.0)
        for each in nodes:
            each.destroy_node()
        try_shutdown(context=context)
    return _statistics(probe, count=count, rate_hz=rate_hz, method=method, wall_s=wall,
                       cpu_s=cpu_total, warm_up_s=warm_up_s, counters=counters)


def _statistics(probe: _Probe, *, count: int, rate_hz: float, method: str, wall_s: float,
                cpu_s: float, warm_up_s: float, counters: Any) -> dict[str, Any]:
    records = probe.records
    first_stamp = min((r.stamp_ns for r in records), default=0)
    kept = [r for r in records if r.stamp_ns - first_stamp >= warm_up_s * 1e9]
    rectify = [(r.rectified - r.receipt) * 1e-6 for r in kept if r.rectified]
    forecast = [(r.forecast - r.receipt) * 1e-6 for r in kept if r.forecast]
    build = [r.build * 1e-6 for r in kept if r.forecast]
    transport = [(r.receipt - r.published) * 1e-6 for r in kept if r.published]
    cpu = [r.cpu * 1e-3 for r in kept]
    quarter = max(1, len(transport) // 4)
    growth = (statistics.median(transport[-quarter:]) - statistics.median(transport[:quarter])
              if transport else float("nan"))
    return {
        "method": method,
        "imu_rate_hz": rate_hz,
        "published": count,
        "received": len(records),
        "lost": count - len(records),
        "rectify_latency": _summary(rectify),
        "forecast_latency": _summary(forecast),
        "forecast_message_build": _summary(build),
        "publish_to_receipt": _summary(transport),
        "callback_cpu_us_mean": statistics.fmean(cpu) if cpu else float("nan"),
        "callback_cpu_us_p99": _percentile(cpu, 99),
        "process_cpu_us_per_message": cpu_s / max(count, 1) * 1e6,
        "wall_s": wall_s,
        # last quarter's median transport latency minus the first quarter's: a backlog grows it
        "queue_growth_ms": growth,
        "queue_growth": bool(growth > 1.0 or count - len(records) > 0),
        "accepted_imu": int(counters.inputs["imu"].accepted),
        "forecasts": sum(1 for r in records if r.forecast),
    }
