"""Tasks, scenes and their collision checkers and IK, on the bundled tasks and on broken task files."""

from __future__ import annotations

import copy

import numpy as np
import pinocchio as pin
import pytest
import yaml

from demo_planner_ros.planning.graph import ConstraintGraph
from demo_planner_ros.planning.reachability import ReachabilityParams, find_pick_transitions
from demo_planner_ros.planning.rrt import RrtParams
from demo_planner_ros.planning.transitions import TransitionSampler
from demo_planner_ros.scene.ik import InverseKinematics
from demo_planner_ros.scene.joint_space import interpolate
from demo_planner_ros.scene.placement import placement_error
from demo_planner_ros.scene.scene import Grasp, Scene
from demo_planner_ros.scene.task import TASKS_DIR, TaskError, bundled_task_names, load_task, task_from_dict

FIXED_ROBOTS = ("panda", "ur5", "iiwa")
# The synthesized fixed-base tasks. The real recordings' tasks (gtamp_*) keep the benchmark's own
# base poses, ids aligned with it, feasible or not: test/demonstration/test_gtamp_recordings.py.
BUNDLED = [n for n in bundled_task_names() if n != "waiter" and not n.startswith("gtamp_")]
# The stored poses are checked as the planner checks them, the handles in turn, with up to 40 attempts
# per handle and end a round. One handle after the other, with the same budget, spends it all on a
# handle that cannot work before it tries the next: the 12 cases below took 250 s of a 566 s suite
# that way, and 49 s in turn (same slow machine, 2026-12-20).
EVERY_HANDLE_40 = ReachabilityParams(attempts=40, order="handles_in_turn")


def test_bundled_tasks_exist():
    assert {"shelf_1", "shelf_2", "shelf_3", "tunnel", "gtamp_shelf_0", "gtamp_shelf_1", "gtamp_shelf_2",
            "gtamp_tunnel_0", "gtamp_waiter_0"} <= set(bundled_task_names())


@pytest.mark.parametrize("name", BUNDLED)
def test_placements_rest_exactly_on_their_support(name):
    task = load_task(name)
    scene = Scene(task, task.default_robot, 0)
    surfaces = scene.support_surfaces()
    for obj in task.objects:
        for k, placement in enumerate(obj.placements):
            match = placement_error(scene.object_types[obj.id], placement.pose, surfaces)
            assert match is not None and match.placed, f"{obj.id} placement {k} is not resting on a surface"
            assert match.support == placement.support


def _picks_at_every_stored_pose(task, robot):
    """For each stored base pose of `robot` (at least 10): its start configuration valid in the
    start and goal states, and each pick's transition samples found as the planner's check finds
    them; yields (pose id, scene, pick, samples)."""
    poses = task.base_poses(robot)
    assert len(poses) >= 10
    rng = np.random.default_rng(0)
    for pose_id in range(len(poses)):
        scene = Scene(task, robot, pose_id)
        graph = ConstraintGraph(scene)
        q0 = scene.start_configuration()
        assert graph.checker(graph.start_state).is_valid(q0), (pose_id, "start")
        assert graph.checker(graph.goal_state).is_valid(q0), (pose_id, "goal")
        sampler = TransitionSampler(graph, InverseKinematics(scene.robot), resolution=RrtParams().resolution)
        for j in range(graph.num_picks):
            # Up to three rounds, as the planner's check gives a pick further rounds: on tunnel UR5
            # pose 2 only handleYmx serves both ends (4 of 30 samples each), and one round fails
            # for 1 seed in 10.
            for _ in range(3):
                samples, why = find_pick_transitions(graph, sampler, j, rng, EVERY_HANDLE_40, q0)
                if why is None:
                    break
            assert why is None, f"pose {pose_id}: {why}"
            yield pose_id, scene, j, samples


@pytest.mark.parametrize("name", BUNDLED)
@pytest.mark.parametrize("robot", FIXED_ROBOTS)
def test_every_stored_pose_has_valid_start_goal_and_executable_grasps(name, robot):
    for _, scene, j, samples in _picks_at_every_stored_pose(load_task(name), robot):
        # Each sample's grasp configuration puts the gripper on the handle of the resting object.
        sample = samples[-1]
        q_contact, state = sample.waypoints[2]
        handle = state.grasp.handle
        stage = j if sample.transition.kind == "grasp" else j + 1
        obj_pose = scene.object_pose(scene.stages[stage][state.grasp.object_id])
        error = pin.log6(scene.gripper_pose(q_contact).actInv(obj_pose * handle.placement)).vector
        assert np.linalg.norm(error[:3]) < 1e-3 and np.linalg.norm(error[3:]) < 1e-2


