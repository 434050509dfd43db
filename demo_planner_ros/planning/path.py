"""A planned manipulation path: shortening, densifying, steps, and the JSON form a checker reads.

The planner's path is a list of `Waypoint`s. Consecutive waypoints in one state are joined by straight
joint-space segments; two consecutive waypoints in different states have the same q (a transition is
a zero-length edge). Locked waypoints belong to approach / lift motions and are kept by the shortcut.
`ManipulationPath` is the answer built once the path is final: a `PathPoint` per waypoint (q, object
poses, state label) and the `Step`s over them. JSON is only its file form (`to_json` / `from_json`,
`save` / `load`), the same keys as ever, so that every saved path stays readable.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np

from demo_planner_ros.cancellation import checkpoint
from demo_planner_ros.geometry import pose_to_dict, xyzquat_from_se3
from demo_planner_ros.input_files import MAX_BAG_BYTES, read_regular_file
from demo_planner_ros.planning.graph import ConstraintGraph, StateLabel
from demo_planner_ros.scene.joint_space import BOUNDED, JointSpace
from demo_planner_ros.scene.task import TASKS_DIR


@dataclass(frozen=True, eq=False)
class Waypoint:
    q: np.ndarray
    state: int              # index into the constraint graph's states
    locked: bool = False    # part of a transition's approach or lift: the shortcut keeps it
    # Which transition (grasp or release edge of the search) the motion ending here belongs to; -1 for
    # a free motion. Two transitions' locked ends may be joined by a free one: that is a transit.
    transition: int = -1


def path_length(configurations: list[np.ndarray] | np.ndarray, space: JointSpace = BOUNDED) -> float:
    """Sum of joint-space Euclidean distances between consecutive configurations (thesis metric),
    measured in the robot's `space` (continuous joints wrap)."""
    return space.path_length(configurations)


def validated_samples(q0: np.ndarray, q1: np.ndarray, waypoint_step: float, resolution: float,
                      space: JointSpace = BOUNDED) -> np.ndarray:
    """The configurations `validate` checks on the segment q0 -> q1 once it is densified at
    `waypoint_step`: planning checks exactly these, so a returned path passes `validate`."""
    dense = space.interpolate(q0, q1, waypoint_step)
    return np.concatenate([space.interpolate(a, b, resolution) for a, b in zip(dense, dense[1:])] or [dense])


@dataclass(frozen=True)
class ShortcutParams:
    attempts: int = 150       # random shortcut tries on a solved path


def shortcut(waypoints: list[Waypoint], graph: ConstraintGraph, rng: np.random.Generator,
             attempts: int, segment_valid) -> list[Waypoint]:
    """Random shortcuts inside each state: join two waypoints of one state by a straight segment when
    `segment_valid(q0, q1, state)` and no locked waypoint lies between them."""
    path = list(waypoints)
    for _ in range(attempts):
        checkpoint()
        if len(path) < 3:
            break
        i, j = sorted(rng.choice(len(path), size=2, replace=False))
        if j - i < 2:
            continue
        state = path[i].state
        if any(path[k].state != state for k in range(i, j + 1)):
            continue
        if any(path[k].locked for k in range(i + 1, j)):
            continue
        if segment_valid(path[i].q, path[j].q, state):
            path = path[:i + 1] + path[j:]
    return _drop_duplicates(path)


def _drop_duplicates(path: list[Waypoint]) -> list[Waypoint]:
    out = [path[0]]
    for w in path[1:]:
        last = out[-1]
        if w.state == last.state and np.allclose(w.q, last.q, atol=1e-12):
            out[-1] = Waypoint(last.q, last.state, last.locked or w.locked, last.transition)
            continue
        out.append(w)
    return out


def densify(waypoints: list[Waypoint], max_step: float, space: JointSpace = BOUNDED) -> list[Waypoint]:
    """Insert configurations so that consecutive ones differ by at most max_step per joint."""
    out = [waypoints[0]]
    for prev, cur in zip(waypoints, waypoints[1:]):
        if cur.state == prev.state:
            for q in space.interpolate(prev.q, cur.q, max_step, include_start=False)[:-1]:
                out.append(Waypoint(q, cur.state, prev.locked and cur.locked, cur.transition))
        out.append(cur)
    return out


StepAction = Literal["transit", "approach", "grasp", "transfer", "release", "retreat"]
STEP_ACTIONS: tuple[str, ...] = get_args(StepAction)


