"""Collision checking for one constraint-graph state (OMPL's state validity checker + motion validator).

In a given state every object is rigidly attached somewhere: to the world (resting on furniture), to
the gripper (held) or to the mobile robot's platform (resting on the tray). A `StateValidityChecker`
is built once per state with one Pinocchio `GeometryModel` holding the robot, the furniture and the
objects at those attachments, and only the pairs that can change with the robot joints. Pairs between
two world-fixed bodies are constant in the state, so they are checked once at construction
(`static_collisions`).
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from demo_planner_ros.scene.joint_space import BOUNDED, JointSpace
from demo_planner_ros.scene.object_models import convex_model
from demo_planner_ros.scene.types import Shape


def coal_geometry(shape: Shape) -> coal.CollisionGeometry:
    if shape.kind == "box":
        return coal.Box(*shape.size)
    if shape.kind == "cylinder":
        return coal.Cylinder(shape.size[0], shape.size[1])
    if shape.kind == "capsule":
        return coal.Capsule(shape.size[0], shape.size[1])
    if shape.kind == "sphere":
        return coal.Sphere(shape.size[0])
    if shape.kind == "elliptic_prism":
        return _elliptic_prism(*shape.size)
    if shape.kind == "convex":
        return _convex(shape.model)
    raise ValueError(f"shape {shape.name}: unsupported kind {shape.kind}")


@functools.cache
def _convex(model: str) -> coal.ConvexBase:
    """The shipped polyhedron as a coal convex, built once and shared (collision queries only read
    it); rebuilding the hull with qhull gives coal the vertex neighbours its GJK support search walks."""
    points = coal.StdVec_Vec3s()
    for p in convex_model(model).vertices:
        points.append(np.array(p, dtype=float))
    return coal.Convex.convexHull(points, False, "")


def _elliptic_prism(a: float, b: float, length: float, sides: int = 24) -> coal.ConvexBase:
    """Convex prism of a `sides`-gon inscribed in the ellipse (a, b), centred, axis z."""
    t = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
    points = coal.StdVec_Vec3s()
    for z in (-length / 2, length / 2):
        for x, y in zip(a * np.cos(t), b * np.sin(t)):
            points.append(np.array([x, y, z]))
    return coal.Convex.convexHull(points, False, "")


@dataclass(frozen=True)
class Attachment:
    """Where an object is fixed in a state: `placement` of the object frame in joint `joint_id`'s frame
    (joint 0 = the world, then placement is the object's world pose)."""

    joint_id: int
    placement: pin.SE3

    @property
    def static(self) -> bool:
        return self.joint_id == 0


@dataclass(frozen=True)
class BodyGeometry:
    """Shapes of one scene body (furniture piece or object) to put into a collision model."""

    name: str
    shapes: tuple[Shape, ...]
    robot_ignored: frozenset[str] = frozenset()


class StateValidityChecker:
    """Collision checks for configurations of the robot in one state.

    robot_model / robot_collision: the robot (`scene.robots.Robot`) kinematics and its collision model
    with self-collision pairs. furniture: fixed bodies. objects: id -> (geometry, attachment).
    space: the robot's joint space, along which segments are sampled (continuous joints wrap).

    Nothing is exempt, as in the benchmark's checker (facts 7.1): a held object is checked against
    the hand and the fingers (they stay open around it), a resting object against its support
    (placements float 1 mm above it, placement.DEFAULT_GAP). Only the fixed robot base is not checked
    against furniture, and robot self-pairs follow the SRDF.
    """

    def __init__(self, robot_model: pin.Model, robot_collision: pin.GeometryModel,
                 base_geometry_ids: tuple[int, ...],
                 furniture: list[BodyGeometry], objects: dict[str, tuple[BodyGeometry, Attachment]],
                 space: JointSpace = BOUNDED, exact_robot_collision: pin.GeometryModel | None = None):
        """exact_robot_collision: the robot's exact meshes where `robot_collision` has convex hulls
        of non-convex ones. A configuration the hulls find in collision is then decided by the
        meshes (the benchmark's models); one they find free is free (a hull contains its mesh)."""
        self.model = robot_model
        self.space = space
        gm = pin.GeometryModel()
        for g in robot_collision.geometryObjects:
            gm.addGeometryObject(pin.GeometryObject(g))
        robot_ids = list(range(robot_collision.ngeoms))
        pairs: set[tuple[int, int]] = {(p.first, p.second) for p in robot_collision.collisionPairs}
        moving_robot = [i for i in robot_ids if i not in base_geometry_ids]
        self.body_of: dict[int, str] = {i: "robot" for i in robot_ids}

        furniture_ids: dict[str, list[int]] = {}
        robot_ignored_ids: set[int] = set()
        for body in furniture:
            ids = []
            for shape in body.shapes:
                gid = gm.addGeometryObject(pin.GeometryObject(
                    f"{body.name}/{shape.name}", 0, shape.placement, coal_geometry(shape)))
                ids.append(gid)
                self.body_of[gid] = body.name
                if shape.name in body.robot_ignored:
                    robot_ignored_ids.add(gid)
            furniture_ids[body.name] = ids

        object_ids: dict[str, list[int]] = {}
        for name, (body, attachment) in objects.items():
            ids = []
            for shape in body.shapes:
                gid = gm.addGeometryObject(pin.GeometryObject(
                    f"{name}/{shape.name}", attachment.joint_id, attachment.placement * shape.placement,
                    coal_geometry(shape)))
                ids.append(gid)
                self.body_of[gid] = name
            object_ids[name] = ids

        static_pairs: list[tuple[int, int]] = []

        def add(a: int, b: int, static: bool) -> None:
            (static_pairs.append((a, b)) if static else pairs.add((min(a, b), max(a, b))))

        for fids in furniture_ids.values():
            for f in fids:
                if f in robot_ignored_ids:
                    continue
                for r in moving_robot:
                    add(r, f, False)
        for name, oids in object_ids.items():
            attachment = objects[name][1]
            for o in oids:
                for r in robot_ids:
                    if attachment.static and r in base_geometry_ids:
                        static_pairs.append((r, o))
                        continue
                    add(r, o, False)
                for fids in furniture_ids.values():
                    for f in fids:
                        add(o, f, attachment.static)
            for other, other_ids in object_ids.items():
                if other <= name:
                    continue
                both_static = attachment.static and objects[other][1].static
                for o in oids:
                    for p in other_ids:
                        add(o, p, both_static)

        for a, b in sorted(pairs):
            gm.addCollisionPair(pin.CollisionPair(a, b))
        self.geometry_model = gm
        self.data = robot_model.createData()
        self.geometry_data = gm.createData()
        self._manager = None       # the broad phase and its geometry data, made at the first check
        self._manager_data = None
        # Time spent and configurations checked, for the planner's profile.
        self.seconds = 0.0
        self.checks = 0
        self.static_collisions = self._check_static(static_pairs)
        self.exact = None
        if exact_robot_collision is not None:
            self.exact = StateValidityChecker(robot_model, exact_robot_collision, base_geometry_ids, furniture, objects)
            self.static_collisions = self.exact.static_collisions

    def _check_static(self, static_pairs: list[tuple[int, int]]) -> list[tuple[str, str]]:
        """World-fixed pairs in collision (constant over the state: one check)."""
        found = []
        names = [g.name for g in self.geometry_model.geometryObjects]
        pin.updateGeometryPlacements(self.model, self.data, self.geometry_model, self.geometry_data,
                                     pin.neutral(self.model))
        for a, b in static_pairs:
            ga, gb = self.geometry_model.geometryObjects[a], self.geometry_model.geometryObjects[b]
            req, res = coal.CollisionRequest(), coal.CollisionResult()
            if coal.collide(ga.geometry, self.geometry_data.oMg[a], gb.geometry, self.geometry_data.oMg[b],
                            req, res):
                found.append((names[a], names[b]))
        return found

    @property
    def state_feasible(self) -> bool:
        return not self.static_collisions

    @property
    def num_pairs(self) -> int:
        return len(self.geometry_model.collisionPairs)

    def is_valid(self, q: np.ndarray) -> bool:
        return self.first_invalid_index(q[None]) is None

    def collisions(self, q: np.ndarray) -> list[tuple[str, str]]:
        """Every colliding pair at q, by geometry name (for error messages and `validate`)."""
        if self.exact is not None:
            return self.exact.collisions(q)
        pin.computeCollisions(self.model, self.data, self.geometry_model, self.geometry_data, q, False)
        names = [g.name for g in self.geometry_model.geometryObjects]
        out = list(self.static_collisions)
        for k, res in enumerate(self.geometry_data.collisionResults):
            if res.isCollision():
                p = self.geometry_model.collisionPairs[k]
                out.append((names[p.first], names[p.second]))
        return out

    def _broad_phase(self) -> pin.BroadPhaseManager_NaiveCollisionManager:
        """coal's naive broad phase over this state's geometry (each pair's bounding boxes compared,
        no tree to refit after every motion), on its own geometry data. One configuration a call,
        it takes 0.5-0.96x the time of the AABB-tree pool's batched call on search-like segments,
        with the same answers (Panda, UR5, iiwa, kmr_iiwa; shelf_3, gtamp_shelf_1, tunnel, waiter;
        `demo-planner bench-collision --task T --robots R` prints the ratio as "seg t")."""
        if self._manager is None:
            self._manager_data = self.geometry_model.createData()
            self._manager = pin.BroadPhaseManager_NaiveCollisionManager(
                self.model, self.geometry_model, self._manager_data)
        return self._manager

    def segment_valid(self, q0: np.ndarray, q1: np.ndarray, resolution: float) -> bool:
        """Straight joint-space segment valid at `resolution` (rad or m per joint); end points included,
        checked in order up to the first collision."""
        if self.static_collisions:
            return False
        return self.first_invalid_index(self.space.interpolate(q0, q1, resolution)) is None

    def first_invalid_index(self, samples: np.ndarray) -> int | None:
        """Index of the first colliding configuration of an ordered (k, nq) array, or None."""
        if self.static_collisions:
            return 0
        manager = self._broad_phase()
        model, data = self.model, self.data
        exact = self.exact
        exact_manager = exact._broad_phase() if exact is not None else None
        started = time.perf_counter()
        try:
            for k, q in enumerate(samples):
                if pin.computeCollisions(model, data, manager, q, True) and (
                        exact is None or pin.computeCollisions(model, exact.data, exact_manager, q, True)):
                    self.checks += k + 1
                    return k
            self.checks += len(samples)
            return None
        finally:
            self.seconds += time.perf_counter() - started
