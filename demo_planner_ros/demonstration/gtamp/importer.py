"""The import: a recording and its robots' base poses -> a task of ours + its demonstration bag."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from demo_planner_ros.demonstration.gtamp.errors import GtampImportError
from demo_planner_ros.demonstration.gtamp.recording import (
    DEFAULT_FPS,
    RECORDING_SEGMENTATION,
    GtampRecording,
    read_recording,
)
from demo_planner_ros.demonstration.gtamp.robots import (
    benchmark_start_q,
    platform_link_pose,
    platform_surface,
    read_robot_poses,
    robot_name,
)
from demo_planner_ros.demonstration.gtamp.scene_items import PlacementInfo, furniture, object_types, placed_match
from demo_planner_ros.demonstration.gtamp.subgoals import SUBGOAL_PRECISION, grasp_runs, subgoal_breaks
from demo_planner_ros.demonstration.gtamp.waiter import platform_placements, tray_calibration
from demo_planner_ros.demonstration.mcap_io import write_demonstration_bag
from demo_planner_ros.demonstration.model import Demonstration
from demo_planner_ros.geometry import PoseError, se3_from_matrix, xyzquat_from_se3
from demo_planner_ros.scene.objects import object_type
from demo_planner_ros.scene.robots import robot_spec
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import ROBOT_PLATFORM, ObjectSpec, Placement, Task, load_task, save_task
from demo_planner_ros.scene.types import ContactSurface


@dataclass
class PoseCheck:
    robot: str
    pose_id: int
    start_collisions: list[tuple[str, str]]
    goal_collisions: list[tuple[str, str]]

    @property
    def valid(self) -> bool:
        return not self.start_collisions and not self.goal_collisions


@dataclass
class ImportResult:
    task: Any                                   # scene.task.Task
    demonstration: Demonstration
    placements: list[PlacementInfo]
    demo_offsets: dict[str, tuple[float, float]]  # object -> (first frame to s0, last frame to s_last) m
    warnings: list[str] = field(default_factory=list)
    pose_checks: list[PoseCheck] = field(default_factory=list)
    yaml_path: Path | None = None
    bag_path: Path | None = None


def demonstration_of(recording: GtampRecording, names: list[str], task_name: str,
                   platform_in_tray: pin.SE3 | None = None) -> Demonstration:
    """The raw frames as a Demonstration. With `platform_in_tray`, the first TRAY row becomes the
    `robot_platform` pseudo-object (tray pose * platform_in_tray, the platform link's pose), so
    segmentation sees the objects ride on it."""
    tray = recording.tray_rows[:1] if platform_in_tray is not None else []
    rows = recording.object_rows + tray
    ids = names + [ROBOT_PLATFORM] * len(tray)
    t = recording.num_frames
    poses = np.full((len(rows), t, 7), np.nan)
    for o, i in enumerate(rows):
        for f in range(t):
            m = recording.objects_poses[i, f]
            if not np.all(np.isfinite(m)):
                continue  # a lost frame stays NaN (segmentation drops it)
            try:
                pose = se3_from_matrix(m)
            except PoseError as exc:
                raise GtampImportError(
                    f"{recording.source}: {recording.object_ids[i]} frame {f}: {exc}") from None
            poses[o, f] = xyzquat_from_se3(pose * platform_in_tray if i in tray else pose)
    times = recording.times if recording.times is not None else np.arange(t) / DEFAULT_FPS
    return Demonstration(ids, times, poses, recording.contacts[rows],
                         metadata={"task": task_name, "source": "guided_tamp_benchmark",
                                   "gtamp_recording": Path(recording.source).name,
                                   "gtamp_object_ids": ",".join(recording.object_ids[i] for i in rows)})


def import_recording(recording: GtampRecording, robots: Mapping[str, Sequence[pin.SE3]], name: str,
                     description: str | None = None) -> ImportResult:
    """Task + Demonstration of a recording; `robots` maps robot names (benchmark or ours) to base poses."""
    src = recording.source
    if not robots:
        raise GtampImportError("at least one robot with base poses is needed (--robot-poses ROBOT=POSES.pkl)")
    our_robots: dict[str, list[pin.SE3]] = {}
    for r, poses in robots.items():
        ours = robot_name(r)
        if ours in our_robots:
            raise GtampImportError(f"robot {ours} given twice")
        if not poses:
            raise GtampImportError(f"robot {ours}: no base poses")
        our_robots[ours] = list(poses)

    objects = object_types(recording)
    names = [o for o, _ in objects]
    types = [object_type(t) for _, t in objects]
    furniture_specs, pieces = furniture(recording)
    runs = grasp_runs(recording)
    k_count = recording.subgoal_poses.shape[1]
    if k_count != 2 * len(runs):
        raise GtampImportError(f"{src}: {k_count} subgoals but {len(runs)} grasp runs in contacts "
                               f"(the benchmark has 2 subgoals per grasp)")
    if not runs:
        raise GtampImportError(f"{src}: no object is ever grasped (contacts are all False)")
    row_to_object = {row: o for o, row in enumerate(recording.object_rows)}
    picks = [row_to_object[r.row] for r in runs]

    subgoals: list[list[pin.SE3]] = []
    for o in range(len(names)):
        row = []
        for k in range(k_count):
            try:
                row.append(se3_from_matrix(recording.subgoal_poses[o, k], f"{src}: {names[o]} subgoal {k}"))
            except PoseError as exc:
                raise GtampImportError(str(exc)) from None
        subgoals.append(row)
    has_platform = bool(recording.tray_rows)
    # Objects ride on the platform between grasps: the intermediate placements come from the frames.
    platform_in_tray = tray_calibration(recording, runs, types) if has_platform else None
    warnings = []
    breaks = subgoal_breaks(subgoals, names, picks, has_platform)
    if breaks and platform_in_tray is None:
        raise GtampImportError(f"{src}: inconsistent subgoals (facts: a resting object may only move when "
                               f"grasped, up to the benchmark's precision {SUBGOAL_PRECISION:g}): "
                               + "; ".join(breaks))
    if breaks:
        warnings.append(f"intermediate subgoals not used (start and goal are s0 and s{k_count - 1}; the "
                        "placements between come from the demonstration relative to the platform): "
                        + "; ".join(breaks))

    # Supports: furniture everywhere; the robot platform at the start and the goal, where its pose
    # is the one of the robot's start configuration.
    furniture_supports: dict[str, list[ContactSurface]] = {
        p.name: list(p.surfaces) for p in pieces if p.surfaces}
    platform_pose = platform_link_pose(our_robots) if has_platform else None
    end_supports = dict(furniture_supports)
    if platform_pose is not None:
        end_supports[ROBOT_PLATFORM] = [platform_surface().in_frame(platform_pose)]

    demo = demonstration_of(recording, names, name, platform_in_tray)
    from_demo = (platform_placements(recording, demo, names, types, runs, picks, furniture_supports, warnings)
                 if platform_in_tray is not None else {})

    # Per object: s0, then the subgoal right after each of its grasps (s_{2j+1}); the last one is
    # s_{K-1}. Subgoals are kept exactly; each must pass the benchmark's placement test.
    placements: dict[int, list[Placement]] = {o: [] for o in range(len(names))}
    infos: list[PlacementInfo] = []
    problems: list[str] = []
    wanted = [(o, 0, None) for o in range(len(names))] + [(picks[j], 2 * j + 1, j) for j in range(len(runs))]
    for o, k, grasp in sorted(wanted, key=lambda w: (w[0], w[1])):
        if (o, grasp) in from_demo:
            placement, info = from_demo[(o, grasp)]
            placements[o].append(placement)
            infos.append(info)
            continue
        if platform_in_tray is not None and k not in (0, k_count - 1):
            k = k_count - 1  # the object's last grasp ends at the goal (see platform_placements)
        pose = subgoals[o][k]
        at_end = k in (0, k_count - 1)
        supports = end_supports if at_end else furniture_supports
        placed, best = placed_match(types[o], pose, supports)
        if placed is None:
            detail = (f"nearest: face {best.face_index} on {best.support} at "
                      f"{best.min_height * 1000:.2f}..{best.max_height * 1000:.2f} mm, the benchmark's band is "
                      "-0.1..2 mm" if best else "no contact face lies over any support surface")
            if has_platform and platform_pose is None:
                detail += "; objects on the robot platform need a robot with a platform (kmr_iiwa)"
            problems.append(f"{names[o]} at subgoal {k} rests on no support ({detail})")
            continue
        local = pose
        if placed.support == ROBOT_PLATFORM:
            local = platform_pose.inverse() * pose
        placements[o].append(Placement(placed.support, local))
        infos.append(PlacementInfo(names[o], k, placed.support, placed.surface_name, placed.face_index,
                                   placed.min_height, placed.max_height))
    if problems:
        raise GtampImportError(f"{src}: " + "; ".join(problems))
    on_platform = any(p.support == ROBOT_PLATFORM for ps in placements.values() for p in ps)
    if on_platform:
        without = [r for r in our_robots if robot_spec(r).platform_link is None]
        if without:
            raise GtampImportError(f"{src}: objects rest on the robot platform; robot(s) "
                                   f"{', '.join(without)} have none (use kmr_iiwa poses only)")

    if platform_in_tray is not None:
        t = platform_in_tray.translation
        warnings.append(f"tray row(s) {[recording.object_ids[i] for i in recording.tray_rows]} are the robot "
                        f"platform proxy: the bag carries the first as '{ROBOT_PLATFORM}', moved by "
                        f"({t[0]:.3f}, {t[1]:.3f}, {t[2]:.3f}) m in its frame onto the platform surface")
    offsets = {}
    for o, oid in enumerate(names):
        first, last = demo.poses[o, 0, :3], demo.poses[o, -1, :3]
        offsets[oid] = (float(np.linalg.norm(first - subgoals[o][0].translation)),
                        float(np.linalg.norm(last - subgoals[o][-1].translation)))

    task = Task(
        name=name,
        description=description or (f"GuidedTAMPBenchmark recording {Path(src).name}: "
                                    f"{len(names)} object(s), {len(runs)} grasp(s)"),
        furniture=furniture_specs,
        objects=[ObjectSpec(names[o], objects[o][1], tuple(placements[o])) for o in range(len(names))],
        sequence=[names[p] for p in picks],
        robots=our_robots,
        default_robot=next(iter(our_robots)),
        demonstration=None,
        robot_start_q={r: benchmark_start_q(r) for r in our_robots},
        # The subgoals are exact and the benchmark's checker compares against them: plan between
        # them, the recording gives the in-hand motion only.
        key_poses="task",
        segmentation=dict(RECORDING_SEGMENTATION),
    )
    return ImportResult(task, demo, infos, offsets, warnings)


def check_start_goal(task: Any) -> list[PoseCheck]:
    """Collisions of the start and the goal state (robot at its start q) for every robot base pose."""
    out = []
    for robot, poses in task.robots.items():
        for pose_id in range(len(poses)):
            scene = Scene(task, robot, pose_id)
            q = scene.start_configuration()
            out.append(PoseCheck(robot, pose_id, scene.checker(0).collisions(q),
                                 scene.checker(scene.num_stages - 1).collisions(q)))
    return out


def import_gtamp(demo_path: str | Path, robot_pose_files: Mapping[str, str | Path], name: str,
                 out_dir: str | Path, description: str | None = None, check: bool = True,
                 bag_dir: str | Path | None = None) -> ImportResult:
    """Import a recording and write out_dir/name.yaml + (bag_dir or out_dir)/name.mcap (the bag
    referenced relatively).

    The YAML is read back with `load_task` (the returned task is the loaded one) and, with `check`,
    every robot base pose's start and goal state is collision-checked (`pose_checks`; colliding
    ones also become warnings: pose ids stay aligned with the benchmark's, so none is dropped)."""
    if not name or "/" in name or name in (".", ".."):
        raise GtampImportError(f"bad task name {name!r} (used as the file name)")
    recording = read_recording(demo_path)
    robots = {robot_name(r): read_robot_poses(p) for r, p in robot_pose_files.items()}
    if len(robots) != len(robot_pose_files):
        raise GtampImportError("a robot is given twice (kuka_iiwa and iiwa are the same robot)")
    result = import_recording(recording, robots, name, description)
    out = Path(out_dir)
    yaml_path, bag_path = out / f"{name}.yaml", Path(bag_dir or out) / f"{name}.mcap"
    write_demonstration_bag(bag_path, result.demonstration, task=name)
    result.task.demonstration = bag_path.resolve()
    save_task(result.task, yaml_path)
    result.task = load_task(yaml_path)
    result.yaml_path, result.bag_path = yaml_path, bag_path
    if check:
        result.pose_checks = check_start_goal(result.task)
        for c in result.pose_checks:
            for what, pairs in (("start", c.start_collisions), ("goal", c.goal_collisions)):
                if pairs:
                    shown = ", ".join(f"{a}-{b}" for a, b in pairs[:4])
                    result.warnings.append(f"{c.robot} pose {c.pose_id}: {what} state collides ({shown})")
    return result
