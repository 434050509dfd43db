"""The planner node given a robot the ROS way: the xArm7's URDF and SRDF as the robot_description /
robot_description_semantic parameters (our Franka hand at its flange), a plan over real DDS; then a
bad description by parameter and by the /robot_description topic, each refused with its reason,
and the node serving the next request with the robot it had; then a good one on the topic."""

from __future__ import annotations

import rclpy
import yaml
from rclpy.parameter import Parameter
from std_msgs.msg import String

from demo_planner_ros.ros.qos import LATCHED_QOS
from demo_planner_ros.scene.robot_models import example_robot_data_share
from demo_planner_ros.scene.robots import load_robot
from demo_planner_ros.scene.task import TASKS_DIR
from ros_harness import TIMEOUT_S, ServedNode, unique_suffix

XARM = example_robot_data_share() / "example-robot-data" / "robots" / "xarm_description"
READY = ('<group_state name="ready" group="xarm7"><joint name="joint2" value="-0.4928"/>'
         '<joint name="joint4" value="1.257"/><joint name="joint6" value="1.7498"/></group_state>')


def _plan(served: ServedNode):
    response = served.client.plan(planner="demo_guided", seed=1, wait=True, timeout=90)
    assert response.accepted, response.message
    return response.result


def test_robot_description_parameters_and_topic(ros_domain, tmp_path):
    task = yaml.safe_load((TASKS_DIR / "shelf_1.yaml").read_text())
    task["demonstration"] = str((TASKS_DIR / task["demonstration"]).resolve())
    task["robots"]["my_xarm"] = {"base_poses": task["robots"]["xarm7"]["base_poses"][:1]}
    (tmp_path / "shelf_1.yaml").write_text(yaml.safe_dump(task))
    srdf = (XARM / "srdf" / "xarm7.srdf").read_text().replace("</robot>", READY + "</robot>")
    topic = f"/robot_description_{unique_suffix()}"
    served = ServedNode(ros_domain, "described", task=str(tmp_path / "shelf_1.yaml"), robot="my_xarm",
                        robot_description=(XARM / "urdf" / "xarm7.urdf").read_text(),
                        robot_description_semantic=srdf, franka_hand_flange="link_eef",
                        robot_description_topic=topic)
    try:
        result = _plan(served)
        assert result.success, result.message
        assert list(result.trajectory.joint_names) == [f"joint{i}" for i in range(1, 8)] + [
            "panda_finger_joint1", "panda_finger_joint2"]

        refused = served.node.set_parameters([Parameter("robot_description", value="<robot name='x'><link>")])[0]
        assert not refused.successful and "URDF does not parse" in refused.reason
        refused = served.node.set_parameters([Parameter("franka_hand_flange", value="tool0")])[0]
        assert not refused.successful and "link 'tool0' does not exist" in refused.reason

        publisher = served.client.node.create_publisher(String, topic, LATCHED_QOS)
        publisher.publish(String(data=(XARM / "urdf" / "xarm7.urdf").read_text().replace("link3.stl", "gone.stl")))
        assert served.client.spin_until(lambda: "missing mesh" in (served.node.descriptions.error or ""), TIMEOUT_S)
        assert "URDF link 'link3' collision 0" in served.node.descriptions.error
        assert served.node.descriptions.active == "my_xarm"

        result = _plan(served)          # the robot it had
        assert result.success, result.message

        # A good one on the topic (robot_state_publisher's way) replaces it: joint 1 slower.
        urdf = (XARM / "urdf" / "xarm7.urdf").read_text()
        slower = urdf.replace('velocity="3.14"', 'velocity="2.5"', 1)      # the first <limit>: joint1's
        assert slower != urdf
        publisher.publish(String(data=slower))
        assert served.client.spin_until(lambda: load_robot("my_xarm").velocity_limits[0] == 2.5, TIMEOUT_S)
        result = _plan(served)
        assert result.success, result.message
    finally:
        served.close()
    assert rclpy.ok(context=ros_domain)
