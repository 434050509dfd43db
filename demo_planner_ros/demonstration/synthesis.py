"""A simulated demonstrator: noise-free object motions of a task, and an estimator-like noisy copy.

The demonstrator picks the task's objects in `Task.sequence` order. Each pick: every object rests
(the hand reaches), the hand closes (grasp flag up, object still), the object is carried along a
collision-free path, held still while the hand opens, released, and everything rests again. A carry
is a chain of via points joined by overlapping minimum-jerk sub-movements (Flash & Hogan's model of
human via-point reaching): straight vertical lift off an open support, a transit high enough to clear
what lies between start and goal, a horizontal slide through the opening of a covering piece (shelf
compartment, tunnel), and a vertical set-down. The orientation is slerped with a minimum-jerk law
during the transit only. Every carry is checked against the furniture and the resting objects with
coal on a fine time grid; where it collides, corners are no longer cut (sub-movement overlap 0) and
then the transit is raised, until it passes.

The noisy copy adds what a pose estimator and a hand-contact detector do: Gaussian pose jitter per
frame, outlier frames, NaN poses and lost frames around grasps (hand occlusion), and contact flicker.
Every random draw comes from one `numpy.random.Generator` seeded by the caller.

Placements on the robot platform (`scene.task.ROBOT_PLATFORM`, poses in the platform link frame):
the demonstration then carries one more row, the pseudo-object "robot_platform" (a tray, as the TRAY
row of the benchmark's waiter recording), whose pose is the platform link's. The demonstrator carries
it like a waiter: it rests next to the furniture the objects of a run of platform picks come from or
go to (the robot's start pose slid towards those placements until the tray's footprint clears all
furniture by `platform_clearance`, yaw jittered), and between two such runs it drives there on a
straight minimum-jerk path. Objects on it ride along rigidly (world pose = tray pose * placement). The
tray is never flagged as grasped; its collision body is a thin box under the platform surface polygon,
checked against the furniture (and the riding objects too) along every drive. Its estimator noise acts
about the tray's surface centre (what a camera sees), not the link origin on the floor.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace

import coal
import numpy as np
import pinocchio as pin

from demo_planner_ros.demonstration.model import Demonstration
from demo_planner_ros.geometry import xyzquat_from_se3
from demo_planner_ros.scene.collision import coal_geometry
from demo_planner_ros.scene.furniture import make_furniture
from demo_planner_ros.scene.object_models import convex_model
from demo_planner_ros.scene.objects import object_type
from demo_planner_ros.scene.placement import placement_error
from demo_planner_ros.scene.robots import load_robot, robot_spec
from demo_planner_ros.scene.task import ROBOT_PLATFORM, Placement, Task, load_task
from demo_planner_ros.scene.types import ContactSurface, FurniturePiece, ObjectType, Shape

_Z = np.array([0.0, 0.0, 1.0])
_MAX_VIA = 16  # via points of a carry route, at most
MAX_LIFT = 1.5  # m; a route that must rise higher above its start / goal is refused
PLATFORM_ID = ROBOT_PLATFORM  # demonstration row of the moving robot platform (the tray)
_MAX_SLIDE = 5.0  # m; how far a tray rest pose may be slid from the placements it serves


class SynthesisError(ValueError):
    """A task the synthesizer cannot demonstrate (unsupported placement, no collision-free carry)."""


@dataclass(frozen=True)
class SynthParams:
    """Timing, path and noise settings (SI units, radians)."""

    rate: float = 30.0                        # frames per second
    rest_time: tuple[float, float] = (0.5, 1.0)   # s still before each grasp (reach) and after each release
    hold_frames: tuple[int, int] = (3, 6)     # grasped but still: hand closing / opening
    # Path.
    slide_lift: float = 0.02                  # m above the support while sliding in/out of a covering piece
    slide_headroom_fraction: float = 0.4      # ... at most this fraction of the free height above the object
    approach_height: tuple[float, float] = (0.05, 0.08)  # m lift / set-down height on open supports
    support_margin: float = 0.01              # m over obstacles at the level of the supports (table top)
    transit_clearance: tuple[float, float] = (0.03, 0.06)  # m over higher obstacles (shelf, objects)
    entry_margin: float = 0.025               # m between the object and a covering piece before sliding in
    overlap: tuple[float, float] = (0.25, 0.4)  # sub-movement overlap (fraction of the shorter one)
    duration_base: float = 0.35               # s; sub-movement duration = base + per_metre * length
    duration_per_metre: float = 1.4
    duration_jitter: tuple[float, float] = (0.9, 1.15)
    careful_factor: float = 1.3               # slower when sliding into / out of a piece and setting down
    check_oversample: int = 8                 # collision samples per frame interval
    max_attempts: int = 12
    raise_step: float = 0.03                  # m the transit rises at least after a blocked route
    # Robot platform (tray).
    platform_clearance: float = 0.08          # m, plan view, between a resting tray and any furniture
    platform_yaw_jitter: float = 0.2          # rad; each rest pose turns the start yaw by up to this
    tray_thickness: float = 0.02              # m; the tray's collision box under the surface polygon
    drive_time_base: float = 1.0              # s; drive duration = base + length / speed + turn / rate
    drive_speed: float = 0.5                  # m/s, mean
    drive_turn_rate: float = 0.5              # rad/s, mean
    # Noise.
    noise: bool = True
    translation_sigma: float = 0.005          # m per axis per frame
    rotation_sigma: float = float(np.radians(2.0))  # rad per axis per frame
    outlier_rate: float = 0.02                # fraction of (object, frame) poses replaced by outliers
    outlier_distance: tuple[float, float] = (0.05, 0.15)
    outlier_rotation: tuple[float, float] = (0.0, float(np.radians(15.0)))
    dropout_probability: float = 0.6          # chance of a NaN run at each grasp / release of the object
    dropout_frames: tuple[int, int] = (1, 4)
    dropout_window: int = 4                   # frames around the event where the NaN run starts
    missing_frames: int = 3                   # whole frames lost near grasp events
    false_releases: int = 1                   # 1-3 frame release blips during carries
    false_grasps: int = 1                     # 1-3 frame grasp blips of resting objects
    flicker_frames: tuple[int, int] = (1, 3)
    confidence: bool = True                   # estimator confidence: ~0.9, low on outliers, 0 on NaN

    def without_noise(self) -> SynthParams:
        return replace(self, noise=False)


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


@dataclass
class CarryReport:
    object_id: str
    first_frame: int          # first frame with the grasp flag (truth)
    last_frame: int
    via_points: np.ndarray    # (m, 3) via points of the final route
    transit_height: float
    attempts: int
    check: PathCheck


@dataclass
class DriveReport:
    """One drive of the robot platform (tray) between two rest poses, riding objects included."""

    first_frame: int          # first frame the tray moves (truth)
    last_frame: int           # frame it arrives
    start: pin.SE3            # platform link poses
    goal: pin.SE3
    riding: list[str]         # objects on the tray
    checks: list[PathCheck]   # the tray's and each riding object's


@dataclass
class Synthesis:
    noisy: Demonstration
    truth: Demonstration
    carries: list[CarryReport]
    drives: list[DriveReport] = field(default_factory=list)


# ------------------------------------------------------------------------------------ quaternions
def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) quaternions x y z w."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def quat_from_rotvec(v: np.ndarray) -> np.ndarray:
    """(..., 3) rotation vectors -> (..., 4) quaternions x y z w."""
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    safe = np.where(angle > 1e-12, angle, 1.0)
    axis = np.where(angle > 1e-12, v / safe, 0.0)
    return np.concatenate([axis * np.sin(angle / 2), np.cos(angle / 2)], axis=-1)


def quat_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angles (rad) between (..., 4) unit quaternions (sign-invariant)."""
    dot = np.abs(np.sum(a * b, axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Shortest-arc interpolation between two unit quaternions at parameters u (k,) -> (k, 4)."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    if np.dot(q0, q1) < 0:
        q1 = -q1
    u = np.asarray(u, float)[:, None]
    dot = float(np.clip(np.dot(q0, q1), -1.0, 1.0))
    if dot > 0.9995:  # nearly equal: normalized lerp is exact enough
        q = (1 - u) * q0 + u * q1
    else:
        theta = np.arccos(dot)
        q = (np.sin((1 - u) * theta) * q0 + np.sin(u * theta) * q1) / np.sin(theta)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk time law 10t^3 - 15t^4 + 6t^5 on [0, 1] (clipped outside)."""
    t = np.clip(tau, 0.0, 1.0)
    return t * t * t * (10.0 + t * (-15.0 + 6.0 * t))


def _se3(v: np.ndarray) -> pin.SE3:
    q = np.asarray(v[3:], float)
    return pin.SE3(pin.Quaternion(q[3], q[0], q[1], q[2]).normalized().toRotationMatrix(),
                   np.asarray(v[:3], float))


# ------------------------------------------------------------------------------------ shape extents
def _shape_points(shape: Shape) -> np.ndarray:
    """Points whose convex hull is the shape (exact for boxes, convex models and the 24-gon prism
    coal builds)."""
    s = shape.size
    if shape.kind == "convex":
        local = convex_model(shape.model).vertices
    elif shape.kind == "box":
        signs = np.array([(i, j, k) for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
        local = signs * np.asarray(s) / 2
    elif shape.kind in ("elliptic_prism", "cylinder", "capsule"):
        a, b, length = (s[0], s[1], s[2]) if shape.kind == "elliptic_prism" else (s[0], s[0], s[1])
        t = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        ring = np.stack([a * np.cos(t), b * np.sin(t)], axis=1)
        half = length / 2 + (s[0] if shape.kind == "capsule" else 0.0)
        local = np.concatenate([np.c_[ring, np.full(24, -half)], np.c_[ring, np.full(24, half)]])
        if shape.kind != "elliptic_prism":
            local[:, :2] /= np.cos(np.pi / 24)  # circumscribe: the points must enclose the circle
    elif shape.kind == "sphere":
        local = np.concatenate([np.eye(3), -np.eye(3)]) * s[0]
    else:
        raise SynthesisError(f"shape {shape.name}: unsupported kind {shape.kind}")
    return local @ shape.placement.rotation.T + shape.placement.translation


def _object_points(obj: ObjectType) -> np.ndarray:
    return np.concatenate([_shape_points(s) for s in obj.shapes])


def _extent(points: np.ndarray, rotation: np.ndarray, direction: np.ndarray) -> float:
    """How far the object (points in its frame, turned by `rotation`) reaches along `direction`."""
    return float((points @ rotation.T @ direction).max())


@dataclass(frozen=True)
class _Box:
    """World AABB of a shape, with its owner."""

    owner: str
    lo: np.ndarray
    hi: np.ndarray


def _aabb(owner: str, points_world: np.ndarray) -> _Box:
    return _Box(owner, points_world.min(axis=0), points_world.max(axis=0))


def _segment_box_distance_2d(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """Distance in the xy plane between segment ab and the rectangle [lo, hi] (sampled, exact enough)."""
    t = np.linspace(0.0, 1.0, 65)[:, None]
    p = a[None, :2] + t * (b[:2] - a[:2])[None, :]
    d = np.maximum(np.maximum(lo[None, :2] - p, p - hi[None, :2]), 0.0)
    return float(np.linalg.norm(d, axis=1).min())


# ------------------------------------------------------------------------------------ robot platform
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


def _surface_box(surface: ContactSurface) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) corners of the axis-aligned box around a horizontal surface's polygons (own frame)."""
    pts = np.concatenate([np.asarray(p, float) for p in surface.polygons])
    return pts.min(axis=0), pts.max(axis=0)


def surface_centre(surface: ContactSurface) -> np.ndarray:
    """Centre of a horizontal surface's bounding rectangle, at the surface height (own frame)."""
    lo, hi = _surface_box(surface)
    return np.r_[(lo[:2] + hi[:2]) / 2, hi[2]]


def tray_object_type(surface: ContactSurface, thickness: float = 0.02) -> ObjectType:
    """The tray as an object: a box `thickness` thick just under the surface polygon's rectangle."""
    lo, hi = _surface_box(surface)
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


def _yaw_pose(xyz: np.ndarray, yaw: float) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, yaw), np.asarray(xyz, float))


