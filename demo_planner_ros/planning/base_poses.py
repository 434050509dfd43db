"""Robot base poses from which a task can be done: the start and goal configurations are
collision-free and every pick's grasp and release has an executable transition (IK onto some
handle, approach and lift all collision-free) and, for tasks with `straight_carries`, every carry
can slide straight from its grasp to its release."""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from demo_planner_ros.planning.graph import ConstraintGraph
from demo_planner_ros.planning.reachability import ReachabilityParams, find_pick_transitions
from demo_planner_ros.planning.rrt import RrtParams
from demo_planner_ros.planning.tracking import straight_carry_reach
from demo_planner_ros.planning.transitions import TransitionSampler
from demo_planner_ros.scene.ik import InverseKinematics
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import Task, TaskError


@dataclass
class PoseCheck:
    ok: bool
    reason: str


def with_base_pose(task: Task, robot: str, pose: pin.SE3) -> Task:
    """A copy of the task whose only base pose for `robot` is `pose`."""
    trial = copy.copy(task)
    trial.robots = dict(task.robots)
    trial.robots[robot] = [pose]
    return trial


# The stored base poses of the bundled tasks were drawn and checked this way (one handle after the
# other, 15 attempts per handle and end); `sample-poses` and `--check` reproduce them with it.
POSE_CHECK_ATTEMPTS = 15
POSE_CHECK_ORDER = "handle_by_handle"


def check_base_pose(task: Task, robot: str, pose: pin.SE3, rng: np.random.Generator,
                    attempts_per_end: int = POSE_CHECK_ATTEMPTS) -> PoseCheck:
    """Whether the robot at `pose` can start, end, and do every grasp and release of the task."""
    scene = Scene(with_base_pose(task, robot, pose), robot, 0)
    graph = ConstraintGraph(scene)
    q0 = scene.start_configuration()
    for name, state in (("start", graph.start_state), ("goal", graph.goal_state)):
        checker = graph.checker(state)
        if not checker.is_valid(q0):
            return PoseCheck(False, f"{name} configuration in collision: {checker.collisions(q0)[:2]}")
    ik = InverseKinematics(scene.robot)
    sampler = TransitionSampler(graph, ik, resolution=RrtParams().resolution)
    reachability = ReachabilityParams(attempts=attempts_per_end, order=POSE_CHECK_ORDER)
    for j in range(graph.num_picks):
        _, why = find_pick_transitions(graph, sampler, j, rng, reachability, q0)
        if why is not None and sampler.allow_fallback_approach(j):     # as the planner's check does
            _, why = find_pick_transitions(graph, sampler, j, rng, reachability, q0)
        if why is not None:
            return PoseCheck(False, why)
    if task.straight_carries:
        for j in range(graph.num_picks):
            reach = straight_carry_reach(graph, j, ik, rng)
            if reach < 1.0:
                return PoseCheck(False, f"pick {j} ({graph.picked_object(j)}): no handle carries it straight "
                                        f"to its release (at best {reach:.0%} of the way)")
    return PoseCheck(True, "ok")


def sample_base_poses(task: Task, robot: str, count: int, seed: int, max_candidates: int = 400,
                      log=None) -> list[pin.SE3]:
    """Draw `count` valid base poses uniformly in the task's sampling region (seeded)."""
    region = task.robot_sampling.get(robot)
    if region is None:
        raise TaskError(f"task {task.name}: robot {robot} has no sampling region (robots.{robot}.sampling)")
    rng = np.random.default_rng(seed)
    found: list[pin.SE3] = []
    for candidate in range(max_candidates):
        x, y, z, yaw = (rng.uniform(*region[k]) for k in ("x", "y", "z", "yaw"))
        pose = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, yaw), np.array([x, y, z]))
        check = check_base_pose(task, robot, pose, rng)
        if log is not None:
            log(f"candidate {candidate}: ({x:.3f}, {y:.3f}, {z:.3f}, yaw {yaw:.3f}) "
                f"{'accepted' if check.ok else 'rejected: ' + check.reason}")
        if check.ok:
            found.append(pose)
            if len(found) == count:
                return found
    raise TaskError(f"task {task.name}: only {len(found)} of {count} base poses found for {robot} "
                    f"in {max_candidates} candidates; widen robots.{robot}.sampling")
