"""Our Franka hand: its facts, and mounting it on a bare arm's flange (URDF and SRDF elements).

The hand is the one every built-in robot carries (`robot_models/generate.py`): panda_hand and two
prismatic fingers of example-robot-data, finger collisions as the guided_tamp_benchmark's finger.stl.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

HAND_LINK = "panda_hand"
HAND_LINKS = (HAND_LINK, "panda_leftfinger", "panda_rightfinger")
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
FINGER_OPEN = 0.04            # m per finger: the joint's upper limit
CLEARANCE = 0.08              # widest handle clearance the open hand takes (m)
# Gripper frame in panda_hand (SRDF quaternion qw qx qy qz = 0.5 -0.5 -0.5 -0.5): x = hand z
# (approach), z = hand y (finger closing axis).
GRIPPER_ROTATION = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
# 0.12 m along the approach: the Panda's and the iiwa's gripper frame in the benchmark.
GRIPPER_PLACEMENT = pin.SE3(GRIPPER_ROTATION.copy(), np.array([0.0, 0.0, 0.12]))
HAND_PAIRS = (("panda_hand", "panda_leftfinger"), ("panda_hand", "panda_rightfinger"),
              ("panda_leftfinger", "panda_rightfinger"))


def mount(urdf_root: ET.Element, flange: str, placement: pin.SE3) -> ET.Element:
    """A copy of the URDF with the hand fixed to `flange` at `placement` (hand frame in the flange)."""
    from demo_planner_ros.scene.robot_models.generate import hand_elements

    root = ET.fromstring(ET.tostring(urdf_root))
    rpy = pin.rpy.matrixToRpy(placement.rotation)
    root.extend(hand_elements(flange, tuple(placement.translation), tuple(rpy)))
    return root


def _geometric_ancestor(urdf_root: ET.Element, link: str) -> str | None:
    """`link` or its nearest ancestor with a collision element (None if none has one)."""
    parent_of = {j.find("child").get("link"): j.find("parent").get("link") for j in urdf_root.findall("joint")
                 if j.find("child") is not None and j.find("parent") is not None}
    with_geometry = {el.get("name") for el in urdf_root.findall("link") if el.find("collision") is not None}
    seen = set()
    while link is not None and link not in seen:
        if link in with_geometry:
            return link
        seen.add(link)
        link = parent_of.get(link)
    return None


def disable_hand_pairs(srdf_root: ET.Element, urdf_root: ET.Element, flange: str) -> None:
    """Append (in place) the hand's own adjacent pairs and the hand-flange pair to an SRDF.

    Only when the SRDF already lists pairs: one without any gets all of them computed
    (`scene.self_collision`), the hand included."""
    if srdf_root.find("disable_collisions") is None:
        return
    pairs = list(HAND_PAIRS)
    carrier = _geometric_ancestor(urdf_root, flange)
    if carrier is not None:
        pairs.append((carrier, HAND_LINK))
    for a, b in pairs:
        ET.SubElement(srdf_root, "disable_collisions", link1=a, link2=b, reason="Adjacent")
