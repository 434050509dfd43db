"""Export a scene to the URDF/SRDF files and the JSON set-up that `hpp_worker` loads into HPP.

Nothing here imports pyhpp: the adapter runs this in-process, the worker reads the result.

What is written (all in one folder):
- the robot: the URDF it was built from (a built-in one's generated file, meshes by
  `package://example-robot-data/...`; a description's with its meshes resolved to files), its
  collision meshes replaced by the hulls our checker uses, and an SRDF with the self-collision
  pairs our checker leaves out (the description's SRDF's, or those computed for it), the gripper
  (`<gripper name="gripper">` on the gripper link at `RobotSpec.gripper_placement`, clearance
  `RobotSpec.gripper_clearance`) and, for a robot with a platform, its contact surface;
- each furniture piece: one link per collision shape (named after the shape, so the tunnel's
  robot-ignored walls can be found by link name), anchored at identity because our shapes and
  surfaces are already in the world frame; its support polygons as SRDF `<contact>`s;
- each object: a free-flyer URDF of its collision shapes and an SRDF with the usable handles
  (attribute forms `xyz=` / `xyzw=`, no scalar-order ambiguity) and its contact polygons.

Shapes: boxes, cylinders and spheres map to URDF primitives; a capsule becomes a cylinder and two
spheres; a convex model (the YCB-V objects' mesh hulls) becomes an ASCII STL of its shipped
triangles, and an elliptic prism one of exactly the 24-gon prism our checker builds
(`collision._elliptic_prism`), so both planners collide the same solids.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import coal
import numpy as np
import pinocchio as pin

from demo_planner_ros.geometry import xyzquat_from_se3
from demo_planner_ros.scene.object_models import convex_model
from demo_planner_ros.scene.robots import robot_disabled_pairs_srdf, robot_urdf
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import Placement
from demo_planner_ros.scene.types import ContactSurface, Shape

PRISM_SIDES = 24              # as in scene.collision._elliptic_prism
GRIPPER_NAME = "gripper"
OBJECT_LINK = "base_link"
FURNITURE_ROOT = "base"
# Free-flyer bounds around everything in the scene: a carried object may go this far beyond it.
OBJECT_BOUNDS_MARGIN = 1.0


def _fmt(values) -> str:
    return " ".join(f"{float(v):.12g}" for v in values)


def _origin(parent: ET.Element, pose: pin.SE3) -> None:
    rpy = pin.rpy.matrixToRpy(pose.rotation)
    ET.SubElement(parent, "origin", xyz=_fmt(pose.translation), rpy=_fmt(rpy))


def _write_xml(root: ET.Element, path: Path) -> None:
    ET.indent(root)
    path.write_text('<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n")


def prism_triangles(a: float, b: float, length: float, sides: int = PRISM_SIDES) -> np.ndarray:
    """(n, 3, 3) outward-facing triangles of the convex prism over a `sides`-gon inscribed in the
    ellipse (a, b), centred, axis z."""
    t = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
    ring = np.stack([a * np.cos(t), b * np.sin(t)], axis=1)
    lo = np.column_stack([ring, np.full(sides, -length / 2)])
    hi = np.column_stack([ring, np.full(sides, length / 2)])
    tris = []
    for i in range(sides):
        j = (i + 1) % sides
        tris += [(lo[i], lo[j], hi[j]), (lo[i], hi[j], hi[i])]          # side (CCW seen from outside)
    c_lo, c_hi = np.array([0, 0, -length / 2]), np.array([0, 0, length / 2])
    for i in range(sides):
        j = (i + 1) % sides
        tris += [(c_hi, hi[i], hi[j]), (c_lo, lo[j], lo[i])]           # caps
    return np.array(tris, dtype=float)


def write_ascii_stl(triangles: np.ndarray, path: Path, name: str = "solid") -> None:
    lines = [f"solid {name}"]
    for tri in triangles:
        n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
        n = n / max(np.linalg.norm(n), 1e-300)
        lines += [f"  facet normal {_fmt(n)}", "    outer loop"]
        lines += [f"      vertex {_fmt(v)}" for v in tri]
        lines += ["    endloop", "  endfacet"]
    lines.append(f"endsolid {name}")
    path.write_text("\n".join(lines) + "\n")


def hull_triangles(convex, tolerance: float = 1e-9) -> np.ndarray:
    """(n, 3, 3) triangles of a coal convex hull, from its points and facet planes (n.x + d <= 0
    inside): each facet's points ordered around their centre and fanned."""
    points = np.asarray(convex.points())
    triangles = []
    for normal, offset in zip(np.asarray(convex.normals()), np.asarray(convex.offsets())):
        facet = points[np.abs(points @ normal + offset) < tolerance]
        if len(facet) < 3:
            continue
        centre = facet.mean(axis=0)
        u = facet[0] - centre
        u /= np.linalg.norm(u)
        v = np.cross(normal, u)
        ring = facet[np.argsort(np.arctan2((facet - centre) @ v, (facet - centre) @ u))]
        triangles += [(ring[0], ring[k], ring[k + 1]) for k in range(1, len(ring) - 1)]
    return np.array(triangles, dtype=float).reshape(-1, 3, 3)


