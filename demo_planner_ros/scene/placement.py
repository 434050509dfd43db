"""Objects resting on support surfaces: the benchmark's placement test, rest poses and snapping.

The one place that decides whether an object rests on a support and that puts it onto one; the
segmentation, the GuidedTAMPBenchmark importer, the demonstration synthesizer and the path
validation all go through it.

The benchmark's rule (facts sheet 7.3): a face of the object's contact (any face: orientation is
not checked) rests on a support polygon when every vertex projects inside the polygon (closed test)
and sits at a signed height d above its plane with PLACEMENT_MIN_HEIGHT < d < PLACEMENT_MAX_HEIGHT
(strict). Supports are the furniture's contact polygons and the robot platform's; objects never
support each other.

- `find_supports` / `placement_error` / `is_placed` evaluate the rule;
- `rest_pose_on_surface` builds a pose resting on a given face;
- `snap_details` / `snap_to_surface` put a near-resting pose (a pose estimate, a hand-written task
  pose) exactly onto the nearest support; `no_support_reason` says why nothing supports a pose.

The benchmark's contact points lie just outside its meshes (0.01-0.7 mm; the sugar box's 03
corners, a rough fit, up to 2.3 mm), so on every face the collision hull stays above the support:
`face_box_clearance` reports that height, and snapping refuses a face whose collision shapes would
dip into the support.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from demo_planner_ros.geometry import minimal_rotation, plane_basis, points_in_polygon_2d, polygon_normal
from demo_planner_ros.scene.objects import shapes_extent
from demo_planner_ros.scene.types import ContactSurface, FurniturePiece, ObjectType

PLACEMENT_MIN_HEIGHT = -0.0001    # strict bounds of the benchmark placement test (facts 7.3)
PLACEMENT_MAX_HEIGHT = 0.002
DEFAULT_GAP = 0.001               # benchmark subgoals put the lowest contact point 1.0-1.2 mm up
SNAP_MAX_DISTANCE = 0.03          # m the object origin may move (along the normal and in the plane)
SNAP_MAX_ANGLE = 0.5              # rad between the face normal and straight down
SNAP_MAX_PENETRATION = 5e-4       # collision shapes may dip this far under the support plane
_UP = np.array([0.0, 0.0, 1.0])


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
    reference = polygon_normal(p)  # exact for planar faces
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
        n = np.array(_flattest_normal(p))
        n.setflags(write=False)
        out.append(RestingFace(p, n, float((p @ n).max())))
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
    _, hi = shapes_extent(obj.shapes, pin.SE3.Identity(), down)
    return face.offset - hi


# ------------------------------------------------------------------------------------- supports
@dataclass(frozen=True)
class SupportPolygon:
    """One support polygon with its plane frame (normal from the vertex order, CCW seen from +z
    gives +z; in-plane axes u, v; the polygon in those axes)."""

    support: str
    surface_name: str
    index: int
    origin: np.ndarray
    normal: np.ndarray
    u: np.ndarray
    v: np.ndarray
    polygon_2d: np.ndarray

    @staticmethod
    def of(support: str, surface_name: str, index: int, polygon: np.ndarray) -> SupportPolygon:
        p = np.asarray(polygon, dtype=float)
        n = polygon_normal(p)
        u, v = plane_basis(n)
        o = p[0]
        return SupportPolygon(support, surface_name, index, o, n, u, v,
                              np.stack([(p - o) @ u, (p - o) @ v], axis=1))

    def heights(self, points: np.ndarray) -> np.ndarray:
        """Signed heights of (k, 3) points above the plane."""
        return (points - self.origin) @ self.normal

    def in_plane(self, points: np.ndarray) -> np.ndarray:
        """(k, 2) coordinates of (k, 3) points projected onto the plane."""
        q = points - self.origin
        return np.stack([q @ self.u, q @ self.v], axis=1)

    def inside(self, points: np.ndarray) -> np.ndarray:
        """Which (k, 3) points project inside the polygon (closed test)."""
        return points_in_polygon_2d(self.in_plane(points), self.polygon_2d)


class SupportSet:
    """Support polygons with their plane frames, built once (pass it instead of the surfaces to
    the placement helpers when testing many poses against the same scene)."""

    def __init__(self, polygons: list[SupportPolygon]):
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
    return SupportSet([SupportPolygon.of(support, s.name, i, p)
                       for support, s in items for i, p in enumerate(s.polygons)])


def _support_polygons(surfaces: SurfacesLike) -> list[SupportPolygon]:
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

    @property
    def rank(self) -> tuple[bool, float, float]:
        """The better match sorts first: placed ones, then by band violation and height error."""
        return (not self.placed, self.band_violation, self.max_height_error)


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
    matches.sort(key=lambda m: m.rank)
    return matches


def placement_error(obj: ObjectType, pose: pin.SE3, surfaces_world: SurfacesLike) -> SupportMatch | None:
    """The best candidate support of the object at `pose` (see `find_supports`), or None when no
    face lies over any support polygon. `.placed` is the benchmark's placement verdict,
    `.max_height_error` the largest vertex height."""
    matches = find_supports(obj, pose, surfaces_world)
    return matches[0] if matches else None


def is_placed(obj: ObjectType, pose: pin.SE3, surfaces_world: SurfacesLike) -> bool:
    """The benchmark's placement test: some face of the object rests on some support polygon."""
    m = placement_error(obj, pose, surfaces_world)
    return m is not None and m.placed


