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
from demo_planner_ros.planning.transitions import BaseSeed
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
    # A mobile robot (demo_guided with the demonstration's platform track, `PlatformGuide`): the share
    # of grasp-state targets whose base stands near where the demonstrated platform stood when the
    # object was at the drawn in-hand pose, the arm reaching by IK (base frozen) for that in-hand pose
    # moved with the base; and the share of placement-state targets whose base stands near the
    # demonstrated platform in that stage, the arm uniform. 0: off (the targets of the fixed arms).
    base_grasp_probability: float = 0.0
    base_transit_probability: float = 0.0
    # The share of the transitions onto and off the platform (`TransitionSampler.base_seed`) whose base
    # is parked near where the demonstrated platform stood at that release or grasp, with the noise
    # below (else the seed's or a uniform base, as for keypoint).
    base_transition_probability: float = 0.0
    base_translation_sigma: float = 0.1       # m, in x and y
    base_rotation_sigma: float = 0.1          # rad, about z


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


class PlatformGuide:
    """Where the demonstrated platform (the tray standing for a mobile robot's platform) stood, as
    planar poses (x, y, yaw), and the base configuration that puts the robot's platform there.

    picks[j]: (k, 3) the platform at each of pick j's in-hand poses (NaN where it was not seen);
    stages[k]: (m, 3) the platform over placement stage k's frames (its seen frames only).
    Only for a base of planar joints x, y, yaw (`PX`, `PY`, `RZ`, in that order): `for_robot` is None
    for other robots."""

    def __init__(self, base_q_indices: np.ndarray, platform_pose: Callable[[np.ndarray], pin.SE3],
                 q_start: np.ndarray, picks: list[np.ndarray], stages: list[np.ndarray]):
        self.base_q_indices = base_q_indices
        self._platform_pose = platform_pose
        self.picks = picks
        self.stages = stages
        # The platform's planar pose is the robot's root pose, then x and y along the root's axes, then
        # the yaw, then the platform's place on the base: its yaw is the base yaw plus a constant, its
        # position at base (x, y, yaw) the one at (0, 0, yaw) plus (x, y) turned by the root's yaw.
        zero = q_start.copy()
        zero[base_q_indices] = 0.0
        origin = platform_pose(zero)
        self._yaw_offset = float(np.arctan2(origin.rotation[1, 0], origin.rotation[0, 0]))
        zero[base_q_indices[0]] = 1.0
        along_x = platform_pose(zero).translation[:2] - origin.translation[:2]
        self._root_yaw = float(np.arctan2(along_x[1], along_x[0]))

    @staticmethod
    def planar(poses: np.ndarray) -> np.ndarray:
        """(k, 3) x, y, yaw of (k, 7) poses x y z qx qy qz qw (NaN rows stay NaN)."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 7)
        x, y, z, w = poses[:, 3], poses[:, 4], poses[:, 5], poses[:, 6]
        yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        return np.stack([poses[:, 0], poses[:, 1], yaw], axis=1)

    @classmethod
    def for_robot(cls, model: pin.Model, base_q_indices: np.ndarray, platform_pose: Callable[[np.ndarray], pin.SE3],
                  q_start: np.ndarray, track: np.ndarray, pick_frames: list[np.ndarray],
                  stage_frames: list[tuple[int, int]]) -> PlatformGuide | None:
        """From the demonstration's platform track (T, 7), the frames of each pick's in-hand poses and
        each placement stage's (first, last) frames; `platform_pose(q)`: the robot's platform at q."""
        if len(base_q_indices) != 3:
            return None
        kinds = [model.joints[j].shortname() for j in range(1, model.njoints)
                 if model.idx_qs[j] in {int(i) for i in base_q_indices}]
        if kinds != ["JointModelPX", "JointModelPY", "JointModelRZ"]:
            return None
        planar = cls.planar(track)
        picks = [planar[np.asarray(f, dtype=int)] for f in pick_frames]
        stages = []
        for first, last in stage_frames:
            rows = planar[first:last + 1] if last >= first else planar[:0]
            stages.append(rows[np.all(np.isfinite(rows), axis=1)])
        return cls(np.asarray(base_q_indices), platform_pose, q_start, picks, stages)

    def base_configuration(self, platform: np.ndarray, q: np.ndarray) -> np.ndarray:
        """q with its base joints set so that the platform stands at planar pose `platform` (its yaw
        the one nearest q's, a whole turn apart)."""
        bx, by, byaw = (int(i) for i in self.base_q_indices)
        yaw = platform[2] - self._yaw_offset
        yaw += 2.0 * np.pi * np.round((q[byaw] - yaw) / (2.0 * np.pi))
        out = q.copy()
        out[[bx, by, byaw]] = (0.0, 0.0, yaw)
        d = platform[:2] - self._platform_pose(out).translation[:2]
        c, s = np.cos(self._root_yaw), np.sin(self._root_yaw)
        out[bx], out[by] = c * d[0] + s * d[1], -s * d[0] + c * d[1]
        return out


def transition_base_seed(guide: PlatformGuide, params: GuidedSamplingParams) -> BaseSeed | None:
    """`TransitionSampler.base_seed` for a mobile robot: with probability `base_transition_probability`,
    the base parked near the demonstrated platform at the transition's moment (the first in-hand frame
    of a grasp, the last of a release), with `base_translation_sigma` / `base_rotation_sigma` noise."""
    if not params.base_transition_probability:
        return None

    def park(transition: Transition, q: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
        if rng.random() >= params.base_transition_probability or transition.step >= len(guide.picks):
            return None
        rows = guide.picks[transition.step]
        rows = rows[np.all(np.isfinite(rows), axis=1)]
        if not len(rows):
            return None
        demonstrated = rows[0] if transition.kind == "grasp" else rows[-1]
        wanted = demonstrated + np.r_[rng.normal(0.0, params.base_translation_sigma, 2),
                                      rng.normal(0.0, params.base_rotation_sigma)]
        return guide.base_configuration(wanted, q)

    return park


def _moved_with_base(pose: pin.SE3, old: np.ndarray, new: np.ndarray) -> pin.SE3:
    """`pose` carried rigidly by the planar motion taking planar pose `old` (x, y, yaw) to `new`."""
    def planar_se3(p: np.ndarray) -> pin.SE3:
        return pin.SE3(pin.utils.rotate("z", float(p[2])), np.array([p[0], p[1], 0.0]))
    return planar_se3(new) * planar_se3(old).inverse() * pose


class DemonstrationGuidedSampler:
    """Grasp-state targets near the demonstrated in-hand poses of each pick; placement-state targets
    on the hand's way between the demonstration's contacts (`hand_paths`) or uniform."""

    def __init__(self, uniform: UniformSampler, ik: InverseKinematics,
                 in_hand_poses: list[np.ndarray], params: GuidedSamplingParams | None = None,
                 transit_paths: list[HandPath] | None = None, platform: PlatformGuide | None = None):
        """in_hand_poses[j]: (k, 7) world poses x y z qx qy qz qw of the object held in pick j.
        transit_paths[k]: where the gripper comes from and goes to in placement stage k (`hand_paths`),
        for the transit targets. platform: the demonstrated platform's poses, for a mobile robot's
        base targets (`base_grasp_probability`, `base_transit_probability`)."""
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
        self.platform = platform
        self.based = 0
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
        if self.platform is not None:
            probability = self.params.base_grasp_probability if state.is_grasp else self.params.base_transit_probability
            if probability and rng.random() < probability:
                q = self._base_target(state, rng, seed_for)
                if q is not None:
                    self.based += 1
                    self.uniform.robot.open_fingers(q)
                    return q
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

    def _base_target(self, state: State, rng: np.random.Generator, seed_for: SeedFor | None) -> np.ndarray | None:
        """The base near the demonstrated platform, with noise; in a grasp state the arm by IK (base
        frozen) onto the drawn in-hand pose carried along with the base's offset from the
        demonstrated platform, in a placement state the arm uniform."""
        guide, params = self.platform, self.params
        if state.is_grasp:
            poses = self._carry(state)
            if poses is None or state.step >= len(guide.picks):
                return None
            k = int(rng.integers(len(poses)))
            demonstrated = guide.picks[state.step][k]
        else:
            rows = guide.stages[state.step] if state.step < len(guide.stages) else None
            if rows is None or not len(rows):
                return None
            demonstrated = rows[rng.integers(len(rows))]
        if not np.all(np.isfinite(demonstrated)):
            return None
        wanted = demonstrated + np.r_[rng.normal(0.0, params.base_translation_sigma, 2),
                                      rng.normal(0.0, params.base_rotation_sigma)]
        if not state.is_grasp:
            q = self.uniform.sample(state, rng)
            q = guide.base_configuration(wanted, q)
            lower, upper = self.uniform.robot.lower, self.uniform.robot.upper
            return q if np.all((q >= lower) & (q <= upper)) else None
        object_pose = perturb_pose(_moved_with_base(self._in_hand_se3[state.step][k], demonstrated, wanted), rng,
                                   params.follow_translation_sigma, params.rotation_sigma)
        target = object_pose * state.grasp.handle.placement
        seed = seed_for(state, target) if seed_for is not None else None
        if seed is None:
            seed = self.uniform.sample(state, rng)
        seed = guide.base_configuration(wanted, seed)
        lower, upper = self.uniform.robot.lower, self.uniform.robot.upper
        if not np.all((seed >= lower) & (seed <= upper)):
            return None
        return self.ik.solve(target, rng, seed_q=seed, restarts=1, frozen=guide.base_q_indices)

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