def _robot_urdf_with_hulls(robot, out: Path) -> Path:
    """The robot's URDF with each collision mesh replaced by the convex hull our checker uses.

    HPP would otherwise check the meshes themselves; the UR5's are not convex, and HPP found paths
    through the space between a mesh and its hull that our validation then refused."""
    tree = ET.ElementTree(ET.fromstring(robot_urdf(robot.spec.name)))
    geometries = {g.name: g for g in robot.collision_model.geometryObjects}
    for link in tree.getroot().iter("link"):
        for k, collision in enumerate(link.findall("collision")):
            mesh = collision.find("geometry/mesh")
            geometry = geometries.get(f"{link.get('name')}_{k}")
            if mesh is None or geometry is None or not isinstance(geometry.geometry, coal.ConvexBase):
                continue
            stl = out / f"hull_{geometry.name}.stl"
            write_ascii_stl(hull_triangles(geometry.geometry), stl, geometry.name)
            mesh.set("filename", str(stl.resolve()))
            mesh.attrib.pop("scale", None)     # the hull's points are already scaled
    urdf = out / f"{robot.spec.name}.urdf"
    tree.write(urdf)
    return urdf


def _collision(link: ET.Element, shape: Shape, placement: pin.SE3, mesh_dir: Path, mesh_name: str) -> None:
    """URDF <collision> element(s) for a shape placed at `placement` in the link frame."""
    def element(pose: pin.SE3) -> ET.Element:
        col = ET.SubElement(link, "collision")
        _origin(col, pose)
        return ET.SubElement(col, "geometry")

    size = [float(v) for v in shape.size]
    if shape.kind == "box":
        ET.SubElement(element(placement), "box", size=_fmt(size))
    elif shape.kind == "cylinder":
        ET.SubElement(element(placement), "cylinder", radius=_fmt(size[:1]), length=_fmt(size[1:2]))
    elif shape.kind == "sphere":
        ET.SubElement(element(placement), "sphere", radius=_fmt(size[:1]))
    elif shape.kind == "capsule":
        r, length = size
        ET.SubElement(element(placement), "cylinder", radius=_fmt([r]), length=_fmt([length]))
        for s in (1.0, -1.0):
            end = placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, s * length / 2]))
            ET.SubElement(element(end), "sphere", radius=_fmt([r]))
    elif shape.kind in ("elliptic_prism", "convex"):
        path = mesh_dir / f"{mesh_name}.stl"
        triangles = convex_model(shape.model).triangles if shape.kind == "convex" else prism_triangles(*size)
        write_ascii_stl(triangles, path, mesh_name)
        ET.SubElement(element(placement), "mesh", filename=str(path.resolve()))  # URDF wants it absolute
    else:
        raise ValueError(f"shape {shape.name}: kind {shape.kind} has no URDF export")


