"""Segmentation of a demonstration into placement stages and grasp intervals.

A demonstration of M grasps gives M+1 placement stages (every object resting, snapped onto a support)
and M grasp intervals (one object in the hand). The pose stream comes from a real pose estimator and
hand-contact detector, so everything here is built to survive noise: contact flicker is debounced,
NaN / low-confidence frames are dropped, resting poses are robust averages, and in-hand outliers are
filtered. What cannot be repaired (two objects held at once, an object never released, a resting object
that moves, no support under an object...) raises `DemonstrationError` naming the frame(s) and object.

Moving supports: a demonstration may carry a pseudo-object that is a support in motion, e.g. the
"robot_platform" row (a tray standing for the mobile robot's platform, as in the benchmark's waiter
recording). It is never an object of the task and never held. An object rests on it when, over a
rest span, its pose relative to the support (support^-1 * object, in the frames where the object
stands within the support's polygon) is constant; that relative pose is robust-averaged and snapped
in the support's frame, and the stage gives it in that frame (`PlacementStage.relative_to`). An
object that moves relative to every support it could rest on is refused as before.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from demo_planner_ros.cancellation import checkpoint
from demo_planner_ros.demonstration.model import Demonstration
from demo_planner_ros.geometry import (
    QUAT_NORM_TOLERANCE,
    nearest_rotation,
    nearest_rotations,
    rotation_angles,
    rotation_matrices,
)
from demo_planner_ros.ranges import in_range, range_text
from demo_planner_ros.scene.placement import (
    DEFAULT_GAP,
    SNAP_MAX_DISTANCE,
    SupportPolygon,
    no_support_reason,
    snap_details,
    support_set,
)
from demo_planner_ros.scene.robots import ROBOT_NAMES, robot_spec
from demo_planner_ros.scene.task import ROBOT_PLATFORM
from demo_planner_ros.scene.types import ContactSurface, ObjectType

# A snapper maps (object id, rough world pose) to (snapped pose, support surface name), or None.
Snapper = Callable[[str, pin.SE3], "tuple[pin.SE3, str] | None"]

_MAD_TO_SIGMA = 1.4826  # MAD of a normal distribution times this is its standard deviation


class DemonstrationError(ValueError):
    """A demonstration that cannot be segmented; the message names the frame(s) and object."""


@dataclass(frozen=True)
class SegmentationParams:
    min_contact_frames: int = 5  # grasp runs shorter than this are false detections (dropped)
    min_release_frames: int = 5  # release gaps shorter than this are false releases (filled)
    settle_frames: int = 3  # frames next to a grasp event left out of resting-pose estimates
    outlier_mad_k: float = 3.0  # rest frames farther than median + k * sigma(MAD) are outliers
    max_rest_motion: float = 0.03  # m; a resting object moving more breaks the quasi-static assumption
    # False: a resting object that moves more than max_rest_motion is a warning, not an error, and
    # its pose is estimated in the frame (world or moving support) where it moves least. For tasks
    # whose placements are fixed by the task (key_poses: task), where the frames only give the pick
    # order and the in-hand motion: real estimator output makes resting objects drift by 4-6 cm
    # (the GuidedTAMPBenchmark recordings shelf_1, shelf_2, waiter_0).
    refuse_resting_motion: bool = True
    motion_window: int = 9  # frames in the running median used to detect a resting object's move
    support_distance: float = 0.03  # m; farthest support plane considered under an object
    gap: float = 0.001  # m; snapped height of the lowest contact-face vertex above its support
    min_confidence: float = 0.0  # frames with a lower estimator confidence are dropped like NaN poses
    in_hand_window: int = 3  # half-width (valid frames) of the Hampel filter on in-hand poses
    in_hand_max_translation: float = 0.05  # m; in-hand frame this far from its window median is dropped
    in_hand_max_rotation: float = 0.35  # rad; same for rotation
    # On a moving support an object's pose relative to it combines two estimates' noise (and the
    # support's rotation noise acts through the lever arm to the object): the running median that
    # detects a slide on it is longer.
    support_motion_window: int = 31

    def __post_init__(self) -> None:
        # Values that would mean something else (no debouncing at 0 frames, every rest a motion at
        # 0 m) are refused, whether a task file or a planner override (`segmentation.NAME`) gives them.
        ranges = {**dict.fromkeys(("min_contact_frames", "min_release_frames", "motion_window",
                                   "support_motion_window"), (1, math.inf, False)),
                  **dict.fromkeys(("settle_frames", "in_hand_window", "gap"), (0, math.inf, False)),
                  **dict.fromkeys(("outlier_mad_k", "max_rest_motion", "support_distance",
                                   "in_hand_max_translation", "in_hand_max_rotation"), (0, math.inf, True)),
                  "min_confidence": (0, 1, False)}
        for name, (lo, hi, open_lo) in ranges.items():
            value = getattr(self, name)
            if not in_range(value, lo, hi, open_lo):
                raise ValueError(f"segmentation.{name} must be a finite number {range_text(lo, hi, open_lo)}, "
                                 f"got {value}")


@dataclass
class GraspInterval:
    object_id: str
    first_frame: int
    last_frame: int
    # (k, 7) world poses x y z qx qy qz qw of the object over the interval's valid frames (unit
    # quaternions, outliers removed): what the demonstration-guided sampler draws from.
    in_hand_poses: np.ndarray
    frame_indices: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # frame of each row


@dataclass
class PlacementStage:
    # Every object's resting pose in this stage, snapped: world frame, or for an object listed in
    # `relative_to` the frame of that moving support (e.g. the robot platform link frame).
    poses: dict[str, pin.SE3]
    supports: dict[str, str]  # object id -> name of the supporting surface
    frames: tuple[int, int]  # inclusive frame range between grasps; empty (end < start) if none
    relative_to: dict[str, str] = field(default_factory=dict)  # object id -> moving support id


@dataclass
class Segmentation:
    object_ids: list[str]  # the objects (moving supports excluded)
    placements: list[PlacementStage]  # M+1 stages
    grasps: list[GraspInterval]  # M intervals; grasps[j] goes from placements[j] to placements[j+1]
    warnings: list[str]
    # Moving support id -> (T, 7) its cleaned world poses per frame (NaN where dropped).
    support_tracks: dict[str, np.ndarray] = field(default_factory=dict)


# ---------------------------------------------------------------------------------------------------
# Robust statistics (the rotation helpers are geometry's)


def _mad_threshold(values: np.ndarray, k: float, floor: float) -> float:
    """median + k * sigma estimated from the MAD, never below `floor` (noise-free data has MAD 0)."""
    med = float(np.median(values))
    mad = float(np.median(np.abs(values - med)))
    return max(med + k * _MAD_TO_SIGMA * mad, floor)


def robust_pose(translations: np.ndarray, rotations: np.ndarray, k: float = 3.0
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Robust mean of (k, 3) translations and (k, 3, 3) rotations of a resting object.

    Reference = component-wise median (rotation: element-wise median projected onto SO(3)), frames
    farther than median + k * sigma(MAD) in translation or angle are rejected, then the inliers give
    the mean translation and the chordal L2 mean rotation. Returns (t, R, inlier mask).
    """
    t_ref = np.median(translations, axis=0)
    r_ref = nearest_rotation(np.median(rotations, axis=0))
    dist = np.linalg.norm(translations - t_ref, axis=1)
    angle = rotation_angles(r_ref, rotations)
    inliers = (dist <= _mad_threshold(dist, k, 1e-3)) & (angle <= _mad_threshold(angle, k, np.radians(0.5)))
    if not inliers.any():  # cannot happen with the floors above, kept as a guard
        inliers[:] = True
    return translations[inliers].mean(axis=0), nearest_rotation(rotations[inliers].sum(axis=0)), inliers


