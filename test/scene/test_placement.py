"""Objects resting on supports (scene/placement.py) against the benchmark's placement rule (facts 7.3):
every face of every object on the supports of the bundled scenes, snapped from estimator-like noise."""

from __future__ import annotations

import math
import zlib
from typing import NamedTuple

import numpy as np
import pinocchio as pin
import pytest

from demo_planner_ros.demonstration.synthesis import SynthParams
from demo_planner_ros.geometry import perturb_pose, polygon_normal, yaw_of
from demo_planner_ros.scene.furniture import shelf, table
from demo_planner_ros.scene.objects import object_type, ordered_outward
from demo_planner_ros.scene.placement import (
    DEFAULT_GAP,
    PLACEMENT_MAX_HEIGHT,
    face_box_clearance,
    face_spread,
    find_supports,
    is_placed,
    no_support_reason,
    placement_error,
    rest_pose_on_surface,
    resting_faces,
    snap_details,
    snap_to_surface,
    support_set,
)
from demo_planner_ros.scene.robots import robot_spec
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import ROBOT_PLATFORM, load_task
from demo_planner_ros.scene.types import ContactSurface, ObjectType, Shape

YCBV = ("YCBV_02", "YCBV_03", "YCBV_05", "YCBV_12")
# The box objects: the benchmark's own cuboid (its test_0 fixture), the importer tests' and a
# small one; the id is case-insensitive.
CUBOIDS = ("CUBOID_0.1_0.2_0.8", "CUBOID_0.05_0.05_0.1", "CUBOID_0.05_0.1_0.2", "cuboid_0.1_0.2_0.8")
ALL_IDS = (*YCBV, *CUBOIDS)
TABLE = table("table", pin.SE3(pin.exp3(np.array([0, 0, 0.4])), np.array([0.3, -0.2, 0.75])),
              (1.5, 1.1, 0.75))
# A pose estimate of a resting object: the synthesizer's per-frame estimator noise (5 mm per axis,
# 2 degrees per axis), the worst a segmentation's robust average of many frames can be.
NOISE = (SynthParams().translation_sigma, SynthParams().rotation_sigma)
SAMPLES = 4  # noisy estimates per (object, face, support)
# Room around a test pose: the noise moves a face by up to ~1.5 cm, and turns the longest (0.8 m)
# by a few degrees about the vertical, which snapping keeps.
EDGE_MARGIN = 0.04


def _yaw_pose(x, y, z, yaw):
    return pin.SE3(pin.exp3(np.array([0.0, 0.0, yaw])), np.array([x, y, z], dtype=float))


# ------------------------------------------------------------------- the benchmark's rule, written out
class BenchmarkPlane(NamedTuple):
    origin: np.ndarray   # polygon point 0
    normal: np.ndarray
    axes: np.ndarray     # (2, 3) in-plane axes
    corners: np.ndarray  # (k, 2) the polygon in those axes


def benchmark_plane(polygon: np.ndarray) -> BenchmarkPlane:
    """The plane frame the benchmark builds from a support polygon: normal = the cross product,
    with the largest area, of two edge vectors from point 0."""
    p0 = polygon[0]
    pairs = [(polygon[i] - p0, polygon[j] - p0) for i in range(1, len(polygon)) for j in range(i + 1, len(polygon))]
    a, b = max(pairs, key=lambda e: np.linalg.norm(np.cross(*e)))
    n = np.cross(a, b) / np.linalg.norm(np.cross(a, b))
    x = a / np.linalg.norm(a)
    axes = np.stack([x, np.cross(n, x)])
    return BenchmarkPlane(p0, n, axes, (polygon - p0) @ axes.T)


