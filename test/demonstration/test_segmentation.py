"""Segmentation of synthetic pick-and-place demonstrations, clean and corrupted like real estimator output."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest

from demo_planner_ros.demonstration.model import Demonstration
from demo_planner_ros.demonstration.segmentation import (
    DemonstrationError,
    SegmentationParams,
    _window_medians,
    debounce,
    make_snapper,
    robust_pose,
    segment,
)
from demo_planner_ros.geometry import pose_distance, quat_xyzw_to_matrix, xyzquat_from_se3, yaw_of
from demo_planner_ros.scene.types import ContactSurface, Handle, ObjectType, Shape

GAP = 0.001
TABLE_Z, SHELF_Z = 0.75, 1.0
HALF = (0.03, 0.05, 0.08)  # box half extents


def rect(x0: float, x1: float, y0: float, y1: float, z: float) -> np.ndarray:
    return np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]])  # CCW seen from above


TABLE = ContactSurface("table_surface", (rect(0.6 - 0.75, 0.6 + 0.75, -0.55, 0.55, TABLE_Z),))
SHELF = ContactSurface("shelf_board", (rect(0.95, 1.30, -0.5, 0.5, SHELF_Z),))
SUPPORTS = [TABLE, SHELF]


def box_type(half: tuple[float, float, float] = HALF) -> ObjectType:
    faces = []
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3
        for sign in (1.0, -1.0):
            corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
            if sign < 0:
                corners.reverse()  # keeps the normal pointing out
            face = np.zeros((4, 3))
            for k, (u, v) in enumerate(corners):
                face[k, a], face[k, b], face[k, c] = sign * half[a], u * half[b], v * half[c]
            faces.append(face)
    handles = (Handle("handleZpx", pin.SE3(pin.rpy.rpyToMatrix(0, np.pi / 2, 0), np.array([0, 0, 0.05])), 0.06),
               Handle("handleYpx", pin.SE3(pin.rpy.rpyToMatrix(np.pi / 2, 0, 0), np.array([0, 0.02, 0])), 0.06))
    return ObjectType("box", (Shape("box", "box", tuple(2 * h for h in half)),), handles,
                      ContactSurface("box_surface", tuple(faces)), half)


BOX = box_type()
TYPES = {"a": BOX, "b": BOX, "c": BOX}


def upright(x: float, y: float, yaw: float, z: float = TABLE_Z) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(0, 0, yaw), np.array([x, y, z + HALF[2] + GAP]))


def on_side(x: float, y: float, yaw: float, z: float = TABLE_Z) -> pin.SE3:
    # Rx(90 deg) turns the object's -y face down.
    return pin.SE3(pin.rpy.rpyToMatrix(0, 0, yaw) @ pin.rpy.rpyToMatrix(np.pi / 2, 0, 0),
                   np.array([x, y, z + HALF[1] + GAP]))


@dataclass
class Truth:
    demo: Demonstration
    stages: list[dict[str, pin.SE3]]
    stage_supports: list[dict[str, str]]
    grasp_order: list[str]
    world: np.ndarray  # (n, T, 7) noise-free poses


START = {"a": upright(0.3, -0.3, 0.3), "b": on_side(0.5, 0.2, 1.0), "c": upright(0.2, 0.3, -1.2)}
MOVES = [("a", upright(1.1, 0.2, -0.5, SHELF_Z), "shelf_board"),
         ("b", upright(0.8, -0.3, 2.0), "table_surface"),
         ("c", upright(0.4, 0.0, 0.0), "table_surface"),
         ("c", upright(1.15, -0.2, 0.7, SHELF_Z), "shelf_board")]


def make_demo(start=START, moves=MOVES, first_rest: int = 28, rest: int = 20, rate: float = 30.0) -> Truth:
    """rest, then per move: grasp (hand closing), lift, carry, set down, hold, release, rest."""
    ids = list(start)
    current = dict(start)
    frames: list[list[np.ndarray]] = []
    held: list[str | None] = []

    def emit(moving: str | None, pose: pin.SE3 | None, n: int = 1) -> None:
        for _ in range(n):
            frames.append([xyzquat_from_se3(pose if oid == moving else current[oid]) for oid in ids])
            held.append(moving)

    emit(None, None, first_rest)
    stages = [dict(current)]
    supports = [{oid: "table_surface" for oid in ids}]
    for oid, target, support in moves:
        src = current[oid]
        emit(oid, src, 6)  # hand closing
        up_z = max(src.translation[2], target.translation[2]) + 0.12
        above_src = pin.SE3(src.rotation, np.r_[src.translation[:2], up_z])
        above_dst = pin.SE3(target.rotation, np.r_[target.translation[:2], up_z])
        for s in np.linspace(0, 1, 8, endpoint=False):
            emit(oid, pin.SE3(src.rotation, (1 - s) * src.translation + s * above_src.translation))
        turn = pin.log3(src.rotation.T @ target.rotation)
        for s in np.linspace(0, 1, 20, endpoint=False):
            emit(oid, pin.SE3(src.rotation @ pin.exp3(s * turn),
                              (1 - s) * above_src.translation + s * above_dst.translation))
        for s in np.linspace(0, 1, 8):
            emit(oid, pin.SE3(target.rotation, (1 - s) * above_dst.translation + s * target.translation))
        emit(oid, target, 6)  # holding still, then release
        current[oid] = target
        emit(None, None, rest)
        stages.append(dict(current))
        supports.append({**supports[-1], oid: support})
    world = np.array(frames).transpose(1, 0, 2)
    grasped = np.array([[h == oid for h in held] for oid in ids])
    times = np.arange(len(held)) / rate
    demo = Demonstration(ids, times, world.copy(), grasped)
    return Truth(demo, stages, supports, [m[0] for m in moves], world)


def corrupt(truth: Truth, rng: np.random.Generator, jitter: bool = False, outliers: bool = False,
            flicker: bool = False, nan_rows: bool = False, drop: bool = False, quat_scale: bool = False) -> Truth:
    demo = truth.demo
    poses, grasped, times = demo.poses.copy(), demo.grasped.copy(), demo.times.copy()
    n, t = grasped.shape
    if jitter:  # 5 mm and 2 degrees per axis
        for i in range(n):
            for f in range(t):
                r = quat_xyzw_to_matrix(poses[i, f, 3:])
                r = r @ pin.exp3(rng.normal(0, np.radians(2), 3))
                poses[i, f, :3] += rng.normal(0, 0.005, 3)
                poses[i, f, 3:] = pin.Quaternion(r).coeffs()
    if outliers:  # 5 % of frames 0.2 m off, with a random rotation
        for i in range(n):
            for f in np.flatnonzero(rng.random(t) < 0.05):
                d = rng.normal(size=3)
                poses[i, f, :3] += 0.2 * d / np.linalg.norm(d)
                r = quat_xyzw_to_matrix(poses[i, f, 3:]) @ pin.exp3(rng.normal(0, 1, 3))
                poses[i, f, 3:] = pin.Quaternion(r).coeffs()
    if flicker:
        for i in range(n):
            runs = np.flatnonzero(np.diff(np.r_[0, grasped[i].astype(int), 0]))
            for a, _ in zip(runs[::2], runs[1::2]):  # a 2-frame false release inside each grasp
                grasped[i, a + 20:a + 22] = False
        for f in range(10, t - 10, 37):  # 2-frame false grasps, some while another object is held
            grasped[(f // 37) % n, f:f + 2] = True
    if quat_scale:
        poses[..., 3:] *= rng.uniform(0.992, 1.008, (n, t, 1))
    if nan_rows:
        mask = rng.random((n, t)) < 0.03
        poses[mask] = np.nan
    world = truth.world
    if drop:  # drop 10 % of frames: non-uniform times
        keep = np.sort(rng.choice(t, int(0.9 * t), replace=False))
        poses, grasped, times, world = poses[:, keep], grasped[:, keep], times[keep], world[:, keep]
    demo = Demonstration(list(demo.object_ids), times, poses, grasped)
    return Truth(demo, truth.stages, truth.stage_supports, truth.grasp_order, world)


def lowest_face(pose: pin.SE3) -> tuple[float, float]:
    """(lowest contact vertex height above the plane it rests on, cos between face normal and -z)."""
    best = None
    for face in BOX.contact.polygons:
        n = pose.rotation @ np.cross(face[1] - face[0], face[2] - face[1])
        cos = -n[2] / np.linalg.norm(n)
        if best is None or cos > best[1]:
            best = (float(np.min((pose.translation + face @ pose.rotation.T)[:, 2])), cos)
    return best


def check_against_truth(seg, truth: Truth, max_t: float = 0.005, max_r: float = np.radians(2)) -> None:
    assert [g.object_id for g in seg.grasps] == truth.grasp_order
    assert len(seg.placements) == len(truth.stages)
    for stage, expected, supports in zip(seg.placements, truth.stages, truth.stage_supports):
        assert stage.supports == supports
        for oid, pose in expected.items():
            dt, dr = pose_distance(stage.poses[oid], pose)
            assert dt < max_t and dr < max_r, (oid, dt, np.degrees(dr))
            height, cos = lowest_face(stage.poses[oid])
            plane = SHELF_Z if supports[oid] == "shelf_board" else TABLE_Z
            assert height - plane == pytest.approx(GAP, abs=1e-9)
            assert cos == pytest.approx(1.0, abs=1e-12)


# --------------------------------------------------------------------------------------------------


def test_box_fixture_faces_point_out():
    for face in BOX.contact.polygons:
        n = np.cross(face[1] - face[0], face[2] - face[1])
        assert np.dot(n, face.mean(axis=0)) > 0


def test_clean_demo_exact():
    truth = make_demo()
    seg = segment(truth.demo, TYPES, SUPPORTS)
    check_against_truth(seg, truth, max_t=1e-9, max_r=1e-9)
    assert seg.warnings == []
    assert seg.object_ids == ["a", "b", "c"]
    # Stage frame ranges tile the gaps between grasps.
    assert seg.placements[0].frames == (0, seg.grasps[0].first_frame - 1)
    for j, g in enumerate(seg.grasps):
        assert seg.placements[j + 1].frames[0] == g.last_frame + 1
    assert seg.placements[-1].frames[1] == truth.demo.num_frames - 1
    # In-hand poses cover every grasped frame, first one at the resting pose.
    g = seg.grasps[0]
    assert len(g.in_hand_poses) == g.last_frame - g.first_frame + 1
    np.testing.assert_allclose(g.in_hand_poses[0], xyzquat_from_se3(START["a"]), atol=1e-12)
    np.testing.assert_array_equal(g.frame_indices, np.arange(g.first_frame, g.last_frame + 1))


@pytest.mark.parametrize("case", ["flicker", "jitter_outliers", "drop", "nan_rows", "quat_scale", "all"])
def test_robust_to_estimator_output(case):
    rng = np.random.default_rng(7)
    flags = dict(flicker=case in ("flicker", "all"), jitter=case in ("jitter_outliers", "all"),
                 outliers=case in ("jitter_outliers", "all"), drop=case in ("drop", "all"),
                 nan_rows=case in ("nan_rows", "all"), quat_scale=case in ("quat_scale", "all"))
    truth = corrupt(make_demo(), rng, **flags)
    seg = segment(truth.demo, TYPES, SUPPORTS)
    check_against_truth(seg, truth)
    if flags["nan_rows"]:
        assert any("NaN pose dropped" in w and "'b'" in w for w in seg.warnings)
    if flags["flicker"]:
        assert any("short grasp" in w for w in seg.warnings)
        assert any("short release" in w for w in seg.warnings)


def test_nan_warning_names_frame_and_object():
    truth = make_demo()
    truth.demo.poses[1, 37] = np.nan
    truth.demo.poses[1, 38, 2] = np.nan
    seg = segment(truth.demo, TYPES, SUPPORTS)
    assert seg.warnings == ["object 'b': NaN pose dropped in frame(s) 37-38"]
    check_against_truth(seg, truth, max_t=1e-9, max_r=1e-9)


def test_in_hand_outliers_filtered():
    rng = np.random.default_rng(3)
    truth = corrupt(make_demo(), rng, jitter=True, outliers=True)
    seg = segment(truth.demo, TYPES, SUPPORTS)
    for g in seg.grasps:
        i = seg.object_ids.index(g.object_id)
        err = np.linalg.norm(g.in_hand_poses[:, :3] - truth.world[i, g.frame_indices, :3], axis=1)
        assert err.max() < 0.03
        assert len(g.frame_indices) >= 0.85 * (g.last_frame - g.first_frame + 1)
        np.testing.assert_allclose(np.linalg.norm(g.in_hand_poses[:, 3:], axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("frames", [1, 2, 5, 7, 8, 40])
def test_window_medians_cut_the_window_at_both_ends(frames):
    values = np.random.default_rng(frames).normal(size=(frames, 3, 3))
    expected = np.array([np.median(values[max(0, j - 3):j + 4], axis=0) for j in range(frames)])
    np.testing.assert_array_equal(_window_medians(values, 3), expected)


def test_low_confidence_frames_dropped():
    truth = make_demo()
    demo = truth.demo
    demo.poses[0, 5:8, :3] += 0.5  # garbage the estimator flagged
    demo.confidence = np.ones(demo.grasped.shape)
    demo.confidence[0, 5:8] = 0.01
    seg = segment(demo, TYPES, SUPPORTS, SegmentationParams(min_confidence=0.2))
    check_against_truth(seg, truth, max_t=1e-9, max_r=1e-9)
    assert any("'a'" in w and "5-7" in w and "confidence" in w for w in seg.warnings)


def test_custom_snapper_is_used():
    truth = make_demo()
    default = make_snapper(TYPES, SUPPORTS)
    calls = []

    def snap(oid, pose):
        calls.append(oid)
        return default(oid, pose)

    seg = segment(truth.demo, TYPES, SUPPORTS, snap=snap)
    assert sorted(calls) == ["a", "a", "b", "b", "c", "c", "c"]  # one per resting span
    check_against_truth(seg, truth, max_t=1e-9, max_r=1e-9)


# ---- failures ---------------------------------------------------------------------------------------


def test_two_objects_held_at_once():
    truth = make_demo()
    g = truth.demo.grasped
    a_last = int(np.flatnonzero(g[0])[-1])
    g[1, a_last - 9:a_last + 1] = True  # 'b' grasped during the last 10 frames of 'a'
    with pytest.raises(DemonstrationError, match=rf"'a' and 'b' .* frame {a_last - 9}\b"):
        segment(truth.demo, TYPES, SUPPORTS)


def test_held_at_end():
    full = make_demo().demo
    cut = int(np.flatnonzero(full.grasped[2])[-1]) - 20  # middle of the last carry of 'c'
    demo = Demonstration(full.object_ids, full.times[:cut], full.poses[:, :cut], full.grasped[:, :cut])
    first = int(np.flatnonzero(np.diff(demo.grasped[2].astype(int)) == 1)[-1]) + 1
    with pytest.raises(DemonstrationError, match=rf"'c' is held at the end .*frame {first}\b.*{cut - 1}"):
        segment(demo, TYPES, SUPPORTS)


def test_held_from_start():
    truth = make_demo()
    truth.demo.grasped[1, :8] = True
    with pytest.raises(DemonstrationError, match=r"'b' is held from the first frame \(frames 0-7\)"):
        segment(truth.demo, TYPES, SUPPORTS)


def test_unknown_object():
    with pytest.raises(DemonstrationError, match=r"'b' .*no object type"):
        segment(make_demo().demo, {"a": BOX, "c": BOX}, SUPPORTS)


def test_no_support_within_3cm():
    start = {**START, "c": upright(0.2, 0.3, -1.2, TABLE_Z + 0.05)}  # floating 5 cm up
    truth = make_demo(start=start)
    first = int(np.flatnonzero(truth.demo.grasped[2])[0])
    with pytest.raises(DemonstrationError,
                       match=rf"'c' resting in frames 0-{first - 1} .*no support.*'table_surface', \+5\.1 cm"):
        segment(truth.demo, TYPES, SUPPORTS)
    # 2.5 cm up still snaps down onto the table.
    start = {**START, "c": upright(0.2, 0.3, -1.2, TABLE_Z + 0.025)}
    seg = segment(make_demo(start=start).demo, TYPES, SUPPORTS)
    assert seg.placements[0].poses["c"].translation[2] == pytest.approx(TABLE_Z + HALF[2] + GAP, abs=1e-12)


def test_no_support_off_the_table():
    moves = [("a", upright(1.5, 0.0, 0.0), "table_surface")]  # table ends at x = 1.35
    with pytest.raises(DemonstrationError, match=r"'a' resting in frames \d+-\d+ .*no support polygon"):
        segment(make_demo(moves=moves).demo, TYPES, SUPPORTS)


def test_fewer_than_two_frames():
    demo = Demonstration(["a"], [0.0], np.array([[xyzquat_from_se3(START["a"])]]), [[False]])
    with pytest.raises(DemonstrationError, match="1 frame"):
        segment(demo, TYPES, SUPPORTS)


def test_resting_object_moves_without_grasp():
    truth = make_demo()
    b_first = int(np.flatnonzero(truth.demo.grasped[1])[0])
    truth.demo.poses[1, 40:b_first, 0] += 0.04  # 'b' slides 4 cm while 'a' is being moved
    with pytest.raises(DemonstrationError,
                       match=rf"'b' moves 4\.0 cm between frame \d+ .* frame \d+ .*0-{b_first - 1}"):
        segment(truth.demo, TYPES, SUPPORTS)
    # A 2 cm slide is within tolerance: it is averaged, not refused.
    truth = make_demo()
    truth.demo.poses[1, 40:b_first, 0] += 0.02
    segment(truth.demo, TYPES, SUPPORTS)


def test_bad_quaternion_norm_refused():
    truth = make_demo()
    truth.demo.poses[0, 37, 3:] *= 1.05
    with pytest.raises(DemonstrationError, match=r"'a', frame 37 .*norm 1\.0500"):
        segment(truth.demo, TYPES, SUPPORTS)
    truth = make_demo()
    truth.demo.poses[0, 37, 3:] *= 1.009  # within tolerance: normalized
    check_against_truth(segment(truth.demo, TYPES, SUPPORTS), truth, max_t=1e-9, max_r=1e-9)


def test_times_must_increase():
    truth = make_demo()
    truth.demo.times[50] = truth.demo.times[49]
    with pytest.raises(DemonstrationError, match="frame 50"):
        segment(truth.demo, TYPES, SUPPORTS)


# ---- building blocks --------------------------------------------------------------------------------


def test_debounce():
    g = np.zeros(40, dtype=bool)
    g[5:7] = True  # false grasp (2 frames)
    g[10:20] = True
    g[22:30] = True  # false release 20-21
    clean, filled, dropped = debounce(g, 5, 5)
    expected = np.zeros(40, dtype=bool)
    expected[10:30] = True
    np.testing.assert_array_equal(clean, expected)
    assert filled == [(20, 21)] and dropped == [(5, 6)]


def test_robust_pose_rejects_outliers():
    rng = np.random.default_rng(0)
    r0 = pin.rpy.rpyToMatrix(0.2, -0.1, 1.0)
    t0 = np.array([0.5, 0.1, 0.8])
    rs = np.array([r0 @ pin.exp3(rng.normal(0, np.radians(2), 3)) for _ in range(60)])
    ts = t0 + rng.normal(0, 0.005, (60, 3))
    ts[:6] += 0.2
    rs[:6] = [pin.exp3(rng.normal(0, 2, 3)) for _ in range(6)]
    t, r, inliers = robust_pose(ts, rs)
    assert not inliers[:6].any() and inliers[6:].mean() > 0.9
    assert np.linalg.norm(t - t0) < 0.003
    assert np.linalg.norm(pin.log3(r0.T @ r)) < np.radians(1)
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)


# The default snapper is scene/placement.py's (test/scene/test_placement.py); these check what the
# segmentation sees of it: the pose and the name of the support surface.
SNAP = make_snapper(TYPES, SUPPORTS)


def test_snap_tilted_and_high():
    rough = pin.SE3(pin.rpy.rpyToMatrix(np.radians(3), np.radians(-2), 0.8), np.array([0.4, 0.1, 0.85]))
    snapped, name = SNAP("a", rough)
    assert name == "table_surface"
    np.testing.assert_allclose(snapped.translation[:2], rough.translation[:2], atol=1e-15)
    assert yaw_of(snapped.rotation) == pytest.approx(0.8, abs=2e-3)
    height, cos = lowest_face(snapped)
    assert height == pytest.approx(TABLE_Z + GAP, abs=1e-12) and cos == pytest.approx(1.0, abs=1e-12)


def test_snap_picks_the_face_down_and_the_nearest_plane():
    rough = on_side(1.1, 0.0, 0.4, SHELF_Z)
    rough = pin.SE3(rough.rotation, rough.translation + [0, 0, -0.01])  # 1 cm into the board
    snapped, name = SNAP("b", rough)
    assert name == "shelf_board"  # the table below is 25 cm away
    assert pose_distance(snapped, on_side(1.1, 0.0, 0.4, SHELF_Z)) == pytest.approx((0.0, 0.0), abs=1e-12)


def test_snap_refuses_far_or_overhanging():
    far = upright(0.4, 0.0, 0.0, TABLE_Z + 0.035)
    assert SNAP("a", far) is None
    edge = upright(1.355, 0.0, 0.0)  # more than half the face hangs over: 3.5 cm back is too far
    assert SNAP("a", edge) is None
    over = upright(1.33, 0.0, 0.0)  # 1 cm over the table edge: pushed back
    snapped, name = SNAP("a", over)
    assert name == "table_surface" and snapped.translation[0] == pytest.approx(1.32, abs=1e-8)
    inside = upright(1.35 - HALF[0], 0.0, 0.0)  # face edge on the table edge: closed test
    assert SNAP("a", inside)[1] == "table_surface"


# ---- moving supports (a tray carried around, the robot platform) -------------------------------------

TRAY = ContactSurface("tray_surface", (rect(-0.3, 0.3, -0.2, 0.2, 0.0),))  # in the tray frame
TRAY_START = pin.SE3(pin.rpy.rpyToMatrix(0, 0, 0.2), np.array([1.9, 0.0, 0.6]))
TRAY_END = pin.SE3(pin.rpy.rpyToMatrix(0, 0, 0.9), np.array([2.3, 1.4, 0.6]))
ON_TRAY = upright(0.1, -0.05, 0.4, 0.0)  # tray frame


def tray_demo(slide: float = 0.0, end: pin.SE3 = TRAY_END, rate: float = 30.0
              ) -> tuple[Demonstration, pin.SE3, pin.SE3]:
    """'a' from the table onto the tray, the tray drives (turning 0.7 rad) with 'a' on it, 'a' from the
    tray onto the shelf; 'b' stays on the table. `slide` (m): 'a' slides that far on the tray (its
    x axis) during the drive. Returns (demo, a's table pose, a's shelf pose)."""
    ids = ["a", "b", "tray"]
    a_table, a_shelf, b = upright(0.3, -0.3, 0.3), upright(1.1, 0.2, -0.5, SHELF_Z), on_side(0.5, 0.2, 1.0)
    rows: list[list[np.ndarray]] = []
    held: list[bool] = []

    def emit(a: pin.SE3, tray: pin.SE3, hold: bool, n: int = 1) -> None:
        for _ in range(n):
            rows.append([xyzquat_from_se3(a), xyzquat_from_se3(b), xyzquat_from_se3(tray)])
            held.append(hold)

    def carry(src: pin.SE3, dst: pin.SE3, tray: pin.SE3) -> None:
        emit(src, tray, True, 6)
        turn = pin.log3(src.rotation.T @ dst.rotation)
        for s in np.linspace(0, 1, 30):
            lift = 0.15 * np.sin(np.pi * s)
            emit(pin.SE3(src.rotation @ pin.exp3(s * turn),
                         (1 - s) * src.translation + s * dst.translation + [0, 0, lift]), tray, True)
        emit(dst, tray, True, 6)

    emit(a_table, TRAY_START, False, 30)
    carry(a_table, TRAY_START * ON_TRAY, TRAY_START)
    emit(TRAY_START * ON_TRAY, TRAY_START, False, 20)
    log = pin.log6(TRAY_START.inverse() * end)
    for s in np.linspace(0, 1, 80):
        u = s * s * (3 - 2 * s)
        tray = TRAY_START * pin.exp6(u * log)
        emit(tray * pin.SE3(np.eye(3), np.array([slide * u, 0.0, 0.0])) * ON_TRAY, tray, False)
    moved = end * pin.SE3(np.eye(3), np.array([slide, 0.0, 0.0])) * ON_TRAY
    emit(moved, end, False, 20)
    carry(moved, a_shelf, end)
    emit(a_shelf, end, False, 25)
    poses = np.array(rows).transpose(1, 0, 2)
    grasped = np.array([held, [False] * len(held), [False] * len(held)])
    return Demonstration(ids, np.arange(len(held)) / rate, poses, grasped), a_table, a_shelf


def test_object_on_a_moving_tray_is_placed_in_the_tray_frame():
    demo, a_table, a_shelf = tray_demo()
    seg = segment(demo, {"a": BOX, "b": BOX}, SUPPORTS, moving_supports={"tray": TRAY})
    assert seg.object_ids == ["a", "b"] and [g.object_id for g in seg.grasps] == ["a", "a"]
    assert [s.supports["a"] for s in seg.placements] == ["table_surface", "tray/tray_surface", "shelf_board"]
    assert [s.relative_to for s in seg.placements] == [{}, {"a": "tray"}, {}]
    assert all(s.supports["b"] == "table_surface" for s in seg.placements)
    for stage, expected in zip(seg.placements, (a_table, ON_TRAY, a_shelf)):
        assert pose_distance(stage.poses["a"], expected) == pytest.approx((0.0, 0.0), abs=1e-9)
    np.testing.assert_allclose(seg.support_tracks["tray"], demo.poses[2])
    assert seg.warnings == []


def test_object_on_a_parked_tray_is_placed_in_the_tray_frame_too():
    demo, _, _ = tray_demo(end=TRAY_START)  # the tray never moves: constant in both frames
    seg = segment(demo, {"a": BOX, "b": BOX}, SUPPORTS, moving_supports={"tray": TRAY})
    assert seg.placements[1].relative_to == {"a": "tray"}
    assert pose_distance(seg.placements[1].poses["a"], ON_TRAY) == pytest.approx((0.0, 0.0), abs=1e-9)


def test_object_on_a_moving_tray_with_estimator_noise():
    rng = np.random.default_rng(5)
    demo, _, _ = tray_demo()
    n, t = demo.grasped.shape
    for i in range(n):  # 5 mm and 2 degrees per axis per frame, the tray included; 3 % outliers
        for f in range(t):
            r = quat_xyzw_to_matrix(demo.poses[i, f, 3:]) @ pin.exp3(rng.normal(0, np.radians(2), 3))
            demo.poses[i, f, 3:] = pin.Quaternion(r).coeffs()
            demo.poses[i, f, :3] += rng.normal(0, 0.005, 3) + (0.15 if rng.random() < 0.03 else 0.0)
    seg = segment(demo, {"a": BOX, "b": BOX}, SUPPORTS, moving_supports={"tray": TRAY})
    assert seg.placements[1].relative_to == {"a": "tray"}
    dt, dr = pose_distance(seg.placements[1].poses["a"], ON_TRAY)
    assert dt < 0.005 and dr < np.radians(2), (dt, np.degrees(dr))


def test_object_sliding_on_a_moving_tray_is_refused():
    demo, _, _ = tray_demo(slide=0.05)
    with pytest.raises(DemonstrationError,
                       match=r"'a' moves 5\.0 cm relative to its moving support 'tray' between frame \d+ .*"
                             r"no grasp of it"):
        segment(demo, {"a": BOX, "b": BOX}, SUPPORTS, moving_supports={"tray": TRAY})
    # 1 cm is within the rest tolerance: averaged, still on the tray.
    demo, _, _ = tray_demo(slide=0.01)
    seg = segment(demo, {"a": BOX, "b": BOX}, SUPPORTS, moving_supports={"tray": TRAY})
    assert seg.placements[1].supports["a"] == "tray/tray_surface"


def test_moving_support_rules():
    demo, _, _ = tray_demo()
    with pytest.raises(DemonstrationError, match=r"'tray' .*no object type"):  # not declared moving
        segment(demo, {"a": BOX, "b": BOX}, SUPPORTS)
    demo.grasped[2, 100:120] = True
    with pytest.raises(DemonstrationError, match=r"'tray' is a moving support .* held in frames 100-119"):
        segment(demo, {"a": BOX, "b": BOX}, SUPPORTS, moving_supports={"tray": TRAY})


def test_waiter_bag_rests_on_the_robot_platform_in_its_frame():
    """The bundled waiter bag: the `robot_platform` row is recognised by default (KMR platform
    surface), the on-tray stages are platform-frame poses, and the planner takes them as they are."""
    from pathlib import Path

    from demo_planner_ros.demonstration.mcap_io import read_demonstration_bag
    from demo_planner_ros.planning.problem import build_problem, support_surfaces_for_segmentation
    from demo_planner_ros.scene.scene import Scene
    from demo_planner_ros.scene.task import ROBOT_PLATFORM, load_task

    task = load_task("waiter")
    demo = read_demonstration_bag(Path(__file__).resolve().parents[2] / "bags" / "waiter.mcap").demonstration
    scene = Scene(task)
    fixed = [s for s in support_surfaces_for_segmentation(scene) if not s.name.startswith(ROBOT_PLATFORM)]
    seg = segment(demo, scene.object_types, fixed)
    assert [g.object_id for g in seg.grasps] == task.sequence and len(seg.grasps) == 6
    stages = task.stages()
    on_tray = 0
    for k, stage in enumerate(seg.placements):
        for oid, pose in stage.poses.items():
            expected = stages[k][oid]
            assert (stage.relative_to.get(oid) == ROBOT_PLATFORM) == expected.on_robot
            if expected.on_robot:
                on_tray += 1
                assert stage.supports[oid] == "robot_platform/kmr_surface"
            dt, dr = pose_distance(pose, expected.pose)
            assert dt < 0.005 and dr < np.radians(2), (k, oid, dt, np.degrees(dr))
    assert on_tray == 9
    problem = build_problem(Scene(task, robot_pose_id=3), demo)  # another base pose: same platform-frame poses
    for k, stage in enumerate(problem.scene.stages):
        for oid, placement in stage.items():
            assert placement.support == stages[k][oid].support
            if placement.on_robot:
                assert placement.pose.isApprox(seg.placements[k].poses[oid], 1e-12)
