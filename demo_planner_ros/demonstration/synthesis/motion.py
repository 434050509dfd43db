"""Motion laws: the minimum-jerk time law and a carry's chain of overlapping minimum-jerk
sub-movements through via points (Flash & Hogan's model of human via-point reaching)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo_planner_ros.geometry import slerp_xyzw


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk time law 10t^3 - 15t^4 + 6t^5 on [0, 1] (clipped outside)."""
    t = np.clip(tau, 0.0, 1.0)
    return t * t * t * (10.0 + t * (-15.0 + 6.0 * t))


@dataclass
class Carry:
    """Via points, sub-movement timing and the orientation law of one carry."""

    points: np.ndarray        # (m + 1, 3)
    durations: np.ndarray     # (m,)
    overlaps: np.ndarray      # (m - 1,) fraction of the shorter neighbour
    q_start: np.ndarray
    q_goal: np.ndarray
    rot_segments: tuple[int, int]  # sub-movements during which the object turns (first, last)

    def starts(self) -> np.ndarray:
        t = np.zeros(len(self.durations))
        for i in range(1, len(t)):
            shorter = min(self.durations[i - 1], self.durations[i])
            t[i] = t[i - 1] + self.durations[i - 1] - self.overlaps[i - 1] * shorter
        return t

    @property
    def duration(self) -> float:
        return float((self.starts() + self.durations).max())

    def evaluate(self, times: np.ndarray) -> np.ndarray:
        """(k, 7) poses at `times` (s from the start of the carry)."""
        t0 = self.starts()
        steps = np.diff(self.points, axis=0)
        s = minimum_jerk((times[:, None] - t0[None, :]) / self.durations[None, :])  # (k, m)
        out = np.empty((len(times), 7))
        out[:, :3] = self.points[0] + s @ steps
        a, b = self.rot_segments
        r0, r1 = t0[a], t0[b] + self.durations[b]
        out[:, 3:] = slerp_xyzw(self.q_start, self.q_goal, minimum_jerk((times - r0) / max(r1 - r0, 1e-9)))
        out[out[:, 6] < 0, 3:] *= -1.0  # w >= 0, as the resting frames (geometry.xyzquat_from_se3)
        return out

    def junctions_at(self, t: float) -> list[int]:
        """Junctions whose overlap (corner cutting) is active at time t."""
        t0 = self.starts()
        return [i for i in range(len(self.overlaps))
                if self.overlaps[i] > 0 and t0[i + 1] - 1e-9 <= t <= t0[i] + self.durations[i] + 1e-9]
