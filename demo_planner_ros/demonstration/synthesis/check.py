"""Collision checking of carried objects (and of the tray) against the humans' world: furniture and
resting objects, with coal."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin

from demo_planner_ros.demonstration.model import Demonstration
from demo_planner_ros.demonstration.synthesis.params import SynthParams
from demo_planner_ros.demonstration.synthesis.platform import PLATFORM_ID, platform_surface, tray_object_type
from demo_planner_ros.geometry import se3_of_xyzquat, slerp_xyzw
from demo_planner_ros.scene.collision import coal_geometry
from demo_planner_ros.scene.furniture import make_furniture
from demo_planner_ros.scene.objects import object_type
from demo_planner_ros.scene.task import Task
from demo_planner_ros.scene.types import FurniturePiece


@dataclass
class PathCheck:
    """Outcome of checking one carried object's poses against the fixed world of its pick."""

    object_id: str
    samples: int
    pairs: int
    collisions: list[tuple[int, str]] = field(default_factory=list)  # (sample index, obstacle)
    min_clearance: float = float("inf")
    closest: str = ""

    @property
    def ok(self) -> bool:
        return not self.collisions



class PathChecker:
    """Carried object vs the task's furniture and the other resting objects (coal, zero margin).

    The humans' world only: no robot, no robot base box. Every obstacle shape is checked at every
    sample; `PathCheck.min_clearance` is the smallest distance seen."""

    def __init__(self, task: Task, furniture: Sequence[FurniturePiece] | None = None,
                 tray_thickness: float = SynthParams.tray_thickness):
        self.task = task
        self.furniture = list(furniture) if furniture is not None else [
            make_furniture(f.type, f.id, f.pose, f.params) for f in task.furniture]
        self.object_types = {o.id: object_type(o.type) for o in task.objects}
        surface = platform_surface(task)
        if surface is not None:  # the tray is an obstacle like a resting object
            self.object_types[PLATFORM_ID] = tray_object_type(surface, tray_thickness)
        self.fixed = [(f"{p.name}/{s.name}", coal_geometry(s), coal_transform(s.placement))
                      for p in self.furniture for s in p.shapes]
        self._geoms = {oid: [(s, coal_geometry(s)) for s in t.shapes] for oid, t in self.object_types.items()}
        self._request = coal.DistanceRequest()
        self._collide_request = coal.CollisionRequest()

    def clears_furniture(self, geometry: coal.CollisionGeometry, pose: pin.SE3, clearance: float) -> bool:
        """Whether `geometry` at `pose` keeps at least `clearance` from every furniture shape."""
        request, result = coal.DistanceRequest(), coal.DistanceResult()
        tf = coal_transform(pose)
        for _, other, other_tf in self.fixed:
            result.clear()
            if coal.distance(geometry, tf, other, other_tf, request, result) < clearance:
                return False
        return True

    def check(self, object_id: str, poses: Sequence[pin.SE3] | np.ndarray,
              resting: Mapping[str, pin.SE3]) -> PathCheck:
        """Check `object_id` at each pose (SE3 list or (k, 7) x y z qx qy qz qw) against the
        furniture and the objects in `resting` (id -> world pose; the carried one is skipped)."""
        obstacles = list(self.fixed)
        for oid, pose in resting.items():
            if oid == object_id:
                continue
            obstacles += [(oid, g, coal_transform(pose * s.placement)) for s, g in self._geoms[oid]]
        if isinstance(poses, np.ndarray):
            poses = [se3_of_xyzquat(p) for p in poses]
        result = PathCheck(object_id, len(poses), 0)
        dres, cres = coal.DistanceResult(), coal.CollisionResult()
        for k, pose in enumerate(poses):
            for shape, geom in self._geoms[object_id]:
                tf = coal_transform(pose * shape.placement)
                for name, other, other_tf in obstacles:
                    result.pairs += 1
                    dres.clear()
                    d = coal.distance(geom, tf, other, other_tf, self._request, dres)
                    if d < 1e-4:  # distance is unsigned near contact: let collide decide
                        cres.clear()
                        if coal.collide(geom, tf, other, other_tf, self._collide_request, cres):
                            result.collisions.append((k, name))
                            d = min(d, 0.0)
                    if d < result.min_clearance:
                        result.min_clearance, result.closest = float(d), name
        return result


