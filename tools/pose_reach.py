#!/usr/bin/env python3
"""Can the robot at a base pose do a task's grasps and releases at all, whatever the planner?

For every grasp and release transition (the demonstration's placements, as the planner sees them)
and every handle, a bounded least-squares IK (scipy, joint limits as bounds, from `--starts` random
starts, collisions ignored) gives the smallest distance the gripper stays from the handle: above
1 mm the handle is out of the arm's reach. Among the starts that reach it, the share whose
configuration is collision-free in the transition's placement state says whether reaching it always
collides. A pick can be done only through a handle that serves its grasp and its release.

    .venv/bin/python tools/pose_reach.py --task gtamp_shelf_2 --robot panda --poses 0-10
"""

from __future__ import annotations

import argparse
import collections

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares

from demo_planner_ros.benchmark.runner import parse_int_set
from demo_planner_ros.planning.graph import ConstraintGraph
from demo_planner_ros.planning.problem import build_problem, load_demonstration
from demo_planner_ros.planning.rrt import RrtParams
from demo_planner_ros.planning.transitions import TransitionSampler
from demo_planner_ros.scene.ik import InverseKinematics
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import load_task

REACHED_M = 1e-3        # a gripper this close to the handle has reached it (the IK's own tolerance is 0.1 mm)
ROTATION_WEIGHT = 0.1   # m per rad in the residual: 1 deg weighs like 1.7 mm


def reach(ik: InverseKinematics, target: pin.SE3, rng: np.random.Generator, starts: int,
          accept) -> tuple[float, int, int, collections.Counter]:
    """(smallest translation miss in m over starts that also meet the rotation within 1 deg (inf if
    none does), smallest rotation miss in rad, starts that reached, of those collision-free,
    colliding pairs)."""
    robot = ik.robot
    active = np.array([i for i in range(robot.model.nq) if i not in set(robot.finger_q_indices)])
    lower, upper = robot.lower[active], robot.upper[active]
    template = robot.start_configuration()

    def configuration(x):
        q = template.copy()
        q[active] = x
        return q

    def residual(x):
        error = pin.log6(target.actInv(ik.gripper_pose(configuration(x)))).vector
        return np.r_[error[:3], ROTATION_WEIGHT * error[3:]]

    best, best_rotation, reached, free, pairs = np.inf, np.inf, 0, 0, collections.Counter()
    for _ in range(starts):
        fit = least_squares(residual, rng.uniform(lower, upper), bounds=(lower, upper), xtol=1e-10,
                            ftol=1e-12, max_nfev=400)
        q = configuration(fit.x)
        miss = target.actInv(ik.gripper_pose(q))
        rotation = float(np.linalg.norm(pin.log3(miss.rotation)))
        best_rotation = min(best_rotation, rotation)
        if rotation > np.deg2rad(1.0):
            continue
        distance = float(np.linalg.norm(miss.translation))
        best = min(best, distance)
        if distance <= REACHED_M:
            reached += 1
            collisions = accept(q)
            if not collisions:
                free += 1
            else:
                pairs[collisions[0]] += 1
    return best, best_rotation, reached, free, pairs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", required=True)
    parser.add_argument("--robot", required=True)
    parser.add_argument("--poses", type=parse_int_set, default=[0])
    parser.add_argument("--starts", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--picks", type=parse_int_set, default=None, help="only these picks (default all)")
    args = parser.parse_args()
    task = load_task(args.task)
    print(f"{args.task} {args.robot}: best miss of a handle over {args.starts} least-squares starts "
          "(collisions ignored); reached = within 1 mm and 1 deg; free = of those, collision-free")
    for pose in args.poses:
        scene = Scene(task, args.robot, pose)
        problem = build_problem(scene, load_demonstration(None, scene))
        graph = ConstraintGraph(problem.scene, problem.picks)
        ik = InverseKinematics(problem.scene.robot)
        sampler = TransitionSampler(graph, ik, resolution=RrtParams().resolution)   # for contact_pose only
        rng = np.random.default_rng(args.seed)
        verdicts = []
        for j in (args.picks if args.picks is not None else range(graph.num_picks)):
            per_handle = collections.defaultdict(dict)
            for transition in (t for t in graph.transitions if t.step == j):
                checker = graph.checker(transition.placement)
                target = sampler.contact_pose(transition, problem.scene.start_configuration())
                per_handle[transition.grasp.grasp.handle.name][transition.kind] = reach(
                    ik, target, rng, args.starts, lambda q, c=checker: c.collisions(q)[:1])
            lines, doable = [], False
            for handle, ends in per_handle.items():
                words = []
                for kind in ("grasp", "release"):
                    best, best_rotation, reached, free, pairs = ends[kind]
                    word = (f"{kind} {best * 1000:.1f} mm" if np.isfinite(best)
                            else f"{kind} misses by >= {np.rad2deg(best_rotation):.0f} deg")
                    if reached:
                        word += f", {free}/{reached} free"
                        if not free:
                            word += f" ({' - '.join(pairs.most_common(1)[0][0])})"
                    words.append(word)
                doable |= all(ends[k][3] > 0 for k in ("grasp", "release"))
                lines.append(f"    {handle}: {'; '.join(words)}")
            verdicts.append(doable)
            print(f"pose {pose} pick {j} ({graph.picked_object(j)}): "
                  f"{'a handle serves both ends' if doable else 'NO handle serves both ends'}")
            print("\n".join(lines), flush=True)
        print(f"pose {pose}: {'doable' if all(verdicts) else 'not doable'} at the contacts", flush=True)


if __name__ == "__main__":
    main()
