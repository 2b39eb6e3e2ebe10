"""Session-wide test environment.

Keeps any ROS 2 traffic created by tests on this host and on a dedicated domain.
Imports nothing from ROS: rclpy reads these variables when it is initialised.
"""

import os
import sys
import tempfile

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", os.environ.get("TEST_DOMAIN_ID", "57"))
os.environ.setdefault(
    "ROS_LOG_DIR", os.path.join(tempfile.gettempdir(), "attitude_predictor_ros_log")
)
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
# The ROS wheels install their ament index into the venv prefix.
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
