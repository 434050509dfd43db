"""Scene and plan -> geometry to show: RViz MarkerArrays, and the same geometry as plain data for
pictures (`demo-planner demo` draws its PNG from `scene_shapes`, `gripper_path`, `key_object_poses`).

The gripper path comes from the scene's robot FK over the trajectory points; the object at a grasp
or release is placed from the gripper pose and the handle (object = gripper * handle^-1), so the
pictures show where the plan really holds the object, whatever the demonstration said.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from demo_planner_ros.geometry import xyzquat_from_se3
from demo_planner_ros.scene.object_models import convex_model
from demo_planner_ros.scene.types import Shape

# RGBA per kind of thing shown.
COLORS = {
    "furniture": (0.62, 0.47, 0.33, 0.6),
    "robot_base_box": (0.4, 0.4, 0.4, 0.6),
    "object": (0.85, 0.55, 0.1, 0.9),
    "robot_base": (0.2, 0.2, 0.8, 1.0),
    "gripper_path": (0.1, 0.7, 0.2, 1.0),
    "grasp": (0.1, 0.8, 0.1, 0.6),
    "release": (0.1, 0.3, 0.9, 0.6),
}


@dataclass(frozen=True)
class WorldShape:
    """A collision primitive in the world frame, with what it belongs to."""

    category: str        # furniture, robot_base_box or object
    owner: str           # furniture piece or object id
    shape: Shape         # placement = world pose of the shape


@dataclass(frozen=True)
class KeyPose:
    """Where the plan grasps or releases an object: trajectory point and world pose of the object."""

    action: str          # grasp or release
    object_id: str
    handle: str
    point: int
    pose: pin.SE3


def scene_shapes(scene: Any, include_objects: bool = True) -> list[WorldShape]:
    """Furniture shapes (not the invisible blocking walls) and the objects at their start placement."""
    out = []
    for piece in scene.furniture:
        category = "robot_base_box" if piece.name == "robot_base_box" else "furniture"
        for shape in piece.shapes:
            if shape.name not in piece.robot_ignored:
                out.append(WorldShape(category, piece.name, shape))
    if include_objects:
        for oid, placement in scene.stages[0].items():
            pose = scene.object_pose(placement)
            for shape in scene.object_types[oid].shapes:
                out.append(WorldShape("object", oid, shape.placed(pose)))
    return out


def gripper_path(scene: Any, positions: np.ndarray) -> np.ndarray:
    """(n, 3) world gripper positions along (n, nq) joint positions (the scene's robot FK)."""
    positions = np.asarray(positions, dtype=float)
    return np.array([scene.gripper_pose(q).translation for q in positions]).reshape(-1, 3)


def _handle(scene: Any, object_id: str, name: str):
    try:
        return scene.object_types[object_id].handle(name)
    except KeyError:
        return None


def key_object_poses(scene: Any, positions: np.ndarray, steps: Iterable[Any]) -> list[KeyPose]:
    """Object poses at each grasp (first point of the step: fingers start closing) and release
    (last point: fingers open). `steps` are ManipulationStep messages or planning Steps."""
    positions = np.asarray(positions, dtype=float)
    out = []
    for s in steps:
        action = s.action
        if action not in ("grasp", "release"):
            continue
        first = getattr(s, "first_point", getattr(s, "first", 0))
        last = getattr(s, "last_point", getattr(s, "last", 0))
        point = int(first if action == "grasp" else last)
        handle = _handle(scene, s.object_id, s.handle)
        if handle is None or not 0 <= point < len(positions):
            continue
        pose = scene.gripper_pose(positions[point]) * handle.placement.inverse()
        out.append(KeyPose(action, s.object_id, s.handle, point, pose))
    return out


# --------------------------------------------------------------------------------------------
# Marker messages


def _color(name: str) -> ColorRGBA:
    r, g, b, a = COLORS[name]
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _set_pose(marker: Marker, pose: pin.SE3) -> None:
    v = xyzquat_from_se3(pose)
    p, o = marker.pose.position, marker.pose.orientation
    p.x, p.y, p.z = float(v[0]), float(v[1]), float(v[2])
    o.x, o.y, o.z, o.w = float(v[3]), float(v[4]), float(v[5]), float(v[6])


def shape_marker(shape: Shape) -> Marker:
    """Marker of one shape (capsules drawn as cylinders, elliptic prisms as squashed cylinders, a
    convex model as its triangles)."""
    m = Marker()
    size = shape.size
    if shape.kind == "box":
        m.type = Marker.CUBE
        m.scale.x, m.scale.y, m.scale.z = (float(s) for s in size)
    elif shape.kind == "sphere":
        m.type = Marker.SPHERE
        m.scale.x = m.scale.y = m.scale.z = 2.0 * float(size[0])
    elif shape.kind in ("cylinder", "capsule"):
        m.type = Marker.CYLINDER
        m.scale.x = m.scale.y = 2.0 * float(size[0])
        m.scale.z = float(size[1]) + (2.0 * float(size[0]) if shape.kind == "capsule" else 0.0)
    elif shape.kind == "elliptic_prism":
        m.type = Marker.CYLINDER
        m.scale.x, m.scale.y, m.scale.z = 2.0 * float(size[0]), 2.0 * float(size[1]), float(size[2])
    elif shape.kind == "convex":
        m.type = Marker.TRIANGLE_LIST
        m.scale.x = m.scale.y = m.scale.z = 1.0
        m.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
                    for p in convex_model(shape.model).triangles.reshape(-1, 3)]
    else:
        raise ValueError(f"shape {shape.name}: no marker for kind {shape.kind!r}")
    _set_pose(m, shape.placement)
    return m