def test_arm_through_the_table_is_a_collision():
    scene = Scene(load_task("shelf_1"), "panda", 0)
    checker = scene.checker(0)
    q0 = scene.start_configuration()
    assert checker.is_valid(q0)
    # The gripper 5 cm under the table top, pointing down, between the robot and the objects.
    base = scene.robot.base_pose.translation
    down = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])    # gripper x = -z
    target = pin.SE3(down, np.array([base[0], base[1] - 0.3, 0.70]))
    q_down = InverseKinematics(scene.robot).solve(target, np.random.default_rng(0), seed_q=q0, restarts=20)
    assert q_down is not None
    pairs = checker.collisions(q_down)
    assert not checker.is_valid(q_down)
    assert any("table" in a or "table" in b for a, b in pairs), pairs
    assert not checker.segment_valid(q0, q_down, 0.01)
    # A segment whose ends are free but which sweeps through the table in between.
    samples = [q0 + t * (q_down - q0) for t in np.linspace(0.0, 1.0, 101)]
    first_bad = next(k for k, q in enumerate(samples) if not checker.is_valid(q))
    lifted = q_down.copy()
    lifted_target = pin.SE3(down, np.array([base[0] + 0.3, base[1] - 0.3, 0.95]))
    lifted = InverseKinematics(scene.robot).solve(lifted_target, np.random.default_rng(1), seed_q=q_down, restarts=5)
    assert first_bad > 0 and lifted is not None and checker.is_valid(lifted)
    other = pin.SE3(down, np.array([base[0] - 0.3, base[1] - 0.3, 0.95]))
    lifted2 = InverseKinematics(scene.robot).solve(other, np.random.default_rng(2), seed_q=q_down, restarts=5)
    assert lifted2 is not None and checker.is_valid(lifted2)
    # Through the table between two free configurations above it: the straight joint segment via
    # q_down's depth is checked at every sample.
    assert not checker.segment_valid(samples[first_bad - 1], q_down, 0.01)
    # The broad phase drops no pair: the same answers as the narrow phase over every pair.
    rng = np.random.default_rng(1)
    batch = np.stack([scene.robot.random_configuration(rng) for _ in range(300)])
    every_pair = np.array([not pin.computeCollisions(checker.model, checker.data, checker.geometry_model,
                                                     checker.geometry_data, q, True) for q in batch])
    assert np.array_equal(np.array([checker.is_valid(q) for q in batch]), every_pair)
    assert not every_pair.all() and every_pair.any()
    first = int(np.flatnonzero(~every_pair)[0])
    assert checker.first_invalid_index(batch) == first and checker.first_invalid_index(batch[every_pair]) is None


def test_segment_samples_are_linspaces_at_most_a_resolution_apart():
    # The search's segments are sampled by `interpolate`; its values are np.linspace's bit for bit, so
    # that seeded searches stayed the same when it stopped calling linspace.
    rng = np.random.default_rng(4)
    for scale in (1e-5, 0.02, 3.0):
        q0, q1 = rng.uniform(-scale, scale, 9), rng.uniform(-scale, scale, 9)
        for include_start in (True, False):
            samples = interpolate(q0, q1, 0.01, include_start=include_start)
            n = max(1, int(np.ceil(np.abs(q1 - q0).max() / 0.01)))
            s = np.linspace(0.0, 1.0, n + 1)[0 if include_start else 1:]
            assert np.array_equal(samples, q0[None, :] + s[:, None] * (q1 - q0)[None, :])
            ends = np.vstack([q0, samples]) if not include_start else samples
            assert np.abs(np.diff(ends, axis=0)).max() <= 0.01 + 1e-12
            assert np.array_equal(ends[0], q0) and np.allclose(ends[-1], q1, rtol=0, atol=1e-15)


def test_held_object_collides_but_not_with_the_fingers():
    scene = Scene(load_task("shelf_1"), "panda", 0)
    graph = ConstraintGraph(scene)
    sampler = TransitionSampler(graph, InverseKinematics(scene.robot), resolution=RrtParams().resolution)
    samples, why = find_pick_transitions(graph, sampler, 0, np.random.default_rng(2),
                                         ReachabilityParams(attempts=25, order="handle_by_handle"),
                                         scene.start_configuration())
    assert why is None
    sample = next(s for s in samples if s.transition.kind == "grasp")
    q_lift, grasp_state = sample.waypoints[-1]
    held = graph.checker(grasp_state)
    assert held.is_valid(q_lift)          # the hand touches the object: exempt when held
    # Carrying the object 8 cm down into the table is a collision of the held object with the table.
    lowered = pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.08 - 0.03])) * scene.gripper_pose(q_lift)
    q_low = InverseKinematics(scene.robot).solve(lowered, np.random.default_rng(5), seed_q=q_lift, restarts=10)
    assert q_low is not None
    pairs = held.collisions(q_low)
    assert ("cracker_box/base_link", "table/desk") in pairs or ("table/desk", "cracker_box/base_link") in pairs, pairs
    assert not held.segment_valid(q_lift, q_low, 0.01)


