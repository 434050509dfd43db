"""Synthesized demonstrations: the bundled bags segment back to their tasks, the true carries are
collision-free, synthesis is deterministic and the noise is what it claims to be."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from demo_planner_ros.cli import main as cli_main
from demo_planner_ros.demonstration.mcap_io import read_demonstration_bag
from demo_planner_ros.demonstration.synthesis import (
    PLATFORM_ID,
    PathChecker,
    SynthesisError,
    SynthParams,
    check_demonstration,
    check_platform_drives,
    quat_angle,
    synthesize,
    synthesize_with_report,
)
from demo_planner_ros.geometry import pose_distance, se3_from_xyzquat
from demo_planner_ros.planning.problem import build_problem
from demo_planner_ros.scene.furniture import make_furniture
from demo_planner_ros.scene.object_models import convex_model
from demo_planner_ros.scene.objects import object_type
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import Task, load_task, task_from_dict

REPO = Path(__file__).resolve().parents[2]
BUNDLED = ["shelf_1", "shelf_2", "shelf_3", "tunnel", "waiter"]


def _bag(name: str):
    path = REPO / "bags" / f"{name}.mcap"
    assert path.is_file(), f"{path} missing: run demo-planner synth --task {name} --seed 1 --out {path}"
    assert path.stat().st_size < 5 * 1024 * 1024
    return read_demonstration_bag(path)


def _assert_segments_to_task(task: Task, demo) -> tuple[float, float]:
    """The planner's problem built from `demo` has the task's placements (robot platform ones in the
    platform frame) within 5 mm / 2 degrees, and its pick order."""
    problem = build_problem(Scene(task), demo)
    assert [g.object_id for g in problem.segmentation.grasps] == task.sequence == problem.picks
    stages = task.stages()
    assert len(problem.scene.stages) == len(stages)
    worst_t = worst_r = 0.0
    for k, stage in enumerate(problem.scene.stages):
        assert set(stage) == set(task.object_ids)
        for oid, placement in stage.items():
            expected = stages[k][oid]
            assert placement.support == expected.support, (k, oid, placement.support)
            dt, dr = pose_distance(placement.pose, expected.pose)
            worst_t, worst_r = max(worst_t, dt), max(worst_r, dr)
    assert worst_t <= 0.005 and worst_r <= np.radians(2.0), (task.name, worst_t, np.degrees(worst_r))
    return worst_t, worst_r


@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_bag_segments_to_the_task_placements(name):
    contents = _bag(name)
    assert contents.metadata["task"] == name
    assert contents.ground_truth is not None
    task = load_task(name)
    _assert_segments_to_task(task, contents.demonstration)
    # The bag is what the current synthesizer makes with seed 1 (regenerate it when this fails).
    noisy, truth = synthesize(task, 1)
    for made, stored in ((noisy, contents.demonstration), (truth, contents.ground_truth)):
        assert made.object_ids == stored.object_ids
        np.testing.assert_allclose(stored.times, made.times, atol=1e-9)
        np.testing.assert_allclose(stored.poses, made.poses, atol=1e-12, equal_nan=True)
        np.testing.assert_array_equal(stored.grasped, made.grasped)


@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_truth_is_collision_free_and_rests_on_the_placements(name):
    contents = _bag(name)
    task, truth = load_task(name), contents.ground_truth
    checks = check_demonstration(task, truth, substeps=10)  # 10 poses per frame interval
    assert len(checks) == len(task.sequence)
    for c in checks:
        assert c.ok, (c.object_id, c.collisions[:5])
        assert c.samples > 100 and c.min_clearance > 0.0
    # Resting frames are the task placements exactly; the flags only mark the carries.
    stages = task.stages()
    for i, oid in enumerate(truth.object_ids):
        if oid == PLATFORM_ID:
            assert not truth.grasped[i].any() and not contents.demonstration.grasped[i].any()
            continue
        assert not truth.grasped[i, 0] and not truth.grasped[i, -1]
        k0 = [k for k, s in enumerate(task.sequence) if s == oid]
        np.testing.assert_allclose(truth.poses[i, 0, :3], stages[0][oid].pose.translation, atol=1e-12)
        np.testing.assert_allclose(truth.poses[i, -1, :3], stages[-1][oid].pose.translation, atol=1e-12)
        assert len(k0) == int(np.sum(np.diff(truth.grasped[i].astype(int)) == 1))
    assert not truth.grasped.sum(axis=0).max() > 1  # one hand


def test_tunnel_object_crosses_the_wall_plane_through_the_opening():
    task = load_task("tunnel")
    truth = _bag("tunnel").ground_truth
    tunnel = next(f for f in task.furniture if f.type == "tunnel")
    a, b, c = tunnel.params["lengths"]
    w = tunnel.params["collision_walls_thickness"]
    origin = tunnel.pose.translation
    shape = object_type(task.objects[0].type).shapes[0]
    corners = convex_model(shape.model).vertices   # the sugar box's collision model, a convex hull
    crossing = 0
    for pose in truth.poses[0]:
        qx, qy, qz, qw = pose[3:]
        r = pin.Quaternion(qw, qx, qy, qz).toRotationMatrix()
        world = corners @ r.T + pose[:3] - origin
        if world[:, 0].max() >= -w / 2 and world[:, 0].min() <= w / 2:  # touches the wall plane
            crossing += 1
            assert np.abs(world[:, 1]).max() < b / 2
            assert world[:, 2].max() < c and world[:, 2].min() > 0.0
    assert crossing > 20


def test_shelf_compartment_is_entered_horizontally_and_left_by_a_vertical_set_down():
    task = load_task("shelf_2")
    truth = _bag("shelf_2").ground_truth
    i = truth.object_ids.index("cracker_box")
    goal = task.object("cracker_box").placements[1].pose.translation
    shelf = make_furniture("shelf", "shelf", task.furniture[1].pose, task.furniture[1].params)
    front_y = min(s.placement.translation[1] - s.size[0] / 2 for s in shelf.shapes if s.name == "top_desk")
    under = truth.poses[i, :, 1] + 0.082 > front_y  # some part of the box below the top board
    assert under.sum() > 30
    z = truth.poses[i, under, 2]
    assert z.min() >= goal[2] - 1e-9 and z.max() <= goal[2] + SynthParams().slide_lift + 1e-9
    # Last moving frames: straight down onto the goal.
    moving = np.flatnonzero(np.linalg.norm(np.diff(truth.poses[i, :, :3], axis=0), axis=1) > 1e-6)
    tail = truth.poses[i, moving[-5]:moving[-1] + 2, :3]
    np.testing.assert_allclose(tail[:, :2], np.tile(goal[:2], (len(tail), 1)), atol=1e-4)


def test_synthesis_is_deterministic_per_seed():
    task = load_task("shelf_3")
    a_noisy, a_truth = synthesize(task, 7)
    b_noisy, b_truth = synthesize(task, 7)
    for x, y in ((a_noisy, b_noisy), (a_truth, b_truth)):
        np.testing.assert_array_equal(x.times, y.times)
        np.testing.assert_array_equal(x.poses, y.poses)  # NaN in the same places compares equal
        np.testing.assert_array_equal(x.grasped, y.grasped)
        np.testing.assert_array_equal(x.confidence, y.confidence)
    c_noisy, _ = synthesize(task, 8)
    assert c_noisy.poses.shape != a_noisy.poses.shape or not np.allclose(
        np.nan_to_num(c_noisy.poses), np.nan_to_num(a_noisy.poses))


def test_noise_statistics_match_the_parameters():
    params = SynthParams()
    task = load_task("shelf_3")
    res = [synthesize(task, seed, params) for seed in (3, 4)]
    residuals, angles, outliers, valid_count = [], [], 0, 0
    for noisy, truth in res:
        assert truth.num_frames - noisy.num_frames == params.missing_frames
        cols = np.searchsorted(truth.times, noisy.times)
        np.testing.assert_allclose(truth.times[cols], noisy.times)
        true_poses = truth.poses[:, cols]
        valid = np.all(np.isfinite(noisy.poses), axis=2)
        assert 0 < (~valid).sum() < 40  # a few NaN poses, near grasps
        norms = np.linalg.norm(noisy.poses[valid][:, 3:], axis=1)
        np.testing.assert_allclose(norms, 1.0, atol=1e-12)
        d = noisy.poses[valid][:, :3] - true_poses[valid][:, :3]
        far = np.linalg.norm(d, axis=1) > 0.04
        outliers += int(far.sum())
        valid_count += int(valid.sum())
        residuals.append(d[~far])
        angles.append(quat_angle(noisy.poses[valid][~far, 3:], true_poses[valid][~far, 3:]))
        # Contact flicker: the detected flags differ from the truth only in short runs.
        diff = noisy.grasped != truth.grasped[:, cols]
        assert 0 < diff.sum() <= 2 * params.flicker_frames[1]
    residuals, angles = np.concatenate(residuals), np.concatenate(angles)
    std = residuals.std(axis=0)
    assert np.all(np.abs(std - params.translation_sigma) < 0.1 * params.translation_sigma), std
    assert np.all(np.abs(residuals.mean(axis=0)) < 0.5e-3)
    rms = np.sqrt(np.mean(angles ** 2))  # angle of an isotropic rotation vector: rms = sigma * sqrt(3)
    assert abs(rms - params.rotation_sigma * np.sqrt(3)) < 0.1 * params.rotation_sigma * np.sqrt(3)
    assert 0.01 < outliers / valid_count < 0.035


def test_noise_free_parameters_give_the_truth():
    noisy, truth = synthesize(load_task("tunnel"), 5, SynthParams().without_noise())
    np.testing.assert_array_equal(noisy.poses, truth.poses)
    np.testing.assert_array_equal(noisy.grasped, truth.grasped)
    assert noisy.metadata["ground_truth"] == "false" and truth.metadata["ground_truth"] == "true"


def _back_table_task() -> Task:
    """shelf_2 with the cracker box starting on a table behind the shelf: the direct route to the
    compartment's opening goes through the shelf."""
    d = load_task("shelf_2").to_dict()
    d["furniture"].append({"id": "back_table", "type": "table",
                           "pose": {"xyz": [0.0, 1.45, 0.75], "quat_xyzw": [0, 0, 0, 1]},
                           "params": {"desk_size": [1.5, 0.5, 0.75], "leg_display": True}})
    d["objects"] = [d["objects"][0]]
    d["objects"][0]["placements"][0] = {"support": "back_table",
                                        "pose": {"xyz": [-0.3, 1.45, 0.858], "quat_xyzw": [0, 0, 0, 1]}}
    d["sequence"] = ["cracker_box"]
    return task_from_dict(d)


