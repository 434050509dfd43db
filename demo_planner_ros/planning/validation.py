"""An independent re-check of a path (`demo-planner validate FILE`, and every path `plan()` reports
as solved).

It trusts nothing the planner computed but the waypoints: it rebuilds the scene from the task, then
applies every rule of the GuidedTAMPBenchmark path checker (facts sheet 7.4), each problem naming
its rule, the waypoint and the object:

- start/goal placement (rule 2): at the first and last waypoint every object is at the task's first
  and last placement, relative transform identity within SE3 precision 1e-3 (each translation
  component <= 1 mm, each rotation-matrix entry within 1e-3);
- start/goal configuration (rule 3): the robot is within 1e-4 of the task's start q at both ends,
  finger joints included;
- collision (rule 4): every checked configuration is collision-free, with no exemption: not the
  held object against the hand, not a resting object against its support;
- grasped or placed (rule 5): every object is grasped (gripper on a usable handle, |log6| < 1e-3)
  or placed (benchmark placement test, placement.is_placed) at every checked configuration;
- placed objects do not move (rule 6, its intent rather than its code): an object resting in both
  of two consecutive samples does not move (relative to its support when it rides on the robot).

Our sampling is finer than the benchmark's (it samples t in steps of 0.003 of the whole path):
joint motions are checked every `resolution` rad. Between two waypoints of one state a resting
object stays where it is and the held one is carried rigidly on its handle, so rules 5 and 6 hold at
every sample of a segment once they hold at its two waypoints; they are checked there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from demo_planner_ros.cancellation import checkpoint
from demo_planner_ros.geometry import QUAT_NORM_TOLERANCE, PoseError, pose_to_dict, se3_from_xyzquat, se3_identity_error
from demo_planner_ros.planning.path import ManipulationPath, PathPoint
from demo_planner_ros.scene.placement import SupportMatch, placement_error, support_set
from demo_planner_ros.scene.scene import Grasp, Scene
from demo_planner_ros.scene.task import ROBOT_PLATFORM, Placement, Task, load_task


@dataclass(frozen=True)
class ValidationParams:
    """The checker's parameters, the `validation` section of `api.PlannerConfig`: `plan()` and the
    HPP baseline check their paths with the request's, `demo-planner validate` with the defaults,
    and the planner checks its motions at `resolution` between waypoints `max_waypoint_step`
    apart, so that what it returns passes."""

    resolution: float = 0.005          # rad (m for prismatic joints) per joint between checked configurations
    max_waypoint_step: float = 0.05    # rad per joint between saved waypoints
    q_tolerance: float = 1e-4          # rule 3: Euclidean distance to the start q
    se3_precision: float = 1e-3        # rule 2: start/goal objects vs the task's placements
    grasp_tolerance: float = 1e-3      # rule 5: |log6| of gripper vs handle
    motion_tolerance: float = 1e-3     # rule 6: |log6| of a placed object between two samples

    def __post_init__(self) -> None:
        for name in ("resolution", "max_waypoint_step", "q_tolerance", "se3_precision", "grasp_tolerance",
                     "motion_tolerance"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"validation parameter {name} must be a positive finite number, got {value!r}")



@dataclass
class ValidationReport:
    problems: list[str] = field(default_factory=list)
    checked_configurations: int = 0

    @property
    def valid(self) -> bool:
        return not self.problems


def _log6_norm(a: pin.SE3, b: pin.SE3) -> float:
    return float(np.linalg.norm(pin.log6(a.inverse() * b).vector))


def _read_waypoints(path: ManipulationPath, nq: int,
                    n_objects: int) -> tuple[list[list[pin.SE3]] | None, np.ndarray | None, str | None]:
    """(object poses per waypoint, their raw values (waypoints, objects, 7), None), or (None, None,
    why the waypoints cannot be read: wrong sizes, NaN, non-unit quaternions)."""
    waypoints = path.waypoints
    if all(w.q.shape == (nq,) and w.objects.shape == (n_objects, 7) for w in waypoints):
        q = np.stack([w.q for w in waypoints])
        objects = np.stack([w.objects for w in waypoints])
        norms = np.linalg.norm(objects[:, :, 3:], axis=2)
        if np.all(np.isfinite(q)) and np.all(np.isfinite(objects)) and \
                np.all(np.abs(norms - 1.0) <= QUAT_NORM_TOLERANCE):
            # All good, checked at once: the poses as `se3_from_xyzquat` makes them, without its
            # per-pose checks (a 640-waypoint path: 0.10 s of a 0.55 s validation).
            quats = objects[:, :, 3:] / norms[:, :, None]
            return [[pin.SE3(pin.Quaternion(x[3], x[0], x[1], x[2]).toRotationMatrix(), p)
                     for x, p in zip(qk, ok[:, :3])] for qk, ok in zip(quats, objects)], objects, None
    poses = []
    for k, w in enumerate(waypoints):
        q, objects = w.q, w.objects
        if q.shape != (nq,):
            return None, None, f"waypoint {k}: q has {q.size} values, the robot has {nq} joints"
        if not np.all(np.isfinite(q)):
            return None, None, f"waypoint {k}: q has non-finite values (NaN or infinity)"
        if objects.shape != (n_objects, 7):
            return None, None, f"waypoint {k}: objects must be {n_objects} poses x y z qx qy qz qw"
        try:
            poses.append([se3_from_xyzquat(objects[i], f"waypoint {k}: object {path.object_ids[i]}")
                          for i in range(n_objects)])
        except PoseError as exc:
            return None, None, str(exc)
    return poses, np.stack([w.objects for w in waypoints]), None


def validate_path(path: ManipulationPath | str | Path, params: ValidationParams | None = None,
                  task: Task | str | Path | None = None, max_problems: int = 50) -> ValidationReport:
    """Check a path (in memory, or a path JSON file) against a task (a Task, a task name or YAML
    file; default: the task the path names)."""
    p = params or ValidationParams()
    if not isinstance(path, ManipulationPath):
        path = ManipulationPath.load(path)
    report = ValidationReport()
    problems = report.problems
    task_obj = task if isinstance(task, Task) else load_task(task or path.task)
    scene = Scene(task_obj, path.robot, path.robot_pose_id)
    scene.use_meshes()      # the benchmark's robot models: where a hull collides, the mesh decides
    model = scene.robot.model
    names = [model.names[j] for j in range(1, model.njoints)]
    if names != list(path.joint_names):
        problems.append(f"joint names {path.joint_names} differ from robot {path.robot}'s {names}")
        return report
    if list(path.object_ids) != scene.object_ids:
        problems.append(f"objects {path.object_ids} differ from task {task_obj.name}'s {scene.object_ids}")
        return report
    try:
        base = se3_from_xyzquat(list(path.robot_base_pose["xyz"]) + list(path.robot_base_pose["quat_xyzw"]),
                                "robot base pose")
    except (KeyError, TypeError, PoseError) as exc:
        problems.append(f"robot base pose {pose_to_dict(scene.robot.base_pose)} expected: {exc}")
        return report
    if _log6_norm(base, scene.robot.base_pose) > 1e-6:
        problems.append(f"robot base pose differs from pose {path.robot_pose_id} of task {task_obj.name}")
    if len(path.waypoints) < 2:
        problems.append("path has fewer than 2 waypoints")
        return report
    # raw: the pose values, bit-equal values are one pose, which spares the per-pose work for resting
    # objects (they keep their values over many waypoints).
    poses, raw, malformed = _read_waypoints(path, model.nq, len(scene.object_ids))
    if malformed is not None:
        problems.append(malformed)
        return report

    q = path.configurations()
    last = len(q) - 1
    q_start = scene.start_configuration()
    space = scene.robot.space      # motions of continuous joints wrap around
    for where, k in (("start", 0), ("end", last)):
        distance = space.distance(q_start, q[k])
        if distance > p.q_tolerance:
            problems.append(f"start/goal configuration: waypoint {k}: robot {where} configuration is not the "
                            f"start configuration (distance {distance:.2e} > {p.q_tolerance:g})")
    stages = task_obj.stages()
    for where, k, stage in (("start", 0, stages[0]), ("goal", last, stages[-1])):
        for i, oid in enumerate(scene.object_ids):
            expected = scene.object_pose(stage[oid], q[k])
            error = se3_identity_error(expected, poses[k][i])
            if error > p.se3_precision:
                dt = float(np.linalg.norm(expected.translation - poses[k][i].translation))
                problems.append(f"start/goal placement: waypoint {k}: object {oid} is {dt * 1000:.1f} mm from "
                                f"the task's {where} placement (SE3 error {error:.2e} > {p.se3_precision:g})")
    # A continuous joint has no limits: any value is its angle in [-pi, pi].
    in_range = space.normalize(q)
    outside = np.any((in_range < scene.robot.lower - 1e-9) | (in_range > scene.robot.upper + 1e-9), axis=1)
    if np.any(outside):
        problems.append(f"joint limits: waypoint {int(np.flatnonzero(outside)[0])}: joint limits exceeded")

    object_ids = list(path.object_ids)   # == scene.object_ids, which builds a new list per call
    platform = _PlatformPoses(scene, q) if scene.robot.spec.platform_link is not None else None
    placed = _placed_flags(scene, path, q, raw, poses, platform, p, problems)
    checkers: dict[tuple, object] = {}
    static_reported: set[int] = set()
    for k in range(last):
        checkpoint()
        if len(problems) >= max_problems:
            problems.append("... (more problems not listed)")
            break
        w0, w1 = path.waypoints[k], path.waypoints[k + 1]
        held0 = w0.held
        _check_placed_motion(object_ids, raw, poses, platform, placed, k, {held0, w1.held}, p, problems)
        if w0.state != w1.state:
            if np.max(np.abs(space.difference(q[k], q[k + 1]))) > 1e-9:
                problems.append(f"transition: waypoints {k}-{k + 1}: the robot moves during a grasp/release")
            continue
        step = float(np.max(np.abs(space.difference(q[k], q[k + 1]))))
        if step > p.max_waypoint_step + 1e-9:
            problems.append(f"waypoint step: waypoints {k}-{k + 1}: joints move {step:.3f} rad "
                            f"(> {p.max_waypoint_step})")
        grasp = _grasp_of(scene, w0)
        placements = _segment_placements(object_ids, poses, platform, k, held0, p.motion_tolerance)
        # One model per state and resting placements (the held object's moves with the gripper), an
        # object riding on the moving base by its pose on the platform: one model for a whole carry
        # instead of one per segment (the waiter: 819 models of 10 ms each before, 6 s of 24 s).
        key = (w0.state, tuple((pl.support, np.round(pin.SE3ToXYZQUAT(pl.pose), 6).tobytes())
                               for oid, pl in placements.items() if oid != held0))
        checker = checkers.get(key)
        if checker is None:
            checker = scene.checker_for(placements, grasp)
            checkers[key] = checker
        samples = space.interpolate(q[k], q[k + 1], p.resolution)
        report.checked_configurations += len(samples)
        if checker.static_collisions:
            # Resting bodies that collide whatever the robot does: once per state and poses.
            if id(checker) not in static_reported:
                static_reported.add(id(checker))
                problems.append(f"collision: waypoints {k}-{k + 1} (and on while these objects rest so): " +
                                ", ".join(f"{x} - {y}" for x, y in checker.static_collisions[:3]))
            continue
        bad = checker.first_invalid_index(samples)
        if bad is not None:
            pairs = checker.collisions(samples[bad])
            problems.append(f"collision: waypoints {k}-{k + 1} (sample {bad} of {len(samples)}): " +
                            ", ".join(f"{x} - {y}" for x, y in pairs[:3]))
    return report


def _grasp_of(scene: Scene, waypoint: PathPoint) -> Grasp | None:
    held, handle = waypoint.held, waypoint.state.handle
    if held is None or held not in scene.object_types:
        return None
    usable = {h.name: h for h in scene.handles(held)}
    return Grasp(held, usable[handle]) if handle in usable else None


def _placed_flags(scene: Scene, path: ManipulationPath, q: np.ndarray, raw: np.ndarray,
                  poses: list[list[pin.SE3]], platform: _PlatformPoses | None, p: ValidationParams,
                  problems: list[str]) -> np.ndarray:
    """(waypoints, objects) bool: object placed (benchmark test) at that waypoint. Reports rule 5:
    every object grasped or placed (one problem per object and run of consecutive waypoints)."""
    # The furniture's polygons once; a mobile robot's platform polygon at each waypoint's base
    # configuration, built only when a resting object's test needs it. A match is looked up per object
    # pose over the furniture and per object pose and base configuration over the platform: resting
    # objects keep their pose bytes over many waypoints while the base moves (the waiter: 1 361
    # support sets and 3 313 whole tests before, 4.8 + 7.8 s of a 24 s validation).
    fixed_supports = support_set({k: v for k, v in scene.support_surfaces().items() if k != ROBOT_PLATFORM})
    mobile = scene.robot.spec.platform_surface is not None
    placed = np.zeros((len(q), len(scene.object_ids)), dtype=bool)
    on_fixed: dict[tuple, SupportMatch | None] = {}
    on_platform: dict[tuple, SupportMatch | None] = {}
    platforms: dict[bytes, object] = {}
    failing: dict[str, list[tuple[int, str]]] = {}
    object_ids = list(path.object_ids)
    for k, w in enumerate(path.waypoints):
        checkpoint()
        held, handle_name = w.held, w.state.handle
        base_key = q[k][scene.base_q_indices].tobytes()
        for i, oid in enumerate(object_ids):
            if oid == held:  # grasped must hold; whether it is also placed matters to no rule
                usable = {h.name: h for h in scene.handles(oid)}
                if handle_name not in usable:
                    failing.setdefault(oid, []).append((k, f"object {oid} is held through {handle_name!r}, not a "
                                                           f"usable handle (usable: {', '.join(usable)})"))
                    continue
                error = _log6_norm(scene.gripper_pose(q[k]), poses[k][i] * usable[handle_name].placement)
                if error >= p.grasp_tolerance:
                    failing.setdefault(oid, []).append((k, f"held object {oid} is not grasped: the gripper is "
                                                           f"{error:.2e} (|log6|) from handle {handle_name}"))
                continue
            # Placed on either suffices (the combined best match is placed then too), so the other
            # test runs only when the first fails: for the message, the best match of both.
            pose_key = (i, raw[k, i].tobytes())
            match = on_fixed.get(pose_key)
            if mobile and not (match is not None and match.placed):
                key = pose_key + (base_key,)
                if key not in on_platform:
                    if base_key not in platforms:
                        platforms[base_key] = support_set(
                            {ROBOT_PLATFORM: [scene.robot.spec.platform_surface.in_frame(platform[k])]})
                    on_platform[key] = placement_error(scene.object_types[oid], poses[k][i], platforms[base_key])
                match = on_platform[key]
                if match is None or not match.placed:
                    if pose_key not in on_fixed:
                        on_fixed[pose_key] = placement_error(scene.object_types[oid], poses[k][i], fixed_supports)
                    match = _better(on_fixed[pose_key], match)
            elif pose_key not in on_fixed:
                match = on_fixed[pose_key] = placement_error(scene.object_types[oid], poses[k][i], fixed_supports)
            placed[k, i] = match is not None and match.placed
            if not placed[k, i]:
                where = ("no face over any support" if match is None else
                         f"nearest: face {match.face_index} on {match.support} at "
                         f"{match.min_height * 1000:.2f}..{match.max_height * 1000:.2f} mm")
                failing.setdefault(oid, []).append((k, f"object {oid} is neither grasped nor placed ({where}; "
                                                       f"placed means -0.1 < d < 2 mm)"))
    for found in failing.values():
        first = 0
        for n in range(1, len(found) + 1):
            if n == len(found) or found[n][0] != found[n - 1][0] + 1:
                k0, text = found[first]
                k1 = found[n - 1][0]
                through = f" (and every waypoint through {k1})" if k1 > k0 else ""
                problems.append(f"grasped or placed: waypoint {k0}{through}: {text}")
                first = n
    return placed


def _better(furniture: SupportMatch | None, platform: SupportMatch | None) -> SupportMatch | None:
    """`placement_error`'s answer over the furniture and the platform together, from its answers
    over each: the first best of the matches in that order (the platform's polygon comes last)."""
    if platform is None:
        return furniture
    if furniture is None:
        return platform
    return platform if platform.rank < furniture.rank else furniture


class _PlatformPoses:
    """The mobile robot's platform pose at each waypoint, computed once (rules 5 and 6 and the
    segments' placements ask for it per object and segment)."""

    def __init__(self, scene: Scene, q: np.ndarray):
        self._scene = scene
        self._q = q
        self._poses: dict[int, pin.SE3] = {}

    def __getitem__(self, k: int) -> pin.SE3:
        pose = self._poses.get(k)
        if pose is None:
            pose = self._poses[k] = self._scene.platform_pose(self._q[k])
        return pose


def _check_placed_motion(object_ids: list[str], raw: np.ndarray, poses: list[list[pin.SE3]],
                         platform: _PlatformPoses | None, placed: np.ndarray, k: int, held: set,
                         p: ValidationParams, problems: list[str]) -> None:
    """Rule 6: an object placed at waypoints k and k+1, not held in either, does not move (objects on
    the mobile robot's platform: relative to the platform)."""
    for i, oid in enumerate(object_ids):
        if oid in held or not (placed[k, i] and placed[k + 1, i]) or np.array_equal(raw[k, i], raw[k + 1, i]):
            continue
        motion = _log6_norm(poses[k][i], poses[k + 1][i])
        if motion > p.motion_tolerance and not _on_platform(platform, poses[k][i], poses[k + 1][i], k,
                                                             p.motion_tolerance):
            problems.append(f"placed objects do not move: waypoints {k}-{k + 1}: placed object {oid} moves "
                            f"(|log6| {motion:.2e} > {p.motion_tolerance:g})")


def _segment_placements(object_ids: list[str], poses: list[list[pin.SE3]], platform: _PlatformPoses | None,
                        k: int, held: str | None, tol: float) -> dict[str, Placement]:
    """Where each object is attached through the segment k -> k+1 (world, or the moving platform)."""
    placements = {}
    for i, oid in enumerate(object_ids):
        a, b = poses[k][i], poses[k + 1][i]
        if oid != held and _on_platform(platform, a, b, k, tol) and not np.allclose(a.homogeneous, b.homogeneous):
            # Rides on the moving platform through this segment.
            placements[oid] = Placement(ROBOT_PLATFORM, platform[k].inverse() * a)
        else:
            placements[oid] = Placement("", a)
    return placements


def _on_platform(platform: _PlatformPoses | None, a: pin.SE3, b: pin.SE3, k: int, tol: float) -> bool:
    """A resting object on the mobile robot's platform moves with it: unmoved relative to the platform
    between waypoints k and k+1."""
    if platform is None:
        return False
    return _log6_norm(platform[k].inverse() * a, platform[k + 1].inverse() * b) <= tol
