"""A robot description as ROS users write one: a URDF, an optional SRDF, and what the planner needs
beyond them (where the gripper is, and for a bare arm where our Franka hand goes).

This module reads and checks the text (size, XML, links, meshes, the SRDF's `<gripper>`) and mounts
the Franka hand on a bare arm; `scene.robots` turns a `RobotDescription` into the kinematic and
collision models. Every refusal is a `DescriptionError` naming the element or field.

The gripper frame (x = approach, z = the fingers' closing axis, as the Franka hand's and HPP's) comes,
in order of precedence, from:
- `gripper:` of the robot YAML (`link`, `pose`, `clearance`, `finger_joints`): a named end-effector
  link plus a transform;
- the SRDF's HPP `<gripper name clearance>` with `<link name>` and `<position>` (text `x y z qw qx qy
  qz`, or the attributes `xyz=` with `xyzw=`/`wxyz=`/`rpy=`);
- the mounted Franka hand's (`franka_hand:` with its `flange` link and `pose`).

Robot YAML (paths relative to the YAML file, or `package://` / `file://` URIs):

    name: xarm7
    urdf: package://example-robot-data/robots/xarm_description/urdf/xarm7.urdf
    srdf: package://example-robot-data/robots/xarm_description/srdf/xarm7.srdf   # optional
    franka_hand: {flange: link_eef, pose: {xyz: [0, 0, 0], rpy: [0, 0, 0]}}      # a bare arm
    start_q: [0, 0, 0, 1.2, 0, 1.2, 0]       # arm joints in URDF order; optional
    acceleration_limits: 5.0                 # rad/s^2 (m/s^2), one value or one per arm joint
    mesh_paths: [/opt/my_meshes]             # extra package:// roots; optional
"""

from __future__ import annotations

import functools
import hashlib
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import yaml

from demo_planner_ros.geometry import PoseError, pose_from_dict
from demo_planner_ros.input_files import MIB, InputFileError, read_regular_file
from demo_planner_ros.scene import franka_hand
from demo_planner_ros.scene.package_paths import UnresolvedUriError, resolve_uri

# The URDFs of example-robot-data are 5-60 KB, a MoveIt robot_description with every ros2_control
# and gazebo block rarely 1 MB; past 4 MiB a string is not a robot description.
MAX_DESCRIPTION_BYTES = 4 * MIB
MAX_ROBOT_YAML_BYTES = 64 * 1024
ROBOT_YAML_KEYS = ("name", "urdf", "srdf", "franka_hand", "gripper", "start_q", "acceleration_limits",
                   "mesh_paths", "branch_joints")


class DescriptionError(ValueError):
    """A robot description that cannot be used; the message names the element or field."""


@dataclass(frozen=True)
class GripperFrame:
    """The grasp frame: `placement` in `link`; handles whose clearance is below `clearance` fit."""

    link: str
    placement: pin.SE3
    clearance: float
    source: str                  # "srdf", "yaml", "franka_hand": where it was read, for messages


@dataclass(frozen=True, eq=False)
class RobotDescription:
    """What `scene.robots` builds a robot from. `urdf` already carries a mounted Franka hand."""

    name: str
    urdf: str
    srdf: str | None
    gripper: GripperFrame
    finger_joints: tuple[str, ...] | None = None   # None: the joints below the gripper link
    start_q: tuple[float, ...] | None = None       # arm joints; None: zeros clipped into the limits
    acceleration_limits: tuple[float, ...] | float | None = None
    branch_joints: tuple[str, ...] | None = None   # None: derived from the chain
    mesh_paths: tuple[str, ...] = ()
    base_dir: Path | None = None                   # relative mesh paths start here
    source: str = "robot_description"
    hand_mounted_at: str | None = None             # flange link carrying our Franka hand

    @functools.cached_property
    def digest(self) -> str:
        """sha256 of everything the models are built from (cache key of the self-collision pairs)."""
        h = hashlib.sha256()
        g = self.gripper
        options = (self.finger_joints, g.link, g.placement.homogeneous.tolist(), g.clearance, self.start_q,
                   self.acceleration_limits, self.branch_joints, self.hand_mounted_at)
        for part in (self.urdf, self.srdf or "", repr(options)):
            h.update(part.encode("utf-8"))
            h.update(b"\0")
        return h.hexdigest()