def test_blocked_route_is_replanned_over_the_obstacle():
    task = _back_table_task()
    result = synthesize_with_report(task, 2)
    carry = result.carries[0]
    assert carry.attempts > 1
    assert carry.transit_height > 1.2 + 0.107  # over the shelf top (1.2 m) with the box's half height
    assert all(c.ok for c in check_demonstration(task, result.truth, substeps=6))
    _assert_segments_to_task(task, result.noisy)


def test_robot_platform_placements_need_a_robot_with_a_platform():
    d = load_task("shelf_1").to_dict()
    d["objects"][0]["placements"][1] = {"support": "robot_platform",
                                        "pose": {"xyz": [0.0, 0.0, 0.81], "quat_xyzw": [0, 0, 0, 1]}}
    with pytest.raises(SynthesisError, match="robot platform, but none of its robots"):
        synthesize(task_from_dict(d), 1)


def test_placements_that_do_not_rest_are_refused():
    d = load_task("shelf_1").to_dict()
    d["objects"][0]["placements"][0]["pose"]["xyz"][2] += 0.005  # 6 mm over the table
    with pytest.raises(SynthesisError, match=r"task shelf_1: placement 0 of cracker_box does not rest on its "
                                             r"support 'table' \(nearest: face 2 at 6\.00\.\.6\.00 mm"):
        synthesize(task_from_dict(d), 1)


