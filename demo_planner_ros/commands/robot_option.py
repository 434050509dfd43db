"""Command-line robots of one's own: `--robot-urdf FILE [--robot-srdf FILE]` (with the Franka hand's
flange, or the SRDF's <gripper>), or `--robot my_arm.yaml`, registered under a name the task uses.
The options themselves are `commands.arguments.add_robot_description_arguments`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from demo_planner_ros.scene.description import DescriptionError, description_from_dict, load_robot_yaml
from demo_planner_ros.scene.robots import register_robot


def description_entry(args: argparse.Namespace) -> dict[str, Any]:
    """The robot YAML mapping the options spell (absolute paths), as a task's `robot:` entry stores it."""
    entry: dict[str, Any] = {"urdf": str(Path(args.robot_urdf).resolve())}
    if args.robot_srdf:
        entry["srdf"] = str(Path(args.robot_srdf).resolve())
    if args.franka_hand_flange:
        x, y, z, r, p, yaw = args.franka_hand_pose or (0.0,) * 6
        entry["franka_hand"] = {"flange": args.franka_hand_flange, "pose": {"xyz": [x, y, z], "rpy": [r, p, yaw]}}
    if args.robot_start_q:
        entry["start_q"] = list(args.robot_start_q)
    if args.mesh_path:
        entry["mesh_paths"] = [str(Path(p).resolve()) for p in args.mesh_path]
    return entry


def register_cli_robot(args: argparse.Namespace, robot: str | None) -> tuple[str | None, dict[str, Any] | None]:
    """(robot name, task entry) for `--robot NAME|FILE.yaml` and the description options; the entry
    is None for a name the planner knows already. DescriptionError (a ValueError) names the option."""
    if args.robot_urdf is None:
        if robot and robot.endswith((".yaml", ".yml")):
            description = register_robot(load_robot_yaml(robot)).description
            return description.name, {"robot": str(Path(robot).resolve())}
        if args.robot_srdf or args.franka_hand_flange:
            raise DescriptionError("--robot-srdf / --franka-hand-flange need --robot-urdf")
        return robot, None
    entry = description_entry(args)
    data = dict(entry)
    if robot:
        data["name"] = robot
    spec = register_robot(description_from_dict(data, Path.cwd(), where="--robot-urdf"))
    return spec.name, {"robot": entry}
