"""Plain data of a scene: collision shapes, handles, contact surfaces, object and furniture pieces.

Everything here is immutable and ROS-free. Poses are `pinocchio.SE3`; a `placement` is always the
pose of the thing in its owner's frame (object frame, furniture frame, robot link frame).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

SHAPE_KINDS = ("box", "cylinder", "sphere", "capsule", "elliptic_prism", "convex")


@dataclass(frozen=True)
class Shape:
    """A collision primitive.

    size: box (sx, sy, sz) full lengths; cylinder and capsule (radius, length) along local z;
    sphere (radius,); elliptic_prism (semi-axis x, semi-axis y, length along z), e.g. a bottle;
    convex: size (), `model` names a polyhedron of `scene.object_models` (`convex_model`), e.g. the
    hull of a YCB-V mesh.
    """

    name: str
    kind: str
    size: tuple[float, ...]
    placement: pin.SE3 = field(default_factory=pin.SE3.Identity)
    model: str = ""

    def __post_init__(self) -> None:
        if self.kind not in SHAPE_KINDS:
            raise ValueError(f"shape {self.name}: unknown kind {self.kind!r} (one of {SHAPE_KINDS})")
        if (self.kind == "convex") != bool(self.model):
            raise ValueError(f"shape {self.name}: a convex shape needs a model file, other kinds none")

    def placed(self, pose: pin.SE3) -> Shape:
        """The same shape with `pose` applied on the left of its placement (owner frame -> world)."""
        return replace(self, placement=pose * self.placement)


@dataclass(frozen=True)
class Handle:
    """Where a gripper may hold an object.

    `placement` is in the object frame. Grasped means the gripper frame coincides with it; its x axis
    is the approach direction (pointing from the gripper into the object), its z axis the finger
    closing axis. `clearance` is the approach distance and the object's width between the fingers.
    """

    name: str
    placement: pin.SE3
    clearance: float


@dataclass(frozen=True)
class ContactSurface:
    """Planar polygons that can support (furniture) or rest on (object faces) something.

    Each polygon is a (k, 3) array in the owner's frame, vertices counter-clockwise seen from
    outside, so the normal (right-hand rule) points out of the owner.
    """

    name: str
    polygons: tuple[np.ndarray, ...]

    def in_frame(self, pose: pin.SE3) -> ContactSurface:
        """The same surface with vertices expressed through `pose` (owner frame -> world)."""
        return ContactSurface(
            self.name, tuple((pose.rotation @ p.T).T + pose.translation for p in self.polygons)
        )


@dataclass(frozen=True)
class ObjectType:
    """A kind of movable object (YCB-V item or parametric cuboid), in its own frame."""

    type_id: str
    shapes: tuple[Shape, ...]
    handles: tuple[Handle, ...]
    contact: ContactSurface
    half_extents: tuple[float, float, float]

    def handle(self, name: str) -> Handle:
        for h in self.handles:
            if h.name == name:
                return h
        raise KeyError(f"object type {self.type_id} has no handle {name!r} "
                       f"(it has {', '.join(h.name for h in self.handles)})")


@dataclass(frozen=True)
class Passage:
    """The one opening of a slab |x| <= half_extents[0] (in `frame`, world) that carried objects
    cannot cross elsewhere (the tunnel's blocking walls): |y| <= half_extents[1], |z| <=
    half_extents[2]. An object crosses it along the frame's x axis."""

    frame: pin.SE3
    half_extents: tuple[float, float, float]

    def contains(self, point: np.ndarray) -> bool:
        local = self.frame.actInv(np.asarray(point, dtype=float))
        return bool(np.all(np.abs(local) <= np.asarray(self.half_extents)))


@dataclass(frozen=True)
class FurniturePiece:
    """A fixed piece of the world: shapes and support surfaces, both in the world frame.

    `robot_ignored` lists names of shapes the robot never collides with (the tunnel's invisible
    blocking walls, which only stop carried objects); `passage`, the opening they leave.
    """

    name: str
    kind: str
    pose: pin.SE3
    shapes: tuple[Shape, ...]
    surfaces: tuple[ContactSurface, ...]
    robot_ignored: frozenset[str] = frozenset()
    passage: Passage | None = None
