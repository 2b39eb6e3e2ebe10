"""(d) predictor_node latency and start-up: a feeder process publishes Imu, the node answers.

Latency (:func:`node_latency`): a feeder in a separate process
(:mod:`attitude_predictor.bench.imu_feeder`) publishes ``sensor_msgs/Imu`` on ``imu`` at a
fixed rate (best effort, no orientation: each rectification also propagates the attitude
from the previous one), its header stamp the wall clock (``time.time_ns``) when it
publishes. The node (``attitude_predictor``, the defaults of ``config/predictor.yaml``:
error estimate on, 101-point forecasts at 10 Hz) spins in this process in the executor
its own ``main`` uses (:func:`attitude_predictor.ros.predictor_node.make_executor`), in a
thread. Its public ``latency_probe`` records, per message, the wall clock when the
predictor has the rectified state and when ``~/forecast`` has been handed to the
middleware: latency = that minus the stamp, i.e. from the feeder's publish time (the
transport included). Lost = published (the feeder's count) - rectified; the node's own
loss counters (sequence numbers, QoS events, stamp gaps) are reported too. The first
``warm_up_s`` are left out of the latency statistics (not of the losses).

Floor (:func:`transport_floor`): the same feeder, executor and process set-up with a
subscriber that only reads the header stamp: what any node's latency here stands on.

Start-up (:func:`node_startup`): the real ``predictor_node`` executable started with
``--params-file config/predictor.yaml``; from just before the process is started to the
first ``~/forecast`` received here after the first IMU message (published every 20 ms
from the moment the node's subscription is seen).
"""

from __future__ import annotations

import gc
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from attitude_predictor.bench import common

__all__ = ["node_latency", "node_startup", "transport_floor"]


def _percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def _summary(values_ms: list[float]) -> dict[str, float]:
    return {"p50_ms": _percentile(values_ms, 50), "p99_ms": _percentile(values_ms, 99),
            "max_ms": max(values_ms) if values_ms else float("nan"), "count": len(values_ms)}


def _ros_env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return env


