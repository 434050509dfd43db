"""Robots from their URDF + SRDF: the xArm7 with our hand, an HPP <gripper>, derived facts, computed
self-collision pairs, and every refusal naming its element."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from demo_planner_ros.scene import self_collision
from demo_planner_ros.scene.description import (
    MAX_DESCRIPTION_BYTES,
    DescriptionError,
    description_from_strings,
    load_robot_yaml,
)
from demo_planner_ros.scene.robot_models import MODELS_DIR, example_robot_data_share
from demo_planner_ros.scene.robots import ROBOTS_DIR, _build, load_robot, register_robot, robot_spec

XARM = example_robot_data_share() / "example-robot-data" / "robots" / "xarm_description"
XARM_URDF = (XARM / "urdf" / "xarm7.urdf").read_text()
XARM_SRDF = (XARM / "srdf" / "xarm7.srdf").read_text()
PANDA_URDF = (MODELS_DIR / "panda.urdf").read_text()
PANDA_SRDF = (MODELS_DIR / "panda.srdf").read_text()


def colliding_links(robot, q) -> set[frozenset[str]]:
    model, geom = robot.model, robot.collision_model
    gdata = pin.GeometryData(geom)
    pin.computeCollisions(model, model.createData(), geom, gdata, q, False)
    link = lambda i: model.frames[geom.geometryObjects[i].parentFrame].name
    return {frozenset((link(p.first), link(p.second))) for k, p in enumerate(geom.collisionPairs)
            if gdata.collisionResults[k].isCollision()}


def test_xarm7_with_the_franka_hand_at_its_flange():
    robot = load_robot("xarm7")
    spec = robot.spec
    assert spec.arm_joint_names == tuple(f"joint{i}" for i in range(1, 8))
    assert spec.finger_joint_names == ("panda_finger_joint1", "panda_finger_joint2")
    assert robot.model.nq == 9 and list(robot.finger_q_indices) == [7, 8]
    np.testing.assert_allclose(spec.finger_open_q, [0.04, 0.04])     # joint2 mimics joint1
    np.testing.assert_allclose(robot.velocity_limits[:7], 3.14)       # from the URDF
    # Joint 2 is the only shoulder/elbow/wrist joint whose neighbours' axes meet it on one line
    # (joints 4 and 6 have offset neighbours, and joint 4's limits barely cross zero).
    assert spec.branch_joints == (1,)
    links = {robot.model.frames[robot.collision_model.geometryObjects[i].parentFrame].name
             for i in robot.hand_geometry_ids}
    assert links == {"panda_hand", "panda_leftfinger", "panda_rightfinger"}
    q = robot.start_configuration()
    assert not colliding_links(robot, q)
    # The start holds the gripper where the Panda's start does: 0.307 m ahead, 0.470 m up, pointing down.
    pose = robot.gripper_pose(q)
    np.testing.assert_allclose(pose.translation, [0.307, 0.0, 0.470], atol=1e-3)
    np.testing.assert_allclose(pose.rotation[:, 0], [0, 0, -1], atol=1e-3)
    # The hand sits on the flange: the gripper frame is 0.12 m beyond panda_hand along link_eef's z.
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    eef = data.oMf[robot.model.getFrameId("link_eef")]
    np.testing.assert_allclose(eef.actInv(pose).translation, [0, 0, 0.12], atol=1e-9)
    # The SRDF's pairs plus the hand's own: link7-panda_hand is adjacent, link6-panda_hand is checked.
    checked = {frozenset((robot.model.frames[robot.collision_model.geometryObjects[p.first].parentFrame].name,
                          robot.model.frames[robot.collision_model.geometryObjects[p.second].parentFrame].name))
               for p in robot.collision_model.collisionPairs}
    assert frozenset(("link7", "panda_hand")) not in checked
    assert frozenset(("link5", "panda_hand")) in checked
    assert frozenset(("link1", "link2")) not in checked and frozenset(("link2", "link5")) in checked


def test_an_srdf_gripper_gives_the_grasp_frame_hpp_reads():
    """The built-in Panda's URDF as a user's, its grasp frame from HPP's <gripper> (text position,
    quaternion scalar first): the same gripper pose as the built-in robot's."""
    srdf = PANDA_SRDF.replace("</robot>", '<gripper name="hand" clearance="0.05"><link name="panda_hand"/>'
                              "<position>0 0 0.12 0.5 -0.5 -0.5 -0.5</position></gripper></robot>")
    spec = register_robot(description_from_strings(PANDA_URDF, srdf, name="my_panda", base_dir=MODELS_DIR))
    mine, builtin = load_robot("my_panda"), load_robot("panda")
    q = builtin.spec.start_q
    assert mine.gripper_pose(q).isApprox(builtin.gripper_pose(q), 1e-9)
    assert spec.gripper_clearance == 0.05 and spec.finger_joint_names == builtin.spec.finger_joint_names
    assert len(mine.collision_model.collisionPairs) == len(builtin.collision_model.collisionPairs)
    # Derived from the chain: joint 2 (its neighbours' axes collinear at zero); the built-in Panda
    # keeps none (its start-branch rule was measured without it).
    assert spec.branch_joints == (1,) and builtin.spec.branch_joints == ()


