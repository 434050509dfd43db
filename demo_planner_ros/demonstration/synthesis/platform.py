"""The robot platform's proxy, the tray: which robot carries it, its surface and collision body, where
it rests next to the furniture a run of picks serves, and its straight drives between rest poses."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import coal
import numpy as np
import pinocchio as pin

from demo_planner_ros.demonstration.synthesis.motion import minimum_jerk
from demo_planner_ros.demonstration.synthesis.params import SynthesisError, SynthParams
from demo_planner_ros.geometry import slerp_xyzw, xyzquat_from_se3
from demo_planner_ros.scene.robots import load_robot, robot_spec
from demo_planner_ros.scene.task import ROBOT_PLATFORM, Placement, Task
from demo_planner_ros.scene.types import ContactSurface, ObjectType, Shape

if TYPE_CHECKING:   # for annotations only: synthesis.check imports this module
    from demo_planner_ros.demonstration.synthesis.check import PathCheck, PathChecker

PLATFORM_ID = ROBOT_PLATFORM  # demonstration row of the moving robot platform (the tray)
_MAX_SLIDE = 5.0  # m; how far a tray rest pose may be slid from the placements it serves


@dataclass
class DriveReport:
    """One drive of the robot platform (tray) between two rest poses, riding objects included."""

    first_frame: int          # first frame the tray moves (truth)
    last_frame: int           # frame it arrives
    start: pin.SE3            # platform link poses
    goal: pin.SE3
    riding: list[str]         # objects on the tray
    checks: list[PathCheck]   # the tray's and each riding object's



def platform_robot(task: Task) -> str | None:
    """The robot whose platform carries the task's `robot_platform` placements (its default robot
    if that one has a platform), or None when no placement is on the platform."""
    if not any(p.on_robot for o in task.objects for p in o.placements):
        return None
    names = list(dict.fromkeys([task.default_robot, *task.robots]))
    for name in names:
        try:
            if robot_spec(name).platform_surface is not None:
                return robot_spec(name).name
        except ValueError:
            continue
    raise SynthesisError(f"task {task.name} puts objects on the robot platform, but none of its robots "
                         f"({', '.join(names)}) has one")


def platform_surface(task: Task) -> ContactSurface | None:
    """The platform surface (platform link frame) of `platform_robot(task)`, or None."""
    name = platform_robot(task)
    return None if name is None else robot_spec(name).platform_surface


def surface_box(surface: ContactSurface) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) corners of the axis-aligned box around a horizontal surface's polygons (own frame)."""
    pts = np.concatenate([np.asarray(p, float) for p in surface.polygons])
    return pts.min(axis=0), pts.max(axis=0)


def surface_centre(surface: ContactSurface) -> np.ndarray:
    """Centre of a horizontal surface's bounding rectangle, at the surface height (own frame)."""
    lo, hi = surface_box(surface)
    return np.r_[(lo[:2] + hi[:2]) / 2, hi[2]]


def tray_object_type(surface: ContactSurface, thickness: float = 0.02) -> ObjectType:
    """The tray as an object: a box `thickness` thick just under the surface polygon's rectangle."""
    lo, hi = surface_box(surface)
    size = (float(hi[0] - lo[0]), float(hi[1] - lo[1]), float(thickness))
    centre = np.r_[(lo[:2] + hi[:2]) / 2, hi[2] - thickness / 2]
    shape = Shape("tray", "box", size, pin.SE3(np.eye(3), centre))
    return ObjectType(PLATFORM_ID, (shape,), (), surface, (size[0] / 2, size[1] / 2, size[2] / 2))


def platform_start_pose(task: Task, robot: str) -> pin.SE3:
    """Platform link pose at the robot's start configuration, the mobile base loaded at identity
    (as the benchmark loads it): the demonstration does not depend on a stored base pose."""
    model = load_robot(robot)
    q = np.array(task.robot_start_q.get(robot, model.start_configuration()), dtype=float)
    data = model.model.createData()
    pin.framesForwardKinematics(model.model, data, q)
    return data.oMf[model.model.getFrameId(model.spec.platform_link)].copy()


