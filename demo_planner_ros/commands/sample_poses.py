"""`demo-planner sample-poses`: draw robot base poses from which the whole task is feasible and
store them in the task YAML (seeded, reproducible)."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from demo_planner_ros.geometry import pose_to_dict
from demo_planner_ros.planning.base_poses import check_base_pose, sample_base_poses
from demo_planner_ros.scene.robots import robot_spec
from demo_planner_ros.scene.task import load_task, save_task


def run(args: argparse.Namespace) -> int:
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
    failed = 0
    for robot in args.robot:
        name = robot_spec(robot).name
        for k, pose in enumerate(task.base_poses(name)):
            check = check_base_pose(task, name, pose, np.random.default_rng(args.seed), args.attempts)
            failed += not check.ok
            print(f"{task.name} {name} pose {k}: {'ok' if check.ok else 'fails: ' + check.reason}", flush=True)
    return 1 if failed else 0