@dataclass(frozen=True)
class Step:
    """A manipulation step over indices first..last (inclusive): of the path's waypoints, or of the
    trajectory's points (`TimedTrajectory.steps`). No object and handle ("") for a transit."""

    action: StepAction
    object_id: str
    handle: str
    first: int
    last: int

    def to_json(self) -> dict[str, Any]:
        return {"action": self.action, "object_id": self.object_id, "handle": self.handle,
                "first_point": self.first, "last_point": self.last}

    @classmethod
    def from_json(cls, data: Any, where: str = "step") -> Step:
        """ValueError naming `where` and what is wrong."""
        keys = ("action", "object_id", "handle", "first_point", "last_point")
        if not isinstance(data, dict) or not set(keys) <= set(data):
            raise ValueError(f"{where}: needs the keys {', '.join(keys)}")
        if data["action"] not in STEP_ACTIONS:
            raise ValueError(f"{where}: action {data['action']!r} is none of {', '.join(STEP_ACTIONS)}")
        first, last = data["first_point"], data["last_point"]
        if not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in (first, last)):
            raise ValueError(f"{where}: first_point and last_point must be indices >= 0")
        if not all(isinstance(data[k], str) for k in ("object_id", "handle")):
            raise ValueError(f"{where}: object_id and handle must be text")
        return cls(data["action"], data["object_id"], data["handle"], first, last)


def append_step(steps: list[Step], action: StepAction, object_id: str, handle: str, first: int, last: int) -> None:
    """Add a step over first..last, or extend the last step when it has the same action and object."""
    if steps and steps[-1].action == action and steps[-1].object_id == object_id:
        steps[-1] = replace(steps[-1], last=last)
    else:
        steps.append(Step(action, object_id, handle, first, last))


def manipulation_steps(waypoints: list[Waypoint], graph: ConstraintGraph) -> list[Step]:
    """transit / approach / grasp / transfer / release / retreat ranges along the waypoints."""
    steps: list[Step] = []
    emit = partial(append_step, steps)

    n = len(waypoints)
    for k in range(n - 1):
        s0, s1 = waypoints[k].state, waypoints[k + 1].state
        a, b = graph.states[s0], graph.states[s1]
        if a.index != b.index:
            held = (b if b.is_grasp else a).grasp
            emit("grasp" if b.is_grasp else "release", held.object_id, held.handle.name, k, k + 1)
        elif a.is_grasp:
            emit("transfer", a.grasp.object_id, a.grasp.handle.name, k, k + 1)
        elif waypoints[k + 1].transition >= 0:
            # A transition's own motion in a placement state: the approach of the grasp it leads to, or
            # the retreat from the release it comes from.
            held = _transition_grasp(waypoints, graph, k + 1)
            action = "approach" if held is not None and held[0] else "retreat"
            emit(action, *(held[1] if held is not None else ("", "")), k, k + 1)
        else:
            emit("transit", "", "", k, k + 1)
    return steps


def _transition_grasp(waypoints: list[Waypoint], graph: ConstraintGraph, k: int) -> tuple[bool, tuple[str, str]] | None:
    """(True, grasp) when the transition of waypoint k grasps after it, (False, grasp) when it released
    that grasp before it; None when it holds no grasp state (a path cut inside a transition)."""
    transition = waypoints[k].transition
    for forward, indices in ((True, range(k, len(waypoints))), (False, range(k, -1, -1))):
        for j in indices:
            if waypoints[j].transition != transition:
                break
            state = graph.states[waypoints[j].state]
            if state.is_grasp:
                return forward, (state.grasp.object_id, state.grasp.handle.name)
    return None


def task_reference(task) -> str:
    """How a saved path names its task: the bundled name, else the task file's path."""
    if task.source is None or task.source.resolve() == (TASKS_DIR / f"{task.name}.yaml").resolve():
        return task.name
    return str(task.source)