def _tray_frames(truth, task):
    """Per pick k, the frames before it during which stage k holds (truth flags of the carries)."""
    flags = truth.grasped[[truth.object_ids.index(o) for o in task.object_ids]].any(axis=0)
    edges = np.flatnonzero(np.diff(np.r_[0, flags.astype(np.int8), 0]))
    bounds = [0] + [x for a, b in zip(edges[::2], edges[1::2]) for x in (a, b)] + [truth.num_frames]
    return [np.arange(a, b) for a, b in zip(bounds[0::2], bounds[1::2])]


def test_waiter_objects_ride_rigidly_on_the_tray_which_drives_clear_of_the_furniture():
    task = load_task("waiter")
    contents = _bag("waiter")
    truth = contents.ground_truth
    assert truth.object_ids == task.object_ids + [PLATFORM_ID]
    j = truth.object_ids.index(PLATFORM_ID)
    assert not truth.grasped[j].any() and not contents.demonstration.grasped[j].any()
    # Every stage: objects on the platform sit at their placement in the tray frame, exactly.
    stages, spans = task.stages(), _tray_frames(truth, task)
    assert len(spans) == len(stages) == 7
    on_tray = 0
    for stage, frames in zip(stages, spans):
        for oid, placement in stage.items():
            i = truth.object_ids.index(oid)
            for f in frames[::7]:
                pose = se3_from_xyzquat(truth.poses[i, f])
                if placement.on_robot:
                    pose = se3_from_xyzquat(truth.poses[j, f]).inverse() * pose
                    on_tray += 1
                dt, dr = pose_distance(pose, placement.pose)
                assert dt < 1e-9 and dr < 1e-9, (oid, f, dt, dr)
    assert on_tray > 50
    # One drive, table side -> shelf side, while all three ride on the tray.
    moving = np.flatnonzero(np.linalg.norm(np.diff(truth.poses[j, :, :3], axis=0), axis=1) > 1e-9)
    assert moving.size > 60 and np.all(np.diff(moving) == 1)
    assert spans[3][0] < moving[0] and moving[-1] < spans[3][-1]
    start, end = truth.poses[j, 0, :3], truth.poses[j, -1, :3]
    assert start[1] < 1.3 and end[1] > 2.0 and np.linalg.norm(end - start) > 1.0
    checks = check_platform_drives(task, truth, substeps=4)
    assert [c.object_id for c in checks] == [PLATFORM_ID] + task.object_ids
    for c in checks:
        assert c.ok and c.min_clearance > 0.05, (c.object_id, c.min_clearance, c.closest)
    # The tray is also an obstacle of the carries: setting down on it comes within 1 mm or so.
    carries = check_demonstration(task, truth, substeps=4)
    assert all(c.ok for c in carries)
    assert min(c.min_clearance for c in carries if c.closest == PLATFORM_ID) < 0.004


