"""The demonstration's constraint graph: placement states, grasp states and the transitions between.

The demonstration fixes the order of picks, so the graph is a chain:
P_0 -> G_(0,h) -> P_1 -> G_(1,h) -> ... -> P_M, one grasp state per usable handle of the object
picked at step j. The names follow HPP's manipulation graph (state, transition, grasp, placement).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from demo_planner_ros.geometry import se3_identity_error
from demo_planner_ros.scene.collision import StateValidityChecker
from demo_planner_ros.scene.scene import Grasp, Scene

# A placement this close to the task's first or last one of its object is that start or goal: the
# benchmark's SE3 precision (facts sheet 7.4, rule 2; `ValidationParams.se3_precision`).
END_PRECISION = 1e-3


@dataclass(frozen=True)
class StateLabel:
    """How a path names a state, without the graph: placement stage `step`, or the grasp state of
    pick `step` holding `object_id` by `handle`. Its text, `placement_<step>` or
    `grasp_<step>:<object_id>/<handle>`, is the saved path's "state"; `parse` reads it back."""

    step: int
    object_id: str | None = None
    handle: str | None = None

    def __post_init__(self) -> None:
        if (self.object_id is None) != (self.handle is None):
            raise ValueError(f"state label of step {self.step}: a grasp names both object and handle")

    @property
    def is_grasp(self) -> bool:
        return self.object_id is not None

    def __str__(self) -> str:
        if self.object_id is None:
            return f"placement_{self.step}"
        return f"grasp_{self.step}:{self.object_id}/{self.handle}"

    @classmethod
    def parse(cls, text: str) -> StateLabel:
        """The label of `str(label)`; ValueError naming the expected forms otherwise."""
        match = _LABEL.fullmatch(text) if isinstance(text, str) else None
        if match is None:
            raise ValueError(f"state label {text!r} is neither placement_<step> nor grasp_<step>:<object>/<handle>")
        placement, grasp, object_id, handle = match.groups()
        return cls(int(placement if placement is not None else grasp), object_id, handle)


# The object id ends at the first '/', the handle name takes the rest.
_LABEL = re.compile(r"placement_(\d+)|grasp_(\d+):([^/]+)/(.+)")


@dataclass(frozen=True)
class State:
    """A node of the constraint graph. `step` is the placement stage index for placements, and the
    pick index j for grasps (the object picked from stage j and released into stage j + 1)."""

    index: int
    step: int
    grasp: Grasp | None = None

    @property
    def is_grasp(self) -> bool:
        return self.grasp is not None

    @property
    def label(self) -> StateLabel:
        if self.grasp is None:
            return StateLabel(self.step)
        return StateLabel(self.step, self.grasp.object_id, self.grasp.handle.name)


@dataclass(frozen=True)
class Transition:
    """grasp: placement `step` -> grasp state; release: grasp state -> placement `step + 1`."""

    kind: str
    step: int
    placement: State
    grasp: State


class ConstraintGraph:
    """States and transitions of one task, with the validity checker of each state."""

    def __init__(self, scene: Scene, picks: list[str] | None = None):
        """picks: the object moved by each pick (from the demonstration); derived from the stages
        when not given."""
        self.scene = scene
        self.num_picks = len(scene.stages) - 1
        if picks is not None and len(picks) != self.num_picks:
            raise ValueError(f"{len(picks)} picks given for {self.num_picks} stage changes")
        self._picks = list(picks) if picks is not None else None
        self.placements: list[State] = []
        self.grasps: list[list[State]] = []
        self.states: list[State] = []
        for step in range(len(scene.stages)):
            self.placements.append(self._add(step, None))
        for j in range(self.num_picks):
            object_id = self.picked_object(j)
            self.grasps.append([self._add(j, Grasp(object_id, h)) for h in scene.handles(object_id)])
        self.transitions: list[Transition] = []
        for j in range(self.num_picks):
            for g in self.grasps[j]:
                self.transitions.append(Transition("grasp", j, self.placements[j], g))
                self.transitions.append(Transition("release", j, self.placements[j + 1], g))

    def _add(self, step: int, grasp: Grasp | None) -> State:
        state = State(len(self.states), step, grasp)
        self.states.append(state)
        return state

    def picked_object(self, j: int) -> str:
        """The object moved between stage j and stage j + 1."""
        if self._picks is not None:
            return self._picks[j]
        before, after = self.scene.stages[j], self.scene.stages[j + 1]
        moved = [oid for oid in self.scene.object_ids if before[oid] != after[oid]]
        if len(moved) != 1:
            # Same placement twice (no motion) would make the pick ambiguous; use the task order.
            return self.scene.task.sequence[j] if j < len(self.scene.task.sequence) else moved[0]
        return moved[0]

    def placement_name(self, stage: int, object_id: str) -> str:
        """What stage `stage`'s placement of `object_id` is to that object: its start placement,
        its goal placement (the task's first and last, within END_PRECISION) or an intermediate
        one. A stage of the chain holds every object, so stage 1 of a three-pick task is the
        second object's start, not an intermediate placement of it."""
        placement = self.scene.stages[stage][object_id]
        ends = self.scene.task.object(object_id).placements
        for word, end in (("start", ends[0]), ("goal", ends[-1])):
            if end.support == placement.support and se3_identity_error(end.pose, placement.pose) <= END_PRECISION:
                return f"{word} placement (stage {stage})"
        return f"intermediate placement (stage {stage})"

    @property
    def start_state(self) -> State:
        return self.placements[0]

    @property
    def goal_state(self) -> State:
        return self.placements[-1]

    def checker(self, state: State) -> StateValidityChecker:
        """Placement state: stage `step`; grasp state: objects as in stage `step`, one held."""
        return self.scene.checker(state.step, state.grasp)

    def object_poses(self, state: State, q: np.ndarray) -> dict:
        return self.scene.object_poses(state.step, q, state.grasp)
