"""Write the URDF/SRDF files of this folder: panda, ur5, iiwa and kmr_iiwa, each with the Franka hand.

Run `python -m demo_planner_ros.scene.robot_models.generate` after changing anything here; the
files are committed so that other tools (rviz, hpp) can read them, and a test checks they are in sync.

- panda, ur5: arm links and joints are copied from example-robot-data (panda.urdf,
  ur5_joint_limited_robot.urdf: every joint revolute with limits +-pi, so nq == nv); collisions stay
  the published meshes (the Panda ones are convex, loaded as convex by `robots.py`).
- iiwa: the arm used by the guided_tamp_benchmark (`kuka_iiwa`, generated there from an `iiwa7`
  xacro, i.e. an LBR iiwa 7 R800). Its joint frames sit at the mesh origins, not on the DH points,
  hence the odd offsets below; with them the base -> gripper check of the facts sheet matches to
  0.02 mm, while the textbook iiwa 14 R820 offsets (0.1575/0.2025/0.2045/0.2155/0.1845/0.2155/0.081)
  miss it by 36 mm. Collisions are capsules (cylinder + two end spheres, exact) and cylinders,
  because the meshes are not available.
- kmr_iiwa: the same arm on a KMR omniMove base moved by x, y (prismatic) and yaw (revolute) joints.
- Hand: panda_hand (hand.stl) and two fingers (finger.stl, the right one turned by pi), one
  geometry each as in the benchmark, on prismatic joints along +-y of panda_hand at z 0.0584.

SRDF files hold the benchmark's disabled self-collision pairs (adjacent links only), not the longer
list of example-robot-data's panda.srdf (which also drops panda_hand-link5 and link5-link7, pairs
the benchmark checks).
"""

from __future__ import annotations

import copy
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

from demo_planner_ros.scene.robot_models import MODELS_DIR, example_robot_data_share

PI = math.pi
ERD_URI = "package://example-robot-data/robots"
PANDA_MESHES = f"{ERD_URI}/panda_description/meshes"
HAND_YAW = -PI / 4          # link8 / tool0 / iiwa_link_ee -> panda_hand
KMR_ARM_MOUNT = ((0.366, 0.15, 0.701), (0.0, 0.0, 3.14))   # 3.14 as in the benchmark, not pi

# LBR iiwa joint limits (deg) and the iiwa 14 R820 datasheet speeds (deg/s), which are below the
# iiwa 7 R800 ones on every axis, so they are safe for the arm the kinematics come from.
IIWA_LIMITS_DEG = (170, 120, 170, 120, 170, 120, 175)
IIWA_SPEEDS_DEG = (85, 85, 100, 75, 130, 135, 135)
IIWA_EFFORTS = (176, 176, 110, 110, 110, 40, 40)

# Joint origins (xyz, rpy) of the benchmark's iiwa, each in its parent link frame.
IIWA_JOINTS = (
    ((0.0, 0.0, 0.1575), (0.0, 0.0, 0.0)),
    ((0.0, -0.0005, 0.184), (PI / 2, 0.0, PI)),
    ((0.0, 0.184, 0.0), (PI / 2, 0.0, PI)),
    ((0.0, 0.0, 0.2155), (PI / 2, 0.0, 0.0)),
    ((0.0, 0.184, 0.0), (-PI / 2, PI, 0.0)),
    ((0.0, 0.0607, 0.2155), (PI / 2, 0.0, 0.0)),
    ((0.0, 0.0805, 0.06), (-PI / 2, PI, 0.0)),
)
IIWA_EE = ((0.0, 0.0, 0.045), (0.0, 0.0, 0.0))   # benchmark writes rpy (pi, pi, pi): the identity

# Collision primitives per iiwa link, in the link frame. Capsules run between the physical
# skeleton points (shoulder, elbow, wrist) so that non-adjacent links keep clear at rest.
# ("capsule", p0, p1, radius) | ("cylinder", centre, length, radius) along z.
IIWA_SHAPES = {
    "iiwa_link_0": (("cylinder", (0.0, 0.0, 0.075), 0.15, 0.1),),
    "iiwa_link_1": (("capsule", (0.0, 0.0, 0.0), (0.0, 0.0, 0.184), 0.07),),
    "iiwa_link_2": (("capsule", (0.0, 0.0, 0.0), (0.0, 0.184, 0.0), 0.07),),
    "iiwa_link_3": (("capsule", (0.0, 0.0, 0.0), (0.0, 0.0, 0.2155), 0.07),),
    "iiwa_link_4": (("capsule", (0.0, 0.0, 0.0), (0.0, 0.184, 0.0), 0.065),),
    "iiwa_link_5": (("capsule", (0.0, 0.0, 0.0), (0.0, 0.0, 0.2155), 0.06),),
    "iiwa_link_6": (("capsule", (0.0, 0.0, 0.0607), (0.0, 0.03, 0.0607), 0.06),),
    "iiwa_link_7": (("cylinder", (0.0, 0.0, 0.0225), 0.045, 0.05),),
}