def benchmark_placed(obj: ObjectType, pose: pin.SE3, polygons: list[np.ndarray | BenchmarkPlane]) -> bool:
    """The benchmark's placement test as the facts sheet states it (7.3), independent of
    scene/placement.py: an object face is placed on a support polygon when all its vertices
    project inside the polygon (closed test) and lie at -0.1 mm < d < 2 mm above its plane."""
    for plane in polygons:
        if not isinstance(plane, BenchmarkPlane):
            plane = benchmark_plane(np.asarray(plane))
        corners = plane.corners
        edges = np.roll(corners, -1, axis=0) - corners
        for face in obj.contact.polygons:
            vertices = face @ pose.rotation.T + pose.translation
            d = (vertices - plane.origin) @ plane.normal
            uv = (vertices - plane.origin) @ plane.axes.T
            # convex CCW polygon: inside (or on) every edge
            side = edges[None, :, 0] * (uv[:, None, 1] - corners[None, :, 1]) - \
                edges[None, :, 1] * (uv[:, None, 0] - corners[None, :, 0])
            if (side >= -1e-12).all() and (d > -0.0001).all() and (d < 0.002).all():
                return True
    return False


# --------------------------------------------------------------------- every face on every support
def _support_cases():
    """(label, supports as the snapper gets them, support id, polygon) for the bundled scenes'
    supports: table, shelf top and floors (two compartments), the table under the tunnel, the KMR
    platform at the robot's start (world) and in its own frame (as segmentation snaps on it)."""
    cases = []
    for task_name in ("waiter", "tunnel", "gtamp_shelf_0"):
        task = load_task(task_name)
        supports = Scene(task, task.default_robot, 0).support_surfaces()
        for sid, surfaces in supports.items():
            for s in surfaces:
                for i, polygon in enumerate(s.polygons):
                    label = "tunnel floor" if task_name == "tunnel" else f"{s.name}[{i}]"
                    cases.append((f"{task_name}: {label}", supports, sid, np.asarray(polygon)))
    platform = robot_spec("kmr_iiwa").platform_surface
    cases.append(("kmr platform frame", {ROBOT_PLATFORM: [platform]}, ROBOT_PLATFORM, platform.polygons[0]))
    return cases


SUPPORT_CASES = _support_cases()


def _rest_pose(obj: ObjectType, face: int, polygon: np.ndarray) -> pin.SE3 | None:
    """A pose resting on `face` at the polygon's centre, turned so that the face stays on the
    polygon when moved by EDGE_MARGIN in the plane (None when no tried yaw does: the 0.8 m
    cuboid's long faces on the shelf boards and the platform)."""
    edge = polygon[1] - polygon[0]
    along = math.atan2(edge[1], edge[0])
    axes = np.array([[math.cos(along), math.sin(along), 0.0], [-math.sin(along), math.cos(along), 0.0]])
    for yaw in (along + 0.2, along + math.pi / 2 + 0.2, along, along + math.pi / 2):
        pose = rest_pose_on_surface(obj, face, polygon, polygon.mean(axis=0)[:2], yaw)
        moved = [pin.SE3(np.eye(3), sign * EDGE_MARGIN * axis) * pose for axis in axes for sign in (1, -1)]
        if all(benchmark_placed(obj, p, [polygon]) for p in [pose, *moved]):
            return pose
    return None


def _lowest_expected(obj: ObjectType, face: int) -> float:
    spread = face_spread(resting_faces(obj)[face])
    return DEFAULT_GAP if spread < 0.0009 else (-0.0001 + 0.002 - spread) / 2


