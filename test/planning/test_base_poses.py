"""Base-pose checks: the straight-carry check of narrow-passage tasks refuses a pose the planner
cannot solve from (every seed timed out there, both planners, 180 s) and accepts the stored poses."""

import numpy as np
import pytest

from demo_planner_ros.geometry import se3_from_xyzquat
from demo_planner_ros.planning.base_poses import check_base_pose
from demo_planner_ros.scene.task import load_task

# Formerly tunnel/ur5 pose 3: the upper arm meets the tunnel's top before the box is out.
BLOCKED_UR5_POSE = se3_from_xyzquat([0.190143498, -0.362365834, 0.896307437,
                                     0.0, 0.0, 0.628861706663, 0.777517172732])


def test_tunnel_refuses_a_base_pose_whose_carry_cannot_slide_out():
    task = load_task("tunnel")
    assert task.straight_carries
    check = check_base_pose(task, "ur5", BLOCKED_UR5_POSE, np.random.default_rng(0), attempts_per_end=30)
    assert not check.ok
    assert "carries it straight" in check.reason and "pick 1" in check.reason


@pytest.mark.parametrize("pose_id", [0, 3])
def test_stored_tunnel_poses_pass_the_straight_carry_check(pose_id):
    task = load_task("tunnel")
    check = check_base_pose(task, "ur5", task.base_poses("ur5")[pose_id], np.random.default_rng(0),
                            attempts_per_end=30)
    assert check.ok, check.reason


def test_the_check_is_off_for_tasks_that_do_not_ask_for_it():
    task = load_task("tunnel")
    task.straight_carries = False
    check = check_base_pose(task, "ur5", BLOCKED_UR5_POSE, np.random.default_rng(0), attempts_per_end=30)
    assert check.ok, check.reason
