"""The recording's grasps (runs of contacts) and the consistency of its subgoals with them (the
quasi-static story, facts section 3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from demo_planner_ros.demonstration.gtamp.errors import GtampImportError
from demo_planner_ros.demonstration.gtamp.recording import GtampRecording, is_tray
from demo_planner_ros.geometry import pose_distance, se3_identity_error

# "Unchanged" between two subgoals: the benchmark's own SE3 precision (its checker's error_identity,
# facts section 7.4). Resting objects jitter by 0.017-0.030 mm and ~1e-4 rad between subgoals of
# shelf_1 and shelf_2, so bit-identity refuses both recordings.
SUBGOAL_PRECISION = 1e-3


@dataclass(frozen=True)
class GraspRun:
    row: int        # recording row (trays included)
    first: int      # first and last frame with contact
    last: int


def grasp_runs(recording: GtampRecording) -> list[GraspRun]:
    """Runs of `contacts == True` in time order; refuses held-at-start/end and overlapping holds."""
    problems = []
    runs = []
    t = recording.num_frames
    for i, oid in enumerate(recording.object_ids):
        c = recording.contacts[i]
        if not c.any():
            continue
        if is_tray(oid):
            held = np.flatnonzero(c)
            problems.append(f"the tray {oid} (row {i}) is held in frames {held[0]}..{held[-1]}; "
                            "a tray is the robot platform proxy and cannot be grasped")
            continue
        if c[0]:
            problems.append(f"object {oid} (row {i}) is held at the first frame; the recording must "
                            "start with every object resting")
        if c[-1]:
            problems.append(f"object {oid} (row {i}) is still held at the last frame ({t - 1}); the "
                            "recording must end with every object released")
        edges = np.flatnonzero(np.diff(np.concatenate([[0], c.astype(np.int8), [0]])))
        runs += [GraspRun(i, int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2])]
    runs.sort(key=lambda r: r.first)
    for a, b in zip(runs, runs[1:]):
        if b.first <= a.last:
            problems.append(f"objects {recording.object_ids[a.row]} and {recording.object_ids[b.row]} are "
                            f"held at the same time (frames {b.first}..{min(a.last, b.last)}); the "
                            "benchmark holds one object at a time")
    if problems:
        raise GtampImportError(f"{recording.source}: " + "; ".join(problems))
    return runs


def planar_motion(a: pin.SE3, b: pin.SE3) -> pin.SE3 | None:
    """World motion b * a^-1 if it is a yaw + horizontal translation (a platform drive), else None."""
    d = b * a.inverse()
    tilt = float(np.linalg.norm(d.rotation[:, 2] - (0.0, 0.0, 1.0)))
    if abs(d.translation[2]) > SUBGOAL_PRECISION or tilt > SUBGOAL_PRECISION:
        return None
    return d


def same_pose(a: pin.SE3, b: pin.SE3, precision: float = SUBGOAL_PRECISION) -> bool:
    """The benchmark's test: a^-1 b is the identity up to `precision` (each translation component
    and each rotation-matrix entry)."""
    return se3_identity_error(a, b) <= precision


def subgoal_breaks(subgoals: list[list[pin.SE3]], names: list[str], picks: list[int],
                   platform: bool) -> list[str]:
    """Where the subgoals are not quasi-static: between s_2j and s_2j+1 only the object of grasp j
    may move; between s_2j+1 and s_2j+2 (no grasp) nothing may, except objects riding on the robot
    platform (`platform`), which must move together by one planar motion. subgoals[o][k] is object
    o at subgoal k, picks[j] the object of grasp j."""
    out = []
    k_count = len(subgoals[0])
    for k in range(k_count - 1):
        j, during_grasp = divmod(k, 2)
        moved = [o for o in range(len(names)) if not same_pose(subgoals[o][k], subgoals[o][k + 1])]
        if during_grasp == 0:
            wrong = [o for o in moved if o != picks[j]]
            for o in wrong:
                dt, dr = pose_distance(subgoals[o][k], subgoals[o][k + 1])
                out.append(f"{names[o]} moves between subgoals {k} and {k + 1} ({dt * 1000:.1f} mm, "
                           f"{dr:.3f} rad) while grasp {j} holds {names[picks[j]]}")
            continue
        if not moved:
            continue
        motions = {o: planar_motion(subgoals[o][k], subgoals[o][k + 1]) if platform else None for o in moved}
        reference = next((d for d in motions.values() if d is not None), None)
        for o in moved:
            d = motions[o]
            if d is not None and reference is not None and same_pose(d, reference):
                continue  # rides on the platform with the others
            dt, dr = pose_distance(subgoals[o][k], subgoals[o][k + 1])
            why = ("not by the platform's planar motion" if platform else "no grasp in between")
            out.append(f"{names[o]} changes pose between subgoals {k} and {k + 1} ({dt * 1000:.1f} mm, "
                       f"{dr:.3f} rad) with no grasp of it ({why})")
    return out
