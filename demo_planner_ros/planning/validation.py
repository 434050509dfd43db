"""An independent re-check of a saved path (`demo-planner validate FILE`).

It trusts nothing the planner computed but the waypoints: it rebuilds the scene from the task file,
then checks at a fine resolution that nothing collides, the held object stays rigid in the gripper on
one of its handles, resting objects do not move, the robot starts and ends at its start configuration
and the objects start and end at the task's first and last placements.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from demo_planner_ros.geometry import pose_distance, se3_from_xyzquat
from demo_planner_ros.planning.path import ManipulationPath
from demo_planner_ros.scene.collision import interpolate
from demo_planner_ros.scene.scene import Grasp, Scene
from demo_planner_ros.scene.task import ROBOT_PLATFORM, Placement, load_task


@dataclass
class ValidationParams:
    resolution: float = 0.005          # rad per joint between checked configurations
    max_waypoint_step: float = 0.05    # rad per joint between saved waypoints
    q_tolerance: float = 1e-4          # start/goal robot configuration (benchmark's rule)
    rigid_tolerance: float = 1e-3      # |log6| of held object vs gripper handle, resting motion
    # Start/goal objects vs the task's placements: a demonstration's placements are estimates.
    placement_translation_tolerance: float = 0.02
    placement_rotation_tolerance: float = 0.1


@dataclass
class ValidationReport:
    problems: list[str] = field(default_factory=list)
    checked_configurations: int = 0

    @property
    def valid(self) -> bool:
        return not self.problems


def _state_parts(label: str, held: str | None) -> tuple[str | None, str | None]:
    """(held object, handle) from a state label `grasp_j:object/handle`."""
    if held is None or ":" not in label:
        return None, None
    object_id, _, handle = label.split(":", 1)[1].partition("/")
    return object_id, handle


def validate_path(path: ManipulationPath, params: ValidationParams | None = None,
                  task_path: str | None = None, max_problems: int = 50) -> ValidationReport:
    p = params or ValidationParams()
    report = ValidationReport()
    problems = report.problems
    task = load_task(task_path or path.task)
    scene = Scene(task, path.robot, path.robot_pose_id)
    model = scene.robot.model
    names = [model.names[j] for j in range(1, model.njoints)]
    if names != list(path.joint_names):
        problems.append(f"joint names {path.joint_names} differ from robot {path.robot}'s {names}")
        return report
    if list(path.object_ids) != scene.object_ids:
        problems.append(f"objects {path.object_ids} differ from task {task.name}'s {scene.object_ids}")
        return report
    base = se3_from_xyzquat(list(path.robot_base_pose["xyz"]) + list(path.robot_base_pose["quat_xyzw"]))
    if sum(pose_distance(base, scene.robot.base_pose)) > 1e-6:
        problems.append(f"robot base pose differs from pose {path.robot_pose_id} of task {task.name}")
    if len(path.waypoints) < 2:
        problems.append("path has fewer than 2 waypoints")
        return report

    q = path.configurations()
    objects = [np.asarray(w["objects"], dtype=float) for w in path.waypoints]
    q_start = scene.start_configuration()
    for where, k in (("start", 0), ("end", len(q) - 1)):
        if np.linalg.norm(q[k] - q_start) > p.q_tolerance:
            problems.append(f"robot {where} configuration is not the start configuration "
                            f"(distance {np.linalg.norm(q[k] - q_start):.2e})")
    first, last = task.stages()[0], task.stages()[-1]
    for where, k, stage in (("start", 0, first), ("goal", len(q) - 1, last)):
        for i, oid in enumerate(scene.object_ids):
            dt, dr = pose_distance(se3_from_xyzquat(objects[k][i]), scene.object_pose(stage[oid], q[k]))
            if dt > p.placement_translation_tolerance or dr > p.placement_rotation_tolerance:
                problems.append(f"object {oid} at the {where} is {dt * 100:.1f} cm / {np.rad2deg(dr):.1f} deg "
                                f"from the task's {where} placement")
    if np.any(q < scene.robot.lower - 1e-9) or np.any(q > scene.robot.upper + 1e-9):
        bad = int(np.flatnonzero(np.any((q < scene.robot.lower - 1e-9) | (q > scene.robot.upper + 1e-9), axis=1))[0])
        problems.append(f"waypoint {bad}: joint limits exceeded")

    checkers: dict[tuple, object] = {}
    for k in range(len(q) - 1):
        if len(problems) >= max_problems:
            problems.append("... (more problems not listed)")
            break
        w0, w1 = path.waypoints[k], path.waypoints[k + 1]
        held0, handle0 = _state_parts(w0["state"], w0["held"])
        held1, handle1 = _state_parts(w1["state"], w1["held"])
        if w0["state"] != w1["state"]:
            if np.max(np.abs(q[k + 1] - q[k])) > 1e-9:
                problems.append(f"waypoints {k}-{k + 1}: the robot moves during a grasp/release")
            continue
        step = float(np.max(np.abs(q[k + 1] - q[k])))
        if step > p.max_waypoint_step + 1e-9:
            problems.append(f"waypoints {k}-{k + 1}: joints move {step:.3f} rad (> {p.max_waypoint_step})")
        # Held object rigid on its handle; resting objects unmoved.
        grasp = None
        if held0 is not None:
            try:
                handle = scene.object_types[held0].handle(handle0)
            except KeyError as exc:
                problems.append(f"waypoint {k}: {exc.args[0]}")
                continue
            grasp = Grasp(held0, handle)
            for kk in (k, k + 1):
                i = scene.object_ids.index(held0)
                expected = scene.held_object_pose(q[kk], handle)
                error = pin.log6(expected.inverse() * se3_from_xyzquat(objects[kk][i])).vector
                if np.linalg.norm(error) > p.rigid_tolerance:
                    problems.append(f"waypoint {kk}: held object {held0} is not rigidly on handle {handle0} "
                                    f"(error {np.linalg.norm(error):.2e})")
        for i, oid in enumerate(scene.object_ids):
            if oid == held0:
                continue
            a, b = se3_from_xyzquat(objects[k][i]), se3_from_xyzquat(objects[k + 1][i])
            if np.linalg.norm(pin.log6(a.inverse() * b).vector) > p.rigid_tolerance and not _on_platform(
                    scene, a, b, q[k], q[k + 1], p.rigid_tolerance):
                problems.append(f"waypoints {k}-{k + 1}: resting object {oid} moves")
        placements = {}
        for i, oid in enumerate(scene.object_ids):
            a, b = se3_from_xyzquat(objects[k][i]), se3_from_xyzquat(objects[k + 1][i])
            if oid != held0 and scene.robot.spec.platform_link is not None and _on_platform(
                    scene, a, b, q[k], q[k + 1], p.rigid_tolerance) and not np.allclose(a.homogeneous, b.homogeneous):
                # Rides on the moving platform through this segment.
                placements[oid] = Placement(ROBOT_PLATFORM, scene.platform_pose(q[k]).inverse() * a)
            else:
                placements[oid] = Placement("", a)
        # Same state and poses, but objects riding on a moving base need another model than parked ones.
        key = (w0["state"], tuple(np.round(np.concatenate(objects[k]), 6)),
               tuple(pl.support for pl in placements.values()))
        checker = checkers.get(key)
        if checker is None:
            checker = scene.checker_for(placements, grasp, exempt_supports=False)
            checkers[key] = checker
        samples = interpolate(q[k], q[k + 1], p.resolution)
        report.checked_configurations += len(samples)
        bad = checker.first_invalid_index(samples)
        if bad is not None:
            pairs = checker.collisions(samples[bad])
            problems.append(f"waypoints {k}-{k + 1}: collision " +
                            ", ".join(f"{x} - {y}" for x, y in pairs[:3]))
    return report


def _on_platform(scene: Scene, a: pin.SE3, b: pin.SE3, q0: np.ndarray, q1: np.ndarray, tol: float) -> bool:
    """A resting object on the mobile robot's platform moves with it: unmoved relative to the platform."""
    if scene.robot.spec.platform_link is None:
        return False
    ra = scene.platform_pose(q0).inverse() * a
    rb = scene.platform_pose(q1).inverse() * b
    return float(np.linalg.norm(pin.log6(ra.inverse() * rb).vector)) <= tol
