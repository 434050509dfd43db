"""Base-pose checks: the straight-carry check of narrow-passage tasks and the passage check of every
task with a tunnel refuse poses the planner cannot solve from (every seed timed out there) and
accept the stored poses."""

import numpy as np
import pytest

from demo_planner_ros.cli import main as cli_main
from demo_planner_ros.geometry import se3_from_xyzquat
from demo_planner_ros.planning.base_poses import check_base_pose, passage_exits
from demo_planner_ros.planning.graph import ConstraintGraph
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import load_task, save_task

# Formerly tunnel/ur5 pose 3: the upper arm meets the tunnel's top before the box is out.
BLOCKED_UR5_POSE = se3_from_xyzquat([0.190143498, -0.362365834, 0.896307437,
                                     0.0, 0.0, 0.628861706663, 0.777517172732])


# gtamp_tunnel_0/iiwa pose 5 before the passage check (tools/import_gtamp_recordings.py re-drew it).
FORMER_IIWA_TUNNEL_POSE_5 = se3_from_xyzquat([-0.159567673, 0.482515927, 1.123871088,
                                             0.0, 0.0, 0.74195173323, 0.670453298565])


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


def test_without_straight_carries_the_passage_check_still_refuses_it():
    task = load_task("tunnel")
    task.straight_carries = False
    check = check_base_pose(task, "ur5", BLOCKED_UR5_POSE, np.random.default_rng(0), attempts_per_end=30)
    assert not check.ok
    assert check.reason.startswith("pick 1 (sugar_box): no handle grasps it at both ends and slides it out of "
                                   "the passage (pick towards [0.15 0.   0.  ] m)"), check.reason


def test_the_real_tunnel_recording_slides_in_towards_its_start_and_out_towards_its_goal():
    scene = Scene(load_task("gtamp_tunnel_0"), "iiwa", 0)
    graph = ConstraintGraph(scene)
    (into,), (out_of,) = passage_exits(graph, 0).items(), passage_exits(graph, 1).items()
    # The box rests in the tunnel between the two picks; it came from +x and leaves towards -x, far
    # enough that its bounding sphere (0.10 m) clears the 0.1 m slab of blocking walls.
    assert into[0] == "release" and out_of[0] == "pick"
    assert into[1][0] > 0.14 and out_of[1][0] < -0.15
    assert np.allclose(into[1][1:], 0.0) and np.allclose(out_of[1][1:], 0.0)
    assert passage_exits(ConstraintGraph(Scene(load_task("gtamp_shelf_1"), "iiwa", 0)), 0) == {}


@pytest.mark.parametrize("pose_id, ok", [(0, True), (5, False)])
def test_a_pose_whose_handles_cannot_push_the_box_into_the_tunnel_is_refused(pose_id, ok):
    # Formerly gtamp_tunnel_0/iiwa pose 5, unsolved at every seed (60 s): handleZpxSm, the one handle
    # that slides the box out of the tunnel towards +x, has no collision-free grasp at its start
    # (0 of 300 IK attempts, tools/handle_ends.py).
    task = load_task("gtamp_tunnel_0")
    pose = task.base_poses("iiwa")[0] if ok else FORMER_IIWA_TUNNEL_POSE_5
    check = check_base_pose(task, "iiwa", pose, np.random.default_rng(0))
    assert check.ok == ok, check.reason
    if not ok:
        assert "pick 0 (sugar_box): no handle grasps it at both ends and slides it out of the passage" in check.reason


def test_sample_poses_check_calls_a_stored_pose_failing_only_after_every_round(tmp_path, capsys):
    # Stored tunnel/ur5 pose 0, which the planner solves: the first round of 15 attempts (seed 0)
    # finds no witness, the second does. The blocked pose has none in any round.
    task = load_task("tunnel")
    task.robots["ur5"] = [task.base_poses("ur5")[0], BLOCKED_UR5_POSE]
    path = tmp_path / "tunnel_two_poses.yaml"
    save_task(task, path)
    assert cli_main(["sample-poses", "--task", str(path), "--robot", "ur5", "--check"]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].endswith("ur5 pose 0: ok"), lines
    assert "ur5 pose 1: fails in 5 round(s): pick " in lines[1], lines
    assert cli_main(["sample-poses", "--task", str(path), "--robot", "ur5", "--check", "--rounds", "1"]) == 1
    assert "ur5 pose 0: fails in 1 round(s)" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        cli_main(["sample-poses", "--task", str(path), "--robot", "ur5", "--check", "--rounds", "0"])
