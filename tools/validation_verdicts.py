#!/usr/bin/env python3
"""`validate`'s verdicts on saved paths and on copies tampered with to break one rule, as JSON lines
(one per path and tamper: problems, checked configurations, seconds), to compare two versions of the
checker verdict by verdict: run it with each version's code first on PYTHONPATH, then diff the lines
without the seconds (`--no-time`).

    PYTHONPATH=/work/main .venv/bin/python tools/validation_verdicts.py PATH.json ... > main.jsonl

Tampers (on a mobile robot's path, at a waypoint in the middle of the longest carry, where the base
moves with objects on its platform; else at the middle waypoint):
  riding_shift   a resting object that rides on the platform shifted 5 mm along x (rule 6 / 5);
  riding_lift    the same object lifted 3 cm (not placed: rule 5);
  base_jump      the base's first joint moved 0.3 (waypoint step; collisions);
  arm_fold       every arm joint set to its lower limit (collisions, grasp).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import numpy as np
import pinocchio as pin

from demo_planner_ros.geometry import se3_from_xyzquat, xyzquat_from_se3
from demo_planner_ros.planning.path import ManipulationPath
from demo_planner_ros.planning.validation import validate_path
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import load_task


def _copy(path: ManipulationPath) -> ManipulationPath:
    return ManipulationPath.from_json(path.to_json())


def _middle_of_carry(path: ManipulationPath, scene: Scene) -> tuple[int, int | None]:
    """(waypoint, object index of a resting object that moves with the base there) or (middle, None)."""
    w = path.waypoints
    base = scene.base_q_indices
    best: tuple[int, int, int | None] = (0, len(w) // 2, None)
    if base.size == 0:
        return best[1], None
    start = 0
    for k in range(1, len(w) + 1):
        if k == len(w) or w[k].state != w[start].state:
            run = range(start + 1, k - 1)
            moving = [j for j in run if np.any(w[j].q[base] != w[j + 1].q[base])]
            if len(moving) > best[0]:
                j = moving[len(moving) // 2]
                riding = [i for i, oid in enumerate(path.object_ids)
                          if oid != w[j].held and np.any(w[j].objects[i] != w[j + 1].objects[i])]
                if riding:
                    best = (len(moving), j, riding[0])
            start = k
    return best[1], best[2]


def _shift(path: ManipulationPath, k: int, i: int, dxyz) -> None:
    objects = path.waypoints[k].objects.copy()
    pose = se3_from_xyzquat(objects[i])
    objects[i] = xyzquat_from_se3(pin.SE3(pose.rotation, pose.translation + np.asarray(dxyz, dtype=float)))
    path.waypoints[k] = dataclasses.replace(path.waypoints[k], objects=objects)


def _set_q(path: ManipulationPath, k: int, indices, values) -> None:
    q = path.waypoints[k].q.copy()
    q[indices] = values
    path.waypoints[k] = dataclasses.replace(path.waypoints[k], q=q)


def variants(path: ManipulationPath) -> list[tuple[str, ManipulationPath]]:
    scene = Scene(load_task(path.task), path.robot, path.robot_pose_id)
    k, i = _middle_of_carry(path, scene)
    out = [("as_planned", path)]
    if i is not None:
        for name, d in (("riding_shift", (0.005, 0, 0)), ("riding_lift", (0, 0, 0.03))):
            tampered = _copy(path)
            _shift(tampered, k, i, d)
            out.append((name, tampered))
    if scene.base_q_indices.size:
        tampered = _copy(path)
        j = int(scene.base_q_indices[0])
        _set_q(tampered, k, [j], [path.waypoints[k].q[j] + 0.3])
        out.append(("base_jump", tampered))
    arm = [j for j in range(scene.robot.model.nq) if j not in set(scene.base_q_indices.tolist())][:7]
    tampered = _copy(path)
    _set_q(tampered, k, arm, scene.robot.lower[arm])
    out.append(("arm_fold", tampered))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="+", help="path JSON files (`demo-planner plan --save-path`)")
    parser.add_argument("--no-time", action="store_true", help="leave the seconds out (for diffs)")
    args = parser.parse_args(argv)
    for file in args.paths:
        for name, path in variants(ManipulationPath.load(file)):
            started = time.perf_counter()
            report = validate_path(path)
            line = {"path": file, "variant": name, "valid": report.valid, "problems": report.problems,
                    "checked_configurations": report.checked_configurations}
            if not args.no_time:
                line["seconds"] = round(time.perf_counter() - started, 3)
            print(json.dumps(line), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
