"""What a demonstration is: per video frame, each object's 6D pose and whether the hand holds it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Demonstration:
    """A pose stream as a pose estimator and a hand-contact detector produce it.

    object_ids: n object ids (scene ids, e.g. "cracker_box").
    times: (T,) frame times in seconds, increasing.
    poses: (n, T, 7) object poses per frame, x y z qx qy qz qw (ROS order), world frame.
    grasped: (n, T) bool, True when the demonstrator's hand holds the object in that frame.
    confidence: (n, T) float in [0, 1], or None when the estimator gives none.
    metadata: free-form strings: "task", "source", ...
    """

    object_ids: list[str]
    times: np.ndarray
    poses: np.ndarray
    grasped: np.ndarray
    confidence: np.ndarray | None = None
    metadata: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.times = np.asarray(self.times, dtype=float)
        self.poses = np.asarray(self.poses, dtype=float)
        self.grasped = np.asarray(self.grasped, dtype=bool)
        n, t = len(self.object_ids), len(self.times)
        if self.poses.shape != (n, t, 7):
            raise ValueError(f"demonstration: poses must have shape ({n}, {t}, 7), got {self.poses.shape}")
        if self.grasped.shape != (n, t):
            raise ValueError(f"demonstration: grasped must have shape ({n}, {t}), got {self.grasped.shape}")
        if self.confidence is not None:
            self.confidence = np.asarray(self.confidence, dtype=float)
            if self.confidence.shape != (n, t):
                raise ValueError(
                    f"demonstration: confidence must have shape ({n}, {t}), got {self.confidence.shape}")

    @property
    def num_frames(self) -> int:
        return len(self.times)

    @property
    def num_objects(self) -> int:
        return len(self.object_ids)
