"""The YCB-V collision models against the benchmark's own meshes (data/gtamp/ycbv/meshes)."""

from __future__ import annotations

import functools
import subprocess
import sys
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest

from demo_planner_ros.scene.collision import coal_geometry
from demo_planner_ros.scene.mesh_objects import hand_in_gripper_frame
from demo_planner_ros.scene.object_models import ConvexMesh, convex_model, read_obj
from demo_planner_ros.scene.objects import grasp_width, object_type
from demo_planner_ros.scene.robots import load_robot
from demo_planner_ros.scene.types import Shape

ROOT = Path(__file__).resolve().parents[2]
MESHES = ROOT / "data" / "gtamp" / "ycbv" / "meshes"
NUMBERS = ("02", "03", "05", "12")
CONSERVATIVE_TOLERANCE = 1e-4   # m: no mesh vertex may lie further outside the model


@functools.cache
def _mesh(number: str) -> tuple[np.ndarray, np.ndarray]:
    return read_obj(MESHES / f"obj_0000{number}.obj", 0.001)


def _model(number: str) -> ConvexMesh:
    (shape,) = object_type(f"YCBV_{number}").shapes
    assert shape.kind == "convex" and shape.placement.isIdentity()
    return convex_model(shape.model)


@pytest.mark.parametrize("number", NUMBERS)
def test_no_mesh_vertex_lies_outside_the_model(number):
    vertices, _ = _mesh(number)
    assert len(vertices) > 8000                        # the real mesh, not a stand-in
    normals, offsets = _model(number).halfspaces()
    outside = vertices @ normals.T - offsets           # signed distance to every facet plane
    assert outside.max() < CONSERVATIVE_TOLERANCE, f"{outside.max() * 1e3:.3f} mm outside"


@pytest.mark.parametrize("number", NUMBERS)
def test_model_is_the_tight_hull_closed_and_outward(number):
    vertices, _ = _mesh(number)
    model = _model(number)
    # Every model vertex is a mesh vertex (to the 9 digits of the file): nothing is added around it.
    nearest = np.array([np.min(np.linalg.norm(vertices - v, axis=1)) for v in model.vertices])
    assert nearest.max() < 1e-8
    # Outward triangles of a closed solid: positive volume, every vertex inside every facet plane.
    t = model.triangles
    volume = np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6
    assert volume > 0
    normals, offsets = model.halfspaces()
    assert (model.vertices @ normals.T - offsets).max() < 1e-9
    assert len(model.feature_edges(0.0)) * 2 == 3 * len(model.faces)


def test_shipped_models_are_what_the_tool_derives():
    done = subprocess.run([sys.executable, str(ROOT / "tools" / "derive_object_models.py"), "--check",
                           "--no-table"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def test_coal_collides_the_model_not_a_box():
    # A 1 mm sphere just outside / just inside the hull along +x, and at the box corner the mesh
    # does not fill (the old box of the mustard bottle's extents held it).
    number = "05"
    model = _model(number)
    geometry = coal_geometry(object_type(f"YCBV_{number}").shapes[0])
    at = model.vertices[np.argmax(model.vertices[:, 0])]
    sphere = coal.Sphere(0.001)

    def hits(point) -> bool:
        return coal.collide(sphere, pin.SE3(np.eye(3), np.asarray(point, float)), geometry, pin.SE3.Identity(),
                            coal.CollisionRequest(), coal.CollisionResult())

    assert not hits(at + [0.0012, 0, 0]) and hits(at + [0.0008, 0, 0]) and hits(at - [0.01, 0, 0])
    hi = model.vertices.max(axis=0)
    corner = np.array([hi[0], hi[1], hi[2]]) - 0.002
    assert not hits(corner)



@pytest.mark.parametrize("holding", [False, True])
def test_hand_fits_every_handle_the_benchmark_mesh_leaves_free(holding):
    # Facts sheet 7.1: gripper frame on the handle, fingers at 0.04, the hand collides with the real
    # mesh only on the mustard bottle's handleZmy (the palm hits it). The model keeps that verdict,
    # and so do the fingers closed to hold the object (half the grasp width each).
    robot = load_robot("panda")
    blocked = []
    for number in NUMBERS:
        obj = object_type(f"YCBV_{number}")
        geometry = coal_geometry(obj.shapes[0])
        for handle in obj.handles:
            fingers = grasp_width(obj, handle) / 2 if holding else robot.spec.finger_open
            hand = hand_in_gripper_frame(robot, fingers)
            assert len(hand) == 3
            if any(coal.collide(part, handle.placement * in_gripper, geometry, pin.SE3.Identity(),
                                coal.CollisionRequest(), coal.CollisionResult()) for part, in_gripper in hand):
                blocked.append(f"{number}/{handle.name}")
    assert blocked == ["05/handleZmy"]


def test_convex_shape_needs_a_model_file(tmp_path):
    with pytest.raises(ValueError, match="model file"):
        Shape("s", "convex", ())
    with pytest.raises(ValueError, match="model file"):
        Shape("s", "box", (1, 1, 1), model="ycbv_02.obj")
    with pytest.raises(FileNotFoundError, match="no object model"):
        convex_model("../objects.py")
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nf 1 2 3\n")
    with pytest.raises(ValueError, match="vertex that does not exist"):
        read_obj(bad)