class _Tray:
    """Rest poses and drives of the robot platform proxy (geometry only; draws come from the caller)."""

    def __init__(self, task: Task, robot: str, params: SynthParams, checker: PathChecker):
        self.params, self.checker = params, checker
        self.surface = robot_spec(robot).platform_surface
        self.start = platform_start_pose(task, robot)
        self.centre = surface_centre(self.surface)
        lo, hi = _surface_box(self.surface)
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
        request, result = coal.DistanceRequest(), coal.DistanceResult()
        for s in np.arange(0.0, _MAX_SLIDE, 0.01):
            centre = goal + s * direction
            pose = pin.SE3(rotation, np.r_[centre - offset, self.start.translation[2]])
            prism = _transform(pin.SE3(rotation, np.r_[centre, self.start.translation[2] + 1.5]))
            clear = True
            for _, geom, tf in self.checker.fixed:
                result.clear()
                if coal.distance(self._footprint, prism, geom, tf, request, result) < self.params.platform_clearance:
                    clear = False
                    break
            if clear:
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
            out[:, 3:] = slerp(qa, qb, s)
            out[out[:, 6] < 0, 3:] *= -1.0
            return out

        return duration, poses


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
        self.fixed = [(f"{p.name}/{s.name}", coal_geometry(s), _transform(s.placement))
                      for p in self.furniture for s in p.shapes]
        self._geoms = {oid: [(s, coal_geometry(s)) for s in t.shapes] for oid, t in self.object_types.items()}
        self._request = coal.DistanceRequest()
        self._collide_request = coal.CollisionRequest()

    def check(self, object_id: str, poses: Sequence[pin.SE3] | np.ndarray,
              resting: Mapping[str, pin.SE3]) -> PathCheck:
        """Check `object_id` at each pose (SE3 list or (k, 7) x y z qx qy qz qw) against the
        furniture and the objects in `resting` (id -> world pose; the carried one is skipped)."""
        obstacles = list(self.fixed)
        for oid, pose in resting.items():
            if oid == object_id:
                continue
            obstacles += [(oid, g, _transform(pose * s.placement)) for s, g in self._geoms[oid]]
        if isinstance(poses, np.ndarray):
            poses = [_se3(p) for p in poses]
        result = PathCheck(object_id, len(poses), 0)
        dres, cres = coal.DistanceResult(), coal.CollisionResult()
        for k, pose in enumerate(poses):
            for shape, geom in self._geoms[object_id]:
                tf = _transform(pose * shape.placement)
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


