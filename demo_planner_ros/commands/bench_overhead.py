"""`demo-planner bench-overhead`: what a plan costs outside the planner's search, one table each.

- robot models: a robot at a new base pose (the URDF is parsed once per robot, then each base pose
  copies the cached model and moves it), median and worst over `--poses` random poses;
- demonstrations: each bundled task's bag read, then segmented against the task's scene (best of
  `--repeats`);
- the planner service: a PlannerNode in this process and a PlanClient over DDS on this machine:
  request -> start and plan returned -> response (the node's own timings), the client's round trip
  less the planning time, and the time from a cancel to the cancelled job's result.

The tests assert what these do; how fast they do it is measured here.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import threading
import time
import uuid
from pathlib import Path

import numpy as np
import pinocchio as pin
import rclpy
import yaml
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor
from rclpy.logging import LoggingSeverity
from rclpy.parameter import Parameter

from demo_planner_ros.demonstration.mcap_io import read_demonstration_bag
from demo_planner_ros.planning.problem import build_problem
from demo_planner_ros.ros.plan_client import PlanClient
from demo_planner_ros.ros.planner_node import PlannerNode
from demo_planner_ros.scene.robots import load_robot
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import TASKS_DIR, bundled_task_names, load_task


def bench_robot_loads(robot: str, n: int, rng) -> dict:
    load_robot(robot)                                  # the URDF parse, cached; not counted
    seconds = []
    for _ in range(n):
        pose = pin.SE3(pin.rpy.rpyToMatrix(*rng.uniform(-np.pi, np.pi, 3)), rng.uniform(-2, 2, 3))
        start = time.perf_counter()
        load_robot(robot, pose)
        seconds.append(time.perf_counter() - start)
    return {"robot": robot, "poses": n, "median_ms": 1e3 * statistics.median(seconds),
            "max_ms": 1e3 * max(seconds)}


def bench_segmentation(task_name: str, repeats: int) -> dict:
    task = load_task(task_name)
    if task.demonstration is None:
        raise ValueError(f"task {task.name} has no demonstration bag to segment")
    start = time.perf_counter()
    demonstration = read_demonstration_bag(task.demonstration).demonstration
    read = time.perf_counter() - start
    best = float("inf")
    for _ in range(repeats):
        scene = Scene(task)
        start = time.perf_counter()
        build_problem(scene, demonstration)
        best = min(best, time.perf_counter() - start)
    return {"task": task.name, "frames": demonstration.num_frames, "objects": demonstration.num_objects,
            "read_ms": 1e3 * read, "segment_ms": 1e3 * best}


def _unsolvable_task_file(folder: Path) -> Path:
    """The tunnel task without its intermediate placement: the box cannot cross in one pick, so a
    planner searches until cancelled (a long job to cancel)."""
    data = yaml.safe_load((TASKS_DIR / "tunnel.yaml").read_text())
    obj = data["objects"][0]
    obj["placements"] = [obj["placements"][0], obj["placements"][2]]
    data["sequence"] = [obj["id"]]
    data["name"] = "tunnel_unsolvable"
    data.pop("demonstration")
    path = folder / "tunnel_unsolvable.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def bench_service(requests: int, seed: int) -> dict:
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")   # read by rclpy.init
    suffix = uuid.uuid4().hex[:8]
    context = Context()
    rclpy.init(context=context)
    node = client = executor = None
    try:
        overrides = {"task": "shelf_1", "planner": "keypoint", "demonstration_topic": f"/frames_{suffix}",
                     "name_check_time": 0.0}
        node = PlannerNode(f"bench_planner_{suffix}", context=context,
                           parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        node.get_logger().set_level(LoggingSeverity.ERROR)
        executor = MultiThreadedExecutor(num_threads=node.executor_threads, context=context)
        executor.add_node(node)
        threading.Thread(target=executor.spin, daemon=True).start()
        client = PlanClient(f"/bench_planner_{suffix}/plan", context=context, node_name=f"bench_client_{suffix}")
        if not client.wait_for_service(30.0):
            raise RuntimeError("the planner node's services were not discovered within 30 s")
        round_trip_less_plan = []
        for k in range(requests):
            sent = time.perf_counter()
            response = client.plan(seed=seed + k, wait=True, timeout=120)
            round_trip = time.perf_counter() - sent
            if not (response.accepted and response.result.success):
                raise RuntimeError(f"request {k + 1} failed: {response.message} {response.result.message}")
            round_trip_less_plan.append(round_trip - response.result.planning_time)
        timings = list(node.timings)
        with tempfile.TemporaryDirectory() as folder:
            long_job = {"task": str(_unsolvable_task_file(Path(folder))), "max_planning_time": 60.0}
            first = client.plan(long_job, wait=False, timeout=10)
            if not first.accepted:
                raise RuntimeError(f"the long job was refused: {first.message}")
            client.spin_until(lambda: client.statuses and client.statuses[-1].get("state") == "planning", 30.0)
            cancelled_at = time.perf_counter()
            client.cancel()
            result = client.result_of(first.job_id, 30.0)
            cancel_to_result = time.perf_counter() - cancelled_at
            if result is None or result.message != "cancelled":
                raise RuntimeError(f"the cancelled job did not answer 'cancelled': {result}")
        return {
            "requests": requests,
            "request_to_start_ms": [1e3 * t["request_to_start"] for t in timings],
            "finish_to_response_ms": [1e3 * t["finish_to_response"] for t in timings],
            "round_trip_less_planning_ms": [1e3 * t for t in round_trip_less_plan],
            "cancel_to_result_ms": 1e3 * cancel_to_result,
        }
    finally:
        if client is not None:
            client.close()
        if node is not None:
            node.close()
        if executor is not None:
            executor.shutdown(timeout_sec=2.0)
        if node is not None:
            node.destroy_node()
        context.try_shutdown()


def run(args: argparse.Namespace) -> int:
    rng = np.random.default_rng(args.seed)
    robots = [r.strip() for r in args.robots.split(",") if r.strip()]
    if args.tasks:
        tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    else:
        tasks = [name for name in bundled_task_names() if load_task(name).demonstration is not None]
    loads = [bench_robot_loads(r, args.poses, rng) for r in robots]
    segmentations = [bench_segmentation(t, args.repeats) for t in tasks]
    service = None if args.no_service else bench_service(args.requests, args.seed)
    if args.json:
        print(json.dumps({"robot_loads": loads, "segmentations": segmentations, "service": service}, indent=2))
        return 0
    print(f"robot at a new base pose ({args.poses} random poses; the URDF parse is cached and not counted)")
    print(f"{'robot':<9} {'median ms':>9} {'max ms':>7}")
    for r in loads:
        print(f"{r['robot']:<9} {r['median_ms']:>9.2f} {r['max_ms']:>7.2f}")
    print()
    print(f"demonstration bags (read once; segmented into the planning problem, best of {args.repeats})")
    print(f"{'task':<15} {'frames':>6} {'objects':>7} {'read ms':>8} {'segment ms':>10}")
    for s in segmentations:
        print(f"{s['task']:<15} {s['frames']:>6} {s['objects']:>7} {s['read_ms']:>8.1f} {s['segment_ms']:>10.1f}")
    if service is not None:
        print()
        print(f"planner service (shelf_1, keypoint, {service['requests']} requests with wait=true; "
              f"one cancelled long job)")
        print(f"{'overhead':<32} {'median ms':>9} {'max ms':>7}")
        for label, key in (("request -> job start", "request_to_start_ms"),
                           ("plan returned -> response", "finish_to_response_ms"),
                           ("round trip - planning time", "round_trip_less_planning_ms")):
            values = service[key]
            print(f"{label:<32} {statistics.median(values):>9.1f} {max(values):>7.1f}")
        cancel = service["cancel_to_result_ms"]
        print(f"{'cancel -> result':<32} {cancel:>9.1f} {cancel:>7.1f}")
    return 0
