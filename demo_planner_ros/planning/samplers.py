"""Where the planner's random targets come from (OMPL's state sampler).

`UniformSampler`: joint limits, fingers open (the `keypoint` planner and every placement state).
`DemonstrationGuidedSampler`: in a grasp state, inverse kinematics of the gripper onto the handle of
the object at a demonstrated in-hand pose perturbed by Gaussian noise on SE(3) (the thesis's extension);
when that IK fails, once more with the object turned (`retry_rotation_sigma`), then uniform. In a
placement state, part of its targets put the empty gripper on the way from the last release's contact
to the next grasp's (`transit_probability`, `HandPath`), the others are uniform.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np
import pinocchio as pin

from demo_planner_ros.geometry import interpolate_pose, perturb_pose, se3_from_xyzquat
from demo_planner_ros.planning.graph import ConstraintGraph, State, Transition
from demo_planner_ros.scene.ik import InverseKinematics
from demo_planner_ros.scene.robots import Robot

# Seed provider: the planner returns a configuration near which to start IK for a gripper target.
SeedFor = Callable[[State, pin.SE3], "np.ndarray | None"]


class Sampler(Protocol):
    def sample(self, state: State, rng: np.random.Generator, seed_for: SeedFor | None = None) -> np.ndarray:
        ...


class UniformSampler:
    """Uniform over the robot's joint limits, fingers open.

    With probability `branch_probability`, a sample takes `branch_of`'s signs on the robot's branch
    joints (`Robot.keep_branch`): it stays on the start configuration's IK branch, where the start's
    tree is, instead of growing trees towards the other seven of a 7-DoF arm."""

    def __init__(self, robot: Robot, branch_of: np.ndarray | None = None, branch_probability: float = 0.0):
        self.robot = robot
        self.branch_of = branch_of
        self.branch_probability = branch_probability

    def sample(self, state: State, rng: np.random.Generator, seed_for: SeedFor | None = None) -> np.ndarray:
        q = self.robot.random_configuration(rng)
        if self.branch_probability and self.robot.spec.branch_joints and rng.random() < self.branch_probability:
            self.robot.keep_branch(q, self.branch_of)
        return q


@dataclass(frozen=True)
class GuidedSamplingParams:
    # m, sigma of guided targets. Not tighter for narrow passages: on the real tunnel recording
    # (gtamp_tunnel_0, poses 0-9, seeds 1-3, side by side) 0.1 / 0.05 took 1.49 / 1.66x the
    # iterations on the iiwa and 1.25 / 1.96x on the UR5, 0.90 / 0.78x on the Panda
    # (geometric means; docs/results/gtamp_side_by_side_s20/guided_sigma).
    translation_sigma: float = 0.2
    rotation_sigma: float = float(np.deg2rad(1.0))  # rad
    # A random target need not be exact: a short descent from a nearby node is enough and cheap.
    ik_iterations: int = 30
    ik_translation_tolerance: float = 5e-3
    ik_rotation_tolerance: float = 2e-2
    # `IkParams.stall_window` of these descents: 10 instead of 20 saved 40 % of their steps and was
    # level in the planner (docs/results/ik_stall.md, 120 runs side by side).
    ik_stall_window: int = 20
    # Following the demonstration from a node: the target is the demonstrated pose this far along
    # the demonstrated path (either way) from the one nearest the node's object, with small noise.
    follow_distance: float = 0.12            # m of demonstrated object travel
    follow_translation_sigma: float = 0.005  # m
    follow_rotation_sigma: float = float(np.deg2rad(1.0))
    # rad; when IK finds no grasp at a guided target, one more try at the same position with the
    # object's rotation perturbed this much, before the uniform fallback (0: off). Where no grasp can
    # hold the object as the demonstration did (the iiwa at the shelf's entrance, tools/carry_reach.py)
    # a turned object often can. iiwa shelf_2 / shelf_3, 25 runs each side by side: median iterations
    # 0.63x / 0.46x with 0.7, 0.56x / 1.08x with 0.35; Panda and UR5 shelf_2 / shelf_3 0.81-0.92x,
    # median time 0.89-1.11x (docs/results/bench_13_retry).
    retry_rotation_sigma: float = 0.7
    # Probability that a placement-state target is a hand-path target: the gripper somewhere on the
    # straight line from where the hand last let go (a release's contact, or the start) to where it
    # next takes hold (the next pick's contact, or back to the start), perturbed, by IK from the
    # node nearest it. The demonstration fixes those contacts; between them the arm moves without
    # an object, and in a shelf it has to back out of a compartment first, which uniform targets
    # rarely ask of it (the iiwa's shelf_3 runs that wait in placement_1, docs/results/bench_13_vturn).
    # Fixed arms only (planner.plan_problem). 0.3 against 0, side by side, bundled shelf_2 / shelf_3,
    # poses 0-4: iiwa (seeds 1-8) geometric mean iterations 0.93 / 0.66 (log s.e. 0.14 / 0.17),
    # median time 0.87 / 0.85x, shelf_3 p90 14.2 -> 10.5 s; Panda and UR5 (seeds 6-13) 0.76-1.02,
    # median time 0.89-1.04x; every run solved (docs/results/transit).
    transit_probability: float = 0.3
    transit_translation_sigma: float = 0.05   # m
    transit_rotation_sigma: float = 0.2       # rad


@dataclass(frozen=True)
class HandPath:
    """Where the empty gripper comes from (`starts`) and goes to (`ends`) in one placement stage:
    the contacts of the releases into it and of the grasps out of it (one per handle), or the
    start configuration's gripper pose before the first pick and after the last release."""

    starts: tuple[pin.SE3, ...]
    ends: tuple[pin.SE3, ...]