def _header(m: Marker, frame_id: str, stamp: Time | None, ns: str, marker_id: int) -> Marker:
    m.header.frame_id = frame_id
    if stamp is not None:
        m.header.stamp = stamp
    m.ns = ns
    m.id = marker_id
    m.action = Marker.ADD
    return m


def _delete_all(frame_id: str) -> Marker:
    m = Marker()
    m.header.frame_id = frame_id
    m.action = Marker.DELETEALL
    return m


def scene_markers(scene: Any, frame_id: str = "world", stamp: Time | None = None) -> MarkerArray:
    """Furniture boxes, objects at their start placement and the robot base (an arrow along its x)."""
    array = MarkerArray()
    array.markers.append(_delete_all(frame_id))  # a restarted node replaces what it showed before
    counts: dict[str, int] = {}
    for ws in scene_shapes(scene):
        ns = {"furniture": "furniture", "robot_base_box": "furniture", "object": "objects"}[ws.category]
        m = _header(shape_marker(ws.shape), frame_id, stamp, ns, counts.get(ns, 0))
        counts[ns] = m.id + 1
        m.color = _color(ws.category)
        m.text = f"{ws.owner}/{ws.shape.name}"
        array.markers.append(m)
    base = _header(Marker(type=Marker.ARROW), frame_id, stamp, "robot_base", 0)
    _set_pose(base, scene.robot.base_pose)
    base.scale.x, base.scale.y, base.scale.z = 0.25, 0.03, 0.03
    base.color = _color("robot_base")
    base.text = scene.robot.spec.name
    array.markers.append(base)
    return array


def path_markers(scene: Any, positions: np.ndarray, steps: Iterable[Any], frame_id: str = "world",
                 stamp: Time | None = None) -> MarkerArray:
    """The gripper path as a LINE_STRIP and the held object's shapes at each grasp and release."""
    array = MarkerArray()
    array.markers.append(_delete_all(frame_id))
    path = gripper_path(scene, positions)
    line = _header(Marker(type=Marker.LINE_STRIP), frame_id, stamp, "gripper_path", 0)
    line.pose.orientation.w = 1.0
    line.scale.x = 0.01
    line.color = _color("gripper_path")
    line.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in path]
    array.markers.append(line)
    counts: dict[str, int] = {}
    for key in key_object_poses(scene, positions, steps):
        ns = f"{key.action}_poses"
        for shape in scene.object_types[key.object_id].shapes:
            m = _header(shape_marker(shape.placed(key.pose)), frame_id, stamp, ns, counts.get(ns, 0))
            counts[ns] = m.id + 1
            m.color = _color(key.action)
            m.text = f"{key.action} {key.object_id} ({key.handle}) at point {key.point}"
            array.markers.append(m)
    return array