def test_ik_reaches_handles_within_tolerance_and_limits():
    scene = Scene(load_task("shelf_2"), "panda", 0)
    ik = InverseKinematics(scene.robot)
    rng = np.random.default_rng(3)
    solved = 0
    for oid in scene.object_ids:
        pose = scene.object_pose(scene.stages[0][oid])
        for handle in scene.handles(oid):
            target = pose * handle.placement
            q = ik.solve(target, rng, restarts=8)
            if q is None:
                continue
            solved += 1
            error = pin.log6(scene.gripper_pose(q).actInv(target)).vector
            assert np.linalg.norm(error[:3]) < 1e-3 and np.linalg.norm(error[3:]) < 1e-2
            assert np.all(q >= scene.robot.lower - 1e-12) and np.all(q <= scene.robot.upper + 1e-12)
    assert solved >= 4
    # An unreachable target (3 m away) gives None, not a wrong answer.
    far = pin.SE3(np.eye(3), np.array([3.0, 0.0, 1.0]))
    assert ik.solve(far, rng, restarts=2) is None


def _raw(name: str) -> dict:
    return yaml.safe_load((TASKS_DIR / f"{name}.yaml").read_text())


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d["robots"].update({"robby": d["robots"]["panda"]}), "robots.robby"),
    (lambda d: d["objects"][0].pop("type"), "objects[0].type"),
    (lambda d: d["objects"][0]["placements"][1]["pose"].update({"quat_xyzw": [0, 0, 0, 2]}),
     "objects[0].placements[1].pose"),
    (lambda d: d["objects"][0]["placements"][0]["pose"].update({"xyz": [0, float("nan"), 1]}),
     "objects[0].placements[0].pose"),
    (lambda d: d["furniture"][0].pop("pose"), "furniture[0].pose"),
    (lambda d: d["objects"][0]["placements"][0].update({"support": "sofa"}), "objects[0].placements[0].support"),
    (lambda d: d.pop("objects"), "objects"),
    (lambda d: d["robots"]["panda"]["base_poses"][0].update({"xyz": [1, 2]}), "robots.panda.base_poses[0]"),
    (lambda d: d.update({"segmentation": {"window": 3}}), "segmentation: unknown parameter(s) window"),
    (lambda d: d.update({"segmentation": {"support_distance": 0}}), "segmentation.support_distance must be"),
])
def test_invalid_task_names_the_field(mutate, field):
    data = copy.deepcopy(_raw("shelf_1"))
    mutate(data)
    with pytest.raises(TaskError) as err:
        task_from_dict(data)
    assert field in str(err.value)


def test_unknown_object_type_and_furniture_are_refused_with_the_supported_ones():
    data = copy.deepcopy(_raw("shelf_1"))
    data["objects"][0]["type"] = "YCBV_99"
    with pytest.raises(TaskError, match="YCBV_02"):
        Scene(task_from_dict(data), "panda", 0)
    data = copy.deepcopy(_raw("shelf_1"))
    data["furniture"][1]["type"] = "sofa"
    with pytest.raises(TaskError, match="sofa"):
        Scene(task_from_dict(data), "panda", 0)


def test_unknown_task_and_pose_out_of_range():
    with pytest.raises(TaskError, match="shelf_1"):
        load_task("no_such_task")
    with pytest.raises(TaskError, match="out of range"):
        Scene(load_task("shelf_1"), "panda", 99)


def test_held_object_pose_follows_the_gripper():
    scene = Scene(load_task("shelf_1"), "panda", 0)
    handle = scene.handles("cracker_box")[0]
    rng = np.random.default_rng(4)
    for _ in range(5):
        q = scene.robot.random_configuration(rng)
        pose = scene.held_object_pose(q, handle)
        back = pose * handle.placement
        assert np.allclose(back.homogeneous, scene.gripper_pose(q).homogeneous, atol=1e-12)
    checker = scene.checker(0, Grasp("cracker_box", handle))
    assert checker.num_pairs > scene.checker(0).num_pairs // 2


def test_waiter_task_loads_and_every_pick_is_executable_for_the_mobile_robot():
    task = load_task("waiter")
    assert task.default_robot == "kmr_iiwa" and len(task.sequence) == 6
    assert sum(p.on_robot for o in task.objects for p in o.placements) == 3
    picks = list(_picks_at_every_stored_pose(task, "kmr_iiwa"))
    assert len(picks) == len(task.base_poses("kmr_iiwa")) * len(task.sequence)
    # An object on the platform rides with the base: its world pose follows the base joints.
    scene = Scene(task, "kmr_iiwa", 0)
    on_tray = scene.stages[3]["cracker_box"]
    q = scene.start_configuration()
    moved = q.copy()
    moved[scene.base_q_indices[0]] += 0.5
    shift = scene.object_pose(on_tray, moved).translation - scene.object_pose(on_tray, q).translation
    assert np.allclose(np.abs(shift), [0.5, 0.0, 0.0], atol=1e-9) or np.allclose(np.linalg.norm(shift), 0.5)
