"""Message <-> core conversions of the ROS layer (no DDS): frames, checks, results, markers, YAML."""

from __future__ import annotations

import numpy as np
import pytest
from demo_planner_msgs.msg import DemoFrame, ManipulationStep
from demo_planner_msgs.srv import PlanFromDemonstration
from geometry_msgs.msg import Pose
from visualization_msgs.msg import Marker

from demo_planner_ros.demonstration.mcap_io import DemoFrameData
from demo_planner_ros.geometry import QUAT_NORM_TOLERANCE, pose_distance
from demo_planner_ros.planning.api import PlanRequest, plan
from demo_planner_ros.ros.conversions import (
    FieldError,
    FrameError,
    check_frame,
    duration_to_seconds,
    failed_result,
    frame_from_msg,
    frame_to_msg,
    message_to_data,
    outcome_to_result,
    set_message_fields,
    trajectory_positions,
)
from demo_planner_ros.ros.markers import gripper_path, key_object_poses, path_markers, scene_markers
from demo_planner_ros.ros.plan_client import request_from_yaml, response_to_yaml
from demo_planner_ros.scene.object_models import convex_model
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import load_task


def _frame(**overrides) -> DemoFrameData:
    values = dict(stamp=12.345678901, frame_id="world", object_ids=["cracker_box", "sugar_box"],
                  poses=[[0.2, -0.25, 0.858, 0, 0, 0, 1],
                         [0.1, 0.2, 0.9, 0, 0, 0.7071067811865476, 0.7071067811865476]],
                  grasped=[True, False], confidence=[0.9, 0.25])
    values.update(overrides)
    return DemoFrameData(**values)


def test_frame_round_trip_keeps_everything() -> None:
    frame = _frame()
    back = frame_from_msg(frame_to_msg(frame))
    assert back.object_ids == frame.object_ids and back.frame_id == "world"
    assert back.stamp == pytest.approx(frame.stamp, abs=1e-9)
    np.testing.assert_array_equal(back.poses, frame.poses)
    np.testing.assert_array_equal(back.grasped, [True, False])
    np.testing.assert_allclose(back.confidence, [0.9, 0.25], atol=1e-6)  # float32 on the wire
    no_conf = frame_from_msg(frame_to_msg(_frame(confidence=None)))
    assert no_conf.confidence is None
    assert frame_from_msg(frame_to_msg(frame), stamp=3.0).stamp == 3.0


def test_frame_to_msg_leaves_out_objects_not_seen() -> None:
    # A NaN row is an object the estimator lost: the message lists the objects seen, so the node,
    # which refuses NaN poses, takes replayed frames with dropouts.
    frame = _frame(poses=[[np.nan] * 7, [0.1, 0.2, 0.9, 0, 0, 0, 1]])
    msg = frame_to_msg(frame)
    assert list(msg.object_ids) == ["sugar_box"] and list(msg.grasped) == [False]
    assert list(msg.confidence) == [pytest.approx(0.25)]
    check_frame(frame_from_msg(msg), ["cracker_box", "sugar_box"], "world")


def test_length_mismatch_refused() -> None:
    msg = frame_to_msg(_frame())
    msg.grasped = [True]
    with pytest.raises(FrameError, match="2 object ids but 1 grasped"):
        frame_from_msg(msg)
    msg = frame_to_msg(_frame())
    msg.poses = [Pose()]
    msg.confidence = [0.5, 0.5, 0.5]
    with pytest.raises(FrameError, match="1 poses, 3 confidence"):
        frame_from_msg(msg)
    dup = DemoFrame(object_ids=["a", "a"], poses=[Pose(), Pose()], grasped=[False, False])
    with pytest.raises(FrameError, match="duplicate"):
        frame_from_msg(dup)


