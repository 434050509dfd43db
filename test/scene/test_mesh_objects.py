"""Objects of one's own from a mesh and an HPP SRDF: the YCB-V tomato soup can (obj_000004, which
the package ships no model of) end to end through synth, plan and validate; a U-shaped object whose
one hull blocks its handle, cut into convex parts; and the refusals, each naming the file and
element."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from demo_planner_ros.cli import main as cli_main
from demo_planner_ros.scene import mesh_objects
from demo_planner_ros.scene.mesh_objects import ObjectModelError, mesh_object, read_mesh
from demo_planner_ros.scene.object_models import convex_model
from demo_planner_ros.scene.task import TASKS_DIR, TaskError, load_task, task_from_dict

ROOT = Path(__file__).resolve().parents[2]
YCBV = ROOT / "data" / "gtamp" / "ycbv"
SOUP_MESH, SOUP_SRDF = YCBV / "meshes" / "obj_000004.obj", YCBV / "srdf" / "obj_000004.srdf"


def _inside(points: np.ndarray, models: list, tolerance: float) -> np.ndarray:
    """Whether each point lies within `tolerance` of the inside of at least one model."""
    inside = np.zeros(len(points), dtype=bool)
    for model in models:
        normals, offsets = model.halfspaces()
        inside |= (points @ normals.T - offsets).max(axis=1) <= tolerance
    return inside


def test_the_soup_can_from_its_mesh_and_srdf():
    made = mesh_object("soup_test", SOUP_MESH, SOUP_SRDF, scale=0.001)
    t = made.object_type
    assert made.parts == 1 and made.blocked_by_hull == () and made.blocked == ()
    vertices, _ = read_mesh(SOUP_MESH, 0.001)
    assert _inside(vertices, [convex_model(t.shapes[0].model)], 1e-9).all()      # the hull contains the mesh
    np.testing.assert_allclose(t.half_extents, [0.0339, 0.0339, 0.0510], atol=1e-4)
    assert [h.name for h in t.handles][:2] == ["handleZpx", "handleZmx"] and len(t.handles) == 8
    # <position> is x y z qw qx qy qz: handleZpx turns the approach (x) onto -z, a grasp from above.
    np.testing.assert_allclose(t.handle("handleZpx").placement.rotation[:, 0], [0, 0, -1], atol=1e-6)
    bottom = [p for p in t.contact.polygons if p[0, 2] < 0][0]
    normal = np.cross(bottom[1] - bottom[0], bottom[2] - bottom[0])
    assert normal[2] < 0 and np.allclose(bottom[:, 2], -0.052)           # outward: down


def _u_shape(path: Path) -> None:
    """Two 2 x 2 x 10 cm posts 12 cm apart on a 14 cm bar: a hull fills the gap between them."""
    boxes = [((-0.07, -0.01, 0.0), (-0.05, 0.01, 0.12)), ((0.05, -0.01, 0.0), (0.07, 0.01, 0.12)),
             ((-0.05, -0.01, 0.0), (0.05, 0.01, 0.02))]
    lines, n = [], 0
    quads = ((0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3))
    for lo, hi in boxes:
        corners = [(x, y, z) for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        lines += [f"v {x} {y} {z}" for x, y, z in corners]
        for a, b, c, d in quads:
            lines += [f"f {n + a + 1} {n + b + 1} {n + c + 1}", f"f {n + a + 1} {n + c + 1} {n + d + 1}"]
        n += 8
    path.write_text("\n".join(lines) + "\n")


U_SRDF = """<robot name="u_shape">
  <handle name="handlePost" clearance="0.03"><position>0.06 0 0.1 0.7071068 0 0.7071068 0</position>
    <link name="base_link"/></handle>
  <contact name="u_surface"><link name="base_link"/>
    <point>0.07 0.01 0  0.07 -0.01 0  -0.07 -0.01 0  -0.07 0.01 0</point><shape>4 0 1 2 3</shape></contact>
