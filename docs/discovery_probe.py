"""How long a newly started process waits before an existing one sees its subscription.

Run with the ROS environment of the Makefile (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``,
a ``ROS_DOMAIN_ID`` of its own)::

    python docs/discovery_probe.py [STARTS]

This process (the existing peer) publishes ``sensor_msgs/Imu`` on ``imu``; it starts a
child process STARTS times (default 5) that creates one subscription on ``imu`` and
prints when, and reports how long after that its publisher counts the subscription.
With Fast DDS's defaults a newcomer may learn an existing participant only at that
participant's next periodic announcement (every 3 s): 0 to about 3 s. Give this process
a faster announcement (``FASTRTPS_DEFAULT_PROFILES_FILE`` with a ``leaseAnnouncement``)
and the child none (``CHILD_ENV='FASTRTPS_DEFAULT_PROFILES_FILE='``) to see which side
decides. README "The node at 1 kHz" has the figures.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time


def child() -> None:
    """The newcomer: one subscription, its creation time (wall clock) on stdout."""
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Imu

    rclpy.init()
    node = rclpy.create_node("discovery_probe_child")
    node.create_subscription(Imu, "imu", lambda _msg: None, qos_profile_sensor_data)
    print(f"{time.time():.6f}", flush=True)
    time.sleep(10.0)


def main(starts: int) -> None:
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Imu

    rclpy.init()
    node = rclpy.create_node("discovery_probe")
    publisher = node.create_publisher(Imu, "imu", qos_profile_sensor_data)
    time.sleep(1.0)
    env = dict(os.environ)
    for item in filter(None, os.environ.get("CHILD_ENV", "").split(",")):
        name, _, value = item.partition("=")
        if value:
            env[name] = value
        else:
            env.pop(name, None)
    for _ in range(starts):
        process = subprocess.Popen([sys.executable, __file__, "--child"], env=env,
                                   stdout=subprocess.PIPE, text=True)
        assert process.stdout is not None
        created = float(process.stdout.readline())
        while publisher.get_subscription_count() == 0:
            time.sleep(0.001)
        print(f"seen {time.time() - created:.3f} s after the child's subscription",
              flush=True)
        process.kill()
        process.wait()
        while publisher.get_subscription_count() != 0:  # its lease runs out
            time.sleep(0.05)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    if sys.argv[1:] == ["--child"]:
        child()
    else:
        main(int(sys.argv[1]) if len(sys.argv) > 1 else 5)