@pytest.mark.parametrize("tid", (*YCBV, *CUBOIDS[:3]))
def test_every_face_snaps_from_estimator_noise_onto_every_support(tid):
    obj = object_type(tid)
    rng = np.random.default_rng(zlib.crc32(tid.encode()))
    fitted = set()
    for label, surfaces, sid, polygon in SUPPORT_CASES:
        supports = support_set(surfaces)  # built once, as segmentation does
        polygons = [benchmark_plane(np.asarray(p)) for group in surfaces.values() for s in group for p in s.polygons]
        this = [benchmark_plane(polygon)]
        normal = polygon_normal(polygon)
        for face in range(len(obj.contact.polygons)):
            rest = _rest_pose(obj, face, polygon)
            if rest is None:
                assert tid.upper().startswith("CUBOID_0.1_0.2_0.8") and "table" not in label, (label, face)
                continue
            fitted.add((face, "table" in label))
            where = (tid, face, label)
            for k in range(SAMPLES):
                noisy = perturb_pose(rest, rng, *NOISE)
                result = snap_details(obj, noisy, supports)
                assert result is not None, where
                snapped = result.pose
                assert benchmark_placed(obj, snapped, this), where
                assert is_placed(obj, snapped, supports), where
                assert (result.match.support, result.match.face_index) == (sid, face), where
                # Flat on the face, lowest vertex at the gap (the twisted sugar-box top centred in the
                # band), the origin's position in the plane kept (no push needed at the centre).
                face_down = snapped.rotation @ resting_faces(obj)[face].normal
                assert np.dot(face_down, -normal) == pytest.approx(1.0, abs=1e-12), where
                assert result.match.min_height == pytest.approx(_lowest_expected(obj, face), abs=1e-9), where
                shift = snapped.translation - noisy.translation
                assert np.linalg.norm(shift - np.dot(shift, normal) * normal) < 1e-9, where
                if k > 0:
                    continue
                # Clearly off the support (5 mm above, 2 mm into it): not placed, by the benchmark's
                # rule and by ours; snapped back.
                for offset in (0.005, -0.002):
                    off = pin.SE3(np.eye(3), offset * normal) * snapped
                    assert not benchmark_placed(obj, off, polygons), (where, offset)
                    assert not is_placed(obj, off, supports), (where, offset)
                    back = snap_to_surface(obj, off, supports)
                    assert back is not None and benchmark_placed(obj, back, this), (where, offset)
    # Every face of every object fits on the table (and all but the 0.8 m cuboid's long sides on
    # every support).
    assert {f for f, on_table in fitted if on_table} == set(range(len(obj.contact.polygons)))


def test_the_rule_agrees_with_the_benchmark_around_the_band():
    """Heights just inside and just outside the strict band."""
    obj = object_type("YCBV_02")
    polygon = TABLE.surfaces[0].polygons[0]
    rest = rest_pose_on_surface(obj, 2, polygon, (0.3, -0.2), 0.3)  # lowest vertex 1 mm up
    for dz, placed in ((-0.00109, True), (-0.00111, False), (0.00099, True), (0.00101, False)):
        pose = pin.SE3(np.eye(3), np.array([0, 0, dz])) * rest
        assert is_placed(obj, pose, [TABLE]) is placed is benchmark_placed(obj, pose, [polygon]), dz


def test_sugar_box_top_face_needs_the_flattest_plane_and_a_lower_gap():
    """The sugar box's top face is twisted by 2.0 mm: with its lowest vertex at the usual 1 mm gap
    the highest sits at 3 mm, outside the band; snapping centres it in the band instead."""
    sugar = object_type("YCBV_03")
    top = next(i for i, f in enumerate(resting_faces(sugar)) if f.normal[2] > 0.99)
    assert DEFAULT_GAP + face_spread(resting_faces(sugar)[top]) > PLACEMENT_MAX_HEIGHT
    polygon = TABLE.surfaces[0].polygons[0]
    high = rest_pose_on_surface(sugar, top, polygon, (0.3, -0.2), 0.0, gap=0.004)
    snapped = snap_to_surface(sugar, high, [TABLE])
    assert benchmark_placed(sugar, snapped, [polygon])
    match = placement_error(sugar, snapped, [TABLE])
    assert match.face_index == top and match.min_height < DEFAULT_GAP


# ------------------------------------------------------------------------------------ rest poses
def test_resting_faces():
    faces = resting_faces(object_type("YCBV_02"))
    assert len(faces) == 6
    bottom = [i for i, f in enumerate(faces) if f.normal[2] < -0.99]
    assert len(bottom) == 1 and faces[bottom[0]].offset == pytest.approx(0.107)
    assert face_box_clearance(object_type("YCBV_02"), bottom[0]) == pytest.approx(0.107 - 0.106743, abs=1e-8)
    # The sugar-box corners are a rough fit, but none lies inside the mesh's hull: the model clears
    # the support on every face (the old box of the mesh extents went 7.7 mm into it on face 0).
    sugar = object_type("YCBV_03")
    assert all(face_box_clearance(sugar, i) > 0 for i in range(6))


