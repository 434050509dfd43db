"""Movable objects of the guided_tamp_benchmark as plain data, and how they rest on support surfaces.

Object types (facts sheet section 5): the YCB-V items 02, 03, 05, 12 and parametric `CUBOID_x_y_z`.
Collision geometry: for the YCB-V items one convex shape, the convex hull of the benchmark's own
mesh (`scene/object_models/ycbv_NN.obj`, derived from data/gtamp/ycbv/meshes by
tools/derive_object_models.py, BSD 3-Clause). The benchmark collides the non-convex mesh itself;
the hull contains it (no mesh vertex outside), its surface lies a median 0.3-1.4 mm and at most
9 mm off the mesh (where the mesh is concave: the bottles' necks and handles), and it leaves every
handle free that the mesh leaves free (the tool's table). Cuboids are
their exact box. Handles and contact polygons are the benchmark's, with SRDF quaternions read
scalar first (qw qx qy qz) and re-normalized.

Resting: a face of the object contact rests on a support polygon when every vertex projects inside
the polygon and sits at a signed height d with PLACEMENT_MIN_HEIGHT < d < PLACEMENT_MAX_HEIGHT
(the benchmark's placement test, facts 7.3). `rest_pose_on_surface` builds such poses,
`placement_error` / `find_supports` evaluate the test, `snap_to_surface` repairs a near-resting
pose (a demonstration frame, a hand-written task pose).

The benchmark's contact points lie just outside its meshes (0.01-0.7 mm; the sugar box's 03
corners, a rough fit, up to 2.3 mm), so on every face the hull stays above the support:
`face_box_clearance` reports that height, and `snap_to_surface` refuses a face whose collision
shapes would dip into the support.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from demo_planner_ros.geometry import minimal_rotation, plane_basis, points_in_polygon_2d, polygon_normal
from demo_planner_ros.scene.object_models import convex_model
from demo_planner_ros.scene.types import ContactSurface, FurniturePiece, Handle, ObjectType, Shape

GRIPPER_CLEARANCE = 0.08          # panda gripper SRDF clearance; a handle needs clearance <= this
PLACEMENT_MIN_HEIGHT = -0.0001    # strict bounds of the benchmark placement test (facts 7.3)
PLACEMENT_MAX_HEIGHT = 0.002
DEFAULT_GAP = 0.001               # benchmark subgoals put the lowest contact point 1.0-1.2 mm up
SNAP_MAX_DISTANCE = 0.03
SNAP_MAX_ANGLE = 0.5              # rad between the face normal and straight down
SNAP_MAX_PENETRATION = 5e-4       # collision shapes may dip this far under the support plane
CUBOID_HANDLE_INSET = 0.03
# Gap per finger while holding. A Franka finger's inner face sits 0.13 mm inside its joint value,
# so fingers at exactly half the width touched the cracker box (handleZmx, 0.06 mm into its hull and
# 0.01 mm into the mesh); with 1 mm the hand clears hull and mesh by >= 0.94 mm on every usable
# handle of 02, 03, 05 and 12 (gripper frame on the handle, Panda hand).
HOLD_MARGIN = 0.001
_EPS = 1e-9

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


def _rot_about(axis: np.ndarray, angle: float) -> np.ndarray:
    return pin.exp3(np.asarray(axis, dtype=float) / np.linalg.norm(axis) * angle)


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


def _shapes_extent(shapes: Iterable[Shape], pose: pin.SE3, direction: np.ndarray) -> tuple[float, float]:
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


@cache
def object_type(type_id: str) -> ObjectType:
    """The ObjectType of a benchmark id or alias (cached; the returned data is immutable)."""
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
    lo, hi = _shapes_extent(obj.shapes, pin.SE3.Identity(), axis)
    centre = float(np.dot(h.placement.translation, axis))
    return 2.0 * (max(hi - centre, centre - lo) + HOLD_MARGIN)


# ---------------------------------------------------------------------------------- resting faces
class RestingFace(NamedTuple):
    """A contact face in the object frame: the object rests on it with `normal` pointing down.

    The support plane touches the face's outermost vertex: {x : normal . x = offset}.
    """

    polygon: np.ndarray
    normal: np.ndarray
    offset: float


_RESTING_CACHE: dict[int, tuple[ObjectType, list[RestingFace]]] = {}


def _flattest_normal(polygon: np.ndarray) -> np.ndarray:
    """Outward normal of the thinnest slab holding all vertices (minimax plane fit).

    The minimum width of a point set is reached for a normal orthogonal to two vertex-difference
    vectors (face-vertex or edge-edge pairs), so trying all pairs is exact; it matters for the
    sugar box top face, twisted by 2.0 mm where least squares leaves 2.02 mm and the placement
    band is 2.1 mm wide.
    """
    p = np.asarray(polygon, dtype=float)
    reference = _fit_normal(p)
    if np.dot(reference, polygon_normal(p)) < 0:
        reference = -reference
    best, best_spread = reference, float(np.ptp(p @ reference))
    diffs = [p[i] - p[j] for i in range(len(p)) for j in range(i)]
    for i in range(len(diffs)):
        for j in range(i):
            n = np.cross(diffs[i], diffs[j])
            norm = np.linalg.norm(n)
            if norm < 1e-12:
                continue
            n = n / norm * np.sign(np.dot(n, reference))
            spread = float(np.ptp(p @ n))
            if np.dot(n, reference) > 0.9 and spread < best_spread - 1e-12:
                best, best_spread = n, spread
    return best


def resting_faces(obj: ObjectType) -> list[RestingFace]:
    """Every polygon of the object contact as (polygon, outward unit normal, offset).

    For a slightly non-planar face (sugar box) the normal is the one of the thinnest slab holding
    the vertices; `offset` is the largest vertex projection, so the outermost vertex touches.
    """
    cached = _RESTING_CACHE.get(id(obj))
    if cached is not None and cached[0] is obj:
        return list(cached[1])
    out = []
    for p in obj.contact.polygons:
        n = _flattest_normal(p)
        out.append(RestingFace(p, _frozen(n), float((p @ n).max())))
    _RESTING_CACHE[id(obj)] = (obj, out)
    return list(out)


def face_spread(face: RestingFace) -> float:
    """Height difference (m) between the face's vertices when it rests flat (0 for planar faces)."""
    return float(face.offset - (face.polygon @ face.normal).min())