def _contact(root: ET.Element, surface: ContactSurface, link: str, name: str | None = None) -> None:
    """SRDF <contact>: every polygon of the surface, vertices in their (CCW from outside) order."""
    contact = ET.SubElement(root, "contact", name=name or surface.name)
    ET.SubElement(contact, "link", name=link)
    points, shape = [], []
    for polygon in surface.polygons:
        shape += [len(polygon)] + list(range(len(points), len(points) + len(polygon)))
        points += [tuple(p) for p in np.asarray(polygon, dtype=float)]
    ET.SubElement(contact, "point").text = "  ".join(_fmt(p) for p in points)
    ET.SubElement(contact, "shape").text = " ".join(str(i) for i in shape)


def _position(parent: ET.Element, pose: pin.SE3) -> None:
    """`<position xyz= xyzw=/>` (the attribute form; the text form is read scalar first)."""
    v = xyzquat_from_se3(pose)
    ET.SubElement(parent, "position", xyz=_fmt(v[:3]), xyzw=_fmt(v[3:]))


def _scene_bounds(scene: Scene) -> np.ndarray:
    """(2, 3) axis-aligned box holding every furniture support polygon, object placement and the
    robot base, grown by OBJECT_BOUNDS_MARGIN (z not below 0)."""
    points = [scene.robot.base_pose.translation]
    for piece in scene.furniture:
        for s in piece.surfaces:
            points += [p for polygon in s.polygons for p in polygon]
    for stage in scene.stages:
        for placement in stage.values():
            points.append(scene.object_pose(placement).translation)
    pts = np.array(points, dtype=float)
    lo, hi = pts.min(axis=0) - OBJECT_BOUNDS_MARGIN, pts.max(axis=0) + OBJECT_BOUNDS_MARGIN
    lo[2] = max(lo[2], 0.0)
    return np.stack([lo, hi])


@dataclass
class ExportedScene:
    """Paths and names of an exported scene; `spec` is the JSON the worker reads (file names in it
    are relative to `directory`, except the robot URDF of the package)."""

    directory: Path
    spec: dict[str, Any]

    @property
    def spec_path(self) -> Path:
        return self.directory / "problem.json"

    def save(self) -> Path:
        self.spec_path.write_text(json.dumps(self.spec, indent=1))
        return self.spec_path


def _export_robot(scene: Scene, out: Path, gripper_clearance: float | None) -> dict[str, Any]:
    robot = scene.robot
    spec = robot.spec
    clearance = spec.gripper_clearance if gripper_clearance is None else float(gripper_clearance)
    root = ET.Element("robot", name=spec.name)
    for pair in ET.fromstring(robot_disabled_pairs_srdf(spec.name)).iter("disable_collisions"):
        ET.SubElement(root, "disable_collisions", link1=pair.get("link1"), link2=pair.get("link2"),
                      reason=pair.get("reason") or "")
    gripper = ET.SubElement(root, "gripper", name=GRIPPER_NAME, clearance=_fmt([clearance]))
    _position(gripper, spec.gripper_placement)
    ET.SubElement(gripper, "link", name=spec.gripper_link)
    contacts = []
    if spec.platform_link is not None and spec.platform_surface is not None:
        _contact(root, spec.platform_surface, spec.platform_link)
        contacts.append(f"{spec.name}/{spec.platform_surface.name}")
    srdf = out / f"{spec.name}.srdf"
    _write_xml(root, srdf)
    return {
        "prefix": spec.name,
        "urdf": str(_robot_urdf_with_hulls(robot, out).resolve()),
        "srdf": srdf.name,
        "base_pose": [float(v) for v in xyzquat_from_se3(robot.base_pose)],
        "joint_names": list(spec.joint_names),
        "finger_joints": list(spec.finger_joint_names),
        "finger_open": float(spec.finger_open),
        "gripper": f"{spec.name}/{GRIPPER_NAME}",
        "gripper_frame": f"{spec.name}/{spec.gripper_link}",
        "gripper_placement": [float(v) for v in xyzquat_from_se3(spec.gripper_placement)],
        "gripper_clearance": clearance,
        "contacts": contacts,
    }


