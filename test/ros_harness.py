"""The planner node as the ROS tests run it: in this process, spinning on a MultiThreadedExecutor
thread of its own, with a PlanClient over real DDS (test/ros/test_planner_node.py and
test_hostile_input.py)."""

from __future__ import annotations

import threading
import uuid

from rclpy.executors import MultiThreadedExecutor
from rclpy.logging import LoggingSeverity
from rclpy.parameter import Parameter

from demo_planner_ros.ros.plan_client import PlanClient
from demo_planner_ros.ros.planner_node import PlannerNode

TIMEOUT_S = 10.0


def unique_suffix() -> str:
    """A name part no other test's node or topic shares."""
    return uuid.uuid4().hex[:8]


class ServedNode:
    """A PlannerNode named `prefix`_<suffix> on the bundled shelf_1 task (keypoint planner, its own
    demonstration topic `topic`) spinning on its own executor thread, and a PlanClient of its
    services (`action`: also of its action).

    Refusals and refused frames are logged as warnings on purpose: `log_level` keeps the test output
    short. The name is unique, so the node need not look for a twin on the graph first
    (`name_check_time` 0; test_hostile_input tests that check)."""

    def __init__(self, context, prefix: str, log_level: LoggingSeverity = LoggingSeverity.ERROR,
                 action: bool = True, **params):
        suffix = unique_suffix()
        self.context = context
        self.name = f"{prefix}_{suffix}"
        self.topic = f"/frames_{suffix}"
        overrides = {"task": "shelf_1", "planner": "keypoint", "demonstration_topic": self.topic,
                     "name_check_time": 0.0, **params}
        self.node = PlannerNode(self.name, context=context,
                                parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        self.node.get_logger().set_level(log_level)
        self.executor = MultiThreadedExecutor(num_threads=self.node.executor_threads, context=context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, name=self.name, daemon=True)
        self.thread.start()
        self.client = PlanClient(f"/{self.name}/plan", context=context, node_name=f"client_{suffix}",
                                 action=action)
        assert self.client.wait_for_service(TIMEOUT_S), "planner node services not discovered"

    def close(self) -> None:
        self.client.close()
        assert self.node.close(), "worker thread still running"
        self.executor.shutdown(timeout_sec=2.0)
        self.thread.join(2.0)
        self.node.destroy_node()
