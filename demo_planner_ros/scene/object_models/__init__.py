"""Collision models of the YCB-V objects, derived from the benchmark's meshes, and their reader.

`ycbv_NN.obj` here is the convex hull of the GuidedTAMPBenchmark mesh `obj_0000NN.obj`
(data/gtamp/ycbv/meshes in the repository), in metres, written by tools/derive_object_models.py
(which also prints why a hull and not a convex decomposition). The meshes are BSD 3-Clause
(LICENSE beside this file); so are these files, derived from them.

Each file holds only the hull's vertices and its triangles, counter-clockwise seen from outside.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

MODELS_DIR = Path(__file__).resolve().parent


@dataclass(frozen=True, eq=False)
class ConvexMesh:
    """A convex polyhedron: (n, 3) vertices and (m, 3) vertex indices of its outward triangles."""

    vertices: np.ndarray
    faces: np.ndarray

    @property
    def triangles(self) -> np.ndarray:
        """(m, 3, 3) vertex coordinates of each triangle."""
        return self.vertices[self.faces]

    def halfspaces(self) -> tuple[np.ndarray, np.ndarray]:
        """(normals (m, 3), offsets (m,)): a point p is inside when normals @ p <= offsets."""
        t = self.triangles
        n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        return n, np.einsum("ij,ij->i", n, t[:, 0])

    def feature_edges(self, min_angle: float) -> np.ndarray:
        """(k, 2) vertex index pairs of the edges where the two triangles meet at more than
        `min_angle` (rad): the visible creases, for drawing an outline."""
        f = self.faces
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        triangle = np.tile(np.arange(len(f)), 3)
        order = np.lexsort((edges[:, 1], edges[:, 0]))
        edges, triangle = edges[order], triangle[order]
        if len(edges) % 2 or np.any(edges[::2] != edges[1::2]):
            raise ValueError("not a closed triangle mesh: an edge does not have exactly two triangles")
        normals, _ = self.halfspaces()
        cosine = np.einsum("ij,ij->i", normals[triangle[::2]], normals[triangle[1::2]])
        return edges[::2][cosine < np.cos(min_angle)]

    def section(self, height: float) -> np.ndarray:
        """(k, 3) vertices, in order around it, of the polygon where the plane z = `height` cuts
        the polyhedron (empty when it misses)."""
        f = self.faces
        a, b = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]).T
        za, zb = self.vertices[a, 2] - height, self.vertices[b, 2] - height
        crossing = za * zb < 0
        if not crossing.any():
            return np.zeros((0, 3))
        a, b, za, zb = a[crossing], b[crossing], za[crossing], zb[crossing]
        t = (za / (za - zb))[:, None]
        points = self.vertices[a] + t * (self.vertices[b] - self.vertices[a])
        points = np.unique(points.round(12), axis=0)   # each edge appears in both its triangles
        centre = points.mean(axis=0)
        return points[np.argsort(np.arctan2(points[:, 1] - centre[1], points[:, 0] - centre[0]))]


def read_obj(path: str | Path, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(vertices * scale, triangle indices from 0) of a Wavefront OBJ; polygons are fanned into
    triangles, texture and normal indices are ignored."""
    vertices, faces = [], []
    with open(path, encoding="utf-8") as f:
        for line in f:
            if line.startswith("v "):
                vertices.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("f "):
                ring = [int(token.split("/")[0]) - 1 for token in line.split()[1:]]
                faces += [(ring[0], ring[k], ring[k + 1]) for k in range(1, len(ring) - 1)]
    v = np.array(vertices, dtype=float).reshape(-1, 3) * scale
    t = np.array(faces, dtype=np.int64).reshape(-1, 3)
    if len(t) and (t.min() < 0 or t.max() >= len(v)):
        raise ValueError(f"{path}: a face refers to a vertex that does not exist")
    return v, t


def write_obj(path: str | Path, mesh: ConvexMesh, header: str) -> None:
    """The mesh as OBJ text, every comment line of `header` first; 9 significant digits (below
    1 nm at these sizes)."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in mesh.vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.faces]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def convex_hull(vertices: np.ndarray) -> ConvexMesh:
    """The hull's own vertices (in input order) and its triangles turned outward (qhull)."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(vertices)
    faces = hull.simplices.copy()
    t = vertices[faces]
    normals = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    inward = np.einsum("ij,ij->i", normals, hull.equations[:, :3]) < 0
    faces[inward] = faces[inward][:, ::-1]
    used = np.unique(faces)
    index = np.full(len(vertices), -1, dtype=np.int64)
    index[used] = np.arange(len(used))
    return ConvexMesh(vertices[used], index[faces])


# Models made at run time (objects of one's own, `scene.mesh_objects`), by a name that is unique to
# their content: consumers cache by name.
_REGISTERED: dict[str, ConvexMesh] = {}


def register_convex_model(name: str, mesh: ConvexMesh) -> None:
    mesh.vertices.setflags(write=False)
    mesh.faces.setflags(write=False)
    _REGISTERED[name] = mesh


def convex_model(name: str) -> ConvexMesh:
    """The model `name`: registered at run time, or shipped (file name in this folder, read once);
    arrays are read-only."""
    registered = _REGISTERED.get(name)
    return registered if registered is not None else _shipped_model(name)


@functools.cache
def _shipped_model(name: str) -> ConvexMesh:
    path = MODELS_DIR / name
    if path.parent != MODELS_DIR or not path.is_file():
        raise FileNotFoundError(f"no object model {name!r} in {MODELS_DIR}")
    vertices, faces = read_obj(path)
    vertices.setflags(write=False)
    faces.setflags(write=False)
    return ConvexMesh(vertices, faces)