@pytest.mark.parametrize("tid", ALL_IDS)
def test_rest_pose_then_placement_test_says_placed(tid):
    obj = object_type(tid)
    polygon = TABLE.surfaces[0].polygons[0]
    for face_index in range(len(obj.contact.polygons)):
        pose = rest_pose_on_surface(obj, face_index, polygon, (0.25, -0.1), yaw=0.7)
        match = placement_error(obj, pose, [TABLE])
        assert match is not None and match.placed, (tid, face_index, match)
        assert match.face_index == face_index and match.support == "table"
        face = resting_faces(obj)[face_index]
        if face_spread(face) < 0.0009:
            assert match.min_height == pytest.approx(0.001, abs=1e-12)
        else:  # sugar-box top face, twisted by 2.0 mm: centred in the 2.1 mm band
            assert tid == "YCBV_03" and face_spread(face) == pytest.approx(0.001995, abs=1e-6)
            assert match.min_height == pytest.approx((-0.0001 + 0.002 - face_spread(face)) / 2, abs=1e-12)
        assert match.max_height < PLACEMENT_MAX_HEIGHT
        # The origin sits over the requested point, the face points down.
        np.testing.assert_allclose(pose.translation[:2], [0.25, -0.1], atol=1e-12)
        np.testing.assert_allclose(pose.rotation @ face.normal, [0, 0, -1], atol=1e-12)


def test_rest_pose_yaw_and_tilted_support():
    obj = object_type("YCBV_02")
    flat = TABLE.surfaces[0].polygons[0]
    pose = rest_pose_on_surface(obj, 2, flat, (0.3, -0.2), yaw=0.0)
    np.testing.assert_allclose(pose.rotation, np.eye(3), atol=1e-12)  # bottom face, yaw 0: upright
    assert pose.translation[2] == pytest.approx(0.75 + 0.107 + 0.001)
    # A support tilted by 10 degrees about x.
    tilt = pin.SE3(pin.exp3(np.array([math.radians(10), 0, 0])), np.array([0, 0, 0.5]))
    ramp = ContactSurface("ramp", (np.array([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0.0)]),)).in_frame(tilt)
    for face_index in range(6):
        pose = rest_pose_on_surface(obj, face_index, ramp.polygons[0], (0.1, 0.05), yaw=-1.0)
        match = placement_error(obj, pose, [ramp])
        assert match.placed and match.min_height == pytest.approx(0.001, abs=1e-12)
        assert benchmark_placed(obj, pose, [ramp.polygons[0]])
    with pytest.raises(ValueError):
        rest_pose_on_surface(obj, 6, flat, (0, 0), 0)


def test_placement_rejects_floating_penetrating_and_off_surface():
    obj = object_type("YCBV_05")
    polygon = TABLE.surfaces[0].polygons[0]
    pose = rest_pose_on_surface(obj, 0, polygon, (0.3, -0.2), yaw=0.0)
    up = pin.SE3(np.eye(3), np.array([0, 0, 0.0015]))
    assert not is_placed(obj, up * pose, [TABLE])   # 2.5 mm above
    down = pin.SE3(np.eye(3), np.array([0, 0, -0.0012]))
    assert not is_placed(obj, down * pose, [TABLE])  # 0.2 mm into the table
    far = rest_pose_on_surface(obj, 0, polygon, (3.0, 0.0), yaw=0.0)
    assert placement_error(obj, far, [TABLE]) is None  # not over the table at all
    assert no_support_reason(obj, far, [TABLE]) == "no support polygon lies under its lowest face"
    high = pin.SE3(np.eye(3), np.array([0, 0, 0.05])) * pose
    assert no_support_reason(obj, high, [TABLE]) == "nearest support under it is 'table_surface', +5.1 cm from " \
                                                    "its lowest face"


def test_find_supports_lists_stacked_boards():
    sh = shelf("shelf", _yaw_pose(0.0, 0.0, 1.3, 0.0), True)
    obj = object_type("YCBV_05")
    pose = rest_pose_on_surface(obj, 0, sh.surfaces[0].polygons[0], (0.0, 0.3), 0.0)
    matches = find_supports(obj, pose, [sh])
    assert [m.surface_name for m in matches] == ["top_shelf_surface", "inside_shelf_surface"]
    assert matches[0].placed and not matches[1].placed