def make_snapper(object_types: dict[str, ObjectType], supports: Sequence[ContactSurface],
                 gap: float = DEFAULT_GAP, max_distance: float = SNAP_MAX_DISTANCE) -> Snapper:
    """`placement.snap_details` bound to a scene (support planes built once): the resting pose
    nearest the estimate and the name of the surface it rests on."""
    planes = support_set(list(supports))

    def snap(object_id: str, pose: pin.SE3) -> tuple[pin.SE3, str] | None:
        result = snap_details(object_types[object_id], pose, planes, max_distance=max_distance, gap=gap)
        return None if result is None else (result.pose, result.match.surface_name)

    return snap


def _reach(object_type: ObjectType) -> float:
    """Farthest contact point from the object origin (m)."""
    if not object_type.contact.polygons:
        raise ValueError(f"object type {object_type.type_id} has no contact faces")
    return float(np.linalg.norm(np.concatenate(object_type.contact.polygons), axis=1).max())


# ---------------------------------------------------------------------------------------------------
# Frame bookkeeping


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (first, last) index pairs of the True runs of a 1-D bool array."""
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2])]


def _frame_list(frames: Sequence[int], limit: int = 12) -> str:
    """'3, 10-12, 40' (compressed ranges), truncated after `limit` groups."""
    groups: list[str] = []
    frames = sorted(int(f) for f in frames)
    i = 0
    while i < len(frames):
        j = i
        while j + 1 < len(frames) and frames[j + 1] == frames[j] + 1:
            j += 1
        groups.append(str(frames[i]) if i == j else f"{frames[i]}-{frames[j]}")
        i = j + 1
    more = f" and {len(groups) - limit} more ranges" if len(groups) > limit else ""
    return ", ".join(groups[:limit]) + more


def debounce(grasped: np.ndarray, min_contact_frames: int, min_release_frames: int
             ) -> tuple[np.ndarray, list[tuple[int, int]], list[tuple[int, int]]]:
    """Remove contact flicker from one object's (T,) grasp flags (hysteresis on run lengths).

    Starting released, the state switches to held only at a run of at least `min_contact_frames`
    grasped frames and back only at a run of at least `min_release_frames` released frames; shorter
    runs are absorbed (a false grasp or a false release). Returns (clean flags, filled releases,
    dropped grasps) as inclusive frame ranges.
    """
    clean = np.zeros(len(grasped), dtype=bool)
    filled: list[tuple[int, int]] = []
    dropped: list[tuple[int, int]] = []
    held = False
    change = np.flatnonzero(np.diff(grasped.astype(np.int8))) + 1
    for first, end in zip(np.r_[0, change], np.r_[change, len(grasped)]):
        first, last, value = int(first), int(end) - 1, bool(grasped[first])
        if value != held:
            if end - first >= (min_contact_frames if value else min_release_frames):
                held = value
            else:
                (filled if held else dropped).append((first, last))
        clean[first:end] = held
    return clean, filled, dropped


# ---------------------------------------------------------------------------------------------------
# Segmentation


def _frame_name(frame: int, times: np.ndarray) -> str:
    return f"frame {frame} (t={times[frame]:.3f} s)"


def _check_times(times: np.ndarray) -> None:
    if len(times) < 2:
        raise DemonstrationError(f"demonstration has {len(times)} frame(s); at least 2 are needed")
    bad = np.flatnonzero(~np.isfinite(times))
    if bad.size:
        raise DemonstrationError(f"demonstration: time of frame {bad[0]} is not finite")
    back = np.flatnonzero(np.diff(times) <= 0.0)
    if back.size:
        f = int(back[0]) + 1
        raise DemonstrationError(
            f"demonstration: times must increase, frame {f} (t={times[f]:.6f} s) is not after "
            f"frame {f - 1} (t={times[f - 1]:.6f} s)")


def _clean_poses(demo: Demonstration, params: SegmentationParams, warnings: list[str]
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Normalized poses (n, T, 7) and a validity mask (n, T); NaN / low-confidence frames dropped."""
    poses = demo.poses.copy()
    valid = np.all(np.isfinite(poses), axis=2)
    for i, oid in enumerate(demo.object_ids):
        dropped = np.flatnonzero(~valid[i])
        if dropped.size:
            warnings.append(f"object '{oid}': NaN pose dropped in frame(s) {_frame_list(dropped)}")
    if demo.confidence is not None:
        confident = demo.confidence >= params.min_confidence  # NaN confidence counts as not confident
        for i, oid in enumerate(demo.object_ids):
            low = np.flatnonzero(valid[i] & ~confident[i])
            if low.size:
                warnings.append(f"object '{oid}': frame(s) {_frame_list(low)} dropped "
                                f"(confidence below {params.min_confidence})")
        valid &= confident
    norms = np.linalg.norm(np.where(valid[..., None], poses[..., 3:], 1.0), axis=2)
    bad = valid & (np.abs(norms - 1.0) > QUAT_NORM_TOLERANCE)
    if bad.any():
        i, f = (int(v[0]) for v in np.nonzero(bad))
        others = int(bad.sum()) - 1
        raise DemonstrationError(
            f"object '{demo.object_ids[i]}', {_frame_name(f, demo.times)}: quaternion norm {norms[i, f]:.4f} "
            f"is not 1 (tolerance {QUAT_NORM_TOLERANCE})"
            + (f"; {others} other frame(s) too" if others else ""))
    poses[..., 3:] /= norms[..., None]
    return poses, valid


