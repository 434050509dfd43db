"""`demo-planner demo` (what `make demo` runs): the planner node end to end on the bundled task.

Starts `planner_node` as a subprocess (localhost discovery, a ROS domain of its own), replays the
task's bundled bag onto the demonstration topic with `bag_play`, calls ~/plan (demo_guided, the
demonstration from the topic, wait true), prints the result, writes the trajectory
(results/demo/trajectory.json and .yaml), a picture of the plan (results/demo/plan.png) and the
node's 3-D page of it (its `view_dir` parameter, renamed results/demo/plan.html), then stops the
node with SIGINT. Without the bag it plans with the keypoint planner from the task's own
placements, and says so.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from demo_planner_ros.commands.arguments import MAX_REPLAY_S
from demo_planner_ros.demonstration.mcap_io import read_demonstration_bag
from demo_planner_ros.ros.conversions import duration_to_seconds, trajectory_positions
from demo_planner_ros.ros.markers import COLORS, gripper_path, key_object_poses, scene_shapes
from demo_planner_ros.ros.plan_client import PlanClient
from demo_planner_ros.scene.object_models import convex_model
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import load_task

FRAMES_TOPIC = "/demonstration/frames"
NODE_NAME = "planner_node"
VIEW_WAIT_S = 30.0    # the node writes its page after answering (about 2 s for a shelf plan)


def _ros_env(domain_id: int) -> dict[str, str]:
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain_id)
    return env


def demo_domain_id(requested: int | None) -> int:
    """--domain-id, else an exported ROS_DOMAIN_ID (so that a second terminal on that domain can watch
    the demo with `ros2 topic echo`), else one picked from the pid, apart from other demos."""
    if requested is not None:
        return requested
    exported = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if exported:
        if not exported.isdigit() or not 0 <= int(exported) <= 232:
            raise SystemExit(f"demo: ROS_DOMAIN_ID={exported!r} is not a domain id (0-232)")
        return int(exported)
    return 1 + (os.getpid() * 7) % 100


def _stop(proc: subprocess.Popen, timeout: float = 5.0) -> tuple[int | None, float]:
    """SIGINT, then wait; returns (exit code, seconds it took). Killed if it does not stop in time."""
    started = time.monotonic()
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode, time.monotonic() - started


def trajectory_data(result, task: str, robot: str, robot_pose_id: int) -> dict:
    """JSON/YAML form of the result's trajectory (times in seconds from the start)."""
    traj = result.trajectory
    return {
        "task": task, "robot": robot, "robot_pose_id": int(robot_pose_id),
        "planner": result.planner, "frame_id": traj.header.frame_id,
        "joint_names": list(traj.joint_names),
        "points": [{"time_from_start": round(duration_to_seconds(p.time_from_start), 6),
                    "positions": [float(v) for v in p.positions],
                    "velocities": [float(v) for v in p.velocities],
                    "accelerations": [float(v) for v in p.accelerations]} for p in traj.points],
        "steps": [{"action": s.action, "object_id": s.object_id, "handle": s.handle,
                   "first_point": int(s.first_point), "last_point": int(s.last_point)} for s in result.steps],
        "summary": {"success": bool(result.success), "message": result.message,
                    "planning_time": float(result.planning_time), "iterations": int(result.iterations),
                    "num_trees": int(result.num_trees), "path_length": float(result.path_length),
                    "num_grasps": int(result.num_grasps)},
    }


def _shape_corners(shape):
    """World points whose 2-D hulls outline a shape: a convex model's vertices, else the (8, 3)
    corners of its bounding box (cylinders and prisms as their boxes)."""
    s = shape.size
    if shape.kind == "convex":
        vertices = convex_model(shape.model).vertices
        return vertices @ shape.placement.rotation.T + shape.placement.translation
    half = {"box": lambda: np.array(s) / 2, "sphere": lambda: np.array([s[0]] * 3),
            "cylinder": lambda: np.array([s[0], s[0], s[1] / 2]),
            "capsule": lambda: np.array([s[0], s[0], s[1] / 2 + s[0]]),
            "elliptic_prism": lambda: np.array([s[0], s[1], s[2] / 2])}[shape.kind]()
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    local = signs * half
    return local @ shape.placement.rotation.T + shape.placement.translation