# -------------------------------------------------------------------------------------- snapping
def test_snap_back_from_above_and_refuse_far():
    obj = object_type("YCBV_02")
    polygon = TABLE.surfaces[0].polygons[0]
    exact = rest_pose_on_surface(obj, 2, polygon, (0.1, 0.2), yaw=0.3)
    high = pin.SE3(np.eye(3), np.array([0, 0, 0.01])) * exact
    snapped = snap_to_surface(obj, high, [TABLE])
    assert snapped is not None
    assert np.abs(snapped.translation - exact.translation).max() < 1e-9
    assert np.abs(snapped.rotation - exact.rotation).max() < 1e-9
    assert is_placed(obj, snapped, [TABLE])
    assert snap_to_surface(obj, pin.SE3(np.eye(3), np.array([0, 0, 0.05])) * exact, [TABLE]) is None
    assert snap_to_surface(obj, pin.SE3(np.eye(3), np.array([0, 0, -0.02])) * exact, [TABLE]) is not None
    prebuilt = support_set([TABLE])
    assert np.allclose(snap_to_surface(obj, high, prebuilt).translation, snapped.translation)
    # An already placed pose is kept bit-identical on request, else put exactly at the gap.
    assert snap_to_surface(obj, exact, {"table": TABLE.surfaces}, keep_placed=True) is exact
    nearly = pin.SE3(np.eye(3), np.array([0, 0, 0.0005])) * exact
    assert snap_to_surface(obj, nearly, [TABLE], keep_placed=True) is nearly
    assert snap_to_surface(obj, nearly, [TABLE]).translation[2] == pytest.approx(exact.translation[2], abs=1e-12)


def test_snap_tilted_high_keeps_the_origin_over_its_place_and_the_yaw():
    obj = object_type("CUBOID_0.06_0.1_0.16")
    rough = pin.SE3(pin.rpy.rpyToMatrix(np.radians(3), np.radians(-2), 0.8), np.array([0.4, 0.1, 0.85]))
    result = snap_details(obj, rough, [TABLE])
    assert result.match.support == "table" and result.rotation == pytest.approx(np.radians(3.6), abs=1e-3)
    np.testing.assert_allclose(result.pose.translation[:2], rough.translation[:2], atol=1e-15)
    assert yaw_of(result.pose.rotation) == pytest.approx(0.8, abs=2e-3)
    assert result.match.min_height == pytest.approx(DEFAULT_GAP, abs=1e-12)
    assert result.displacement == pytest.approx(abs(result.pose.translation[2] - 0.85), abs=1e-12)


def test_snap_tilted_noisy_and_over_the_edge():
    obj = object_type("YCBV_12")
    polygon = TABLE.surfaces[0].polygons[0]
    exact = rest_pose_on_surface(obj, 0, polygon, (0.3, -0.2), yaw=0.0)
    noisy = pin.SE3(pin.exp3(np.array([0.08, -0.05, 0.0])), np.array([0.002, -0.001, -0.004])) * exact
    result = snap_details(obj, noisy, [TABLE])
    assert result is not None and result.match.placed and result.rotation == pytest.approx(0.0943, abs=1e-3)
    assert is_placed(obj, result.pose, [TABLE])
    # Hanging 1 cm over the table's +x edge (table yawed 0.4 rad): pushed back inside.
    r = TABLE.pose.rotation
    edge = TABLE.pose.translation + r @ np.array([0.75, 0, 0])
    over = rest_pose_on_surface(obj, 0, polygon, edge[:2] - r[:2, 0] * (0.048 - 0.01), yaw=0.4)
    assert placement_error(obj, over, [TABLE]) is None
    pushed = snap_to_surface(obj, over, [TABLE])
    assert pushed is not None and is_placed(obj, pushed, [TABLE])
    assert 0.0099 < np.linalg.norm(pushed.translation - over.translation) < 0.0101
    # Hanging 4 cm over: bringing it back would move it more than SNAP_MAX_DISTANCE (3 cm).
    far_over = rest_pose_on_surface(obj, 0, polygon, edge[:2] - r[:2, 0] * (0.048 - 0.04), yaw=0.4)
    assert snap_to_surface(obj, far_over, [TABLE]) is None
    # The face's edge on the table's edge: the closed test counts it as inside.
    on_edge = rest_pose_on_surface(obj, 0, polygon, edge[:2] - r[:2, 0] * 0.048, yaw=0.4)
    assert snap_details(obj, on_edge, [TABLE]).displacement < 1e-8


