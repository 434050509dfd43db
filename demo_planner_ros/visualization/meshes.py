"""Triangle meshes of what the viewer draws, from coal geometries.

Every convex geometry (box, sphere, cylinder, capsule, convex hull: the scene's collision shapes,
whatever kind the scene module gives them, and the robots' visual primitives) is drawn as the convex
hull of points on its surface, so one code path covers all of them; the robots' visual triangle meshes
are decimated to a face budget (quadric decimation, fast-simplification).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin
from scipy.spatial import ConvexHull

from demo_planner_ros.scene.collision import coal_geometry
from demo_planner_ros.scene.package_paths import package_dirs
from demo_planner_ros.scene.robots import robot_spec, robot_urdf
from demo_planner_ros.scene.types import Shape

# Faces kept per visual mesh of a robot link. 1500 keeps the Panda's silhouettes (fingers, joint
# caps) recognisable and its 11 meshes at 0.41 MB of the page (135k faces undecimated: 3.6 MB).
MAX_LINK_FACES = 1500
ROUND_SEGMENTS = 24          # points around a cylinder, sphere or capsule


@dataclass(frozen=True)
class TriangleMesh:
    vertices: np.ndarray     # (n, 3) float32, in the owner's frame
    faces: np.ndarray        # (m, 3) uint32, counter-clockwise seen from outside

    @property
    def num_faces(self) -> int:
        return len(self.faces)


@dataclass(frozen=True)
class RobotVisual:
    """One visual geometry of a robot: the mesh in its joint frame and its URDF colour."""

    name: str
    parent_joint: int
    placement: pin.SE3       # geometry in its parent joint's frame
    mesh: TriangleMesh
    color: tuple[float, float, float, float]


def _ring(radius_x: float, radius_y: float, z: float) -> np.ndarray:
    a = np.linspace(0.0, 2 * np.pi, ROUND_SEGMENTS, endpoint=False)
    return np.column_stack([radius_x * np.cos(a), radius_y * np.sin(a), np.full_like(a, z)])


def _sphere_points(radius: float, z_offset: float = 0.0, hemisphere: int = 0) -> np.ndarray:
    """Latitude rings of a sphere (hemisphere +1 / -1: only the upper / lower half)."""
    rows = []
    for lat in np.linspace(-np.pi / 2, np.pi / 2, ROUND_SEGMENTS // 2 + 1):
        if hemisphere * lat < 0:
            continue
        rows.append(_ring(radius * np.cos(lat), radius * np.cos(lat), z_offset + radius * np.sin(lat)))
    return np.vstack(rows)


def _surface_points(geometry: coal.CollisionGeometry) -> np.ndarray:
    if isinstance(geometry, coal.Box):
        half = np.asarray(geometry.halfSide, dtype=float)
        return np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
    if isinstance(geometry, coal.Sphere):
        return _sphere_points(geometry.radius)
    if isinstance(geometry, coal.Capsule):
        h = geometry.halfLength
        return np.vstack([_sphere_points(geometry.radius, h, 1), _sphere_points(geometry.radius, -h, -1)])
    if isinstance(geometry, coal.Cylinder):
        r, h = geometry.radius, geometry.halfLength
        return np.vstack([_ring(r, r, h), _ring(r, r, -h)])
    if isinstance(geometry, coal.ConvexBase):
        return np.array(geometry.points(), dtype=float).reshape(-1, 3)
    raise ValueError(f"no mesh for a {type(geometry).__name__}")


def convex_mesh(points: np.ndarray) -> TriangleMesh:
    """The convex hull of points, faces oriented outwards."""
    points = np.asarray(points, dtype=float)
    hull = ConvexHull(points)
    faces = hull.simplices.copy()
    a, b, c = (points[faces[:, k]] for k in range(3))
    inward = np.einsum("ij,ij->i", np.cross(b - a, c - a), hull.equations[:, :3]) < 0
    faces[inward] = faces[inward][:, ::-1]
    return TriangleMesh(points.astype(np.float32), faces.astype(np.uint32))


def decimated(vertices: np.ndarray, faces: np.ndarray, max_faces: int) -> TriangleMesh:
    import fast_simplification

    vertices = np.asarray(vertices, dtype=np.float32)
    faces = np.asarray(faces, dtype=np.int64)
    if len(faces) > max_faces:
        vertices, faces = fast_simplification.simplify(vertices, faces, target_reduction=1 - max_faces / len(faces))
    return TriangleMesh(np.asarray(vertices, dtype=np.float32), np.asarray(faces, dtype=np.uint32))


def geometry_mesh(geometry: coal.CollisionGeometry, max_faces: int = MAX_LINK_FACES) -> TriangleMesh:
    """Triangles of a coal geometry: triangle meshes decimated, convex ones as their hull."""
    if isinstance(geometry, coal.BVHModelBase):
        vertices = np.array(geometry.vertices(), dtype=float).reshape(-1, 3)
        faces = np.array([[t[0], t[1], t[2]] for t in (geometry.tri_indices(i) for i in range(geometry.num_tris))])
        return decimated(vertices, faces, max_faces)
    return convex_mesh(_surface_points(geometry))


def shape_mesh(shape: Shape) -> TriangleMesh:
    """Mesh of a scene shape in its owner's frame (the shape's placement applied)."""
    mesh = geometry_mesh(coal_geometry(shape))
    m = shape.placement
    vertices = mesh.vertices.astype(float) @ m.rotation.T + m.translation
    return TriangleMesh(vertices.astype(np.float32), mesh.faces)


def robot_visuals(robot_name: str) -> tuple[pin.Model, tuple[RobotVisual, ...]]:
    """The robot's URDF model at identity base pose and its visual geometries, meshed (cached per
    description). package:// meshes resolve through `scene.package_paths` (--mesh-path,
    AMENT_PREFIX_PATH, ROS_PACKAGE_PATH, example-robot-data); a description's are files already."""
    spec = robot_spec(robot_name)
    return _robot_visuals(spec.name, spec.digest)


@functools.cache
def _robot_visuals(robot_name: str, digest: str) -> tuple[pin.Model, tuple[RobotVisual, ...]]:
    urdf = robot_urdf(robot_name)
    model = pin.buildModelFromXML(urdf)
    try:
        visual = pin.buildGeomFromUrdfString(model, urdf, pin.VISUAL, package_dirs=[str(p) for p in package_dirs()])
    except (RuntimeError, ValueError) as exc:
        raise ValueError(f"robot {robot_name}: its visual meshes cannot be loaded ({exc}); give their "
                         "package folders with --mesh-path, AMENT_PREFIX_PATH or ROS_PACKAGE_PATH") from None
    out = []
    for g in visual.geometryObjects:
        # coal's mesh loader has applied the URDF mesh scale already.
        out.append(RobotVisual(g.name, int(g.parentJoint), g.placement.copy(), geometry_mesh(g.geometry),
                               tuple(float(c) for c in g.meshColor)))
    return model, tuple(out)