def draw_plan(scene, positions, steps, path_png: Path, title: str) -> None:
    """Top (x-y) and side (y-z) views: scene boxes, gripper path, object at grasp and release."""
    # Here, not at the top: the headless backend is chosen before pyplot loads, for this picture only.
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon
    from scipy.spatial import ConvexHull

    path = gripper_path(scene, positions)
    keys = key_object_poses(scene, positions, steps)
    drawn = [(ws.category, ws.shape) for ws in scene_shapes(scene)]
    for key in keys:
        for shape in scene.object_types[key.object_id].shapes:
            drawn.append((key.action, shape.placed(key.pose)))

    fig, axes = plt.subplots(1, 2, figsize=(13, 6))
    for ax, (i, j), name in zip(axes, ((0, 1), (1, 2)), ("top view (x-y)", "side view (y-z)")):
        points = [path[:, [i, j]]]
        for category, shape in drawn:
            corners = _shape_corners(shape)[:, [i, j]]
            try:
                hull = corners[ConvexHull(corners).vertices]
            except Exception:  # noqa: BLE001 -- a flat projection: draw its bounding segment
                hull = corners[[corners[:, 0].argmin(), corners[:, 0].argmax()]]
            ax.add_patch(Polygon(hull, closed=True, color=COLORS[category][:3], alpha=0.35,
                                 lw=1.5 if category in ("grasp", "release") else 0.5,
                                 ec=COLORS[category][:3] if category in ("grasp", "release") else "k"))
            points.append(hull)
        ax.plot(path[:, i], path[:, j], "-", color=COLORS["gripper_path"][:3], lw=2, label="gripper path")
        ax.plot(path[0, i], path[0, j], "o", color="k", label="start")
        for key in keys:
            p = key.pose.translation
            ax.plot(p[i], p[j], "s", color=COLORS[key.action][:3], ms=7,
                    label=f"{key.action} {key.object_id}")
        base = scene.robot.base_pose.translation
        ax.plot(base[i], base[j], "^", color=COLORS["robot_base"][:3], ms=10, label=f"{scene.robot.spec.name} base")
        everything = np.vstack(points + [base[[i, j]][None]])
        lo, hi = everything.min(axis=0), everything.max(axis=0)
        pad = 0.05 * float(max(hi - lo))
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_aspect("equal")
        ax.set_xlabel("xyz"[i] + " (m)")
        ax.set_ylabel("xyz"[j] + " (m)")
        ax.set_title(name)
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    axes[0].legend(unique.values(), unique.keys(), loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    path_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path_png, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    t_start = time.monotonic()
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    task = load_task(args.task)
    robot, pose_id = task.default_robot, 0
    domain_id = demo_domain_id(args.domain_id)
    env = _ros_env(domain_id)
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID")})

    bag = task.demonstration if task.demonstration is not None and Path(task.demonstration).exists() else None
    planner = "demo_guided" if bag is not None else "keypoint"
    print(f"demo: task {task.name}, robot {robot} pose {pose_id}, ROS_DOMAIN_ID {domain_id} (localhost only)")
    if bag is None:
        missing = f"its bag {task.demonstration} does not exist yet" if task.demonstration else "it has no bag"
        print(f"demo: NOTE: {missing}: falling back to the keypoint planner with the task's own placements "
              "as the demonstration's key poses")

    log_path = out / "planner_node.log"
    with open(log_path, "w") as log:
        node = subprocess.Popen(
            [sys.executable, "-m", "demo_planner_ros.ros.planner_node", "--ros-args",
             "-r", f"__node:={NODE_NAME}", "-p", f"task:={args.task}", "-p", f"planner:={planner}",
             "-p", f"demonstration_topic:={FRAMES_TOPIC}", "-p", f"view_dir:={out.resolve()}"],
            env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        return _run_with_node(args, node, log_path, task, robot, pose_id, bag, planner, env, out, t_start)
    finally:
        code, took = _stop(node)
        print(f"demo: planner_node stopped with exit code {code} in {took:.2f} s after SIGINT "
              f"(log: {log_path}); demo took {time.monotonic() - t_start:.1f} s")


def _run_with_node(args: argparse.Namespace, node: subprocess.Popen, log_path: Path, task, robot: str,
                   pose_id: int, bag: Path | None, planner: str, env: dict[str, str], out: Path,
                   t_start: float) -> int:
    with PlanClient(f"/{NODE_NAME}/plan", node_name=f"demo_client_{os.getpid()}") as client:
        deadline = time.monotonic() + 30.0
        while not client.wait_for_service(0.5):
            if node.poll() is not None or time.monotonic() > deadline:
                print(f"demo: error: planner_node did not come up; its log ({log_path}):", file=sys.stderr)
                print(log_path.read_text()[-3000:], file=sys.stderr)
                return 1
        print(f"demo: planner_node ready after {time.monotonic() - t_start:.1f} s")

        if bag is not None:
            contents = read_demonstration_bag(bag)
            n = len(contents.frames)
            duration = contents.frames[-1].stamp - contents.frames[0].stamp
            rate = args.rate or max(1.0, duration / MAX_REPLAY_S)
            client.clear_demonstration()
            print(f"demo: replaying {bag.name}: {n} frames, {duration:.1f} s recorded, rate {rate:g}")
            played = subprocess.run(
                [sys.executable, "-m", "demo_planner_ros.ros.bag_play", str(bag), "--topic", FRAMES_TOPIC,
                 "--rate", str(rate), "--node-name", f"demo_bag_play_{os.getpid()}"],
                env=env, capture_output=True, text=True, timeout=duration / rate + 60)
            if played.returncode != 0:
                print(f"demo: error: bag_play failed:\n{played.stderr}", file=sys.stderr)
                return 1
            # The node counts what it buffered in ~/status (1 Hz): wait until every frame is in.
            def arrived() -> bool:
                last = client.statuses[-1] if client.statuses else {}
                return int(last.get("buffered_frames", 0)) + int(last.get("rejected_frames", 0)) >= n
            client.spin_until(arrived, 5.0)
            last = client.statuses[-1] if client.statuses else {}
            print(f"demo: node buffered {last.get('buffered_frames', '?')} of {n} frames "
                  f"({last.get('rejected_frames', '?')} refused by the node's checks: NaN or invalid poses, "
                  "see its log)")

        fields = {"task": args.task, "robot": robot, "robot_pose_id": pose_id, "planner": planner,
                  "seed": args.seed, "max_planning_time": float(args.max_time), "wait": True}
        print(f"demo: calling /{NODE_NAME}/plan {fields}")
        called = time.monotonic()
        response = client.plan(fields, timeout=args.max_time + 60)
        round_trip = time.monotonic() - called

    print(f"demo: response: accepted={response.accepted} job {response.job_id}: {response.message}")
    if not response.accepted:
        return 1
    result = response.result
    print(f"demo: {'SUCCESS' if result.success else 'FAILED'}: {result.message}")
    print(f"  planner {result.planner}, planning time {result.planning_time:.2f} s "
          f"(service round trip {round_trip:.2f} s, overhead {1e3 * (round_trip - result.planning_time):.0f} ms), "
          f"iterations {result.iterations}, trees {result.num_trees}")
    if not result.success:
        return 1
    points = result.trajectory.points
    print(f"  path length {result.path_length:.2f}, grasps {result.num_grasps}, trajectory "
          f"{duration_to_seconds(points[-1].time_from_start):.1f} s, {len(points)} points, "
          f"{len(result.trajectory.joint_names)} joints")
    for s in result.steps:
        print(f"    {s.action:<9} {s.object_id or '-':<14} {s.handle or '-':<13} points {s.first_point}-{s.last_point}")

    data = trajectory_data(result, task.name, robot, pose_id)
    (out / "trajectory.json").write_text(json.dumps(data, indent=1))
    (out / "trajectory.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    scene = Scene(task, robot, pose_id)
    title = (f"{task.name}, {robot} pose {pose_id}, {result.planner}: {result.planning_time:.2f} s, "
             f"path length {result.path_length:.2f}, {result.num_grasps} grasp(s)")
    draw_plan(scene, trajectory_positions(result.trajectory), result.steps, out / "plan.png", title)
    print(f"demo: wrote {out / 'trajectory.json'}, {out / 'trajectory.yaml'}, {out / 'plan.png'}")
    page = out / f"job_{response.job_id}.html"
    deadline = time.monotonic() + VIEW_WAIT_S
    while not page.exists() and node.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    if not page.exists():
        print(f"demo: error: the node wrote no 3-D page {page} (see {log_path})", file=sys.stderr)
        return 1
    page.replace(out / "plan.html")
    print(f"demo: wrote {out / 'plan.html'} ({(out / 'plan.html').stat().st_size / 1e6:.2f} MB, the node's "
          f"3-D page; open it in a browser, plan.html#t=end for the last pose)")
    return 0
