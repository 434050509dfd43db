"""demo_planner_msgs as built by `make setup`: field layout, and real DDS round trips between nodes."""

from __future__ import annotations

import os
import time
import uuid

import pytest
import rclpy
from builtin_interfaces.msg import Duration
from demo_planner_msgs.msg import DemoFrame, ManipulationStep, PlanResult
from demo_planner_msgs.srv import PlanFromDemonstration
from geometry_msgs.msg import Pose
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
from trajectory_msgs.msg import JointTrajectoryPoint

TIMEOUT_S = 10.0


def test_message_fields_and_types() -> None:
    assert DemoFrame.get_fields_and_field_types() == {
        "header": "std_msgs/Header",
        "object_ids": "sequence<string>",
        "poses": "sequence<geometry_msgs/Pose>",
        "grasped": "sequence<boolean>",
        "confidence": "sequence<float>",
    }
    assert ManipulationStep.get_fields_and_field_types() == {
        "action": "string",
        "object_id": "string",
        "handle": "string",
        "first_point": "uint32",
        "last_point": "uint32",
    }
    assert PlanResult.get_fields_and_field_types() == {
        "job_id": "uint64",
        "success": "boolean",
        "message": "string",
        "demonstration": "string",
        "planner": "string",
        "iterations": "uint32",
        "planning_time": "double",
        "path_length": "double",
        "num_grasps": "uint32",
        "num_trees": "uint32",
        "trajectory": "trajectory_msgs/JointTrajectory",
        "steps": "sequence<demo_planner_msgs/ManipulationStep>",
    }


def test_service_fields_and_types() -> None:
    assert PlanFromDemonstration.Request.get_fields_and_field_types() == {
        "task": "string",
        "demonstration": "string",
        "robot": "string",
        "robot_pose_id": "int32",
        "planner": "string",
        "seed": "uint32",
        "max_planning_time": "double",
        "max_iterations": "uint32",
        "wait": "boolean",
    }
    assert PlanFromDemonstration.Response.get_fields_and_field_types() == {
        "accepted": "boolean",
        "job_id": "uint64",
        "message": "string",
        "result": "demo_planner_msgs/PlanResult",
    }


def test_field_ranges_are_enforced() -> None:
    # With field checks on (ROS_PYTHON_CHECK_FIELDS=1 or check_fields=True) the typed fields reject
    # values their wire type cannot hold: uint32 no negatives, string no numbers.
    with pytest.raises(AssertionError):
        ManipulationStep(check_fields=True, first_point=-1)
    with pytest.raises(AssertionError):
        ManipulationStep(check_fields=True, action=3)
    assert PlanFromDemonstration.Request(check_fields=True, robot_pose_id=-1).robot_pose_id == -1


def _unique(prefix: str) -> str:
    # Names unique per run: another pytest on this machine landing on the same domain cannot answer.
    return f"{prefix}_{uuid.uuid4().hex[:8]}"


def _filled_result(job_id: int) -> PlanResult:
    result = PlanResult(
        job_id=job_id,
        success=True,
        message="ok",
        planner="demo_guided",
        iterations=123,
        planning_time=0.25,
        path_length=3.5,
        num_grasps=1,
        num_trees=4,
    )
    result.trajectory.joint_names = ["panda_joint1", "panda_joint2", "panda_finger_joint1"]
    result.trajectory.points = [
        JointTrajectoryPoint(
            positions=[0.1, -0.2, 0.04],
            velocities=[0.0, 0.0, 0.0],
            time_from_start=Duration(sec=1, nanosec=500_000_000),
        )
    ]
    result.steps = [
        ManipulationStep(action="grasp", object_id="cracker_box", handle="top", first_point=0, last_point=0)
    ]
    return result


def test_plan_service_round_trip(ros_domain) -> None:
    service_name = _unique("/plan_from_demonstration")
    seen_requests: list[PlanFromDemonstration.Request] = []

    def handle(request, response):
        seen_requests.append(request)
        response.accepted = True
        response.job_id = 7
        response.message = f"planned {request.task}"
        response.result = _filled_result(job_id=7)
        return response

    server = rclpy.create_node(_unique("plan_server"), context=ros_domain)
    client_node = rclpy.create_node(_unique("plan_client"), context=ros_domain)
    executor = SingleThreadedExecutor(context=ros_domain)
    try:
        server.create_service(PlanFromDemonstration, service_name, handle)
        client = client_node.create_client(PlanFromDemonstration, service_name)
        executor.add_node(server)
        executor.add_node(client_node)
        assert client.wait_for_service(timeout_sec=TIMEOUT_S), "service not discovered"

        request = PlanFromDemonstration.Request(
            task="shelf_2", robot="panda", robot_pose_id=-1, planner="demo_guided",
            seed=42, max_planning_time=5.0, max_iterations=1000, wait=True,
        )
        future = client.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=TIMEOUT_S)
        assert future.done(), "no response within the timeout"
        response = future.result()
    finally:
        executor.shutdown()
        server.destroy_node()
        client_node.destroy_node()

    assert len(seen_requests) == 1
    got = seen_requests[0]
    assert (got.task, got.robot, got.robot_pose_id, got.seed, got.wait) == ("shelf_2", "panda", -1, 42, True)
    assert got.max_planning_time == 5.0 and got.max_iterations == 1000

    assert response.accepted and response.job_id == 7 and response.message == "planned shelf_2"
    result = response.result
    assert result == _filled_result(job_id=7)  # generated messages compare field by field
    assert (result.planner, result.iterations, result.num_trees) == ("demo_guided", 123, 4)
    assert list(result.trajectory.joint_names) == ["panda_joint1", "panda_joint2", "panda_finger_joint1"]
    point = result.trajectory.points[0]
    assert list(point.positions) == [0.1, -0.2, 0.04]
    assert (point.time_from_start.sec, point.time_from_start.nanosec) == (1, 500_000_000)
    step = result.steps[0]
    assert (step.action, step.object_id, step.handle, step.first_point, step.last_point) == (
        "grasp", "cracker_box", "top", 0, 0)


