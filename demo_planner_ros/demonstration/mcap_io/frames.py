"""One DemoFrame without ROS (`DemoFrameData`), its conversions from and to a `Demonstration`
(shared by the bag reader and the ROS layer's topic buffer), and its message form in a bag."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from demo_planner_ros.demonstration.model import Demonstration


@dataclass
class DemoFrameData:
    """One DemoFrame without ROS types.

    stamp: frame time in seconds; poses: (k, 7) x y z qx qy qz qw in frame_id, one per object id;
    grasped: (k,) bool; confidence: (k,) or None when the estimator gives none.
    """

    stamp: float
    frame_id: str
    object_ids: list[str]
    poses: np.ndarray
    grasped: np.ndarray
    confidence: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.stamp = float(self.stamp)
        self.object_ids = [str(i) for i in self.object_ids]
        k = len(self.object_ids)
        self.poses = np.asarray(self.poses, dtype=float)
        if self.poses.size == 0:
            self.poses = np.zeros((0, 7))
        self.grasped = np.asarray(self.grasped, dtype=bool).reshape(-1)
        if self.poses.shape != (k, 7):
            raise ValueError(f"frame at t={self.stamp}: {k} object ids but poses of shape {self.poses.shape}")
        if self.grasped.shape != (k,):
            raise ValueError(f"frame at t={self.stamp}: {k} object ids but {self.grasped.size} grasped flags")
        if len(set(self.object_ids)) != k:
            raise ValueError(f"frame at t={self.stamp}: duplicate object ids {self.object_ids}")
        if self.confidence is not None:
            conf = np.asarray(self.confidence, dtype=float).reshape(-1)
            if conf.size and conf.shape != (k,):
                raise ValueError(f"frame at t={self.stamp}: {k} object ids but {conf.size} confidences")
            # The message uses an empty array for "no confidence".
            self.confidence = conf if conf.size else None

    @classmethod
    def from_mapping(cls, d: Mapping[str, Any]) -> DemoFrameData:
        return cls(stamp=d["stamp"], frame_id=d.get("frame_id", ""), object_ids=list(d["object_ids"]),
                   poses=d["poses"], grasped=d["grasped"], confidence=d.get("confidence"))

    def to_dict(self) -> dict[str, Any]:
        return {"stamp": self.stamp, "frame_id": self.frame_id, "object_ids": list(self.object_ids),
                "poses": self.poses.tolist(), "grasped": self.grasped.tolist(),
                "confidence": None if self.confidence is None else self.confidence.tolist()}


def demonstration_to_frames(demo: Demonstration, frame_id: str = "world") -> list[DemoFrameData]:
    """One frame per time step, every object in every frame (NaN poses are kept as NaN)."""
    frames = []
    for j, t in enumerate(demo.times):
        conf = None if demo.confidence is None else demo.confidence[:, j]
        frames.append(DemoFrameData(stamp=float(t), frame_id=frame_id, object_ids=list(demo.object_ids),
                                    poses=demo.poses[:, j, :], grasped=demo.grasped[:, j], confidence=conf))
    return frames


def frames_to_demonstration(frames: Iterable[DemoFrameData | Mapping[str, Any]],
                            metadata: Mapping[str, str] | None = None,
                            object_ids: Iterable[str] | None = None,
                            warnings: list[str] | None = None) -> Demonstration:
    """Stack frames into a Demonstration.

    Frames are sorted by stamp (duplicates keep the first). Objects are the union of ids in
    first-seen order (after `object_ids` if given). An object missing from a frame gets a NaN pose
    (the segmentation drops such frames), grasped False and confidence 0. A frame without
    confidence, when other frames have it, gets NaN confidence. Problems are appended to `warnings`.
    """
    warns = warnings if warnings is not None else []
    items = [f if isinstance(f, DemoFrameData) else DemoFrameData.from_mapping(f) for f in frames]
    if not items:
        raise ValueError("frames_to_demonstration: no frames")
    items.sort(key=lambda f: f.stamp)  # stable: equal stamps keep arrival order
    kept = [items[0]]
    for f in items[1:]:
        if f.stamp > kept[-1].stamp:
            kept.append(f)
    if len(kept) < len(items):
        warns.append(f"{len(items) - len(kept)} frame(s) with a duplicate stamp dropped")
    frame_ids = sorted({f.frame_id for f in kept})
    if len(frame_ids) > 1:
        warns.append(f"frames use several frame_ids {frame_ids}; poses are taken as they are")

    ids: list[str] = list(dict.fromkeys(object_ids or []))
    index = {oid: i for i, oid in enumerate(ids)}
    for f in kept:
        for oid in f.object_ids:
            if oid not in index:
                index[oid] = len(ids)
                ids.append(oid)
    n, t = len(ids), len(kept)
    poses = np.full((n, t, 7), np.nan)
    grasped = np.zeros((n, t), dtype=bool)
    has_conf = any(f.confidence is not None for f in kept)
    confidence = np.zeros((n, t)) if has_conf else None
    missing_conf = 0
    for j, f in enumerate(kept):
        rows = [index[oid] for oid in f.object_ids]
        poses[rows, j] = f.poses
        grasped[rows, j] = f.grasped
        if confidence is not None:
            if f.confidence is not None:
                confidence[rows, j] = f.confidence
            elif rows:
                confidence[rows, j] = np.nan
                missing_conf += 1
    if missing_conf:
        warns.append(f"{missing_conf} frame(s) carry no confidence while others do; set to NaN")
    meta = dict(metadata or {})
    if frame_ids and "frame_id" not in meta:
        meta["frame_id"] = frame_ids[0]
    return Demonstration(object_ids=ids, times=np.array([f.stamp for f in kept]), poses=poses,
                         grasped=grasped, confidence=confidence, metadata=meta)


def frame_to_message(frame: DemoFrameData) -> dict[str, Any]:
    """The frame as the nested dict mcap_ros2's encoder takes."""
    ns = seconds_to_ns(frame.stamp)
    sec, nanosec = divmod(ns, 1_000_000_000)
    poses = [{"position": {"x": p[0], "y": p[1], "z": p[2]},
              "orientation": {"x": p[3], "y": p[4], "z": p[5], "w": p[6]}} for p in frame.poses.tolist()]
    conf = [] if frame.confidence is None else frame.confidence.astype(np.float32).tolist()
    return {"header": {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": frame.frame_id},
            "object_ids": list(frame.object_ids), "poses": poses, "grasped": frame.grasped.tolist(),
            "confidence": conf}


def frame_from_message(msg: Any) -> DemoFrameData:
    """Frame from a decoded DemoFrame (attribute access, as mcap_ros2 decodes it)."""
    stamp = (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) / 1e9
    poses = np.array([[p.position.x, p.position.y, p.position.z, p.orientation.x, p.orientation.y,
                       p.orientation.z, p.orientation.w] for p in msg.poses], dtype=float).reshape(-1, 7)
    conf = np.asarray(msg.confidence, dtype=np.float32)
    return DemoFrameData(stamp=stamp, frame_id=msg.header.frame_id, object_ids=list(msg.object_ids),
                         poses=poses, grasped=np.asarray(msg.grasped, dtype=bool),
                         confidence=conf.astype(float) if conf.size else None)


def seconds_to_ns(t: float) -> int:
    if not np.isfinite(t) or t < 0:
        raise ValueError(f"frame time {t} s cannot be stored (MCAP times are non-negative nanoseconds)")
    return int(round(t * 1e9))
