"""Where the planner's random targets come from (OMPL's state sampler).

`UniformSampler`: joint limits, fingers open (the `keypoint` planner and every placement state).
`DemonstrationGuidedSampler`: in a grasp state, inverse kinematics of the gripper onto the handle of
the object at a demonstrated in-hand pose perturbed by Gaussian noise on SE(3); uniform when that IK
fails (the thesis's extension).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np
import pinocchio as pin

from demo_planner_ros.geometry import perturb_pose, se3_from_xyzquat
from demo_planner_ros.planning.graph import State
from demo_planner_ros.scene.ik import IkParams, InverseKinematics

# Seed provider: the planner returns a configuration near which to start IK for a gripper target.
SeedFor = Callable[[State, pin.SE3], "np.ndarray | None"]


class Sampler(Protocol):
    def sample(self, state: State, rng: np.random.Generator, seed_for: SeedFor | None = None) -> np.ndarray:
        ...


@dataclass
class UniformSampler:
    lower: np.ndarray
    upper: np.ndarray
    fixed: dict[int, float]            # q index -> value (finger joints open)

    def sample(self, state: State, rng: np.random.Generator, seed_for: SeedFor | None = None) -> np.ndarray:
        q = rng.uniform(self.lower, self.upper)
        for index, value in self.fixed.items():
            q[index] = value
        return q


@dataclass
class GuidedSamplingParams:
    translation_sigma: float = 0.2           # m
    rotation_sigma: float = np.deg2rad(1.0)  # rad
    # A random target need not be exact: a short descent from a nearby node is enough and cheap.
    ik_iterations: int = 30
    ik_translation_tolerance: float = 5e-3
    ik_rotation_tolerance: float = 2e-2


class DemonstrationGuidedSampler:
    """Grasp-state targets near the demonstrated in-hand poses of each pick."""

    def __init__(self, uniform: UniformSampler, ik: InverseKinematics,
                 in_hand_poses: list[np.ndarray], params: GuidedSamplingParams | None = None):
        """in_hand_poses[j]: (k, 7) world poses x y z qx qy qz qw of the object held in pick j."""
        self.uniform = uniform
        self.params = params or GuidedSamplingParams()
        self.ik = InverseKinematics(ik.robot, IkParams(
            max_iterations=self.params.ik_iterations,
            translation_tolerance=self.params.ik_translation_tolerance,
            rotation_tolerance=self.params.ik_rotation_tolerance))
        self.ik.stats = ik.stats           # one IK account for the planner's profile
        self.in_hand_poses = [np.asarray(p, dtype=float) for p in in_hand_poses]
        self.guided = 0
        self.fallbacks = 0

    def target_object_pose(self, state: State, rng: np.random.Generator) -> pin.SE3 | None:
        poses = self.in_hand_poses[state.step] if state.step < len(self.in_hand_poses) else None
        if poses is None or len(poses) == 0:
            return None
        demonstrated = se3_from_xyzquat(poses[rng.integers(len(poses))])
        return perturb_pose(demonstrated, rng, self.params.translation_sigma, self.params.rotation_sigma)

    def sample(self, state: State, rng: np.random.Generator, seed_for: SeedFor | None = None) -> np.ndarray:
        if state.is_grasp:
            object_pose = self.target_object_pose(state, rng)
            if object_pose is not None:
                target = object_pose * state.grasp.handle.placement
                seed = seed_for(state, target) if seed_for is not None else None
                q = self.ik.solve(target, rng, seed_q=seed, restarts=0 if seed is not None else 1)
                if q is not None:
                    self.guided += 1
                    for index, value in self.uniform.fixed.items():
                        q[index] = value
                    return q
            self.fallbacks += 1
        return self.uniform.sample(state, rng)