def _transform(pose: pin.SE3) -> coal.Transform3s:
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
                part[:, 3:] = slerp(a[3:], b[3:], u)
                dense.append(part[1:])
            dense.append(poses[-1:])
            resting = {o: _se3(demo.poses[j, first]) for j, o in enumerate(demo.object_ids) if j != i}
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
    for first, end in _runs_of(moving):
        a, b = first - 1, end  # from the last frame at rest to the first at rest again (inclusive)
        u = np.arange(substeps) / substeps
        dense = [track[a:a + 1]]
        for p0, p1 in zip(track[a:b], track[a + 1:b + 1]):
            part = np.empty((substeps, 7))
            part[:, :3] = p0[:3] + u[:, None] * (p1[:3] - p0[:3])
            part[:, 3:] = slerp(p0[3:], p1[3:], u)
            dense.append(part[1:])
        dense.append(track[b:b + 1])
        dense = np.concatenate(dense)
        links = [_se3(v) for v in dense]
        riding, others = {}, {}
        for i, oid in enumerate(demo.object_ids):
            if i == j:
                continue
            rel = [_se3(track[f]).inverse() * _se3(demo.poses[i, f]) for f in (a, b)]
            if np.allclose(rel[0].homogeneous, rel[1].homogeneous, atol=1e-9):
                riding[oid] = rel[0]
            else:
                others[oid] = _se3(demo.poses[i, a])
        out.append(checker.check(PLATFORM_ID, dense, others))
        for oid, rel in riding.items():
            out.append(checker.check(oid, [link * rel for link in links], others))
    return out


