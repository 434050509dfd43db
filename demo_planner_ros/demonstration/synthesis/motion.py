"""Motion laws: the minimum-jerk time law and a carry's chain of overlapping minimum-jerk
sub-movements through via points (Flash & Hogan's model of human via-point reaching)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) quaternions x y z w."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def quat_from_rotvec(v: np.ndarray) -> np.ndarray:
    """(..., 3) rotation vectors -> (..., 4) quaternions x y z w."""
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    safe = np.where(angle > 1e-12, angle, 1.0)
    axis = np.where(angle > 1e-12, v / safe, 0.0)
    return np.concatenate([axis * np.sin(angle / 2), np.cos(angle / 2)], axis=-1)


def quat_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angles (rad) between (..., 4) unit quaternions (sign-invariant)."""
    dot = np.abs(np.sum(a * b, axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Shortest-arc interpolation between two unit quaternions at parameters u (k,) -> (k, 4)."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    if np.dot(q0, q1) < 0:
        q1 = -q1
    u = np.asarray(u, float)[:, None]
    dot = float(np.clip(np.dot(q0, q1), -1.0, 1.0))
    if dot > 0.9995:  # nearly equal: normalized lerp is exact enough
        q = (1 - u) * q0 + u * q1
    else:
        theta = np.arccos(dot)
        q = (np.sin((1 - u) * theta) * q0 + np.sin(u * theta) * q1) / np.sin(theta)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk time law 10t^3 - 15t^4 + 6t^5 on [0, 1] (clipped outside)."""
    t = np.clip(tau, 0.0, 1.0)
    return t * t * t * (10.0 + t * (-15.0 + 6.0 * t))


def se3_of(v: np.ndarray) -> pin.SE3:
    q = np.asarray(v[3:], float)
    return pin.SE3(pin.Quaternion(q[3], q[0], q[1], q[2]).normalized().toRotationMatrix(),
                   np.asarray(v[:3], float))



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
        out[:, 3:] = slerp(self.q_start, self.q_goal, minimum_jerk((times - r0) / max(r1 - r0, 1e-9)))
        out[out[:, 6] < 0, 3:] *= -1.0  # w >= 0, as the resting frames (geometry.xyzquat_from_se3)
        return out

    def junctions_at(self, t: float) -> list[int]:
        """Junctions whose overlap (corner cutting) is active at time t."""
        t0 = self.starts()
        return [i for i in range(len(self.overlaps))
                if self.overlaps[i] > 0 and t0[i + 1] - 1e-9 <= t <= t0[i] + self.durations[i] + 1e-9]
