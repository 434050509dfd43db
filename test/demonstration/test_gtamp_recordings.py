"""The five real GuidedTAMPBenchmark recordings (data/gtamp/recordings, BSD 3-Clause): each imports,
keeps its start and goal subgoals exactly, and its shipped task and bag segment into the recording's
grasps despite the estimator's noise."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from demo_planner_ros.demonstration.gtamp import (
    GtampImportError,
    import_recording,
    read_recording,
    read_robot_poses,
    same_pose,
    subgoal_breaks,
)
from demo_planner_ros.demonstration.mcap_io import read_demonstration_bag
from demo_planner_ros.demonstration.segmentation import DemonstrationError, SegmentationParams
from demo_planner_ros.geometry import se3_from_matrix
from demo_planner_ros.planning.problem import build_problem
from demo_planner_ros.scene.placement import is_placed
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import ROBOT_PLATFORM, load_task

ROOT = Path(__file__).resolve().parents[2]
RECORDINGS = ROOT / "data" / "gtamp" / "recordings"
TASKS = ROOT / "config" / "tasks"
# recording -> (robot with a pose file, pick order)
EXPECTED = {
    "shelf_0": ("panda", ["cracker_box"]),
    "shelf_1": ("panda", ["mustard_bottle", "cracker_box"]),
    "shelf_2": ("panda", ["cracker_box", "mustard_bottle", "bleach_cleanser"]),
    "tunnel_0": ("panda", ["sugar_box", "sugar_box"]),
    "waiter_0": ("kmr_iiwa", ["mustard_bottle", "sugar_box", "cracker_box", "cracker_box", "sugar_box",
                              "mustard_bottle"]),
}


def _import(name: str):
    robot, _ = EXPECTED[name]
    recording = read_recording(RECORDINGS / f"{name}.pkl")
    poses = read_robot_poses(RECORDINGS / f"{name}_{robot}_poses.pkl")
    return recording, import_recording(recording, {robot: poses}, f"gtamp_{name}")


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_real_recording_imports_with_exact_start_and_goal(name: str) -> None:
    recording, result = _import(name)
    task = result.task
    assert task.sequence == EXPECTED[name][1]
    stages = task.stages()
    scene = Scene(task, EXPECTED[name][0], 0)
    for o, oid in enumerate(task.object_ids):
        for stage, k in ((stages[0], 0), (stages[-1], -1)):
            subgoal = se3_from_matrix(recording.subgoal_poses[o, k])
            world = scene.object_pose(stage[oid], scene.start_configuration())
            assert np.allclose(world.homogeneous, subgoal.homogeneous, atol=1e-9), (oid, k)
    # Every placement of every stage passes the benchmark's placement test where it is.
    for k, stage in enumerate(stages):
        for oid, placement in stage.items():
            pose = scene.object_pose(placement, scene.start_configuration())
            surfaces = scene.support_surfaces()
            if placement.support == ROBOT_PLATFORM:
                continue  # on the platform only relative to it (checked in the waiter test)
            assert is_placed(scene.object_types[oid], pose, surfaces), (name, k, oid)


def test_resting_jitter_between_subgoals_is_within_the_benchmark_precision() -> None:
    """shelf_1's resting cracker box is not bit-identical between subgoals 0 and 1 (the reason the
    importer refused the recording), but within the benchmark's SE3 precision; 2 mm is not."""
    recording = read_recording(RECORDINGS / "shelf_1.pkl")
    a, b = (se3_from_matrix(recording.subgoal_poses[0, k]) for k in (0, 1))
    assert not np.array_equal(a.homogeneous, b.homogeneous)
    assert same_pose(a, b)
    moved = b.copy()
    moved.translation = b.translation + np.array([0.002, 0.0, 0.0])
    assert not same_pose(a, moved)
    names = ["cracker_box", "mustard_bottle"]
    subgoals = [[se3_from_matrix(recording.subgoal_poses[o, k]) for k in range(4)] for o in range(2)]
    assert subgoal_breaks(subgoals, names, [1, 0], platform=False) == []
    subgoals[0][1] = moved
    assert "cracker_box moves between subgoals 0 and 1 (2.0 mm" in subgoal_breaks(subgoals, names, [1, 0], False)[0]


def test_waiter_intermediate_placements_come_from_the_platform_frames() -> None:
    """waiter_0's intermediate subgoals are not used (listed as a warning: objects turn over between
    subgoals 5 and 6); each object's first grasp ends on the platform, at a pose from the frames."""
    _, result = _import("waiter_0")
    assert any("intermediate subgoals not used" in w and "changes pose between subgoals 5 and 6" in w
               for w in result.warnings)
    task = result.task
    for obj in task.objects:
        assert [p.support for p in obj.placements] == ["table", ROBOT_PLATFORM, "shelf"], obj.id
    assert [p.subgoal for p in result.placements if p.support == ROBOT_PLATFORM] == [None, None, None]
    # On the platform's surface, in its frame, and not inside each other.
    scene = Scene(task, "kmr_iiwa", 0)
    stage = task.stages()[3]  # all three loaded
    assert all(p.support == ROBOT_PLATFORM for p in stage.values())
    q = scene.start_configuration()
    assert scene.checker(3).is_valid(q), scene.checker(3).collisions(q)
    platform = {ROBOT_PLATFORM: scene.support_surfaces(q)[ROBOT_PLATFORM]}
    for oid, placement in stage.items():
        assert is_placed(scene.object_types[oid], scene.object_pose(placement, q), platform), oid
    assert "robot_platform" in result.demonstration.object_ids


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_shipped_task_and_bag_segment_into_the_recordings_grasps(name: str) -> None:
    """The bundled task + bag, as the planner reads them: the pick order is the recording's, and the
    drifting resting objects of shelf_1, shelf_2 and waiter_0 are reported, not refused."""
    task = load_task(TASKS / f"gtamp_{name}.yaml")
    assert task.key_poses == "task"
    scene = Scene(task, EXPECTED[name][0], 0)
    demo = read_demonstration_bag(task.demonstration).demonstration
    problem = build_problem(scene, demo)
    assert problem.picks == EXPECTED[name][1]
    assert all(len(p) > 0 for p in problem.in_hand_poses)
    drift = [w for w in problem.warnings if "while no grasp of it is detected" in w]
    if name == "shelf_1":   # the mustard bottle ends 4 cm from where it began resting
        assert any("mustard_bottle" in w and "kept, the task fixes the placements" in w for w in drift), drift
    if name == "shelf_2":   # the cracker box wanders 3.5 cm and comes back
        assert any("cracker_box" in w and "an estimator excursion" in w for w in drift), drift
    # Without the task's placements the same frames are refused, naming the drifting object.
    if name == "shelf_1":
        with pytest.raises(DemonstrationError, match=r"object 'mustard_bottle' moves 6\.0 cm"):
            build_problem(scene, demo, SegmentationParams(min_contact_frames=1, min_release_frames=1))


def test_recording_with_a_subgoal_off_the_band_names_recording_object_and_subgoal() -> None:
    recording = read_recording(RECORDINGS / "tunnel_0.pkl")
    recording.subgoal_poses[0, 3, 2, 3] += 0.0025  # the goal 2.5 mm higher: out of the -0.1..2 mm band
    poses = read_robot_poses(RECORDINGS / "tunnel_0_panda_poses.pkl")
    with pytest.raises(GtampImportError, match=r"tunnel_0\.pkl: sugar_box at subgoal 3 rests on no support "
                                               r"\(nearest: face 4 on table at 3\.\d\d\.\.4\.\d\d mm"):
        import_recording(recording, {"panda": poses}, "t")
