"""Objects of one's own: a mesh (OBJ, STL or DAE) and an SRDF with HPP's `<handle>` and `<contact>`
elements, which is how the benchmark's YCB-V objects come, made into an `ObjectType`.

Collision model: as the shipped YCB-V models (tools/derive_object_models.py), the convex hull of the
mesh, which contains it. Where the hull blocks a handle that the mesh leaves free (our Franka hand,
fingers open, on the handle collides with the hull and not with the mesh), the mesh is cut into
convex parts with CoACD instead, and the parts' hulls are the model. A handle the model still
blocks is kept (the planner's IK finds it in collision and uses another), and reported.

SRDF reading (gtamp_facts.md): `<position>` is `x y z qw qx qy qz` (scalar first) or the attribute
forms; `<contact>` lists `<point>` triples and a `<shape>` of (count, vertex indices...) per
polygon, counter-clockwise seen from outside. Positions and points are in the object's frame, in
metres; `scale` applies to the mesh only (the YCB-V meshes are in millimetres: 0.001).
"""

from __future__ import annotations

import concurrent.futures
import functools
import hashlib
import multiprocessing
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from demo_planner_ros.input_files import MIB, InputFileError, check_regular_file, read_regular_file
from demo_planner_ros.scene.object_models import ConvexMesh, convex_hull, read_obj, register_convex_model
from demo_planner_ros.scene.objects import GRIPPER_CLEARANCE, ordered_outward
from demo_planner_ros.scene.types import ContactSurface, Handle, ObjectType, Shape

MESH_SUFFIXES = (".obj", ".stl", ".dae")
MAX_MESH_BYTES = 64 * MIB       # the YCB-V meshes are 1.4-1.7 MB
MAX_SRDF_BYTES = 1 * MIB
# CoACD's concavity threshold and seed: the ones tools/derive_object_models.py measured with; its
# other settings at their defaults (a U of three boxes: 11-17 s on this machine, 3 parts).
COACD_OPTIONS = {"threshold": 0.05, "seed": 0}


class ObjectModelError(ValueError):
    """An object mesh or SRDF that cannot be used; the message names the file and element."""


@dataclass(frozen=True)
class MeshObject:
    """What was made: the type, and which handles the single hull blocked / the model still blocks."""

    object_type: ObjectType
    parts: int
    blocked_by_hull: tuple[str, ...]
    blocked: tuple[str, ...]


