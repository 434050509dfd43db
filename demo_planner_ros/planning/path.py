"""A planned manipulation path: shortening, densifying, steps, and the JSON form a checker reads.

The planner's path is a list of `Waypoint`s. Consecutive waypoints in one state are joined by straight
joint-space segments; two consecutive waypoints in different states have the same q (a transition is
a zero-length edge). Locked waypoints belong to approach / lift motions and are kept by the shortcut.
`ManipulationPath` is the JSON form (state labels, object poses), built once the path is final.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from demo_planner_ros.geometry import pose_to_dict, xyzquat_from_se3
from demo_planner_ros.planning.graph import ConstraintGraph
from demo_planner_ros.scene.collision import interpolate
from demo_planner_ros.scene.task import TASKS_DIR


@dataclass(frozen=True, eq=False)
class Waypoint:
    q: np.ndarray
    state: int              # index into the constraint graph's states
    locked: bool = False    # part of a transition's approach or lift: the shortcut keeps it


def path_length(configurations: list[np.ndarray] | np.ndarray) -> float:
    """Sum of joint-space Euclidean distances between consecutive configurations (thesis metric)."""
    q = np.asarray(configurations, dtype=float)
    if len(q) < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(q, axis=0), axis=1)))


def validated_samples(q0: np.ndarray, q1: np.ndarray, waypoint_step: float, resolution: float) -> np.ndarray:
    """The configurations `validate` checks on the segment q0 -> q1 once it is densified at
    `waypoint_step`: planning checks exactly these, so a returned path passes `validate`."""
    dense = interpolate(q0, q1, waypoint_step)
    return np.concatenate([interpolate(a, b, resolution) for a, b in zip(dense, dense[1:])] or [dense])


@dataclass(frozen=True)
class ShortcutParams:
    attempts: int = 150       # random shortcut tries on a solved path


def shortcut(waypoints: list[Waypoint], graph: ConstraintGraph, rng: np.random.Generator,
             attempts: int, segment_valid) -> list[Waypoint]:
    """Random shortcuts inside each state: join two waypoints of one state by a straight segment when
    `segment_valid(q0, q1, state)` and no locked waypoint lies between them."""
    path = list(waypoints)
    for _ in range(attempts):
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
            out[-1] = Waypoint(last.q, last.state, last.locked or w.locked)
            continue
        out.append(w)
    return out


def densify(waypoints: list[Waypoint], max_step: float) -> list[Waypoint]:
    """Insert configurations so that consecutive ones differ by at most max_step per joint."""
    out = [waypoints[0]]
    for prev, cur in zip(waypoints, waypoints[1:]):
        if cur.state == prev.state:
            for q in interpolate(prev.q, cur.q, max_step, include_start=False)[:-1]:
                out.append(Waypoint(q, cur.state, prev.locked and cur.locked))
        out.append(cur)
    return out


@dataclass
class Step:
    """A manipulation step over waypoint indices first..last (inclusive)."""

    action: str
    object_id: str
    handle: str
    first: int
    last: int


def manipulation_steps(waypoints: list[Waypoint], graph: ConstraintGraph) -> list[Step]:
    """transit / approach / grasp / transfer / release / retreat ranges along the waypoints."""
    steps: list[Step] = []

    def emit(action: str, object_id: str, handle: str, first: int, last: int) -> None:
        if steps and steps[-1].action == action and steps[-1].object_id == object_id:
            steps[-1].last = last
        else:
            steps.append(Step(action, object_id, handle, first, last))

    n = len(waypoints)
    for k in range(n - 1):
        s0, s1 = waypoints[k].state, waypoints[k + 1].state
        lock0, lock1 = waypoints[k].locked, waypoints[k + 1].locked
        a, b = graph.states[s0], graph.states[s1]
        if a.index != b.index:
            held = (b if b.is_grasp else a).grasp
            emit("grasp" if b.is_grasp else "release", held.object_id, held.handle.name, k, k + 1)
        elif a.is_grasp:
            emit("transfer", a.grasp.object_id, a.grasp.handle.name, k, k + 1)
        elif lock0 and lock1:
            # Locked placement-state motion touches a grasp: approach before it, retreat after it.
            nxt = next((graph.states[w.state] for w in waypoints[k + 1:] if w.state != s0), None)
            prv = next((graph.states[w.state] for w in reversed(waypoints[:k + 1]) if w.state != s0), None)
            if steps and steps[-1].action == "release":
                emit("retreat", steps[-1].object_id, steps[-1].handle, k, k + 1)
            elif steps and steps[-1].action == "retreat":
                emit("retreat", steps[-1].object_id, steps[-1].handle, k, k + 1)
            elif nxt is not None and nxt.is_grasp:
                emit("approach", nxt.grasp.object_id, nxt.grasp.handle.name, k, k + 1)
            elif prv is not None and prv.is_grasp:
                emit("retreat", prv.grasp.object_id, prv.grasp.handle.name, k, k + 1)
            else:
                emit("transit", "", "", k, k + 1)
        else:
            emit("transit", "", "", k, k + 1)
    return steps


def task_reference(task) -> str:
    """How a saved path names its task: the bundled name, else the task file's path."""
    if task.source is None or task.source.resolve() == (TASKS_DIR / f"{task.name}.yaml").resolve():
        return task.name
    return str(task.source)