def no_support_reason(obj: ObjectType, pose: pin.SE3, surfaces_world: SurfacesLike) -> str:
    """Why nothing supports the object: the nearest plane under its face most nearly facing down
    (per plane), or that no polygon lies under that face."""
    faces = resting_faces(obj)
    if not faces:
        return f"object type {obj.type_id} has no contact faces"
    normals = np.array([face.normal for face in faces]) @ pose.rotation.T  # world
    best = None
    for sp in _support_polygons(surfaces_world):
        f = int(np.argmin(normals @ sp.normal))
        vertices = pose.translation + faces[f].polygon @ pose.rotation.T
        height = float(sp.heights(vertices).min())
        if sp.inside(vertices).all() and (best is None or abs(height) < abs(best[1])):
            best = (sp.surface_name, height)
    if best is None:
        return "no support polygon lies under its lowest face"
    return f"nearest support under it is '{best[0]}', {100 * best[1]:+.1f} cm from its lowest face"


def unsupported_placements(task, surfaces: dict[str, list], object_types: dict[str, ObjectType]) -> list[str]:
    """Each of `task`'s placements that does not rest on its support by the benchmark's placement
    test (a contact face over the support, -0.1 mm < d < 2 mm), as a sentence naming the object, the
    placement and the nearest face. `surfaces`: support name -> its contact surfaces, in the frame the
    task's poses of that support are given in (the world's, or the platform's for a robot's tray)."""
    problems = []
    for spec in task.objects:
        obj = object_types[spec.id]
        for k, pl in enumerate(spec.placements):
            match = placement_error(obj, pl.pose, {pl.support: surfaces.get(pl.support, [])})
            if match is None or not match.placed:
                detail = ("no contact face lies over it" if match is None else
                          f"nearest: face {match.face_index} at {match.min_height * 1000:.2f}.."
                          f"{match.max_height * 1000:.2f} mm, the benchmark's band is -0.1..2 mm")
                problems.append(f"placement {k} of {spec.id} does not rest on its support '{pl.support}' ({detail})")
    return problems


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
    plane = SupportPolygon.of("", "", 0, surface_polygon_world)
    n = plane.normal
    if n[2] < 1e-6:
        raise ValueError("support polygon must face up (counter-clockwise seen from +z, not vertical)")
    x, y = float(xy[0]), float(xy[1])
    z = plane.origin[2] - (n[0] * (x - plane.origin[0]) + n[1] * (y - plane.origin[1])) / n[2]
    point = np.array([x, y, z])
    r_face = minimal_rotation(face.normal, -_UP, np.array([1.0, 0.0, 0.0]))
    rotation = minimal_rotation(_UP, n, _UP) @ pin.exp3(yaw * _UP) @ r_face
    return pin.SE3(rotation, point + (face.offset + _lowest_height(face, gap)) * n)


# -------------------------------------------------------------------------------------- snapping
@dataclass(frozen=True)
class SnapResult:
    pose: pin.SE3
    match: SupportMatch
    displacement: float   # m, how far the object origin moved (along the normal and in the plane)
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


