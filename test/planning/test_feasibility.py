"""The feasibility search: a start or goal no handle can grasp is proven so, with the nearest miss,
and the planner refuses such a pose at once."""

from __future__ import annotations

import json

import numpy as np

from demo_planner_ros.cli import main as cli_main
from demo_planner_ros.planning.api import PlannerConfig, PlanRequest, plan
from demo_planner_ros.planning.feasibility import FeasibilityParams, FeasibilitySearch, quick_check
from demo_planner_ros.scene.collision import Attachment, BodyGeometry, StateValidityChecker
from demo_planner_ros.scene.ik import InverseKinematics
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import load_task


def test_the_mustard_bottle_start_from_panda_pose_0_is_proven_ungraspable_handle_by_handle():
    """gtamp_shelf_2, the benchmark's Panda pose 0 (base 0.4 m above the table): the side handles
    miss, the top handle's hand hits the bottle; its goal on the shelf has a free grasp."""
    scene = Scene(load_task("gtamp_shelf_2"), "panda", 0)
    search = FeasibilitySearch(scene, InverseKinematics(scene.robot), np.random.default_rng(0))
    start = search.end("mustard_bottle", "start", starts=32, fits=4)
    kinds = {h.handle: h.kind for h in start.handles}
    assert not start.graspable and start.proven
    assert kinds["handleZmy"] == "hand in collision"
    assert kinds["handleXmy"] == kinds["handleXpy"] == "out of reach"
    best = start.best
    assert best.handle in ("handleXmy", "handleXpy") and np.rad2deg(best.miss_rad) > 2.0
    assert start.message().startswith("the start placement of mustard_bottle cannot be grasped from this "
                                      f"base pose (best: {best.handle}, ")
    goal = search.end("mustard_bottle", "goal", starts=32, fits=4)
    assert goal.graspable and not goal.proven
    free = next(h for h in goal.handles if h.free)
    checker = scene.checker_for({"mustard_bottle": scene.task.object("mustard_bottle").placements[-1]})
    assert checker.is_valid(free.q)     # the witness is a real collision-free contact


def test_the_planner_refuses_an_ungraspable_start_at_once_and_names_it():
    """The quick check runs where the reachability check's first rounds fail, before its further
    rounds: the refusal comes within seconds, not after a quarter of the time limit."""
    outcome = plan(PlanRequest("gtamp_shelf_2", "panda", 0, planner="keypoint", seed=1, max_planning_time=20))
    assert not outcome.success
    assert outcome.message.startswith("the start placement of mustard_bottle cannot be grasped from this base pose")
    assert outcome.planning_time < 5.0 and outcome.iterations == 0


def test_the_quick_check_passes_a_feasible_pose_and_leaves_the_search_as_it_was():
    """gtamp_shelf_2 Panda pose 4 (the bottle's start is grasped through handleXmy only, a rare IK
    draw) passes. A search whose reachability check passes never runs it: the same iterations and
    path with the check as without it."""
    scene = Scene(load_task("gtamp_shelf_2"), "panda", 4)
    assert quick_check(scene, list(scene.task.sequence), InverseKinematics(scene.robot),
                       np.random.default_rng(1), FeasibilityParams()) is None
    request = dict(task="gtamp_shelf_0", robot="ur5", robot_pose_id=0, planner="demo_guided", seed=2,
                   max_planning_time=30)
    checked = plan(PlanRequest(**request))
    unchecked = plan(PlanRequest(**request, config=PlannerConfig().with_overrides({"feasibility.check": "false"})))
    assert checked.success and unchecked.success
    assert checked.iterations == unchecked.iterations
    assert checked.path_length == unchecked.path_length


def test_the_feasibility_command_prints_and_records_each_pose_verdict(tmp_path, capsys):
    out = tmp_path / "verdicts.jsonl"
    assert cli_main(["feasibility", "--task", "gtamp_shelf_2", "--robot", "panda", "--poses", "0,4",
                     "--starts", "16", "--fits", "2", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "gtamp_shelf_2 panda pose 0: infeasible: the start placement of mustard_bottle cannot be grasped" in printed
    records = [json.loads(line) for line in out.read_text().splitlines()]
    assert [(r["pose"], r["verdict"]) for r in records] == [(0, "infeasible"), (4, "feasible")]
    assert records[0]["planner_quick_check"].startswith("the start placement of mustard_bottle")
    start = next(e for e in records[0]["ends"] if e["object"] == "mustard_bottle" and e["end"] == "start")
    assert {h["kind"] for h in start["handles"]} <= {"out of reach", "hand in collision"}


def test_ur5_pose_0_grasps_the_standing_mustard_bottle_by_its_meshes_where_its_hulls_hit_the_shelf():
    """gtamp_shelf_2, the benchmark's UR5 pose 0: the reachability check refused the bottle's start
    because the convex hull of the UR5's upper arm reaches into the shelf top at every grasp through
    handleXmy; the arm's mesh (the benchmark's model) does not. Where the hulls leave a pick without
    a grasp, the planner lets the meshes decide where a hull collides (`Scene.use_meshes`)."""
    scene = Scene(load_task("gtamp_shelf_2"), "ur5", 0)
    assert scene.use_meshes() and not scene.use_meshes()
    search = FeasibilitySearch(scene, InverseKinematics(scene.robot), np.random.default_rng(0))
    reach = {h.handle: h for h in search.end("mustard_bottle", "start", starts=64, fits=1).handles}["handleXmy"]
    assert reach.free
    placement = scene.task.object("mustard_bottle").placements[0]
    checker = scene.checker_for({"mustard_bottle": placement})
    assert checker.exact is not None and checker.is_valid(reach.q) and not checker.collisions(reach.q)
    robot = scene.robot
    hulls = StateValidityChecker(robot.model, robot.collision_model, robot.base_geometry_ids,
                                 [BodyGeometry(p.name, p.shapes, p.robot_ignored) for p in scene.furniture],
                                 {"mustard_bottle": (BodyGeometry("mustard_bottle",
                                                                  scene.object_types["mustard_bottle"].shapes),
                                                     Attachment(0, placement.pose))})
    assert not hulls.is_valid(reach.q)
    assert ("upper_arm_link_0", "shelf/top_desk") in hulls.collisions(reach.q)


def test_an_object_its_base_box_overlaps_is_proven_ungraspable_there_without_a_search():
    """gtamp_shelf_1, the benchmark's UR5 pose 10: the box under the lifted base overlaps the
    bottle's goal on the table (facts sheet 4.4), whatever the arm does."""
    scene = Scene(load_task("gtamp_shelf_1"), "ur5", 10)
    goal = FeasibilitySearch(scene, InverseKinematics(scene.robot), np.random.default_rng(0)).end(
        "mustard_bottle", "goal", starts=8, fits=1)
    assert goal.proven and {h.kind for h in goal.handles} == {"object in collision"}
    assert all(h.reached == 0 for h in goal.handles)
    assert "robot_base_box/box" in goal.message()
