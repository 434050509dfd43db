"""The benchmark's robots: their names, initial configurations and base-pose files, and the robot
platform (pose and surface) that the waiter recording's tray stands for."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from demo_planner_ros.demonstration.gtamp.errors import GtampImportError
from demo_planner_ros.demonstration.gtamp.recording import load_pickle
from demo_planner_ros.geometry import PoseError, se3_from_matrix
from demo_planner_ros.scene.robots import ROBOT_NAMES, load_robot, robot_spec
from demo_planner_ros.scene.types import ContactSurface

# Robot names of the benchmark's pose files -> ours.
BENCHMARK_ROBOTS = {"panda": "panda", "ur5": "ur5", "kuka_iiwa": "iiwa", "iiwa": "iiwa",
                    "kmr_iiwa": "kmr_iiwa"}
_PI = math.pi
# Initial configurations of the benchmark's robot classes (facts section 6), fingers closed. The
# benchmark's path checker wants the path to start and end within 1e-4 of these.
BENCHMARK_INITIAL_Q: dict[str, tuple[float, ...]] = {
    "panda": (0, -_PI / 4, 0, -3 * _PI / 4, 0, _PI / 2, _PI / 4, 0, 0),
    "ur5": (0, -3 * _PI / 4, _PI / 2, -_PI / 4, -_PI / 2, _PI / 4, 0, 0),
    "iiwa": (0, -_PI / 4, 0, -_PI / 2, 0, _PI / 2, _PI / 4, 0, 0),
    "kmr_iiwa": (0.2, 2.2, -_PI, 0, -_PI / 4, 0, -_PI / 2, 0, _PI / 2, _PI / 4, 0, 0),
}


def read_robot_poses(path: str | Path) -> list[pin.SE3]:
    """Base poses of a robot-pose pickle (dict pose id -> 4x4), in id order; ids must be 0..N-1."""
    data = load_pickle(path)
    if not isinstance(data, Mapping) or not data:
        raise GtampImportError(f"{path}: expected a non-empty dict pose id -> 4x4 matrix")
    try:
        ids = sorted(int(k) for k in data)
    except (TypeError, ValueError):
        raise GtampImportError(f"{path}: pose ids must be integers, got {list(data)[:5]}") from None
    if ids != list(range(len(ids))):
        raise GtampImportError(f"{path}: pose ids must be 0..{len(ids) - 1}, got {ids}")
    by_id = {int(k): v for k, v in data.items()}
    poses = []
    for i in ids:
        try:
            poses.append(se3_from_matrix(np.asarray(by_id[i], dtype=float), f"{path}: pose {i}"))
        except (PoseError, TypeError, ValueError) as exc:
            raise GtampImportError(str(exc)) from None
    return poses


def robot_name(benchmark_name: str) -> str:
    """Our robot name for a benchmark robot name (kuka_iiwa -> iiwa)."""
    name = BENCHMARK_ROBOTS.get(str(benchmark_name).strip().lower())
    if name is None:
        raise GtampImportError(f"unknown robot {benchmark_name!r}; supported: {', '.join(BENCHMARK_ROBOTS)}")
    return name


def benchmark_start_q(robot: str) -> list[float]:
    """The benchmark's initial q of `robot`, checked against our robot spec."""
    name = robot_name(robot)
    q = np.array(BENCHMARK_INITIAL_Q[name], dtype=float)
    ours = np.asarray(robot_spec(name).start_q, dtype=float)
    if ours.shape != q.shape or not np.allclose(ours, q, atol=1e-12):
        raise GtampImportError(f"robot {name}: our start_q {ours.tolist()} differs from the benchmark's "
                               f"initial q {q.tolist()}")
    return [float(v) for v in q]


def platform_link_pose(robots: Mapping[str, Sequence[pin.SE3]]) -> pin.SE3 | None:
    """World pose of the robot platform link at the robot's start q (first robot that has one)."""
    for name, poses in robots.items():
        spec = robot_spec(name)
        if spec.platform_link is None or not poses:
            continue
        robot = load_robot(name, poses[0])
        data = robot.model.createData()
        pin.forwardKinematics(robot.model, data, np.array(benchmark_start_q(name)))
        return pin.updateFramePlacement(robot.model, data, robot.model.getFrameId(spec.platform_link)).copy()
    return None


def platform_surface() -> ContactSurface:
    """The platform surface (in its link frame) of the robot kind that has one."""
    return next(robot_spec(r).platform_surface for r in ROBOT_NAMES
                if robot_spec(r).platform_surface is not None)
