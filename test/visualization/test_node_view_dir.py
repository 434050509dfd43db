"""The planner node's `view_dir` parameter over real DDS: one 3-D page per solved job, and a folder it
cannot write to costs the page only, never the job or the node."""

from __future__ import annotations

import threading
import time
import uuid
from pathlib import Path

from rclpy.executors import MultiThreadedExecutor
from rclpy.logging import LoggingSeverity
from rclpy.parameter import Parameter

from demo_planner_ros.ros.plan_client import PlanClient
from demo_planner_ros.ros.planner_node import PlannerNode

TIMEOUT_S = 30.0


def _wait_for(condition, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def test_view_dir_writes_one_page_per_solved_job(ros_domain, tmp_path: Path) -> None:
    blocked = tmp_path / "a_file"
    blocked.write_text("not a folder")
    suffix = uuid.uuid4().hex[:8]
    nodes = []
    try:
        for name, view_dir in ((f"viewer_{suffix}", tmp_path / "views"), (f"blocked_{suffix}", blocked / "views")):
            node = PlannerNode(name, context=ros_domain, parameter_overrides=[
                Parameter("task", value="shelf_1"), Parameter("planner", value="keypoint"),
                Parameter("demonstration_topic", value=f"/frames_{suffix}"),
                Parameter("view_dir", value=str(view_dir))])
            node.get_logger().set_level(LoggingSeverity.ERROR)   # the blocked node's warning is expected
            executor = MultiThreadedExecutor(num_threads=node.executor_threads, context=ros_domain)
            executor.add_node(node)
            thread = threading.Thread(target=executor.spin, daemon=True)
            thread.start()
            client = PlanClient(f"/{name}/plan", context=ros_domain, node_name=f"client_{name}")
            nodes.append((node, executor, thread, client))
            assert client.wait_for_service(10.0)

        node, _, _, client = nodes[0]
        assert node.get_parameter("view_dir").value == str(tmp_path / "views")
        response = client.plan(task="shelf_1", planner="keypoint", seed=1, wait=True, timeout=60)
        assert response.accepted and response.result.success, response.message
        page = tmp_path / "views" / f"job_{response.job_id}.html"
        assert _wait_for(page.exists, TIMEOUT_S), f"no page {page}"
        assert page.stat().st_size > 0.5e6 and "MeshCat" in page.read_text()[:1_000_000]
        assert sorted(p.name for p in page.parent.iterdir()) == [page.name]   # no temporary file left

        node, _, _, client = nodes[1]
        first = client.plan(task="shelf_1", planner="keypoint", seed=1, wait=True, timeout=60)
        assert first.accepted and first.result.success
        # The page could not be written; the node still serves the next job.
        second = client.plan(task="shelf_1", planner="keypoint", seed=2, wait=True, timeout=60)
        assert second.accepted and second.result.success
        assert not (blocked / "views").exists()
    finally:
        for node, executor, thread, client in nodes:
            client.close()
            node.close()
            executor.shutdown(timeout_sec=2.0)
            thread.join(2.0)
            node.destroy_node()