def _lowest_height(face: RestingFace, gap: float) -> float:
    """Height for the lowest vertex: `gap`, lowered just enough for a twisted face to fit the band."""
    spread = face_spread(face)
    if gap + spread < PLACEMENT_MAX_HEIGHT - 5e-5:
        return gap
    return min(gap, (PLACEMENT_MIN_HEIGHT + PLACEMENT_MAX_HEIGHT - spread) / 2)


def _face(obj: ObjectType, face_index: int) -> RestingFace:
    faces = resting_faces(obj)
    if not 0 <= face_index < len(faces):
        raise ValueError(f"object {obj.type_id}: face index {face_index} out of range 0..{len(faces) - 1}")
    return faces[face_index]


def face_box_clearance(obj: ObjectType, face_index: int) -> float:
    """Height of the lowest collision-shape point above the support plane when the object rests on
    face `face_index` with its lowest contact vertex on the plane (negative: the shapes penetrate)."""
    face = _face(obj, face_index)
    down = face.normal  # object-frame direction towards the support
    _, hi = _shapes_extent(obj.shapes, pin.SE3.Identity(), down)
    return face.offset - hi


@dataclass(frozen=True)
class _SupportPolygon:
    support: str
    surface_name: str
    index: int
    origin: np.ndarray
    normal: np.ndarray
    u: np.ndarray
    v: np.ndarray
    polygon_2d: np.ndarray

    @staticmethod
    def of(support: str, surface_name: str, index: int, polygon: np.ndarray) -> _SupportPolygon:
        p = np.asarray(polygon, dtype=float)
        n = polygon_normal(p)
        u, v = plane_basis(n)
        o = p[0]
        return _SupportPolygon(support, surface_name, index, o, n, u, v,
                               np.stack([(p - o) @ u, (p - o) @ v], axis=1))

    def heights(self, points: np.ndarray) -> np.ndarray:
        return (points - self.origin) @ self.normal

    def inside(self, points: np.ndarray) -> np.ndarray:
        q = points - self.origin
        return points_in_polygon_2d(np.stack([q @ self.u, q @ self.v], axis=1), self.polygon_2d)