KMR_BOX = ((0.0, 0.0, 0.3505), (1.122, 0.631, 0.701))
KMR_BASE_LIMITS = ((-3.0, 3.0), (-3.0, 3.0), (-5.0, 5.0))
KMR_BASE_SPEEDS = (1.0, 1.0, 1.0)   # m/s, m/s, rad/s

HAND_PAIRS = (("panda_hand", "panda_leftfinger"), ("panda_hand", "panda_rightfinger"),
              ("panda_leftfinger", "panda_rightfinger"))


def _fmt(values) -> str:
    return " ".join(repr(round(float(v), 12)) if abs(v) > 1e-15 else "0" for v in values)


def _origin(parent: ET.Element, xyz, rpy) -> None:
    ET.SubElement(parent, "origin", xyz=_fmt(xyz), rpy=_fmt(rpy))


def _joint(name: str, kind: str, parent: str, child: str, xyz, rpy, axis=None,
           limit: tuple[float, float, float, float] | None = None) -> ET.Element:
    j = ET.Element("joint", name=name, type=kind)
    _origin(j, xyz, rpy)
    ET.SubElement(j, "parent", link=parent)
    ET.SubElement(j, "child", link=child)
    if axis is not None:
        ET.SubElement(j, "axis", xyz=_fmt(axis))
    if limit is not None:
        lower, upper, effort, velocity = limit
        ET.SubElement(j, "limit", lower=_fmt([lower]), upper=_fmt([upper]),
                      effort=_fmt([effort]), velocity=_fmt([velocity]))
    return j


def _rpy_z_to(direction: np.ndarray) -> np.ndarray:
    """rpy of a rotation taking local z onto `direction`."""
    z = direction / np.linalg.norm(direction)
    # x = world x made orthogonal to z (identity for +z, Rx(-pi/2) for +y), world y if z ~ x.
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = helper - helper.dot(z) * z
    x /= np.linalg.norm(x)
    return pin.rpy.matrixToRpy(np.column_stack([x, np.cross(z, x), z]))


def _primitive_elements(tag: str, shape) -> list[ET.Element]:
    """<collision>/<visual> elements of one IIWA_SHAPES entry (a capsule gives three)."""
    out = []

    def add(xyz, rpy, geom: str, **attrs) -> None:
        el = ET.Element(tag)
        _origin(el, xyz, rpy)
        ET.SubElement(ET.SubElement(el, "geometry"), geom, **{k: _fmt([v]) for k, v in attrs.items()})
        if tag == "visual":
            ET.SubElement(el, "material", name="iiwa_orange")
        out.append(el)

    if shape[0] == "cylinder":
        _, centre, length, radius = shape
        add(centre, (0, 0, 0), "cylinder", radius=radius, length=length)
    else:
        _, p0, p1, radius = shape
        p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
        add((p0 + p1) / 2, _rpy_z_to(p1 - p0), "cylinder", radius=radius,
            length=float(np.linalg.norm(p1 - p0)))
        add(p0, (0, 0, 0), "sphere", radius=radius)
        add(p1, (0, 0, 0), "sphere", radius=radius)
    return out


def _erd_elements(relative_urdf: str, links: list[str], joints: list[str]) -> list[ET.Element]:
    root = ET.parse(example_robot_data_share() / "example-robot-data" / "robots" / relative_urdf).getroot()
    by_name = {(el.tag, el.get("name")): el for el in root if el.tag in ("link", "joint")}
    out = []
    for tag, names in (("link", links), ("joint", joints)):
        for name in names:
            out.append(copy.deepcopy(by_name[(tag, name)]))
    return out


