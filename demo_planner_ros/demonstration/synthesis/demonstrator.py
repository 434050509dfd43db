"""The simulated demonstrator: the task's picks in order, each a reach, a grasp, a carry, a release,
with the tray driven over where a run of picks needs it; then the noisy copy."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
import pinocchio as pin

from demo_planner_ros.demonstration.model import Demonstration
from demo_planner_ros.demonstration.synthesis.check import PathChecker
from demo_planner_ros.demonstration.synthesis.noise import add_noise
from demo_planner_ros.demonstration.synthesis.params import SynthesisError, SynthParams
from demo_planner_ros.demonstration.synthesis.platform import (
    PLATFORM_ID,
    DriveReport,
    Tray,
    platform_robot,
    tray_schedule,
)
from demo_planner_ros.demonstration.synthesis.route import CarryReport, RoutePlanner
from demo_planner_ros.geometry import se3_of_xyzquat, xyzquat_from_se3
from demo_planner_ros.scene.objects import object_type
from demo_planner_ros.scene.placement import unsupported_placements
from demo_planner_ros.scene.robots import robot_spec
from demo_planner_ros.scene.task import ROBOT_PLATFORM, Placement, Task, load_task
from demo_planner_ros.scene.types import FurniturePiece


@dataclass
class Synthesis:
    noisy: Demonstration
    truth: Demonstration
    carries: list[CarryReport]
    drives: list[DriveReport] = field(default_factory=list)


def synthesize(task: Task | str, seed: int, params: SynthParams = SynthParams()
               ) -> tuple[Demonstration, Demonstration]:
    """(noisy, truth) demonstrations of `task` (see the module docstring)."""
    result = synthesize_with_report(task, seed, params)
    return result.noisy, result.truth


def synthesize_with_report(task: Task | str, seed: int, params: SynthParams = SynthParams()) -> Synthesis:
    task = task if isinstance(task, Task) else load_task(task)
    rng = np.random.default_rng(seed)
    checker = PathChecker(task, tray_thickness=params.tray_thickness)
    planner = RoutePlanner(task, params, checker)
    ids = list(task.object_ids)
    stages = task.stages()
    robot = platform_robot(task)
    _check_placements(task, checker.furniture, robot)
    tray = Tray(task, robot, params, checker) if robot is not None else None
    rows = ids + ([PLATFORM_ID] if tray is not None else [])
    # Where the tray rests during each pick (None: the pick does not involve it, the tray stays).
    tray_at = tray_schedule(task, stages, tray, rng, params) if tray is not None else [None] * len(task.sequence)
    tray_pose = next((t for t in tray_at if t is not None), tray.start if tray is not None else None)
    placed: dict[str, Placement] = dict(stages[0])

    def world(oid: str) -> pin.SE3:
        pl = placed[oid]
        return tray_pose * pl.pose if pl.on_robot else pl.pose

    frames: list[np.ndarray] = []   # (n, 7) per frame
    flags: list[np.ndarray] = []
    carries: list[CarryReport] = []
    drives: list[DriveReport] = []

    def row_now() -> np.ndarray:
        return np.array([xyzquat_from_se3(world(o)) for o in ids]
                        + ([xyzquat_from_se3(tray_pose)] if tray is not None else []))

    def still(count: int, held: int | None = None) -> None:
        row = row_now()
        g = np.zeros(len(rows), dtype=bool)
        if held is not None:
            g[held] = True
        for _ in range(count):
            frames.append(row.copy())
            flags.append(g.copy())

    def rest_frames() -> int:
        return int(round(rng.uniform(*params.rest_time) * params.rate))

    def drive_to(target: pin.SE3) -> None:
        nonlocal tray_pose
        duration, law = tray.drive(tray_pose, target, float(rng.uniform(*params.duration_jitter)))
        riding = [o for o in ids if placed[o].on_robot]
        others = {o: world(o) for o in ids if not placed[o].on_robot}
        dense = law(np.linspace(0.0, duration, int(np.ceil(duration * params.rate * params.check_oversample)) + 1))
        checks = [checker.check(PLATFORM_ID, dense, others)]
        for o in riding:
            checks.append(checker.check(o, [se3_of_xyzquat(v) * placed[o].pose for v in dense], others))
        bad = [c for c in checks if not c.ok]
        if bad:
            raise SynthesisError(
                f"the robot platform's drive from {np.round(tray_pose.translation, 3).tolist()} to "
                f"{np.round(target.translation, 3).tolist()} collides: "
                + "; ".join(f"{c.object_id} hits {', '.join(sorted({n for _, n in c.collisions}))}" for c in bad))
        first = len(frames)
        index = {o: ids.index(o) for o in riding}
        for v in law(np.minimum(np.arange(1, int(np.ceil(duration * params.rate)) + 1) / params.rate, duration)):
            row = row_now()
            row[-1] = v
            link = se3_of_xyzquat(v)
            for o, i in index.items():
                row[i] = xyzquat_from_se3(link * placed[o].pose)
            frames.append(row)
            flags.append(np.zeros(len(rows), dtype=bool))
        drives.append(DriveReport(first, len(frames) - 1, tray_pose, target, riding, checks))
        tray_pose = target

    still(rest_frames())
    for k, oid in enumerate(task.sequence):
        i = ids.index(oid)
        if tray_at[k] is not None and not tray_at[k].isApprox(tray_pose, 1e-12):
            drive_to(tray_at[k])                               # the waiter walks the tray over
        start = world(oid)
        resting = {o: world(o) for o in ids if o != oid}
        if tray is not None:
            resting[PLATFORM_ID] = tray_pose
        placed[oid] = stages[k + 1][oid]
        goal = world(oid)
        placed[oid] = stages[k][oid]
        still(rest_frames())                                   # the hand reaches
        first = len(frames)
        still(int(rng.integers(params.hold_frames[0], params.hold_frames[1] + 1)), i)
        carry, check, attempts, z_t = planner.carry(oid, start, goal, resting, rng)
        count = int(np.ceil(carry.duration * params.rate))
        poses = carry.evaluate(np.minimum(np.arange(1, count + 1) / params.rate, carry.duration))
        for pose in poses:
            row = row_now()
            row[i] = pose
            frames.append(row)
            g = np.zeros(len(rows), dtype=bool)
            g[i] = True
            flags.append(g)
        placed[oid] = stages[k + 1][oid]
        still(int(rng.integers(params.hold_frames[0], params.hold_frames[1] + 1)), i)
        carries.append(CarryReport(oid, first, len(frames) - 1, carry.points, z_t, attempts, check))
        still(rest_frames())                                   # released, the hand withdraws
    still(rest_frames())

    poses = np.stack(frames, axis=1)
    grasped = np.stack(flags, axis=1)
    times = np.arange(poses.shape[1]) / params.rate
    meta = {"task": task.name, "source": "synthesized", "seed": str(seed),
            "generator": "demo_planner_ros.demonstration.synthesis",
            "synth_params": json.dumps(asdict(params)),
            "path_check_samples": str(sum(c.check.samples for c in carries)
                                      + sum(c.samples for d in drives for c in d.checks))}
    if tray is not None:
        meta["moving_supports"] = PLATFORM_ID
        meta["platform_robot"] = robot
    truth = Demonstration(list(rows), times, poses, grasped, np.ones(grasped.shape), {**meta, "ground_truth": "true"})
    pivots = {PLATFORM_ID: tray.centre} if tray is not None else None
    noisy = add_noise(truth, carries, rng, params, pivots) if params.noise else _copy(truth)
    noisy.metadata = {**meta, "ground_truth": "false"}
    return Synthesis(noisy, truth, carries, drives)


def _check_placements(task: Task, furniture: Sequence[FurniturePiece], robot: str | None) -> None:
    """Refuse a task whose placements do not rest on their supports: the demonstrator only sets
    objects down where they can stay, and segmentation snaps them back onto the nearest support."""
    surfaces = {p.name: list(p.surfaces) for p in furniture}
    if robot is not None:
        surfaces[ROBOT_PLATFORM] = [robot_spec(robot).platform_surface]  # platform frame, as the poses
    problems = unsupported_placements(task, surfaces, {s.id: object_type(s.type) for s in task.objects})
    if problems:
        raise SynthesisError(f"task {task.name}: {problems[0]}")


def _copy(demo: Demonstration) -> Demonstration:
    return Demonstration(list(demo.object_ids), demo.times.copy(), demo.poses.copy(), demo.grasped.copy(),
                         None if demo.confidence is None else demo.confidence.copy(), dict(demo.metadata))
