"""``ros2 run`` compatibility: colcon-build the package into a temporary workspace and
start ``predictor_node`` from the install the way ``ros2 run`` does.

``ros2 run PKG EXE`` looks the package prefix up in the ament index
(``ament_index_python.get_package_prefix``) and executes ``<prefix>/lib/<PKG>/<EXE>``
in the environment a sourced workspace gives (``AMENT_PREFIX_PATH``, ``PYTHONPATH``).
There is no ``ros2`` CLI here, so the test does exactly that by hand.
"""

from __future__ import annotations

import filecmp
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_prefix, get_package_share_directory
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import Imu
from trajectory_msgs.msg import MultiDOFJointTrajectory

from attitude_predictor.ros.conversions import seconds_to_stamp

REPO = Path(__file__).resolve().parents[2]
PACKAGE = "attitude_predictor"
EXECUTABLES = ("predictor_node", "simulator_node", "torque_profile_node")
VENV = Path(sys.prefix)
# s of wall time before a wait gives up (a safety limit, not a timing assertion: the
# waits end on a condition). The colcon build leaves a compile cache for the installed
# copy (a start loads it in seconds); the limit still covers a stale cache's full compile
# (95 s measured on a loaded 2-core machine) with margin.
WAIT = 300.0
# The build compiles every kernel for the installed copy from scratch (numba keys its
# cache on the source path): 280-330 s measured on this 2-core machine, idle. The
# suite's default per-test limit (300 s) would cut the module fixture's build; the
# build's own limit is 900 s (a safety limit: the build ends on its own).
pytestmark = pytest.mark.timeout(1200)