def test_demo_frame_pub_sub_round_trip(ros_domain) -> None:
    topic = _unique("/demonstration_frames")
    qos = QoSProfile(
        depth=10, reliability=QoSReliabilityPolicy.RELIABLE, durability=QoSDurabilityPolicy.VOLATILE
    )
    frame = DemoFrame(object_ids=["cracker_box", "sugar_box"], grasped=[True, False], confidence=[0.9, 0.5])
    frame.header.frame_id = "world"
    frame.header.stamp.sec = 12
    frame.header.stamp.nanosec = 345
    frame.poses = [Pose(), Pose()]
    frame.poses[0].position.x, frame.poses[0].position.z = 0.4, 0.8
    frame.poses[1].orientation.z, frame.poses[1].orientation.w = 0.7071067811865476, 0.7071067811865476

    received: list[DemoFrame] = []
    pub_node = rclpy.create_node(_unique("frame_pub"), context=ros_domain)
    sub_node = rclpy.create_node(_unique("frame_sub"), context=ros_domain)
    executor = SingleThreadedExecutor(context=ros_domain)
    try:
        publisher = pub_node.create_publisher(DemoFrame, topic, qos)
        sub_node.create_subscription(DemoFrame, topic, received.append, qos)
        executor.add_node(pub_node)
        executor.add_node(sub_node)
        # Discovery is asynchronous: publish until the first frame arrives, bounded in time.
        deadline = time.monotonic() + TIMEOUT_S
        while not received and time.monotonic() < deadline:
            if publisher.get_subscription_count() > 0:
                publisher.publish(frame)
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()
        pub_node.destroy_node()
        sub_node.destroy_node()

    assert received, "no DemoFrame within the timeout"
    got = received[0]
    assert got.header.frame_id == "world"
    assert (got.header.stamp.sec, got.header.stamp.nanosec) == (12, 345)
    assert list(got.object_ids) == ["cracker_box", "sugar_box"]
    assert list(got.grasped) == [True, False]
    assert list(got.confidence) == pytest.approx([0.9, 0.5], abs=1e-6)  # float32 on the wire
    assert (got.poses[0].position.x, got.poses[0].position.z) == (0.4, 0.8)
    assert got.poses[1].orientation.z == 0.7071067811865476


def test_ros_domain_fixture_isolates_domain(ros_domain) -> None:
    domain_id = ros_domain.get_domain_id()
    assert 1 <= domain_id <= 100
    assert os.environ["ROS_DOMAIN_ID"] == str(domain_id)
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


PUBLISHER_SCRIPT = """
import sys, time, rclpy
from demo_planner_msgs.msg import DemoFrame
rclpy.init()  # ROS_DOMAIN_ID comes from the environment the fixture set
node = rclpy.create_node(sys.argv[2])
pub = node.create_publisher(DemoFrame, sys.argv[1], 10)
frame = DemoFrame(object_ids=["bowl"], grasped=[True])
frame.header.frame_id = "from_subprocess"
deadline = time.monotonic() + float(sys.argv[3])
while time.monotonic() < deadline:
    pub.publish(frame)
    time.sleep(0.05)
"""


def test_demo_frame_from_another_process(ros_domain) -> None:
    # A separate interpreter (plain venv python, no extra env but the domain) publishes; this test's
    # node receives: the installed interface package and the domain set-up work across processes.
    import subprocess
    import sys

    topic = _unique("/demonstration_frames")
    publisher = subprocess.Popen(
        [sys.executable, "-c", PUBLISHER_SCRIPT, topic, _unique("frame_pub"), str(TIMEOUT_S)],
        env=dict(os.environ),
    )
    received: list[DemoFrame] = []
    node = rclpy.create_node(_unique("frame_sub"), context=ros_domain)
    executor = SingleThreadedExecutor(context=ros_domain)
    try:
        node.create_subscription(DemoFrame, topic, received.append, 10)
        executor.add_node(node)
        deadline = time.monotonic() + TIMEOUT_S
        while not received and time.monotonic() < deadline and publisher.poll() is None:
            executor.spin_once(timeout_sec=0.1)
    finally:
        publisher.kill()
        publisher.wait(timeout=TIMEOUT_S)
        executor.shutdown()
        node.destroy_node()

    assert received, "no DemoFrame from the subprocess within the timeout"
    assert received[0].header.frame_id == "from_subprocess"
    assert list(received[0].object_ids) == ["bowl"] and list(received[0].grasped) == [True]