def _export_furniture(scene: Scene, out: Path) -> list[dict[str, Any]]:
    pieces = []
    for piece in scene.furniture:
        root = ET.Element("robot", name=piece.name)
        ET.SubElement(root, "link", name=FURNITURE_ROOT)
        for shape in piece.shapes:
            link = ET.SubElement(root, "link", name=shape.name)
            _collision(link, shape, shape.placement, out, f"{piece.name}_{shape.name}")
            joint = ET.SubElement(root, "joint", name=f"{shape.name}_joint", type="fixed")
            ET.SubElement(joint, "parent", link=FURNITURE_ROOT)
            ET.SubElement(joint, "child", link=shape.name)
        urdf = out / f"furniture_{piece.name}.urdf"
        _write_xml(root, urdf)
        sroot = ET.Element("robot", name=piece.name)
        for s in piece.surfaces:
            _contact(sroot, s, FURNITURE_ROOT)
        srdf = out / f"furniture_{piece.name}.srdf"
        _write_xml(sroot, srdf)
        pieces.append({
            "id": piece.name, "urdf": urdf.name, "srdf": srdf.name,
            "contacts": [f"{piece.name}/{s.name}" for s in piece.surfaces],
            "robot_ignored_links": [f"{piece.name}/{name}" for name in sorted(piece.robot_ignored)],
        })
    return pieces


def _export_objects(scene: Scene, out: Path) -> list[dict[str, Any]]:
    bounds = _scene_bounds(scene)
    objects = []
    for oid in scene.object_ids:
        obj = scene.object_types[oid]
        root = ET.Element("robot", name=oid)
        link = ET.SubElement(root, "link", name=OBJECT_LINK)
        for shape in obj.shapes:
            _collision(link, shape, shape.placement, out, f"object_{oid}_{shape.name}")
        urdf = out / f"object_{oid}.urdf"
        _write_xml(root, urdf)
        sroot = ET.Element("robot", name=oid)
        handles = scene.handles(oid)
        for h in handles:
            el = ET.SubElement(sroot, "handle", name=h.name, clearance=_fmt([h.clearance]))
            _position(el, h.placement)
            ET.SubElement(el, "link", name=OBJECT_LINK)
        _contact(sroot, obj.contact, OBJECT_LINK)
        srdf = out / f"object_{oid}.srdf"
        _write_xml(sroot, srdf)
        objects.append({
            "id": oid, "urdf": urdf.name, "srdf": srdf.name,
            "handles": [f"{oid}/{h.name}" for h in handles],
            "handle_placements": {f"{oid}/{h.name}": [float(v) for v in xyzquat_from_se3(h.placement)]
                                  for h in handles},
            "contacts": [f"{oid}/{obj.contact.name}"],
            # x, y, z bounds then the quaternion's (HPP wants finite bounds on a free flyer).
            "bounds": [float(v) for pair in bounds.T for v in pair] + [-1.0001, 1.0001] * 4,
        })
    return objects


def _stage_poses(scene: Scene, stage: dict[str, Placement], q: np.ndarray) -> list[list[float]]:
    return [[float(v) for v in xyzquat_from_se3(scene.object_pose(stage[oid], q))] for oid in scene.object_ids]


def export_scene(scene: Scene, directory: str | Path, gripper_clearance: float | None = None) -> ExportedScene:
    """Write the scene's HPP model files into `directory`; start = objects at the first stage,
    goal = objects at the last stage, robot at its start configuration in both.

    gripper_clearance: the SRDF gripper clearance (default the robot's, 0.08 m). HPP backs the
    gripper off by gripper + handle clearance for the pre-grasp (0.155 m for the cracker box);
    0 gives the handle clearance alone, the approach distance of our own planner."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    q0 = scene.start_configuration()
    spec: dict[str, Any] = {
        "task": scene.task.name,
        "robot": _export_robot(scene, out, gripper_clearance),
        "furniture": _export_furniture(scene, out),
        "objects": _export_objects(scene, out),
        "q_start": [float(v) for v in q0],
        "start_objects": _stage_poses(scene, scene.stages[0], q0),
        "goal_objects": _stage_poses(scene, scene.stages[-1], q0),
    }
    return ExportedScene(out, spec)
