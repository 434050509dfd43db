"""Placements the robot chooses where the demonstration's cannot be done by it: a regrasp.

A pick keeps its handle from grasp to release. Where no handle of the object can do both (the robot
reaches the start only from one side of it and the goal only from the other), the pick is split in
two by a put-down placement the planner chooses (`regrasp`): the object is released there through a
handle that grasps it at the pick's start and grasped again through one that releases it at its
end. That is one more placement stage in the constraint graph, with two picks of the object around
it, as HPP's graph would have it. The placement is

- on a support (the one the object leaves first, then the others), by the benchmark's placement rule:
  the object on the same face as where it left, moved on the support and turned about its normal;
- collision-free with the objects resting in that stage;
- reachable, with the planner's approach and lift, through both handles it joins;
- among the `PlacementParams.pool` nearest such ones to where the object left (of
  `PlacementParams.candidates` drawn), the one whose weaker handle has the most free grasps.

Every such departure from the demonstration is reported (`Departure`). `PlacementParams.adapt`
false keeps the demonstration's sequence and placements exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from demo_planner_ros.geometry import pose_distance
from demo_planner_ros.planning.feasibility import FeasibilitySearch
from demo_planner_ros.scene.placement import find_supports
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import Placement


@dataclass(frozen=True)
class PlacementParams:
    """The `placements` section of `api.PlannerConfig`."""

    # False: the demonstration's sequence and placements exactly, as the ICRA 2023 planner has them.
    adapt: bool = True
    candidates: int = 300        # put-down poses drawn per regrasp, tried nearest first
    radius: float = 0.3          # m: how far from where the object left they are drawn
    starts: int = 8              # IK descents per handle and candidate (the feasibility search's)
    pool: int = 6                # usable candidates, nearest first, the put-down is chosen among
    # Share of the time limit after which a pick whose carry no tree has made yet is split too
    # (once a run; 0: never). gtamp_shelf_2 UR5 pose 0 and gtamp_tunnel_0 UR5 pose 2 time out with
    # a carry on one narrow IK branch: put down and grasped again, the second grasp is free to
    # take another.
    carry_share: float = 0.3


@dataclass(frozen=True)
class Departure:
    """A placement the demonstration does not have."""

    object_id: str
    stage: int
    support: str
    pose: pin.SE3
    distance_m: float            # from the demonstrated placement it replaces or sits beside
    angle_rad: float
    why: str

    def text(self) -> str:
        t = self.pose.translation
        return (f"regrasp of {self.object_id}: put down at stage {self.stage} on {self.support} at "
                f"({t[0]:.3f}, {t[1]:.3f}, {t[2]:.3f}), {self.distance_m * 100:.1f} cm and "
                f"{np.rad2deg(self.angle_rad):.0f} deg from its demonstrated placement: {self.why}")

    def to_json(self) -> dict:
        t = self.pose.translation
        return {"object": self.object_id, "stage": self.stage, "support": self.support,
                "xyz": [round(float(v), 4) for v in t],
                "quat_xyzw": [round(float(v), 6) for v in pin.Quaternion(self.pose.rotation).coeffs()],
                "distance_m": round(self.distance_m, 4), "angle_deg": round(float(np.rad2deg(self.angle_rad)), 1),
                "why": self.why}


def free_handles(search: FeasibilitySearch, stage: dict[str, Placement], object_id: str, starts: int) -> set[str]:
    """The handles through which the object can be grasped (or released) where `stage` has it,
    with the planner's approach and lift, among the objects resting there."""
    verdict = search.at(object_id, "", stage, starts, fits=0)
    return {h.handle for h in verdict.handles if h.free and h.approach is not False}


def regrasp(scene: Scene, stages: list[dict[str, Placement]], picks: list[str], search: FeasibilitySearch,
            rng: np.random.Generator, params: PlacementParams
            ) -> tuple[list[dict[str, Placement]], list[str], int, Departure] | None:
    """The first pick no single handle can do, split by a put-down placement: (stages, picks, the
    split pick's index, the departure), or None when every pick has a handle for both ends (or
    no placement was found: the search's own check then names the pick)."""
    for j, object_id in enumerate(picks):
        # Wider than a candidate's test: a handle missed here is a regrasp not tried (gtamp_shelf_2 UR5
        # pose 2 seed 7 found no release handle in 32 descents).
        at_grasp = free_handles(search, stages[j], object_id, params.starts * 8)
        at_release = free_handles(search, stages[j + 1], object_id, params.starts * 8)
        if not at_grasp or not at_release or at_grasp & at_release:
            continue
        return split_pick(scene, stages, picks, j, search, rng, params, at_grasp, at_release,
                          f"no handle both grasps it at its {_where(scene, stages, j, object_id)} and "
                          f"releases it at its {_where(scene, stages, j + 1, object_id)} "
                          f"(grasp: {', '.join(sorted(at_grasp))}; release: {', '.join(sorted(at_release))})")
    return None