class Tray:
    """Rest poses and drives of the robot platform proxy (geometry only; draws come from the caller)."""

    def __init__(self, task: Task, robot: str, params: SynthParams, checker: PathChecker):
        self.params, self.checker = params, checker
        self.surface = robot_spec(robot).platform_surface
        self.start = platform_start_pose(task, robot)
        self.centre = surface_centre(self.surface)
        lo, hi = surface_box(self.surface)
        self._footprint = coal.Box(float(hi[0] - lo[0]), float(hi[1] - lo[1]), 3.0)  # tray, floor to 3 m

    def rest_pose(self, targets: np.ndarray, yaw_offset: float) -> pin.SE3:
        """Tray pose next to `targets` ((k, 3) world positions of the placements it serves): its
        surface centre starts over their centroid and slides towards the robot's start pose until
        the footprint (floor to 3 m) clears every furniture shape by `platform_clearance`."""
        yaw = float(np.arctan2(self.start.rotation[1, 0], self.start.rotation[0, 0])) + yaw_offset
        rotation = pin.rpy.rpyToMatrix(0.0, 0.0, yaw)
        goal = targets[:, :2].mean(axis=0)
        home = (self.start * pin.SE3(np.eye(3), self.centre)).translation[:2]
        direction = home - goal
        norm = float(np.linalg.norm(direction))
        direction = direction / norm if norm > 1e-6 else -self.start.rotation[:2, 0]
        offset = (rotation @ self.centre)[:2]
        for s in np.arange(0.0, _MAX_SLIDE, 0.01):
            centre = goal + s * direction
            pose = pin.SE3(rotation, np.r_[centre - offset, self.start.translation[2]])
            prism = pin.SE3(rotation, np.r_[centre, self.start.translation[2] + 1.5])
            if self.checker.clears_furniture(self._footprint, prism, self.params.platform_clearance):
                return pose
        raise SynthesisError(f"no place for the robot platform within {_MAX_SLIDE} m of "
                             f"{np.round(goal, 3).tolist()} that clears the furniture")

    def drive(self, a: pin.SE3, b: pin.SE3, jitter: float) -> tuple[float, Callable[[np.ndarray], np.ndarray]]:
        """(duration, poses(times) -> (k, 7) link poses) of a straight minimum-jerk drive a -> b."""
        p = self.params
        length = float(np.linalg.norm(b.translation - a.translation))
        turn = float(np.linalg.norm(pin.log3(a.rotation.T @ b.rotation)))
        duration = (p.drive_time_base + length / p.drive_speed + turn / p.drive_turn_rate) * jitter
        qa, qb = xyzquat_from_se3(a)[3:], xyzquat_from_se3(b)[3:]

        def poses(times: np.ndarray) -> np.ndarray:
            s = minimum_jerk(np.asarray(times, float) / duration)
            out = np.empty((len(s), 7))
            out[:, :3] = a.translation + s[:, None] * (b.translation - a.translation)
            out[:, 3:] = slerp_xyzw(qa, qb, s)
            out[out[:, 6] < 0, 3:] *= -1.0
            return out

        return duration, poses


def tray_schedule(task: Task, stages: list[dict[str, Placement]], tray: Tray, rng: np.random.Generator,
                   params: SynthParams) -> list[pin.SE3 | None]:
    """Tray rest pose during each pick of `task.sequence` (None for picks that do not involve it).

    Consecutive platform picks whose other end is on the same furniture support form a run (loading
    from the table, unloading onto the shelf); picks off the platform in between do not break it.
    Each run has one rest pose next to its furniture-side placements (`Tray.rest_pose`)."""
    runs: list[tuple[str | None, list[int], list[np.ndarray]]] = []
    for k, oid in enumerate(task.sequence):
        a, b = stages[k][oid], stages[k + 1][oid]
        if not (a.on_robot or b.on_robot):
            continue
        fixed = None if (a.on_robot and b.on_robot) else (b if a.on_robot else a)
        key = None if fixed is None else fixed.support
        if runs and (key is None or runs[-1][0] in (key, None)):
            runs[-1][1].append(k)
            if fixed is not None:
                runs[-1] = (key, runs[-1][1], runs[-1][2] + [fixed.pose.translation])
        else:
            runs.append((key, [k], [] if fixed is None else [fixed.pose.translation]))
    out: list[pin.SE3 | None] = [None] * len(task.sequence)
    previous = tray.start
    for _, picks, targets in runs:
        yaw = float(rng.uniform(-params.platform_yaw_jitter, params.platform_yaw_jitter))
        pose = tray.rest_pose(np.array(targets), yaw) if targets else previous
        for k in picks:
            out[k] = pose
        previous = pose
    return out