class SupportSet:
    """Support polygons with their plane frames, built once (pass it instead of the surfaces to
    the placement helpers when testing many poses against the same scene)."""

    def __init__(self, polygons: list[_SupportPolygon]):
        self.polygons = polygons


SurfacesLike = (Mapping[str, Iterable[ContactSurface]] | Iterable[ContactSurface | FurniturePiece]
                | ContactSurface | FurniturePiece | SupportSet)


def support_set(surfaces: SurfacesLike) -> SupportSet:
    """Flatten supports given as {support id: surfaces}, furniture pieces or bare surfaces.

    The support id of a match is the mapping key, the piece name, or the surface name.
    """
    if isinstance(surfaces, SupportSet):
        return surfaces
    items: list[tuple[str, ContactSurface]] = []
    if isinstance(surfaces, (ContactSurface, FurniturePiece)):
        surfaces = [surfaces]
    if isinstance(surfaces, Mapping):
        for support, group in surfaces.items():
            group = [group] if isinstance(group, ContactSurface) else group
            items += [(str(support), s) for s in group]
    else:
        for s in surfaces:
            if isinstance(s, FurniturePiece):
                items += [(s.name, c) for c in s.surfaces]
            elif isinstance(s, ContactSurface):
                items.append((s.name, s))
            else:
                raise TypeError(f"expected ContactSurface or FurniturePiece, got {type(s).__name__}")
    return SupportSet([_SupportPolygon.of(support, s.name, i, p)
                       for support, s in items for i, p in enumerate(s.polygons)])


def _support_polygons(surfaces: SurfacesLike) -> list[_SupportPolygon]:
    return support_set(surfaces).polygons


# ------------------------------------------------------------------------------ placement test
@dataclass(frozen=True)
class SupportMatch:
    """One object face over one support polygon (all its vertices project inside the polygon).

    support: furniture/support id (mapping key or piece name; the surface name for bare surfaces).
    min_height, max_height: signed heights of the face vertices above the support plane (m).
    """

    support: str
    surface_name: str
    polygon_index: int
    face_index: int
    min_height: float
    max_height: float

    @property
    def placed(self) -> bool:
        """The benchmark's verdict: every vertex strictly inside the height band."""
        return PLACEMENT_MIN_HEIGHT < self.min_height and self.max_height < PLACEMENT_MAX_HEIGHT

    @property
    def max_height_error(self) -> float:
        """Largest |height| of a face vertex above/below the plane."""
        return max(abs(self.min_height), abs(self.max_height))

    @property
    def band_violation(self) -> float:
        """How far (m) the heights leave the accepted band; 0 when placed (up to the strict bounds)."""
        return max(0.0, PLACEMENT_MIN_HEIGHT - self.min_height, self.max_height - PLACEMENT_MAX_HEIGHT)


def _world_faces(obj: ObjectType, pose: pin.SE3) -> list[np.ndarray]:
    return [(pose.rotation @ p.T).T + pose.translation for p in obj.contact.polygons]


def find_supports(obj: ObjectType, pose: pin.SE3, surfaces_world: SurfacesLike) -> list[SupportMatch]:
    """Every (object face, support polygon) pair whose face vertices all project inside the
    polygon, best first (placed ones first, then by band violation and height error). As in the
    benchmark, the face orientation is not checked; objects never support each other."""
    matches = []
    faces = _world_faces(obj, pose)
    verts = np.concatenate(faces)
    bounds = np.cumsum([0] + [len(f) for f in faces])
    for sp in _support_polygons(surfaces_world):
        inside = sp.inside(verts)  # one vectorized test for all faces
        heights = sp.heights(verts)
        for fi in range(len(faces)):
            lo, hi = bounds[fi], bounds[fi + 1]
            if inside[lo:hi].all():
                d = heights[lo:hi]
                matches.append(SupportMatch(sp.support, sp.surface_name, sp.index, fi,
                                            float(d.min()), float(d.max())))
    matches.sort(key=lambda m: (not m.placed, m.band_violation, m.max_height_error))
    return matches


