"""A mobile robot's base targets from the demonstrated platform (the tray standing for it): the base
configuration that puts the platform at a planar pose, the grasp-state targets and the transitions
parked near where the demonstrated platform stood."""

from __future__ import annotations

import numpy as np
import pytest

from demo_planner_ros.geometry import xyzquat_from_se3
from demo_planner_ros.planning.api import PlannerConfig
from demo_planner_ros.planning.graph import ConstraintGraph
from demo_planner_ros.planning.planner import _platform_guide
from demo_planner_ros.planning.problem import build_problem, load_demonstration
from demo_planner_ros.planning.rrt import RrtParams
from demo_planner_ros.planning.samplers import (
    DemonstrationGuidedSampler,
    GuidedSamplingParams,
    PlatformGuide,
    UniformSampler,
    transition_base_seed,
)
from demo_planner_ros.planning.transitions import TransitionSampler
from demo_planner_ros.scene.ik import InverseKinematics
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import load_task


@pytest.fixture(scope="module")
def waiter():
    """The bundled waiter at pose 2: the robot's root turned 10 degrees off the world's axes."""
    scene = Scene(load_task("waiter"), "kmr_iiwa", 2)
    problem = build_problem(scene, load_demonstration(None, scene))
    guide = _platform_guide(problem)
    assert guide is not None
    return scene, problem, guide


def _platform(scene: Scene, q: np.ndarray) -> np.ndarray:
    return PlatformGuide.planar(xyzquat_from_se3(scene.platform_pose(q)))[0]


def _planar_gap(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    turn = (a[2] - b[2] + np.pi) % (2 * np.pi) - np.pi
    return float(np.linalg.norm(a[:2] - b[:2])), abs(float(turn))


def test_base_configuration_puts_the_platform_where_asked(waiter):
    scene, _, guide = waiter
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = scene.robot.random_configuration(rng)
        wanted = _platform(scene, scene.robot.random_configuration(rng))
        placed = guide.base_configuration(wanted, q)
        distance, turn = _planar_gap(_platform(scene, placed), wanted)
        assert distance < 1e-9 and turn < 1e-9
        assert np.array_equal(np.delete(placed, guide.base_q_indices), np.delete(q, guide.base_q_indices))
        assert abs(placed[guide.base_q_indices[2]] - q[guide.base_q_indices[2]]) <= np.pi + 1e-9


def test_a_fixed_arm_gets_no_platform_guide():
    scene = Scene(load_task("shelf_2"), "panda", 0)
    assert _platform_guide(build_problem(scene, load_demonstration(None, scene))) is None


def test_grasp_targets_and_transitions_park_the_base_near_the_demonstrated_platform(waiter):
    scene, problem, guide = waiter
    graph = ConstraintGraph(scene, problem.picks)
    params = GuidedSamplingParams(base_grasp_probability=1.0, base_transition_probability=1.0)
    ik = InverseKinematics(scene.robot)
    sampler = DemonstrationGuidedSampler(UniformSampler(scene.robot), ik, problem.in_hand_poses, params,
                                         platform=guide)
    rng = np.random.default_rng(5)
    state = graph.grasps[0][0]
    demonstrated = guide.picks[state.step]
    gaps = []
    for _ in range(30):
        q = sampler.sample(state, rng)
        if sampler.based:
            gaps.append(min(_planar_gap(_platform(scene, q), row)[0] for row in demonstrated))
            sampler.based = 0
    assert len(gaps) >= 10, gaps                           # the arm reaches from most parked bases
    assert np.median(gaps) < 3 * params.base_translation_sigma, gaps

    seed = transition_base_seed(guide, params)
    transitions = TransitionSampler(graph, ik, resolution=RrtParams().resolution)
    release = next(t for t in graph.transitions if t.kind == "release" and transitions.placement(t).on_robot)
    parked = [seed(release, scene.start_configuration(), rng) for _ in range(20)]
    last = guide.picks[release.step][-1]
    distances = [_planar_gap(_platform(scene, q), last)[0] for q in parked]
    assert np.median(distances) < 3 * params.base_translation_sigma, distances
    assert transition_base_seed(guide, GuidedSamplingParams()) is None   # off by default: keypoint's draws


@pytest.mark.parametrize("name, value", [("sampling.base_grasp_probability", "1.5"),
                                         ("sampling.base_transition_probability", "-0.1"),
                                         ("sampling.base_translation_sigma", "-1"),
                                         ("sampling.base_rotation_sigma", "4")])
def test_base_guidance_parameters_out_of_range_are_refused(name, value):
    with pytest.raises(ValueError, match=name):
        PlannerConfig().with_overrides({name: value})
