"""Inverse kinematics of the gripper frame: damped least squares on SE(3) with joint limits.

Finger joints are not moved (they stay at the seed's value, open while planning). Restarts draw
random seeds from the caller's generator, so results are deterministic given a seed. Each descent
runs compiled (`scene.ik_kernel`); Pinocchio checks every answer it calls converged.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from demo_planner_ros.scene import ik_kernel


@dataclass
class IkStats:
    """Running counters, read by the collision/IK benchmark and the planner's profile."""

    calls: int = 0
    successes: int = 0
    seconds: float = 0.0
    iterations: int = 0     # descent steps, over every call and restart
    memo_hits: int = 0      # seeded descents answered from the memo (no steps taken)

    @property
    def success_rate(self) -> float:
        return self.successes / self.calls if self.calls else 0.0


@dataclass(frozen=True)
class IkParams:
    # Grasps at a handle near furniture converge slowly (joint limits bind): 80 iterations find 3x
    # more of them than 40 (panda, side grasp on the table). Cheap targets use fewer (samplers).
    max_iterations: int = 80
    translation_tolerance: float = 1e-4   # m
    rotation_tolerance: float = 1e-3      # rad
    damping: float = 1e-3
    max_step: float = 0.5                 # rad (or m) per joint per iteration
    # A descent gives up once its error (norm of the 6-D log) has not fallen below `stall_ratio` x
    # its value `stall_window` iterations earlier (0: never), so that the next restart starts
    # sooner. 8-9 in 10 descent steps went to descents that failed (shelf_2 pose 0 seed 2, iiwa and
    # Panda). With 20 the failing 80-step ones end after about half their steps; of the descents
    # that succeeded without the rule, 0 of 275 (iiwa), 1 of 454 (iiwa, shelf_3) and 11 of 557
    # (Panda) would have given up, each while still more than 0.7 from its target. Bundled
    # shelf_2/3, 240 runs side by side: every run solved; planning time 0.76-0.84x where the search
    # was unchanged, median time per iteration 0.75-0.91x on every robot (docs/results/ik_stall.md).
    stall_window: int = 20
    stall_ratio: float = 0.9
    # Seeded descents remembered (least recently used dropped first; 0: none). A descent is a pure
    # function of its seed, target and moving joints, and the planner repeats some exactly: a
    # transition's IK from the start configuration onto a handle at a fixed placement, then its
    # pre-grasp and lift from that answer. The memo answers those without a step; random restarts
    # never repeat and are not kept.
    memo_size: int = 4096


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
        # A continuous joint descends unbounded (clamped at +-pi, a descent could not cross pi) and
        # its answer is wrapped back into [-pi, pi]; random seeds are drawn within the limits.
        self._space = self.robot.space
        self._descent_lower, self._descent_upper = self._lower, self._upper
        if self._space.wrapping:
            wrapping = list(self._space.wrapping)
            self._descent_lower, self._descent_upper = self._lower.copy(), self._upper.copy()
            self._descent_lower[wrapping], self._descent_upper[wrapping] = -np.inf, np.inf
        # Velocity indices that IK may move: every joint but the fingers (nq == nv for our robots).
        mask = np.ones(model.nv, dtype=bool)
        mask[list(self.robot.finger_q_indices)] = False
        self._active = np.flatnonzero(mask)
        self._memo: dict[bytes, tuple[np.ndarray, bool]] = {}
        self._chain = ik_kernel.ChainModel.from_pinocchio(model, self._frame)
        self._columns: dict[bytes, np.ndarray] = {}

    def _seeded_descent(self, q0: np.ndarray, target: pin.SE3, active: np.ndarray) -> tuple[np.ndarray, bool]:
        """`_descend`, answered from the memo when this seed, target and joint set came before."""
        if not self.params.memo_size:
            return self._descend(q0, target, active)
        key = q0.tobytes() + target.homogeneous.tobytes() + active.tobytes()
        known = self._memo.pop(key, None)
        if known is None:
            if len(self._memo) >= self.params.memo_size:
                del self._memo[next(iter(self._memo))]      # the least recently used
            known = self._descend(q0, target, active)
        else:
            self.stats.memo_hits += 1
        self._memo[key] = known
        return known[0].copy(), known[1]

    def _descend(self, q: np.ndarray, target: pin.SE3, active: np.ndarray) -> tuple[np.ndarray, bool]:
        key = active.tobytes()
        column_of = self._columns.get(key)
        if column_of is None:
            column_of = self._columns[key] = self._chain.columns(self._model.nq, active)
        q, converged, steps = ik_kernel.descend(self._chain, q, target, self._descent_lower, self._descent_upper,
                                                active, self.params, column_of)
        self.stats.iterations += steps
        q = self._space.normalize(q)
        if converged:
            # Pinocchio has the last word on what reached the target (the kernel agrees to 1e-11 m).
            error = pin.log6(self.gripper_pose(q).actInv(target)).vector
            p = self.params
            converged = bool(error[:3] @ error[:3] < p.translation_tolerance ** 2
                             and error[3:] @ error[3:] < p.rotation_tolerance ** 2)
        return q, converged

    def solve(self, target: pin.SE3, rng: np.random.Generator, seed_q: np.ndarray | None = None,
              restarts: int = 8, accept: Callable[[np.ndarray], bool] | None = None,
              frozen: np.ndarray | None = None, branch_of: np.ndarray | None = None) -> np.ndarray | None:
        """A configuration with the gripper frame at `target` (world), within joint limits, or None.

        Tries `seed_q` first, then `restarts` random seeds. `accept` (e.g. a collision check) can
        reject a converged solution, which counts as a failed attempt. `frozen` q indices keep the
        seed's values (a mobile base parked where an object rides on its platform). With `branch_of`,
        the random seeds take its signs on the robot's branch joints (`RobotSpec.branch_joints`), so
        that the descents start on its IK branch."""
        start = time.perf_counter()
        self.stats.calls += 1
        template = seed_q if seed_q is not None else self.robot.start_configuration()
        active = self._active if frozen is None else np.setdiff1d(self._active, frozen)
        try:
            for attempt in range(restarts + 1):
                if attempt == 0 and seed_q is not None:
                    q, ok = self._seeded_descent(seed_q, target, active)
                else:
                    q0 = template.copy()
                    q0[active] = rng.uniform(self._lower[active], self._upper[active])
                    if branch_of is not None and self.robot.spec.branch_joints:
                        self.robot.keep_branch(q0, branch_of)
                    q, ok = self._descend(q0, target, active)
                if ok and (accept is None or accept(q)):
                    self.stats.successes += 1
                    return q
            return None
        finally:
            self.stats.seconds += time.perf_counter() - start

    def gripper_pose(self, q: np.ndarray) -> pin.SE3:
        pin.forwardKinematics(self._model, self._data, q)
        return pin.updateFramePlacement(self._model, self._data, self._frame).copy()
