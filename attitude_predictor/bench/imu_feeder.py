"""The node benchmark's IMU feeder, a separate process: ``python -m
attitude_predictor.bench.imu_feeder --rate HZ --rates-file RATES.npy``.

Waits for the ``imu`` subscription, then publishes one ``sensor_msgs/Imu`` per row of
the rates file (body rates, rad/s) on the schedule ``rate`` (best effort, depth 10, no
orientation), each stamped with the wall clock (``time.time_ns``) just before it is
published. Prints one JSON line: ``published``, ``first_stamp_ns``, ``late_p99_ms`` (how
late against the schedule the feeder itself was).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="imu_feeder")
    parser.add_argument("--rate", type=float, required=True, help="Hz")
    parser.add_argument("--rates-file", required=True, help=".npy of (n, 3) body rates")
    parser.add_argument("--wait", type=float, default=30.0, help="s to wait for the node")
    args = parser.parse_args(argv)
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.utilities import try_shutdown
    from sensor_msgs.msg import Imu  # type: ignore[import-untyped, unused-ignore]

    rates = np.load(args.rates_file).tolist()
    rclpy.init()
    node = rclpy.create_node("bench_imu_feeder")
    qos = QoSProfile(  # type: ignore[no-untyped-call, unused-ignore]
        depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT)
    publisher = node.create_publisher(Imu, "imu", qos)
    deadline = time.monotonic() + args.wait
    while publisher.get_subscription_count() == 0:
        if time.monotonic() > deadline:
            print("imu_feeder: no subscription on imu", file=sys.stderr)
            return 1
        time.sleep(0.01)
    time.sleep(0.3)  # discovery completes both ways
    msg = Imu()
    msg.header.frame_id = "base_link"
    msg.orientation_covariance[0] = -1.0  # no orientation: rates only
    period = 1.0 / args.rate
    late: list[float] = []
    first = 0
    start = time.perf_counter()
    for k, (wx, wy, wz) in enumerate(rates):
        due = start + k * period
        pause = due - time.perf_counter()
        if pause > 0.0:
            time.sleep(pause)
        w = msg.angular_velocity
        w.x, w.y, w.z = wx, wy, wz
        stamp = time.time_ns()
        late.append(time.perf_counter() - due)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        publisher.publish(msg)
        if k == 0:
            first = stamp
    print(json.dumps({"published": len(rates), "first_stamp_ns": first,
                      "late_p99_ms": float(np.percentile(late, 99)) * 1e3 if late else 0.0}))
    node.destroy_node()  # type: ignore[no-untyped-call, unused-ignore]
    try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