def test_frame_checks() -> None:
    known = ["cracker_box", "sugar_box"]
    check_frame(_frame(), known, "world")
    check_frame(_frame(frame_id=""), known, "world")          # unset frame id = the world frame
    # A quaternion slightly off unit norm (float noise) passes; beyond the tolerance it does not.
    slightly = 1.0 + QUAT_NORM_TOLERANCE / 2
    check_frame(_frame(poses=[[0, 0, 1, 0, 0, 0, slightly], [0, 0, 1, 0, 0, 0, 1]]), known)
    cases = {
        "NaN or infinite pose for sugar_box": _frame(poses=[[0, 0, 1, 0, 0, 0, 1], [np.nan, 0, 1, 0, 0, 0, 1]]),
        "norm 1.1000": _frame(poses=[[0, 0, 1, 0, 0, 0, 1.1], [0, 0, 1, 0, 0, 0, 1]]),
        "norm 0.0000": _frame(poses=[[0, 0, 1, 0, 0, 0, 0], [0, 0, 1, 0, 0, 0, 1]]),
        "unknown object id.*'mug'": _frame(object_ids=["cracker_box", "mug"]),
        "confidence outside": _frame(confidence=[1.5, 0.2]),
        "frame_id 'camera'": _frame(frame_id="camera"),
    }
    for pattern, frame in cases.items():
        with pytest.raises(FrameError, match=pattern):
            check_frame(frame, known, "world")


@pytest.fixture(scope="module")
def solved():
    """A real keypoint plan of shelf_1 (panda, pose 0, no demonstration: the task's placements)."""
    outcome = plan(PlanRequest("shelf_1", "panda", 0, None, "keypoint", seed=1, max_planning_time=20))
    assert outcome.success, outcome.message
    return outcome


def test_outcome_to_result(solved) -> None:
    result = outcome_to_result(7, solved, "world")
    traj = result.trajectory
    assert result.job_id == 7 and result.success and result.planner == "keypoint"
    assert result.num_grasps == solved.num_grasps == 1
    assert result.path_length == pytest.approx(solved.path_length)
    assert list(traj.joint_names) == [f"panda_joint{i}" for i in range(1, 8)] + [
        "panda_finger_joint1", "panda_finger_joint2"]
    assert traj.header.frame_id == "world"
    assert len(traj.points) == len(solved.trajectory.points)
    times = [duration_to_seconds(p.time_from_start) for p in traj.points]
    assert np.all(np.diff(times) > 0) and times[-1] == pytest.approx(solved.trajectory.duration, abs=1e-9)
    q = trajectory_positions(traj)
    np.testing.assert_allclose(q, [p.positions for p in solved.trajectory.points])
    assert all(len(p.velocities) == 9 and len(p.accelerations) == 9 for p in traj.points)
    # Steps index trajectory points: contiguous, in range, in the planner's order.
    actions = [s.action for s in result.steps]
    assert actions[:1] == ["transit"] and "grasp" in actions and "release" in actions
    assert result.steps[0].first_point == 0 and result.steps[-1].last_point == len(traj.points) - 1
    for a, b in zip(result.steps, result.steps[1:]):
        assert a.last_point == b.first_point and a.first_point <= a.last_point
    # Fingers close at the grasp: finger positions drop between the grasp step's first and last point.
    grasp = next(s for s in result.steps if s.action == "grasp")
    assert q[grasp.last_point, 7] < q[grasp.first_point, 7] - 1e-3


def test_failed_result() -> None:
    result = failed_result(3, "demo_guided", "bag not found", 0.5)
    assert (result.job_id, result.success, result.message, result.planner) == (3, False, "bag not found", "demo_guided")
    assert len(result.trajectory.points) == 0 and len(result.steps) == 0


def test_markers_follow_the_plan(solved) -> None:
    scene = Scene(load_task("shelf_1"), "panda", 0)
    result = outcome_to_result(1, solved)
    q = trajectory_positions(result.trajectory)
    markers = path_markers(scene, q, result.steps).markers
    assert markers[0].action == Marker.DELETEALL
    line = markers[1]
    assert line.type == Marker.LINE_STRIP and len(line.points) == len(q)
    start = scene.gripper_pose(q[0]).translation
    assert (line.points[0].x, line.points[0].y, line.points[0].z) == pytest.approx(tuple(start))
    path = gripper_path(scene, q)
    assert np.linalg.norm(np.diff(path, axis=0), axis=1).max() < 0.2  # a continuous path, not jumps
    # The object at the grasp is where the task puts it at the start, at the release where the goal is
    # (gripper FK * handle^-1; IK and placement tolerances are millimetres).
    keys = key_object_poses(scene, q, result.steps)
    assert [k.action for k in keys] == ["grasp", "release"]
    start_pose = scene.stages[0]["cracker_box"].pose
    goal_pose = scene.stages[-1]["cracker_box"].pose
    for key, expected in zip(keys, (start_pose, goal_pose)):
        dt, dr = pose_distance(key.pose, expected)
        assert dt < 0.02 and dr < np.radians(5), (key.action, dt, dr)
    # The cracker box drawn as the triangles of its collision model (the mesh's hull), at the key pose.
    hull = convex_model(scene.object_types["cracker_box"].shapes[0].model)
    drawn = [m for m in markers if m.ns in ("grasp_poses", "release_poses")]
    assert len(drawn) == 2 and all(m.type == Marker.TRIANGLE_LIST for m in drawn)
    assert all(len(m.points) == 3 * len(hull.faces) for m in drawn)
    assert drawn[0].pose.position.x == pytest.approx(keys[0].pose.translation[0])