def read_mesh(path: Path, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """(vertices * scale, triangles) of an OBJ (our reader) or STL/DAE (coal's assimp loader)."""
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ObjectModelError(f"{path}: mesh format {path.suffix or '(none)'} is not one of "
                               f"{', '.join(MESH_SUFFIXES)}")
    try:
        check_regular_file("mesh", path, MAX_MESH_BYTES)
    except InputFileError as exc:
        raise ObjectModelError(str(exc)) from None
    try:
        if path.suffix.lower() == ".obj":
            vertices, faces = read_obj(path, scale)
        else:
            bvh = coal.MeshLoader().load(str(path), np.full(3, float(scale)))
            vertices = np.array(bvh.vertices(), dtype=float).reshape(-1, 3)
            faces = np.array([[bvh.tri_indices(k)[i] for i in range(3)] for k in range(bvh.num_tris)],
                             dtype=np.int64).reshape(-1, 3)
    except (ValueError, RuntimeError, UnicodeDecodeError) as exc:
        raise ObjectModelError(f"{path}: cannot read the mesh: {exc}") from None
    if len(vertices) < 4 or len(faces) < 4 or not np.all(np.isfinite(vertices)):
        raise ObjectModelError(f"{path}: not a solid mesh ({len(vertices)} vertices, {len(faces)} triangles)")
    return vertices, faces


def _position(el: ET.Element, what: str) -> pin.SE3:
    from demo_planner_ros.scene.description import DescriptionError, srdf_position

    try:
        return srdf_position(el, what)
    except DescriptionError as exc:
        raise ObjectModelError(str(exc)) from None


def read_srdf(path: Path) -> ET.Element:
    """The root element of an SRDF file (ObjectModelError naming the file)."""
    try:
        return ET.fromstring(read_regular_file("srdf", path, MAX_SRDF_BYTES).decode("utf-8"))
    except InputFileError as exc:
        raise ObjectModelError(str(exc)) from None
    except (UnicodeDecodeError, ET.ParseError) as exc:
        raise ObjectModelError(f"{path}: SRDF does not parse: {exc}") from None


def contact_polygons(contact: ET.Element, where: str) -> list[np.ndarray]:
    """The polygons of an HPP `<contact>`: its `<point>` triples picked by the `<shape>`'s (count,
    indices...) entries, as listed."""
    try:
        points = np.array([float(t) for t in (contact.findtext("point") or "").split()])
        shape = [int(t) for t in (contact.findtext("shape") or "").split()]
    except ValueError as exc:
        raise ObjectModelError(f"{where}: <point>/<shape> must be numbers: {exc}") from None
    if len(points) % 3:
        raise ObjectModelError(f"{where}: <point> holds {len(points)} numbers, not x y z triples")
    points = points.reshape(-1, 3)
    polygons, i = [], 0
    while i < len(shape):
        n = shape[i]
        indices = shape[i + 1:i + 1 + n]
        if n < 3 or len(indices) != n or min(indices) < 0 or max(indices) >= len(points):
            raise ObjectModelError(f"{where}: <shape> entry {len(polygons)} is not a count >= 3 and that many "
                                   f"indices of its {len(points)} points")
        polygons.append(points[indices])
        i += 1 + n
    if not polygons:
        raise ObjectModelError(f"{where}: no polygon in <shape>")
    return polygons


def read_object_srdf(path: Path) -> tuple[str, tuple[Handle, ...], ContactSurface]:
    """(name, handles, contact surface) of an object SRDF."""
    root = read_srdf(path)
    handles = []
    for k, el in enumerate(root.findall("handle")):
        name = el.get("name") or f"handle{k}"
        what = f"{path.name}: <handle name={name!r}>"
        position = el.find("position")
        if position is None:
            raise ObjectModelError(f"{what}: needs a <position>")
        try:
            clearance = float(el.get("clearance", "nan"))
        except ValueError:
            clearance = float("nan")
        if not np.isfinite(clearance) or clearance <= 0:
            raise ObjectModelError(f"{what}: clearance {el.get('clearance')!r} is not a positive number")
        handles.append(Handle(name, _position(position, f"{what} <position>"), clearance))
    if not handles:
        raise ObjectModelError(f"{path.name}: no <handle> element: the gripper could not hold it")
    contact = root.find("contact")
    if contact is None:
        raise ObjectModelError(f"{path.name}: no <contact> element: the object could not be placed")
    polygons = contact_polygons(contact, f"{path.name}: <contact name={contact.get('name')!r}>")
    surface = ContactSurface(contact.get("name") or "surface",
                             tuple(_frozen(ordered_outward(p, (0.0, 0.0, 0.0))) for p in polygons))
    return root.get("name") or path.stem, tuple(handles), surface


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def mesh_bvh(vertices: np.ndarray, faces: np.ndarray) -> coal.BVHModelOBBRSS:
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(faces), len(vertices))
    bvh.addVertices(np.asarray(vertices, dtype=float))
    bvh.addTriangles(np.asarray(faces, dtype=np.int32))
    bvh.endModel()
    return bvh


def coal_convex(mesh: ConvexMesh) -> coal.ConvexBase:
    points = coal.StdVec_Vec3s()
    for p in mesh.vertices:
        points.append(np.asarray(p, dtype=float))
    return coal.Convex.convexHull(points, False, "")


def hand_in_gripper_frame(robot=None, fingers: float | None = None) -> list[tuple[coal.CollisionGeometry, pin.SE3]]:
    """A robot's hand geometries in its gripper frame, the fingers open or at `fingers`; by default
    our Franka hand's, from the Panda model."""
    from demo_planner_ros.scene.robots import load_robot

    robot = robot if robot is not None else load_robot("panda")
    q = robot.start_configuration(fingers_open=True)
    if fingers is not None:
        q[list(robot.finger_q_indices)] = fingers
    data, gdata = robot.model.createData(), robot.collision_model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, robot.collision_model, gdata)
    gripper = data.oMf[robot.gripper_frame_id]
    return [(robot.collision_model.geometryObjects[i].geometry, gripper.actInv(gdata.oMg[i]))
            for i in robot.hand_geometry_ids]


def hand_collides(hand, geometries: list[coal.CollisionGeometry], handle: pin.SE3) -> bool:
    for part, in_gripper in hand:
        for geometry in geometries:
            result = coal.CollisionResult()
            if coal.collide(part, handle * in_gripper, geometry, pin.SE3.Identity(), coal.CollisionRequest(), result):
                return True
    return False