def coal_transform(pose: pin.SE3) -> coal.Transform3s:
    return coal.Transform3s(pose.rotation, pose.translation)


def check_demonstration(task: Task, demo: Demonstration, substeps: int = 10,
                        checker: PathChecker | None = None) -> list[PathCheck]:
    """Collision check of every carried path of a (noise-free) demonstration.

    Each grasp run is re-sampled with `substeps` poses per frame interval (linear translation,
    slerp); the other objects rest where they are at the run's first frame."""
    checker = checker or PathChecker(task)
    out = []
    for i, oid in enumerate(demo.object_ids):
        flags = demo.grasped[i]
        edges = np.flatnonzero(np.diff(np.r_[0, flags.astype(np.int8), 0]))
        for first, end in zip(edges[::2], edges[1::2]):
            poses = demo.poses[i, first:end]
            u = np.arange(substeps) / substeps
            dense = [poses[:1]]
            for a, b in zip(poses[:-1], poses[1:]):
                part = np.empty((substeps, 7))
                part[:, :3] = a[:3] + u[:, None] * (b[:3] - a[:3])
                part[:, 3:] = slerp_xyzw(a[3:], b[3:], u)
                dense.append(part[1:])
            dense.append(poses[-1:])
            resting = {o: se3_of_xyzquat(demo.poses[j, first]) for j, o in enumerate(demo.object_ids) if j != i}
            out.append(checker.check(oid, np.concatenate(dense), resting))
    return out


def check_platform_drives(task: Task, demo: Demonstration, substeps: int = 10,
                          checker: PathChecker | None = None) -> list[PathCheck]:
    """Collision check of the tray (`PLATFORM_ID` row) and of every object riding on it wherever the
    tray moves in a (noise-free) demonstration: frames re-sampled with `substeps` poses per interval;
    an object rides when its pose relative to the tray stays put over the run; the others rest where
    they are at the run's first frame. Empty when the demonstration has no tray row."""
    if PLATFORM_ID not in demo.object_ids:
        return []
    checker = checker or PathChecker(task)
    j = demo.object_ids.index(PLATFORM_ID)
    track = demo.poses[j]
    moving = np.r_[False, np.any(np.abs(np.diff(track, axis=0)) > 1e-12, axis=1)]
    out = []
    for first, end in runs_of(moving):
        a, b = first - 1, end  # from the last frame at rest to the first at rest again (inclusive)
        u = np.arange(substeps) / substeps
        dense = [track[a:a + 1]]
        for p0, p1 in zip(track[a:b], track[a + 1:b + 1]):
            part = np.empty((substeps, 7))
            part[:, :3] = p0[:3] + u[:, None] * (p1[:3] - p0[:3])
            part[:, 3:] = slerp_xyzw(p0[3:], p1[3:], u)
            dense.append(part[1:])
        dense.append(track[b:b + 1])
        dense = np.concatenate(dense)
        links = [se3_of_xyzquat(v) for v in dense]
        riding, others = {}, {}
        for i, oid in enumerate(demo.object_ids):
            if i == j:
                continue
            rel = [se3_of_xyzquat(track[f]).inverse() * se3_of_xyzquat(demo.poses[i, f]) for f in (a, b)]
            if np.allclose(rel[0].homogeneous, rel[1].homogeneous, atol=1e-9):
                riding[oid] = rel[0]
            else:
                others[oid] = se3_of_xyzquat(demo.poses[i, a])
        out.append(checker.check(PLATFORM_ID, dense, others))
        for oid, rel in riding.items():
            out.append(checker.check(oid, [link * rel for link in links], others))
    return out


def runs_of(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, end) index pairs (end exclusive) of the True runs of a 1-D bool array."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]