def test_snap_chooses_the_face_down_and_the_nearest_board():
    sh = shelf("shelf", _yaw_pose(1.0, 0.0, 1.3, math.pi), True)
    obj = object_type("YCBV_02")
    inside = sh.surfaces[1].polygons[1]
    exact = rest_pose_on_surface(obj, 2, inside, (1.0, 0.3), yaw=0.0)
    high = pin.SE3(np.eye(3), np.array([0, 0, 0.008])) * exact
    result = snap_details(obj, high, [TABLE, sh])
    assert (result.match.support, result.match.surface_name) == ("shelf", "inside_shelf_surface")
    assert result.match.polygon_index == 1
    assert pytest.approx(1.3 - 0.355 + 0.108, abs=1e-9) == result.pose.translation[2]
    # Lying on a side face 1 cm into the top board: that board, not the one 35.5 cm below.
    side = rest_pose_on_surface(obj, 0, sh.surfaces[0].polygons[0], (1.0, 0.2), yaw=0.5)
    into = pin.SE3(np.eye(3), np.array([0, 0, -0.01])) * side
    result = snap_details(obj, into, [TABLE, sh])
    assert (result.match.surface_name, result.match.face_index) == ("top_shelf_surface", 0)
    assert result.pose.isApprox(side, 1e-9)


def test_snap_skips_penetrating_faces():
    # An object whose collision box is 1 cm wider than its contact corners would sink 5 mm.
    corners = np.array([(x, y, z) for x in (1, -1) for y in (1, -1) for z in (1, -1)]) * 0.045
    fat = ObjectType("fat", (Shape("base_link", "box", (0.1, 0.1, 0.1)),), (),
                     ContactSurface("fat_surface", tuple(ordered_outward(corners[list(f)], (0, 0, 0)) for f in (
                         (0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)))),
                     (0.05, 0.05, 0.05))
    rest = rest_pose_on_surface(fat, 0, TABLE.surfaces[0].polygons[0], (0.3, -0.2), 0.0)
    assert snap_to_surface(fat, rest, [TABLE]) is None
    assert snap_to_surface(fat, rest, [TABLE], max_penetration=0.01, keep_placed=True) is rest
    # The sugar box's rough side corners used to make its box sink 7 mm; its hull clears the table.
    sugar = object_type("YCBV_03")
    side = rest_pose_on_surface(sugar, 0, TABLE.surfaces[0].polygons[0], (0.3, -0.2), 0.0)
    assert snap_to_surface(sugar, side, [TABLE], keep_placed=True) is side


def test_snap_refuses_a_face_too_far_from_facing_down():
    obj = object_type("YCBV_05")  # one contact face: the bottom
    rest = rest_pose_on_surface(obj, 0, TABLE.surfaces[0].polygons[0], (0.3, -0.2), 0.0)
    tilted = rest * pin.SE3(pin.exp3(np.array([0.6, 0.0, 0.0])), np.zeros(3))  # 34 degrees
    assert snap_to_surface(obj, tilted, [TABLE]) is None
    assert snap_to_surface(obj, tilted, [TABLE], max_angle=0.7) is not None


def test_a_task_whose_placement_floats_is_refused_when_its_scene_is_loaded(tmp_path, capsys):
    """As `synth` refuses it: a placement off its support names the object, the placement and the
    nearest face, at load, instead of failing every plan later."""
    import yaml

    from demo_planner_ros import cli
    from demo_planner_ros.scene.scene import Scene
    from demo_planner_ros.scene.task import TASKS_DIR, TaskError, load_task

    data = yaml.safe_load((TASKS_DIR / "shelf_1.yaml").read_text())
    data["name"] = "shelf_1_floating"
    data.pop("demonstration", None)
    goal = data["objects"][0]["placements"][-1]
    goal["pose"]["xyz"][2] += 0.05          # 5 cm above the shelf
    path = tmp_path / "floating.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(TaskError, match=r"placement 1 of cracker_box does not rest on its support 'shelf'"):
        Scene(load_task(str(path)), "panda", 0)
    assert cli.main(["plan", "--task", str(path), "--planner", "keypoint"]) == 2
    assert "does not rest on its support" in capsys.readouterr().err
