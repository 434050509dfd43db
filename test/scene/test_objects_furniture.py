"""Object types and furniture geometry against the benchmark facts sheet (4, 5); how objects rest on
supports is test_placement.py."""

import math

import numpy as np
import pinocchio as pin
import pytest

from demo_planner_ros.geometry import polygon_normal
from demo_planner_ros.scene.furniture import make_furniture, robot_base_box, shelf, table, tunnel
from demo_planner_ros.scene.object_models import convex_model
from demo_planner_ros.scene.objects import HOLD_MARGIN, grasp_width, object_type, usable_handles

YCBV = ("YCBV_02", "YCBV_03", "YCBV_05", "YCBV_12")
ALL_IDS = (*YCBV, "CUBOID_0.05_0.1_0.2", "cuboid_0.1_0.2_0.8")
TABLE = table("table", pin.SE3(pin.exp3(np.array([0, 0, 0.4])), np.array([0.3, -0.2, 0.75])),
              (1.5, 1.1, 0.75))


def _yaw_pose(x, y, z, yaw):
    return pin.SE3(pin.exp3(np.array([0.0, 0.0, yaw])), np.array([x, y, z], dtype=float))


def _inside_box(shape, points):
    """Which world points lie strictly inside a box shape."""
    local = (points - shape.placement.translation) @ shape.placement.rotation
    return np.all(np.abs(local) < np.asarray(shape.size) / 2 - 1e-9, axis=1)


# ------------------------------------------------------------------------------------ objects
@pytest.mark.parametrize("tid, n_handles, n_faces", [
    ("YCBV_02", 8, 6), ("YCBV_03", 8, 6), ("YCBV_05", 4, 1), ("YCBV_12", 4, 1),
    ("CUBOID_0.05_0.1_0.2", 24, 6)])
def test_object_types_build(tid, n_handles, n_faces):
    obj = object_type(tid)
    assert len(obj.handles) == n_handles
    assert len({h.name for h in obj.handles}) == n_handles
    assert len(obj.contact.polygons) == n_faces
    assert len(obj.shapes) == 1
    if tid.startswith("YCBV_"):
        # The convex hull of the benchmark mesh (test_object_models checks it against the mesh).
        assert obj.shapes[0].kind == "convex" and obj.shapes[0].model == f"ycbv_{tid[5:]}.obj"
    else:
        assert obj.shapes[0].kind == "box"
        np.testing.assert_allclose(obj.shapes[0].size, 2 * np.array(obj.half_extents))
    for h in obj.handles:
        r = h.placement.rotation
        np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
        assert abs(np.linalg.det(r) - 1) < 1e-12
        assert abs(np.linalg.norm(pin.Quaternion(r).coeffs()) - 1) < 1e-12


def test_aliases_case_and_errors():
    assert object_type("cracker_box").type_id == "YCBV_02"
    assert object_type("sugar_box").type_id == "YCBV_03"
    assert object_type("mustard_bottle").type_id == "YCBV_05"
    assert object_type("bleach_cleanser").type_id == "YCBV_12"
    assert object_type("ycbv_12").type_id == "YCBV_12"
    assert object_type("Cuboid_0.1_0.2_0.3").half_extents == pytest.approx((0.05, 0.1, 0.15))
    for bad in ("YCBV_04", "banana", "CUBOID_0.1_0.2", "CUBOID_a_b_c", "CUBOID_0.1_-0.2_0.3"):
        with pytest.raises(ValueError, match="YCBV_02"):
            object_type(bad)
    with pytest.raises(ValueError, match="tray"):
        object_type("TRAY_0.3_0.3_0.3")


