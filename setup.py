"""Build script for the attitude_predictor ROS 2 (ament_python) package."""

import os

from setuptools import find_packages, setup

PACKAGE_NAME = "attitude_predictor"


def config_data_files(root: str = "config") -> list[tuple[str, list[str]]]:
    """Install every file under ``config/`` (recursively) to share/<pkg>/config/..."""
    entries: list[tuple[str, list[str]]] = []
    here = os.path.dirname(os.path.abspath(__file__))
    for dirpath, dirnames, filenames in os.walk(os.path.join(here, root)):
        dirnames.sort()
        rel_dir = os.path.relpath(dirpath, here)
        files = [os.path.join(rel_dir, name) for name in sorted(filenames)]
        if files:
            entries.append((os.path.join("share", PACKAGE_NAME, rel_dir), files))
    return entries


setup(
    name=PACKAGE_NAME,
    version="0.1.0",
    packages=find_packages(exclude=["test*"]),
    package_data={PACKAGE_NAME: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE_NAME]),
        ("share/" + PACKAGE_NAME, ["package.xml"]),
        *config_data_files(),
    ],
    # every third-party import (test/test_package_metadata.py checks it); the ROS ones
    # by their package names (the ROS 2 wheels install distributions of these names)
    install_requires=[
        "numpy", "scipy", "pyyaml", "numba", "rosbags", "distributed",
        "matplotlib", "ruamel.yaml", "rclpy", "rcl_interfaces", "builtin_interfaces",
        "ament_index_python", "geometry_msgs", "sensor_msgs", "nav_msgs", "trajectory_msgs",
        "diagnostic_msgs", "rosgraph_msgs",
    ],
    python_requires=">=3.11",
    zip_safe=True,
    maintainer="attitude_predictor maintainers",
    maintainer_email="maintainer@example.com",
    description="On-line attitude prediction (van der Ha 1985 perturbation solution) for ROS 2",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "attitude-predictor = attitude_predictor.cli:main",
            "predictor_node = attitude_predictor.ros.predictor_node:main",
            "simulator_node = attitude_predictor.ros.simulator_node:main",
            "torque_profile_node = attitude_predictor.ros.torque_profile_node:main",
        ],
    },
)
