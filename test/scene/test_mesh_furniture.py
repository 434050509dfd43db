"""Furniture of one's own: a mesh + an SRDF with HPP <contact> supports. A table made of boxes is its
parts' hulls (the space under its top stays free); a part that is not convex is cut by CoACD and the
cuts contain it; bad SRDFs and task entries are refused naming them; and shelf_1 with its table
replaced by a mesh table plans, and the path passes `validate`."""

from __future__ import annotations

import json

import coal
import numpy as np
import pinocchio as pin
import pytest
import yaml

from demo_planner_ros.cli import main as cli_main
from demo_planner_ros.scene.collision import coal_geometry
from demo_planner_ros.scene.mesh_furniture import connected_parts, mesh_furniture
from demo_planner_ros.scene.mesh_objects import ObjectModelError
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import TASKS_DIR, TaskError, load_task, task_from_dict

# The table: a 1.5 x 1.1 m top 3 cm thick, its top face at z = 0 (the frame of the built-in table),
# on four 5 cm legs set 2 cm in from the edges, 0.75 m high in all.
TOP = ((-0.75, 0.75), (-0.55, 0.55), (-0.03, 0.0))
LEGS = [((sx * 0.68 - 0.025, sx * 0.68 + 0.025), (sy * 0.48 - 0.025, sy * 0.48 + 0.025), (-0.75, -0.03))
        for sx in (-1, 1) for sy in (-1, 1)]
SURFACE_SRDF = """<robot name="mesh_table">
  <contact name="table_surface">
    <link name="base_link"/>
    <point>-0.75 -0.55 0  0.75 -0.55 0  0.75 0.55 0  -0.75 0.55 0</point>
    <shape>4 0 1 2 3</shape>
  </contact>
</robot>
"""


def box_mesh(x, y, z) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned box, triangles counter-clockwise seen from outside."""
    v = np.array([[x[i & 1], y[(i >> 1) & 1], z[(i >> 2) & 1]] for i in range(8)], dtype=float)
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    return v, np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])


def write_obj(path, meshes) -> None:
    lines, offset = [], 1
    for v, f in meshes:
        lines += [f"v {x} {y} {z}" for x, y, z in v]
        lines += [f"f {a + offset} {b + offset} {c + offset}" for a, b, c in f]
        offset += len(v)
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture
def table_files(tmp_path):
    mesh, srdf = tmp_path / "table.obj", tmp_path / "table.srdf"
    write_obj(mesh, [box_mesh(*TOP)] + [box_mesh(*leg) for leg in LEGS])
    srdf.write_text(SURFACE_SRDF)
    return mesh, srdf


def _inside(made, pose: pin.SE3, point) -> bool:
    """Whether a point lies in one of the furniture's collision pieces (a 1 mm sphere there collides)."""
    piece = made.piece("t", pose)
    ball = coal.Sphere(0.001)
    where = pin.SE3(np.eye(3), np.asarray(point, dtype=float))
    return any(coal.collide(coal_geometry(s), s.placement, ball, where, coal.CollisionRequest(), coal.CollisionResult())
               for s in piece.shapes)


def test_a_table_of_boxes_is_its_parts_hulls(table_files):
    made = mesh_furniture("box_table", *table_files)
    assert (made.parts, made.decomposed, len(made.models)) == (5, 0, 5)
    pose = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.75]))
    assert _inside(made, pose, [0.0, 0.0, 0.74])           # the top
    assert _inside(made, pose, [0.68, 0.48, 0.3])          # a leg
    assert not _inside(made, pose, [0.0, 0.0, 0.3])        # under the top: free (one hull would fill it)
    piece = made.piece("t", pose)
    (surface,) = piece.surfaces
    assert surface.name == "table_surface"
    np.testing.assert_allclose(surface.polygons[0][:, 2], 0.75)


def test_a_part_that_is_not_convex_is_cut_and_the_cuts_contain_it(tmp_path):
    """One L-shaped block (a corner bench): CoACD cuts it; every point of its surface lies in a cut,
    and the L's notch stays free."""
    ring = np.array([[0.1, 0.1], [0.1, 0.4], [0.0, 0.4], [0.0, 0.0], [0.4, 0.0], [0.4, 0.1]])
    n = len(ring)
    v = np.array([[x, y, z] for z in (0.0, 0.3) for x, y in ring])
    f = [(0, k + 1, k) for k in range(1, n - 1)] + [(n, n + k, n + k + 1) for k in range(1, n - 1)]
    for k in range(n):
        a, b = k, (k + 1) % n
        f += [(a, b, n + b), (a, n + b, n + a)]
    mesh = tmp_path / "bench.obj"
    write_obj(mesh, [(v, np.array(f))])
    srdf = tmp_path / "bench.srdf"
    srdf.write_text('<robot name="bench"><contact name="seat"><link name="base_link"/>'
                    "<point>0 0 0.3  0.4 0 0.3  0.4 0.1 0.3  0 0.1 0.3</point><shape>4 0 1 2 3</shape>"
                    "</contact></robot>")
    made = mesh_furniture("corner_bench", mesh, srdf)
    assert made.decomposed == 1 and len(made.models) >= 2
    identity = pin.SE3.Identity()
    rng = np.random.default_rng(0)
    triangles = v[np.array(f)]
    for t in triangles[rng.choice(len(triangles), 12, replace=False)]:
        assert _inside(made, identity, rng.dirichlet([1, 1, 1]) @ t)
    assert not _inside(made, identity, [0.3, 0.3, 0.15])     # the notch


