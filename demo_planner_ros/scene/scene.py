"""A task made concrete for one robot at one base pose: kinematics, bodies, states' collision checkers.

The constraint-graph vocabulary starts here: a *placement stage* is the set of resting poses of every
object between two picks; a *grasp state* is a stage with one object held through one handle. The
`Scene` builds (and caches) the `StateValidityChecker` of any such state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from demo_planner_ros.scene.collision import Attachment, BodyGeometry, StateValidityChecker
from demo_planner_ros.scene.furniture import make_furniture, robot_base_box
from demo_planner_ros.scene.objects import object_type, usable_handles
from demo_planner_ros.scene.placement import unsupported_placements
from demo_planner_ros.scene.robots import Robot, load_robot
from demo_planner_ros.scene.task import ROBOT_PLATFORM, Placement, Task, TaskError
from demo_planner_ros.scene.types import ContactSurface, FurniturePiece, Handle, ObjectType

# Robots whose link meshes are not convex: their checks use the hulls, and with
# `Scene.use_meshes` the meshes decide where a hull collides (StateValidityChecker's
# exact_robot_collision). The UR5's upper arm hull reaches over the shelf top where its mesh does
# not: gtamp_shelf_2 pose 0's only start grasp of the standing mustard bottle (handleXmy) collides
# by the hulls at all 36 IK solutions found, and is free by the meshes. Random configurations
# there: 26 us a check by the hulls, 82 us with the meshes deciding; gtamp_shelf_1 UR5 poses 1-2,
# seeds 1-2: planning 1.4-1.8x as long with them, so the planner asks for them only where the
# hulls leave a pick without a grasp.
EXACT_MESH_ROBOTS = ("ur5",)


@dataclass(frozen=True)
class Grasp:
    """Object `object_id` held through `handle`."""

    object_id: str
    handle: Handle


class Scene:
    """Robot + furniture + objects of a task, for one robot and one stored base pose."""

    def __init__(self, task: Task, robot_name: str | None = None, robot_pose_id: int = 0):
        self.task = task
        robot_name = robot_name or task.default_robot
        poses = task.base_poses(robot_name)
        if not 0 <= robot_pose_id < len(poses):
            raise TaskError(f"task {task.name}: robot pose id {robot_pose_id} out of range "
                            f"(robot {robot_name} has {len(poses)} poses: 0..{len(poses) - 1})")
        self.robot_pose_id = robot_pose_id
        self.robot: Robot = load_robot(robot_name, poses[robot_pose_id])
        self._exact_collision: pin.GeometryModel | None = None
        if robot_name in task.robot_start_q:
            self._start_q = self.robot.space.normalize(np.array(task.robot_start_q[robot_name], dtype=float))
        else:
            self._start_q = self.robot.start_configuration(fingers_open=True)

        self.furniture: list[FurniturePiece] = []
        for spec in task.furniture:
            try:
                self.furniture.append(make_furniture(spec.type, spec.id, spec.pose, spec.params))
            except ValueError as exc:
                raise TaskError(f"furniture {spec.id}: {exc}") from None
        surfaces = [s for piece in self.furniture for s in piece.surfaces]
        if not self.robot.spec.mobile and self.robot.spec.footprint_size is not None:
            box = robot_base_box(self.robot.base_pose, self.robot.spec.footprint_size,
                                 self.robot.spec.footprint_offset, surfaces)
            if box is not None:
                self.furniture.append(box)

        self.object_types: dict[str, ObjectType] = {}
        for spec in task.objects:
            try:
                self.object_types[spec.id] = object_type(spec.type)
            except ValueError as exc:
                raise TaskError(f"object {spec.id}: {exc}") from None
        # Refused at load, as `synth` refuses it: a placement off its support fails every plan later.
        supports = {piece.name: list(piece.surfaces) for piece in self.furniture}
        if self.robot.spec.platform_surface is not None:
            supports[ROBOT_PLATFORM] = [self.robot.spec.platform_surface]
        problems = unsupported_placements(task, supports, self.object_types)
        if problems:
            raise TaskError(f"task {task.name}: " + "; ".join(problems))
        self.stages: list[dict[str, Placement]] = task.stages()
        self._checkers: dict[tuple, StateValidityChecker] = {}
        self._furniture_bodies = [BodyGeometry(p.name, p.shapes, p.robot_ignored) for p in self.furniture]
        self._object_bodies = {oid: BodyGeometry(oid, t.shapes) for oid, t in self.object_types.items()}
        self._data = self.robot.model.createData()
        platform = self.robot.spec.platform_link
        self._platform_frame = self.robot.model.getFrameId(platform) if platform else None
        # q indices of the mobile base (the joints that carry the platform), empty for fixed robots.
        self.base_q_indices = np.zeros(0, dtype=int)
        if self._platform_frame is not None:
            joint = self.robot.model.frames[self._platform_frame].parentJoint
            self.base_q_indices = np.array([self.robot.model.idx_qs[j] for j in range(1, joint + 1)], dtype=int)
        gripper_frame = self.robot.model.frames[self.robot.gripper_frame_id]
        self._gripper_joint = gripper_frame.parentJoint
        self._joint_M_gripper = gripper_frame.placement

    # ----------------------------------------------------------------------------------- queries
    @property
    def object_ids(self) -> list[str]:
        return self.task.object_ids

    @property
    def num_stages(self) -> int:
        return len(self.stages)

    def start_configuration(self) -> np.ndarray:
        """Robot start (and goal) configuration, fingers open."""
        return self._start_q.copy()

    def support_surfaces(self, q: np.ndarray | None = None) -> dict[str, list[ContactSurface]]:
        """World-frame support surfaces by support id (furniture ids; `robot_platform` at q)."""
        out = {p.name: list(p.surfaces) for p in self.furniture if p.surfaces}
        if self.robot.spec.platform_surface is not None:
            frame = self.platform_pose(q if q is not None else self._start_q)
            out[ROBOT_PLATFORM] = [self.robot.spec.platform_surface.in_frame(frame)]
        return out

    def platform_pose(self, q: np.ndarray) -> pin.SE3:
        if self._platform_frame is None:
            raise TaskError(f"robot {self.robot.spec.name} has no platform to carry objects")
        pin.forwardKinematics(self.robot.model, self._data, q)
        return pin.updateFramePlacement(self.robot.model, self._data, self._platform_frame).copy()

    def gripper_pose(self, q: np.ndarray) -> pin.SE3:
        pin.forwardKinematics(self.robot.model, self._data, q)
        return pin.updateFramePlacement(self.robot.model, self._data, self.robot.gripper_frame_id).copy()

    def object_pose(self, placement: Placement, q: np.ndarray | None = None) -> pin.SE3:
        """World pose of an object resting at `placement` (platform placements move with the base)."""
        if placement.on_robot:
            return self.platform_pose(q if q is not None else self._start_q) * placement.pose
        return placement.pose

    def handles(self, object_id: str) -> tuple[Handle, ...]:
        return tuple(usable_handles(self.object_types[object_id], self.robot.spec.gripper_clearance))

    def held_object_pose(self, q: np.ndarray, handle: Handle) -> pin.SE3:
        """World pose of an object held through `handle` with the robot at q."""
        return self.gripper_pose(q) * handle.placement.inverse()

    def object_poses(self, stage_index: int, q: np.ndarray, grasp: Grasp | None = None) -> dict[str, pin.SE3]:
        """Every object's world pose in a stage (held object from the gripper when grasp is given)."""
        out = {oid: self.object_pose(p, q) for oid, p in self.stages[stage_index].items()}
        if grasp is not None:
            out[grasp.object_id] = self.held_object_pose(q, grasp.handle)
        return out

    def use_meshes(self) -> bool:
        """From now on, the robot's meshes decide where the hull of a non-convex link collides
        (EXACT_MESH_ROBOTS; the checkers are rebuilt). False when that changes nothing."""
        if self._exact_collision is not None or self.robot.spec.name not in EXACT_MESH_ROBOTS:
            return False
        exact = load_robot(self.robot.spec.name, self.robot.base_pose, exact_meshes=True)
        self._exact_collision = exact.collision_model
        self._checkers.clear()
        return True

    def set_stages(self, stages: list[dict[str, Placement]]) -> None:
        """Replace the task's placement stages (e.g. by those a demonstration's segmentation found)."""
        for k, stage in enumerate(stages):
            if set(stage) != set(self.object_ids):
                raise TaskError(f"stage {k}: objects {sorted(stage)} differ from the task's {self.object_ids}")
        self.stages = [dict(s) for s in stages]
        self._checkers.clear()

    # ---------------------------------------------------------------------------------- checkers
    def _attachment(self, placement: Placement) -> Attachment:
        if placement.on_robot:
            frame = self.robot.model.frames[self._platform_frame]
            return Attachment(frame.parentJoint, frame.placement * placement.pose)
        return Attachment(0, placement.pose)

    def grasp_attachment(self, handle: Handle) -> Attachment:
        return Attachment(self._gripper_joint, self._joint_M_gripper * handle.placement.inverse())

    def checker(self, stage_index: int, grasp: Grasp | None = None) -> StateValidityChecker:
        """Validity checker of placement stage `stage_index`, or of the grasp state where `grasp`'s
        object is held and the others rest as in that stage (cached per state)."""
        key = (stage_index, grasp.object_id if grasp else None, grasp.handle.name if grasp else None)
        checker = self._checkers.get(key)
        if checker is None:
            checker = self.checker_for(self.stages[stage_index], grasp)
            self._checkers[key] = checker
        return checker

    def state_checkers(self) -> list[StateValidityChecker]:
        """The checkers built so far (their `seconds` and `checks` feed the planner's profile)."""
        return list(self._checkers.values())

    def checker_for(self, placements: dict[str, Placement], grasp: Grasp | None = None) -> StateValidityChecker:
        """Validity checker for objects resting at `placements` (one possibly held instead).

        The planner and `validate` check the same pairs: nothing is exempt (see StateValidityChecker)."""
        objects = {}
        for oid, placement in placements.items():
            if grasp is not None and oid == grasp.object_id:
                objects[oid] = (self._object_bodies[oid], self.grasp_attachment(grasp.handle))
            else:
                objects[oid] = (self._object_bodies[oid], self._attachment(placement))
        return StateValidityChecker(
            self.robot.model, self.robot.collision_model, self.robot.base_geometry_ids,
            self._furniture_bodies, objects, self.robot.space, self._exact_collision)