def _run_coacd(vertices: np.ndarray, faces: np.ndarray, options: dict) -> list[np.ndarray]:
    import coacd

    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(vertices, faces), **options)
    return [np.asarray(v, dtype=float) for v, _ in parts]


def decompose(vertices: np.ndarray, faces: np.ndarray) -> list[ConvexMesh]:
    """Convex parts of a mesh (CoACD), each as its own hull. CoACD runs in a process of its own: it
    can crash on a mesh it does not expect (a segmentation fault on touching boxes with its
    preprocessing off), which must not take the caller (the planner node) with it."""
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=1, mp_context=context) as pool:
        try:
            parts = pool.submit(_run_coacd, np.asarray(vertices, float), np.asarray(faces, np.int32),
                                dict(COACD_OPTIONS)).result()
        except concurrent.futures.process.BrokenProcessPool:
            raise ObjectModelError("the convex decomposition (CoACD) crashed on this mesh") from None
        except Exception as exc:  # noqa: BLE001 - whatever CoACD raises, named
            raise ObjectModelError(f"the convex decomposition (CoACD) failed: {exc}") from None
    if not parts:
        raise ObjectModelError("the convex decomposition (CoACD) gave no part")
    return [convex_hull(v) for v in parts]


def mesh_object(type_id: str, mesh_path: Path, srdf_path: Path, scale: float = 1.0) -> MeshObject:
    """The ObjectType of a mesh + SRDF (its convex models registered under names unique to them)."""
    if not (np.isfinite(scale) and scale > 0):
        raise ObjectModelError(f"scale {scale!r} must be a positive number")
    vertices, faces = read_mesh(Path(mesh_path), scale)
    _name, handles, contact = read_object_srdf(Path(srdf_path))
    hull = convex_hull(vertices)
    usable = [h for h in handles if h.clearance <= GRIPPER_CLEARANCE + 1e-12]
    hand = hand_in_gripper_frame()
    mesh = mesh_bvh(vertices, faces)
    free_with_mesh = {h.name for h in usable if not hand_collides(hand, [mesh], h.placement)}
    hull_blocks = tuple(h.name for h in usable
                        if h.name in free_with_mesh and hand_collides(hand, [coal_convex(hull)], h.placement))
    models = [hull]
    if hull_blocks:
        models = decompose(vertices, faces)
    geometries = [coal_convex(m) for m in models]
    blocked = tuple(h.name for h in usable if h.name in free_with_mesh and hand_collides(hand, geometries, h.placement))
    digest = hashlib.sha256(vertices.tobytes() + faces.tobytes()).hexdigest()[:16]
    shapes = []
    for k, model in enumerate(models):
        name = f"{type_id}-{digest}-{k}"
        register_convex_model(name, model)
        shapes.append(Shape("base_link" if len(models) == 1 else f"part_{k}", "convex", (), model=name))
    lo = np.min([m.vertices.min(axis=0) for m in models], axis=0)
    hi = np.max([m.vertices.max(axis=0) for m in models], axis=0)
    half = tuple(float(v) for v in np.maximum(np.abs(lo), np.abs(hi)))
    object_type = ObjectType(type_id=type_id, shapes=tuple(shapes), handles=handles, contact=contact,
                             half_extents=half)  # type: ignore[arg-type]
    return MeshObject(object_type, len(models), hull_blocks, blocked)


@functools.lru_cache(maxsize=64)
def _cached(type_id: str, mesh_path: str, srdf_path: str, scale: float, stamps: tuple) -> MeshObject:
    return mesh_object(type_id, Path(mesh_path), Path(srdf_path), scale)


def file_stamps(*paths: str) -> tuple[tuple[int, int], ...]:
    """(size, mtime) of each file: what a cache of models made from them is keyed by."""
    stamps = []
    for path in paths:
        try:
            info = Path(path).stat()
        except OSError as exc:
            raise ObjectModelError(f"{path}: {exc.strerror or exc}") from None
        stamps.append((info.st_size, info.st_mtime_ns))
    return tuple(stamps)


def mesh_object_cached(type_id: str, mesh_path: str, srdf_path: str, scale: float) -> MeshObject:
    """`mesh_object`, made once per process for files unchanged since (size and mtime)."""
    return _cached(type_id, mesh_path, srdf_path, scale, file_stamps(mesh_path, srdf_path))