def split_pick(scene: Scene, stages: list[dict[str, Placement]], picks: list[str], j: int,
               search: FeasibilitySearch, rng: np.random.Generator, params: PlacementParams,
               at_grasp: set[str] | None = None, at_release: set[str] | None = None, why: str = ""
               ) -> tuple[list[dict[str, Placement]], list[str], int, Departure] | None:
    """Pick j split by a put-down placement released through one of `at_grasp` (the handles that
    grasp it at the pick's start; all that do, if None) and grasped again through one of
    `at_release`: (stages, picks, j, the departure), or None when no candidate serves."""
    object_id = picks[j]
    if at_grasp is None:
        at_grasp = free_handles(search, stages[j], object_id, params.starts * 8)
    if at_release is None:
        at_release = free_handles(search, stages[j + 1], object_id, params.starts * 8)
    if not at_grasp or not at_release:
        return None
    chosen = _put_down(scene, stages[j], object_id, at_grasp, at_release, search, rng, params)
    if chosen is None:
        return None
    placement, first, second = chosen
    distance, angle = pose_distance(scene.object_pose(stages[j][object_id]), scene.object_pose(placement))
    departure = Departure(object_id, j + 1, placement.support, placement.pose, distance, angle,
                          f"{why}; released through {first}, grasped again through {second}")
    middle = dict(stages[j])
    middle[object_id] = placement
    return stages[:j + 1] + [middle] + stages[j + 1:], picks[:j] + [object_id, object_id] + picks[j + 1:], j, departure


def _where(scene: Scene, stages: list[dict[str, Placement]], stage: int, object_id: str) -> str:
    ends = scene.task.object(object_id).placements
    placement = stages[stage][object_id]
    if placement == ends[0]:
        return f"start placement (stage {stage})"
    if placement == ends[-1]:
        return f"goal placement (stage {stage})"
    return f"intermediate placement (stage {stage})"


def _put_down(scene: Scene, stage: dict[str, Placement], object_id: str, release_handles: set[str],
              grasp_handles: set[str], search: FeasibilitySearch, rng: np.random.Generator,
              params: PlacementParams) -> tuple[Placement, str, str] | None:
    """The nearest candidate on the object's support where one of `release_handles` releases it and
    one of `grasp_handles` grasps it: (placement, release handle, grasp handle)."""
    left = stage[object_id]
    pose = scene.object_pose(left)
    obj = scene.object_types[object_id]
    surfaces = scene.support_surfaces()
    candidates = []
    for _ in range(params.candidates):
        radius = params.radius * np.sqrt(rng.random())
        heading, yaw = rng.uniform(-np.pi, np.pi, size=2)
        offset = radius * np.array([np.cos(heading), np.sin(heading), 0.0])
        candidate = pin.SE3(pin.exp3(np.array([0.0, 0.0, yaw])) @ pose.rotation, pose.translation + offset)
        # Nearest first: a centimetre weighs like a tenth of a radian of turn.
        candidates.append((radius + 0.1 * abs(yaw), candidate))
    candidates.sort(key=lambda c: c[0])
    usable = []
    for _, candidate in candidates:
        # The same face on the same support plane: placed by the benchmark's rule where all its
        # vertices stay over the support's polygon.
        match = next((m for m in find_supports(obj, candidate, {left.support: surfaces.get(left.support, [])})
                      if m.placed), None)
        if match is None:
            continue
        placement = Placement(left.support, candidate)
        placements = dict(stage)
        placements[object_id] = placement
        if not scene.checker_for(placements).state_feasible:
            continue        # the object would stand in the furniture or in another object
        release = _best(search.at(object_id, "", placements, params.starts, fits=0, handles=release_handles,
                                  count_all=True))
        grasp = _best(search.at(object_id, "", placements, params.starts, fits=0, handles=grasp_handles,
                                count_all=True)) if release is not None else None
        if release is None or grasp is None:
            continue
        usable.append((min(release.free_contacts, grasp.free_contacts), placement, release.handle, grasp.handle))
        if len(usable) == params.pool:
            break
    if not usable:
        return None
    # The most free grasps of the weaker handle among the nearest usable ones (nearest on a tie): on
    # gtamp_shelf_2 UR5 pose 2 the nearest usable put-down left the search 3 of 6 seeds at 60 s.
    _, placement, first, second = max(usable, key=lambda u: u[0])
    return placement, first, second


def _best(verdict):
    """The handle of the verdict with the most free contacts that has the planner's approach, or None."""
    ready = [h for h in verdict.handles if h.free and h.approach is not False]
    return max(ready, key=lambda h: h.free_contacts) if ready else None
