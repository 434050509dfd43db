"""A robot of one's own end to end through the CLI: its URDF + SRDF and the Franka hand's flange on
the command line -> `sample-poses --write` stores its base poses and description in a task copy ->
`plan` solves from one of them -> `validate` passes the saved path. And a task's `robot:` entry
refused naming its key; a robot with its own fingers; a continuous joint."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import yaml

from demo_planner_ros.cli import main as cli_main
from demo_planner_ros.planning import api
from demo_planner_ros.scene.robot_models import example_robot_data_share
from demo_planner_ros.scene.robots import ROBOTS_DIR
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import TASKS_DIR, TaskError, load_task, task_from_dict

XARM = example_robot_data_share() / "example-robot-data" / "robots" / "xarm_description"
START = ["0", "-0.4928", "0", "1.257", "0", "1.7498", "0"]


@pytest.fixture
def shelf_1_copy(tmp_path):
    data = yaml.safe_load((TASKS_DIR / "shelf_1.yaml").read_text())
    data["demonstration"] = str((TASKS_DIR / data["demonstration"]).resolve())
    path = tmp_path / "shelf_1.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_xarm7_from_its_urdf_on_the_command_line_plans_and_validates(shelf_1_copy, tmp_path, capsys):
    assert cli_main(["sample-poses", "--task", str(shelf_1_copy), "--robot", "cli_xarm",
                     "--robot-urdf", str(XARM / "urdf" / "xarm7.urdf"),
                     "--robot-srdf", str(XARM / "srdf" / "xarm7.srdf"),
                     "--franka-hand-flange", "link_eef", "--robot-start-q", *START, "--count", "1", "--write"]) == 0
    stored = yaml.safe_load(shelf_1_copy.read_text())["robots"]["cli_xarm"]
    assert stored["robot"]["franka_hand"]["flange"] == "link_eef" and len(stored["base_poses"]) == 1
    assert load_task(shelf_1_copy).base_poses("cli_xarm")
    path = tmp_path / "path.json"
    assert cli_main(["plan", "--task", str(shelf_1_copy), "--robot", "cli_xarm", "--save-path", str(path),
                     "--max-time", "60"]) == 0
    assert json.loads(path.read_text())["robot"] == "cli_xarm"
    capsys.readouterr()
    assert cli_main(["validate", str(path)]) == 0
    assert capsys.readouterr().out.startswith("valid:")


def test_a_bad_robot_entry_names_its_key(tmp_path):
    data = yaml.safe_load((TASKS_DIR / "shelf_1.yaml").read_text())
    data["robots"]["mine"] = {"robot": {"urdf": str(tmp_path / "none.urdf")}, "base_poses": []}
    with pytest.raises(TaskError, match=r"robots\.mine\.robot\.urdf: .*none\.urdf: no such file"):
        task_from_dict(data, TASKS_DIR / "shelf_1.yaml")
    data["robots"]["mine"] = {"robot": {"urdf": str(XARM / "urdf" / "xarm7.urdf"), "franka_hand": {"flange": "x"}},
                              "base_poses": []}
    with pytest.raises(TaskError, match=r"robots\.mine\.robot: franka_hand\.flange: link 'x' does not exist"):
        task_from_dict(data, TASKS_DIR / "shelf_1.yaml")
    data["robots"]["mine"] = {"robot": {"urdf": "a.urdf", "gripers": {}}, "base_poses": []}
    with pytest.raises(TaskError, match=r"robots\.mine\.robot\.gripers: unknown key"):
        task_from_dict(data, TASKS_DIR / "shelf_1.yaml")


def test_a_robot_yaml_names_the_robot_on_the_command_line_and_in_a_task(tmp_path, capsys):
    """`--robot FILE.yaml` plans as the bundled name does; a task's `robot:` entry naming the same
    YAML registers it under the task's own name, with that entry's base poses."""
    yaml_path = ROBOTS_DIR / "xarm7.yaml"
    assert cli_main(["plan", "--task", "shelf_1", "--robot", str(yaml_path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["success"] is True
    data = yaml.safe_load((TASKS_DIR / "shelf_1.yaml").read_text())
    data["robots"] = {"task_arm": {"robot": str(yaml_path), "base_poses": data["robots"]["xarm7"]["base_poses"]}}
    data["default_robot"] = "task_arm"
    task = task_from_dict(data, tmp_path / "shelf_1.yaml")
    scene = Scene(task)
    assert scene.robot.spec.name == "task_arm" and scene.robot.spec.arm_joint_names[0] == "joint1"
    assert task.to_dict()["robots"]["task_arm"]["robot"] == str(yaml_path)


def test_a_robot_with_its_own_fingers_and_an_hpp_gripper_plans(tmp_path):
    """example-robot-data's Panda as a MoveIt user has it: its URDF's own hand and fingers, its SRDF's
    35 disabled pairs and group_state 'default' (the start), plus HPP's <gripper> for the grasp frame."""
    erd = example_robot_data_share() / "example-robot-data" / "robots" / "panda_description"
    srdf = (erd / "srdf" / "panda.srdf").read_text().replace("</robot>", (
        '<gripper name="hand" clearance="0.08"><link name="panda_hand"/>'
        "<position>0 0 0.12 0.5 -0.5 -0.5 -0.5</position></gripper></robot>"))
    (tmp_path / "panda.srdf").write_text(srdf)
    data = yaml.safe_load((TASKS_DIR / "shelf_1.yaml").read_text())
    data["demonstration"] = str((TASKS_DIR / data["demonstration"]).resolve())
    data["robots"] = {"erd_panda": {"robot": {"urdf": str(erd / "urdf" / "panda.urdf"), "srdf": "panda.srdf"},
                                    "base_poses": data["robots"]["panda"]["base_poses"][:1]}}
    data["default_robot"] = "erd_panda"
    task = tmp_path / "shelf_1.yaml"
    task.write_text(yaml.safe_dump(data))
    spec = Scene(load_task(task)).robot.spec
    assert spec.finger_joint_names == ("panda_finger_joint1", "panda_finger_joint2")
    assert spec.start_q[3] == pytest.approx(-2.356194, abs=1e-5)       # group_state 'default'
    path = tmp_path / "path.json"
    assert cli_main(["plan", "--task", str(task), "--save-path", str(path)]) == 0
    assert cli_main(["validate", str(path)]) == 0