@dataclass
class ManipulationPath:
    """The planner's full answer: robot joints + object poses + state per waypoint, and steps."""

    task: str
    robot: str
    robot_pose_id: int
    robot_base_pose: dict
    joint_names: list[str]
    object_ids: list[str]
    waypoints: list[dict] = field(default_factory=list)
    steps: list[dict] = field(default_factory=list)

    @classmethod
    def build(cls, graph: ConstraintGraph, waypoints: list[Waypoint], steps: list[Step]) -> ManipulationPath:
        scene = graph.scene
        model = scene.robot.model
        joint_names = [model.names[j] for j in range(1, model.njoints)]
        out = cls(task=task_reference(scene.task), robot=scene.robot.spec.name, robot_pose_id=scene.robot_pose_id,
                  robot_base_pose=pose_to_dict(scene.robot.base_pose), joint_names=joint_names,
                  object_ids=list(scene.object_ids))
        for w in waypoints:
            state = graph.states[w.state]
            poses = graph.object_poses(state, w.q)
            out.waypoints.append({
                "q": [float(v) for v in w.q],
                "objects": [[float(v) for v in xyzquat_from_se3(poses[o])] for o in scene.object_ids],
                "state": state.label,
                "held": state.grasp.object_id if state.grasp else None,
            })
        out.steps = [{"action": st.action, "object_id": st.object_id, "handle": st.handle,
                      "first_point": st.first, "last_point": st.last} for st in steps]
        return out

    def to_json(self) -> dict:
        return {"task": self.task, "robot": self.robot, "robot_pose_id": self.robot_pose_id,
                "robot_base_pose": self.robot_base_pose, "joint_names": self.joint_names,
                "object_ids": self.object_ids, "waypoints": self.waypoints, "steps": self.steps}

    def save(self, path: str | Path) -> None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(self.to_json()))

    @classmethod
    def load(cls, path: str | Path) -> ManipulationPath:
        try:
            data = json.loads(Path(path).read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not a JSON path file: {exc}") from None
        missing = [k for k in ("task", "robot", "robot_pose_id", "robot_base_pose", "joint_names",
                               "object_ids", "waypoints", "steps") if k not in data]
        if missing:
            raise ValueError(f"{path}: missing keys {', '.join(missing)}")
        return cls(**{k: data[k] for k in ("task", "robot", "robot_pose_id", "robot_base_pose", "joint_names",
                                           "object_ids", "waypoints", "steps")})

    def configurations(self) -> np.ndarray:
        return np.array([w["q"] for w in self.waypoints], dtype=float)