def placement_error(obj: ObjectType, pose: pin.SE3, surfaces_world: SurfacesLike) -> SupportMatch | None:
    """The best candidate support of the object at `pose` (see `find_supports`), or None when no
    face lies over any support polygon. `.placed` is the benchmark's placement verdict,
    `.max_height_error` the largest vertex height."""
    matches = find_supports(obj, pose, surfaces_world)
    return matches[0] if matches else None


def is_placed(obj: ObjectType, pose: pin.SE3, surfaces_world: SurfacesLike) -> bool:
    m = placement_error(obj, pose, surfaces_world)
    return m is not None and m.placed


# ------------------------------------------------------------------------------------ rest poses
def rest_pose_on_surface(obj: ObjectType, face_index: int, surface_polygon_world: np.ndarray,
                         xy: Sequence[float], yaw: float, gap: float = DEFAULT_GAP) -> pin.SE3:
    """Object pose resting on face `face_index` on the plane of `surface_polygon_world`.

    The object origin projects (along the plane normal) onto the plane point above/below world
    `xy`; the face normal points straight into the plane; the face's lowest vertex is `gap` above
    the plane. yaw = 0 is the smallest rotation bringing the face down (identity for a face whose
    outward normal is -z on a horizontal plane; a half turn about object x for a +z face), then yaw
    turns about the plane normal. A twisted face whose vertex heights would leave the placement
    band with the lowest at `gap` is lowered to centre them in the band (only the sugar-box top
    face, 2.0 mm twist: lowest vertex at -0.05 mm). Whether the face lies inside the polygon is not
    checked here; see `placement_error`.
    """
    face = _face(obj, face_index)
    plane = _SupportPolygon.of("", "", 0, surface_polygon_world)
    n = plane.normal
    if n[2] < 1e-6:
        raise ValueError("support polygon must face up (counter-clockwise seen from +z, not vertical)")
    x, y = float(xy[0]), float(xy[1])
    z = plane.origin[2] - (n[0] * (x - plane.origin[0]) + n[1] * (y - plane.origin[1])) / n[2]
    point = np.array([x, y, z])
    z_axis = np.array([0.0, 0.0, 1.0])
    r_face = minimal_rotation(face.normal, -z_axis, np.array([1.0, 0.0, 0.0]))
    rotation = minimal_rotation(z_axis, n, z_axis) @ _rot_about(z_axis, yaw) @ r_face
    return pin.SE3(rotation, point + (face.offset + _lowest_height(face, gap)) * n)


@dataclass(frozen=True)
class SnapResult:
    pose: pin.SE3
    match: SupportMatch
    displacement: float   # m, how far the face moved (normal and in-plane)
    rotation: float       # rad, tilt correction applied


def _push_inside(points_2d: np.ndarray, polygon_2d: np.ndarray, iterations: int = 20) -> np.ndarray:
    """In-plane shift bringing all points inside a convex CCW polygon (best effort otherwise)."""
    a = polygon_2d
    edges = np.roll(a, -1, axis=0) - a
    inward = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
    inward /= np.linalg.norm(inward, axis=1, keepdims=True)
    shift = np.zeros(2)
    for _ in range(iterations):
        q = points_2d + shift
        # violation per edge: how far the worst point lies on the outer side
        violation = -(((q[:, None, :] - a[None]) * inward[None]).sum(-1)).min(axis=0)
        worst = int(np.argmax(violation))
        if violation[worst] <= 0:
            break
        shift = shift + (violation[worst] + 1e-9) * inward[worst]
    return shift


