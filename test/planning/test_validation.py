"""`validate` applies every rule of the benchmark's path checker: a real planned path passes, and the
same path tampered with to break one rule is refused with a message naming the rule, the waypoint
and the object. Also: plan(PlanRequest()) never reports a path validate refuses, and bad input is a clear error."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pinocchio as pin
import pytest

from demo_planner_ros.cli import main as cli_main
from demo_planner_ros.geometry import se3_from_xyzquat, xyzquat_from_se3
from demo_planner_ros.planning.api import PlanOutcome, PlanRequest, plan
from demo_planner_ros.planning.path import ManipulationPath
from demo_planner_ros.planning.planner import _require_valid
from demo_planner_ros.planning.problem import END_PLACEMENT_TOLERANCE, build_problem, load_demonstration
from demo_planner_ros.planning.validation import ValidationParams, validate_path
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import TaskError, load_task


@pytest.fixture(scope="module")
def planned() -> ManipulationPath:
    """A real path with two objects: each is held once while the other rests (shelf_2, 1.5-4 s)."""
    outcome = plan(PlanRequest("shelf_2", "panda", 0, planner="demo_guided", seed=2, max_planning_time=60))
    assert outcome.success, outcome.message
    return outcome.path


def _copy(path: ManipulationPath) -> ManipulationPath:
    """A copy through the file form (its waypoints can be replaced without touching the fixture's)."""
    return ManipulationPath.from_json(path.to_json())


def _indices(path: ManipulationPath, held: str | None) -> list[int]:
    """Waypoints inside a run of one state (neither end of the run), with `held` in the hand."""
    w = path.waypoints
    return [k for k in range(1, len(w) - 1)
            if w[k].held == held and w[k - 1].state == w[k].state == w[k + 1].state]


def _move(path: ManipulationPath, k: int, object_id: str, dxyz) -> None:
    i = path.object_ids.index(object_id)
    objects = path.waypoints[k].objects.copy()
    pose = se3_from_xyzquat(objects[i])
    objects[i] = xyzquat_from_se3(pin.SE3(pose.rotation, pose.translation + np.asarray(dxyz, dtype=float)))
    path.waypoints[k] = dataclasses.replace(path.waypoints[k], objects=objects)


def _set_joints(path: ManipulationPath, k: int, values: dict[int, float]) -> None:
    q = path.waypoints[k].q.copy()
    q[list(values)] = list(values.values())
    path.waypoints[k] = dataclasses.replace(path.waypoints[k], q=q)


def _problems(path: ManipulationPath, rule: str) -> list[str]:
    report = validate_path(path)
    return [p for p in report.problems if p.startswith(rule)]


def test_the_planned_path_passes_every_rule(planned):
    report = validate_path(planned, task=load_task("shelf_2"))   # in memory, against a Task
    assert report.valid, report.problems
    assert report.checked_configurations > len(planned.waypoints)


def test_start_and_goal_placements_within_the_benchmark_precision(planned):
    path = _copy(planned)
    last = len(path.waypoints) - 1
    _move(path, 0, "cracker_box", (0.0005, 0, 0))      # 0.5 mm: within SE3 precision 1e-3
    assert not _problems(path, "start/goal placement")
    _move(path, 0, "cracker_box", (0.001, 0, 0))       # 1.5 mm
    _move(path, last, "mustard_bottle", (0, 0.0015, 0))
    found = _problems(path, "start/goal placement")
    assert any("waypoint 0: object cracker_box is 1.5 mm from the task's start placement" in p for p in found)
    assert any(f"waypoint {last}: object mustard_bottle is 1.5 mm from the task's goal placement" in p
               for p in found), found


def test_robot_starts_and_ends_at_the_start_configuration_fingers_included(planned):
    path = _copy(planned)
    last = len(path.waypoints) - 1
    for k in (0, last):
        _set_joints(path, k, {7: path.waypoints[k].q[7] - 5e-4})    # one finger joint, 5e-4 > 1e-4
    found = _problems(path, "start/goal configuration")
    assert len(found) == 2 and "waypoint 0: robot start" in found[0] and f"waypoint {last}: robot end" in found[1]
    assert "distance 5.00e-04" in found[0]


def test_collision_of_the_held_object_with_the_fingers_is_not_exempt(planned):
    path = _copy(planned)
    k = _indices(path, "cracker_box")[5]
    _set_joints(path, k, {7: 0.0, 8: 0.0})             # fingers shut on the box
    found = _problems(path, "collision")
    assert found and f"waypoints {k - 1}-{k}" in found[0], found
    assert "finger" in found[0] and "cracker_box" in found[0]


def test_collision_of_a_resting_object_with_its_support_is_not_exempt(planned):
    path = _copy(planned)
    resting = _indices(path, "cracker_box")               # mustard bottle rests while the box moves
    for k in range(resting[0] - 1, resting[-1] + 2):
        _move(path, k, "mustard_bottle", (0, 0, -0.003))   # 3 mm down: into its support
    found = _problems(path, "collision")
    assert found and any("mustard_bottle" in p and ("table" in p or "shelf" in p) for p in found), found


def test_every_object_grasped_or_placed(planned):
    path = _copy(planned)
    k = _indices(path, "cracker_box")[3]
    _move(path, k, "mustard_bottle", (0, 0, 0.005))        # a resting object floats 5 mm up
    j = _indices(path, "mustard_bottle")[3]
    _move(path, j, "mustard_bottle", (0.002, 0, 0))        # the held object slips 2 mm off its handle
    found = _problems(path, "grasped or placed")
    assert any(f"waypoint {k}: object mustard_bottle is neither grasped nor placed" in p for p in found), found
    assert any(f"waypoint {j}: held object mustard_bottle is not grasped" in p for p in found), found
    # The benchmark's grasp test also asks for a usable handle (clearance <= the gripper's).
    path = _copy(planned)
    label = path.waypoints[j].state
    unusable = dataclasses.replace(label, handle="no_such_handle")
    path.waypoints = [dataclasses.replace(w, state=unusable) if w.state == label else w for w in path.waypoints]
    assert any("not a usable handle" in p for p in _problems(path, "grasped or placed"))


def test_placed_objects_do_not_move(planned):
    path = _copy(planned)
    k = _indices(path, "mustard_bottle")[4]
    _move(path, k, "cracker_box", (0.002, 0, 0))           # still placed, but it slides 2 mm and back
    found = _problems(path, "placed objects do not move")
    assert any(f"waypoints {k - 1}-{k}: placed object cracker_box moves" in p for p in found), found
    assert not _problems(path, "grasped or placed")


def test_plan_reports_failure_when_validation_refuses(planned):
    path = _copy(planned)
    _set_joints(path, 0, {0: path.waypoints[0].q[0] + 0.01})
    outcome = PlanOutcome(True, "solved", "demo_guided", path=path)
    _require_valid(outcome, Scene(load_task("shelf_2"), "panda", 0), ValidationParams())
    assert not outcome.success and outcome.trajectory is None
    assert outcome.message.startswith("the path failed validation: start/goal configuration: waypoint 0")


def test_nan_waypoint_and_bad_resolution_are_clear_errors(planned, tmp_path, capsys):
    path = _copy(planned)
    _set_joints(path, 5, {3: float("nan")})
    file = tmp_path / "nan.json"
    file.write_text(json.dumps(path.to_json()))
    assert cli_main(["validate", str(file)]) == 1
    assert "waypoint 5: q has non-finite values (NaN or infinity)" in capsys.readouterr().out
    path = _copy(planned)
    objects = path.waypoints[7].objects.copy()
    objects[0, 3:] *= 1.5                   # a quaternion of norm 1.5 (the others are unit)
    path.waypoints[7] = dataclasses.replace(path.waypoints[7], objects=objects)
    problems = validate_path(path).problems
    assert problems == [f"waypoint 7: object {path.object_ids[0]}: quaternion norm 1.5000 is not 1 (tolerance 0.01)"]
    good = tmp_path / "good.json"
    planned.save(good)
    with pytest.raises(SystemExit) as stop:   # argparse refuses it, naming the flag
        cli_main(["validate", str(good), "--resolution", "0"])
    assert stop.value.code == 2
    assert "argument --resolution: must be a finite number > 0, got 0" in capsys.readouterr().err
    with pytest.raises(ValueError, match="resolution"):
        ValidationParams(resolution=float("nan"))


def test_start_and_goal_placements_are_the_tasks_and_a_disagreeing_demonstration_is_refused():
    task = load_task("shelf_2")
    scene = Scene(task, "panda", 0)
    demo = load_demonstration(None, scene)
    build_problem(scene, demo)
    for oid in task.object_ids:
        assert scene.stages[0][oid] == task.object(oid).placements[0]
        assert scene.stages[-1][oid] == task.object(oid).placements[-1]
    # The task's start of the cracker box 3 cm away from where it was (29 mm from the demonstration's).
    box = task.object("cracker_box")
    first = box.placements[0]
    moved = dataclasses.replace(first, pose=pin.SE3(first.pose.rotation, first.pose.translation + [0.03, 0, 0]))
    task.objects[task.object_ids.index("cracker_box")] = dataclasses.replace(
        box, placements=(moved,) + box.placements[1:])
    assert END_PLACEMENT_TOLERANCE[0] < 0.03
    with pytest.raises(TaskError, match=r"start placement of object cracker_box \(stage 0\): 2\d\.\d mm"):
        build_problem(Scene(task, "panda", 0), demo)
    # And its goal: stage 2 is the last of shelf_2's two picks.
    task = load_task("shelf_2")
    bottle = task.object("mustard_bottle")
    goal = bottle.placements[-1]
    moved = dataclasses.replace(goal, pose=pin.SE3(goal.pose.rotation, goal.pose.translation + [0, 0.05, 0]))
    task.objects[task.object_ids.index("mustard_bottle")] = dataclasses.replace(
        bottle, placements=bottle.placements[:-1] + (moved,))
    with pytest.raises(TaskError, match=r"goal placement of object mustard_bottle \(stage 2\): \d\d\.\d mm"):
        build_problem(Scene(task, "panda", 0), demo)


@pytest.fixture(scope="module")
def waiter_path() -> ManipulationPath:
    """A real mobile-robot path (bundled waiter, pose 2, seed 1: 442 iterations, 4-8 s): objects ride on
    the KMR's platform while its base moves."""
    outcome = plan(PlanRequest("waiter", "kmr_iiwa", 2, planner="demo_guided", seed=1, max_planning_time=120))
    assert outcome.success, outcome.message
    return outcome.path


def _riding(path: ManipulationPath) -> tuple[int, str]:
    """A waypoint inside a state where the base moves and a resting object moves with it, and that object."""
    scene = Scene(load_task(path.task), path.robot, path.robot_pose_id)
    base, w = scene.base_q_indices, path.waypoints
    for k in range(len(w) // 2, len(w) - 1):
        if w[k - 1].state == w[k].state == w[k + 1].state and np.any(w[k].q[base] != w[k + 1].q[base]):
            for i, oid in enumerate(path.object_ids):
                if oid != w[k].held and np.any(w[k].objects[i] != w[k + 1].objects[i]):
                    return k, oid
    raise AssertionError("no waypoint where an object rides on the moving base")


def test_objects_riding_on_the_mobile_base_must_stay_placed_on_it(waiter_path):
    assert validate_path(waiter_path).valid
    k, oid = _riding(waiter_path)
    shifted = _copy(waiter_path)
    _move(shifted, k, oid, (0.005, 0.0, 0.0))         # slides 5 mm on the platform
    found = _problems(shifted, "placed objects do not move")
    assert any(f"waypoints {k - 1}-{k}: placed object {oid} moves" in p for p in found), found
    lifted = _copy(waiter_path)
    _move(lifted, k, oid, (0.0, 0.0, 0.03))           # floats 3 cm above it
    found = _problems(lifted, "grasped or placed")
    assert len(found) == 1 and found[0].startswith(f"grasped or placed: waypoint {k}: object {oid} is neither "
                                                   f"grasped nor placed (nearest: face "), found
    assert " on robot_platform at 31." in found[0], found   # 3 cm above the platform, which it rode on
