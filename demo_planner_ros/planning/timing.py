"""Time parameterization: a jerk-limited, rest-to-rest motion along each straight path segment.

Ruckig with phase synchronization keeps every joint on the straight joint-space segment the planner
validated, so timing never leaves the collision-checked path. A continuous joint's positions are
unwrapped along the path (`JointSpace.unwrap`): they run on continuously past +-pi instead of
swinging 2 pi back, as the path's wrapped segments do. The fingers are a separate motion at
grasp and release (closing onto the object's width, opening to the full stroke).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory

from demo_planner_ros.planning.graph import State
from demo_planner_ros.planning.path import Step, Waypoint
from demo_planner_ros.scene.objects import grasp_width
from demo_planner_ros.scene.scene import Scene


@dataclass
class TimedPoint:
    time: float
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray


@dataclass
class TimedTrajectory:
    joint_names: list[str]
    points: list[TimedPoint]
    steps: list[Step]            # first/last index into points

    @property
    def duration(self) -> float:
        return self.points[-1].time if self.points else 0.0


@dataclass(frozen=True)
class TimingParams:
    sample_period: float = 0.05      # s between trajectory points
    jerk_factor: float = 10.0        # max jerk = factor x max acceleration (per joint)
    finger_motion_time: float = 0.5  # s to close or open the fingers
    velocity_scale: float = 1.0


def _segment(q0: np.ndarray, q1: np.ndarray, vmax: np.ndarray, amax: np.ndarray, jmax: np.ndarray) -> Trajectory:
    dofs = len(q0)
    inp = InputParameter(dofs)
    inp.current_position = q0.tolist()
    inp.target_position = q1.tolist()
    inp.current_velocity = [0.0] * dofs
    inp.target_velocity = [0.0] * dofs
    inp.max_velocity = vmax.tolist()
    inp.max_acceleration = amax.tolist()
    inp.max_jerk = jmax.tolist()
    inp.synchronization = Synchronization.Phase
    trajectory = Trajectory(dofs)
    result = Ruckig(dofs).calculate(inp, trajectory)
    if result not in (Result.Working, Result.Finished):
        raise RuntimeError(f"time parameterization failed ({result})")
    return trajectory


class PathStates(Protocol):
    """What timing reads of the states a path's waypoints index: the scene (robot, objects) and the
    states (which object and handle is held). A `ConstraintGraph` is one; the HPP baseline, whose
    path is not in one of our graphs, has its own (`baselines.hpp.HppPathStates`)."""

    @property
    def scene(self) -> Scene: ...

    @property
    def states(self) -> Sequence[State]: ...


def time_parameterize(graph: PathStates, waypoints: list[Waypoint], steps: list[Step],
                      params: TimingParams | None = None) -> TimedTrajectory:
    """Timed joint trajectory (arm + fingers) of a shortened waypoint path and its steps.

    Steps are re-indexed from waypoint indices to trajectory point indices."""
    p = params or TimingParams()
    scene = graph.scene
    robot = scene.robot
    model = robot.model
    fingers = list(robot.finger_q_indices)
    vmax = np.maximum(robot.velocity_limits * p.velocity_scale, 1e-3)
    amax = np.maximum(np.asarray(robot.spec.acceleration_limits, dtype=float), 1e-3)
    jmax = amax * p.jerk_factor

    def finger_values(waypoint: Waypoint) -> np.ndarray:
        """Holding: the grasp width. Otherwise the path's own values, so that the trajectory starts
        and ends where the path does (a task may start with the fingers closed)."""
        state = graph.states[waypoint.state]
        if not state.is_grasp:
            return waypoint.q[fingers]
        width = grasp_width(scene.object_types[state.grasp.object_id], state.grasp.handle)
        lo, hi = robot.spec.finger_range
        return np.full(len(fingers), float(np.clip(width / 2.0, lo, hi)))

    points: list[TimedPoint] = []
    point_of_waypoint: list[int] = []
    t = 0.0
    zeros = np.zeros(model.nq)

    def add(time: float, q: np.ndarray, v: np.ndarray = zeros, a: np.ndarray = zeros) -> None:
        points.append(TimedPoint(time, np.array(q, dtype=float), np.array(v, dtype=float), np.array(a, dtype=float)))

    qs = robot.space.unwrap(np.array([w.q for w in waypoints]))
    q = qs[0].copy()
    q[fingers] = finger_values(waypoints[0])
    add(t, q)
    point_of_waypoint.append(0)
    for k, (prev, cur) in enumerate(zip(waypoints, waypoints[1:])):
        q0 = qs[k].copy()
        q1 = qs[k + 1].copy()
        f0, f1 = finger_values(prev), finger_values(cur)
        if prev.state != cur.state:
            # Grasp or release: the arm stands still while the fingers move.
            steps_n = max(2, int(np.ceil(p.finger_motion_time / p.sample_period)))
            for k in range(1, steps_n + 1):
                s = k / steps_n
                qf = q1.copy()
                qf[fingers] = f0 + (f1 - f0) * (3 * s ** 2 - 2 * s ** 3)
                add(t + s * p.finger_motion_time, qf)
            t += p.finger_motion_time
        elif not np.allclose(q0, q1):
            q0[fingers] = f0
            q1[fingers] = f1
            traj = _segment(q0, q1, vmax, amax, jmax)
            n = max(1, int(np.ceil(traj.duration / p.sample_period)))
            for k in range(1, n + 1):
                tk = traj.duration * k / n
                pos, vel, acc = traj.at_time(tk)
                add(t + tk, np.array(pos), np.array(vel), np.array(acc))
            t += traj.duration
        point_of_waypoint.append(len(points) - 1)

    timed_steps = [Step(s.action, s.object_id, s.handle, point_of_waypoint[s.first], point_of_waypoint[s.last])
                   for s in steps]
    joint_names = [model.names[j] for j in range(1, model.njoints)]
    return TimedTrajectory(joint_names, points, timed_steps)