def hand_elements(mount_parent: str, mount_xyz=(0.0, 0.0, 0.0), mount_rpy=(0.0, 0.0, HAND_YAW)) -> list[ET.Element]:
    """panda_hand and fingers from example-robot-data, finger collisions as the benchmark's finger.stl,
    mounted on `mount_parent` at (mount_xyz, mount_rpy)."""
    elements = _erd_elements(
        "panda_description/urdf/panda.urdf",
        ["panda_hand", "panda_leftfinger", "panda_rightfinger"],
        ["panda_finger_joint1", "panda_finger_joint2"])
    for el in elements:
        if el.tag == "link" and el.get("name") != "panda_hand":
            for c in el.findall("collision"):
                el.remove(c)
            col = ET.Element("collision")
            _origin(col, (0, 0, 0), (0, 0, PI if el.get("name") == "panda_rightfinger" else 0.0))
            ET.SubElement(ET.SubElement(col, "geometry"), "mesh",
                          filename=f"{PANDA_MESHES}/collision/finger.stl")
            el.insert(len(el.findall("visual")), col)
    mount = _joint("panda_hand_joint", "fixed", mount_parent, "panda_hand", mount_xyz, mount_rpy)
    return [mount, *elements]


def _robot(name: str, elements: list[ET.Element], header: str) -> ET.ElementTree:
    robot = ET.Element("robot", name=name)
    robot.append(ET.Comment(header))
    for mat, rgba in (("iiwa_orange", "1.0 0.42 0.04 1.0"), ("kmr_grey", "0.72 0.72 0.72 1.0")):
        ET.SubElement(ET.SubElement(robot, "material", name=mat), "color", rgba=rgba)
    robot.extend(elements)
    return ET.ElementTree(robot)


def panda_urdf() -> ET.ElementTree:
    links = [f"panda_link{i}" for i in range(9)]
    joints = [f"panda_joint{i}" for i in range(1, 9)]
    arm = _erd_elements("panda_description/urdf/panda.urdf", links, joints)
    return _robot("panda", arm + hand_elements("panda_link8"),
                  " Generated by generate.py: example-robot-data panda.urdf arm (BSD-3), Franka hand "
                  "with finger.stl collisions. ")


def ur5_urdf() -> ET.ElementTree:
    links = ["base_link", "shoulder_link", "upper_arm_link", "forearm_link",
             "wrist_1_link", "wrist_2_link", "wrist_3_link", "tool0"]
    joints = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
              "wrist_2_joint", "wrist_3_joint", "wrist_3_link-tool0_fixed_joint"]
    arm = _erd_elements("ur_description/urdf/ur5_joint_limited_robot.urdf", links, joints)
    return _robot("ur5", arm + hand_elements("tool0"),
                  " Generated by generate.py: example-robot-data ur5_joint_limited_robot.urdf "
                  "(BSD-3), Franka hand on tool0. ")


def _iiwa_elements(base_parent: str | None) -> list[ET.Element]:
    """iiwa_link_0 .. iiwa_link_7, iiwa_link_ee, then the hand (base_parent: mount on the KMR)."""
    out: list[ET.Element] = []
    for i in range(8):
        link = ET.Element("link", name=f"iiwa_link_{i}")
        for shape in IIWA_SHAPES[f"iiwa_link_{i}"]:
            link.extend(_primitive_elements("visual", shape))
        for shape in IIWA_SHAPES[f"iiwa_link_{i}"]:
            link.extend(_primitive_elements("collision", shape))
        out.append(link)
    if base_parent is not None:
        out.append(_joint("kmr_to_iiwa_joint", "fixed", base_parent, "iiwa_link_0", *KMR_ARM_MOUNT))
    for i, (xyz, rpy) in enumerate(IIWA_JOINTS):
        limit = math.radians(IIWA_LIMITS_DEG[i])
        out.append(_joint(f"iiwa_joint_{i + 1}", "revolute", f"iiwa_link_{i}", f"iiwa_link_{i + 1}",
                          xyz, rpy, axis=(0, 0, 1),
                          limit=(-limit, limit, IIWA_EFFORTS[i], math.radians(IIWA_SPEEDS_DEG[i]))))
    out.append(ET.Element("link", name="iiwa_link_ee"))
    out.append(_joint("iiwa_joint_ee", "fixed", "iiwa_link_7", "iiwa_link_ee", *IIWA_EE))
    return out + hand_elements("iiwa_link_ee")


def iiwa_urdf() -> ET.ElementTree:
    return _robot("iiwa", _iiwa_elements(None),
                  " Generated by generate.py: LBR iiwa kinematics of the guided_tamp_benchmark "
                  "(iiwa 7 R800 frames), primitive collisions, Franka hand. ")