def hand_paths(graph: ConstraintGraph, contact_pose: Callable[[Transition], pin.SE3],
               start_gripper: pin.SE3) -> list[HandPath]:
    """One `HandPath` per placement stage of the graph."""
    releases: dict[int, list[pin.SE3]] = {}
    grasps: dict[int, list[pin.SE3]] = {}
    for transition in graph.transitions:
        if transition.kind == "release":
            releases.setdefault(transition.step + 1, []).append(contact_pose(transition))
        else:
            grasps.setdefault(transition.step, []).append(contact_pose(transition))
    return [HandPath(tuple(releases.get(p.step, [start_gripper])), tuple(grasps.get(p.step, [start_gripper])))
            for p in graph.placements]


class DemonstrationGuidedSampler:
    """Grasp-state targets near the demonstrated in-hand poses of each pick; placement-state targets
    on the hand's way between the demonstration's contacts (`hand_paths`) or uniform."""

    def __init__(self, uniform: UniformSampler, ik: InverseKinematics,
                 in_hand_poses: list[np.ndarray], params: GuidedSamplingParams | None = None,
                 transit_paths: list[HandPath] | None = None):
        """in_hand_poses[j]: (k, 7) world poses x y z qx qy qz qw of the object held in pick j.
        transit_paths[k]: where the gripper comes from and goes to in placement stage k (`hand_paths`),
        for the transit targets."""
        self.uniform = uniform
        self.params = params or GuidedSamplingParams()
        self.ik = InverseKinematics(ik.robot, replace(
            ik.params, max_iterations=self.params.ik_iterations,
            translation_tolerance=self.params.ik_translation_tolerance,
            rotation_tolerance=self.params.ik_rotation_tolerance, stall_window=self.params.ik_stall_window))
        self.in_hand_poses = [np.asarray(p, dtype=float) for p in in_hand_poses]
        # The same poses as SE3, made once: the search draws one for every guided target and follow.
        self._in_hand_se3 = [[se3_from_xyzquat(x) for x in p] for p in self.in_hand_poses]
        # Object travel along each demonstrated carry, from its first in-hand pose.
        self._arc_length = [np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p[:, :3], axis=0), axis=1))]
                            if len(p) else np.zeros(0) for p in self.in_hand_poses]
        self.transit_paths = transit_paths
        self.guided = 0
        self.fallbacks = 0
        self.transits = 0

    def _carry(self, state: State) -> np.ndarray | None:
        """The demonstrated in-hand poses of the grasp state's pick, None when there are none."""
        poses = self.in_hand_poses[state.step] if state.step < len(self.in_hand_poses) else None
        return poses if poses is not None and len(poses) else None

    def target_object_pose(self, state: State, rng: np.random.Generator) -> pin.SE3 | None:
        poses = self._carry(state)
        if poses is None:
            return None
        demonstrated = self._in_hand_se3[state.step][rng.integers(len(poses))]
        return perturb_pose(demonstrated, rng, self.params.translation_sigma, self.params.rotation_sigma)

    def follow_target(self, state: State, object_pose: pin.SE3, rng: np.random.Generator) -> pin.SE3 | None:
        """Where the demonstration takes the held object next from `object_pose`: the demonstrated
        pose `follow_distance` further along (or back along, at random: trees grow from both ends of
        a carry) from the demonstrated pose nearest to it, slightly perturbed."""
        poses = self._carry(state)
        if poses is None:
            return None
        arc = self._arc_length[state.step]
        nearest = int(np.argmin(np.sum((poses[:, :3] - object_pose.translation) ** 2, axis=1)))
        wanted = arc[nearest] + (self.params.follow_distance if rng.random() < 0.5 else -self.params.follow_distance)
        index = int(np.clip(np.searchsorted(arc, wanted), 0, len(poses) - 1))
        return perturb_pose(self._in_hand_se3[state.step][index], rng, self.params.follow_translation_sigma,
                            self.params.follow_rotation_sigma)

    def sample(self, state: State, rng: np.random.Generator, seed_for: SeedFor | None = None) -> np.ndarray:
        if state.is_grasp:
            object_pose = self.target_object_pose(state, rng)
            if object_pose is not None:
                q = self._grasp_at(state, object_pose, rng, seed_for)
                if q is None and self.params.retry_rotation_sigma:
                    turned = perturb_pose(object_pose, rng, 0.0, self.params.retry_rotation_sigma)
                    q = self._grasp_at(state, turned, rng, seed_for)
                if q is not None:
                    self.guided += 1
                    self.uniform.robot.open_fingers(q)
                    return q
            self.fallbacks += 1
        elif self.transit_paths and self.params.transit_probability and rng.random() < self.params.transit_probability:
            q = self._transit_target(state, rng, seed_for)
            if q is not None:
                self.transits += 1
                self.uniform.robot.open_fingers(q)
                return q
        return self.uniform.sample(state, rng)

    def _transit_target(self, state: State, rng: np.random.Generator, seed_for: SeedFor | None) -> np.ndarray | None:
        path = self.transit_paths[state.step]
        start = path.starts[rng.integers(len(path.starts))]
        end = path.ends[rng.integers(len(path.ends))]
        gripper = perturb_pose(interpolate_pose(start, end, rng.random()), rng,
                               self.params.transit_translation_sigma, self.params.transit_rotation_sigma)
        seed = seed_for(state, gripper) if seed_for is not None else None
        return self.ik.solve(gripper, rng, seed_q=seed, restarts=0 if seed is not None else 1)

    def _grasp_at(self, state: State, object_pose: pin.SE3, rng: np.random.Generator,
                  seed_for: SeedFor | None) -> np.ndarray | None:
        target = object_pose * state.grasp.handle.placement
        seed = seed_for(state, target) if seed_for is not None else None
        return self.ik.solve(target, rng, seed_q=seed, restarts=0 if seed is not None else 1)
