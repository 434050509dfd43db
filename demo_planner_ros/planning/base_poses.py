"""Robot base poses from which a task can be done: the start and goal configurations are
collision-free and every pick's grasp and release has an executable transition (IK onto some
handle, approach and lift all collision-free); for tasks with `straight_carries`, every carry can
slide straight from its grasp to its release; and a pick whose object rests in a passage (the
tunnel) at one end has a handle that grasps it at both ends and slides it straight out of the
passage towards the other end. A pose that fails is taken as one the task cannot be done from: the
checks are strict (a curved way out is not looked for), which costs a sampled pose, not a run."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from demo_planner_ros.planning.graph import ConstraintGraph
from demo_planner_ros.planning.reachability import ReachabilityParams, find_pick_transitions
from demo_planner_ros.planning.rrt import RrtParams
from demo_planner_ros.planning.tracking import TrackingParams, straight_carry_reach, track
from demo_planner_ros.planning.transitions import TransitionSampler
from demo_planner_ros.scene.collision import StateValidityChecker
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
    for j in range(graph.num_picks):
        exits = passage_exits(graph, j)
        if exits:
            handle, why = passage_handle(graph, j, exits, ik, rng, attempts_per_end)
            if handle is None:
                return PoseCheck(False, why)
    return PoseCheck(True, "ok")


# Slides out of a passage: 5 mm IK steps, joints checked every 0.01 rad, a step of more than 0.15
# rad on a joint is a jump to another IK branch; from 3 mm above the placement (placements touch
# their support).
SLIDE_STEP = 0.005
SLIDE_RESOLUTION = 0.01
SLIDE_MAX_JOINT_JUMP = 0.15
SLIDE_LIFT = 0.003
# IK restarts per attempt at a pick's end (the transition sampler's IK has its own budget).
PASSAGE_IK_RESTARTS = 3


def passage_exits(graph: ConstraintGraph, pick: int) -> dict[str, np.ndarray]:
    """For each end of a pick ("pick", "release") where its object rests in a passage: the world
    vector that slides it out along the passage's axis, towards the side of the other end, until
    the object's bounding sphere clears the passage's slab."""
    scene = graph.scene
    radius = float(np.linalg.norm(scene.object_types[graph.picked_object(pick)].half_extents))
    ends = {end: pose.translation for end, pose in pick_ends(graph, pick).items()}
    exits = {}
    for piece in scene.furniture:
        passage = piece.passage
        if passage is None:
            continue
        for end, other in (("pick", "release"), ("release", "pick")):
            if end in exits or not passage.contains(ends[end]):
                continue
            x = float(passage.frame.actInv(ends[end])[0])
            side = 1.0 if passage.frame.actInv(ends[other])[0] >= x else -1.0
            distance = passage.half_extents[0] - side * x + radius
            exits[end] = side * distance * passage.frame.rotation[:, 0]
    return exits


def pick_ends(graph: ConstraintGraph, pick: int) -> dict[str, pin.SE3]:
    """Where the pick's object rests before ("pick") and after ("release") it."""
    scene, obj = graph.scene, graph.picked_object(pick)
    return {"pick": scene.object_pose(scene.stages[pick][obj]),
            "release": scene.object_pose(scene.stages[pick + 1][obj])}


def slides_out(q: np.ndarray, object_pose: pin.SE3, handle: pin.SE3, slide: np.ndarray, ik: InverseKinematics,
               checker: StateValidityChecker, rng: np.random.Generator) -> bool:
    """Whether the gripper at q, holding the object at object_pose through `handle`, moves it by
    `slide` on a straight line (tracked) without collision."""
    steps = max(1, math.ceil(float(np.linalg.norm(slide)) / SLIDE_STEP))
    start = object_pose.translation + np.array([0.0, 0.0, SLIDE_LIFT])
    end = pin.SE3(object_pose.rotation, start + slide)
    params = TrackingParams(translation_step=SLIDE_STEP, max_steps=steps, max_joint_jump=SLIDE_MAX_JOINT_JUMP)
    return len(track(q, end * handle, ik, checker, rng, SLIDE_RESOLUTION, params)) == steps


def passage_handle(graph: ConstraintGraph, pick: int, exits: dict[str, np.ndarray], ik: InverseKinematics,
                   rng: np.random.Generator, attempts: int) -> tuple[str | None, str]:
    """(a handle that grasps the pick's object collision-free at both ends and, from each end in a
    passage (`exits`, from `passage_exits`), slides it out, "") or (None, why none does), `attempts`
    IK tries per handle and end."""
    ends = pick_ends(graph, pick)
    for state in graph.grasps[pick]:
        checker = graph.checker(state)
        handle = state.grasp.handle.placement
        if all(_grasp_at_end(ends[end], handle, exits.get(end), ik, checker, rng, attempts) for end in ends):
            return state.grasp.handle.name, ""
    out = ", ".join(f"{end} towards {np.array2string(v, precision=2)} m" for end, v in exits.items())
    return None, (f"pick {pick} ({graph.picked_object(pick)}): no handle grasps it at both ends and slides it "
                  f"out of the passage ({out}) in {attempts} IK attempts per handle and end")


def _grasp_at_end(object_pose: pin.SE3, handle: pin.SE3, slide: np.ndarray | None, ik: InverseKinematics,
                  checker: StateValidityChecker, rng: np.random.Generator, attempts: int) -> bool:
    for _ in range(attempts):
        q = ik.solve(object_pose * handle, rng, restarts=PASSAGE_IK_RESTARTS, accept=checker.is_valid)
        if q is not None and (slide is None or slides_out(q, object_pose, handle, slide, ik, checker, rng)):
            return True
    return False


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
