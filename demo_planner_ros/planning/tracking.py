"""Steering by Cartesian tracking: move the gripper along a straight line in SE(3), one short IK
step at a time, each solved from the previous configuration.

A joint-space straight segment between two grasp configurations bends the held object's path; where
the object has millimetres to spare (a box sliding through a tunnel) only a motion that keeps the
object on its line gets through. Each step is a small joint motion on the same IK branch, checked as
a straight joint-space segment like any other edge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from demo_planner_ros.planning.graph import ConstraintGraph
from demo_planner_ros.scene.collision import StateValidityChecker
from demo_planner_ros.scene.ik import InverseKinematics


@dataclass(frozen=True)
class TrackingParams:
    translation_step: float = 0.02   # m of gripper travel per IK step
    rotation_step: float = 0.1       # rad of gripper rotation per IK step
    max_steps: int = 8               # steps per extension (about 16 cm)
    max_joint_jump: float = 0.3      # rad; a bigger step means IK left the branch


def track(q_from: np.ndarray, target: pin.SE3, ik: InverseKinematics, checker: StateValidityChecker,
          rng: np.random.Generator, resolution: float, params: TrackingParams | None = None) -> list[np.ndarray]:
    """Configurations moving the gripper from its pose at q_from towards `target` (world), stopping
    at the first step that fails IK, jumps, or collides; q_from itself is not included."""
    p = params or TrackingParams()
    start = ik.gripper_pose(q_from)
    twist = pin.log6(start.actInv(target)).vector
    # Rounding error may put an exact multiple of the step a hair above it (0.1 m / 0.02 m gave 6 steps).
    total = max(1, math.ceil(max(np.linalg.norm(twist[:3]) / p.translation_step,
                                 np.linalg.norm(twist[3:]) / p.rotation_step) - 1e-9))
    path: list[np.ndarray] = []
    q = q_from
    for i in range(1, min(total, p.max_steps) + 1):
        goal = start * pin.exp6(pin.Motion(twist * (i / total)))
        q_next = ik.solve(goal, rng, seed_q=q, restarts=0)
        if q_next is None or np.max(np.abs(ik.robot.space.difference(q, q_next))) > p.max_joint_jump:
            break
        if not checker.segment_valid(q, q_next, resolution):
            break
        path.append(q_next)
        q = q_next
    return path


def straight_carry_reach(graph: ConstraintGraph, pick: int, ik: InverseKinematics, rng: np.random.Generator,
                         lift: float = 0.005, step: float = 0.005, attempts: int = 10,
                         resolution: float = 0.01, max_joint_jump: float = 0.15) -> float:
    """Largest share (0..1) of the straight line between a pick's two placements, raised by `lift`,
    along which the gripper carries the object without collision (tracked in `step` long IK steps),
    over handles, directions (from the grasp or from the release) and `attempts` IK starts per end.
    1.0: some handle gets through."""
    scene = graph.scene
    obj = graph.picked_object(pick)
    a = scene.object_pose(scene.stages[pick][obj])
    b = scene.object_pose(scene.stages[pick + 1][obj])
    up = np.array([0.0, 0.0, lift])
    ends = (pin.SE3(a.rotation, a.translation + up), pin.SE3(a.rotation, b.translation + up))
    steps = max(1, math.ceil(np.linalg.norm(b.translation - a.translation) / step))
    params = TrackingParams(translation_step=step, max_steps=steps, max_joint_jump=max_joint_jump)
    best = 0.0
    for state in graph.grasps[pick]:
        checker = graph.checker(state)
        handle = state.grasp.handle.placement
        for start, end in (ends, ends[::-1]):
            for _ in range(attempts):
                q = ik.solve(start * handle, rng, restarts=3, accept=checker.is_valid)
                if q is None:
                    continue
                path = track(q, end * handle, ik, checker, rng, resolution, params)
                best = max(best, len(path) / steps)
                if best == 1.0:
                    return best
    return best
