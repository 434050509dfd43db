"""Furniture of one's own: a mesh (OBJ, STL or DAE) and an SRDF whose HPP `<contact>` elements are
its support surfaces (how the benchmark's furniture SRDFs give theirs), made into a furniture kind
that `scene.furniture.make_furniture` places like a table or a shelf.

Collision model: convex pieces that together contain the mesh. A single hull would not do: it fills
the space under a table top and the compartments of a shelf. So the mesh is split into its connected
parts (a top, each leg, each board); a part that is convex (its hull's volume within
`CONVEX_VOLUME_RATIO` of its own) is its hull, exactly; any other part is cut by CoACD (in a process
of its own, `mesh_objects.decompose`) and each cut is a hull. CoACD remeshes before it cuts, so a cut
may shave the surface: every vertex, edge midpoint and triangle centroid of the part that no cut
contains is added to the nearest cut's hull, which then contains it.

SRDF: every `<contact name>` with `<point>` triples and a `<shape>` of (count, indices...) polygons in
the mesh's frame, metres (`scale` applies to the mesh only). A support's normal points up: a polygon
listed clockwise seen from above is turned round; one that is not planar or is vertical (it could
carry nothing) is refused, naming it.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.spatial import ConvexHull, QhullError

from demo_planner_ros.geometry import polygon_normal
from demo_planner_ros.scene.mesh_objects import (
    ObjectModelError,
    contact_polygons,
    decompose,
    file_stamps,
    read_mesh,
    read_srdf,
)
from demo_planner_ros.scene.object_models import ConvexMesh, convex_hull, register_convex_model
from demo_planner_ros.scene.types import ContactSurface, FurniturePiece, Shape

# A part whose hull is at most 0.1 % bigger than itself is convex (a box's is 1.000, a table of one
# piece 5-10x).
CONVEX_VOLUME_RATIO = 1.001
# Vertices closer than this are one (STL and some DAE exports repeat each triangle's corners).
WELD_TOLERANCE = 1e-7      # m
# How far outside a convex piece a point may lie and count as contained (qhull's rounding).
CONTAIN_TOLERANCE = 1e-7   # m
# A support polygon off its plane by more than this is refused.
PLANARITY_TOLERANCE = 1e-4  # m
MIN_SUPPORT_NORMAL_Z = 0.5  # cos 60 deg: steeper faces carry nothing


@dataclass(frozen=True)
class MeshFurniture:
    """A furniture kind made from a mesh: its convex pieces (registered convex models) and support
    surfaces, both in the furniture's frame; which mesh parts CoACD cut, and how many points of
    theirs the cuts left out (added to the nearest cut)."""

    kind: str
    models: tuple[str, ...]
    surfaces: tuple[ContactSurface, ...]
    parts: int
    decomposed: int
    points_added: int

    def piece(self, name: str, pose: pin.SE3) -> FurniturePiece:
        shapes = tuple(Shape(f"part_{k}", "convex", (), pose, model=m) for k, m in enumerate(self.models))
        return FurniturePiece(name, self.kind, pose.copy(), shapes,
                              tuple(s.in_frame(pose) for s in self.surfaces))


def read_furniture_srdf(path: Path) -> tuple[ContactSurface, ...]:
    """The support surfaces of a furniture SRDF (at least one)."""
    surfaces = []
    for k, contact in enumerate(read_srdf(path).findall("contact")):
        name = contact.get("name") or f"surface_{k}"
        where = f"{path.name}: <contact name={name!r}>"
        polygons = contact_polygons(contact, where)
        surfaces.append(ContactSurface(name, tuple(_upward(p, f"{where} polygon {i}") for i, p in enumerate(polygons))))
    if not surfaces:
        raise ObjectModelError(f"{path.name}: no <contact> element: nothing could be placed on this furniture")
    names = [s.name for s in surfaces]
    if len(set(names)) != len(names):
        raise ObjectModelError(f"{path.name}: two <contact> elements are named {_first_repeat(names)!r}")
    return tuple(surfaces)


def _first_repeat(names: list[str]) -> str:
    return next(n for k, n in enumerate(names) if n in names[:k])


def _upward(polygon: np.ndarray, what: str) -> np.ndarray:
    try:
        normal = polygon_normal(polygon)
    except ValueError as exc:
        raise ObjectModelError(f"{what}: {exc}") from None
    off_plane = float(np.max(np.abs((polygon - polygon.mean(axis=0)) @ normal)))
    if off_plane > PLANARITY_TOLERANCE:
        raise ObjectModelError(f"{what}: not planar ({off_plane * 1000:.2f} mm off its plane)")
    if abs(normal[2]) < MIN_SUPPORT_NORMAL_Z:
        raise ObjectModelError(f"{what}: its normal {np.round(normal, 3).tolist()} is not upward: a support "
                               "must face up")
    out = polygon if normal[2] > 0 else polygon[::-1]
    out = np.array(out, dtype=float)
    out.setflags(write=False)
    return out


def connected_parts(vertices: np.ndarray, faces: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """(vertices, faces) of each connected part of a triangle mesh, vertices welded first."""
    keys = np.round(vertices / WELD_TOLERANCE).astype(np.int64)
    _, first, welded = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    welded = welded.reshape(-1)
    v = vertices[first]
    f = welded[faces]
    parent = np.arange(len(v))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b, c in f:
        ra, rb, rc = find(a), find(b), find(c)
        parent[rb] = ra
        parent[find(rc)] = ra
    roots = np.array([find(i) for i in range(len(v))])
    out = []
    for root in np.unique(roots[f[:, 0]]):
        mask = roots[f[:, 0]] == root
        part_faces = f[mask]
        used = np.unique(part_faces)
        index = np.full(len(v), -1, dtype=np.int64)
        index[used] = np.arange(len(used))
        out.append((v[used], index[part_faces]))
    return out


def _mesh_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Enclosed volume of a closed triangle mesh (0 or less for an open or inside-out one)."""
    t = vertices[faces]
    return float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6.0)


