"""The planner end to end on small budgets: merging trees, validity of returned paths, cancel,
determinism, clear failures, and the demonstration-guided sampler's noise."""

from __future__ import annotations

import copy
import threading
import time

import numpy as np
import pinocchio as pin
import pytest
import yaml

from demo_planner_ros.cli import main as cli_main
from demo_planner_ros.geometry import se3_from_xyzquat
from demo_planner_ros.planning.api import PlannerConfig, PlanRequest, plan
from demo_planner_ros.planning.graph import ConstraintGraph
from demo_planner_ros.planning.path import ManipulationPath
from demo_planner_ros.planning.problem import build_problem, load_demonstration
from demo_planner_ros.planning.rrt import RrtParams, _weighted_index
from demo_planner_ros.planning.samplers import (
    DemonstrationGuidedSampler,
    GuidedSamplingParams,
    UniformSampler,
    hand_paths,
)
from demo_planner_ros.planning.termination import CancelToken
from demo_planner_ros.planning.transitions import TransitionSampler
from demo_planner_ros.planning.validation import validate_path
from demo_planner_ros.scene.ik import InverseKinematics
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import TASKS_DIR, load_task, task_from_dict


def test_weighted_index_draws_what_rng_choice_draws():
    """The search's state and transition draws: the same indices and the same stream as numpy's
    `choice(p=...)`, so that a run's search does not depend on which of the two draws it."""
    for seed in range(50):
        weights = np.random.default_rng(seed).uniform(0.0, 1.0, 1 + seed % 23)
        weights[::3] = 0.1
        ours, numpy_choice = np.random.default_rng(seed + 100), np.random.default_rng(seed + 100)
        drawn = [_weighted_index(ours, weights) for _ in range(40)]
        assert drawn == [int(numpy_choice.choice(len(weights), p=weights / weights.sum())) for _ in range(40)]
        assert ours.random() == numpy_choice.random()