def _runs_of(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, end) index pairs (end exclusive) of the True runs of a 1-D bool array."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


# ------------------------------------------------------------------------------------ carry route
@dataclass
class _Carry:
    """Via points, sub-movement timing and the orientation law of one carry."""

    points: np.ndarray        # (m + 1, 3)
    durations: np.ndarray     # (m,)
    overlaps: np.ndarray      # (m - 1,) fraction of the shorter neighbour
    q_start: np.ndarray
    q_goal: np.ndarray
    rot_segments: tuple[int, int]  # sub-movements during which the object turns (first, last)

    def starts(self) -> np.ndarray:
        t = np.zeros(len(self.durations))
        for i in range(1, len(t)):
            shorter = min(self.durations[i - 1], self.durations[i])
            t[i] = t[i - 1] + self.durations[i - 1] - self.overlaps[i - 1] * shorter
        return t

    @property
    def duration(self) -> float:
        return float((self.starts() + self.durations).max())

    def evaluate(self, times: np.ndarray) -> np.ndarray:
        """(k, 7) poses at `times` (s from the start of the carry)."""
        t0 = self.starts()
        steps = np.diff(self.points, axis=0)
        s = minimum_jerk((times[:, None] - t0[None, :]) / self.durations[None, :])  # (k, m)
        out = np.empty((len(times), 7))
        out[:, :3] = self.points[0] + s @ steps
        a, b = self.rot_segments
        r0, r1 = t0[a], t0[b] + self.durations[b]
        out[:, 3:] = slerp(self.q_start, self.q_goal, minimum_jerk((times - r0) / max(r1 - r0, 1e-9)))
        out[out[:, 6] < 0, 3:] *= -1.0  # w >= 0, as the resting frames (geometry.xyzquat_from_se3)
        return out

    def junctions_at(self, t: float) -> list[int]:
        """Junctions whose overlap (corner cutting) is active at time t."""
        t0 = self.starts()
        return [i for i in range(len(self.overlaps))
                if self.overlaps[i] > 0 and t0[i + 1] - 1e-9 <= t <= t0[i] + self.durations[i] + 1e-9]