def test_branch_joints_derived_from_the_iiwa_chain_are_the_ones_set_by_hand():
    urdf = (MODELS_DIR / "iiwa.urdf").read_text()
    d = description_from_strings(urdf, (MODELS_DIR / "iiwa.srdf").read_text(), name="my_iiwa",
                                 gripper={"link": "panda_hand"}, base_dir=MODELS_DIR)
    assert _build(d, None, False).spec.branch_joints == robot_spec("iiwa").branch_joints == (1, 3, 5)


def test_self_collision_pairs_computed_without_an_srdf_and_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(self_collision, "SAMPLES", 300)
    d = description_from_strings(XARM_URDF, None, name="xarm_no_srdf", franka_hand_flange="link_eef")
    spec = _build(d, None, False).spec
    files = list(tmp_path.rglob("*.json"))
    assert len(files) == 1 and d.digest in files[0].name
    pairs = {frozenset(p[:2]): p[2] for p in __import__("json").loads(files[0].read_text())["pairs"]}
    # Adjacent through the geometry-less link_eef; the hand's own pairs; never-colliding far pairs.
    assert pairs[frozenset(("link7", "panda_hand"))] == "Adjacent"
    assert pairs[frozenset(("link1", "link2"))] == "Adjacent"
    assert pairs[frozenset(("panda_hand", "panda_leftfinger"))] in ("Adjacent", "Default")
    assert pairs[frozenset(("link_base", "link1"))] == "Adjacent"
    assert "Never" in pairs.values()
    # A second build reads the cache (the sampler would answer differently with another count).
    monkeypatch.setattr(self_collision, "compute_disabled_pairs", lambda *a, **k: pytest.fail("recomputed"))
    monkeypatch.setattr(self_collision, "SAMPLES", 300)
    assert _build(d, None, False).spec.joint_names == spec.joint_names


def test_the_bundled_robot_yaml_names_the_description():
    d = load_robot_yaml(ROBOTS_DIR / "xarm7.yaml")
    assert d.name == "xarm7" and d.hand_mounted_at == "link_eef"
    assert "panda_hand" in d.urdf and 'filename="package://' not in d.urdf   # meshes resolved to files


def _without_limit(urdf: str, joint: str) -> str:
    root = ET.fromstring(urdf)
    el = next(j for j in root.findall("joint") if j.get("name") == joint)
    el.remove(el.find("limit"))
    return ET.tostring(root, encoding="unicode")


