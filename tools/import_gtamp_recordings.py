#!/usr/bin/env python3
"""Make the bundled real-recording tasks: data/gtamp/recordings/*.pkl -> config/tasks/gtamp_*.yaml and
bags/gtamp_*.mcap (the GuidedTAMPBenchmark recordings, BSD 3-Clause: data/gtamp/recordings/LICENSE).

Robots and base poses, per recording:
- panda and ur5: the recording's pose files, every pose, ids aligned with the benchmark's;
- iiwa: the benchmark has no pose file for it, so `sample_base_poses` draws 10 (seed 0) in the
  bounding box (x, y, z) of those of the recording's own panda and ur5 poses from which the task is
  feasible (`check_base_pose`), widened by IIWA_REGION_MARGIN in x and y, with any yaw (theirs face
  every direction);
- kmr_iiwa: its pose file (the platform moves through its joints), for the waiter recording only.

Usage: .venv/bin/python tools/import_gtamp_recordings.py [--only shelf_0,...] [--iiwa-count 10]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from demo_planner_ros.demonstration.gtamp import benchmark_start_q, check_start_goal, import_gtamp
from demo_planner_ros.planning.base_poses import check_base_pose, sample_base_poses
from demo_planner_ros.scene.task import load_task, save_task

ROOT = Path(__file__).resolve().parent.parent
RECORDINGS = ROOT / "data" / "gtamp" / "recordings"
# (recording, robots with a pose file, sample iiwa poses)
SETS = {
    "shelf_0": (("panda", "ur5"), True),
    "shelf_1": (("panda", "ur5"), True),
    "shelf_2": (("panda", "ur5"), True),
    "tunnel_0": (("panda", "ur5"), True),
    "waiter_0": (("kmr_iiwa",), False),
}


# In shelf_2 the standing mustard bottle is held only by its side handles, from one side: in the box
# of all 22 panda/ur5 poses 1 of 1500 iiwa candidates passed the check (measured while transition
# seeds still kept the start's closed fingers), and 18 of the 22 fail it themselves (the side
# handles are out of reach from most).
IIWA_REGION_MARGIN = 0.1  # m


def feasible_poses(task, robots=("panda", "ur5"), seed: int = 0) -> dict[str, list[int]]:
    """Ids of the task's base poses per robot from which `check_base_pose` finds the task feasible."""
    out = {}
    for robot in robots:
        out[robot] = [k for k, pose in enumerate(task.robots.get(robot, []))
                      if check_base_pose(task, robot, pose, np.random.default_rng(seed)).ok]
    return out


def iiwa_region(task, feasible: dict[str, list[int]]) -> dict[str, list[float]]:
    """Bounding box of the feasible panda and ur5 base positions, widened in x and y; any yaw."""
    poses = [task.robots[r][k] for r, ids in feasible.items() for k in ids]
    if not poses:
        raise SystemExit(f"{task.name}: no panda or ur5 base pose of the benchmark is feasible")
    xyz = np.array([p.translation for p in poses])
    m = IIWA_REGION_MARGIN
    return {"x": [float(xyz[:, 0].min()) - m, float(xyz[:, 0].max()) + m],
            "y": [float(xyz[:, 1].min()) - m, float(xyz[:, 1].max()) + m],
            "z": [float(xyz[:, 2].min()), float(xyz[:, 2].max())],
            "yaw": [-math.pi, math.pi]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default=",".join(SETS), help="comma-separated recordings")
    parser.add_argument("--iiwa-count", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-candidates", type=int, default=3000,
                        help="iiwa base-pose candidates drawn at most (shelf_1: 8 of the first 400 pass)")
    args = parser.parse_args()
    for recording in args.only.split(","):
        robots, with_iiwa = SETS[recording]
        name = f"gtamp_{recording}"
        files = {r: RECORDINGS / f"{recording}_{r}_poses.pkl" for r in robots}
        result = import_gtamp(RECORDINGS / f"{recording}.pkl", files, name, ROOT / "config" / "tasks",
                              check=False, bag_dir=ROOT / "bags")
        for w in result.warnings:
            print(f"{name}: warning: {w}", file=sys.stderr)
        task = load_task(result.yaml_path)
        if with_iiwa:
            feasible = feasible_poses(task, seed=args.seed)
            print(f"{name}: benchmark poses feasible by check_base_pose: "
                  + "; ".join(f"{r} {ids} of {len(task.robots[r])}" for r, ids in feasible.items()))
            task.robot_sampling["iiwa"] = iiwa_region(task, feasible)
            task.robot_start_q["iiwa"] = benchmark_start_q("iiwa")
            task.robots["iiwa"] = []
            task.robots["iiwa"] = sample_base_poses(task, "iiwa", args.iiwa_count, args.seed,
                                                      args.max_candidates)
            save_task(task, result.yaml_path)
        for check in check_start_goal(load_task(result.yaml_path)):
            if not check.valid:
                print(f"{name}: {check.robot} pose {check.pose_id}: start/goal state collides "
                      f"({(check.start_collisions + check.goal_collisions)[:2]})", file=sys.stderr)
        print(f"wrote {result.yaml_path.relative_to(ROOT)} and {result.bag_path.relative_to(ROOT)}: "
              + ", ".join(f"{r} {len(p)} poses" for r, p in task.robots.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