class _Planner:
    """Routes of a task's carries (geometry only; randomness comes from the caller's generator)."""

    def __init__(self, task: Task, params: SynthParams, checker: PathChecker):
        self.task, self.params, self.checker = task, params, checker
        self.points = {oid: _object_points(t) for oid, t in checker.object_types.items()}
        self.piece_points = {p.name: [_shape_points(s) for s in p.shapes] for p in checker.furniture}

    # --- covering pieces
    def covering(self, oid: str, pose: pin.SE3) -> FurniturePiece | None:
        """The furniture piece with a shape right above the object (shelf board, tunnel roof)."""
        world = self.points[oid] @ pose.rotation.T + pose.translation
        lo, hi = world.min(axis=0), world.max(axis=0)
        for piece, shapes in zip(self.checker.furniture, self.piece_points.values()):
            for pts in shapes:
                b_lo, b_hi = pts.min(axis=0), pts.max(axis=0)
                overlap_xy = np.all(b_lo[:2] < hi[:2] - 1e-3) and np.all(b_hi[:2] > lo[:2] + 1e-3)
                if overlap_xy and hi[2] - 1e-6 <= b_lo[2] < hi[2] + 1.0:
                    return piece
        return None

    def headroom(self, oid: str, pose: pin.SE3, piece: FurniturePiece) -> float:
        world = self.points[oid] @ pose.rotation.T + pose.translation
        lo, hi = world.min(axis=0), world.max(axis=0)
        above = [pts.min(axis=0)[2] for pts in self.piece_points[piece.name]
                 if np.all(pts.min(axis=0)[:2] < hi[:2]) and np.all(pts.max(axis=0)[:2] > lo[:2])
                 and pts.min(axis=0)[2] >= hi[2] - 1e-6]
        return float(min(above) - hi[2])

    def passage_direction(self, piece: FurniturePiece, inside: pin.SE3, outside: pin.SE3) -> np.ndarray:
        """Unit horizontal direction from outside to inside the piece (its opening)."""
        axis = piece.pose.rotation[:, 0].copy()
        axis[2] = 0.0
        axis /= np.linalg.norm(axis)
        if piece.kind == "shelf":
            return axis  # the opening faces the shelf's local -x: one goes in along +x
        if piece.kind == "tunnel":
            side = float(np.dot(inside.translation - outside.translation, axis))
            return axis if side >= 0 else -axis
        raise SynthesisError(f"don't know how to reach under furniture '{piece.name}' of kind {piece.kind}")

    def clear_point(self, oid: str, pose: pin.SE3, piece: FurniturePiece, into: np.ndarray,
                    height: float) -> np.ndarray:
        """Where the object, moved back against `into` at `height`, is clear of the piece by a margin."""
        world = self.points[oid] @ pose.rotation.T + pose.translation + height * _Z
        z_lo, z_hi = world[:, 2].min(), world[:, 2].max()
        front = min(float((pts @ into).min()) for pts in self.piece_points[piece.name]
                    if pts[:, 2].max() > z_lo and pts[:, 2].min() < z_hi)
        reach = float((world @ into).max())
        back = reach - front + self.params.entry_margin
        return pose.translation + height * _Z - max(back, 0.0) * into

    def obstacle_top(self, name: str, resting: Mapping[str, pin.SE3]) -> float:
        """Top (world z) of a PathChecker obstacle: `piece/shape` or a resting object id."""
        if name in resting:
            pose = resting[name]
            return float((self.points[name] @ pose.rotation.T + pose.translation)[:, 2].max())
        piece, shape = name.split("/", 1)
        for fp in self.checker.furniture:
            if fp.name == piece:
                return float(max(_shape_points(s)[:, 2].max() for s in fp.shapes if s.name == shape))
        raise KeyError(name)

    # --- transit
    def needed_height(self, oid: str, a: np.ndarray, b: np.ndarray, rotations: list[np.ndarray],
                      resting: Mapping[str, pin.SE3], skip: set[str], support_level: float,
                      clearance: float) -> float:
        """Lowest object-origin height over the corridor from a to b (xy) that clears the obstacles."""
        pts = self.points[oid]
        radius = max(float(np.linalg.norm((pts @ r.T)[:, :2], axis=1).max()) for r in rotations)
        down = max(_extent(pts, r, -_Z) for r in rotations)
        boxes = [_aabb(piece.name, p) for piece, shapes in zip(self.checker.furniture,
                                                               self.piece_points.values())
                 if piece.name not in skip for p in shapes]
        boxes += [_aabb(o, self.points[o] @ pose.rotation.T + pose.translation)
                  for o, pose in resting.items() if o != oid]
        need = -np.inf
        for box in boxes:
            if _segment_box_distance_2d(a, b, box.lo, box.hi) > radius + self.params.entry_margin:
                continue
            top = float(box.hi[2])
            margin = self.params.support_margin if top <= support_level + 0.005 else clearance
            need = max(need, top + down + margin)
        return need

    def route(self, oid: str, start: pin.SE3, goal: pin.SE3, resting: Mapping[str, pin.SE3],
              approach: float, clearance: float, z_floor: float = -np.inf
              ) -> tuple[list[np.ndarray], int, int, float, set[int]]:
        """Via points, the indices of the transit's first and last via point, the transit height
        and the indices of the careful (slide / set-down) sub-movements."""
        p = self.params
        cover_s, cover_g = self.covering(oid, start), self.covering(oid, goal)

        def slide_height(pose: pin.SE3, piece: FurniturePiece) -> float:
            return min(p.slide_lift, p.slide_headroom_fraction * self.headroom(oid, pose, piece))

        head: list[np.ndarray] = [start.translation.copy()]
        tail: list[np.ndarray] = [goal.translation.copy()]
        h_s = slide_height(start, cover_s) if cover_s else None
        h_g = slide_height(goal, cover_g) if cover_g else None
        if cover_s is not None:
            out = -self.passage_direction(cover_s, start, goal)
            head += [start.translation + h_s * _Z, self.clear_point(oid, start, cover_s, -out, h_s)]
        if cover_g is not None:
            into = self.passage_direction(cover_g, goal, start)
            tail = [self.clear_point(oid, goal, cover_g, into, h_g), goal.translation + h_g * _Z] + tail
        # An open end lifts / sets down by the approach height, or at slide height next to a covered end.
        lift_s = approach if (cover_s is None and cover_g is None) else (h_g if cover_s is None else 0.0)
        lift_g = approach if (cover_s is None and cover_g is None) else (h_s if cover_g is None else 0.0)
        a, b = head[-1], tail[0]
        pts = self.points[oid]
        levels = [start.translation[2] - _extent(pts, start.rotation, -_Z),
                  goal.translation[2] - _extent(pts, goal.rotation, -_Z)]
        rotations = [start.rotation, goal.rotation,
                     pin.Quaternion(start.rotation).slerp(0.5, pin.Quaternion(goal.rotation)).toRotationMatrix()]
        skip = {c.name for c in (cover_s, cover_g) if c is not None}
        need = self.needed_height(oid, a, b, rotations, resting, skip, max(levels), clearance)
        z_t = max(need, a[2] + lift_s, b[2] + lift_g, z_floor)
        middle = [a, np.r_[a[:2], z_t], np.r_[b[:2], z_t], b]
        chain: list[np.ndarray] = []
        marks: dict[str, int] = {}
        careful: set[int] = set()
        for k, point in enumerate(head[:-1] + middle + tail[1:]):
            if not chain or np.linalg.norm(point - chain[-1]) > 1e-4:
                chain.append(point)
            index = len(chain) - 1
            if k == len(head):           # (a.xy, z_t): the transit starts here
                marks["from"] = index
            if k == len(head) + 1:       # (b.xy, z_t): and ends here
                marks["to"] = index
        n_head = len(head) - 1
        careful.update(range(min(n_head, len(chain) - 1)))              # slide out
        careful.update(range(marks["to"], len(chain) - 1))              # slide in / set down
        return chain, marks["from"], marks["to"], z_t, careful

    def carry(self, oid: str, start: pin.SE3, goal: pin.SE3, resting: Mapping[str, pin.SE3],
              rng: np.random.Generator) -> tuple[_Carry, PathCheck, int, float]:
        """A collision-free carry: the route is re-planned with fewer cut corners, then higher."""
        p = self.params
        # All draws up front, so the number of attempts does not shift the generator.
        approach = float(rng.uniform(*p.approach_height))
        clearance = float(rng.uniform(*p.transit_clearance))
        jitter = rng.uniform(*p.duration_jitter, _MAX_VIA)
        overlap_draws = rng.uniform(*p.overlap, _MAX_VIA)
        z_floor, overlaps, attempt = -np.inf, None, 0
        while True:
            attempt += 1
            chain, i_from, i_to, z_t, careful = self.route(oid, start, goal, resting, approach, clearance,
                                                           z_floor)
            points = np.array(chain)
            m = len(points) - 1
            lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
            durations = (p.duration_base + p.duration_per_metre * lengths) * jitter[:m]
            durations[sorted(careful)] *= p.careful_factor
            if overlaps is None or len(overlaps) != m - 1:
                overlaps = overlap_draws[:m - 1].copy()
            # The object turns during the transit sub-movements (from the transit's first via point on).
            first = min(i_from, m - 1)
            last = max(first, min(i_to, m) - 1)
            carry = _Carry(points, durations, overlaps, xyzquat_from_se3(start)[3:],
                           xyzquat_from_se3(goal)[3:], (first, last))
            times = np.linspace(0.0, carry.duration,
                                int(np.ceil(carry.duration * p.rate * p.check_oversample)) + 1)
            check = self.checker.check(oid, carry.evaluate(times), resting)
            if check.ok:
                return carry, check, attempt, z_t
            if attempt >= p.max_attempts:
                names = sorted({n for _, n in check.collisions})
                raise SynthesisError(
                    f"no collision-free carry of '{oid}' from {np.round(start.translation, 3).tolist()} to "
                    f"{np.round(goal.translation, 3).tolist()} after {attempt} attempts (hits {', '.join(names)})")
            cut = {j for k, _ in check.collisions for j in carry.junctions_at(float(times[k]))}
            if cut:
                overlaps = overlaps.copy()
                overlaps[sorted(cut)] = 0.0
            else:
                # The route itself is blocked: go over the highest obstacle it hit.
                tops = [self.obstacle_top(name, resting) for _, name in check.collisions]
                down = max(_extent(self.points[oid], r, -_Z) for r in (start.rotation, goal.rotation))
                z_floor = max(z_t + p.raise_step, max(tops) + down + clearance)
                if z_floor > max(start.translation[2], goal.translation[2]) + MAX_LIFT:
                    raise SynthesisError(
                        f"the carry of '{oid}' is blocked by {', '.join(sorted({n for _, n in check.collisions}))}"
                        f" and going over it would need a lift above {MAX_LIFT} m")