def _grasp_intervals(ids: Sequence[str], grasped: np.ndarray, times: np.ndarray, params: SegmentationParams,
                     warnings: list[str]) -> list[tuple[int, int, int]]:
    """Debounced grasp runs (index into `ids`, first, last), time-ordered; checks the single-arm rules."""
    clean = np.zeros_like(grasped)
    for i, oid in enumerate(ids):
        clean[i], filled, dropped = debounce(grasped[i], params.min_contact_frames,
                                             params.min_release_frames)
        if filled:
            warnings.append(f"object '{oid}': ignored short release(s) in frames "
                            f"{', '.join(f'{a}-{b}' for a, b in filled)} (contact flicker)")
        if dropped:
            warnings.append(f"object '{oid}': ignored short grasp(s) in frames "
                            f"{', '.join(f'{a}-{b}' for a, b in dropped)} (contact flicker)")
    both = np.flatnonzero(clean.sum(axis=0) > 1)
    if both.size:
        f = int(both[0])
        held = [f"'{ids[i]}'" for i in np.flatnonzero(clean[:, f])]
        raise DemonstrationError(
            f"objects {' and '.join(held)} are held at the same time from {_frame_name(f, times)} "
            f"(frames {_frame_list(both)}); a single arm holds one object at a time")
    intervals = sorted(((i, a, b) for i in range(len(ids)) for a, b in _runs(clean[i])), key=lambda g: g[1])
    last = len(times) - 1
    for i, first, end in intervals:
        if first == 0:
            raise DemonstrationError(
                f"object '{ids[i]}' is held from the first frame (frames 0-{end}): its initial resting pose "
                f"is unknown")
        if end == last:
            raise DemonstrationError(
                f"object '{ids[i]}' is held at the end of the demonstration (grasped from "
                f"{_frame_name(first, times)} to the last frame {last}, never released)")
    return intervals


