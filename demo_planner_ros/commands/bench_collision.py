"""`demo-planner bench-collision`: collision-check and IK speed per robot on a task (default shelf_3).

For each robot, in one process, side by side: checks per second of a single configuration
(narrow phase over every pair, `pin.computeCollisions`), of a batch through a plain `GeometryPool`
and through an AABB-tree broad-phase pool (1 and 2 threads), and of the planner's own check
(`StateValidityChecker.is_valid`: a naive broad phase, one configuration a call); the time of the
planner's check and of the tree pool's on search-like segments; IK success rate and time per solve.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import pinocchio as pin

from demo_planner_ros.scene.ik import InverseKinematics
from demo_planner_ros.scene.joint_space import interpolate
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import load_task


def bench_robot(task, robot: str, pose_id: int, n: int, n_ik: int, seed: int) -> dict:
    scene = Scene(task, robot, pose_id)
    checker = scene.checker(0)
    rng = np.random.default_rng(seed)
    q = np.stack([scene.robot.random_configuration(rng) for _ in range(n)])
    batch = np.asfortranarray(q.T)

    start = time.perf_counter()
    single = np.array([pin.computeCollisions(checker.model, checker.data, checker.geometry_model,
                                             checker.geometry_data, qi, True) for qi in q])
    t_single = time.perf_counter() - start

    pool = pin.GeometryPool(checker.model, checker.geometry_model, 1)
    start = time.perf_counter()
    pooled = pin.computeCollisionsInParallel(1, pool, batch, True, False)
    t_pool = time.perf_counter() - start

    tree_pool = pin.BroadPhaseManagerPool_DynamicAABBTreeCollisionManager(checker.model, checker.geometry_model, 1)
    start = time.perf_counter()
    tree = pin.computeCollisionsInParallel(1, tree_pool, batch, True, False)
    t_tree = time.perf_counter() - start

    tree_pool2 = pin.BroadPhaseManagerPool_DynamicAABBTreeCollisionManager(checker.model, checker.geometry_model, 2)
    start = time.perf_counter()
    tree2 = pin.computeCollisionsInParallel(2, tree_pool2, batch, True, False)
    t_tree2 = time.perf_counter() - start

    start = time.perf_counter()
    planner = np.array([not checker.is_valid(qi) for qi in q])
    t_planner = time.perf_counter() - start

    agree = all(np.array_equal(single, other) for other in (pooled, tree, tree2, planner))

    # What the search checks: segments 0.6 rad long from valid configurations, 0.03 rad apart, up to
    # their first collision; the planner's check against the tree pool's batch that stops there too.
    segments = []
    while len(segments) < n // 8:
        q0 = scene.robot.random_configuration(rng)
        if checker.is_valid(q0):
            direction = rng.normal(0.0, 1.0, len(q0))
            direction[list(scene.robot.finger_q_indices)] = 0.0
            q1 = np.clip(q0 + 0.6 * direction / np.linalg.norm(direction), scene.robot.lower, scene.robot.upper)
            segments.append(interpolate(q0, q1, 0.03, include_start=False))
    start = time.perf_counter()
    tree_first = [pin.computeCollisionsInParallel(1, tree_pool, np.asfortranarray(x.T), True, True) for x in segments]
    t_tree_segments = time.perf_counter() - start
    start = time.perf_counter()
    planner_first = [checker.first_invalid_index(x) for x in segments]
    t_planner_segments = time.perf_counter() - start
    agree = agree and planner_first == [int(np.argmax(h)) if h.any() else None for h in tree_first]

    ik = InverseKinematics(scene.robot)
    targets = [scene.robot.gripper_pose(scene.robot.random_configuration(rng)) for _ in range(n_ik)]
    errors = []
    for target in targets:
        solution = ik.solve(target, rng, restarts=4)
        if solution is not None:
            reached = scene.gripper_pose(solution)
            errors.append(np.linalg.norm(pin.log6(reached.actInv(target)).vector))
    return {
        "robot": robot, "pairs": checker.num_pairs, "colliding_share": float(single.mean()),
        "single_per_s": n / t_single, "batch_geometry_pool_per_s": n / t_pool,
        "batch_tree_pool_per_s": n / t_tree, "batch_tree_pool_2_threads_per_s": n / t_tree2,
        "planner_check_per_s": n / t_planner, "segments_planner_over_tree": t_planner_segments / t_tree_segments,
        "answers_agree": agree,
        "ik_success_rate": ik.stats.success_rate, "ik_ms_per_solve": 1e3 * ik.stats.seconds / ik.stats.calls,
        "ik_max_error": float(max(errors)) if errors else None,
    }


def run(args: argparse.Namespace) -> int:
    task = load_task(args.task)
    rows = [bench_robot(task, r.strip(), args.robot_pose, args.configurations, args.ik_targets, args.seed)
            for r in args.robots.split(",") if r.strip()]
    if args.json:
        print(json.dumps({"task": task.name, "robot_pose": args.robot_pose, "rows": rows}, indent=2))
        return 0
    print(f"task {task.name}, robot pose {args.robot_pose}, {args.configurations} random configurations per "
          f"robot (collision checks per second; ratios against the single narrow-phase check)")
    header = (f"{'robot':<7} {'pairs':>5} {'coll.':>6} {'single':>9} {'pool':>9} {'tree':>9} {'tree 2T':>9} "
              f"{'planner':>9} {'x tree':>6} {'seg t':>6} {'agree':>5} {'IK ok':>6} {'IK ms':>6}")
    print(header)
    for r in rows:
        print(f"{r['robot']:<7} {r['pairs']:>5} {r['colliding_share']:>6.2f} {r['single_per_s']:>9.0f} "
              f"{r['batch_geometry_pool_per_s']:>9.0f} {r['batch_tree_pool_per_s']:>9.0f} "
              f"{r['batch_tree_pool_2_threads_per_s']:>9.0f} {r['planner_check_per_s']:>9.0f} "
              f"{r['planner_check_per_s'] / r['batch_tree_pool_per_s']:>6.2f} "
              f"{r['segments_planner_over_tree']:>6.2f} {str(r['answers_agree']):>5} "
              f"{r['ik_success_rate']:>6.2f} {r['ik_ms_per_solve']:>6.2f}")
    print("single = pin.computeCollisions per configuration; pool = computeCollisionsInParallel with a "
          "GeometryPool (1 thread); tree / tree 2T = with an AABB-tree broad-phase pool, 1 / 2 threads; "
          "planner = the planner's is_valid one at a time (naive broad phase); x tree = planner / tree; "
          "seg t = time of the planner's check / the tree pool's on search-like segments up to their first "
          "collision; IK: 5 tries per target")
    return 0
