"""Fixtures shared by the ROS tests (the helpers themselves are in rosutil.py)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from rclpy.context import Context
from rosutil import ros_context


@pytest.fixture
def context() -> Iterator[Context]:
    """One initialised rclpy Context per test, shut down after it."""
    with ros_context() as ctx:
        yield ctx