@pytest.fixture(scope="module")
def install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``colcon build`` of this checkout into a fresh workspace; returns its install base."""
    ws = tmp_path_factory.mktemp("colcon_ws")
    colcon = VENV / "bin" / "colcon"
    assert colcon.exists(), f"colcon not installed in {VENV} (make venv)"
    env = dict(os.environ, PATH=f"{VENV / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}",
               AMENT_PREFIX_PATH=str(VENV), PYTHONDONTWRITEBYTECODE="1")
    cmd = [str(colcon), "--log-base", str(ws / "log"), "build", "--base-paths", str(REPO),
           "--build-base", str(ws / "build"), "--install-base", str(ws / "install")]
    proc = subprocess.run(cmd, cwd=ws, env=env, capture_output=True, text=True, timeout=900,
                          check=False)
    assert proc.returncode == 0, f"colcon build failed:\n{proc.stdout[-4000:]}\n" \
                                 f"{proc.stderr[-4000:]}"
    return ws / "install"


@pytest.fixture
def sourced(install: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    """The environment of a sourced workspace: this install overlaying the venv."""
    prefix = install / PACKAGE
    site = sorted(prefix.glob("lib/python3*/site-packages"))
    assert site, f"no site-packages under {prefix / 'lib'}"
    env = dict(os.environ)
    env.update(AMENT_PREFIX_PATH=f"{prefix}{os.pathsep}{VENV}",
               PYTHONPATH=os.pathsep.join([str(site[0]), env.get("PYTHONPATH", "")]).rstrip(
                   os.pathsep),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_DOMAIN_ID=os.environ["ROS_DOMAIN_ID"])
    monkeypatch.setenv("AMENT_PREFIX_PATH", env["AMENT_PREFIX_PATH"])
    return env


@pytest.mark.parametrize("executable", EXECUTABLES)
def test_executables_are_installed_where_ros2_run_looks(install: Path,
                                                        executable: str) -> None:
    path = install / PACKAGE / "lib" / PACKAGE / executable
    assert path.is_file() and os.access(path, os.X_OK)
    assert path.read_text(encoding="utf-8").startswith("#!")  # a script ros2 run can exec


def test_ament_index_finds_the_install(install: Path, sourced: dict[str, str]) -> None:
    marker = install / PACKAGE / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE
    assert marker.is_file()
    assert Path(get_package_prefix(PACKAGE)) == install / PACKAGE
    assert Path(get_package_share_directory(PACKAGE)) == install / PACKAGE / "share" / PACKAGE
    assert (install / PACKAGE / "share" / PACKAGE / "package.xml").is_file()


def test_config_is_installed(install: Path) -> None:
    share = install / PACKAGE / "share" / PACKAGE / "config"
    sources = sorted(p.relative_to(REPO / "config") for p in (REPO / "config").rglob("*.yaml"))
    for required in ("simulator.yaml", "torque_profile.yaml", "scenarios/geos1_manoeuvre.yaml",
                     "scenarios/hipparcos_init.yaml"):
        assert Path(required) in sources
    if (REPO / "config" / "predictor.yaml").exists():
        assert Path("predictor.yaml") in sources
    for rel in sources:
        assert (share / rel).is_file(), f"config/{rel} not installed"
        assert filecmp.cmp(REPO / "config" / rel, share / rel, shallow=False)


def test_the_install_is_what_runs(sourced: dict[str, str], install: Path) -> None:
    # from a directory outside the checkout (python -c puts the working directory first)
    proc = subprocess.run([sys.executable, "-c", f"import {PACKAGE}; print({PACKAGE}.__file__)"],
                          env=sourced, cwd=install, capture_output=True, text=True, timeout=60,
                          check=True)
    assert Path(proc.stdout.strip()).is_relative_to(install / PACKAGE)


def test_predictor_node_started_like_ros2_run_publishes_a_forecast(
        sourced: dict[str, str], context: Context, tmp_path: Path) -> None:
    prefix = Path(get_package_prefix(PACKAGE))
    executable = prefix / "lib" / PACKAGE / "predictor_node"
    params = Path(get_package_share_directory(PACKAGE)) / "config" / "predictor.yaml"
    cmd = [str(executable), "--ros-args", "--params-file", str(params)]
    log = tmp_path / "predictor_node.log"  # a file, not a pipe: a full pipe would block it
    with log.open("w") as sink:
        proc = subprocess.Popen(cmd, env=sourced, cwd=prefix, stdout=sink,
                                stderr=subprocess.STDOUT, text=True)
    node = Node("ros2_run_test", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    forecasts: list[MultiDOFJointTrajectory] = []
    try:
        node.create_subscription(MultiDOFJointTrajectory, "/attitude_predictor/forecast",
                                 forecasts.append, 10)
        imu_pub = node.create_publisher(Imu, "imu", 10)
        deadline = time.monotonic() + WAIT
        next_publish = 0.0
        while not forecasts:
            assert proc.poll() is None, f"predictor_node exited early:\n{log.read_text()}"
            assert time.monotonic() < deadline, "no forecast from predictor_node"
            if time.monotonic() >= next_publish:
                msg = Imu()
                msg.header.stamp = seconds_to_stamp(time.time())
                msg.header.frame_id = "base_link"
                msg.angular_velocity.z = 1.15
                msg.orientation_covariance[0] = -1.0
                imu_pub.publish(msg)
                next_publish = time.monotonic() + 0.1
            executor.spin_once(timeout_sec=0.02)
    finally:
        executor.shutdown()
        node.destroy_node()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            pytest.fail(f"predictor_node did not stop on SIGINT:\n{log.read_text()}")
    output = log.read_text()
    forecast = forecasts[0]
    assert forecast.header.frame_id == "inertial"
    assert list(forecast.joint_names) == ["base_link"]
    assert len(forecast.points) >= 2
    assert forecast.points[0].velocities[0].angular.z == pytest.approx(1.15, abs=1e-9)
    assert proc.returncode == 0, f"exit code {proc.returncode} after SIGINT:\n{output}"
    assert "Traceback" not in output


def test_the_install_carries_its_own_compile_cache(install: Path) -> None:
    # numba keys its cache on the source path and mtime: the colcon build (setup.py's
    # install step, attitude_predictor.compile_cache) writes one next to the installed
    # copy's kernels, so the first start of the installed node loads instead of compiling
    site = sorted((install / PACKAGE).glob("lib/python3*/site-packages"))[0]
    kernels = site / PACKAGE / "core" / "series"
    index = sorted((kernels / "__pycache__").glob("kernels.*.nbi"))
    assert index, f"no numba cache for the installed kernels under {kernels / '__pycache__'}"
    assert sorted((kernels / "__pycache__").glob("kernels.*.nbc")), "index without code"
