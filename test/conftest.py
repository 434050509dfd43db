"""Shared pytest set-up: ROS stays on this machine, and each ROS test gets its own DDS domain."""

from __future__ import annotations

import contextlib
import itertools
import os
from collections.abc import Iterator
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from rclpy.context import Context

# Network rule: every ROS participant started by a test (in-process or as a subprocess) discovers
# peers on localhost only. Set before anything imports rclpy.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

DOMAIN_MIN, DOMAIN_MAX = 1, 100
_domain_counter = itertools.count()


def _worker_index() -> int:
    """pytest-xdist worker number (gw3 -> 3), 0 without xdist."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    digits = "".join(ch for ch in worker if ch.isdigit())
    return int(digits) if digits else 0


def next_domain_id() -> int:
    """A ROS_DOMAIN_ID in [1, 100] for the next ROS test.

    Spread by xdist worker and by process id, so parallel workers and other pytest runs on the same
    machine rarely share a domain, then stepped by a per-process counter.
    """
    span = DOMAIN_MAX - DOMAIN_MIN + 1
    start = _worker_index() * 37 + os.getpid()
    return DOMAIN_MIN + (start + next(_domain_counter)) % span


@contextlib.contextmanager
def _ros_context() -> Iterator[Context]:
    import rclpy
    from rclpy.context import Context

    domain_id = next_domain_id()
    previous = os.environ.get("ROS_DOMAIN_ID")
    os.environ["ROS_DOMAIN_ID"] = str(domain_id)
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        yield context
    finally:
        context.try_shutdown()
        if previous is None:
            os.environ.pop("ROS_DOMAIN_ID", None)
        else:
            os.environ["ROS_DOMAIN_ID"] = previous


@pytest.fixture
def ros_domain() -> Iterator[Context]:
    """An initialised rclpy Context on a domain of its own; shut down after the test.

    Create nodes and executors with `context=ros_domain`. ROS_DOMAIN_ID is also set in os.environ
    for the duration of the test, so subprocesses started by the test join the same domain.
    """
    with _ros_context() as context:
        yield context


@pytest.fixture(scope="module")
def ros_module_domain() -> Iterator[Context]:
    """ros_domain for a whole test module, whose tests share one node (it starts once)."""
    with _ros_context() as context:
        yield context