def _no_penetration(obj: ObjectType, pose: pin.SE3, plane: SupportPolygon, max_penetration: float) -> bool:
    """No contact vertex under the band and no collision shape deeper than `max_penetration`
    below the support plane."""
    verts = np.concatenate(_world_faces(obj, pose))
    if plane.heights(verts).min() <= PLACEMENT_MIN_HEIGHT:
        return False
    lo, _ = shapes_extent(obj.shapes, pose, plane.normal)
    return lo - float(np.dot(plane.origin, plane.normal)) >= -max_penetration


def snap_details(obj: ObjectType, pose: pin.SE3, surfaces_world: SurfacesLike,
                 max_distance: float = SNAP_MAX_DISTANCE, max_angle: float = SNAP_MAX_ANGLE,
                 gap: float = DEFAULT_GAP, max_penetration: float = SNAP_MAX_PENETRATION,
                 keep_placed: bool = False) -> SnapResult | None:
    """The resting pose nearest `pose`, with what it rests on, or None if no support is in reach.

    For every upward support polygon and every object face within `max_angle` of facing straight
    down onto it: turn the object about its origin by the smallest rotation that lays the face
    parallel to the plane (the origin keeps its place, yaw is kept), move it along the normal so
    the face's lowest vertex is `gap` above the plane (lower for a twisted face that would leave
    the band: the sugar-box top), and shift it in the plane if needed so that the face lies
    inside the polygon. Turning about the origin is right for a pose estimate, whose rotation
    error is about the object's own origin: its position is the better-known part. Candidates
    that move the origin more than `max_distance`, fail the placement test, or make the collision
    shapes penetrate the plane by more than `max_penetration` are dropped; the cheapest remaining
    one (distance + 5 cm/rad of tilt) wins. With `keep_placed`, a pose that already passes the
    placement test (and does not penetrate) is returned unchanged (exact poses stay
    bit-identical).
    """
    supports = support_set(surfaces_world)
    if keep_placed:
        for m in find_supports(obj, pose, supports):
            plane = next(sp for sp in supports.polygons if (sp.support, sp.surface_name, sp.index) ==
                         (m.support, m.surface_name, m.polygon_index))
            if m.placed and _no_penetration(obj, pose, plane, max_penetration):
                return SnapResult(pose, m, 0.0, 0.0)
    best: tuple[float, SnapResult] | None = None
    faces = resting_faces(obj)
    for sp in supports.polygons:
        if sp.normal[2] < 1e-6:
            continue  # a support facing down or sideways holds nothing
        for fi, face in enumerate(faces):
            normal_w = pose.rotation @ face.normal
            angle = math.acos(float(np.clip(-np.dot(normal_w, sp.normal), -1.0, 1.0)))
            if angle > max_angle:
                continue
            rotation = minimal_rotation(normal_w, -sp.normal, sp.u) @ pose.rotation
            verts = (rotation @ face.polygon.T).T + pose.translation
            along = _lowest_height(face, gap) - float(sp.heights(verts).min())
            shift_2d = _push_inside(sp.in_plane(verts + along * sp.normal), sp.polygon_2d)
            shift = along * sp.normal + shift_2d[0] * sp.u + shift_2d[1] * sp.v
            displacement = float(np.linalg.norm(shift))
            if displacement > max_distance:
                continue
            candidate = pin.SE3(rotation, pose.translation + shift)
            verts = verts + shift
            d = sp.heights(verts)
            match = SupportMatch(sp.support, sp.surface_name, sp.index, fi, float(d.min()), float(d.max()))
            if not (sp.inside(verts).all() and match.placed):
                continue
            if not _no_penetration(obj, candidate, sp, max_penetration):
                continue
            cost = displacement + 0.05 * angle  # prefer small moves; tilt weighs 5 cm/rad
            if best is None or cost < best[0]:
                best = (cost, SnapResult(candidate, match, displacement, angle))
    return None if best is None else best[1]


def snap_to_surface(obj: ObjectType, pose: pin.SE3, surfaces_world: SurfacesLike,
                    max_distance: float = SNAP_MAX_DISTANCE, max_angle: float = SNAP_MAX_ANGLE,
                    gap: float = DEFAULT_GAP, max_penetration: float = SNAP_MAX_PENETRATION,
                    keep_placed: bool = False) -> pin.SE3 | None:
    """The pose of `snap_details`, or None."""
    result = snap_details(obj, pose, surfaces_world, max_distance, max_angle, gap, max_penetration,
                          keep_placed)
    return None if result is None else result.pose
