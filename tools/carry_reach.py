#!/usr/bin/env python3
"""Can the robot hold the object where the demonstration carried it? Per pick and handle, along
the demonstrated in-hand poses.

For every `--every`-th demonstrated in-hand pose of a pick and every handle of the picked object,
the planner's IK (from `--starts` random starts, 2 restarts each) looks for a configuration that
holds the object there and is collision-free in that grasp state. The table gives how many starts
found one. A stretch of zeros in every handle's column means no grasp can follow the demonstrated
carry there: the planner's guided targets (IK onto those poses) fail and the path has to leave the
demonstration (another orientation, height or handle) through uniform sampling alone.

    .venv/bin/python tools/carry_reach.py --task shelf_2 --robot iiwa --robot-pose 0 --pick 0
"""

from __future__ import annotations

import argparse

import numpy as np

from demo_planner_ros.geometry import se3_from_xyzquat
from demo_planner_ros.planning.graph import ConstraintGraph
from demo_planner_ros.planning.problem import build_problem, load_demonstration
from demo_planner_ros.scene.ik import InverseKinematics
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import load_task


def carry_reach(scene: Scene, pick: int, every: int, starts: int, seed: int) -> tuple[list[str], list[tuple]]:
    """(handle names, rows of (pose index, object xyz, collision-free IK count per handle))."""
    problem = build_problem(scene, load_demonstration(None, scene))
    if not 0 <= pick < len(problem.picks):
        raise SystemExit(f"--pick {pick}: the demonstration has picks 0-{len(problem.picks) - 1}")
    graph = ConstraintGraph(scene, problem.picks)
    ik = InverseKinematics(scene.robot)
    rng = np.random.default_rng(seed)
    poses = problem.in_hand_poses[pick]
    states = graph.grasps[pick]
    rows = []
    for index in range(0, len(poses), every):
        counts = []
        for state in states:
            checker = graph.checker(state)
            target = se3_from_xyzquat(poses[index]) * state.grasp.handle.placement
            counts.append(sum(ik.solve(target, rng, restarts=2, accept=checker.is_valid) is not None
                              for _ in range(starts)))
        rows.append((index, poses[index, :3], counts))
    return [s.grasp.handle.name for s in states], rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", required=True)
    parser.add_argument("--robot")
    parser.add_argument("--robot-pose", type=int, default=0)
    parser.add_argument("--pick", type=int, default=0)
    parser.add_argument("--every", type=int, default=4, help="every k-th demonstrated in-hand pose")
    parser.add_argument("--starts", type=int, default=6)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    scene = Scene(load_task(args.task), args.robot, args.robot_pose)
    handles, rows = carry_reach(scene, args.pick, args.every, args.starts, args.seed)
    print(f"{args.task} {scene.robot.spec.name} pose {args.robot_pose} pick {args.pick}: collision-free IK "
          f"holding the object at its demonstrated pose, of {args.starts} starts")
    width = max(len(h) for h in handles)
    print(f"{'pose':>4}  {'object x y z [m]':<20} " + " ".join(f"{h:>{width}}" for h in handles))
    for index, xyz, counts in rows:
        print(f"{index:>4}  {' '.join(f'{v:6.2f}' for v in xyz):<20} " + " ".join(f"{c:>{width}}" for c in counts))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