def test_one_object_task_merges_trees_and_returns_a_valid_executable_path():
    outcome = plan(PlanRequest("shelf_1", "panda", 1, planner="demo_guided", seed=1, max_planning_time=30))
    assert outcome.success, outcome.message
    assert outcome.num_grasps == 1 and outcome.num_trees >= 2
    assert 0 < outcome.path_length <= outcome.path_length_before_shortcut + 1e-9
    report = validate_path(outcome.path)
    assert report.valid, report.problems
    actions = [s.action for s in outcome.steps]
    assert actions == ["transit", "approach", "grasp", "transfer", "release", "retreat", "transit"]
    # The timed trajectory ends where the path ends, fingers open; closed onto the box in transfer.
    traj = outcome.trajectory
    assert np.allclose(traj.points[-1].positions[:7], outcome.path.waypoints[-1].q[:7], atol=1e-9)
    transfer = next(s for s in traj.steps if s.action == "transfer")
    fingers = traj.points[(transfer.first + transfer.last) // 2].positions[7:]
    assert np.all(fingers < 0.04) and np.all(fingers > 0.03)
    times = [p.time for p in traj.points]
    assert np.all(np.diff(times) > 0)


@pytest.mark.parametrize("task, planner, pose", [("shelf_2", "demo_guided", 0), ("tunnel", "keypoint", 0),
                                                 ("tunnel", "demo_guided", 1)])
def test_returned_paths_pass_validate(task, planner, pose):
    outcome = plan(PlanRequest(task, "panda", pose, planner=planner, seed=2, max_planning_time=60))
    assert outcome.success, outcome.message
    report = validate_path(outcome.path)
    assert report.valid, report.problems
    q = outcome.path.configurations()
    assert np.max(np.abs(np.diff(q, axis=0))) <= 0.05 + 1e-9


def test_validate_finds_a_tampered_path(tmp_path):
    outcome = plan(PlanRequest("shelf_1", "panda", 0, planner="keypoint", seed=1, max_planning_time=30))
    assert outcome.success
    data = outcome.path.to_json()
    # Move the resting object in the middle of the path and push one waypoint into the table.
    bad = copy.deepcopy(data)
    mid = len(bad["waypoints"]) // 2
    bad["waypoints"][mid]["objects"][0][2] += 0.05
    path = tmp_path / "bad.json"
    ManipulationPath.from_json(bad).save(path)
    assert cli_main(["validate", str(path)]) == 1
    good = tmp_path / "good.json"
    outcome.path.save(good)
    assert cli_main(["validate", str(good)]) == 0


def test_cancel_stops_a_long_run_quickly():
    cancel = CancelToken()
    result = {}

    def run():
        # The tunnel's object cannot cross without the intermediate placement: no plan exists here.
        result["outcome"] = plan(PlanRequest(_task_without_tunnel_stop(), "panda", 0, planner="keypoint", seed=1,
                                 max_planning_time=120, cancel=cancel))

    thread = threading.Thread(target=run)
    thread.start()
    time.sleep(3.0)
    cancel.cancel()
    thread.join(timeout=10)        # a cancel that did not stop it would leave it running for minutes
    assert not thread.is_alive()
    assert result["outcome"].message == "cancelled" and not result["outcome"].success


def _task_without_tunnel_stop():
    """Tunnel task whose box must cross in one pick: the invisible walls make it impossible."""
    data = yaml.safe_load((TASKS_DIR / "tunnel.yaml").read_text())
    obj = data["objects"][0]
    obj["placements"] = [obj["placements"][0], obj["placements"][2]]
    data["sequence"] = [obj["id"]]
    data.pop("demonstration")
    return task_from_dict(data)


def test_same_seed_same_path_and_other_seed_differs():
    a = plan(PlanRequest("shelf_2", "panda", 1, planner="demo_guided", seed=3, max_planning_time=60))
    b = plan(PlanRequest("shelf_2", "panda", 1, planner="demo_guided", seed=3, max_planning_time=60))
    c = plan(PlanRequest("shelf_2", "panda", 1, planner="demo_guided", seed=4, max_planning_time=60))
    assert a.success and b.success and c.success
    assert a.iterations == b.iterations
    assert np.array_equal(a.path.configurations(), b.path.configurations())
    assert not (a.iterations == c.iterations and np.array_equal(a.path.configurations(), c.path.configurations()))


def test_unreachable_goal_fails_naming_the_object_and_placement():
    data = yaml.safe_load((TASKS_DIR / "shelf_1.yaml").read_text())
    # The goal moved 2 m away from the robot, still on a (bigger) shelf top.
    data["furniture"][1]["pose"]["xyz"][0] += 2.0
    data["objects"][0]["placements"][1]["pose"]["xyz"][0] += 2.0
    data.pop("demonstration")
    outcome = plan(PlanRequest(task_from_dict(data), "panda", 0, planner="keypoint", seed=1, max_planning_time=20))
    assert not outcome.success
    assert "cracker_box" in outcome.message and "goal placement" in outcome.message
    assert outcome.planning_time < 20      # called infeasible by the reachability check, not at the time limit


def test_invalid_start_is_reported():
    data = yaml.safe_load((TASKS_DIR / "shelf_1.yaml").read_text())
    # Resting on the table where the robot's base stands.
    base = Scene(load_task("shelf_1"), "panda", 0).robot.base_pose.translation
    data["objects"][0]["placements"][0]["pose"]["xyz"][:2] = [float(base[0]), float(base[1])]
    data.pop("demonstration")
    task = task_from_dict(data)
    outcome = plan(PlanRequest(task, "panda", 0, planner="keypoint", seed=1, max_planning_time=10))
    assert not outcome.success and "start" in outcome.message


def test_guided_targets_follow_the_demonstration_noise():
    scene = Scene(load_task("shelf_1"), "panda", 0)
    problem = build_problem(scene, load_demonstration(None, scene))
    graph = ConstraintGraph(scene, problem.picks)
    robot = scene.robot
    ik = InverseKinematics(robot)
    uniform = UniformSampler(robot)
    sigma_t, sigma_r = 0.05, np.deg2rad(3.0)
    sampler = DemonstrationGuidedSampler(uniform, ik, problem.in_hand_poses,
                                         GuidedSamplingParams(translation_sigma=sigma_t, rotation_sigma=sigma_r))
    state = graph.grasps[0][0]
    rng = np.random.default_rng(0)
    demonstrated = [se3_from_xyzquat(p) for p in problem.in_hand_poses[0]]
    offsets, angles = [], []
    for _ in range(600):
        target = sampler.target_object_pose(state, rng)
        nearest = min(demonstrated, key=lambda d: np.linalg.norm(d.translation - target.translation))
        offsets.append(target.translation - nearest.translation)
        angles.append(min(np.linalg.norm(pin.log3(d.rotation.T @ target.rotation)) for d in demonstrated))
    offsets = np.array(offsets)
    # Nearest-demonstrated-pose offsets are at most the noise (the nearest may be another frame).
    assert np.sqrt(np.mean(np.sum(offsets ** 2, axis=1))) < sigma_t * np.sqrt(3) * 1.1
    # Rotation noise: |N(0, s^2 I_3)| has mean s * 2 sqrt(2/pi).
    assert np.mean(angles) < sigma_r * 2 * np.sqrt(2 / np.pi) * 1.15
    # And the sampled configurations put the held object near those targets.
    hits = 0
    for _ in range(40):
        q = sampler.sample(state, rng)
        pose = scene.held_object_pose(q, state.grasp.handle)
        if min(np.linalg.norm(d.translation - pose.translation) for d in demonstrated) < 3 * sigma_t * np.sqrt(3):
            hits += 1
    assert sampler.guided > 0 and hits >= 0.5 * 40 * sampler.guided / (sampler.guided + sampler.fallbacks)
    # The uniform fallback never looks at the demonstration.
    assert not np.allclose(uniform.sample(state, rng), uniform.sample(state, rng))


def test_plan_cli_json_and_save_path(tmp_path, capsys):
    out = tmp_path / "path.json"
    code = cli_main(["plan", "--task", "shelf_1", "--robot", "panda", "--robot-pose", "0", "--planner",
                     "keypoint", "--seed", "1", "--max-time", "30", "--json", "--save-path", str(out)])
    assert code == 0
    import json

    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("success", "message", "iterations", "planning_time", "path_length", "num_grasps", "num_trees"):
        assert key in printed
    saved = json.loads(out.read_text())
    assert set(saved) == {"task", "robot", "robot_pose_id", "robot_base_pose", "joint_names", "object_ids",
                          "waypoints", "steps"}
    assert set(saved["waypoints"][0]) == {"q", "objects", "state", "held"}
    assert [s["last_point"] for s in printed["path_steps"]] == [s["last_point"] for s in saved["steps"]]
    # The JSON's steps are the text output's (and PlanResult's): over the trajectory's points.
    assert cli_main(["plan", "--task", "shelf_1", "--robot", "panda", "--robot-pose", "0", "--planner",
                     "keypoint", "--seed", "1", "--max-time", "30"]) == 0
    import re

    step_line = r"^ +(\w+) +(\S+) +(\S+) +points (\d+)-(\d+)$"
    text_steps = re.findall(step_line, capsys.readouterr().out, flags=re.MULTILINE)
    assert text_steps and text_steps == [(s["action"], s["object_id"] or "-", s["handle"] or "-",
                                          str(s["first_point"]), str(s["last_point"])) for s in printed["steps"]]
    assert cli_main(["plan", "--task", "shelf_1", "--planner", "nope"]) == 2


def test_waiter_path_with_objects_riding_on_the_moving_base_validates():
    outcome = plan(PlanRequest("waiter", "kmr_iiwa", 0, planner="keypoint", seed=1, max_planning_time=90))
    assert outcome.success, outcome.message
    assert outcome.num_grasps >= 6
    report = validate_path(outcome.path)
    assert report.valid, report.problems
    # Somewhere the base drives with objects on its platform: they move in the world with it.
    q = outcome.path.configurations()
    moving = np.flatnonzero(np.abs(np.diff(q[:, :2], axis=0)).max(axis=1) > 1e-6)
    w = outcome.path.waypoints
    riding = [k for k in moving if w[k].state == w[k + 1].state and not np.allclose(w[k].objects, w[k + 1].objects)]
    assert riding


def test_real_recording_plans_and_its_trajectory_starts_and_ends_at_the_benchmark_start_q():
    """gtamp_shelf_0 (a real recording) starts with the fingers closed, as the benchmark's robots do:
    the validated path and the published trajectory both start and end there, and the fingers
    hold the cracker box at its grasp width in between."""
    outcome = plan(PlanRequest("gtamp_shelf_0", "panda", 0, planner="demo_guided", seed=1, max_planning_time=60))
    assert outcome.success, outcome.message
    scene = Scene(load_task("gtamp_shelf_0"), "panda", 0)
    start = scene.start_configuration()
    assert np.all(start[list(scene.robot.finger_q_indices)] == 0.0)
    points = outcome.trajectory.points
    for point in (points[0], points[-1]):
        assert np.allclose(point.positions, start, atol=1e-9)
    fingers = list(scene.robot.finger_q_indices)
    grasp = next(s for s in outcome.trajectory.steps if s.action == "transfer")
    held = points[(grasp.first + grasp.last) // 2].positions[fingers]
    assert 0.01 < held[0] < 0.04 and held[0] == held[1]


def test_transitions_open_the_fingers_of_a_seed_that_has_them_closed():
    """The real recordings' robots start with the fingers closed; a transition seeded there (the
    reachability check seeds with the start) must still grasp with them open. On gtamp_waiter_0
    the platform release is always seeded: with the seed's closed fingers it never succeeded."""
    from demo_planner_ros.planning.transitions import TransitionSampler

    scene = Scene(load_task("gtamp_waiter_0"), "kmr_iiwa", 0)
    graph = ConstraintGraph(scene, list(scene.task.sequence))
    start = scene.start_configuration()
    fingers = list(scene.robot.finger_q_indices)
    assert np.all(start[fingers] == 0.0)
    sampler = TransitionSampler(graph, InverseKinematics(scene.robot), resolution=RrtParams().resolution)
    rng = np.random.default_rng(0)
    releases = [t for t in graph.transitions if t.step == 0 and t.kind == "release"]
    sample = next((s for _ in range(25) for t in releases if (s := sampler.sample(t, rng, seed_q=start))), None)
    assert sample is not None
    for q, _ in sample.waypoints:
        assert np.all(q[fingers] == scene.robot.spec.finger_open)


def test_an_unreachable_pick_is_retried_for_a_share_of_the_time_limit_before_it_is_called_infeasible():
    """gtamp_shelf_2 from the benchmark's Panda pose 0: the standing mustard bottle's side handles
    are out of reach. One round of attempts alone gives up at once, and with no time share the round
    with the shorter approaches is the only other; by default the check goes on for a quarter of the
    time limit, then names the object, the placement and the rounds."""
    # Without the quick feasibility check, which refuses this pose before the search (test_feasibility.py),
    # and without the regrasp chooser, which would have its say between the rounds.
    unchecked = {"feasibility.check": "false", "placements.adapt": "false"}
    alone = {"reachability_time_share": 0.0, "transitions.fallback_approach_shares": "", **unchecked}
    once = plan(PlanRequest("gtamp_shelf_2", "panda", 0, planner="keypoint", seed=1, max_planning_time=20,
                config=PlannerConfig().with_overrides(alone)))
    assert not once.success and "mustard_bottle cannot be grasped at its start placement (stage 1)" in once.message
    assert "rounds" not in once.message
    twice = plan(PlanRequest("gtamp_shelf_2", "panda", 0, planner="keypoint", seed=1, max_planning_time=20,
                 config=PlannerConfig().with_overrides({"reachability_time_share": 0.0, **unchecked})))
    assert not twice.success and "in 2 rounds" in twice.message
    # A 5 s budget: a round takes 0.5-1.5 s here, so a loaded machine still runs several.
    retried = plan(PlanRequest("gtamp_shelf_2", "panda", 0, planner="keypoint", seed=1, max_planning_time=20,
                   config=PlannerConfig().with_overrides(unchecked)))
    assert not retried.success and "mustard_bottle cannot be grasped" in retried.message
    assert "rounds" in retried.message and 5.0 <= retried.planning_time < 20.0


def test_anchored_transition_seeds_come_from_the_start_or_goal_tree_not_from_nearer_strays():
    """seed_ik_from_nodes: transition IK starts from the trees it has to join. A tree rooted on an
    earlier sample lies nearer the handle, but on a redundant arm it may be on another IK branch."""
    from demo_planner_ros.planning.rrt import MultiTreeRRT
    from demo_planner_ros.planning.transitions import TransitionSampler

    scene = Scene(load_task("shelf_1"), "iiwa", 0)
    graph = ConstraintGraph(scene, list(scene.task.sequence))
    robot = scene.robot
    transitions = TransitionSampler(graph, InverseKinematics(robot), resolution=RrtParams().resolution)
    uniform = UniformSampler(robot)
    rng = np.random.default_rng(3)
    rrt = MultiTreeRRT(graph, uniform, transitions, rng, RrtParams(seed_ik_from_nodes=1.0, seed_ik_from_start=0.0))
    assert rrt.check_start_goal() is None
    grasp = next(t for t in graph.transitions if t.kind == "grasp" and t.step == 0)
    stray = next(s for _ in range(50) if (s := transitions.sample(grasp, rng)) is not None)
    # The stray tree is not linked to the start's: its pre-grasp is nearer the handle than the start.
    stray_tree = rrt.forest.new_tree()
    q_stray = stray.placement_end[0]
    rrt._add(q_stray, grasp.placement.index, stray_tree)
    handle = transitions.contact_pose(grasp).translation
    assert (np.linalg.norm(transitions.ik.gripper_pose(q_stray).translation - handle)
            < np.linalg.norm(transitions.ik.gripper_pose(rrt.q_start).translation - handle))
    assert rrt.seed_for(grasp.placement, transitions.contact_pose(grasp)) is not rrt.q_start
    assert np.array_equal(rrt._transition_seed(grasp), rrt.q_start)
    # Once the stray tree joins the start's, its node is the nearest anchored one.
    rrt.forest.connect(rrt._start, rrt.forest.num_nodes - 1)
    assert np.array_equal(rrt._transition_seed(grasp), q_stray)


def test_handles_in_turn_finds_a_working_handle_with_fewer_samples():
    """reachability_order: on shelf_2 (Panda) some handles of each object cannot be grasped or
    released at all; handle_by_handle spends all their attempts before trying the next handle."""
    from demo_planner_ros.planning.reachability import ReachabilityParams, find_pick_transitions
    from demo_planner_ros.planning.transitions import TransitionSampler

    scene = Scene(load_task("shelf_2"), "panda", 0)
    graph = ConstraintGraph(scene, list(scene.task.sequence))
    counts = {}
    for order in ("handle_by_handle", "handles_in_turn"):
        sampler = TransitionSampler(graph, InverseKinematics(scene.robot), resolution=RrtParams().resolution)
        for j in range(graph.num_picks):
            samples, why = find_pick_transitions(graph, sampler, j, np.random.default_rng(1),
                                                 ReachabilityParams(attempts=25, order=order),
                                                 scene.start_configuration())
            assert why is None, (order, why)
            # The last sample is the release through a handle whose grasp was sampled too.
            release = samples[-1].transition
            assert release.kind == "release" and release.step == j
            assert any(s.transition.kind == "grasp" and s.transition.grasp == release.grasp for s in samples)
        counts[order] = sampler.attempts
    assert counts["handles_in_turn"] * 2 <= counts["handle_by_handle"], counts
    with pytest.raises(ValueError, match="unknown reachability order"):
        find_pick_transitions(graph, sampler, 0, np.random.default_rng(1),
                              ReachabilityParams(attempts=1, order="random"), scene.start_configuration())


def test_uniform_samples_keep_the_start_branch_when_asked_and_change_nothing_on_the_panda():
    """sample_start_branch: grasp- and placement-state targets on the start configuration's IK
    branch (iiwa joints 2, 4, 6), where the start's tree grows."""
    def samples(robot_name: str, probability: float) -> tuple[np.ndarray, np.ndarray]:
        robot = Scene(load_task("shelf_1"), robot_name, 0).robot
        start = robot.start_configuration()
        uniform = UniformSampler(robot, start, probability)
        rng = np.random.default_rng(5)
        return np.array([uniform.sample(None, rng) for _ in range(400)]), start

    for probability, expected in ((1.0, (1.0, 1.0)), (0.0, (0.0, 0.3))):
        q, start = samples("iiwa", probability)
        joints = [1, 3, 5]
        share = np.mean(np.all(np.sign(q[:, joints]) == np.sign(start[joints]), axis=1))
        assert expected[0] <= share <= expected[1], (probability, share)   # free: about 1 in 8
        assert np.all(q >= Scene(load_task("shelf_1"), "iiwa", 0).robot.lower - 1e-12)
    # The Panda has no branch joints: the samples are the same with and without the option.
    assert np.array_equal(samples("panda", 1.0)[0], samples("panda", 0.0)[0])


def test_a_shorter_retreat_releases_where_the_full_approach_distance_is_out_of_reach():
    """gtamp_shelf_1 from the benchmark's Panda pose 8: the mustard bottle's release through
    handleXpy has contact IK but no pre-grasp at the handle's 8 cm; at half of it there is one."""
    from demo_planner_ros.planning.transitions import TransitionParams, TransitionSampler

    scene = Scene(load_task("gtamp_shelf_1"), "panda", 8)
    graph = ConstraintGraph(scene, list(scene.task.sequence))
    release = next(t for t in graph.transitions if t.step == 0 and t.kind == "release"
                   and t.grasp.grasp.object_id == "mustard_bottle" and t.grasp.grasp.handle.name == "handleXpy")

    def samples(shares):
        sampler = TransitionSampler(graph, InverseKinematics(scene.robot), TransitionParams(approach_shares=shares),
                                    resolution=RrtParams().resolution)
        rng = np.random.default_rng(0)
        return [s for s in (sampler.sample(release, rng) for _ in range(10)) if s is not None]

    assert samples((1.0,)) == []
    shortened = samples((1.0, 0.5, 0.25))
    assert shortened
    gripper = InverseKinematics(scene.robot).gripper_pose
    for sample in shortened:
        (q_pre, _), (q_contact, _) = sample.waypoints[:2]
        backed_off = np.linalg.norm(gripper(q_pre).translation - gripper(q_contact).translation)
        assert 0.01 < backed_off < 0.045          # half or a quarter of the 8 cm approach


def test_the_shorter_approaches_are_tried_for_a_pick_whose_first_reachability_round_fails():
    """The same pose, planned: the first round finds no release for the mustard bottle, the round with
    the fallback shares does, and the plan is solved (validated). Without them the task is refused."""
    request = dict(task="gtamp_shelf_1", robot="panda", robot_pose_id=8, planner="demo_guided", seed=1,
                   max_planning_time=30)
    assert plan(PlanRequest(**request)).success
    without = PlannerConfig().with_overrides({"transitions.fallback_approach_shares": "",
                                              "reachability.time_share": 0.0})
    refused = plan(PlanRequest(**request, config=without))
    assert not refused.success
    assert "mustard_bottle cannot be released at its goal placement (stage 1)" in refused.message


def test_a_guided_target_no_grasp_can_hold_is_retried_turned_before_the_uniform_fallback():
    """shelf_2, iiwa pose 0: at the shelf's entrance (the cracker box 0.5 m along its carry) no grasp
    through handleYmx holds the box as demonstrated (tools/carry_reach.py); turned, some do."""
    scene = Scene(load_task("shelf_2"), "iiwa", 0)
    problem = build_problem(scene, load_demonstration(None, scene))
    graph = ConstraintGraph(scene, problem.picks)
    state = next(s for s in graph.grasps[0] if s.grasp.handle.name == "handleYmx")
    entrance = problem.in_hand_poses[0][56:57]
    robot = scene.robot
    uniform = UniformSampler(robot)

    def sampler(retry: float) -> DemonstrationGuidedSampler:
        params = GuidedSamplingParams(translation_sigma=0.0, rotation_sigma=0.0, retry_rotation_sigma=retry)
        return DemonstrationGuidedSampler(uniform, InverseKinematics(robot), [entrance], params)

    plain, turned = sampler(0.0), sampler(0.7)
    rng = np.random.default_rng(0)
    for _ in range(30):
        plain.sample(state, rng)
    assert plain.guided == 0
    held = [scene.held_object_pose(turned.sample(state, rng), state.grasp.handle) for _ in range(30)]
    assert turned.guided >= 3
    demonstrated = se3_from_xyzquat(entrance[0])
    at_entrance = [p for p in held if np.linalg.norm(p.translation - demonstrated.translation) < 0.01]
    assert len(at_entrance) >= turned.guided            # the guided ones hold the box where it was shown
    assert all(np.linalg.norm(pin.log3(demonstrated.rotation.T @ p.rotation)) > 0.05 for p in at_entrance)


def test_hand_paths_run_from_the_last_release_to_the_next_grasp_and_transit_targets_follow_them():
    """shelf_3, Panda pose 0: stage 0 starts at the start's gripper, stage 1 goes from the cracker
    box's release contacts to the mustard bottle's grasp contacts, the last stage back to the start;
    a transit target puts the gripper near one of those segments."""
    scene = Scene(load_task("shelf_3"), "panda", 0)
    problem = build_problem(scene, load_demonstration(None, scene))
    graph = ConstraintGraph(scene, problem.picks)
    transitions = TransitionSampler(graph, InverseKinematics(scene.robot), resolution=0.03)
    q_start = scene.start_configuration()
    start_gripper = scene.robot.gripper_pose(q_start)
    paths = hand_paths(graph, lambda t: transitions.contact_pose(t, q_start), start_gripper)
    assert len(paths) == len(graph.placements) == 4
    assert [p.isApprox(start_gripper) for p in paths[0].starts] == [True]
    assert [p.isApprox(start_gripper) for p in paths[3].ends] == [True]
    releases = [transitions.contact_pose(t, q_start) for t in graph.transitions if t.kind == "release" and t.step == 0]
    grasps = [transitions.contact_pose(t, q_start) for t in graph.transitions if t.kind == "grasp" and t.step == 1]
    assert len(paths[1].starts) == len(releases) == len(graph.grasps[0])
    assert all(p.isApprox(r) for p, r in zip(paths[1].starts, releases))
    assert all(p.isApprox(g) for p, g in zip(paths[1].ends, grasps))

    params = GuidedSamplingParams(transit_probability=1.0, transit_translation_sigma=0.0, transit_rotation_sigma=0.0)
    sampler = DemonstrationGuidedSampler(UniformSampler(scene.robot), InverseKinematics(scene.robot),
                                         problem.in_hand_poses, params, paths)
    rng = np.random.default_rng(0)
    placement_1 = graph.placements[1]
    targets = [sampler.sample(placement_1, rng) for _ in range(40)]
    assert sampler.transits >= 10
    segments = [(a.translation, b.translation) for a in paths[1].starts for b in paths[1].ends]

    def off_segments(x: np.ndarray) -> float:
        return min(np.linalg.norm(x - (a + np.clip(np.dot(x - a, b - a) / np.dot(b - a, b - a), 0, 1) * (b - a)))
                   for a, b in segments)

    off = sorted(off_segments(scene.robot.gripper_pose(q).translation) for q in targets)
    assert off[sampler.transits - 1] < 0.01          # IK's 5 mm tolerance, no noise
    assert off[-1] > 0.05                            # the others are uniform


def test_fine_check_refuses_a_colliding_motion_remembers_each_segment_and_skips_transitions():
    from demo_planner_ros.planning.path import Waypoint, validated_samples
    from demo_planner_ros.planning.planner import _FineCheck
    from demo_planner_ros.planning.validation import ValidationParams

    scene = Scene(load_task("shelf_1"), "panda", 1)
    graph = ConstraintGraph(scene)
    state = graph.start_state
    checker = graph.checker(state)
    params = ValidationParams()
    q_start = scene.start_configuration()
    rng = np.random.default_rng(0)
    colliding = next(q for q in (scene.robot.random_configuration(rng) for _ in range(500))
                     if not checker.is_valid(q))
    near = q_start + 0.01
    fine = _FineCheck(graph, params)
    assert fine(q_start, near, state.index)
    assert not fine(q_start, colliding, state.index)
    checks = checker.checks
    assert not fine(q_start, colliding, state.index) and fine(q_start, near, state.index)
    assert checker.checks == checks          # both answers remembered, nothing checked again
    # It checks what `validate` will: the densified segment's samples at the validation resolution.
    samples = validated_samples(q_start, near, params.max_waypoint_step, params.resolution)
    assert checker.first_invalid_index(samples) is None
    other = graph.states[1]
    # A change of state (a grasp) is no motion to check; a motion in the start state is.
    assert fine.path_valid([Waypoint(q_start, state.index), Waypoint(near, state.index),
                            Waypoint(near, other.index)])
    assert not fine.path_valid([Waypoint(q_start, state.index), Waypoint(colliding, state.index)])


def test_steps_between_two_transitions_joined_by_a_free_motion_read_retreat_transit_approach():
    """A release's retreat end joined straight to the next pick's pre-grasp (both locked, so the
    shortcut keeps them) is a transit: keypoint, iiwa, shelf_3, seed 2 read `retreat cracker_box`
    over 80 points and then `grasp mustard_bottle` with no approach."""
    from demo_planner_ros.planning.path import Waypoint, manipulation_steps

    scene = Scene(load_task("shelf_2"), "panda", 0)
    graph = ConstraintGraph(scene, list(scene.task.sequence))
    p0, p1 = graph.placements[0].index, graph.placements[1].index
    g0, g1 = graph.grasps[0][0], graph.grasps[1][0]
    q = scene.start_configuration()
    # (state, locked, transition): the motion ending at each waypoint
    layout = [(p0, False, -1), (p0, True, -1), (p0, True, 2), (g0.index, True, 2), (g0.index, True, -1),
              (g0.index, True, 5), (p1, True, 5), (p1, True, 5), (p1, True, -1), (p1, True, 9), (g1.index, True, 9)]
    waypoints = [Waypoint(q, state, locked, transition) for state, locked, transition in layout]
    steps = manipulation_steps(waypoints, graph)
    assert [(s.action, s.object_id, s.first, s.last) for s in steps] == [
        ("transit", "", 0, 1), ("approach", g0.grasp.object_id, 1, 2), ("grasp", g0.grasp.object_id, 2, 3),
        ("transfer", g0.grasp.object_id, 3, 5), ("release", g0.grasp.object_id, 5, 6),
        ("retreat", g0.grasp.object_id, 6, 7), ("transit", "", 7, 8), ("approach", g1.grasp.object_id, 8, 9),
        ("grasp", g1.grasp.object_id, 9, 10)]
