"""`demo-planner sample-poses`: draw robot base poses from which the whole task is feasible and
store them in the task YAML (seeded, reproducible)."""

from __future__ import annotations

import argparse
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", required=True, help="task name or YAML path")
    parser.add_argument("--robot", required=True, action="append",
                        help="robot name (repeatable)")
    parser.add_argument("--count", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-candidates", type=int, default=400)
    parser.add_argument("--write", action="store_true", help="store the poses in the task YAML")
    parser.add_argument("--append", action="store_true",
                        help="keep the stored poses and add --count new ones after them")
    parser.add_argument("--attempts", type=int, default=15,
                        help="IK attempts per handle and pick end before a pose is refused")
    parser.add_argument("--check", action="store_true",
                        help="check the task's stored base poses instead of drawing new ones")
    parser.add_argument("--verbose", action="store_true")


def run(args: argparse.Namespace) -> int:
    from demo_planner_ros.geometry import pose_to_dict
    from demo_planner_ros.planning.base_poses import sample_base_poses
    from demo_planner_ros.scene.robots import robot_spec
    from demo_planner_ros.scene.task import load_task, save_task

    task = load_task(args.task)
    if args.check:
        return _check_stored(task, args)
    for robot in args.robot:
        name = robot_spec(robot).name
        log = (lambda m: print(m, file=sys.stderr)) if args.verbose else None
        poses = sample_base_poses(task, name, args.count, args.seed, args.max_candidates, log)
        kept = list(task.robots.get(name, [])) if args.append else []
        task.robots[name] = kept + poses
        for k, pose in enumerate(poses, start=len(kept)):
            d = pose_to_dict(pose)
            print(f"{task.name} {name} pose {k}: xyz {d['xyz']} quat_xyzw {d['quat_xyzw']}")
    if args.write:
        save_task(task, task.source)
        print(f"wrote {task.source}")
    return 0


def _check_stored(task, args: argparse.Namespace) -> int:
    """One line per stored pose; exit status 1 when any fails the check."""
    import numpy as np

    from demo_planner_ros.planning.base_poses import check_base_pose
    from demo_planner_ros.scene.robots import robot_spec

    failed = 0
    for robot in args.robot:
        name = robot_spec(robot).name
        for k, pose in enumerate(task.base_poses(name)):
            check = check_base_pose(task, name, pose, np.random.default_rng(args.seed), args.attempts)
            failed += not check.ok
            print(f"{task.name} {name} pose {k}: {'ok' if check.ok else 'fails: ' + check.reason}", flush=True)
    return 1 if failed else 0
