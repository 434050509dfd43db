"""Inverse kinematics of the gripper frame: damped least squares on SE(3) with joint limits.

Finger joints are not moved (they stay at the seed's value, open while planning). Restarts draw
random seeds from the caller's generator, so results are deterministic given a seed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pinocchio as pin


@dataclass
class IkStats:
    """Running counters, read by the collision/IK benchmark and the planner's profile."""

    calls: int = 0
    successes: int = 0
    seconds: float = 0.0

    @property
    def success_rate(self) -> float:
        return self.successes / self.calls if self.calls else 0.0


@dataclass
class IkParams:
    max_iterations: int = 80
    translation_tolerance: float = 1e-4   # m
    rotation_tolerance: float = 1e-3      # rad
    damping: float = 1e-3
    max_step: float = 0.5                 # rad (or m) per joint per iteration


@dataclass
class InverseKinematics:
    """Solves `gripper frame at target` for a `scene.robots.Robot`."""

    robot: object
    params: IkParams = field(default_factory=IkParams)
    stats: IkStats = field(default_factory=IkStats)

    def __post_init__(self) -> None:
        model = self.robot.model
        self._model = model
        self._data = model.createData()
        self._frame = self.robot.gripper_frame_id
        self._lower = self.robot.lower.copy()
        self._upper = self.robot.upper.copy()
        # Velocity indices that IK may move: every joint but the fingers (nq == nv for our robots).
        mask = np.ones(model.nv, dtype=bool)
        mask[list(self.robot.finger_q_indices)] = False
        self._active = np.flatnonzero(mask)

    def _descend(self, q: np.ndarray, target: pin.SE3) -> tuple[np.ndarray, bool]:
        model, data, p = self._model, self._data, self.params
        for _ in range(p.max_iterations):
            pin.forwardKinematics(model, data, q)
            current = pin.updateFramePlacement(model, data, self._frame)
            # Error of the current pose seen from the target, in the current (local) frame.
            error = pin.log6(current.actInv(target)).vector
            if (np.linalg.norm(error[:3]) < p.translation_tolerance
                    and np.linalg.norm(error[3:]) < p.rotation_tolerance):
                return q, True
            jac = pin.computeFrameJacobian(model, data, q, self._frame, pin.LOCAL)[:, self._active]
            jac = pin.Jlog6(current.actInv(target)) @ jac
            step = jac.T @ np.linalg.solve(jac @ jac.T + p.damping * np.eye(6), error)
            biggest = float(np.max(np.abs(step)))
            if biggest > p.max_step:
                step *= p.max_step / biggest
            q = q.copy()
            q[self._active] += step
            np.clip(q, self._lower, self._upper, out=q)
        return q, False

    def solve(self, target: pin.SE3, rng: np.random.Generator, seed_q: np.ndarray | None = None,
              restarts: int = 8, accept: Callable[[np.ndarray], bool] | None = None) -> np.ndarray | None:
        """A configuration with the gripper frame at `target` (world), within joint limits, or None.

        Tries `seed_q` first, then `restarts` random seeds. `accept` (e.g. a collision check) can
        reject a converged solution, which counts as a failed attempt."""
        start = time.perf_counter()
        self.stats.calls += 1
        template = seed_q if seed_q is not None else self.robot.start_configuration()
        try:
            for attempt in range(restarts + 1):
                if attempt == 0 and seed_q is not None:
                    q0 = seed_q.copy()
                else:
                    q0 = template.copy()
                    q0[self._active] = rng.uniform(self._lower[self._active], self._upper[self._active])
                q, ok = self._descend(q0, target)
                if ok and (accept is None or accept(q)):
                    self.stats.successes += 1
                    return q
            return None
        finally:
            self.stats.seconds += time.perf_counter() - start

    def gripper_pose(self, q: np.ndarray) -> pin.SE3:
        pin.forwardKinematics(self._model, self._data, q)
        return pin.updateFramePlacement(self._model, self._data, self._frame).copy()
