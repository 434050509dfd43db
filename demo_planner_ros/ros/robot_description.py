"""The planner node's robot from a ROS robot description, as MoveIt takes one: the string parameters
`robot_description` (URDF) and `robot_description_semantic` (SRDF), or the latched
`/robot_description` topic (std_msgs/String, transient local, as robot_state_publisher publishes it).

What arrives is registered (`scene.robots.register_robot`) under the node's `robot` parameter, else
the URDF's robot name, and becomes the robot of requests that name none. A description that cannot
be used is refused with its `DescriptionError` (a parameter set fails with it as the reason; a topic
message is logged) and the robot registered before stays: the node keeps serving.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np
import pinocchio as pin
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from std_msgs.msg import String

from demo_planner_ros.ros.qos import LATCHED_QOS
from demo_planner_ros.scene.description import DescriptionError, description_from_strings
from demo_planner_ros.scene.robots import register_robot

_DESCRIPTIONS = {
    "robot_description": "URDF of the robot (MoveIt's name); empty = a bundled or built-in robot.",
    "robot_description_semantic": "SRDF: disable_collisions pairs, HPP <gripper>, group_state 'ready'/'home'/'default' "
                                  "(the start); may be empty.",
    "franka_hand_flange": "Link of robot_description that carries our Franka hand (a bare arm); empty = none.",
    "robot_description_topic": "Latched std_msgs/String topic of URDFs (robot_state_publisher's); empty = none.",
}


_HAND_POSE_HELP = "x y z roll pitch yaw (m, rad) of the Franka hand in franka_hand_flange"
# Every parameter this module declares, with its default and meaning (planner_node --help, and the
# names a -p may give at start-up).
PARAMETER_HELP: dict[str, tuple[object, str]] = {
    **{name: ("/robot_description" if name == "robot_description_topic" else "", text)
       for name, text in _DESCRIPTIONS.items()},
    "franka_hand_pose": ([0.0] * 6, _HAND_POSE_HELP),
}


class RobotDescriptionSource:
    """Declares the description parameters on `node` and follows the topic; `active` is the name of
    the robot last registered from them (None before any)."""

    def __init__(self, node, robot_name: str, log: Callable[[str], None]):
        self._node = node
        self._robot_name = robot_name
        self._log = log
        self._lock = threading.Lock()
        self.active: str | None = None
        self.error: str | None = None      # why the last description was refused
        values = {}
        for name, text in _DESCRIPTIONS.items():
            values[name] = node.declare_parameter(name, PARAMETER_HELP[name][0], ParameterDescriptor(
                name=name, type=ParameterType.PARAMETER_STRING, description=text,
                read_only=name == "robot_description_topic")).value
        self._hand_pose = node.declare_parameter("franka_hand_pose", [0.0] * 6, ParameterDescriptor(
            name="franka_hand_pose", type=ParameterType.PARAMETER_DOUBLE_ARRAY, read_only=True,
            description=_HAND_POSE_HELP)).value
        self._urdf, self._srdf, self._flange = (values["robot_description"], values["robot_description_semantic"],
                                                values["franka_hand_flange"])
        if self._urdf:
            self.register(self._urdf, self._srdf, self._flange)      # DescriptionError: the node does not start
        if values["robot_description_topic"]:
            node.create_subscription(String, values["robot_description_topic"], self._on_topic, LATCHED_QOS)

    def _hand_placement(self) -> pin.SE3:
        v = np.asarray(self._hand_pose, dtype=float)
        if v.shape != (6,) or not np.all(np.isfinite(v)):
            raise DescriptionError("franka_hand_pose: expected 6 finite numbers (x y z roll pitch yaw)")
        return pin.SE3(pin.rpy.rpyToMatrix(v[3:]), v[:3])

    def register(self, urdf: str, srdf: str, flange: str) -> str:
        """Register a description; its robot name. DescriptionError when refused (nothing changes)."""
        with self._lock:
            description = description_from_strings(
                urdf, srdf or None, name=self._robot_name or None, franka_hand_flange=flange or None,
                franka_hand_pose=self._hand_placement() if flange else None, source="robot_description")
            spec = register_robot(description)
            self.active, self.error = spec.name, None
            self._urdf, self._srdf, self._flange = urdf, srdf, flange
            return spec.name

    def on_set_parameters(self, params: list) -> str | None:
        """Why a parameter change of the description is refused, or None (registered)."""
        changed = {p.name: p.value for p in params if p.name in _DESCRIPTIONS}
        if not changed:
            return None
        urdf = changed.get("robot_description", self._urdf)
        if not urdf:
            return None
        try:
            self.register(urdf, changed.get("robot_description_semantic", self._srdf),
                          changed.get("franka_hand_flange", self._flange))
        except DescriptionError as exc:
            self.error = str(exc)
            return f"robot_description refused: {exc}"
        return None

    def _on_topic(self, msg: String) -> None:
        try:
            name = self.register(msg.data, self._srdf, self._flange)
        except DescriptionError as exc:
            self.error = str(exc)
            self._log(f"/robot_description refused, robot {self.active or '(none)'} kept: {exc}")
            return
        self._node.get_logger().info(f"robot {name} from the robot_description topic")
