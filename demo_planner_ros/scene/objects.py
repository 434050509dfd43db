"""Movable objects of the guided_tamp_benchmark as plain data.

Object types (facts sheet section 5): the YCB-V items 02, 03, 05, 12 and parametric `CUBOID_x_y_z`.
Collision geometry: for the YCB-V items one convex shape, the convex hull of the benchmark's own
mesh (`scene/object_models/ycbv_NN.obj`, derived from data/gtamp/ycbv/meshes by
tools/derive_object_models.py, BSD 3-Clause). The benchmark collides the non-convex mesh itself;
the hull contains it (no mesh vertex outside), its surface lies a median 0.3-1.4 mm and at most
9 mm off the mesh (where the mesh is concave: the bottles' necks and handles), and it leaves every
handle free that the mesh leaves free (the tool's table). Cuboids are
their exact box. Handles and contact polygons are the benchmark's, with SRDF quaternions read
scalar first (qw qx qy qz) and re-normalized.

How an object rests on a support (the benchmark's placement test, rest poses, snapping) is
scene/placement.py.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from functools import cache

import numpy as np
import pinocchio as pin

from demo_planner_ros.geometry import plane_basis
from demo_planner_ros.scene.object_models import convex_model
from demo_planner_ros.scene.types import ContactSurface, Handle, ObjectType, Shape

GRIPPER_CLEARANCE = 0.08          # panda gripper SRDF clearance; a handle needs clearance <= this
CUBOID_HANDLE_INSET = 0.03
# Gap per finger while holding. A Franka finger's inner face sits 0.13 mm inside its joint value,
# so fingers at exactly half the width touched the cracker box (handleZmx, 0.06 mm into its hull and
# 0.01 mm into the mesh); with 1 mm the hand clears hull and mesh by >= 0.94 mm on every usable
# handle of 02, 03, 05 and 12 (gripper frame on the handle, Panda hand).
HOLD_MARGIN = 0.001

# --------------------------------------------------------------------------------- object data
# Corner sign pattern of the benchmark's 8-point contacts and its face index lists (facts 5.1).
_CORNER_SIGNS = np.array([(1, 1, 1), (1, 1, -1), (1, -1, -1), (1, -1, 1),
                          (-1, 1, 1), (-1, 1, -1), (-1, -1, -1), (-1, -1, 1)], dtype=float)
_BOX_FACES = ((3, 2, 1, 0), (4, 5, 6, 7), (1, 2, 6, 5), (4, 7, 3, 0), (0, 1, 5, 4), (7, 6, 2, 3))

_S = math.sqrt(0.5)
_A = math.cos(math.pi / 8) * _S   # 0.65328148
_B = math.sin(math.pi / 8) * _S   # 0.27059805
_C8 = math.cos(math.pi / 8)       # 0.92388
_S8 = math.sin(math.pi / 8)       # 0.38268

# x-closing handle quaternions (qw qx qy qz), shared by the cracker box and cuboids.
_X_CLOSING_QUATS = {
    "Zpx": (_S, 0, _S, 0), "Zmx": (_S, 0, -_S, 0), "Ypx": (0.5, 0.5, -0.5, -0.5),
    "Ymx": (0.5, -0.5, -0.5, 0.5), "ZpxSm": (_A, _B, _A, _B), "ZpxSp": (_A, -_B, _A, -_B),
    "ZmxSm": (_A, -_B, -_A, _B), "ZmxSp": (_A, _B, -_A, -_B),
}
_Y_CLOSING_QUATS = {
    "Zpy": (0.5, -0.5, 0.5, 0.5), "Zmy": (0.5, 0.5, -0.5, 0.5), "Xmy": (_S, -_S, 0, 0),
    "Xpy": (0, 0, -_S, _S), "ZpySm": (_A, -_A, _B, _B), "ZpySp": (_B, -_B, _A, _A),
    "ZmySm": (_A, _A, -_B, _B), "ZmySp": (_B, _B, -_A, _A),
}
_Z_CLOSING_QUATS = {
    "Ypz": (_S, 0, 0, -_S), "Ymz": (0, _S, _S, 0), "Xmz": (0, 1, 0, 0), "Xpz": (0, 0, 1, 0),
    "YpzSm": (0, _C8, -_S8, 0), "YpzSp": (0, _S8, -_C8, 0), "YmzSm": (0, _C8, _S8, 0),
    "YmzSp": (0, _S8, _C8, 0),
}

# (name, xyz, qw qx qy qz, clearance) per YCB-V object, from the benchmark SRDFs.
_YCBV_HANDLES: dict[str, tuple[tuple[str, tuple, tuple, float], ...]] = {
    "02": tuple(
        (f"handle{k}", xyz, _X_CLOSING_QUATS[k], 0.075) for k, xyz in (
            ("Zpx", (0, 0, 0.06)), ("Zmx", (0, 0, -0.07)), ("Ypx", (0, 0.03, 0)), ("Ymx", (0, -0.03, 0)),
            ("ZpxSm", (0, -0.05, 0.07)), ("ZpxSp", (0, 0.05, 0.07)), ("ZmxSm", (0, -0.05, -0.07)),
            ("ZmxSp", (0, 0.05, -0.07)))),
    "03": (
        ("handleZpx", (0, 0, 0.05), (0.71920114, 0.01363871, 0.69452447, -0.0141233), 0.05),
        ("handleZmx", (0, 0, -0.05), (0.71920114, 0.01363871, -0.69452447, 0.0141233), 0.05),
        ("handleYpx", (0, 0, 0), (0.5, 0.5, -0.5, -0.5), 0.05),
        ("handleYmx", (0, 0, 0), (0.5, -0.5, -0.5, 0.5), 0.05),
        ("handleZpxSm", (0, -0.01, 0.05), (0.6592359, 0.28782689, 0.6470617, 0.25273478), 0.06),
        ("handleZpxSp", (0, 0.01, 0.05), (0.29158667, 0.65758156, -0.25081292, -0.64780907), 0.06),
        ("handleZmxSm", (0, -0.01, -0.05), (0.66967452, -0.26262584, -0.63625219, 0.27883124), 0.06),
        ("handleZmxSp", (0, 0.01, -0.05), (-0.24630638, 0.64280778, -0.29174007, 0.66409265), 0.06),
    ),
    "05": (
        ("handleZpy", (0.000316, 0.000096, -0.081831), (0.590775, 0.392225, -0.585234, 0.393250), 0.08),
        ("handleZmy", (0.000887, 0.000652, 0.018166), (0.585234, -0.393250, 0.590775, 0.392225), 0.08),
        ("handleXmy", (0.000602, 0.000374, -0.031833), (0.136478, 0.139671, 0.695811, 0.691168), 0.08),
        ("handleXpy", (0.000602, 0.000374, -0.031833), (0.691168, -0.695811, 0.139671, -0.136478), 0.08),
    ),
    "12": (
        ("handleZpy", (0, 0, 0.08), (0.5, -0.5, 0.5, 0.5), 0.075),
        ("handleZmy", (0, 0, -0.08), (0.5, 0.5, -0.5, 0.5), 0.075),
        ("handleXmy", (0, 0, 0), (_S, -_S, 0, 0), 0.06),
        ("handleXpy", (0.03, 0, 0), (0, 0, -_S, _S), 0.06),
    ),
}

_YCBV_HALF_EXTENTS = {
    "02": (0.03587, 0.08199, 0.10674),
    "03": (0.02477, 0.04702, 0.08801),
    "05": (0.04858, 0.03331, 0.0957),
    "12": (0.0512, 0.03386, 0.12532),
}
_SUGAR_CORNERS = np.array([
    (0.021, 0.048, 0.09), (0.028, 0.044, -0.09), (0.024, -0.05, -0.089), (0.017, -0.046, 0.089),
    (-0.026, 0.049, 0.087), (-0.018, 0.046, -0.09), (-0.022, -0.048, -0.09), (-0.029, -0.044, 0.09)])
_MUSTARD_BOTTOM = np.array([(0.043, -0.0052, -0.096), (0.032, -0.029, -0.096),
                            (-0.045, 0.0059, -0.096), (-0.033, 0.030, -0.096)])
_BLEACH_BOTTOM = np.array([(0.048, 0.032, -0.126), (-0.048, 0.032, -0.126),
                           (-0.048, -0.032, -0.126), (0.048, -0.032, -0.126)])

YCBV_ALIASES = {"cracker_box": "YCBV_02", "sugar_box": "YCBV_03", "mustard_bottle": "YCBV_05",
                "bleach_cleanser": "YCBV_12"}
SUPPORTED_OBJECT_IDS = ("YCBV_02", "YCBV_03", "YCBV_05", "YCBV_12", "CUBOID_<lx>_<ly>_<lz>",
                        *YCBV_ALIASES)


# ------------------------------------------------------------------------------ small geometry
def _rotation_wxyz(wxyz: Sequence[float]) -> np.ndarray:
    q = np.asarray(wxyz, dtype=float)
    q = q / np.linalg.norm(q)
    return pin.Quaternion(q[0], q[1], q[2], q[3]).toRotationMatrix()


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _fit_normal(polygon: np.ndarray) -> np.ndarray:
    """Least-squares plane normal (sign arbitrary); robust to slightly non-planar faces."""
    p = np.asarray(polygon, dtype=float)
    return np.linalg.svd(p - p.mean(axis=0))[2][2]


def ordered_outward(polygon: np.ndarray, interior_point: Sequence[float]) -> np.ndarray:
    """The polygon's vertices reordered counter-clockwise seen from outside (away from
    `interior_point`), keeping the first vertex first. Sorting by angle also untangles a vertex list
    that was listed crossed (fine for the convex faces used here)."""
    p = np.asarray(polygon, dtype=float)
    n = _fit_normal(p)
    c = p.mean(axis=0)
    if np.dot(n, c - np.asarray(interior_point, dtype=float)) < 0:
        n = -n
    u, v = plane_basis(n)
    angles = np.arctan2((p - c) @ v, (p - c) @ u)
    order = np.argsort((angles - angles[0]) % (2 * np.pi), kind="stable")
    return p[order]


def _shape_interval(shape: Shape, rotation: np.ndarray, direction: np.ndarray) -> tuple[float, float]:
    """(min, max) of a shape (placed with `rotation`, world) projected on a unit world direction,
    relative to the projection of its frame origin."""
    local = rotation.T @ direction
    if shape.kind == "convex":
        projected = convex_model(shape.model).vertices @ local
        return float(projected.min()), float(projected.max())
    if shape.kind == "box":
        h = float(np.abs(local) @ (np.asarray(shape.size) / 2))
    elif shape.kind == "sphere":
        h = float(shape.size[0])
    elif shape.kind == "elliptic_prism":
        a, b, length = (float(v) for v in shape.size)
        h = math.hypot(a * local[0], b * local[1]) + length / 2 * abs(float(local[2]))
    else:
        axial = abs(float(local[2]))
        radius, length = float(shape.size[0]), float(shape.size[1])
        if shape.kind == "cylinder":
            h = radius * math.sqrt(max(0.0, 1 - axial * axial)) + length / 2 * axial
        else:  # capsule
            h = radius + length / 2 * axial
    return -h, h


def shapes_extent(shapes: Iterable[Shape], pose: pin.SE3, direction: np.ndarray) -> tuple[float, float]:
    """(min, max) of the shapes (object at `pose`) projected on a unit direction."""
    lo, hi = math.inf, -math.inf
    for s in shapes:
        m = pose * s.placement
        c = float(np.dot(m.translation, direction))
        a, b = _shape_interval(s, m.rotation, direction)
        lo, hi = min(lo, c + a), max(hi, c + b)
    return lo, hi


# -------------------------------------------------------------------------------- object types
def _handle(name: str, xyz: Sequence[float], wxyz: Sequence[float], clearance: float) -> Handle:
    return Handle(name, pin.SE3(_rotation_wxyz(wxyz), np.asarray(xyz, dtype=float)), float(clearance))


def _contact(name: str, polygons: Iterable[np.ndarray]) -> ContactSurface:
    # Every object here is centred on its frame origin, the interior reference for "outside".
    return ContactSurface(name, tuple(_frozen(ordered_outward(p, (0.0, 0.0, 0.0))) for p in polygons))


def _box_faces(corners: np.ndarray) -> list[np.ndarray]:
    return [corners[list(f)] for f in _BOX_FACES]


def _ycbv(number: str) -> ObjectType:
    half = _YCBV_HALF_EXTENTS[number]
    if number == "02":
        polygons = _box_faces(_CORNER_SIGNS * np.array([0.036, 0.082, 0.107]))
    elif number == "03":
        polygons = _box_faces(_SUGAR_CORNERS)
    elif number == "05":
        polygons = [_MUSTARD_BOTTOM]
    else:
        polygons = [_BLEACH_BOTTOM]
    return ObjectType(
        type_id=f"YCBV_{number}",
        shapes=(Shape("base_link", "convex", (), model=f"ycbv_{number}.obj"),),
        handles=tuple(_handle(*h) for h in _YCBV_HANDLES[number]),
        contact=_contact(f"obj_0000{number}_surface", polygons),
        half_extents=half,
    )


def _cuboid(type_id: str, size: tuple[float, float, float]) -> ObjectType:
    half = tuple(s / 2 for s in size)
    dx, dy, dz = (0.0 if h < CUBOID_HANDLE_INSET else h - CUBOID_HANDLE_INSET for h in half)
    lx, ly, lz = size
    positions = {
        "Zpx": (0, 0, dz), "Zmx": (0, 0, -dz), "Ypx": (0, dy, 0), "Ymx": (0, -dy, 0),
        "ZpxSm": (0, -dy, dz), "ZpxSp": (0, dy, dz), "ZmxSm": (0, -dy, -dz), "ZmxSp": (0, dy, -dz),
        "Zpy": (0, 0, dz), "Zmy": (0, 0, -dz), "Xmy": (-dx, 0, 0), "Xpy": (dx, 0, 0),
        "ZpySm": (-dx, 0, dz), "ZpySp": (dx, 0, dz), "ZmySm": (-dx, 0, -dz), "ZmySp": (dx, 0, -dz),
        "Ypz": (0, dy, 0), "Ymz": (0, -dy, 0), "Xmz": (-dx, 0, 0), "Xpz": (dx, 0, 0),
        "YpzSm": (-dx, dy, 0), "YpzSp": (dx, dy, 0), "YmzSm": (-dx, -dy, 0), "YmzSp": (dx, -dy, 0),
    }
    handles = []
    for quats, clearance in ((_X_CLOSING_QUATS, lx), (_Y_CLOSING_QUATS, ly), (_Z_CLOSING_QUATS, lz)):
        handles += [_handle(f"handle{k}", positions[k], q, clearance) for k, q in quats.items()]
    return ObjectType(
        type_id=type_id,
        shapes=(Shape("base_link", "box", tuple(size)),),
        handles=tuple(handles),
        contact=_contact("box_surface", _box_faces(_CORNER_SIGNS * np.array(half))),
        half_extents=half,  # type: ignore[arg-type]
    )


def is_tray_id(type_id: str) -> bool:
    """`TRAY_x_y_z` ids are display-only proxies of the robot platform in the benchmark."""
    return type_id.strip().upper().startswith("TRAY_")


def _unsupported(type_id: str, why: str = "unknown object type") -> ValueError:
    return ValueError(f"{why} {type_id!r}; supported: {', '.join(SUPPORTED_OBJECT_IDS)}")


# Object types made at run time from a mesh and an SRDF (`scene.mesh_objects`), by type id.
_REGISTERED: dict[str, ObjectType] = {}


def register_object_type(object_type: ObjectType) -> None:
    _REGISTERED[object_type.type_id] = object_type


def object_type(type_id: str) -> ObjectType:
    """The ObjectType of a registered type, or of a benchmark id or alias (the data is immutable)."""
    registered = _REGISTERED.get(type_id) if isinstance(type_id, str) else None
    return registered if registered is not None else _builtin_object_type(type_id)


@cache
def _builtin_object_type(type_id: str) -> ObjectType:
    if not isinstance(type_id, str):
        raise _unsupported(repr(type_id))
    key = type_id.strip()
    key = YCBV_ALIASES.get(key.lower(), key)
    upper = key.upper()
    if upper.startswith("YCBV_") and upper[5:] in _YCBV_HALF_EXTENTS:
        return _ycbv(upper[5:])
    if upper.startswith("CUBOID_"):
        parts = key.split("_")[1:]
        try:
            size = tuple(float(p) for p in parts)
        except ValueError:
            raise _unsupported(type_id, "bad cuboid id (sizes must be numbers in m)") from None
        if len(size) != 3 or not all(math.isfinite(s) and s > 0 for s in size):
            raise _unsupported(type_id, "bad cuboid id (needs 3 positive sizes in m)")
        return _cuboid("CUBOID_" + "_".join(parts), size)  # type: ignore[arg-type]
    if is_tray_id(key):
        raise _unsupported(type_id, "trays are display-only robot-platform proxies, not movable objects:")
    raise _unsupported(type_id)


def usable_handles(obj: ObjectType, gripper_clearance: float = GRIPPER_CLEARANCE) -> list[Handle]:
    """Handles the gripper may use: clearance <= gripper clearance (benchmark grasp test, 7.2)."""
    return [h for h in obj.handles if h.clearance <= gripper_clearance + 1e-12]


def grasp_width(obj: ObjectType, handle: Handle | str) -> float:
    """Finger opening (between the two fingers, which close symmetrically about the gripper frame)
    for holding the object at `handle` without touching it: twice the larger distance from the
    handle point to the collision shapes' extremes along the handle's z axis (the closing axis),
    plus HOLD_MARGIN per finger. Without the margin that is the object's projected width when the
    handle is centred in it (02, 05, 12); the sugar box's (03) handles sit up to 2.6 mm off its
    hull's centre along that axis."""
    h = obj.handle(handle) if isinstance(handle, str) else handle
    axis = h.placement.rotation[:, 2]
    lo, hi = shapes_extent(obj.shapes, pin.SE3.Identity(), axis)
    centre = float(np.dot(h.placement.translation, axis))
    return 2.0 * (max(hi - centre, centre - lo) + HOLD_MARGIN)