def test_scene_markers() -> None:
    scene = Scene(load_task("tunnel"), "panda", 0)
    markers = scene_markers(scene, "world").markers
    by_ns: dict[str, list[Marker]] = {}
    for m in markers[1:]:
        by_ns.setdefault(m.ns, []).append(m)
    visible = sum(1 for p in scene.furniture for s in p.shapes if s.name not in p.robot_ignored)
    assert len(by_ns["furniture"]) == visible
    assert visible < sum(len(p.shapes) for p in scene.furniture)   # the tunnel's invisible walls are left out
    assert len(by_ns["objects"]) == len(scene.object_ids)
    assert len({m.id for m in by_ns["furniture"]}) == visible       # ids unique per namespace
    base = by_ns["robot_base"][0]
    assert (base.pose.position.x, base.pose.position.y) == pytest.approx(tuple(scene.robot.base_pose.translation[:2]))
    obj = by_ns["objects"][0]
    placed = scene.object_pose(scene.stages[0]["sugar_box"])
    assert (obj.pose.position.x, obj.pose.position.z) == pytest.approx((placed.translation[0], placed.translation[2]))


def test_request_yaml_like_ros2_service_call() -> None:
    request = request_from_yaml("{task: shelf_1, planner: demo_guided, wait: true, robot_pose_id: -1, "
                                "max_planning_time: 5, seed: 3}")
    assert (request.task, request.planner, request.wait, request.robot_pose_id) == ("shelf_1", "demo_guided", True, -1)
    assert request.max_planning_time == 5.0 and isinstance(request.max_planning_time, float) and request.seed == 3
    assert request_from_yaml("").task == ""
    assert request_from_yaml("task: tunnel\nwait: false\n").task == "tunnel"
    for text, pattern in {"{taks: shelf_1}": "unknown field 'taks'.*fields: task",
                          "{seed: -1}": "out of the uint32 range",
                          "{wait: yes please}": "expected true or false",
                          "{task: 3}": "expected a string",
                          "{robot_pose_id: 1.5}": "expected an integer",
                          "[1, 2]": "expected a mapping",
                          "{task: [}": "not valid YAML"}.items():
        with pytest.raises(FieldError, match=pattern):
            request_from_yaml(text)


def test_response_yaml(solved) -> None:
    import yaml

    response = PlanFromDemonstration.Response(accepted=True, job_id=4, message="ok",
                                              result=outcome_to_result(4, solved))
    data = yaml.safe_load(response_to_yaml(response))
    assert data["accepted"] is True and data["result"]["job_id"] == 4
    assert len(data["result"]["trajectory"]["points"]) == len(solved.trajectory.points)
    assert data["result"]["steps"][0]["action"] == "transit"
    brief = yaml.safe_load(response_to_yaml(response, brief=True))
    assert brief["result"]["trajectory"]["points"] == f"<{len(solved.trajectory.points)} points>"
    step = message_to_data(ManipulationStep(action="grasp", first_point=2, last_point=5))
    assert step == {"action": "grasp", "object_id": "", "handle": "", "first_point": 2, "last_point": 5}
    nested = set_message_fields(PlanFromDemonstration.Response(), {"result": {"job_id": 9, "message": "x"}})
    assert nested.result.job_id == 9 and nested.result.message == "x"