def kmr_iiwa_urdf() -> ET.ElementTree:
    elements: list[ET.Element] = [ET.Element("link", name="kmr_world"),
                                  ET.Element("link", name="kmr_help_link_0"),
                                  ET.Element("link", name="kmr_help_link_1")]
    kmr = ET.Element("link", name="kmr_link")
    for tag in ("visual", "collision"):
        el = ET.SubElement(kmr, tag)
        _origin(el, KMR_BOX[0], (0, 0, 0))
        ET.SubElement(ET.SubElement(el, "geometry"), "box", size=_fmt(KMR_BOX[1]))
        if tag == "visual":
            ET.SubElement(el, "material", name="kmr_grey")
    elements.append(kmr)
    base = (("world_to_help_0_joint", "prismatic", "kmr_world", "kmr_help_link_0", (1, 0, 0)),
            ("help_0_to_help_1_joint", "prismatic", "kmr_help_link_0", "kmr_help_link_1", (0, 1, 0)),
            ("help_1_to_kmr_joint", "revolute", "kmr_help_link_1", "kmr_link", (0, 0, 1)))
    for (name, kind, parent, child, axis), (lo, hi), speed in zip(base, KMR_BASE_LIMITS, KMR_BASE_SPEEDS):
        elements.append(_joint(name, kind, parent, child, (0, 0, 0), (0, 0, 0), axis=axis,
                               limit=(lo, hi, 1000.0, speed)))
    return _robot("kmr_iiwa", elements + _iiwa_elements("kmr_link"),
                  " Generated by generate.py: KMR omniMove base (x, y, yaw joints, box collision) "
                  "carrying the benchmark's iiwa and a Franka hand. ")


def _srdf(name: str, pairs: list[tuple[str, str]]) -> ET.ElementTree:
    robot = ET.Element("robot", name=name)
    robot.append(ET.Comment(" Generated by generate.py: self-collision pairs the guided_tamp_benchmark "
                            "disables (adjacent links); every other pair is checked. "))
    for a, b in pairs:
        ET.SubElement(robot, "disable_collisions", link1=a, link2=b, reason="Adjacent")
    return ET.ElementTree(robot)


def _chain_pairs(links: list[str]) -> list[tuple[str, str]]:
    return list(zip(links[:-1], links[1:]))


def srdf_pairs(name: str) -> list[tuple[str, str]]:
    if name == "panda":
        return (_chain_pairs([f"panda_link{i}" for i in range(9)] + ["panda_hand"])
                + list(HAND_PAIRS))
    if name == "ur5":
        return [("base_link", "shoulder_link"), ("base_link", "upper_arm_link"),
                ("shoulder_link", "upper_arm_link"), ("upper_arm_link", "forearm_link"),
                ("forearm_link", "wrist_1_link"), ("forearm_link", "wrist_2_link"),
                ("forearm_link", "wrist_3_link"), ("wrist_1_link", "wrist_2_link"),
                ("wrist_1_link", "wrist_3_link"), ("wrist_2_link", "wrist_3_link"),
                ("wrist_3_link", "panda_hand"), *HAND_PAIRS]
    iiwa = (_chain_pairs([f"iiwa_link_{i}" for i in range(8)] + ["iiwa_link_ee"])
            + [("iiwa_link_7", "panda_hand"), *HAND_PAIRS])
    if name == "iiwa":
        return iiwa
    if name == "kmr_iiwa":
        return iiwa + [("kmr_link", "iiwa_link_0")]
    raise ValueError(f"no SRDF for {name!r}")


BUILDERS = {"panda": panda_urdf, "ur5": ur5_urdf, "iiwa": iiwa_urdf, "kmr_iiwa": kmr_iiwa_urdf}


def render(tree: ET.ElementTree) -> str:
    ET.indent(tree, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(tree.getroot(), encoding="unicode") + "\n"


def generated_files() -> dict[str, str]:
    """File name -> text of every file this module writes."""
    out = {}
    for name, build in BUILDERS.items():
        out[f"{name}.urdf"] = render(build())
        out[f"{name}.srdf"] = render(_srdf(name, srdf_pairs(name)))
    return out


def main(out_dir: Path = MODELS_DIR) -> None:
    for file_name, text in generated_files().items():
        (out_dir / file_name).write_text(text)
        print(f"wrote {out_dir / file_name}")


if __name__ == "__main__":
    main()