def snap_details(obj: ObjectType, pose: pin.SE3, surfaces_world: SurfacesLike,
                 max_distance: float = SNAP_MAX_DISTANCE, max_angle: float = SNAP_MAX_ANGLE,
                 gap: float = DEFAULT_GAP, max_penetration: float = SNAP_MAX_PENETRATION,
                 keep_placed: bool = True) -> SnapResult | None:
    """Move a near-resting pose exactly onto the best support (see `snap_to_surface`)."""
    surfaces_world = support_set(surfaces_world)
    if keep_placed:
        for m in find_supports(obj, pose, surfaces_world):
            if m.placed and _no_penetration(obj, pose, m, surfaces_world, max_penetration):
                return SnapResult(pose, m, 0.0, 0.0)
    best: tuple[float, SnapResult] | None = None
    faces = resting_faces(obj)
    for sp in _support_polygons(surfaces_world):
        if sp.normal[2] < 1e-6:
            continue  # a support facing down or sideways holds nothing
        for fi, face in enumerate(faces):
            normal_w = pose.rotation @ face.normal
            angle = math.acos(float(np.clip(-np.dot(normal_w, sp.normal), -1.0, 1.0)))
            if angle > max_angle:
                continue
            # Tilt about the face centroid until the face looks straight down.
            pivot = pose.act(face.polygon.mean(axis=0))
            correction = minimal_rotation(normal_w, -sp.normal, sp.u)
            rotation = correction @ pose.rotation
            translation = correction @ (pose.translation - pivot) + pivot
            verts = (rotation @ face.polygon.T).T + translation
            along = _lowest_height(face, gap) - float(sp.heights(verts).min())
            verts = verts + along * sp.normal
            q = verts - sp.origin
            shift_2d = _push_inside(np.stack([q @ sp.u, q @ sp.v], axis=1), sp.polygon_2d)
            shift = along * sp.normal + shift_2d[0] * sp.u + shift_2d[1] * sp.v
            displacement = float(np.linalg.norm(shift))
            if displacement > max_distance:
                continue
            candidate = pin.SE3(rotation, translation + shift)
            verts = verts + shift_2d[0] * sp.u + shift_2d[1] * sp.v
            d = sp.heights(verts)
            match = SupportMatch(sp.support, sp.surface_name, sp.index, fi, float(d.min()), float(d.max()))
            if not (sp.inside(verts).all() and match.placed):
                continue
            if not _no_penetration(obj, candidate, match, surfaces_world, max_penetration, sp):
                continue
            cost = displacement + 0.05 * angle  # prefer small moves; tilt weighs 5 cm/rad
            if best is None or cost < best[0]:
                best = (cost, SnapResult(candidate, match, displacement, angle))
    return None if best is None else best[1]


def _no_penetration(obj: ObjectType, pose: pin.SE3, match: SupportMatch, surfaces_world: SurfacesLike,
                    max_penetration: float, plane: _SupportPolygon | None = None) -> bool:
    """No contact vertex under the band and no collision shape deeper than `max_penetration`
    below the support plane of `match`."""
    if plane is None:
        plane = next(sp for sp in _support_polygons(surfaces_world)
                     if (sp.support, sp.surface_name, sp.index) ==
                     (match.support, match.surface_name, match.polygon_index))
    verts = np.concatenate(_world_faces(obj, pose))
    if plane.heights(verts).min() <= PLACEMENT_MIN_HEIGHT:
        return False
    lo, _ = _shapes_extent(obj.shapes, pose, plane.normal)
    return lo - float(np.dot(plane.origin, plane.normal)) >= -max_penetration


def snap_to_surface(obj: ObjectType, pose: pin.SE3, surfaces_world: SurfacesLike,
                    max_distance: float = SNAP_MAX_DISTANCE, max_angle: float = SNAP_MAX_ANGLE,
                    gap: float = DEFAULT_GAP, max_penetration: float = SNAP_MAX_PENETRATION,
                    keep_placed: bool = True) -> pin.SE3 | None:
    """A resting pose near `pose`, or None if no support is within reach.

    For every upward support polygon and every object face within `max_angle` of facing straight
    down: tilt the object about the face centroid until the face is parallel to the plane, move it
    along the normal so the lowest face vertex is `gap` above the plane, and shift it in the plane
    if needed so that the face lies inside the polygon. Candidates that move more than
    `max_distance`, fail the placement test, or make the collision shapes penetrate the plane by
    more than `max_penetration` are dropped; the cheapest remaining one (distance + 5 cm/rad of
    tilt) wins. With `keep_placed`, a pose that already passes the placement test is returned
    unchanged (benchmark subgoals stay bit-identical).
    """
    result = snap_details(obj, pose, surfaces_world, max_distance, max_angle, gap, max_penetration,
                          keep_placed)
    return None if result is None else result.pose
