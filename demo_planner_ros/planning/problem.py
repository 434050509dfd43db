"""The planning problem (OMPL's problem definition): a scene whose placement stages and in-hand poses
come from a segmented demonstration, and the start / goal configurations."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from demo_planner_ros.demonstration.mcap_io import read_demonstration_bag
from demo_planner_ros.demonstration.model import Demonstration
from demo_planner_ros.demonstration.segmentation import Segmentation, SegmentationParams, segment
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import ROBOT_PLATFORM, Placement, TaskError, segmentation_params
from demo_planner_ros.scene.types import ContactSurface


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
    if source:
        return read_demonstration_bag(Path(source)).demonstration
    path = scene.task.demonstration
    if path is None or not Path(path).exists():
        return None
    return read_demonstration_bag(path).demonstration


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
    stages = []
    for k, stage in enumerate(segmentation.placements):
        placements = {}
        for oid, pose in stage.poses.items():
            support = stage.supports[oid].split("/", 1)[0]
            if support == ROBOT_PLATFORM and stage.relative_to.get(oid) != ROBOT_PLATFORM:
                # No platform row: the platform stood still at the start configuration, its world
                # surface was snapped onto. (With the row the pose is in the platform frame already.)
                pose = scene.platform_pose(scene.start_configuration()).inverse() * pose
            placements[oid] = Placement(support, pose)
        stages.append(placements)
    scene.set_stages(stages)
    picks = [g.object_id for g in segmentation.grasps]
    return DemonstrationProblem(scene, segmentation, [g.in_hand_poses for g in segmentation.grasps], picks,
                                list(segmentation.warnings))