def _typed(urdf: str, joint: str, kind: str) -> str:
    root = ET.fromstring(urdf)
    next(j for j in root.findall("joint") if j.get("name") == joint).set("type", kind)
    return ET.tostring(root, encoding="unicode")


BAD = {
    "does not parse": (lambda: description_from_strings("<robot name='x'><link name='a'></robot>"),
                       r"URDF does not parse: mismatched tag: line 1"),
    "missing mesh": (lambda: description_from_strings(XARM_URDF.replace("link3.stl", "link3_gone.stl"),
                                                      XARM_SRDF, franka_hand_flange="link_eef"),
                     r"URDF link 'link3' collision 0: missing mesh package://example-robot-data/robots/"
                     r"xarm_description/meshes/xarm7/visual/link3_gone.stl"),
    "flange missing": (lambda: description_from_strings(XARM_URDF, XARM_SRDF, franka_hand_flange="tool0"),
                       r"franka_hand.flange: link 'tool0' does not exist in the URDF"),
    "gripper link missing": (lambda: description_from_strings(XARM_URDF, XARM_SRDF, gripper={"link": "hand"}),
                             r"gripper.link: link 'hand' does not exist in the URDF"),
    "srdf gripper link missing": (
        lambda: description_from_strings(XARM_URDF, XARM_SRDF.replace(
            "</robot>", '<gripper name="g"><link name="nowhere"/></gripper></robot>')),
        r"SRDF <gripper name='g'>: link 'nowhere' does not exist in the URDF"),
    "no gripper": (lambda: description_from_strings(XARM_URDF, XARM_SRDF), r"no gripper: give the SRDF"),
    "no chain": (lambda: register_robot(description_from_strings(XARM_URDF, XARM_SRDF, name="bad_chain",
                                                                 gripper={"link": "link_base"})),
                 r"no chain of joints from the base to the gripper link 'link_base'"),
    "no limits": (lambda: register_robot(description_from_strings(
        _without_limit(XARM_URDF, "joint4"), XARM_SRDF, name="bad_limits", franka_hand_flange="link_eef")),
        r"URDF joint 'joint4' \(revolute\) has no <limit lower=...>"),
    "continuous without velocity": (lambda: register_robot(description_from_strings(
        _without_limit(_typed(XARM_URDF, "joint1", "continuous"), "joint1"), XARM_SRDF, name="bad_cont",
        franka_hand_flange="link_eef")),
        r"URDF joint 'joint1' \(continuous\) has no <limit velocity=...>"),
    "continuous finger": (lambda: register_robot(description_from_strings(
        _typed(PANDA_URDF, "panda_finger_joint1", "continuous"), PANDA_SRDF, name="bad_finger",
        gripper={"link": "panda_hand"}, base_dir=MODELS_DIR)),
        r"finger joint 'panda_finger_joint1' is continuous"),
    "planar": (lambda: register_robot(description_from_strings(
        _typed(XARM_URDF, "joint1", "planar"), XARM_SRDF, name="bad_planar", franka_hand_flange="link_eef")),
        r"URDF joint 'joint1': type 'planar' is not supported \(revolute, prismatic, continuous\)"),
    "too big": (lambda: description_from_strings(XARM_URDF + " " * MAX_DESCRIPTION_BYTES),
                rf"URDF: {len(XARM_URDF) + MAX_DESCRIPTION_BYTES} bytes, over the bound of {MAX_DESCRIPTION_BYTES}"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_descriptions_are_refused_naming_the_element(case):
    make, message = BAD[case]
    with pytest.raises(DescriptionError, match=message):
        make()


def test_a_refused_description_registers_nothing():
    with pytest.raises(DescriptionError):
        register_robot(description_from_strings(_without_limit(XARM_URDF, "joint2"), XARM_SRDF, name="half",
                                                franka_hand_flange="link_eef"))
    with pytest.raises(ValueError, match=re.escape("unknown robot 'half'")):
        robot_spec("half")
