# rclpy and the message packages are untyped:
# mypy: disable-error-code="no-untyped-call, import-untyped"
"""Load (slow, ``pytest -m slow``): a 10 kHz IMU burst for 10 s into a running predictor_node.

Three processes, LOCALHOST discovery, this test's domain id: ``predictor_node`` on sim
time with its defaults (qos_depth 100, forecast_rate 10 Hz); a publisher process sending
100,000 ``imu`` messages stamped 0.1 ms apart, paced to 10 kHz of wall time (it reports
the rate it reached), with ``/clock`` following the stamps every 100 messages; and this
test, which records the node's forecasts and diagnostics and samples its RSS.

Checked, with the figures printed (``-s``):

* the node is up throughout and exits 0 on SIGINT;
* memory is bounded: RSS growth over the burst < RSS_GROWTH_BOUND_MB (see there);
* losses are counted: every message sent either reached the node or is counted in
  ``lost`` (here by the publication sequence numbers, exact with one publisher; the
  stamp gaps and QoS events are reported alongside: the stamp gaps undercount when the
  node never takes two consecutive messages, the QoS events miss queue overwrites);
* forecasts are throttled by ``forecast_rate`` (at most 10 per second of stamps) and do
  not fall behind: the lag between the newest IMU stamp sent and the epoch of each
  forecast as it arrives stays bounded (p99 < LAG_BOUND_S), the last forecast is from
  the last stamps;
* the diagnostics: at most one per period of sim time through the burst (+1), and
  after it;
* nothing published holds a non-finite number.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rosutil
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import MultiDOFJointTrajectory

from attitude_predictor.core import online as pr
from attitude_predictor.ros.conversions import (
    PREDICTION_STATUS,
    seconds_to_stamp,
    stamp_to_seconds,
)

RATE_HZ = 10_000
DURATION_S = 10.0
MESSAGES = int(RATE_HZ * DURATION_S)
T0 = 100.0  # sim time of the first stamp
FORECAST_RATE = 10.0  # the node's default
# The node keeps at most history_limit (1000) rectifications of ~0.3 kB, max_commands
# (none here) and a qos_depth (100) queue; 100,000 messages kept would cost > 50 MB
# (an Imu message object alone is ~0.5 kB in Python). Growth above 30 MB is a leak.
RSS_GROWTH_BOUND_MB = 30.0
# A forecast is throttled to 10 Hz of stamps; one that falls behind would lag by ever
# more. Bounded lag: its epoch is within a few forecast periods of the newest stamp
# sent when it arrives (measured ~0.01-0.05 s at p99 on 2 shared cores).
LAG_BOUND_S = 0.5
# The diagnostics timer (the default 1 s of sim time) is called at most once per period
# through the burst (without the node's PeriodicTimer, rclpy's EventsExecutor called it
# several times at one clock time and then not again for 6.2 s of the 10) and goes on
# after it. How late its calls come under this tenfold overload is the machine's: that
# executor serves its events in order, one per Imu message received, so the clock and
# the timers wait behind the queued measurements (gaps measured 1.0-2.05 s at a quick
# moment of this VM, up to 9.99 s at a slow one, with and without the jobs in steps).
DIAGNOSTICS_PERIOD_S = 1.0

PUBLISHER = r'''
import json, sys, time
import rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

count, period, t0 = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
rclpy.init()
node = Node("load_publisher")
pub = node.create_publisher(Imu, "imu", QoSProfile(
    depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT))
clock = node.create_publisher(Clock, "/clock", 10)
deadline = time.monotonic() + 60.0
while pub.get_subscription_count() == 0 or clock.get_subscription_count() == 0:
    if time.monotonic() > deadline:
        sys.exit("no subscribers")
    time.sleep(0.05)
c = Clock()
t0_ns, step_ns = round(t0 * 1e9), round(period * 1e9)
c.clock.sec, c.clock.nanosec = divmod(t0_ns, 1_000_000_000)
clock.publish(c)
time.sleep(1.0)
msg = Imu()
msg.header.frame_id = "base_link"
msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = 0.01, -0.02, 1.15
msg.orientation.w = 1.0
msg.orientation_covariance[0] = -1.0
msg.linear_acceleration_covariance[0] = -1.0
stamp = msg.header.stamp
log = []
start = time.monotonic()
wall0 = time.time()
for k in range(count):
    if k % 10 == 0:  # pace to `period` of wall time (in steps of 10 messages)
        ahead = start + k * period - time.monotonic()
        if ahead > 0:
            time.sleep(ahead)
    stamp.sec, stamp.nanosec = divmod(t0_ns + k * step_ns, 1_000_000_000)
    pub.publish(msg)
    if k % 100 == 0:
        c.clock.sec, c.clock.nanosec = stamp.sec, stamp.nanosec
        clock.publish(c)
        log.append((time.time(), (t0_ns + k * step_ns) * 1e-9))
elapsed = time.monotonic() - start
log.append((time.time(), (t0_ns + (count - 1) * step_ns) * 1e-9))
print(json.dumps({"sent": count, "wall_s": elapsed, "wall0": wall0, "log": log}))
node.destroy_node()
rclpy.try_shutdown()
'''


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise AssertionError("no VmRSS")


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_a_10_khz_imu_burst(context: Context, tmp_path: Path) -> None:
    script = tmp_path / "publisher.py"
    script.write_text(PUBLISHER)
    node_proc = subprocess.Popen(
        [sys.executable, "-m", "attitude_predictor.ros.predictor_node", "--ros-args",
         "-p", "use_sim_time:=true", "-p", "spin_axis:=z",
         "-p", "stale_warn_after:=5.0", "-p", "stale_error_after:=10.0"],
        env=rosutil.process_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    tester = Node("load_probe", context=context)
    forecasts: list[tuple[float, float, bool]] = []  # (arrival wall time, epoch, finite)
    diagnostics: list[DiagnosticArray] = []

    def on_forecast(m: MultiDOFJointTrajectory) -> None:
        numbers = [v for p in m.points for v in (
            p.transforms[0].rotation.x, p.transforms[0].rotation.y,
            p.transforms[0].rotation.z, p.transforms[0].rotation.w,
            p.velocities[0].angular.x, p.velocities[0].angular.y, p.velocities[0].angular.z,
            p.accelerations[0].angular.x, p.accelerations[0].angular.y,
            p.accelerations[0].angular.z)]
        forecasts.append((time.time(), stamp_to_seconds(m.header.stamp),
                          bool(np.all(np.isfinite(numbers)))))

    tester.create_subscription(MultiDOFJointTrajectory, "attitude_predictor/forecast",
                               on_forecast, 100)
    tester.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 100)
    clock_pub = tester.create_publisher(Clock, "/clock", 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(tester)

    def spin_for(seconds: float) -> None:
        rosutil.spin_for(executor, seconds)

    publisher: subprocess.Popen[str] | None = None
    try:
        deadline = time.monotonic() + 60.0
        while (tester.count_publishers("/diagnostics") == 0
               or clock_pub.get_subscription_count() == 0):
            assert time.monotonic() < deadline, "the node did not come up"
            spin_for(0.1)
        spin_for(1.0)  # warm-up done (the node compiles its series before subscribing)
        rss_before = _rss_mb(node_proc.pid)
        publisher = subprocess.Popen(
            [sys.executable, str(script), str(MESSAGES), str(1.0 / RATE_HZ), str(T0)],
            env=rosutil.process_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        rss: list[float] = []
        while publisher.poll() is None:
            spin_for(0.5)
            rss.append(_rss_mb(node_proc.pid))
            assert node_proc.poll() is None, "the node died under load"
        out, err = publisher.communicate()
        assert publisher.returncode == 0, err
        report = json.loads(out)
        spin_for(1.0)  # the last forecasts in flight
        last_stamp = T0 + (MESSAGES - 1) / RATE_HZ
        # advance the clock past a diagnostics tick and read the counters
        end_clock = math.ceil(last_stamp) + 1.01
        statuses = None
        deadline = time.monotonic() + 30.0
        while statuses is None:
            clock_pub.publish(Clock(clock=seconds_to_stamp(end_clock)))
            spin_for(0.2)
            for m in reversed(diagnostics):
                if stamp_to_seconds(m.header.stamp) >= end_clock - 1e-9:
                    statuses = {s.name: s for s in m.status}
                    break
            assert time.monotonic() < deadline, "no diagnostics after the burst"
        rss_after = _rss_mb(node_proc.pid)
        assert node_proc.poll() is None
    finally:
        if publisher is not None and publisher.poll() is None:
            publisher.kill()
            publisher.communicate()
        executor.shutdown()
        tester.destroy_node()
        node_err = rosutil.stop(node_proc, timeout=30)
    assert node_proc.returncode == 0, node_err
    assert "Traceback" not in node_err, node_err

    v = {kv.key: kv.value for kv in statuses[PREDICTION_STATUS].values}
    sent = report["sent"]
    received = int(v["accepted"]) + sum(int(v[f"rejected.{r}"]) for r in pr.REASONS)
    lost, gaps, qos = int(v["lost"]), int(v["lost.gaps"]), int(v["lost.qos"])
    by_sequence = int(v["lost.sequence"])
    achieved = sent / report["wall_s"]

    # lag: newest stamp published when the forecast arrived, minus the forecast's epoch
    log = np.array(report["log"])  # (wall time, stamp) every 100 messages
    burst = [(w, e) for w, e, _ in forecasts if e >= T0]
    lags = np.array([np.interp(w, log[:, 0], log[:, 1]) - e for w, e in burst])
    p50, p99 = np.percentile(lags, [50, 99]) if lags.size else (math.nan, math.nan)
    epochs = np.array([e for _, e in burst])
    print(f"\nload: sent {sent} imu messages in {report['wall_s']:.2f} s "
          f"({achieved:.0f} Hz achieved, {RATE_HZ} Hz asked), received {received} "
          f"(accepted {v['accepted']}), lost {lost} (sequence {by_sequence}, "
          f"gaps {gaps}, qos {qos}), dropouts {v['dropouts']}, "
          f"unaccounted {sent - received - lost}; "
          f"forecasts {len(burst)}, lag p50 {p50 * 1e3:.1f} ms p99 {p99 * 1e3:.1f} ms "
          f"max {np.max(lags) * 1e3:.1f} ms; RSS before {rss_before:.1f} MB, "
          f"peak {max(rss):.1f} MB, after {rss_after:.1f} MB")

    assert sent == MESSAGES and received > 0
    # every message sent either arrived or is counted lost: the sequence numbers count
    # what the queue overwrote between two messages taken; only messages before the
    # first or after the last one taken cannot show (a queue's worth at most)
    depth = pr.PredictorConfig().qos_depth
    assert 0 <= sent - received - by_sequence <= depth, (sent, received, by_sequence)
    assert lost == max(gaps, qos, by_sequence) == by_sequence
    assert 0 < gaps <= by_sequence and int(v["dropouts"]) == 0
    assert max(rss_after, *rss) - rss_before < RSS_GROWTH_BOUND_MB
    # throttled by forecast_rate on stamps: at most one per 0.1 s of stamps (+1 for the
    # first), and not falling behind
    span = epochs.max() - epochs.min()
    assert len(burst) <= span * FORECAST_RATE + 2
    assert np.all(np.diff(epochs) >= 1.0 / FORECAST_RATE * (1.0 - 1e-6))
    assert len(burst) >= 0.8 * DURATION_S * FORECAST_RATE
    assert p99 < LAG_BOUND_S
    assert epochs.max() > last_stamp - 2.0 / FORECAST_RATE
    assert all(finite for _, _, finite in forecasts)
    ticks = np.array([t for t in (stamp_to_seconds(m.header.stamp) for m in diagnostics)
                      if T0 <= t <= last_stamp])
    print(f"diagnostics in the burst at {np.round(ticks, 2).tolist()} s")
    assert ticks.size >= 1
    assert ticks.size <= (ticks[-1] - ticks[0]) / DIAGNOSTICS_PERIOD_S + 2