def _hull(points: np.ndarray, what: str) -> tuple[ConvexMesh, float]:
    try:
        hull = ConvexHull(points)
    except (QhullError, ValueError):
        raise ObjectModelError(f"{what}: flat or degenerate, it encloses no volume") from None
    return convex_hull(points), float(hull.volume)


def _outside(piece: ConvexMesh, points: np.ndarray) -> np.ndarray:
    """How far each point lies outside the piece's planes (<= 0: inside)."""
    normals, offsets = piece.halfspaces()
    return (points @ normals.T - offsets).max(axis=1)


def _cover(vertices: np.ndarray, faces: np.ndarray, pieces: list[ConvexMesh]) -> tuple[list[ConvexMesh], int]:
    """The pieces, each grown to contain the points of the mesh (vertices, edge midpoints,
    triangle centroids) that no piece contains and that lie nearest to it; how many were added."""
    t = vertices[faces]
    points = np.concatenate([vertices, (t[:, 0] + t[:, 1]) / 2, (t[:, 1] + t[:, 2]) / 2,
                             (t[:, 2] + t[:, 0]) / 2, t.mean(axis=1)])
    distance = np.stack([_outside(p, points) for p in pieces])      # (pieces, points)
    missed = distance.min(axis=0) > CONTAIN_TOLERANCE
    if not missed.any():
        return pieces, 0
    nearest = distance[:, missed].argmin(axis=0)
    grown = list(pieces)
    for k in np.unique(nearest):
        extra = points[missed][nearest == k]
        grown[k] = convex_hull(np.concatenate([pieces[k].vertices, extra]))
    return grown, int(missed.sum())


def mesh_furniture(kind: str, mesh_path: Path, srdf_path: Path, scale: float = 1.0) -> MeshFurniture:
    """The furniture kind of a mesh + SRDF (its convex models registered under names unique to them)."""
    if not (np.isfinite(scale) and scale > 0):
        raise ObjectModelError(f"scale {scale!r} must be a positive number")
    vertices, faces = read_mesh(Path(mesh_path), scale)
    surfaces = read_furniture_srdf(Path(srdf_path))
    pieces: list[ConvexMesh] = []
    parts = connected_parts(vertices, faces)
    decomposed, added = 0, 0
    for k, (v, f) in enumerate(parts):
        hull, hull_volume = _hull(v, f"{Path(mesh_path).name}: part {k} ({len(v)} vertices)")
        if hull_volume <= CONVEX_VOLUME_RATIO * _mesh_volume(v, f):
            pieces.append(hull)
            continue
        cut, more = _cover(v, f, decompose(v, f))
        pieces += cut
        decomposed += 1
        added += more
    digest = hashlib.sha256(vertices.tobytes() + faces.tobytes()).hexdigest()[:16]
    names = []
    for k, piece in enumerate(pieces):
        name = f"furniture-{kind}-{digest}-{k}"
        register_convex_model(name, piece)
        names.append(name)
    return MeshFurniture(kind, tuple(names), surfaces, len(parts), decomposed, added)


@functools.lru_cache(maxsize=32)
def _cached(kind: str, mesh_path: str, srdf_path: str, scale: float, stamps: tuple) -> MeshFurniture:
    return mesh_furniture(kind, Path(mesh_path), Path(srdf_path), scale)


def mesh_furniture_cached(kind: str, mesh_path: str, srdf_path: str, scale: float) -> MeshFurniture:
    """`mesh_furniture`, made once per process for files unchanged since (size and mtime)."""
    return _cached(kind, mesh_path, srdf_path, scale, file_stamps(mesh_path, srdf_path))