</robot>"""


def test_a_hull_that_blocks_a_handle_is_cut_into_parts(tmp_path, monkeypatch):
    # A lighter search than the default (5.9 s against 11-17 s here; 4 parts instead of 3).
    monkeypatch.setattr(mesh_objects, "COACD_OPTIONS", {**mesh_objects.COACD_OPTIONS, "mcts_iterations": 50,
                                                        "mcts_max_depth": 2})
    _u_shape(tmp_path / "u.obj")
    (tmp_path / "u.srdf").write_text(U_SRDF)
    made = mesh_object("u_test", tmp_path / "u.obj", tmp_path / "u.srdf")
    # The hand around one post puts a finger in the gap, inside the hull, outside the mesh.
    assert made.blocked_by_hull == ("handlePost",)
    assert made.parts >= 2 and made.blocked == ()
    models = [convex_model(s.model) for s in made.object_type.shapes]
    vertices, _ = read_mesh(tmp_path / "u.obj", 1.0)
    assert _inside(vertices, models, 2e-3).all()     # every mesh corner in some part (CoACD: within 2 mm)


@pytest.mark.parametrize("case, make, message", [
    ("missing", lambda d: (d / "gone.obj", SOUP_SRDF), r"gone\.obj not found"),
    ("format", lambda d: (d / "m.ply", SOUP_SRDF), r"mesh format \.ply is not one of \.obj, \.stl, \.dae"),
    ("no handle", lambda d: (SOUP_MESH, d / "h.srdf"), r"h\.srdf: no <handle> element"),
    ("bad shape", lambda d: (SOUP_MESH, d / "s.srdf"), r"s\.srdf: <contact name='c'>: <shape> entry 0 is not"),
    ("bad position", lambda d: (SOUP_MESH, d / "p.srdf"),
     r"p\.srdf: <handle name='h'> <position>: expected 7 numbers"),
])
def test_bad_object_files_name_the_element(tmp_path, case, make, message):
    (tmp_path / "m.ply").write_text("ply\n")
    (tmp_path / "h.srdf").write_text("<robot name='x'><contact name='c'/></robot>")
    (tmp_path / "s.srdf").write_text("<robot name='x'><handle name='h' clearance='0.05'><position>0 0 0</position>"
                                     "</handle><contact name='c'><point>0 0 0 1 0 0</point><shape>3 0 1 2</shape>"
                                     "</contact></robot>")
    (tmp_path / "p.srdf").write_text("<robot name='x'><handle name='h' clearance='0.05'><position>0 0 0 1"
                                     "</position></handle></robot>")
    mesh, srdf = make(tmp_path)
    with pytest.raises(ObjectModelError, match=message):
        mesh_object("bad", mesh, srdf, 0.001)


def _soup_task(tmp_path: Path) -> Path:
    data = yaml.safe_load((TASKS_DIR / "shelf_1.yaml").read_text())
    data.update(name="shelf_soup", demonstration="shelf_soup.mcap", sequence=["soup_can"])
    data["objects"] = [{"id": "soup_can", "type": "obj_000004", "mesh": str(SOUP_MESH), "srdf": str(SOUP_SRDF),
                        "scale": 0.001, "placements": [
                            {"support": "table", "pose": {"xyz": [0.2, -0.25, 0.803], "quat_xyzw": [0, 0, 0, 1]}},
                            {"support": "shelf", "pose": {"xyz": [0.15, 0.84, 1.053], "quat_xyzw": [0, 0, 0, 1]}}]}]
    data["robots"] = {"panda": data["robots"]["panda"]}
    path = tmp_path / "shelf_soup.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_the_soup_can_is_planned_in_a_shelf_task_and_validates(tmp_path, capsys):
    task = _soup_task(tmp_path)
    assert load_task(task).to_dict()["objects"][0]["mesh"] == str(SOUP_MESH)     # round trip keeps the model
    assert cli_main(["synth", "--task", str(task), "--out", str(tmp_path / "shelf_soup.mcap")]) == 0
    path = tmp_path / "path.json"
    assert cli_main(["plan", "--task", str(task), "--save-path", str(path)]) == 0
    capsys.readouterr()
    assert cli_main(["validate", str(path)]) == 0
    assert capsys.readouterr().out.startswith("valid:")


def test_task_schema_errors_name_the_key(tmp_path):
    data = yaml.safe_load(_soup_task(tmp_path).read_text())
    cases = [
        (lambda d: d.update(demonstation="x.mcap"), r"^demonstation: unknown key"),
        (lambda d: d["objects"][0].update(meshes="x"), r"^objects\[0\]\.meshes: unknown key"),
        (lambda d: d["objects"][0].pop("srdf"), r"^objects\[0\]\.srdf: missing field"),
        (lambda d: d["objects"][0].update(scale=-1), r"^objects\[0\]\.scale: expected a positive number"),
        (lambda d: d["objects"][0].update(mesh="nowhere.obj"), r"^objects\[0\]: .*nowhere\.obj: "),
        (lambda d: d["objects"][0]["placements"][0].update(suport="table"),
         r"^objects\[0\]\.placements\[0\]\.suport: unknown key"),
        (lambda d: d["furniture"][0].update(colour="red"), r"^furniture\[0\]\.colour: unknown key"),
        (lambda d: d["robots"]["panda"].update(base_pose=[]), r"^robots\.panda\.base_pose: unknown key"),
    ]
    for change, message in cases:
        broken = yaml.safe_load(yaml.safe_dump(data))
        change(broken)
        with pytest.raises(TaskError, match=message):
            task_from_dict(broken, tmp_path / "t.yaml")