class _Spin:
    """An executor as the node's own ``main`` makes it (``make_executor``, after
    ``configure_process``), spun in a thread of this process by ``spin_once`` loops (the
    thread that spins also stops spinning). :meth:`start` settles the heap as ``main``
    does, adds the node and spins; :meth:`close` stops the spin (an ``EventsExecutor``'s
    shutdown from another thread waits for its spin to end), shuts the executor down,
    destroys the node, shuts the context down and restores the switch interval and the
    heap. ``cpu_s``: the spinning thread's CPU time, once stopped."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context

        from attitude_predictor.ros.predictor_node import configure_process, make_executor

        self._switch = sys.getswitchinterval()
        configure_process()
        self.switch_interval = sys.getswitchinterval()
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = make_executor(self.context)
        self.node: Any = None
        self.cpu_s = float("nan")
        self._spinning = threading.Event()
        self._spinning.set()
        self._thread = threading.Thread(target=self._spin, daemon=True)

    def _spin(self) -> None:
        started = time.thread_time()
        while self._spinning.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)
        self.cpu_s = time.thread_time() - started

    def start(self, node: Any) -> None:
        from attitude_predictor.ros.predictor_node import settle_start_up_heap

        self.node = node
        settle_start_up_heap()  # as the node's main does once the node is built
        self.executor.add_node(node)
        self._thread.start()

    def close(self) -> None:
        from rclpy.utilities import try_shutdown

        self._spinning.clear()
        if self._thread.is_alive():
            self._thread.join(timeout=10.0)
        self.executor.shutdown()
        if self.node is not None:
            self.node.destroy_node()
        try_shutdown(context=self.context)
        sys.setswitchinterval(self._switch)
        gc.unfreeze()


def node_latency(*, rate_hz: float, duration_s: float, method: str = "perturbation",
                 case: common.Case = common.CASES[0], warm_up_s: float = 0.3,
                 parameters: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run the node for ``duration_s`` at ``rate_hz``; latency statistics (JSON-ready).
    ``parameters``: further node parameters (e.g. ``{"rectification": "filter"}``)."""
    from rclpy.parameter import Parameter  # ROS only here: the other sections run without

    from attitude_predictor.core.propagation import Propagator
    from attitude_predictor.ros.predictor_node import PredictorNode

    count = round(rate_hz * duration_s)
    period = 1.0 / rate_hz
    truth = Propagator(case.inertia).propagate(case.omega0, case.q0, case.torque,
                                               np.arange(count) * period)
    rectified: dict[int, int] = {}
    forecast: dict[int, int] = {}
    clock = time.time_ns

    def probe(event: str, stamp: int | None) -> None:
        if stamp is not None:
            (rectified if event == "rectified" else forecast)[stamp] = clock()

    spin = _Spin()
    with tempfile.TemporaryDirectory(prefix="attitude_predictor_bench_") as folder:
        rates = Path(folder) / "rates.npy"
        np.save(rates, np.asarray(truth.omega, dtype=np.float64))
        try:
            overrides = {"inertia": [float(v) for v in case.inertia], "method": method,
                         "initial_attitude": [float(v) for v in case.q0],
                         **(parameters or {})}
            node = PredictorNode(context=spin.context, parameter_overrides=[
                Parameter(name, value=value)  # type: ignore[no-untyped-call, unused-ignore]
                for name, value in overrides.items()])
            spin.node = node
            node.latency_probe = probe
            spin.start(node)
            cpu_start = time.process_time()
            wall_start = time.perf_counter()
            fed = _feed(rate_hz, rates, duration_s)
            deadline = time.monotonic() + 2.0  # let the last ones arrive
            while len(rectified) < fed["published"] and time.monotonic() < deadline:
                time.sleep(0.05)
            wall = time.perf_counter() - wall_start
            cpu_total = time.process_time() - cpu_start
            counters = node.predictor.counters()
        finally:
            spin.close()
    first = fed["first_stamp_ns"]
    kept = {s: t for s, t in rectified.items() if s - first >= warm_up_s * 1e9}
    rectify_ms = [(t - s) * 1e-6 for s, t in sorted(kept.items())]
    forecast_ms = [(t - s) * 1e-6 for s, t in sorted(forecast.items())
                   if s - first >= warm_up_s * 1e9]
    quarter = max(1, len(rectify_ms) // 4)
    growth = (statistics.median(rectify_ms[-quarter:]) - statistics.median(rectify_ms[:quarter])
              if rectify_ms else float("nan"))
    published = int(fed["published"])
    lost = published - len(rectified)
    return {
        "method": method,
        "imu_rate_hz": rate_hz,
        "executor": type(spin.executor).__name__,
        "published": published,
        "received": len(rectified),
        "lost": lost,
        "lost_counted_by_node": int(counters.lost),
        "lost_sequence": int(counters.lost_sequence),
        "lost_qos": int(counters.lost_qos),
        "lost_gaps": int(counters.lost_gaps),
        "rectify_latency": _summary(rectify_ms),
        "forecast_latency": _summary(forecast_ms),
        "feeder_late_p99_ms": float(fed["late_p99_ms"]),
        "process_cpu_us_per_message": cpu_total / max(published, 1) * 1e6,
        # CPU time of the executor thread (its whole spin: rectifications, forecasts,
        # states, the executor's own work) per published message
        "executor_thread_cpu_us_per_message": spin.cpu_s / max(published, 1) * 1e6,
        "forecasts_dropped": int(node.forecasts_dropped),
        "wall_s": wall,
        # last quarter's median latency minus the first quarter's: a backlog grows it
        "queue_growth_ms": growth,
        "queue_growth": bool(growth > 1.0 or lost > 0),
        "accepted_imu": int(counters.inputs["imu"].accepted),
        "forecasts": len(forecast),
        "qos_depth": int(node.config.qos_depth),
        "switch_interval_s": spin.switch_interval,
        "definition": "feeder publish time (the header stamp, wall clock, written by a "
                      "feeder in a separate process) to the rectified state / to ~/forecast "
                      "handed to the middleware; the node in its own main's executor",
    }


def _feed(rate_hz: float, rates: Path, duration_s: float) -> dict[str, Any]:
    """Run the feeder process on ``rates`` (a .npy of body rates) at ``rate_hz``; its
    JSON line (``published``, ``first_stamp_ns``, ``late_p99_ms``)."""
    feeder = subprocess.run(
        [sys.executable, "-m", "attitude_predictor.bench.imu_feeder",
         "--rate", repr(rate_hz), "--rates-file", str(rates)],
        env=_ros_env(), capture_output=True, text=True, timeout=duration_s + 120.0,
        check=False)
    if feeder.returncode != 0:
        raise RuntimeError(f"imu feeder failed ({feeder.returncode}): "
                           f"{feeder.stderr.strip()[-600:]}")
    fed: dict[str, Any] = json.loads(feeder.stdout.strip().splitlines()[-1])
    return fed


def transport_floor(*, rate_hz: float, duration_s: float, warm_up_s: float = 0.3,
                    qos_depth: int = 100) -> dict[str, Any]:
    """The same feeder and executor as :func:`node_latency` with a subscriber that does
    nothing: a raw, best-effort ``imu`` subscription (depth ``qos_depth``, as the node's)
    whose callback reads the header stamp and the wall clock. Its latency is what the
    middleware, the executor and this machine's scheduling cost before any node work:
    the floor under ``node_latency``'s figures (JSON-ready)."""
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu  # type: ignore[import-untyped, unused-ignore]

    from attitude_predictor.ros.codec import header_stamp_ns

    received: list[int] = []
    clock = time.time_ns

    def on_imu(message: Any) -> None:
        data = message[0] if isinstance(message, tuple) else message  # (EventsExecutor)
        stamp = header_stamp_ns(data)
        if stamp is not None:
            received.append(clock() - stamp)

    load = list(os.getloadavg())
    spin = _Spin()
    with tempfile.TemporaryDirectory(prefix="attitude_predictor_bench_") as folder:
        rates = Path(folder) / "rates.npy"
        np.save(rates, np.tile([[0.02, -0.01, 1.15]], (round(rate_hz * duration_s), 1)))
        try:
            node = spin.node = rclpy.create_node("bench_transport_floor", context=spin.context)
            qos = QoSProfile(  # type: ignore[no-untyped-call, unused-ignore]
                depth=qos_depth, history=HistoryPolicy.KEEP_LAST,
                reliability=ReliabilityPolicy.BEST_EFFORT)
            node.create_subscription(Imu, "imu", on_imu, qos, raw=True)
            spin.start(node)
            fed = _feed(rate_hz, rates, duration_s)
            deadline = time.monotonic() + 2.0
            while len(received) < fed["published"] and time.monotonic() < deadline:
                time.sleep(0.05)
        finally:
            spin.close()
    skip = round(warm_up_s * rate_hz)
    return {"imu_rate_hz": rate_hz, "executor": type(spin.executor).__name__,
            "published": int(fed["published"]), "received": len(received),
            "latency": _summary([v * 1e-6 for v in received[skip:]]),
            "feeder_late_p99_ms": float(fed["late_p99_ms"]),
            "load_average_start": load, "load_average_end": list(os.getloadavg()),
            "definition": "feeder publish time (header stamp, wall clock) to a raw "
                          "subscription's callback that only reads the stamp, in the "
                          "executor and process set-up of node_latency: the floor under "
                          "its latencies"}


def node_startup(*, timeout_s: float = 120.0) -> dict[str, Any]:
    """Start the real ``predictor_node``; seconds to its first forecast (JSON-ready)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data
    from rclpy.utilities import try_shutdown
    from sensor_msgs.msg import Imu  # type: ignore[import-untyped, unused-ignore]
    from trajectory_msgs.msg import MultiDOFJointTrajectory  # type: ignore[import-untyped, unused-ignore]

    executable = shutil.which("predictor_node") or str(Path(sys.prefix) / "bin" /
                                                      "predictor_node")
    params = Path(__file__).resolve().parents[2] / "config" / "predictor.yaml"
    cmd = [executable, "--ros-args"] + (["--params-file", str(params)] if params.is_file()
                                        else [])
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node("bench_startup_probe", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    received: list[float] = []
    first_imu: list[float] = []
    node.create_subscription(MultiDOFJointTrajectory, "/attitude_predictor/forecast",
                             lambda _msg: received.append(time.perf_counter()), 10)
    publisher = node.create_publisher(Imu, "imu", qos_profile_sensor_data)
    load = list(os.getloadavg())
    with tempfile.TemporaryFile() as sink:
        started = time.perf_counter()
        started_wall = time.time()
        proc = subprocess.Popen(cmd, env=_ros_env(), stdout=sink, stderr=subprocess.STDOUT)
        try:
            next_publish = 0.0
            while not received:
                if proc.poll() is not None or time.perf_counter() - started > timeout_s:
                    sink.seek(0)
                    raise RuntimeError("predictor_node gave no forecast "
                                       f"(exit {proc.poll()}): {sink.read()[-600:]!r}")
                now = time.perf_counter()
                if publisher.get_subscription_count() > 0 and now >= next_publish:
                    msg = Imu()
                    stamp = time.time_ns()
                    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10**9)
                    msg.header.frame_id = "base_link"
                    msg.angular_velocity.z = 1.15
                    msg.orientation_covariance[0] = -1.0
                    publisher.publish(msg)
                    if not first_imu:
                        first_imu.append(now)
                    next_publish = now + 0.02
                executor.spin_once(timeout_sec=0.005)
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            executor.shutdown()
            node.destroy_node()  # type: ignore[no-untyped-call, unused-ignore]
            try_shutdown(context=context)
        sink.seek(0)
        log = sink.read().decode(errors="replace")
    ready = re.search(r"\[INFO\] \[(\d+\.\d+)\] \[[^]]*\]: ready: ", log)
    return {"startup_s": received[0] - started,
            # the node's own "ready" log line (its wall-clock stamp) after the start: the
            # rest of startup_s is the middleware's discovery and the first forecast
            "node_ready_s": float(ready.group(1)) - started_wall if ready else None,
            "first_imu_after_start_s": first_imu[0] - started if first_imu else None,
            "first_forecast_after_first_imu_s": received[0] - first_imu[0]
            if first_imu else None,
            "executable": executable, "load_average": load,
            "definition": "process start (Popen) to the first ~/forecast received after "
                          "the first IMU message (Imu every 20 ms once the node subscribed),"
                          " --params-file config/predictor.yaml, warm compile cache"}