def test_a_continuous_joint_plans_through_pi_and_validates(tmp_path, capsys):
    """The xArm7 with its wrist roll (joint7) made continuous and started at 3.0 rad: the grasps want
    the wrist near +-pi, and the path turns it through pi (a wrapped step, not a 2 pi swing back);
    `validate` passes the saved path and the trajectory runs on continuously past pi."""
    root = ET.fromstring((XARM / "urdf" / "xarm7.urdf").read_text())
    joint = next(j for j in root.findall("joint") if j.get("name") == "joint7")
    joint.set("type", "continuous")
    for attr in ("lower", "upper"):
        joint.find("limit").attrib.pop(attr)
    (tmp_path / "xarm7.urdf").write_text(ET.tostring(root, encoding="unicode"))
    data = yaml.safe_load((TASKS_DIR / "shelf_1.yaml").read_text())
    data["demonstration"] = str((TASKS_DIR / data["demonstration"]).resolve())
    start = [float(v) for v in START[:6]] + [3.0]
    data["robots"] = {"xarm7_roll": {
        "robot": {"urdf": "xarm7.urdf", "srdf": str(XARM / "srdf" / "xarm7.srdf"),
                  "franka_hand": {"flange": "link_eef"}, "start_q": start},
        "base_poses": data["robots"]["xarm7"]["base_poses"][:1]}}
    data["default_robot"] = "xarm7_roll"
    task_path = tmp_path / "shelf_1.yaml"
    task_path.write_text(yaml.safe_dump(data))
    task = load_task(task_path)
    spec = Scene(task).robot.spec
    assert spec.wrapping_joints == (6,) and Scene(task).robot.upper[6] == pytest.approx(math.pi)
    outcome = api.plan(api.PlanRequest(task=task, seed=1, max_planning_time=60))
    assert outcome.success, outcome.message
    q = outcome.path.configurations()
    wrist = q[:, 6]
    assert np.all(np.abs(wrist) <= math.pi)
    assert np.any(np.abs(np.diff(wrist)) > math.pi)          # stored wrapped: +3.1 next to -3.1
    assert np.max(np.abs(spec.space.difference(q[:-1], q[1:]))) <= 0.05 + 1e-9   # densified steps
    positions = np.array([p.positions[6] for p in outcome.trajectory.points])
    assert np.max(np.abs(np.diff(positions))) < 0.5 and np.max(np.abs(positions)) > math.pi
    saved = tmp_path / "path.json"
    outcome.path.save(saved)
    capsys.readouterr()
    assert cli_main(["validate", str(saved)]) == 0
    assert capsys.readouterr().out.startswith("valid:")
    # The same path unwrapped (as the trajectory is: the wrist past pi) is the same motion: valid.
    data = json.loads(saved.read_text())
    unwrapped = spec.space.unwrap(q)
    assert np.max(np.abs(unwrapped[:, 6])) > math.pi
    for waypoint, values in zip(data["waypoints"], unwrapped):
        waypoint["q"] = values.tolist()
    saved.write_text(json.dumps(data))
    assert cli_main(["validate", str(saved)]) == 0
    assert capsys.readouterr().out.startswith("valid:")
