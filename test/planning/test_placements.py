"""A regrasp on a placement the planner chooses, where no handle can do a pick's two ends, and the
switch that keeps the demonstration's placements exactly."""

from __future__ import annotations

import numpy as np

from demo_planner_ros.planning.api import PlannerConfig, PlanRequest, plan
from demo_planner_ros.scene.placement import is_placed
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import load_task


def test_ur5_pose_2_puts_the_mustard_bottle_down_to_grasp_it_again_and_says_so():
    """gtamp_shelf_2, the benchmark's UR5 pose 2: the standing bottle's start can be grasped only
    through handleXmy and its goal only through handleXpy. The planner puts it down on the table
    between the two grasps, and the outcome names that placement; the path passed validate."""
    request = dict(task="gtamp_shelf_2", robot="ur5", robot_pose_id=2, planner="demo_guided", seed=3,
                   max_planning_time=60)
    outcome = plan(PlanRequest(**request))
    assert outcome.success, outcome.message
    (departure,) = outcome.departures
    assert departure.object_id == "mustard_bottle" and departure.stage == 2 and departure.support == "table"
    assert "handleXmy" in departure.why and "handleXpy" in departure.why
    assert 0.0 < departure.distance_m <= 0.3
    scene = Scene(load_task("gtamp_shelf_2"), "ur5", 2)
    assert is_placed(scene.object_types["mustard_bottle"], departure.pose, scene.support_surfaces())
    grasps = [(s.object_id, s.handle) for s in outcome.steps if s.action == "grasp"]
    assert grasps.count(("mustard_bottle", "handleXmy")) == 1 and grasps.count(("mustard_bottle", "handleXpy")) == 1
    assert outcome.num_grasps == 4
    assert outcome.summary()["departures"][0]["object"] == "mustard_bottle"

    exact = PlannerConfig().with_overrides({"placements.adapt": "false"})
    kept = plan(PlanRequest(**{**request, "max_planning_time": 8}, config=exact))
    assert not kept.success and not kept.departures
    # Its handle for the grasp (handleXmy) cannot release it there; the one that could never grasped it.
    assert "mustard_bottle cannot be released at its goal placement (stage 2)" in kept.message
    assert np.isfinite(kept.planning_time)