def test_connected_parts_weld_repeated_corners():
    v, f = box_mesh((0, 1), (0, 1), (0, 1))
    soup = v[f].reshape(-1, 3)                              # STL-like: every triangle its own corners
    ((pv, pf),) = connected_parts(soup, np.arange(len(soup)).reshape(-1, 3))
    assert len(pv) == 8 and len(pf) == 12


@pytest.mark.parametrize("srdf, message", [
    ("<robot name='t'/>", r"no <contact> element: nothing could be placed"),
    (SURFACE_SRDF.replace("4 0 1 2 3", "4 0 1 2 7"), r"<shape> entry 0 is not a count >= 3"),
    (SURFACE_SRDF.replace("0.55 0  -0.75 0.55 0", "0.55 0.1  -0.75 0.55 0"), r"polygon 0: not planar"),
    (SURFACE_SRDF.replace("-0.75 -0.55 0  0.75 -0.55 0  0.75 0.55 0  -0.75 0.55 0",
                          "0 0 0  1 0 0  1 0 1  0 0 1"), r"polygon 0: its normal .* is not upward"),
    (SURFACE_SRDF.replace("4 0 1 2 3", "3 0 0 1"), r"polygon 0: degenerate"),
    ("<robot", r"SRDF does not parse"),
])
def test_bad_furniture_srdfs_are_refused_naming_the_element(table_files, srdf, message):
    mesh, path = table_files
    path.write_text(srdf)
    with pytest.raises(ObjectModelError, match=message):
        mesh_furniture("bad_table", mesh, path)


def test_a_clockwise_support_is_turned_to_face_up(table_files):
    mesh, srdf = table_files
    srdf.write_text(SURFACE_SRDF.replace("4 0 1 2 3", "4 3 2 1 0"))
    (surface,) = mesh_furniture("cw_table", mesh, srdf).surfaces
    polygon = surface.polygons[0]
    assert np.cross(polygon[1] - polygon[0], polygon[2] - polygon[1])[2] > 0


def _shelf_1_with_a_mesh_table(tmp_path, table_files) -> dict:
    data = yaml.safe_load((TASKS_DIR / "shelf_1.yaml").read_text())
    data["demonstration"] = str((TASKS_DIR / data["demonstration"]).resolve())
    table = data["furniture"][0]
    assert table["id"] == "table"
    data["furniture"][0] = {"id": "table", "type": "my_table", "mesh": table_files[0].name,
                            "srdf": table_files[1].name, "pose": table["pose"]}
    return data


def test_task_entries_of_mesh_furniture_are_checked(tmp_path, table_files):
    data = _shelf_1_with_a_mesh_table(tmp_path, table_files)
    for change, message in (
            ({"type": "table"}, r"furniture\[0\]: furniture kind 'table' is a built-in one's"),
            ({"params": {"desk_size": [1, 1, 1]}}, r"furniture\[0\]\.params: a mesh furniture takes none"),
            ({"srdf": "none.srdf"}, r"furniture\[0\]: .*none\.srdf"),
            ({"scale": -1}, r"furniture\[0\]\.scale: expected a positive number"),
            ({"mesh": None}, r"furniture\[0\]\.mesh: expected str")):
        entry = {**data["furniture"][0], **change}
        with pytest.raises(TaskError, match=message):
            task_from_dict({**data, "furniture": [entry, *data["furniture"][1:]]}, tmp_path / "task.yaml")
    task = task_from_dict(data, tmp_path / "task.yaml")
    assert task.to_dict()["furniture"][0]["mesh"] == "table.obj"


def test_an_object_on_a_mesh_table_plans_and_validates(tmp_path, table_files, capsys):
    """shelf_1 with its table a mesh of one's own: the cracker box starts on the mesh's contact
    surface, the Panda carries it to the shelf, and `validate` passes the saved path."""
    task_path = tmp_path / "shelf_1_mesh_table.yaml"
    task_path.write_text(yaml.safe_dump(_shelf_1_with_a_mesh_table(tmp_path, table_files)))
    scene = Scene(load_task(task_path), "panda")
    table = next(p for p in scene.furniture if p.name == "table")
    assert table.kind == "my_table" and all(s.kind == "convex" for s in table.shapes)
    assert set(scene.support_surfaces()) >= {"table", "shelf"}
    path = tmp_path / "path.json"
    assert cli_main(["plan", "--task", str(task_path), "--robot", "panda", "--seed", "1", "--save-path",
                     str(path), "--max-time", "60"]) == 0
    saved = json.loads(path.read_text())
    assert [s["action"] for s in saved["steps"]].count("grasp") == 1
    capsys.readouterr()
    assert cli_main(["validate", str(path)]) == 0
    assert capsys.readouterr().out.startswith("valid:")