class _RestMotion(NamedTuple):
    """How a resting object's running-median position (over `window` frames) moves in a rest span.

    excursion: the largest distance between two of the medians, seen at frame_a and frame_b;
    displacement: between the first and the last median, i.e. where the rest ends against where it
    began. An estimator error makes an excursion that comes back; a real move displaces."""

    excursion: float
    frame_a: int
    frame_b: int
    displacement: float


def _rest_motion(frames: np.ndarray, translations: np.ndarray, window: int) -> _RestMotion:
    window = min(window, len(frames))
    if window < 1:
        return _RestMotion(0.0, -1, -1, 0.0)
    views = np.lib.stride_tricks.sliding_window_view(translations, window, axis=0)  # (m, 3, w)
    medians = np.median(views, axis=2)
    dist = np.linalg.norm(medians[:, None, :] - medians[None, :, :], axis=2)
    a, b = sorted(int(v) for v in np.unravel_index(int(np.argmax(dist)), dist.shape))
    return _RestMotion(float(dist[a, b]), int(frames[a + window // 2]), int(frames[b + window // 2]),
                       float(dist[0, -1]))


def _motion_text(oid: str, motion: _RestMotion, times: np.ndarray, span: tuple[int, int],
                 support: str | None = None) -> str:
    relative = f" relative to its moving support '{support}'" if support else ""
    return (f"object '{oid}' moves {100 * motion.excursion:.1f} cm{relative} between "
            f"{_frame_name(motion.frame_a, times)} and {_frame_name(motion.frame_b, times)} (and ends "
            f"{100 * motion.displacement:.1f} cm from where it began) while no grasp of it is detected (at "
            f"rest in frames {span[0]}-{span[1]})")


def _moves_error(oid: str, motion: _RestMotion, times: np.ndarray, span: tuple[int, int],
                 support: str | None = None) -> DemonstrationError:
    return DemonstrationError(f"{_motion_text(oid, motion, times, span, support)}; quasi-static planning "
                              "needs every move to happen in the hand")


@dataclass(frozen=True)
class _MovingSupport:
    """A support in motion: its demonstration row, its surface in its own frame and its track."""

    id: str
    row: int
    surface: ContactSurface  # named "<id>/<surface name>", own frame
    plane: SupportPolygon  # its first polygon, own frame
    translations: np.ndarray  # (T, 3) world
    rotations: np.ndarray  # (T, 3, 3) world
    valid: np.ndarray  # (T,)
    snap: Snapper


def _default_moving_supports(demo: Demonstration, object_types: Mapping[str, ObjectType]
                             ) -> dict[str, ContactSurface]:
    """The robot platform row, if the demonstration has one and it is not an object: the surface of
    the (only) robot kind with a platform."""
    if ROBOT_PLATFORM not in demo.object_ids or ROBOT_PLATFORM in object_types:
        return {}
    for name in ROBOT_NAMES:
        surface = robot_spec(name).platform_surface
        if surface is not None:
            return {ROBOT_PLATFORM: surface}
    return {}


def _window_medians(values: np.ndarray, half_width: int) -> np.ndarray:
    """Per frame j of (k, ...) values, the element-wise median over frames j - half_width ..
    j + half_width, the window cut at both ends (one vectorized median for the frames whose window
    is whole: a per-frame loop took 0.06 s of every plan's 0.15 s segmentation)."""
    k = len(values)
    out = np.empty_like(values)
    whole = 2 * half_width + 1
    if k >= whole:
        windows = np.lib.stride_tricks.sliding_window_view(values, whole, axis=0)
        out[half_width:k - half_width] = np.median(windows, axis=-1)
    for j in [*range(min(half_width, k)), *range(max(half_width, k - half_width), k)]:
        out[j] = np.median(values[max(0, j - half_width):j + half_width + 1], axis=0)
    return out


def _in_hand_poses(poses: np.ndarray, frames: np.ndarray, params: SegmentationParams
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Hampel filter on in-hand poses: drop frames far from the median of their neighbours."""
    k = len(frames)
    if k == 0:
        return poses, frames
    rotations = rotation_matrices(poses[:, 3:])
    t_med = _window_medians(poses[:, :3], params.in_hand_window)
    r_med = nearest_rotations(_window_medians(rotations, params.in_hand_window))
    keep = ((np.linalg.norm(poses[:, :3] - t_med, axis=1) <= params.in_hand_max_translation)
            & (rotation_angles(r_med, rotations) <= params.in_hand_max_rotation))
    kept = poses[keep].copy()
    kept[kept[:, 6] < 0, 3:] *= -1.0  # one quaternion sign (w >= 0), as geometry.xyzquat_from_se3
    return kept, frames[keep]


def segment(demo: Demonstration, object_types: dict[str, ObjectType], supports: Sequence[ContactSurface],
            params: SegmentationParams = SegmentationParams(), snap: Snapper | None = None,
            moving_supports: Mapping[str, ContactSurface] | None = None) -> Segmentation:
    """Split a demonstration into M+1 snapped placement stages and M grasp intervals.

    object_types: object id -> its type (contact faces in the object frame).
    supports: world-frame support surfaces (polygons CCW seen from above).
    snap: optional (object id, pose) -> (snapped pose, support name) | None for the fixed supports;
        default `make_snapper`.
    moving_supports: demonstration rows that are supports in motion -> their surface in their own
        frame (a stage names such a support `<row id>/<surface name>`). Default: the
        `robot_platform` row with the robot platform's surface, when the demonstration has that row
        and `object_types` does not name it.
    """
    times = demo.times
    _check_times(times)
    if moving_supports is None:
        moving_supports = _default_moving_supports(demo, object_types)
    moving_supports = {m: s for m, s in moving_supports.items() if m in demo.object_ids}
    ids = [oid for oid in demo.object_ids if oid not in moving_supports]
    rows = [demo.object_ids.index(oid) for oid in ids]
    for oid in ids:
        if oid not in object_types:
            raise DemonstrationError(f"object '{oid}' of the demonstration has no object type "
                                     f"(known: {', '.join(sorted(object_types)) or 'none'})")
    if snap is None:
        snap = make_snapper({oid: object_types[oid] for oid in ids}, supports, params.gap,
                            params.support_distance)
    warnings: list[str] = []
    poses, valid = _clean_poses(demo, params, warnings)
    checkpoint()
    moving = _moving_supports(demo, moving_supports, poses, valid, {oid: object_types[oid] for oid in ids},
                              params)
    checkpoint()
    intervals = _grasp_intervals(ids, demo.grasped[rows], times, params, warnings)
    last_frame = demo.num_frames - 1
    reach = {oid: _reach(object_types[oid]) for oid in ids}

    # Resting poses: per object, one estimate per span between its own grasps.
    rest: dict[str, list[tuple[pin.SE3, str, str | None]]] = {}
    for i, oid in enumerate(ids):
        row = rows[i]
        own = [(a, b) for j, a, b in intervals if j == i]
        bounds = [-1] + [x for a, b in own for x in (a, b)] + [last_frame + 1]
        rest[oid] = []
        for start, end in zip(bounds[0::2], bounds[1::2]):
            checkpoint()
            span = (start + 1, end - 1)
            frames = np.arange(span[0], span[1] + 1)
            frames = frames[valid[row, frames]]
            if frames.size == 0:
                raise DemonstrationError(
                    f"object '{oid}' has no valid pose while at rest in frames {span[0]}-{span[1]}")
            # Leave out frames next to a grasp event (hand closing, object settling).
            lo = span[0] + (params.settle_frames if span[0] > 0 else 0)
            hi = span[1] - (params.settle_frames if span[1] < last_frame else 0)
            settled = frames[(frames >= lo) & (frames <= hi)]
            if settled.size == 0:
                warnings.append(f"object '{oid}': rest in frames {span[0]}-{span[1]} is too short to skip "
                                f"{params.settle_frames} settling frame(s); all its frames are used")
                settled = frames
            rest[oid].append(_resting_pose(oid, row, settled, span, poses, moving, snap, object_types[oid],
                                           supports, reach[oid], times, params, warnings))

    grasps: list[GraspInterval] = []
    placements: list[PlacementStage] = []
    count = {oid: 0 for oid in ids}  # grasps of each object before the current stage
    stage_start = 0
    for i, first, last in intervals + [(-1, last_frame + 1, last_frame + 1)]:
        stage = {oid: rest[oid][count[oid]] for oid in ids}
        placements.append(PlacementStage({oid: s[0] for oid, s in stage.items()},
                                         {oid: s[1] for oid, s in stage.items()}, (stage_start, first - 1),
                                         {oid: s[2] for oid, s in stage.items() if s[2] is not None}))
        if i < 0:
            break
        checkpoint()
        oid = ids[i]
        frames = np.arange(first, last + 1)
        frames = frames[valid[rows[i], frames]]
        held, held_frames = _in_hand_poses(poses[rows[i], frames], frames, params)
        if held_frames.size == 0:
            warnings.append(f"object '{oid}': no valid in-hand pose in grasp frames {first}-{last}")
        grasps.append(GraspInterval(oid, first, last, held, held_frames))
        (before, _, frame_b), (after, _, frame_a) = rest[oid][count[oid]], rest[oid][count[oid] + 1]
        if frame_b == frame_a and np.linalg.norm(after.translation - before.translation) < 0.01 and \
                np.linalg.norm(pin.log3(before.rotation.T @ after.rotation)) < np.radians(5):
            warnings.append(f"object '{oid}': grasp in frames {first}-{last} leaves it where it was")
        count[oid] += 1
        stage_start = last + 1
    tracks = {}
    for m in moving:
        track = poses[m.row].copy()
        track[~m.valid] = np.nan
        tracks[m.id] = track
    return Segmentation(ids, placements, grasps, warnings, tracks)


def _moving_supports(demo: Demonstration, surfaces: Mapping[str, ContactSurface], poses: np.ndarray,
                     valid: np.ndarray, object_types: dict[str, ObjectType], params: SegmentationParams
                     ) -> list[_MovingSupport]:
    """Tracks of the moving supports; refuses one the hand holds (after debouncing its flags)."""
    out = []
    for m, surface in surfaces.items():
        row = demo.object_ids.index(m)
        held = _runs(debounce(demo.grasped[row], params.min_contact_frames, params.min_release_frames)[0])
        if held:
            raise DemonstrationError(
                f"'{m}' is a moving support (it carries objects), yet it is held in frames "
                f"{', '.join(f'{a}-{b}' for a, b in held)}; a support is moved by the robot, not grasped")
        named = ContactSurface(f"{m}/{surface.name}", surface.polygons)
        rotations = np.tile(np.eye(3), (demo.num_frames, 1, 1))
        rotations[valid[row]] = rotation_matrices(poses[row, valid[row], 3:])
        out.append(_MovingSupport(m, row, named, support_set([named]).polygons[0], poses[row, :, :3], rotations,
                                  valid[row], make_snapper(object_types, [named], params.gap,
                                                           params.support_distance)))
    return out


def _resting_pose(oid: str, row: int, settled: np.ndarray, span: tuple[int, int], poses: np.ndarray,
                  moving: Sequence[_MovingSupport], snap: Snapper, object_type: ObjectType,
                  supports: Sequence[ContactSurface], reach: float, times: np.ndarray,
                  params: SegmentationParams, warnings: list[str]) -> tuple[pin.SE3, str, str | None]:
    """(snapped pose, support name, moving support id or None) of one rest span.

    The world frame and the frame of each moving support the object stands on (origin within its
    polygon, in at least half the frames) are the candidates; an object at rest is still in one of
    them: the position ends the rest within max_rest_motion of where it began (an excursion that
    comes back is estimator noise: a warning). If several fit (a support that does not move during
    the span), the snap that corrects the estimate least wins."""
    world_t = poses[row, settled, :3]
    world_r = rotation_matrices(poses[row, settled, 3:])
    options: list[tuple[str | None, np.ndarray, np.ndarray]] = []  # (frame, translations, rotations)
    world_motion = _rest_motion(settled, world_t, params.motion_window)
    moved: list[tuple[str | None, _RestMotion, np.ndarray, np.ndarray]] = []  # frames where it does not rest
    excursions: dict[str | None, _RestMotion] = {}
    if world_motion.displacement <= params.max_rest_motion:
        options.append((None, world_t, world_r))
        excursions[None] = world_motion
    else:
        moved.append((None, world_motion, world_t, world_r))
    for m in moving:
        keep = m.valid[settled]
        frames, r_m = settled[keep], m.rotations[settled[keep]]
        rel_t = np.einsum("kji,kj->ki", r_m, world_t[keep] - m.translations[frames])  # R^T (p - t)
        rel_r = np.einsum("kji,kjl->kil", r_m, world_r[keep])
        height = m.plane.heights(rel_t)
        inside = m.plane.inside(rel_t) & \
            (height >= -params.support_distance) & (height <= reach + params.support_distance)
        if inside.sum() < max(3, 0.5 * settled.size):
            continue
        motion = _rest_motion(frames[inside], rel_t[inside], params.support_motion_window)
        if motion.displacement <= params.max_rest_motion:
            options.append((m.id, rel_t[inside], rel_r[inside]))
            excursions[m.id] = motion
        else:
            moved.append((m.id, motion, rel_t[inside], rel_r[inside]))
    if not options:
        # The frame it moves least in: a moving support it rides on before the world.
        frame, motion, t, r = min(moved, key=lambda c: (c[1].displacement, c[0] is None))
        if params.refuse_resting_motion:
            raise _moves_error(oid, motion, times, span, frame)
        warnings.append(f"{_motion_text(oid, motion, times, span, frame)}: kept, the task fixes the placements")
        options.append((frame, t, r))

    results = []
    for frame, t, r in options:
        translation, rotation, _ = robust_pose(t, r, params.outlier_mad_k)
        estimate = pin.SE3(rotation, translation)
        snapper = snap if frame is None else next(m.snap for m in moving if m.id == frame)
        results.append((frame, estimate, snapper(oid, estimate)))
    fits = [r for r in results if r[2] is not None]
    if not fits:
        reasons = []
        for frame, estimate, _ in results:
            where = "" if frame is None else f" in the frame of '{frame}'"
            surfaces = supports if frame is None else [next(m.surface for m in moving if m.id == frame)]
            p = estimate.translation
            reasons.append(f"at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}){where} has no support surface within "
                           f"{100 * params.support_distance:.0f} cm: "
                           f"{no_support_reason(object_type, estimate, surfaces)}")
        raise DemonstrationError(f"object '{oid}' resting in frames {span[0]}-{span[1]} " + "; or ".join(reasons))
    frame, estimate, (pose, name) = min(
        fits, key=lambda r: float(np.linalg.norm(r[2][0].translation - r[1].translation)))
    motion = excursions.get(frame)
    if motion is not None and motion.excursion > params.max_rest_motion:
        warnings.append(f"{_motion_text(oid, motion, times, span, frame)}: an estimator excursion, the "
                        "resting pose is the robust average")
    return pose, name, frame