def test_handle_directions_and_values():
    cracker = object_type("YCBV_02")
    zpx = cracker.handle("handleZpx")
    np.testing.assert_allclose(zpx.placement.rotation[:, 0], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(zpx.placement.translation, [0, 0, 0.06])
    assert zpx.clearance == 0.075
    np.testing.assert_allclose(cracker.handle("handleYpx").placement.rotation[:, 0], [0, -1, 0], atol=1e-12)
    # Mustard bottle oddity: handleZpy sits under the bottle and approaches from below.
    assert object_type("YCBV_05").handle("handleZpy").placement.rotation[2, 0] > 0.99
    assert object_type("YCBV_03").handle("handleZpxSm").clearance == 0.06
    with pytest.raises(KeyError):
        cracker.handle("handleXpz")


def test_cuboid_handles_follow_the_inset_rule():
    obj = object_type("CUBOID_0.05_0.1_0.2")
    d = {"x": 0.0, "y": 0.02, "z": 0.07}  # 0.025 < 0.03 -> 0; 0.05 - 0.03; 0.1 - 0.03
    sizes = {"x": 0.05, "y": 0.1, "z": 0.2}
    assert obj.handle("handleZpx").placement.translation == pytest.approx([0, 0, d["z"]])
    assert obj.handle("handleYmzSp").placement.translation == pytest.approx([d["x"], -d["y"], 0])
    assert obj.handle("handleZmySm").placement.translation == pytest.approx([-d["x"], 0, -d["z"]])
    axes = {"x": 0, "y": 1, "z": 2}
    for h in obj.handles:
        closing = h.name[-1] if h.name[-1] in "xyz" else h.name[-3]
        assert h.clearance == sizes[closing]
        r, p = h.placement.rotation, h.placement.translation
        assert abs(abs(r[axes[closing], 2]) - 1) < 1e-5, h.name  # fingers close along that axis
        if np.linalg.norm(p) > 0:
            assert r[:, 0] @ p < 0, h.name  # approach points into the object
    assert {h.clearance for h in usable_handles(obj)} == {0.05}  # only the x-closing ones
    assert len(usable_handles(obj)) == 8
    assert usable_handles(object_type("CUBOID_0.1_0.2_0.8")) == []
    assert len(usable_handles(object_type("YCBV_05"))) == 4  # clearance exactly 0.08 is usable
    assert len(usable_handles(object_type("YCBV_05"), 0.07)) == 0


def test_grasp_width():
    cracker = object_type("YCBV_02")
    # Mesh extents (facts 5.1: 0.03587 and 0.03386 rounded; the mesh says 0.035865, 0.033856),
    # and a margin for each finger.
    margin = 2 * HOLD_MARGIN
    assert grasp_width(cracker, "handleZpx") == pytest.approx(2 * 0.035865 + margin)
    assert grasp_width(cracker, cracker.handle("handleZmxSp")) == pytest.approx(2 * 0.035865 + margin)
    assert grasp_width(object_type("YCBV_12"), "handleXpy") == pytest.approx(2 * 0.033856 + margin)
    assert grasp_width(object_type("CUBOID_0.05_0.1_0.2"), "handleXpz") == pytest.approx(0.2 + margin)
    # A handle off the hull's centre along the closing axis: the fingers close symmetrically, so the
    # opening is set by the far side; at half of it each finger just touches the hull's projection.
    sugar = object_type("YCBV_03")
    excess = []
    for h in sugar.handles:
        axis = h.placement.rotation[:, 2]
        side = (convex_model(sugar.shapes[0].model).vertices - h.placement.translation) @ axis
        assert grasp_width(sugar, h) / 2 == pytest.approx(max(side.max(), -side.min()) + HOLD_MARGIN, abs=1e-12)
        excess.append(grasp_width(sugar, h) - margin - (side.max() - side.min()))
    assert min(excess) >= 0 and max(excess) > 0.004   # handleZmxSm sits 2.6 mm off centre


@pytest.mark.parametrize("tid", ALL_IDS)
def test_contact_polygons_ccw_from_outside(tid):
    obj = object_type(tid)
    for poly in obj.contact.polygons:
        n = polygon_normal(poly)
        assert n @ poly.mean(axis=0) > 0  # objects are centred on their frame origin
        edges = np.roll(poly, -1, axis=0) - poly
        turns = np.cross(edges, np.roll(edges, -1, axis=0)) @ n
        assert np.all(turns > 0)  # convex and counter-clockwise about the outward normal
    if tid in ("YCBV_05", "YCBV_12"):
        np.testing.assert_allclose(polygon_normal(obj.contact.polygons[0]), [0, 0, -1], atol=1e-12)


def test_listed_clockwise_polygon_is_reordered():
    # The bleach bottom quad is listed counter-clockwise seen from +z, i.e. from inside.
    bottom = object_type("YCBV_12").contact.polygons[0]
    assert polygon_normal(bottom)[2] < -0.999
    np.testing.assert_allclose(bottom[0], [0.048, 0.032, -0.126])


# ---------------------------------------------------------------------------------- furniture
def test_table_geometry():
    t = table("t", _yaw_pose(0.5, 0.0, 0.75, 0.0), (1.5, 1.1, 0.75))
    assert t.kind == "table" and [s.name for s in t.shapes] == ["desk", "leg1", "leg2", "leg3", "leg4"]
    desk = t.shapes[0]
    assert desk.size == (1.5, 1.1, 0.03)
    np.testing.assert_allclose(desk.placement.translation, [0.5, 0, 0.735])
    np.testing.assert_allclose(t.shapes[1].placement.translation, [0.5 + 0.725, 0.525, 0.375])
    np.testing.assert_allclose(t.shapes[3].placement.translation, [0.5 - 0.725, -0.525, 0.375])
    for leg in t.shapes[1:]:
        assert leg.size == (0.05, 0.05, 0.75)
        assert leg.placement.translation[2] - 0.375 == pytest.approx(0.0)  # reaches the floor
    surface = t.surfaces[0]
    assert surface.name == "table_surface"
    np.testing.assert_allclose(surface.polygons[0][:, 2], 0.75)
    np.testing.assert_allclose(polygon_normal(surface.polygons[0]), [0, 0, 1])
    solid = table("t", pin.SE3.Identity(), (1.0, 1.0, 0.7), leg_display=False)
    assert len(solid.shapes) == 1 and solid.shapes[0].size == (1.0, 1.0, 0.7)


def test_shelf_geometry_both_variants():
    pose = _yaw_pose(1.0, 0.5, 1.3, math.pi / 2)
    s = shelf("s", pose, True)
    names = [x.name for x in s.shapes]
    assert names == ["top_desk", "box", "wall_left", "wall_center", "wall_right", "wall_back"]
    box = s.shapes[1]
    top_of_box = box.placement.translation[2] + box.size[2] / 2
    assert top_of_box - 1.3 == pytest.approx(-0.355)
    inside = s.surfaces[1]
    assert inside.name == "inside_shelf_surface" and len(inside.polygons) == 2
    for poly in inside.polygons:
        np.testing.assert_allclose(poly[:, 2], 1.3 - 0.355)
        assert polygon_normal(poly)[2] == pytest.approx(1.0)
    # Local -x opening: at yaw pi/2 the compartments open towards world -y; the back wall is at +y.
    back = s.shapes[-1].placement.translation
    np.testing.assert_allclose(back, [1.0, 0.5 + 0.1825, 1.3 - 0.19], atol=1e-12)
    # Compartment interior is free: a point at mid height of the right compartment.
    probe = pose.act(np.array([0.0, 0.3, -0.19]))[None]
    assert not any(_inside_box(x, probe)[0] for x in s.shapes)
    closed = shelf("s", pose, False)
    assert [x.name for x in closed.shapes] == ["box"]  # benchmark quirk: no top-board collision
    assert closed.shapes[0].placement.translation[2] + 0.64 == pytest.approx(1.3 - 0.0225)
    assert [x.name for x in closed.surfaces] == ["top_shelf_surface"]


def test_tunnel_passage_is_free_and_walls_block_elsewhere():
    a, b, c, t, w = 0.055, 0.16, 0.215, 0.16, 0.1
    pose = _yaw_pose(0.2, -0.1, 0.75, 0.7)
    tn = tunnel("tunnel", pose, (a, b, c), t, w)
    assert tn.kind == "tunnel" and tn.surfaces == ()
    assert tn.robot_ignored == {"left_sideB", "right_sideB", "top_sideB"}
    rng = np.random.default_rng(0)
    passage = rng.uniform([-0.06, -b / 2, 0], [0.06, b / 2, c], (2000, 3)) * [1, 0.999, 0.999]
    world = (pose.rotation @ passage.T).T + pose.translation
    assert not any(_inside_box(s, world).any() for s in tn.shapes)
    # Outside the opening, the plane x = 0 is blocked by a B wall (robot-ignored) or the tunnel.
    blocked = np.array([(0, b / 2 + 0.01, 0.1), (0, -b / 2 - 1.0, 0.3), (0, 0, c + 0.5), (0, 2.0, 2.0)])
    world = (pose.rotation @ blocked.T).T + pose.translation
    hit = np.zeros(len(blocked), bool)
    for s in tn.shapes:
        hit |= _inside_box(s, world)
    assert hit.all()
    # Its passage is the opening: the free samples above are in it (the slab is the B walls' 0.1 m),
    # the blocked points are not, and its axis is the tunnel's x.
    inside = rng.uniform([-w / 2, -b / 2, 0], [w / 2, b / 2, c], (200, 3))
    assert all(tn.passage.contains(pose.act(p)) for p in inside)
    assert not any(tn.passage.contains(pose.act(p)) for p in blocked)
    assert not tn.passage.contains(pose.act(np.array([w / 2 + 0.01, 0.0, c / 2])))
    assert np.allclose(tn.passage.frame.rotation[:, 0], pose.rotation[:, 0])
    top = next(s for s in tn.shapes if s.name == "top_side")
    assert top.size == pytest.approx((a, b + 2 * t, t))
    assert top.placement.translation[2] == pytest.approx(0.75 + c + t / 2)


def test_robot_base_box():
    panda_pose = _yaw_pose(0.3, -0.2, 0.9, math.pi / 2)
    box = robot_base_box(panda_pose, (0.3, 0.2), (-0.05, 0.0), [TABLE])
    assert box is not None and box.kind == "box" and box.surfaces == ()
    assert box.shapes[0].size == pytest.approx((0.3, 0.2, 0.15))
    np.testing.assert_allclose(box.shapes[0].placement.translation, [0.3, -0.25, 0.825], atol=1e-12)
    # Off the table: down to the floor.
    off = robot_base_box(_yaw_pose(3.0, 0, 0.8, 0), (0.2, 0.2), (0, 0), [TABLE])
    assert off.shapes[0].size[2] == pytest.approx(0.8)
    # Base 2 cm inside the table top (benchmark: negative height): no box.
    assert robot_base_box(_yaw_pose(0.3, -0.2, 0.73, 0), (0.2, 0.2), (0, 0), [TABLE]) is None
    # Several covering surfaces: the highest one under the base wins, whatever the order.
    high = table("high", _yaw_pose(0.3, -0.2, 0.8, 0), (0.5, 0.5, 0.8))
    for order in ([TABLE, high], [high, TABLE]):
        assert robot_base_box(panda_pose, (0.2, 0.2), (0, 0), order).shapes[0].size[2] == pytest.approx(0.1)
    assert robot_base_box(panda_pose, (0.2, 0.2), (0, 0), {"t": TABLE.surfaces}).shapes[0].size[2] \
        == pytest.approx(0.15)


def test_make_furniture_dispatch_and_errors():
    pose = _yaw_pose(0, 0, 0.75, 0)
    t = make_furniture("table", "t", pose, {"desk_size": [0.8, 1.1, 0.75], "leg_display": True})
    assert t.kind == "table" and t.shapes[0].size == (0.8, 1.1, 0.03)
    s = make_furniture("Shelf", "s", pose.homogeneous, {"display_inside_shelf": False})
    assert s.kind == "shelf" and len(s.shapes) == 1
    tn = make_furniture("tunnel", "tn", pose, {"lengths": [0.1, 0.2, 0.3], "tunnel_walls_thickness": 0.16,
                                               "collision_walls_thickness": 0.1, "walls_display": False})
    assert tn.kind == "tunnel" and len(tn.shapes) == 6
    with pytest.raises(ValueError, match="sofa"):
        make_furniture("sofa", "x", pose, {})
    with pytest.raises(ValueError, match="desk_size"):
        make_furniture("table", "t", pose, {})
    with pytest.raises(ValueError, match="desk_size"):
        make_furniture("table", "t", pose, {"desk_size": [1.0, 1.0]})
    with pytest.raises(ValueError, match="leg_display"):
        make_furniture("table", "t", pose, {"desk_size": [1, 1, 1], "leg_display": "yes"})
    with pytest.raises(ValueError, match="colour"):
        make_furniture("shelf", "s", pose, {"display_inside_shelf": True, "colour": "red"})
    with pytest.raises(ValueError, match="collision_walls_thickness"):
        make_furniture("tunnel", "tn", pose, {"lengths": [0.1, 0.2, 0.3], "tunnel_walls_thickness": 0.16})
    with pytest.raises(ValueError, match="tunnel_walls_thickness"):
        make_furniture("tunnel", "tn", pose, {"lengths": [0.1, 0.2, 0.3], "tunnel_walls_thickness": -1,
                                              "collision_walls_thickness": 0.1})


def test_every_usable_handle_fits_between_open_fingers():
    # The Franka hand opens 2 x 0.04 m: a handle is only executable if the object is narrower.
    for tid in ("YCBV_02", "YCBV_03", "YCBV_05", "YCBV_12"):
        obj = object_type(tid)
        for h in usable_handles(obj):
            assert grasp_width(obj, h) < 0.08, (tid, h.name)
