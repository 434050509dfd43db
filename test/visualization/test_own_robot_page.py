"""A robot of one's own on the 3-D page, its meshes found the ROS way: a URDF whose package://
meshes live in a package folder of one's own, found through AMENT_PREFIX_PATH, ROS_PACKAGE_PATH or
--mesh-path (and refused, naming the link and where it looked, when none holds it)."""

from __future__ import annotations

import base64
import json
import re
import shutil
from pathlib import Path

import pytest
import umsgpack

from demo_planner_ros import cli
from demo_planner_ros.scene.description import DescriptionError, description_from_strings
from demo_planner_ros.scene.robot_models import example_robot_data_share
from demo_planner_ros.scene.robots import register_robot
from demo_planner_ros.visualization.meshes import robot_visuals

XARM = example_robot_data_share() / "example-robot-data" / "robots" / "xarm_description"
URI = "package://example-robot-data/robots/xarm_description/meshes/xarm7/visual/"


def _own_package(root: Path) -> str:
    """The xArm7's meshes copied into package `my_arm_description` under `root`; its URDF text."""
    shutil.copytree(XARM / "meshes" / "xarm7" / "visual", root / "my_arm_description" / "meshes")
    return (XARM / "urdf" / "xarm7.urdf").read_text().replace(URI, "package://my_arm_description/meshes/")


@pytest.mark.parametrize("how", ["AMENT_PREFIX_PATH", "ROS_PACKAGE_PATH", "mesh_paths"])
def test_package_meshes_resolve_through_ros_paths(tmp_path, monkeypatch, how):
    share = tmp_path / "prefix" / "share"
    urdf = _own_package(share)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    with pytest.raises(DescriptionError, match=r"URDF link 'link_base' collision 0: missing mesh "
                                               r"package://my_arm_description/meshes/link_base\.stl: package "
                                               r"'my_arm_description' has no file"):
        description_from_strings(urdf, franka_hand_flange="link_eef")
    mesh_paths = ()
    if how == "AMENT_PREFIX_PATH":
        monkeypatch.setenv(how, str(tmp_path / "prefix"))
    elif how == "ROS_PACKAGE_PATH":
        monkeypatch.setenv(how, str(share / "my_arm_description"))   # ROS 1 lists the package folder
    else:
        mesh_paths = (str(share),)
    d = description_from_strings(urdf, (XARM / "srdf" / "xarm7.srdf").read_text(), name=f"pkg_arm_{how.lower()}",
                                 franka_hand_flange="link_eef", mesh_paths=mesh_paths)
    assert str(share / "my_arm_description" / "meshes" / "link3.stl") in d.urdf
    register_robot(d)
    _model, visuals = robot_visuals(d.name)
    names = {v.name for v in visuals}
    assert {"link1_0", "link7_0", "panda_hand_0"} <= names
    assert all(len(v.mesh.faces) for v in visuals)


def _drawn_paths(page: Path) -> set[str]:
    """Scene paths of the meshcat commands the page replays (as test_plan_page decodes them)."""
    encoded = json.loads(re.search(r"var COMMANDS = (\[.*?\]);", page.read_text()).group(1))
    return {umsgpack.unpackb(base64.b64decode(c)).get("path") for c in encoded}


def test_plan_view_draws_the_xarm7(tmp_path, capsys):
    out = tmp_path / "xarm7.html"
    assert cli.main(["plan", "--task", "shelf_1", "--robot", "xarm7", "--view", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    paths = _drawn_paths(out)
    assert {"/plan/robot/link1_0", "/plan/robot/link7_0", "/plan/robot/panda_hand_0"} <= paths
