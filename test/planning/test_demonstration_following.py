"""Growing grasp states along the demonstration: Cartesian tracking, the follow target, and the
lower lift under a roof that lets a box be set down inside the tunnel."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from demo_planner_ros.geometry import se3_from_xyzquat
from demo_planner_ros.planning.api import PlanRequest, plan
from demo_planner_ros.planning.graph import ConstraintGraph
from demo_planner_ros.planning.problem import build_problem, load_demonstration
from demo_planner_ros.planning.rrt import RrtParams
from demo_planner_ros.planning.samplers import DemonstrationGuidedSampler, UniformSampler
from demo_planner_ros.planning.tracking import TrackingParams, track
from demo_planner_ros.planning.transitions import TransitionParams, TransitionSampler
from demo_planner_ros.scene.ik import IkParams, InverseKinematics
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import load_task


@pytest.fixture(scope="module")
def shelf_1():
    scene = Scene(load_task("shelf_1"), "panda", 0)
    problem = build_problem(scene, load_demonstration(None, scene))
    return scene, problem, ConstraintGraph(scene, problem.picks)


def _lifted_grasp(graph: ConstraintGraph, ik: InverseKinematics, rng: np.random.Generator):
    """A valid grasp-state configuration (the lift of a sampled grasp) and its state."""
    transitions = TransitionSampler(graph, ik, resolution=RrtParams().resolution)
    for state in graph.grasps[0]:
        grasp = next(t for t in graph.transitions if t.grasp == state and t.kind == "grasp")
        for _ in range(20):
            sample = transitions.sample(grasp, rng)
            if sample is not None:
                return sample.grasp_end
    raise AssertionError("no grasp of the cracker box found")


def test_tracking_keeps_the_gripper_on_its_line_and_stops_before_a_collision(shelf_1):
    scene, _, graph = shelf_1
    rng = np.random.default_rng(3)
    ik = InverseKinematics(scene.robot, IkParams(max_iterations=30, translation_tolerance=5e-3,
                                                 rotation_tolerance=2e-2))
    q0, state = _lifted_grasp(graph, ik, rng)
    checker = graph.checker(state)
    start = ik.gripper_pose(q0)
    params = TrackingParams()

    up = pin.SE3(start.rotation, start.translation + np.array([0.0, 0.0, 0.1]))
    path = track(q0, up, ik, checker, rng, 0.01, params)
    assert len(path) == 5                      # 10 cm in 2 cm steps
    previous = q0
    for k, q in enumerate(path, start=1):
        position = ik.gripper_pose(q).translation
        expected = start.translation + np.array([0.0, 0.0, 0.02 * k])
        assert np.linalg.norm(position - expected) < 6e-3
        assert np.max(np.abs(q - previous)) <= params.max_joint_jump
        assert checker.segment_valid(previous, q, 0.01)
        previous = q
    assert np.linalg.norm(ik.gripper_pose(path[-1]).translation - up.translation) < 6e-3

    # Straight down through the table: the held box stops on it, every returned step valid.
    down = pin.SE3(start.rotation, start.translation - np.array([0.0, 0.0, 0.3]))
    blocked = track(q0, down, ik, checker, rng, 0.01, params)
    assert len(blocked) <= 1                   # lifted at most 3 cm: the second 2 cm step hits the table
    assert all(checker.is_valid(q) for q in blocked)


def test_follow_targets_lie_a_follow_distance_along_the_demonstration_either_way(shelf_1):
    scene, problem, graph = shelf_1
    robot = scene.robot
    uniform = UniformSampler(robot)
    sampler = DemonstrationGuidedSampler(uniform, InverseKinematics(robot), problem.in_hand_poses)
    poses = problem.in_hand_poses[0]
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(poses[:, :3], axis=0), axis=1))]
    distance = sampler.params.follow_distance
    assert arc[-1] > 3 * distance             # the carry is long enough to test both directions
    state = graph.grasps[0][0]
    rng = np.random.default_rng(0)
    forward = backward = 0
    for _ in range(300):
        k = int(rng.integers(len(poses)))
        target = sampler.follow_target(state, se3_from_xyzquat(poses[k]), rng)
        # Some demonstrated pose within the follow noise of the target lies the follow distance
        # along the carry (give or take the frame spacing), or the carry ends there.
        close = np.flatnonzero(np.linalg.norm(poses[:, :3] - target.translation, axis=1)
                               < 4 * sampler.params.follow_translation_sigma * np.sqrt(3))
        travelled = arc[close] - arc[k]
        spacing = np.max(np.diff(arc))
        ok = (np.abs(np.abs(travelled) - distance) <= spacing) | np.isin(close, [0, len(poses) - 1])
        assert ok.any(), (k, close, travelled)
        forward += bool(np.any(travelled[ok] > 0))
        backward += bool(np.any(travelled[ok] < 0))
    assert forward > 90 and backward > 90


def test_a_lower_lift_sets_the_box_down_under_the_tunnel_roof():
    # UR5 at tunnel pose 2: setting the sugar box down inside the tunnel through its +y side
    # handle, the forearm meets the tunnel's top when the box is lifted 3 cm.
    scene = Scene(load_task("tunnel"), "ur5", 2)
    problem = build_problem(scene, load_demonstration(None, scene))
    graph = ConstraintGraph(scene, problem.picks)
    release = next(t for t in graph.transitions
                   if t.kind == "release" and t.step == 0 and t.grasp.grasp.handle.name == "handleYpx")
    ik = InverseKinematics(scene.robot)
    sampler = TransitionSampler(graph, ik, resolution=RrtParams().resolution)
    placed_z = sampler.object_pose(release).translation[2]
    rng = np.random.default_rng(1)
    lifts = []
    for _ in range(80):
        sample = sampler.sample(release, rng)
        if sample is not None:
            q_lift, state = sample.grasp_end
            lifts.append(scene.held_object_pose(q_lift, state.grasp.handle).translation[2] - placed_z)
    assert lifts, "no release of the box inside the tunnel"
    assert min(lifts) < 0.01 and all(h > 0.004 for h in lifts)
    only_high = TransitionSampler(graph, ik, TransitionParams(lift_heights=(0.03,)), resolution=RrtParams().resolution)
    assert all(only_high.sample(release, np.random.default_rng(s)) is None for s in range(30))


def test_demonstration_following_solves_the_tunnel_regrasp_for_ur5_at_pose_2():
    outcome = plan(PlanRequest("tunnel", "ur5", 2, planner="demo_guided", seed=1, max_planning_time=120))
    assert outcome.success, outcome.message
    assert outcome.num_grasps == 2
