"""The waiter rule: in a recording whose objects ride on the robot platform (the TRAY row), where the
platform link sits in the tray's frame, and the placements between grasps taken from the frames."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pinocchio as pin

from demo_planner_ros.demonstration.gtamp.errors import GtampImportError
from demo_planner_ros.demonstration.gtamp.recording import RECORDING_SEGMENTATION, GtampRecording
from demo_planner_ros.demonstration.gtamp.robots import platform_surface
from demo_planner_ros.demonstration.gtamp.scene_items import PlacementInfo, placed_match
from demo_planner_ros.demonstration.gtamp.subgoals import GraspRun
from demo_planner_ros.demonstration.model import Demonstration
from demo_planner_ros.demonstration.segmentation import DemonstrationError, segment
from demo_planner_ros.scene.placement import DEFAULT_GAP
from demo_planner_ros.scene.task import ROBOT_PLATFORM, Placement, segmentation_params
from demo_planner_ros.scene.types import ContactSurface, ObjectType


def tray_calibration(recording: GtampRecording, runs: Sequence[GraspRun], types: Sequence[ObjectType],
                     settle_frames: int = 3) -> pin.SE3 | None:
    """Pose of the robot platform link in the TRAY row's frame, estimated from the recording.

    The TRAY row stands for the platform, but its frame is not the platform link's: in waiter_0 the
    objects it carries sit ~7 cm higher relative to it than the platform surface allows, and ~0.2 m
    off the surface's centre. Rule: keep the row's orientation, and translate it so that the
    objects it carries (median position of each over its rest on it, between its first and second
    grasp, settle frames left out) are centred on the platform surface (the centre of their bounding
    box on the surface's centre), with their lowest contact point DEFAULT_GAP above it (median over
    those frames). None when no object rests between two of its grasps (nothing rides on it)."""
    surface = platform_surface()
    polygon = np.concatenate(surface.polygons)
    centre, top = polygon.mean(axis=0), float(polygon[:, 2].max())
    tray = recording.objects_poses[recording.tray_rows[0]]
    rows = recording.object_rows
    positions, lifts = [], []
    for o, row in enumerate(rows):
        own = [r for r in runs if r.row == row]
        if len(own) < 2:
            continue
        corners = np.concatenate(types[o].contact.polygons)  # object frame
        xy = []
        for f in range(own[0].last + 1 + settle_frames, own[1].first - settle_frames):
            rel = np.linalg.inv(tray[f]) @ recording.objects_poses[row, f]
            if not np.all(np.isfinite(rel)):
                continue
            xy.append(rel[:2, 3])
            lifts.append(top + DEFAULT_GAP - float((corners @ rel[:3, :3].T + rel[:3, 3])[:, 2].min()))
        if xy:
            positions.append(np.median(xy, axis=0))
    if not positions:
        return None
    positions = np.array(positions)
    middle = (positions.min(axis=0) + positions.max(axis=0)) / 2
    shift = np.array([*(centre[:2] - middle), np.median(lifts)])
    return pin.SE3(np.eye(3), -shift)


def platform_placements(recording: GtampRecording, demo: Demonstration, names: list[str],
                         types: list[ObjectType], runs: Sequence[GraspRun], picks: list[int],
                         furniture_supports: Mapping[str, Sequence[ContactSurface]], warnings: list[str]
                         ) -> dict[tuple[int, int], tuple[Placement, PlacementInfo]]:
    """Placements after the grasps that do not end at the goal, in a recording whose objects ride
    on the robot platform (waiter).

    Rule: such a recording's intermediate subgoals are not used (they break the quasi-static story,
    facts section 3, and the platform pose at them is not recorded). The placement after grasp j
    is the demonstration's own: the object's poses over its rest span after the release, relative
    to the TRAY row (the platform) when it rides on it, robust-averaged and snapped onto the
    platform surface (or onto a furniture surface, when it rests there) by the segmentation.
    Returns (object, grasp index) -> (placement, info)."""
    supports = [ContactSurface(f"{sid}/{s.name}", s.polygons)
                for sid, surfaces in furniture_supports.items() for s in surfaces]
    try:
        # Only the rests on the platform are used; the world-frame rests (on the table, the shelf)
        # are the subgoals' business, so they are left unsnapped (the raw frames lie up to 5 cm off
        # the table at the start and ~0.35 m off the shelf at the end, facts section 3).
        seg = segment(demo, dict(zip(names, types)), supports, segmentation_params(RECORDING_SEGMENTATION),
                      snap=lambda oid, pose: (pose, "world/unsnapped"))
    except DemonstrationError as exc:
        raise GtampImportError(f"{recording.source}: the placements between the grasps come from the "
                               f"demonstration, which cannot be segmented: {exc}") from None
    seg_picks = [g.object_id for g in seg.grasps]
    if seg_picks != [names[o] for o in picks]:
        raise GtampImportError(f"{recording.source}: segmentation finds the grasps {seg_picks}, the "
                               f"contacts give {[names[o] for o in picks]}")
    last_grasp = {o: j for j, o in enumerate(picks)}
    warnings.extend(f"demonstration: {w}" for w in seg.warnings)
    out = {}
    for j, o in enumerate(picks):
        if last_grasp[o] == j:
            continue  # ends at the goal subgoal
        stage = seg.placements[j + 1]
        oid = names[o]
        support = stage.supports[oid].split("/", 1)[0]
        pose = stage.poses[oid]
        on_platform = stage.relative_to.get(oid) == ROBOT_PLATFORM
        surfaces = {ROBOT_PLATFORM: [platform_surface()]} if on_platform else furniture_supports
        placed, _ = placed_match(types[o], pose, surfaces)
        if placed is None:
            p = pose.translation
            raise GtampImportError(
                f"{recording.source}: {oid} after grasp {j} (frames {runs[j].last + 1}..): its subgoal is "
                f"not used (see the warnings) and the demonstration shows it resting at ({p[0]:.3f}, "
                f"{p[1]:.3f}, {p[2]:.3f}) in the world, neither on the platform (TRAY row) nor on a support")
        out[(o, j)] = (Placement(support, pose),
                       PlacementInfo(oid, None, support, placed.surface_name, placed.face_index,
                                     placed.min_height, placed.max_height))
    return out
