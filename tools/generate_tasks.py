"""Writes config/tasks/*.yaml: furniture and object placements computed so that every placement rests
exactly on its contact surface (1 mm gap, as the benchmark's subgoals). Robot base poses are then
drawn by `demo-planner sample-poses --write` inside each robot's `sampling` region.

Run: .venv/bin/python tools/generate_tasks.py   (then sample-poses for each task and robot)
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import yaml

from demo_planner_ros.geometry import points_in_polygon_2d, pose_to_dict
from demo_planner_ros.scene.furniture import make_furniture
from demo_planner_ros.scene.objects import object_type
from demo_planner_ros.scene.placement import rest_pose_on_surface
from demo_planner_ros.scene.task import dump_yaml

ROOT = Path(__file__).resolve().parents[1]
BOTTOM_FACE = {"YCBV_02": 2, "YCBV_03": 2, "YCBV_05": 0, "YCBV_12": 0}


def yaw_pose(x: float, y: float, z: float, yaw: float) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, yaw), np.array([x, y, z]))


def table(id_: str, x: float, y: float, size=(1.5, 1.1, 0.75)) -> dict:
    return {"id": id_, "type": "table", "pose": yaw_pose(x, y, size[2], 0.0),
            "params": {"desk_size": list(size), "leg_display": True}}


def shelf(id_: str, x: float, y: float, z: float, yaw: float, inside: bool) -> dict:
    return {"id": id_, "type": "shelf", "pose": yaw_pose(x, y, z, yaw),
            "params": {"display_inside_shelf": inside}}


def placement(furniture: dict, type_id: str, support: str, surface: str,
              xy: tuple[float, float], yaw: float) -> dict:
    spec = furniture[support]
    piece = make_furniture(spec["type"], spec["id"], spec["pose"], spec["params"])
    surf = next(s for s in piece.surfaces if s.name == surface)
    # The board under xy (the shelf's inside surface has one polygon per compartment).
    polygon = next(p for p in surf.polygons if points_in_polygon_2d(np.array([xy]), p[:, :2])[0])
    pose = rest_pose_on_surface(object_type(type_id), BOTTOM_FACE[type_id], polygon, xy, yaw)
    return {"support": support, "pose": pose_to_dict(pose)}


def fixed_robots(sampling: dict) -> dict:
    return {name: {"sampling": sampling, "base_poses": []} for name in ("panda", "ur5", "iiwa")}


def shelf_task(name: str, objects: list[tuple], inside: bool, description: str) -> dict:
    furniture = [table("table", 0.0, 0.0), shelf("shelf", 0.0, 0.85, 1.2 if inside else 1.0, math.pi / 2, inside)]
    by_id = {f["id"]: f for f in furniture}
    objs = []
    for oid, type_id, start_xy, start_yaw, goal in objects:
        objs.append({"id": oid, "type": type_id, "placements": [
            placement(by_id, type_id, "table", "table_surface", start_xy, start_yaw),
            placement(by_id, type_id, "shelf", *goal)]})
    return {
        "name": name, "description": description, "demonstration": f"../../bags/{name}.mcap",
        "default_robot": "panda",
        "furniture": [dict(f, pose=pose_to_dict(f["pose"])) for f in furniture],
        "objects": objs,
        "sequence": [o["id"] for o in objs],
        "robots": fixed_robots({"x": [-0.35, 0.35], "y": [0.05, 0.25], "z": [0.76, 0.95],
                                "yaw": [math.pi / 2 - 0.6, math.pi / 2 + 0.6]}),
    }


def tunnel_task() -> dict:
    furniture = [table("table", 0.0, 0.0, (0.8, 1.1, 0.75)),
                 {"id": "tunnel", "type": "tunnel", "pose": yaw_pose(0.0, 0.0, 0.75, 0.0),
                  "params": {"lengths": [0.055, 0.16, 0.215], "tunnel_walls_thickness": 0.16,
                             "collision_walls_thickness": 0.1, "walls_display": True}}]
    by_id = {f["id"]: f for f in furniture}
    # Sugar box turned a quarter so its long horizontal side runs through the passage (along x);
    # its y handles then approach along the passage from either side.
    places = [placement(by_id, "YCBV_03", "table", "table_surface", xy, math.pi / 2)
              for xy in ((-0.22, 0.0), (0.0, 0.0), (0.22, 0.0))]
    return {
        "name": "tunnel",
        "description": "push a sugar box into a narrow tunnel from one side, let go inside, pull it out "
                       "from the other side (objects cannot pass the tunnel's invisible walls)",
        "demonstration": "../../bags/tunnel.mcap", "default_robot": "panda",
        "furniture": [dict(f, pose=pose_to_dict(f["pose"])) for f in furniture],
        "objects": [{"id": "sugar_box", "type": "YCBV_03", "placements": places}],
        "sequence": ["sugar_box", "sugar_box"],
        "robots": fixed_robots({"x": [-0.25, 0.25], "y": [-0.5, -0.3], "z": [0.76, 0.95],
                                "yaw": [math.pi / 2 - 0.5, math.pi / 2 + 0.5]}),
    }


def waiter_task() -> dict:
    """The mobile KMR iiwa loads three objects from the table onto its platform (the "tray"), drives
    to the shelf and unloads them onto it."""
    from demo_planner_ros.scene.robots import robot_spec

    furniture = [table("table", 0.0, 0.0), shelf("shelf", 0.0, 3.0, 1.2, math.pi / 2, True)]
    by_id = {f["id"]: f for f in furniture}
    tray = robot_spec("kmr_iiwa").platform_surface.polygons[0]     # in the platform link frame

    def on_tray(type_id: str, xy: tuple[float, float]) -> dict:
        pose = rest_pose_on_surface(object_type(type_id), BOTTOM_FACE[type_id], tray, xy, 0.0)
        return {"support": "robot_platform", "pose": pose_to_dict(pose)}

    layout = [("cracker_box", "YCBV_02", (0.25, 0.3), (-0.3, -0.17), (-0.3, 2.97)),
              ("sugar_box", "YCBV_03", (0.0, 0.3), (-0.3, 0.03), (0.0, 2.97)),
              ("mustard_bottle", "YCBV_05", (-0.25, 0.3), (-0.3, 0.2), (0.3, 2.97))]
    objects = [{"id": oid, "type": type_id, "placements": [
        placement(by_id, type_id, "table", "table_surface", start, 0.0),
        on_tray(type_id, tray_xy),
        placement(by_id, type_id, "shelf", "top_shelf_surface", goal, math.pi / 2)]}
        for oid, type_id, start, tray_xy, goal in layout]
    ids = [o["id"] for o in objects]
    return {
        "name": "waiter",
        "description": "a mobile KMR iiwa loads three objects from the table onto its platform, drives to "
                       "the shelf and unloads them there",
        "demonstration": "../../bags/waiter.mcap", "default_robot": "kmr_iiwa",
        "furniture": [dict(f, pose=pose_to_dict(f["pose"])) for f in furniture],
        "objects": objects,
        "sequence": ids + ids,
        # A mobile robot's base pose offsets the origin of its x, y, yaw joints.
        "robots": {"kmr_iiwa": {"sampling": {"x": [-0.2, 0.2], "y": [-0.2, 0.2], "z": [0.0, 0.0],
                                             "yaw": [-0.2, 0.2]}, "base_poses": []}},
    }


def main() -> None:
    out = ROOT / "config" / "tasks"
    out.mkdir(parents=True, exist_ok=True)
    # Yaw choices: an object that goes into a shelf compartment is picked by a handle that
    # approaches horizontally, so it is turned to face the robot on the table and the shelf's
    # opening at the goal (the handle is kept during a pick).
    mustard_in = math.radians(112.5)       # its Xpy handle approaches along +y (into the shelf)
    mustard_start = math.radians(-67.5)    # ... and along -y on the table (from the robot's side)
    tasks = [
        shelf_task("shelf_1", [("cracker_box", "YCBV_02", (0.2, -0.25), 0.0,
                                ("top_shelf_surface", (0.15, 0.84), math.pi / 2))],
                   False, "move a cracker box from the table onto the top of a shelf"),
        shelf_task("shelf_2", [("cracker_box", "YCBV_02", (0.25, -0.25), math.pi,
                                ("inside_shelf_surface", (-0.3, 0.82), 0.0)),
                               ("mustard_bottle", "YCBV_05", (-0.2, -0.3), 0.0,
                                ("top_shelf_surface", (0.25, 0.84), math.pi / 2))],
                   True, "move a cracker box into a shelf compartment and a mustard bottle onto the shelf"),
        shelf_task("shelf_3", [("cracker_box", "YCBV_02", (0.25, -0.25), math.pi,
                                ("inside_shelf_surface", (-0.3, 0.82), 0.0)),
                               ("mustard_bottle", "YCBV_05", (-0.2, -0.3), mustard_start,
                                ("inside_shelf_surface", (0.3, 0.82), mustard_in)),
                               ("bleach_cleanser", "YCBV_12", (0.0, -0.35), 0.0,
                                ("top_shelf_surface", (0.0, 0.84), math.pi / 2))],
                   True, "move three objects from the table into and onto a shelf"),
        tunnel_task(),
        waiter_task(),
    ]
    for task in tasks:
        path = out / f"{task['name']}.yaml"
        previous = yaml.safe_load(path.read_text()) if path.exists() else {}
        # Keep base poses already sampled for an unchanged robot entry.
        for robot, entry in (previous.get("robots") or {}).items():
            if robot in task["robots"] and entry.get("sampling") == task["robots"][robot]["sampling"]:
                task["robots"][robot]["base_poses"] = entry.get("base_poses", [])
        path.write_text(dump_yaml(task))
        print(f"wrote {path.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
