"""The planning problem (OMPL's problem definition): a scene whose placement stages and in-hand poses
come from a segmented demonstration, and the start / goal configurations."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from demo_planner_ros.demonstration.mcap_io import read_demonstration_bag
from demo_planner_ros.demonstration.model import Demonstration
from demo_planner_ros.demonstration.segmentation import Segmentation, SegmentationParams, segment
from demo_planner_ros.geometry import pose_distance
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import ROBOT_PLATFORM, Placement, TaskError, segmentation_params
from demo_planner_ros.scene.types import ContactSurface

# How far (m, rad) a demonstration's segmented start or goal placement may lie from the task's.
# The bundled synthetic bags (estimator noise, then snapped) disagree by at most 1.8 mm and 0.6 deg
# (20 start/goal placements of the five tasks); 1 cm / 3 deg leaves five times that, and still refuses
# a bag of another scene or a task whose object starts inside the table (15.8 cm, issue 12).
END_PLACEMENT_TOLERANCE = (0.01, float(np.deg2rad(3.0)))


@dataclass
class DemonstrationProblem:
    scene: Scene
    segmentation: Segmentation | None
    in_hand_poses: list[np.ndarray]          # per pick: (k, 7) world poses of the held object
    picks: list[str]                         # object moved by each pick, in order
    warnings: list[str] = field(default_factory=list)


def support_surfaces_for_segmentation(scene: Scene) -> list[ContactSurface]:
    """World support polygons named `<support id>/<surface name>` so a match names its support."""
    out = []
    for support, surfaces in scene.support_surfaces().items():
        for s in surfaces:
            out.append(ContactSurface(f"{support}/{s.name}", s.polygons))
    return out


def load_demonstration(source: str | Path | Demonstration | None, scene: Scene) -> Demonstration | None:
    """A Demonstration from a bag path, as given, or the task's bundled bag.

    None when no source is given and the task has no bag: the task's own placements then serve as
    the key poses (enough for the keypoint planner)."""
    if isinstance(source, Demonstration):
        return source
    path = Path(source) if source else scene.task.demonstration
    if not source and (path is None or not Path(path).exists()):
        return None
    # Planning reads the demonstration only: decoding a synthesized bag's ground-truth topic too
    # took bundled shelf_3's read from 0.039 to 0.071 s (0.16 s on a loaded machine), with the
    # planning clock running.
    return read_demonstration_bag(path, ground_truth_topic=None).demonstration


def build_problem(scene: Scene, demonstration: Demonstration | None,
                  params: SegmentationParams | None = None) -> DemonstrationProblem:
    """Segment the demonstration and make its placements the scene's stages.

    Without a demonstration the task's own placements are used and there are no in-hand poses
    (only the keypoint planner can run then)."""
    if demonstration is None:
        picks = list(scene.task.sequence)
        return DemonstrationProblem(scene, None, [np.zeros((0, 7)) for _ in picks], picks)
    # The robot platform row (a tray standing for the moving platform) is a moving support, not an object.
    moving = {}
    if ROBOT_PLATFORM in demonstration.object_ids and ROBOT_PLATFORM not in scene.object_types:
        if scene.robot.spec.platform_surface is None:
            raise TaskError(f"the demonstration carries objects on the robot platform ('{ROBOT_PLATFORM}' row), "
                            f"but robot {scene.robot.spec.name} has no platform")
        moving = {ROBOT_PLATFORM: scene.robot.spec.platform_surface}
    unknown = [oid for oid in demonstration.object_ids if oid not in scene.object_types and oid not in moving]
    if unknown:
        raise TaskError(f"demonstration names objects not in task {scene.task.name}: {', '.join(unknown)} "
                        f"(task objects: {', '.join(scene.object_ids)})")
    missing = [oid for oid in scene.object_ids if oid not in demonstration.object_ids]
    if missing:
        raise TaskError(f"demonstration of task {scene.task.name} never shows objects {', '.join(missing)}")
    supports = support_surfaces_for_segmentation(scene)
    if moving:  # the platform's pose comes from its row, not from the start configuration
        supports = [s for s in supports if not s.name.startswith(f"{ROBOT_PLATFORM}/")]
    params = params or segmentation_params(scene.task.segmentation)
    if scene.task.key_poses == "task":
        # Placements are the task's; the demonstration gives the pick order and the in-hand motion.
        segmentation = segment(demonstration, scene.object_types, supports, params,
                               snap=lambda oid, pose: (pose, "task"), moving_supports=moving)
        picks = [g.object_id for g in segmentation.grasps]
        if picks != list(scene.task.sequence):
            raise TaskError(f"demonstration picks {picks} but task {scene.task.name} expects {scene.task.sequence}")
        return DemonstrationProblem(scene, segmentation, [g.in_hand_poses for g in segmentation.grasps], picks,
                                    list(segmentation.warnings))
    segmentation = segment(demonstration, scene.object_types, supports, params,
                           moving_supports=moving)
    demonstrated = []
    for stage in segmentation.placements:
        placements = {}
        for oid, pose in stage.poses.items():
            support = stage.supports[oid].split("/", 1)[0]
            if support == ROBOT_PLATFORM and stage.relative_to.get(oid) != ROBOT_PLATFORM:
                # No platform row: the platform stood still at the start configuration, its world
                # surface was snapped onto. (With the row the pose is in the platform frame already.)
                pose = scene.platform_pose(scene.start_configuration()).inverse() * pose
            placements[oid] = Placement(support, pose)
        demonstrated.append(placements)
    picks = [g.object_id for g in segmentation.grasps]
    scene.set_stages(task_ends_stages(scene, demonstrated, picks))
    return DemonstrationProblem(scene, segmentation, [g.in_hand_poses for g in segmentation.grasps], picks,
                                list(segmentation.warnings))


def task_ends_stages(scene: Scene, demonstrated: list[dict[str, Placement]], picks: list[str]
                     ) -> list[dict[str, Placement]]:
    """The planner's placement stages: each object at the task's first placement until its first
    pick and at the task's last one after its last pick (the truth the benchmark compares a path
    with); the demonstration gives the placements in between. A demonstrated start or goal
    placement farther than END_PLACEMENT_TOLERANCE from the task's raises TaskError."""
    task = scene.task
    last = len(demonstrated) - 1
    q = scene.start_configuration()
    ends = {oid: (task.object(oid).placements[0], task.object(oid).placements[-1]) for oid in scene.object_ids}
    for where, k, end in (("start", 0, 0), ("goal", last, 1)):
        for oid in scene.object_ids:
            dt, dr = pose_distance(scene.object_pose(demonstrated[k][oid], q), scene.object_pose(ends[oid][end], q))
            if dt > END_PLACEMENT_TOLERANCE[0] or dr > END_PLACEMENT_TOLERANCE[1]:
                raise TaskError(
                    f"the demonstration and task {task.name} disagree on the {where} placement of object {oid} "
                    f"(stage {k}): {dt * 1000:.1f} mm / {np.rad2deg(dr):.2f} deg apart (tolerance "
                    f"{END_PLACEMENT_TOLERANCE[0] * 1000:.0f} mm / {np.rad2deg(END_PLACEMENT_TOLERANCE[1]):.0f} deg)")
    total = {oid: picks.count(oid) for oid in scene.object_ids}
    stages = []
    for k, stage in enumerate(demonstrated):
        before = {oid: picks[:k].count(oid) for oid in scene.object_ids}
        stages.append({oid: ends[oid][0] if before[oid] == 0 else ends[oid][1] if before[oid] == total[oid]
                       else stage[oid] for oid in scene.object_ids})
    return stages
