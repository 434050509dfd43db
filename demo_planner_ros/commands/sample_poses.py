"""`demo-planner sample-poses`: draw robot base poses from which the whole task is feasible and
store them in the task YAML (seeded, reproducible)."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from demo_planner_ros.commands.robot_option import register_cli_robot
from demo_planner_ros.geometry import pose_to_dict
from demo_planner_ros.planning.base_poses import check_base_pose, sample_base_poses
from demo_planner_ros.scene.description import DescriptionError
from demo_planner_ros.scene.robots import robot_spec
from demo_planner_ros.scene.task import load_task, save_task


def _robots(args: argparse.Namespace, task) -> list[str]:
    """The robots to sample for: --robot names or YAMLs, and the --robot-urdf one (its `robot:` entry
    is stored with the poses); one without a sampling region in the task gets the default robot's."""
    given = list(args.robot)
    if not given and not args.robot_urdf:
        raise DescriptionError("sample-poses: give --robot (repeatable) or --robot-urdf")
    named = []
    if args.robot_urdf:      # the description options name one robot: --robot's first, if given
        named.append(register_cli_robot(args, given.pop(0) if given else None))
    plain = argparse.Namespace(**{**vars(args), "robot_urdf": None, "robot_srdf": None, "franka_hand_flange": None})
    named += [register_cli_robot(plain, robot) for robot in given]
    names = []
    for name, entry in named:
        name = robot_spec(name).name
        if entry is not None and name not in task.robot_descriptions:
            task.robot_descriptions[name] = entry["robot"]
        if name not in task.robot_sampling and task.default_robot in task.robot_sampling:
            task.robot_sampling[name] = dict(task.robot_sampling[task.default_robot])
            print(f"{task.name}: robot {name} has no sampling region; using {task.default_robot}'s "
                  f"(robots.{task.default_robot}.sampling)", file=sys.stderr)
        names.append(name)
    return names


def run(args: argparse.Namespace) -> int:
    task = load_task(args.task)
    robots = _robots(args, task)
    if args.check:
        return _check_stored(task, robots, args)
    for name in robots:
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


def _check_stored(task, robots: list[str], args: argparse.Namespace) -> int:
    """One line per stored pose; exit status 1 when any fails the check.

    The check is a random search for a witness (IK grasps, straight carries, slides): a pose passes
    at its first witness, and fails only when `args.rounds` rounds, each with its own random stream
    from `args.seed`, found none. Stored tunnel UR5 poses 0-3, which the planner solves, passed 64
    of 96 rounds of 15 attempts (seeds 0-7, 3 rounds each), pose 2 only 7 of 24: its goal release
    is a rare IK draw."""
    failed = 0
    for name in robots:
        for k, pose in enumerate(task.base_poses(name)):
            for stream in np.random.SeedSequence(args.seed).spawn(args.rounds):
                check = check_base_pose(task, name, pose, np.random.default_rng(stream), args.attempts)
                if check.ok:
                    break
            failed += not check.ok
            verdict = "ok" if check.ok else f"fails in {args.rounds} round(s): {check.reason}"
            print(f"{task.name} {name} pose {k}: {verdict}", flush=True)
    return 1 if failed else 0
