"""The carry route planner: via points of a collision-free carry (lift, transit, slide through the
opening of a covering piece, set-down), re-planned with fewer cut corners, then higher, until the
path checker passes it."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from demo_planner_ros.demonstration.synthesis.check import PathCheck, PathChecker
from demo_planner_ros.demonstration.synthesis.extents import (
    aabb,
    extent,
    object_points,
    segment_box_distance_2d,
    shape_points,
)
from demo_planner_ros.demonstration.synthesis.motion import Carry
from demo_planner_ros.demonstration.synthesis.params import SynthesisError, SynthParams
from demo_planner_ros.geometry import xyzquat_from_se3
from demo_planner_ros.scene.task import Task
from demo_planner_ros.scene.types import FurniturePiece

_Z = np.array([0.0, 0.0, 1.0])
_MAX_VIA = 16  # via points of a carry route, at most
MAX_LIFT = 1.5  # m; a route that must rise higher above its start / goal is refused


@dataclass
class CarryReport:
    object_id: str
    first_frame: int          # first frame with the grasp flag (truth)
    last_frame: int
    via_points: np.ndarray    # (m, 3) via points of the final route
    transit_height: float
    attempts: int
    check: PathCheck




class RoutePlanner:
    """Routes of a task's carries (geometry only; randomness comes from the caller's generator)."""

    def __init__(self, task: Task, params: SynthParams, checker: PathChecker):
        self.task, self.params, self.checker = task, params, checker
        self.points = {oid: object_points(t) for oid, t in checker.object_types.items()}
        self.piece_points = {p.name: [shape_points(s) for s in p.shapes] for p in checker.furniture}

    # --- covering pieces
    def covering(self, oid: str, pose: pin.SE3) -> FurniturePiece | None:
        """The furniture piece with a shape right above the object (shelf board, tunnel roof)."""
        world = self.points[oid] @ pose.rotation.T + pose.translation
        lo, hi = world.min(axis=0), world.max(axis=0)
        for piece, shapes in zip(self.checker.furniture, self.piece_points.values()):
            for pts in shapes:
                b_lo, b_hi = pts.min(axis=0), pts.max(axis=0)
                overlap_xy = np.all(b_lo[:2] < hi[:2] - 1e-3) and np.all(b_hi[:2] > lo[:2] + 1e-3)
                if overlap_xy and hi[2] - 1e-6 <= b_lo[2] < hi[2] + 1.0:
                    return piece
        return None

    def headroom(self, oid: str, pose: pin.SE3, piece: FurniturePiece) -> float:
        world = self.points[oid] @ pose.rotation.T + pose.translation
        lo, hi = world.min(axis=0), world.max(axis=0)
        above = [pts.min(axis=0)[2] for pts in self.piece_points[piece.name]
                 if np.all(pts.min(axis=0)[:2] < hi[:2]) and np.all(pts.max(axis=0)[:2] > lo[:2])
                 and pts.min(axis=0)[2] >= hi[2] - 1e-6]
        return float(min(above) - hi[2])

    def passage_direction(self, piece: FurniturePiece, inside: pin.SE3, outside: pin.SE3) -> np.ndarray:
        """Unit horizontal direction from outside to inside the piece (its opening)."""
        axis = piece.pose.rotation[:, 0].copy()
        axis[2] = 0.0
        axis /= np.linalg.norm(axis)
        if piece.kind == "shelf":
            return axis  # the opening faces the shelf's local -x: one goes in along +x
        if piece.kind == "tunnel":
            side = float(np.dot(inside.translation - outside.translation, axis))
            return axis if side >= 0 else -axis
        raise SynthesisError(f"don't know how to reach under furniture '{piece.name}' of kind {piece.kind}")

    def clear_point(self, oid: str, pose: pin.SE3, piece: FurniturePiece, into: np.ndarray,
                    height: float) -> np.ndarray:
        """Where the object, moved back against `into` at `height`, is clear of the piece by a margin."""
        world = self.points[oid] @ pose.rotation.T + pose.translation + height * _Z
        z_lo, z_hi = world[:, 2].min(), world[:, 2].max()
        front = min(float((pts @ into).min()) for pts in self.piece_points[piece.name]
                    if pts[:, 2].max() > z_lo and pts[:, 2].min() < z_hi)
        reach = float((world @ into).max())
        back = reach - front + self.params.entry_margin
        return pose.translation + height * _Z - max(back, 0.0) * into

    def obstacle_top(self, name: str, resting: Mapping[str, pin.SE3]) -> float:
        """Top (world z) of a PathChecker obstacle: `piece/shape` or a resting object id."""
        if name in resting:
            pose = resting[name]
            return float((self.points[name] @ pose.rotation.T + pose.translation)[:, 2].max())
        piece, shape = name.split("/", 1)
        for fp in self.checker.furniture:
            if fp.name == piece:
                return float(max(shape_points(s)[:, 2].max() for s in fp.shapes if s.name == shape))
        raise KeyError(name)

    # --- transit
    def needed_height(self, oid: str, a: np.ndarray, b: np.ndarray, rotations: list[np.ndarray],
                      resting: Mapping[str, pin.SE3], skip: set[str], support_level: float,
                      clearance: float) -> float:
        """Lowest object-origin height over the corridor from a to b (xy) that clears the obstacles."""
        pts = self.points[oid]
        radius = max(float(np.linalg.norm((pts @ r.T)[:, :2], axis=1).max()) for r in rotations)
        down = max(extent(pts, r, -_Z) for r in rotations)
        boxes = [aabb(piece.name, p) for piece, shapes in zip(self.checker.furniture,
                                                               self.piece_points.values())
                 if piece.name not in skip for p in shapes]
        boxes += [aabb(o, self.points[o] @ pose.rotation.T + pose.translation)
                  for o, pose in resting.items() if o != oid]
        need = -np.inf
        for box in boxes:
            if segment_box_distance_2d(a, b, box.lo, box.hi) > radius + self.params.entry_margin:
                continue
            top = float(box.hi[2])
            margin = self.params.support_margin if top <= support_level + 0.005 else clearance
            need = max(need, top + down + margin)
        return need

    def route(self, oid: str, start: pin.SE3, goal: pin.SE3, resting: Mapping[str, pin.SE3],
              approach: float, clearance: float, z_floor: float = -np.inf
              ) -> tuple[list[np.ndarray], int, int, float, set[int]]:
        """Via points, the indices of the transit's first and last via point, the transit height
        and the indices of the careful (slide / set-down) sub-movements."""
        p = self.params
        cover_s, cover_g = self.covering(oid, start), self.covering(oid, goal)

        def slide_height(pose: pin.SE3, piece: FurniturePiece) -> float:
            return min(p.slide_lift, p.slide_headroom_fraction * self.headroom(oid, pose, piece))

        head: list[np.ndarray] = [start.translation.copy()]
        tail: list[np.ndarray] = [goal.translation.copy()]
        h_s = slide_height(start, cover_s) if cover_s else None
        h_g = slide_height(goal, cover_g) if cover_g else None
        if cover_s is not None:
            out = -self.passage_direction(cover_s, start, goal)
            head += [start.translation + h_s * _Z, self.clear_point(oid, start, cover_s, -out, h_s)]
        if cover_g is not None:
            into = self.passage_direction(cover_g, goal, start)
            tail = [self.clear_point(oid, goal, cover_g, into, h_g), goal.translation + h_g * _Z] + tail
        # An open end lifts / sets down by the approach height, or at slide height next to a covered end.
        lift_s = approach if (cover_s is None and cover_g is None) else (h_g if cover_s is None else 0.0)
        lift_g = approach if (cover_s is None and cover_g is None) else (h_s if cover_g is None else 0.0)
        a, b = head[-1], tail[0]
        pts = self.points[oid]
        levels = [start.translation[2] - extent(pts, start.rotation, -_Z),
                  goal.translation[2] - extent(pts, goal.rotation, -_Z)]
        rotations = [start.rotation, goal.rotation,
                     pin.Quaternion(start.rotation).slerp(0.5, pin.Quaternion(goal.rotation)).toRotationMatrix()]
        skip = {c.name for c in (cover_s, cover_g) if c is not None}
        need = self.needed_height(oid, a, b, rotations, resting, skip, max(levels), clearance)
        z_t = max(need, a[2] + lift_s, b[2] + lift_g, z_floor)
        middle = [a, np.r_[a[:2], z_t], np.r_[b[:2], z_t], b]
        chain: list[np.ndarray] = []
        marks: dict[str, int] = {}
        careful: set[int] = set()
        for k, point in enumerate(head[:-1] + middle + tail[1:]):
            if not chain or np.linalg.norm(point - chain[-1]) > 1e-4:
                chain.append(point)
            index = len(chain) - 1
            if k == len(head):           # (a.xy, z_t): the transit starts here
                marks["from"] = index
            if k == len(head) + 1:       # (b.xy, z_t): and ends here
                marks["to"] = index
        n_head = len(head) - 1
        careful.update(range(min(n_head, len(chain) - 1)))              # slide out
        careful.update(range(marks["to"], len(chain) - 1))              # slide in / set down
        return chain, marks["from"], marks["to"], z_t, careful

    def carry(self, oid: str, start: pin.SE3, goal: pin.SE3, resting: Mapping[str, pin.SE3],
              rng: np.random.Generator) -> tuple[Carry, PathCheck, int, float]:
        """A collision-free carry: the route is re-planned with fewer cut corners, then higher."""
        p = self.params
        # All draws up front, so the number of attempts does not shift the generator.
        approach = float(rng.uniform(*p.approach_height))
        clearance = float(rng.uniform(*p.transit_clearance))
        jitter = rng.uniform(*p.duration_jitter, _MAX_VIA)
        overlap_draws = rng.uniform(*p.overlap, _MAX_VIA)
        z_floor, overlaps, attempt = -np.inf, None, 0
        while True:
            attempt += 1
            chain, i_from, i_to, z_t, careful = self.route(oid, start, goal, resting, approach, clearance,
                                                           z_floor)
            points = np.array(chain)
            m = len(points) - 1
            lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
            durations = (p.duration_base + p.duration_per_metre * lengths) * jitter[:m]
            durations[sorted(careful)] *= p.careful_factor
            if overlaps is None or len(overlaps) != m - 1:
                overlaps = overlap_draws[:m - 1].copy()
            # The object turns during the transit sub-movements (from the transit's first via point on).
            first = min(i_from, m - 1)
            last = max(first, min(i_to, m) - 1)
            carry = Carry(points, durations, overlaps, xyzquat_from_se3(start)[3:],
                           xyzquat_from_se3(goal)[3:], (first, last))
            times = np.linspace(0.0, carry.duration,
                                int(np.ceil(carry.duration * p.rate * p.check_oversample)) + 1)
            check = self.checker.check(oid, carry.evaluate(times), resting)
            if check.ok:
                return carry, check, attempt, z_t
            if attempt >= p.max_attempts:
                names = sorted({n for _, n in check.collisions})
                raise SynthesisError(
                    f"no collision-free carry of '{oid}' from {np.round(start.translation, 3).tolist()} to "
                    f"{np.round(goal.translation, 3).tolist()} after {attempt} attempts (hits {', '.join(names)})")
            cut = {j for k, _ in check.collisions for j in carry.junctions_at(float(times[k]))}
            if cut:
                overlaps = overlaps.copy()
                overlaps[sorted(cut)] = 0.0
            else:
                # The route itself is blocked: go over the highest obstacle it hit.
                tops = [self.obstacle_top(name, resting) for _, name in check.collisions]
                down = max(extent(self.points[oid], r, -_Z) for r in (start.rotation, goal.rotation))
                z_floor = max(z_t + p.raise_step, max(tops) + down + clearance)
                if z_floor > max(start.translation[2], goal.translation[2]) + MAX_LIFT:
                    raise SynthesisError(
                        f"the carry of '{oid}' is blocked by {', '.join(sorted({n for _, n in check.collisions}))}"
                        f" and going over it would need a lift above {MAX_LIFT} m")
