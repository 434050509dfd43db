"""benchmark_node: a 1-run sweep started through ~/run, progress on ~/progress, the JSON summary on
~/summary, results.jsonl written; a second ~/run while running, or onto a finished folder, is refused.
With use_service the same sweep goes through a planner_node's ~/plan service (in this process)."""

from __future__ import annotations

import json
import time
import uuid

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from std_srvs.srv import Trigger

from demo_planner_ros.benchmark.records import RECORD_KEYS, read_results
from demo_planner_ros.ros.benchmark_node import BenchmarkNode

TIMEOUT_S = 40.0


def _spin_until(executor, condition, timeout: float = TIMEOUT_S) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        executor.spin_once(timeout_sec=0.05)
    return condition()


def _sweep_params(out) -> list[Parameter]:
    return [Parameter("tasks", value="shelf_1"), Parameter("robots", value="panda"),
            Parameter("planners", value="keypoint"), Parameter("poses", value=0),   # an int, as `-p poses:=0`
            Parameter("seeds", value="1"), Parameter("max_time", value=20.0), Parameter("out", value=str(out))]


def _client(ros_domain, name: str):
    """A node subscribed to the benchmark node's ~/summary and ~/progress, with a ~/run client."""
    client_node = Node(f"bench_client_{uuid.uuid4().hex[:8]}", context=ros_domain)
    summaries: list[dict] = []
    progress: list[DiagnosticArray] = []
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    client_node.create_subscription(String, f"/{name}/summary", lambda m: summaries.append(json.loads(m.data)),
                                    latched)
    client_node.create_subscription(DiagnosticArray, f"/{name}/progress", progress.append, 10)
    return client_node, client_node.create_client(Trigger, f"/{name}/run"), summaries, progress


def test_run_service_sweeps_and_publishes_summary(ros_domain, tmp_path):
    name = f"benchmark_node_{uuid.uuid4().hex[:8]}"
    out = tmp_path / "sweep"
    node = BenchmarkNode(name, context=ros_domain, parameter_overrides=_sweep_params(out))
    client_node, run, summaries, progress = _client(ros_domain, name)
    executor = SingleThreadedExecutor(context=ros_domain)
    executor.add_node(node)
    executor.add_node(client_node)
    try:
        assert _spin_until(executor, lambda: run.service_is_ready(), 10.0)
        first, second = run.call_async(Trigger.Request()), run.call_async(Trigger.Request())
        assert _spin_until(executor, lambda: first.done() and second.done(), 10.0)
        assert first.result().success, first.result().message
        assert "started 1 runs" in first.result().message
        assert not second.result().success and "already running" in second.result().message

        assert _spin_until(executor, lambda: bool(summaries))
        summary = summaries[0]
        assert "error" not in summary, summary
        assert summary["runs"] == 1 and summary["ran"] == 1 and summary["solved"] == 1
        assert summary["planners"]["keypoint"]["success_rate"] == 1.0
        records = read_results(out)
        assert len(records) == 1 and set(RECORD_KEYS) <= set(records[0]) and records[0]["success"]
        # Progress named the finished run.
        assert _spin_until(executor, lambda: any(
            {kv.key: kv.value for kv in m.status[0].values}.get("done") == "1" for m in progress), 5.0)

        # The folder now holds that sweep: without resume a new ~/run is refused.
        third = run.call_async(Trigger.Request())
        assert _spin_until(executor, third.done, 10.0)
        assert not third.result().success and "already holds 1 runs" in third.result().message
    finally:
        executor.shutdown()
        node.destroy_node()
        client_node.destroy_node()


def test_sweep_through_the_planner_node_service(ros_domain, tmp_path):
    planner_node = pytest.importorskip("demo_planner_ros.ros.planner_node")
    suffix = uuid.uuid4().hex[:8]
    # A unique name: no need to look for a twin on the graph first.
    planner = planner_node.PlannerNode(f"planner_node_{suffix}", context=ros_domain,
                                       parameter_overrides=[Parameter("name_check_time", value=0.0)])
    name = f"benchmark_node_{suffix}"
    out = tmp_path / "via_service"
    params = _sweep_params(out) + [Parameter("use_service", value=True),
                                   Parameter("planner_service", value=f"/planner_node_{suffix}/plan")]
    node = BenchmarkNode(name, context=ros_domain, parameter_overrides=params)
    client_node, run, summaries, _progress = _client(ros_domain, name)
    executor = MultiThreadedExecutor(num_threads=4, context=ros_domain)   # the wait=true call blocks one
    for n in (planner, node, client_node):
        executor.add_node(n)
    try:
        assert _spin_until(executor, lambda: run.service_is_ready(), 10.0)
        call = run.call_async(Trigger.Request())
        assert _spin_until(executor, call.done, 10.0)
        assert call.result().success and "via service" in call.result().message, call.result().message
        assert _spin_until(executor, lambda: bool(summaries))
        assert summaries[0]["solved"] == 1, summaries[0]
        (record,) = read_results(out)
        assert record["via"] == "service" and record["success"] and record["path_length"] > 0
        assert set(RECORD_KEYS) <= set(record)
        # End to end through the service, the same plan as in-process (deterministic given the seed).
        from demo_planner_ros.planning.api import PlanRequest, plan

        direct = plan(PlanRequest("shelf_1", "panda", 0, planner="keypoint", seed=1, max_planning_time=20.0))
        assert (record["iterations"], record["num_grasps"]) == (direct.iterations, direct.num_grasps)
        assert abs(record["path_length"] - direct.path_length) < 1e-3
    finally:
        executor.shutdown()
        planner.close()
        for n in (planner, node, client_node):
            n.destroy_node()