# ------------------------------------------------------------------------------------ synthesis
def synthesize(task: Task | str, seed: int, params: SynthParams = SynthParams()
               ) -> tuple[Demonstration, Demonstration]:
    """(noisy, truth) demonstrations of `task` (see the module docstring)."""
    result = synthesize_with_report(task, seed, params)
    return result.noisy, result.truth


def synthesize_with_report(task: Task | str, seed: int, params: SynthParams = SynthParams()) -> Synthesis:
    task = task if isinstance(task, Task) else load_task(task)
    rng = np.random.default_rng(seed)
    checker = PathChecker(task, tray_thickness=params.tray_thickness)
    planner = _Planner(task, params, checker)
    ids = list(task.object_ids)
    stages = task.stages()
    robot = platform_robot(task)
    _check_placements(task, checker.furniture, robot)
    tray = _Tray(task, robot, params, checker) if robot is not None else None
    rows = ids + ([PLATFORM_ID] if tray is not None else [])
    # Where the tray rests during each pick (None: the pick does not involve it, the tray stays).
    tray_at = _tray_schedule(task, stages, tray, rng, params) if tray is not None else [None] * len(task.sequence)
    tray_pose = next((t for t in tray_at if t is not None), tray.start if tray is not None else None)
    placed: dict[str, Placement] = dict(stages[0])

    def world(oid: str) -> pin.SE3:
        pl = placed[oid]
        return tray_pose * pl.pose if pl.on_robot else pl.pose

    frames: list[np.ndarray] = []   # (n, 7) per frame
    flags: list[np.ndarray] = []
    carries: list[CarryReport] = []
    drives: list[DriveReport] = []

    def row_now() -> np.ndarray:
        return np.array([xyzquat_from_se3(world(o)) for o in ids]
                        + ([xyzquat_from_se3(tray_pose)] if tray is not None else []))

    def still(count: int, held: int | None = None) -> None:
        row = row_now()
        g = np.zeros(len(rows), dtype=bool)
        if held is not None:
            g[held] = True
        for _ in range(count):
            frames.append(row.copy())
            flags.append(g.copy())

    def rest_frames() -> int:
        return int(round(rng.uniform(*params.rest_time) * params.rate))

    def drive_to(target: pin.SE3) -> None:
        nonlocal tray_pose
        duration, law = tray.drive(tray_pose, target, float(rng.uniform(*params.duration_jitter)))
        riding = [o for o in ids if placed[o].on_robot]
        others = {o: world(o) for o in ids if not placed[o].on_robot}
        dense = law(np.linspace(0.0, duration, int(np.ceil(duration * params.rate * params.check_oversample)) + 1))
        checks = [checker.check(PLATFORM_ID, dense, others)]
        for o in riding:
            checks.append(checker.check(o, [_se3(v) * placed[o].pose for v in dense], others))
        bad = [c for c in checks if not c.ok]
        if bad:
            raise SynthesisError(
                f"the robot platform's drive from {np.round(tray_pose.translation, 3).tolist()} to "
                f"{np.round(target.translation, 3).tolist()} collides: "
                + "; ".join(f"{c.object_id} hits {', '.join(sorted({n for _, n in c.collisions}))}" for c in bad))
        first = len(frames)
        index = {o: ids.index(o) for o in riding}
        for v in law(np.minimum(np.arange(1, int(np.ceil(duration * params.rate)) + 1) / params.rate, duration)):
            row = row_now()
            row[-1] = v
            link = _se3(v)
            for o, i in index.items():
                row[i] = xyzquat_from_se3(link * placed[o].pose)
            frames.append(row)
            flags.append(np.zeros(len(rows), dtype=bool))
        drives.append(DriveReport(first, len(frames) - 1, tray_pose, target, riding, checks))
        tray_pose = target

    still(rest_frames())
    for k, oid in enumerate(task.sequence):
        i = ids.index(oid)
        if tray_at[k] is not None and not tray_at[k].isApprox(tray_pose, 1e-12):
            drive_to(tray_at[k])                               # the waiter walks the tray over
        start = world(oid)
        resting = {o: world(o) for o in ids if o != oid}
        if tray is not None:
            resting[PLATFORM_ID] = tray_pose
        placed[oid] = stages[k + 1][oid]
        goal = world(oid)
        placed[oid] = stages[k][oid]
        still(rest_frames())                                   # the hand reaches
        first = len(frames)
        still(int(rng.integers(params.hold_frames[0], params.hold_frames[1] + 1)), i)
        carry, check, attempts, z_t = planner.carry(oid, start, goal, resting, rng)
        count = int(np.ceil(carry.duration * params.rate))
        poses = carry.evaluate(np.minimum(np.arange(1, count + 1) / params.rate, carry.duration))
        for pose in poses:
            row = row_now()
            row[i] = pose
            frames.append(row)
            g = np.zeros(len(rows), dtype=bool)
            g[i] = True
            flags.append(g)
        placed[oid] = stages[k + 1][oid]
        still(int(rng.integers(params.hold_frames[0], params.hold_frames[1] + 1)), i)
        carries.append(CarryReport(oid, first, len(frames) - 1, carry.points, z_t, attempts, check))
        still(rest_frames())                                   # released, the hand withdraws
    still(rest_frames())

    poses = np.stack(frames, axis=1)
    grasped = np.stack(flags, axis=1)
    times = np.arange(poses.shape[1]) / params.rate
    meta = {"task": task.name, "source": "synthesized", "seed": str(seed),
            "generator": "demo_planner_ros.demonstration.synthesis",
            "synth_params": json.dumps(asdict(params)),
            "path_check_samples": str(sum(c.check.samples for c in carries)
                                      + sum(c.samples for d in drives for c in d.checks))}
    if tray is not None:
        meta["moving_supports"] = PLATFORM_ID
        meta["platform_robot"] = robot
    truth = Demonstration(list(rows), times, poses, grasped, np.ones(grasped.shape), {**meta, "ground_truth": "true"})
    pivots = {PLATFORM_ID: tray.centre} if tray is not None else None
    noisy = add_noise(truth, carries, rng, params, pivots) if params.noise else _copy(truth)
    noisy.metadata = {**meta, "ground_truth": "false"}
    return Synthesis(noisy, truth, carries, drives)


