"""A regrasp on a placement the planner chooses, where no handle can do a pick's two ends, and the
switch that keeps the demonstration's placements exactly."""

from __future__ import annotations

from demo_planner_ros.planning.api import PlannerConfig, PlanRequest, plan
from demo_planner_ros.scene.placement import is_placed
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import load_task

# gtamp_shelf_2 from the benchmark's UR5 pose 2: the standing bottle's start can be grasped only
# through handleXmy, its goal only through handleXpy (docs/results/feasibility_2026_12_24).
REQUEST = dict(task="gtamp_shelf_2", robot="ur5", robot_pose_id=2, planner="demo_guided", seed=3,
               max_planning_time=60)


def test_ur5_pose_2_puts_the_mustard_bottle_down_to_grasp_it_again_and_says_so():
    """The planner splits the bottle's pick by a put-down on the table: one more placement stage,
    whose picks' reachability check passes (the search then starts: one iteration here). The
    outcome names the placement, the handles and the reason."""
    outcome = plan(PlanRequest(**REQUEST, max_iterations=1))
    assert outcome.message == "iteration limit (1) reached"
    (departure,) = outcome.departures
    assert departure.object_id == "mustard_bottle" and departure.stage == 2 and departure.support == "table"
    assert "released through handleXmy, grasped again through handleXpy" in departure.why
    assert departure.why.startswith("no handle both grasps it at its start placement (stage 1) and releases it "
                                    "at its goal placement (stage 2)")
    assert 0.0 < departure.distance_m <= 0.3
    scene = Scene(load_task("gtamp_shelf_2"), "ur5", 2)
    bottle = scene.object_types["mustard_bottle"]
    assert is_placed(bottle, departure.pose, scene.support_surfaces())
    resting = {oid: p for oid, p in scene.stages[1].items() if oid != "mustard_bottle"}
    assert scene.checker_for({**resting, "mustard_bottle": type(scene.stages[1]["mustard_bottle"])(
        "table", departure.pose)}).state_feasible
    assert outcome.summary()["departures"][0]["object"] == "mustard_bottle"


def test_placements_adapt_false_keeps_the_demonstration_and_refuses_the_same_pose():
    kept = plan(PlanRequest(**{**REQUEST, "max_planning_time": 8},
                            config=PlannerConfig().with_overrides({"placements.adapt": "false"})))
    assert not kept.success and not kept.departures
    # Its handle for the grasp (handleXmy) cannot release it there; the one that could never grasped it.
    assert "mustard_bottle cannot be released at its goal placement (stage 2)" in kept.message
