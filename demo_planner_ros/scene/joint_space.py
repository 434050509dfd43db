"""Differences, distances and straight segments between robot configurations (OMPL's state space).

A configuration holds one number per joint. Revolute and prismatic joints are bounded: the motion
between two configurations is their plain difference. A continuous joint (URDF type `continuous`)
is an angle loaded as a revolute joint with limits [-pi, pi] (`scene.robots`) whose difference
wraps into (-pi, pi]: from +3.1 to -3.1 rad it turns 0.083 rad through pi, not 6.2 through 0.

`JointSpace` is the one place that knows this: the search's nearest nodes, steering, shortcut,
path length, densifying, `validate`'s sampling and the trajectory timing all measure and walk
motions through it. A space without wrapping joints does the plain float arithmetic, operation
for operation, so the built-in robots' searches are the same run by run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap_angle(x: np.ndarray | float) -> np.ndarray:
    """Angles mapped into (-pi, pi]."""
    return math.pi - np.remainder(math.pi - np.asarray(x, dtype=float), TWO_PI)


def interpolate(q0: np.ndarray, q1: np.ndarray, resolution: float, include_start: bool = True) -> np.ndarray:
    """(k, nq) configurations along the straight segment q0 -> q1 of bounded joints, at most
    `resolution` apart per joint (`JointSpace.interpolate` for a robot's own space)."""
    return _segment(q0, q1 - q0, resolution, include_start)


def _segment(q0: np.ndarray, delta: np.ndarray, resolution: float, include_start: bool) -> np.ndarray:
    n = max(1, math.ceil(float(np.abs(delta).max()) / resolution))
    # np.linspace(0, 1, n + 1)'s values, bit for bit, at 0.7x the cost of the whole function (the
    # search calls it once per extension and link: 19 458 times in a 4 738-iteration iiwa run).
    s = np.arange(0 if include_start else 1, n + 1, dtype=float) * (1.0 / n)
    s[-1] = 1.0
    return q0 + s[:, None] * delta


@dataclass(frozen=True)
class JointSpace:
    """The configuration space of one robot: `wrapping` are the q indices of its continuous joints."""

    wrapping: tuple[int, ...] = ()

    def difference(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """The motion from q0 to q1 (either may be (..., nq)): q1 - q0, wrapped on continuous joints."""
        delta = q1 - q0
        if self.wrapping:
            delta = np.array(delta, dtype=float)
            w = list(self.wrapping)
            delta[..., w] = wrap_angle(delta[..., w])
        return delta

    def distance(self, q0: np.ndarray, q1: np.ndarray) -> float:
        """Euclidean length of the motion q0 -> q1 (the thesis's joint-space metric)."""
        return float(np.linalg.norm(self.difference(q0, q1)))

    def normalize(self, q: np.ndarray) -> np.ndarray:
        """q (or (k, nq) rows) with its continuous joints in (-pi, pi], the stored form; q itself
        when nothing wraps."""
        if not self.wrapping:
            return q
        q = np.array(q, dtype=float)
        w = list(self.wrapping)
        q[..., w] = wrap_angle(q[..., w])
        return q

    def interpolate(self, q0: np.ndarray, q1: np.ndarray, resolution: float, include_start: bool = True) -> np.ndarray:
        """(k, nq) configurations along the motion q0 -> q1, at most `resolution` apart per joint,
        normalized; the last is q1 (up to rounding, and to 2 pi on a continuous joint)."""
        if not self.wrapping:
            return interpolate(q0, q1, resolution, include_start)
        return self.normalize(_segment(q0, self.difference(q0, q1), resolution, include_start))

    def path_length(self, configurations: list[np.ndarray] | np.ndarray) -> float:
        """Sum of the distances between consecutive configurations."""
        q = np.asarray(configurations, dtype=float)
        if len(q) < 2:
            return 0.0
        steps = self.difference(q[:-1], q[1:]) if self.wrapping else np.diff(q, axis=0)
        return float(np.sum(np.linalg.norm(steps, axis=1)))

    def unwrap(self, configurations: np.ndarray) -> np.ndarray:
        """(k, nq) configurations as one continuous motion: each continuous joint moves from row to
        row by its wrapped difference, leaving (-pi, pi] where the motion goes on through pi (what
        a controller is sent: a joint at 3.1 commanded to -3.1 would turn 6.2 rad back). The rows
        themselves when nothing wraps."""
        q = np.asarray(configurations, dtype=float)
        if not self.wrapping or len(q) < 2:
            return q
        out = q.copy()
        w = list(self.wrapping)
        out[1:, w] = q[0, w] + np.cumsum(wrap_angle(np.diff(q[:, w], axis=0)), axis=0)
        return out


BOUNDED = JointSpace()