def _check_placements(task: Task, furniture: Sequence[FurniturePiece], robot: str | None) -> None:
    """Refuse a task whose placements do not rest on their supports (the benchmark's placement
    test): the demonstrator only sets objects down where they can stay, and segmentation snaps
    them back onto the nearest support."""
    surfaces = {p.name: list(p.surfaces) for p in furniture}
    if robot is not None:
        surfaces[ROBOT_PLATFORM] = [robot_spec(robot).platform_surface]  # platform frame, as the poses
    for spec in task.objects:
        obj = object_type(spec.type)
        for k, pl in enumerate(spec.placements):
            match = placement_error(obj, pl.pose, {pl.support: surfaces.get(pl.support, [])})
            if match is None or not match.placed:
                detail = ("no contact face lies over it" if match is None else
                          f"nearest: face {match.face_index} at {match.min_height * 1000:.2f}.."
                          f"{match.max_height * 1000:.2f} mm, the benchmark's band is -0.1..2 mm")
                raise SynthesisError(f"task {task.name}: placement {k} of {spec.id} does not rest on its "
                                     f"support '{pl.support}' ({detail})")


def _tray_schedule(task: Task, stages: list[dict[str, Placement]], tray: _Tray, rng: np.random.Generator,
                   params: SynthParams) -> list[pin.SE3 | None]:
    """Tray rest pose during each pick of `task.sequence` (None for picks that do not involve it).

    Consecutive platform picks whose other end is on the same furniture support form a run (loading
    from the table, unloading onto the shelf); picks off the platform in between do not break it.
    Each run has one rest pose next to its furniture-side placements (`_Tray.rest_pose`)."""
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