def test_tray_noise_turns_about_its_surface_centre():
    task = load_task("waiter")
    params = SynthParams(outlier_rate=0.0)
    noisy, truth = synthesize(task, 4, params)
    j = truth.object_ids.index(PLATFORM_ID)
    cols = np.searchsorted(truth.times, noisy.times)
    centre = np.array([-0.16, 0.0, 0.7])  # kmr_surface rectangle centre, platform link frame
    err_centre, err_origin = [], []
    for f, g in enumerate(cols):
        a, b = se3_from_xyzquat(truth.poses[j, g]), se3_from_xyzquat(noisy.poses[j, f])
        err_centre.append(np.linalg.norm(a.act(centre) - b.act(centre)))
        err_origin.append(np.linalg.norm(a.translation - b.translation))
    # 5 mm per axis at the centre (rms of the norm ~8.7 mm); the link origin 0.72 m below moves more.
    assert 0.007 < np.sqrt(np.mean(np.square(err_centre))) < 0.0105
    assert np.sqrt(np.mean(np.square(err_origin))) > 0.02


def test_cli_synth_and_show_demo(tmp_path, capsys):
    bag = tmp_path / "t.mcap"
    assert cli_main(["synth", "--task", "tunnel", "--seed", "3", "--out", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "poses checked" in out and "sugar_box" in out
    contents = read_demonstration_bag(bag)
    assert contents.metadata["task"] == "tunnel" and contents.metadata["seed"] == "3"
    png = tmp_path / "t.png"
    assert cli_main(["show-demo", str(bag), "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    assert cli_main(["show-demo", str(bag), "--out", str(png), "--task", "shelf_1"]) == 2  # wrong task


def test_path_checker_sees_a_straight_carry_through_the_furniture():
    """The check the other tests rely on does find collisions: a direct arc from start to goal hits the
    tunnel roof / blocking wall and the shelf's top board."""
    for name, oid, hit in (("tunnel", "sugar_box", "tunnel/top_side"), ("shelf_2", "cracker_box", "shelf/top_desk")):
        task = load_task(name)
        spec = task.object(oid)
        start, goal = spec.placements[0].pose.translation, spec.placements[-1].pose.translation
        u = np.linspace(0.0, 1.0, 100)[:, None]
        poses = np.zeros((100, 7))
        poses[:, :3] = start + u * (goal - start) + 0.3 * np.sin(np.pi * u) * np.array([0, 0, 1])
        poses[:, 6] = 1.0
        result = PathChecker(task).check(oid, poses, {})
        assert not result.ok and hit in {n for _, n in result.collisions}
        assert result.samples == 100 and result.min_clearance <= 0.0
