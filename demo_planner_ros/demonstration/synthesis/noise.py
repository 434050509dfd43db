"""The estimator-noise model: what a pose estimator and a hand-contact detector add to the true
object motions."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from demo_planner_ros.demonstration.model import Demonstration
from demo_planner_ros.demonstration.synthesis.params import SynthParams
from demo_planner_ros.demonstration.synthesis.route import CarryReport

# Estimator confidence: N(0.9, 0.03) on good detections, U(0.3, 0.7) on outliers, 0 on NaN poses.
# Only the order matters (segmentation's min_confidence, default 0, drops frames below a threshold):
# outliers stay under every good frame (0.9 - 0.7 is over 6 sigma).
CONFIDENCE_MEAN, CONFIDENCE_SIGMA = 0.9, 0.03
OUTLIER_CONFIDENCE = (0.3, 0.7)
# A false release starts at least this many frames inside its carry, so that it ends more than the
# 5-frame debounce away from the true grasp and release and cannot merge with them.
RELEASE_BLIP_MARGIN = 8
# A false grasp stays this many frames away from the object's own carries and from both ends of the
# recording: every object rests there, and debouncing must see it as a blip of its own.
GRASP_BLIP_MARGIN = 10
# Whole frames are lost within this many frames of a grasp or release (where the hand occludes).
LOST_FRAME_WINDOW = 6


def _turned(quats: np.ndarray, rotvecs: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions x y z w turned by exp(rotvec) in their own frame: R exp([v])."""
    turned = Rotation.from_quat(quats.reshape(-1, 4)) * Rotation.from_rotvec(rotvecs.reshape(-1, 3))
    return turned.as_quat().reshape(quats.shape)


def add_noise(truth: Demonstration, carries: Sequence[CarryReport], rng: np.random.Generator,
              params: SynthParams, pivots: Mapping[str, np.ndarray] | None = None) -> Demonstration:
    """Estimator-like copy of `truth` (see SynthParams for each effect); `truth` is not modified.

    pivots: object id -> point (its own frame) the rotation noise turns about, where the estimator
    actually sees the object (the tray's surface centre; default the origin). Rows of `pivots` are
    never flagged as grasped (no contact flicker)."""
    n, t = truth.num_objects, truth.num_frames
    pivots = dict(pivots or {})
    poses = truth.poses.copy()
    grasped = truth.grasped.copy()
    # Gaussian jitter: t += N(0, s_t^2 I), R = R exp(N(0, s_r^2 I)) (geometry.perturb_pose, vectorized).
    poses[..., :3] += rng.normal(0.0, params.translation_sigma, (n, t, 3))
    poses[..., 3:] = _turned(poses[..., 3:], rng.normal(0.0, params.rotation_sigma, (n, t, 3)))
    # Outliers: a far-off detection in a random direction, turned by a random angle.
    outlier = rng.random((n, t)) < params.outlier_rate
    k = int(outlier.sum())
    direction = rng.normal(size=(k, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    poses[outlier, :3] += direction * rng.uniform(*params.outlier_distance, (k, 1))
    axis = rng.normal(size=(k, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    poses[outlier, 3:] = _turned(poses[outlier, 3:], axis * rng.uniform(*params.outlier_rotation, (k, 1)))
    for oid, pivot in pivots.items():  # turned about the pivot: p' = p + (R - R') c
        i = truth.object_ids.index(oid)
        c = np.asarray(pivot, float)
        turned = Rotation.from_quat(truth.poses[i, :, 3:]).apply(c) - Rotation.from_quat(poses[i, :, 3:]).apply(c)
        poses[i, :, :3] += turned
    confidence = None
    if params.confidence:
        confidence = np.clip(rng.normal(CONFIDENCE_MEAN, CONFIDENCE_SIGMA, (n, t)), 0.0, 1.0)
        confidence[outlier] = rng.uniform(*OUTLIER_CONFIDENCE, k)

    events = [(truth.object_ids.index(c.object_id), f) for c in carries for f in (c.first_frame, c.last_frame)]
    # The hand hides the object around its grasp and release: short NaN runs.
    for i, f in events:
        if rng.random() < params.dropout_probability:
            length = int(rng.integers(params.dropout_frames[0], params.dropout_frames[1] + 1))
            start = f + int(rng.integers(-params.dropout_window, params.dropout_window + 1))
            lo, hi = max(1, start), min(t - 1, start + length)
            poses[i, lo:hi] = np.nan
            if confidence is not None:
                confidence[i, lo:hi] = 0.0
    # Contact flicker: a short false release in the middle of a carry, a short false grasp at rest.
    spans = [(truth.object_ids.index(c.object_id), c.first_frame, c.last_frame) for c in carries]
    for _ in range(params.false_releases):
        i, a, b = spans[int(rng.integers(len(spans)))]
        length = int(rng.integers(params.flicker_frames[0], params.flicker_frames[1] + 1))
        if b - a > 2 * RELEASE_BLIP_MARGIN + length:
            f = int(rng.integers(a + RELEASE_BLIP_MARGIN, b - RELEASE_BLIP_MARGIN - length + 1))
            grasped[i, f:f + length] = False
    graspable = [i for i, oid in enumerate(truth.object_ids) if oid not in pivots]
    for _ in range(params.false_grasps):
        i = graspable[int(rng.integers(len(graspable)))]
        length = int(rng.integers(params.flicker_frames[0], params.flicker_frames[1] + 1))
        own = [(a, b) for j, a, b in spans if j == i]
        free = np.ones(t, dtype=bool)
        free[:GRASP_BLIP_MARGIN], free[t - GRASP_BLIP_MARGIN:] = False, False
        for a, b in own:
            free[max(0, a - GRASP_BLIP_MARGIN):b + GRASP_BLIP_MARGIN + 1] = False
        ok = [f for f in np.flatnonzero(free) if free[f:f + length].all() and f + length <= t]
        if ok:
            f = int(ok[int(rng.integers(len(ok)))])
            grasped[i, f:f + length] = True
    keep = np.ones(t, dtype=bool)
    if params.missing_frames:
        near = sorted({g for _, f in events for g in range(f - LOST_FRAME_WINDOW, f + LOST_FRAME_WINDOW + 1)
                       if 0 < g < t - 1})
        lost = rng.choice(near, size=min(params.missing_frames, len(near)), replace=False)
        keep[lost] = False
    return Demonstration(list(truth.object_ids), truth.times[keep], poses[:, keep], grasped[:, keep],
                         None if confidence is None else confidence[:, keep], dict(truth.metadata))
