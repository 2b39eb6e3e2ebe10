"""Build script for the attitude_predictor ROS 2 (ament_python) package."""

import os
import subprocess
import sys

from setuptools import find_packages, setup
from setuptools.command.install import install

PACKAGE_NAME = "attitude_predictor"


class InstallWithCompileCache(install):
    """install, then build the numba compile cache of the installed copy (numba keys it
    on the source path and mtime: the checkout's cache does not serve it). A failure
    only means the first node start compiles; ATTITUDE_PREDICTOR_NO_COMPILE_CACHE=1
    skips it."""

    def run(self) -> None:
        super().run()
        if os.environ.get("ATTITUDE_PREDICTOR_NO_COMPILE_CACHE") == "1":
            return
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            [self.install_lib, os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
        result = subprocess.run([sys.executable, "-m", PACKAGE_NAME + ".compile_cache"],
                                env=env, cwd=self.install_lib, check=False)
        if result.returncode != 0:
            print("attitude_predictor: compile cache not built (the first start compiles)",
                  file=sys.stderr)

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
    cmdclass={"install": InstallWithCompileCache},
    entry_points={
        "console_scripts": [
            "attitude-predictor = attitude_predictor.cli:main",
            "predictor_node = attitude_predictor.ros.predictor_node:main",
            "simulator_node = attitude_predictor.ros.simulator_node:main",
            "torque_profile_node = attitude_predictor.ros.torque_profile_node:main",
        ],
    },
)