def _copy(demo: Demonstration) -> Demonstration:
    return Demonstration(list(demo.object_ids), demo.times.copy(), demo.poses.copy(), demo.grasped.copy(),
                         None if demo.confidence is None else demo.confidence.copy(), dict(demo.metadata))


# ------------------------------------------------------------------------------------ noise
def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate (..., 3) vectors by (..., 4) unit quaternions x y z w."""
    u, w = q[..., :3], q[..., 3:]
    c = np.cross(u, v)
    return v + 2.0 * (w * c + np.cross(u, c))


def add_noise(truth: Demonstration, carries: Sequence[CarryReport], rng: np.random.Generator,
              params: SynthParams, pivots: Mapping[str, np.ndarray] | None = None) -> Demonstration:
    """Estimator-like copy of `truth` (see SynthParams for each effect); `truth` is not modified.

    pivots: object id -> point (its own frame) the rotation noise turns about, where the estimator
    actually sees the object (the tray's surface centre; default the origin). Rows of `pivots` are
    never flagged as grasped (no contact flicker)."""
    n, t = truth.num_objects, truth.num_frames
    pivots = dict(pivots or {})
    poses = truth.poses.copy()
    grasped = truth.grasped.copy()
    # Gaussian jitter: t += N(0, s_t^2 I), R = R exp(N(0, s_r^2 I)) (geometry.perturb_pose, vectorized).
    poses[..., :3] += rng.normal(0.0, params.translation_sigma, (n, t, 3))
    poses[..., 3:] = quat_mul(poses[..., 3:], quat_from_rotvec(rng.normal(0.0, params.rotation_sigma, (n, t, 3))))
    # Outliers: a far-off detection in a random direction, turned by a random angle.
    outlier = rng.random((n, t)) < params.outlier_rate
    k = int(outlier.sum())
    direction = rng.normal(size=(k, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    poses[outlier, :3] += direction * rng.uniform(*params.outlier_distance, (k, 1))
    axis = rng.normal(size=(k, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    poses[outlier, 3:] = quat_mul(poses[outlier, 3:],
                                  quat_from_rotvec(axis * rng.uniform(*params.outlier_rotation, (k, 1))))
    poses[..., 3:] /= np.linalg.norm(poses[..., 3:], axis=-1, keepdims=True)
    for oid, pivot in pivots.items():  # turned about the pivot: p' = p + (R - R') c
        i = truth.object_ids.index(oid)
        c = np.broadcast_to(np.asarray(pivot, float), (t, 3))
        poses[i, :, :3] += quat_rotate(truth.poses[i, :, 3:], c) - quat_rotate(poses[i, :, 3:], c)
    confidence = None
    if params.confidence:
        confidence = np.clip(rng.normal(0.9, 0.03, (n, t)), 0.0, 1.0)
        confidence[outlier] = rng.uniform(0.3, 0.7, k)

    events = [(truth.object_ids.index(c.object_id), f) for c in carries for f in (c.first_frame, c.last_frame)]
    # The hand hides the object around its grasp and release: short NaN runs.
    for i, f in events:
        if rng.random() < params.dropout_probability:
            length = int(rng.integers(params.dropout_frames[0], params.dropout_frames[1] + 1))
            start = f + int(rng.integers(-params.dropout_window, params.dropout_window + 1))
            lo, hi = max(1, start), min(t - 1, start + length)
            poses[i, lo:hi] = np.nan
            if confidence is not None:
                confidence[i, lo:hi] = 0.0
    # Contact flicker: a short false release in the middle of a carry, a short false grasp at rest.
    spans = [(truth.object_ids.index(c.object_id), c.first_frame, c.last_frame) for c in carries]
    for _ in range(params.false_releases):
        i, a, b = spans[int(rng.integers(len(spans)))]
        length = int(rng.integers(params.flicker_frames[0], params.flicker_frames[1] + 1))
        if b - a > 2 * 8 + length:
            f = int(rng.integers(a + 8, b - 8 - length + 1))
            grasped[i, f:f + length] = False
    graspable = [i for i, oid in enumerate(truth.object_ids) if oid not in pivots]
    for _ in range(params.false_grasps):
        i = graspable[int(rng.integers(len(graspable)))]
        length = int(rng.integers(params.flicker_frames[0], params.flicker_frames[1] + 1))
        own = [(a, b) for j, a, b in spans if j == i]
        free = np.ones(t, dtype=bool)
        free[:10], free[t - 10:] = False, False
        for a, b in own:
            free[max(0, a - 10):b + 11] = False
        ok = [f for f in np.flatnonzero(free) if free[f:f + length].all() and f + length <= t]
        if ok:
            f = int(ok[int(rng.integers(len(ok)))])
            grasped[i, f:f + length] = True
    keep = np.ones(t, dtype=bool)
    if params.missing_frames:
        near = sorted({g for _, f in events for g in range(f - 6, f + 7) if 0 < g < t - 1})
        lost = rng.choice(near, size=min(params.missing_frames, len(near)), replace=False)
        keep[lost] = False
    return Demonstration(list(truth.object_ids), truth.times[keep], poses[:, keep], grasped[:, keep],
                         None if confidence is None else confidence[:, keep], dict(truth.metadata))