@dataclass(frozen=True, eq=False)
class PathPoint:
    """One waypoint of a `ManipulationPath`: the robot's q, every object's pose (x y z qx qy qz qw,
    in the path's `object_ids` order) and the state it is in. The arrays are read-only copies. Its
    shapes are checked against the robot and the task where those are known (`validate_path`)."""

    q: np.ndarray
    objects: np.ndarray
    state: StateLabel

    def __post_init__(self) -> None:
        for name in ("q", "objects"):
            values = np.array(getattr(self, name), dtype=float)
            values.flags.writeable = False
            object.__setattr__(self, name, values)

    @property
    def held(self) -> str | None:
        """The object in the gripper (None in a placement state)."""
        return self.state.object_id

    def to_json(self) -> dict[str, Any]:
        return {"q": [float(v) for v in self.q], "objects": self.objects.tolist(), "state": str(self.state),
                "held": self.held}

    @classmethod
    def from_json(cls, data: Any, where: str = "waypoint") -> PathPoint:
        """ValueError naming `where` and what is wrong. Non-finite numbers are kept: `validate_path`
        reports them as the path's problem."""
        if not isinstance(data, dict) or not {"q", "objects", "state", "held"} <= set(data):
            raise ValueError(f"{where}: needs the keys q, objects, state, held")
        try:
            state = StateLabel.parse(data["state"])
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        if data["held"] != state.object_id:
            raise ValueError(f"{where}: held {data['held']!r} disagrees with state {data['state']!r}")
        try:
            return cls(data["q"], data["objects"], state)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: q and objects must be numbers") from None


@dataclass
class ManipulationPath:
    """The planner's full answer: robot joints + object poses + state per waypoint, and steps."""

    task: str
    robot: str
    robot_pose_id: int
    robot_base_pose: dict
    joint_names: list[str]
    object_ids: list[str]
    waypoints: list[PathPoint] = field(default_factory=list)
    steps: list[Step] = field(default_factory=list)

    @classmethod
    def build(cls, graph: ConstraintGraph, waypoints: list[Waypoint], steps: list[Step]) -> ManipulationPath:
        scene = graph.scene
        model = scene.robot.model
        joint_names = [model.names[j] for j in range(1, model.njoints)]
        out = cls(task=task_reference(scene.task), robot=scene.robot.spec.name, robot_pose_id=scene.robot_pose_id,
                  robot_base_pose=pose_to_dict(scene.robot.base_pose), joint_names=joint_names,
                  object_ids=list(scene.object_ids), steps=list(steps))
        for w in waypoints:
            state = graph.states[w.state]
            poses = graph.object_poses(state, w.q)
            out.waypoints.append(PathPoint(w.q, [xyzquat_from_se3(poses[o]) for o in scene.object_ids], state.label))
        return out

    def to_json(self) -> dict:
        return {"task": self.task, "robot": self.robot, "robot_pose_id": self.robot_pose_id,
                "robot_base_pose": self.robot_base_pose, "joint_names": self.joint_names,
                "object_ids": self.object_ids, "waypoints": [w.to_json() for w in self.waypoints],
                "steps": [st.to_json() for st in self.steps]}

    @classmethod
    def from_json(cls, data: Any, source: str = "path") -> ManipulationPath:
        """The path of `to_json`'s dictionary; ValueError naming `source` and what is wrong."""
        keys = ("task", "robot", "robot_pose_id", "robot_base_pose", "joint_names", "object_ids", "waypoints",
                "steps")
        if not isinstance(data, dict):
            raise ValueError(f"{source}: a path file holds one JSON object")
        missing = [k for k in keys if k not in data]
        if missing:
            raise ValueError(f"{source}: missing keys {', '.join(missing)}")
        if not isinstance(data["waypoints"], list) or not isinstance(data["steps"], list):
            raise ValueError(f"{source}: waypoints and steps must be lists")
        waypoints = [PathPoint.from_json(w, f"{source}: waypoint {k}") for k, w in enumerate(data["waypoints"])]
        steps = [Step.from_json(st, f"{source}: step {k}") for k, st in enumerate(data["steps"])]
        return cls(**{k: data[k] for k in keys[:6]}, waypoints=waypoints, steps=steps)

    def save(self, path: str | Path) -> None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(self.to_json()))

    @classmethod
    def load(cls, path: str | Path) -> ManipulationPath:
        try:
            data = json.loads(read_regular_file("path_file", path, MAX_BAG_BYTES).decode("utf-8"))
        except UnicodeDecodeError as exc:
            raise ValueError(f"path_file: {path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not a JSON path file: {exc}") from None
        return cls.from_json(data, str(path))

    def configurations(self) -> np.ndarray:
        return np.array([w.q for w in self.waypoints], dtype=float)