def _text(value: str | bytes, what: str) -> str:
    size = len(value)
    if size > MAX_DESCRIPTION_BYTES:
        raise DescriptionError(f"{what}: {size} bytes, over the bound of {MAX_DESCRIPTION_BYTES} bytes")
    if isinstance(value, bytes):
        try:
            value = value.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise DescriptionError(f"{what}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    if not value.strip():
        raise DescriptionError(f"{what}: empty")
    return value


def _parse_xml(text: str, what: str, root_tag: str = "robot") -> ET.Element:
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise DescriptionError(f"{what} does not parse: {exc}") from None
    if root.tag != root_tag:
        raise DescriptionError(f"{what}: root element is <{root.tag}>, expected <{root_tag}>")
    return root


def _links(urdf_root: ET.Element) -> set[str]:
    return {el.get("name") for el in urdf_root.findall("link")}


def _pose_text(text: str, what: str) -> pin.SE3:
    """HPP's text `<position>`: x y z qw qx qy qz (scalar first), or x y z alone."""
    try:
        v = [float(t) for t in text.split()]
    except ValueError:
        raise DescriptionError(f"{what}: expected numbers, got {text!r}") from None
    if len(v) == 3:
        v += [1.0, 0.0, 0.0, 0.0]
    if len(v) != 7:
        raise DescriptionError(f"{what}: expected 7 numbers (x y z qw qx qy qz), got {len(v)}")
    return _se3(v[:3], [v[4], v[5], v[6], v[3]], what)


def _se3(xyz, quat_xyzw, what: str) -> pin.SE3:
    q = np.asarray(quat_xyzw, dtype=float)
    if not np.all(np.isfinite(q)) or not np.all(np.isfinite(xyz)) or abs(np.linalg.norm(q) - 1.0) > 1e-3:
        raise DescriptionError(f"{what}: not a finite pose with a unit quaternion")
    q = q / np.linalg.norm(q)
    return pin.SE3(pin.Quaternion(q).toRotationMatrix(), np.asarray(xyz, dtype=float))


def srdf_position(el: ET.Element, what: str) -> pin.SE3:
    """An HPP SRDF `<position>`: the text form (scalar first) or the xyz=/xyzw=/wxyz=/rpy= attributes."""
    def numbers(attr: str, n: int) -> list[float]:
        try:
            v = [float(t) for t in el.get(attr, "").split()]
        except ValueError:
            v = []
        if len(v) != n:
            raise DescriptionError(f"{what}: attribute {attr} needs {n} numbers")
        return v

    if el.get("xyz") is None and el.get("xyzw") is None and el.get("wxyz") is None and el.get("rpy") is None:
        return _pose_text(el.text or "", what)
    xyz = numbers("xyz", 3) if el.get("xyz") is not None else [0.0, 0.0, 0.0]
    if el.get("xyzw") is not None:
        return _se3(xyz, numbers("xyzw", 4), what)
    if el.get("wxyz") is not None:
        w, x, y, z = numbers("wxyz", 4)
        return _se3(xyz, [x, y, z, w], what)
    rpy = numbers("rpy", 3) if el.get("rpy") is not None else [0.0, 0.0, 0.0]
    return pin.SE3(pin.rpy.rpyToMatrix(np.array(rpy)), np.array(xyz))


def srdf_gripper(srdf_root: ET.Element, links: set[str]) -> GripperFrame | None:
    """The first HPP `<gripper>` of an SRDF, or None when it has none."""
    el = srdf_root.find("gripper")
    if el is None:
        return None
    name = el.get("name", "?")
    what = f"SRDF <gripper name={name!r}>"
    link_el = el.find("link")
    if link_el is None or not link_el.get("name"):
        raise DescriptionError(f"{what}: needs a <link name=...> child")
    link = link_el.get("name")
    if link not in links:
        raise DescriptionError(f"{what}: link {link!r} does not exist in the URDF")
    position = el.find("position")
    placement = pin.SE3.Identity() if position is None else srdf_position(position, f"{what} <position>")
    try:
        clearance = float(el.get("clearance", franka_hand.CLEARANCE))
    except ValueError:
        raise DescriptionError(f"{what}: clearance {el.get('clearance')!r} is not a number") from None
    return GripperFrame(link, placement, clearance, "srdf")


def check_meshes(urdf_root: ET.Element, mesh_paths: Sequence[str], base_dir: Path | None) -> None:
    """Every collision and visual mesh resolves to a file (DescriptionError naming the link); the
    filenames are rewritten (in place) to the absolute paths they resolve to, so that Pinocchio,
    HPP and the 3-D page read the same files."""
    for link in urdf_root.findall("link"):
        for tag in ("collision", "visual"):
            for k, el in enumerate(link.findall(tag)):
                mesh = el.find("geometry/mesh")
                if mesh is None:
                    continue
                uri = mesh.get("filename")
                if not uri:
                    raise DescriptionError(f"URDF link {link.get('name')!r} {tag} {k}: mesh without a filename")
                try:
                    mesh.set("filename", str(resolve_uri(uri, mesh_paths, base_dir).resolve()))
                except UnresolvedUriError as exc:
                    raise DescriptionError(f"URDF link {link.get('name')!r} {tag} {k}: missing mesh {exc}") from None


def description_from_strings(urdf: str | bytes, srdf: str | bytes | None = None, *, name: str | None = None,
                             franka_hand_flange: str | None = None, franka_hand_pose: pin.SE3 | None = None,
                             gripper: dict | None = None, start_q: Sequence[float] | None = None,
                             acceleration_limits: Sequence[float] | float | None = None,
                             branch_joints: Sequence[str] | None = None,
                             mesh_paths: Sequence[str] = (), base_dir: Path | None = None,
                             source: str = "robot_description") -> RobotDescription:
    """Check a URDF (+ SRDF) and the options, mount the Franka hand if asked; DescriptionError else."""
    urdf = _text(urdf, "URDF")
    urdf_root = _parse_xml(urdf, "URDF")
    srdf_root = None
    if srdf is not None:
        srdf = _text(srdf, "SRDF")
        srdf_root = _parse_xml(srdf, "SRDF")
    links = _links(urdf_root)
    mesh_paths = tuple(str(p) for p in mesh_paths)
    robot_name = name or urdf_root.get("name") or "robot"

    hand_at = None
    if franka_hand_flange is not None:
        if franka_hand_flange not in links:
            raise DescriptionError(f"franka_hand.flange: link {franka_hand_flange!r} does not exist in the URDF "
                                   f"(links: {', '.join(sorted(links))})")
        clash = links & set(franka_hand.HAND_LINKS)
        if clash:
            raise DescriptionError(f"franka_hand: the URDF already has link(s) {', '.join(sorted(clash))}")
        urdf_root = franka_hand.mount(urdf_root, franka_hand_flange, franka_hand_pose or pin.SE3.Identity())
        if srdf_root is None:
            srdf_root = ET.Element("robot", name=robot_name)
        franka_hand.disable_hand_pairs(srdf_root, urdf_root, franka_hand_flange)
        urdf = ET.tostring(urdf_root, encoding="unicode")
        srdf = ET.tostring(srdf_root, encoding="unicode")
        links = _links(urdf_root)
        hand_at = franka_hand_flange

    check_meshes(urdf_root, mesh_paths, base_dir)
    urdf = ET.tostring(urdf_root, encoding="unicode")

    finger_joints = None
    if gripper is not None:
        frame, finger_joints = _yaml_gripper(gripper, links)
    else:
        frame = srdf_gripper(srdf_root, links) if srdf_root is not None else None
        if frame is None and hand_at is not None:
            frame = GripperFrame(franka_hand.HAND_LINK, franka_hand.GRIPPER_PLACEMENT, franka_hand.CLEARANCE,
                                 "franka_hand")
        if frame is None:
            raise DescriptionError("no gripper: give the SRDF a <gripper> element (HPP), name an end-effector "
                                   "link (gripper.link + gripper.pose), or mount the Franka hand "
                                   "(--franka-hand-flange / franka_hand.flange)")
    return RobotDescription(
        name=robot_name, urdf=urdf, srdf=srdf, gripper=frame, finger_joints=finger_joints,
        start_q=None if start_q is None else tuple(float(v) for v in start_q),
        acceleration_limits=(None if acceleration_limits is None else float(acceleration_limits)
                             if np.isscalar(acceleration_limits) else tuple(float(v) for v in acceleration_limits)),
        branch_joints=None if branch_joints is None else tuple(branch_joints),
        mesh_paths=mesh_paths, base_dir=base_dir, source=source, hand_mounted_at=hand_at)


def _yaml_pose(d: Any, what: str) -> pin.SE3:
    try:
        return pose_from_dict(d, what)
    except (PoseError, TypeError, ValueError) as exc:
        raise DescriptionError(f"{what}: bad pose: {exc}") from None


def _yaml_gripper(d: Any, links: set[str]) -> tuple[GripperFrame, tuple[str, ...] | None]:
    if not isinstance(d, dict):
        raise DescriptionError("gripper: expected a mapping with link, pose, clearance, finger_joints")
    unknown = sorted(set(d) - {"link", "pose", "clearance", "finger_joints"})
    if unknown:
        raise DescriptionError(f"gripper.{unknown[0]}: unknown key (known: link, pose, clearance, finger_joints)")
    link = d.get("link")
    if not isinstance(link, str) or link not in links:
        raise DescriptionError(f"gripper.link: link {link!r} does not exist in the URDF")
    placement = _yaml_pose(d["pose"], "gripper.pose") if "pose" in d else pin.SE3.Identity()
    clearance = d.get("clearance", franka_hand.CLEARANCE)
    if not isinstance(clearance, (int, float)) or clearance <= 0:
        raise DescriptionError(f"gripper.clearance: expected a positive number, got {clearance!r}")
    fingers = d.get("finger_joints")
    if fingers is not None and (not isinstance(fingers, list) or not all(isinstance(f, str) for f in fingers)):
        raise DescriptionError("gripper.finger_joints: expected a list of joint names")
    return GripperFrame(link, placement, float(clearance), "yaml"), None if fingers is None else tuple(fingers)


def _read(field: str, uri: str, base_dir: Path, mesh_paths: Sequence[str]) -> bytes:
    try:
        path = resolve_uri(uri, mesh_paths, base_dir)
        return read_regular_file(field, path, MAX_DESCRIPTION_BYTES)
    except UnresolvedUriError as exc:
        raise DescriptionError(f"{field}: {exc}") from None
    except InputFileError as exc:
        raise DescriptionError(str(exc)) from None


def description_from_dict(data: Any, base_dir: Path, where: str = "robot") -> RobotDescription:
    """A robot YAML's mapping (see the module docstring); errors name the key as `where.key`."""
    if not isinstance(data, dict):
        raise DescriptionError(f"{where}: expected a mapping with urdf (and srdf, franka_hand, ...)")
    unknown = sorted(set(data) - set(ROBOT_YAML_KEYS))
    if unknown:
        raise DescriptionError(f"{where}.{unknown[0]}: unknown key (known: {', '.join(ROBOT_YAML_KEYS)})")
    if not isinstance(data.get("urdf"), str):
        raise DescriptionError(f"{where}.urdf: missing (a path or package:// URI of the URDF)")
    mesh_paths = data.get("mesh_paths", [])
    if not isinstance(mesh_paths, list) or not all(isinstance(p, str) for p in mesh_paths):
        raise DescriptionError(f"{where}.mesh_paths: expected a list of directories")
    mesh_paths = [str((base_dir / p) if not Path(p).is_absolute() else p) for p in mesh_paths]
    urdf = _read(f"{where}.urdf", data["urdf"], base_dir, mesh_paths)
    srdf = _read(f"{where}.srdf", data["srdf"], base_dir, mesh_paths) if data.get("srdf") else None
    urdf_dir = resolve_uri(data["urdf"], mesh_paths, base_dir).parent
    flange, hand_pose = None, None
    if "franka_hand" in data:
        hand = data["franka_hand"]
        if not isinstance(hand, dict) or not isinstance(hand.get("flange"), str):
            raise DescriptionError(f"{where}.franka_hand.flange: missing (the link the hand is mounted on)")
        flange = hand["flange"]
        hand_pose = _yaml_pose(hand["pose"], f"{where}.franka_hand.pose") if "pose" in hand else None
    for key in ("start_q", "branch_joints"):
        value = data.get(key)
        kind = (int, float) if key == "start_q" else str
        if value is not None and (not isinstance(value, list) or not all(isinstance(v, kind) for v in value)):
            raise DescriptionError(f"{where}.{key}: expected a list of {'numbers' if key == 'start_q' else 'names'}")
    acc = data.get("acceleration_limits")
    if acc is not None and not (isinstance(acc, (int, float)) or (
            isinstance(acc, list) and all(isinstance(v, (int, float)) for v in acc))):
        raise DescriptionError(f"{where}.acceleration_limits: expected a number or a list of numbers")
    try:
        return description_from_strings(
            urdf, srdf, name=data.get("name"), franka_hand_flange=flange, franka_hand_pose=hand_pose,
            gripper=data.get("gripper"), start_q=data.get("start_q"), acceleration_limits=acc,
            branch_joints=data.get("branch_joints"), mesh_paths=mesh_paths, base_dir=urdf_dir,
            source=f"{where} ({data['urdf']})")
    except DescriptionError as exc:
        raise DescriptionError(f"{where}: {exc}") from None


def load_robot_yaml(path: str | Path, name: str | None = None) -> RobotDescription:
    """A robot YAML file (see the module docstring); `name` replaces the file's (default: its stem)."""
    path = Path(path)
    try:
        data = yaml.safe_load(read_regular_file("robot YAML", path, MAX_ROBOT_YAML_BYTES).decode("utf-8"))
    except InputFileError as exc:
        raise DescriptionError(str(exc)) from None
    except (UnicodeDecodeError, yaml.YAMLError) as exc:
        raise DescriptionError(f"{path}: not valid YAML: {exc}") from None
    if isinstance(data, dict):
        data.setdefault("name", path.stem)
        if name is not None:
            data["name"] = name
    return description_from_dict(data, path.resolve().parent, where=str(path))
