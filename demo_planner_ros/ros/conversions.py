"""Message <-> core conversions of the ROS layer; nothing here plans or talks to the graph.

DemoFrame <-> DemoFrameData (with the checks the topic buffer applies), PlanOutcome -> PlanResult /
JointTrajectory, and plain dict/YAML <-> generated messages (what `ros2 service call` does with its
YAML argument, without rosidl_runtime_py, which the ROS wheels do not ship).
"""

from __future__ import annotations

import array
import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration, Time
from demo_planner_msgs.msg import DemoFrame, ManipulationStep, PlanResult
from geometry_msgs.msg import Pose
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from demo_planner_ros.demonstration.mcap_io import DemoFrameData
from demo_planner_ros.demonstration.mcap_io.layout import MAX_FRAME_OBJECTS
from demo_planner_ros.geometry import QUAT_NORM_TOLERANCE


class FrameError(ValueError):
    """A DemoFrame the buffer refuses (lengths differ, NaN, non-unit quaternion, unknown object...)."""


class FieldError(ValueError):
    """A mapping that does not fit a message type (unknown field, wrong type, out of range)."""


# --------------------------------------------------------------------------------------------
# Time


def _sec_nanosec(seconds: float) -> dict[str, int]:
    """The sec / nanosec fields shared by builtin_interfaces Time and Duration."""
    sec, nanosec = divmod(int(round(seconds * 1e9)), 1_000_000_000)
    return {"sec": sec, "nanosec": nanosec}


def seconds_to_time(seconds: float) -> Time:
    return Time(**_sec_nanosec(seconds))


def seconds_to_duration(seconds: float) -> Duration:
    return Duration(**_sec_nanosec(seconds))


def time_to_seconds(stamp: Time | Duration) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


# Duration has the same fields as Time.
duration_to_seconds = time_to_seconds


# --------------------------------------------------------------------------------------------
# Demonstration frames


def frame_to_msg(frame: DemoFrameData) -> DemoFrame:
    """DemoFrame of a ROS-free frame (bag_play); an absent confidence becomes the empty array.

    A DemoFrame lists the objects seen: rows whose pose is NaN (the estimator lost the object, as in
    6 of the 192 frames of bags/shelf_1.mcap) are left out, as the node refuses NaN poses."""
    seen = np.all(np.isfinite(frame.poses), axis=1) if frame.poses.size else np.zeros(0, dtype=bool)
    msg = DemoFrame()
    msg.header.stamp = seconds_to_time(frame.stamp)
    msg.header.frame_id = frame.frame_id
    msg.object_ids = [oid for oid, s in zip(frame.object_ids, seen) if s]
    poses = []
    for p in frame.poses[seen].tolist():
        pose = Pose()
        pose.position.x, pose.position.y, pose.position.z = p[0], p[1], p[2]
        pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = p[3], p[4], p[5], p[6]
        poses.append(pose)
    msg.poses = poses
    msg.grasped = [bool(g) for g in np.asarray(frame.grasped)[seen]]
    msg.confidence = [] if frame.confidence is None else [float(c) for c in np.asarray(frame.confidence)[seen]]
    return msg


def frame_from_msg(msg: DemoFrame, stamp: float | None = None) -> DemoFrameData:
    """Frame of a DemoFrame; FrameError when its arrays disagree in length.

    `stamp` overrides the header stamp (the node uses the arrival time for unstamped frames)."""
    k = len(msg.object_ids)
    if k > MAX_FRAME_OBJECTS:
        raise FrameError(f"{k} object ids (at most {MAX_FRAME_OBJECTS} per frame)")
    lengths = {"poses": len(msg.poses), "grasped": len(msg.grasped)}
    if len(msg.confidence):
        lengths["confidence"] = len(msg.confidence)
    wrong = {name: n for name, n in lengths.items() if n != k}
    if wrong:
        detail = ", ".join(f"{n} {name}" for name, n in wrong.items())
        raise FrameError(f"{k} object ids but {detail}")
    poses = np.array([[p.position.x, p.position.y, p.position.z, p.orientation.x, p.orientation.y,
                       p.orientation.z, p.orientation.w] for p in msg.poses], dtype=float).reshape(k, 7)
    confidence = np.asarray(msg.confidence, dtype=float) if len(msg.confidence) else None
    try:
        return DemoFrameData(stamp=time_to_seconds(msg.header.stamp) if stamp is None else stamp,
                             frame_id=msg.header.frame_id, object_ids=list(msg.object_ids), poses=poses,
                             grasped=np.asarray(msg.grasped, dtype=bool), confidence=confidence)
    except ValueError as exc:  # duplicate ids
        raise FrameError(str(exc)) from None


def check_frame(frame: DemoFrameData, known_ids: Iterable[str] | None = None, frame_id: str | None = None) -> None:
    """Raise FrameError when a frame cannot go into a demonstration.

    Refused: NaN / infinite poses, quaternions whose norm is off by more than QUAT_NORM_TOLERANCE,
    confidences outside [0, 1], object ids not in `known_ids`, a frame_id other than `frame_id`
    (empty counts as `frame_id`: there is no TF lookup here)."""
    if frame_id is not None and frame.frame_id not in ("", frame_id):
        raise FrameError(f"frame_id {frame.frame_id!r} is not {frame_id!r} (poses are not transformed)")
    if known_ids is not None:
        known = set(known_ids)
        unknown = [oid for oid in frame.object_ids if oid not in known]
        if unknown:
            raise FrameError(f"unknown object id(s) {', '.join(map(repr, unknown))} "
                             f"(known: {', '.join(sorted(known))})")
    if frame.poses.size and not np.all(np.isfinite(frame.poses)):
        bad = [frame.object_ids[i] for i in np.flatnonzero(~np.all(np.isfinite(frame.poses), axis=1))]
        raise FrameError(f"NaN or infinite pose for {', '.join(bad)}")
    norms = np.linalg.norm(frame.poses[:, 3:], axis=1)
    off = np.abs(norms - 1.0) > QUAT_NORM_TOLERANCE
    if np.any(off):
        i = int(np.flatnonzero(off)[0])
        raise FrameError(f"quaternion of {frame.object_ids[i]} has norm {norms[i]:.4f} "
                         f"(tolerance {QUAT_NORM_TOLERANCE})")
    if frame.confidence is not None and not np.all((frame.confidence >= 0.0) & (frame.confidence <= 1.0)):
        raise FrameError("confidence outside [0, 1] (or NaN)")


# --------------------------------------------------------------------------------------------
# Plan results


def trajectory_to_msg(trajectory: Any, frame_id: str = "world", stamp: Time | None = None) -> JointTrajectory:
    """JointTrajectory of a TimedTrajectory (arm and finger joints, positions/velocities/accelerations)."""
    msg = JointTrajectory()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    if trajectory is None:
        return msg
    msg.joint_names = list(trajectory.joint_names)
    points = []
    for p in trajectory.points:
        point = JointTrajectoryPoint()
        point.positions = np.asarray(p.positions, dtype=float).tolist()
        point.velocities = np.asarray(p.velocities, dtype=float).tolist()
        point.accelerations = np.asarray(p.accelerations, dtype=float).tolist()
        point.time_from_start = seconds_to_duration(p.time)
        points.append(point)
    msg.points = points
    return msg


def steps_to_msgs(steps: Iterable[Any]) -> list[ManipulationStep]:
    """ManipulationSteps of planning.path.Step objects."""
    return [ManipulationStep(action=s.action, object_id=s.object_id or "", handle=s.handle or "",
                             first_point=int(s.first), last_point=int(s.last)) for s in steps]


def outcome_to_result(job_id: int, outcome: Any, frame_id: str = "world", stamp: Time | None = None) -> PlanResult:
    """PlanResult of a PlanOutcome; steps index the trajectory's points (TimedTrajectory.steps). The
    message names every placement of the planner's own after the outcome's ("solved; regrasp of ...")."""
    trajectory = outcome.trajectory if outcome.success else None
    message = "; ".join([str(outcome.message), *(d.text() for d in getattr(outcome, "departures", ()))])
    return PlanResult(
        job_id=int(job_id), success=bool(outcome.success), message=message,
        planner=str(outcome.planner), iterations=int(outcome.iterations),
        planning_time=float(outcome.planning_time), path_length=float(outcome.path_length),
        num_grasps=int(outcome.num_grasps), num_trees=int(outcome.num_trees),
        trajectory=trajectory_to_msg(trajectory, frame_id, stamp),
        steps=steps_to_msgs(trajectory.steps) if trajectory is not None else [])


def failed_result(job_id: int, planner: str, message: str, planning_time: float = 0.0,
                  frame_id: str = "world") -> PlanResult:
    """PlanResult of a job that produced no outcome (bad input, cancelled before it started...)."""
    result = PlanResult(job_id=int(job_id), success=False, message=message, planner=planner,
                        planning_time=float(planning_time))
    result.trajectory.header.frame_id = frame_id
    return result


def trajectory_positions(msg: JointTrajectory) -> np.ndarray:
    """(n, dof) positions of a JointTrajectory."""
    if not msg.points:
        return np.zeros((0, len(msg.joint_names)))
    return np.array([list(p.positions) for p in msg.points], dtype=float)


# --------------------------------------------------------------------------------------------
# Generic message <-> plain data (YAML requests, printed responses)

_INT_RANGES = {"int8": (-2 ** 7, 2 ** 7 - 1), "uint8": (0, 2 ** 8 - 1), "int16": (-2 ** 15, 2 ** 15 - 1),
               "uint16": (0, 2 ** 16 - 1), "int32": (-2 ** 31, 2 ** 31 - 1), "uint32": (0, 2 ** 32 - 1),
               "int64": (-2 ** 63, 2 ** 63 - 1), "uint64": (0, 2 ** 64 - 1), "octet": (0, 255)}
_FLOATS = ("float", "double")


def _coerce(value: Any, kind: str, where: str) -> Any:
    if kind in _INT_RANGES:
        if isinstance(value, bool) or not isinstance(value, int):
            raise FieldError(f"{where}: expected an integer ({kind}), got {value!r}")
        lo, hi = _INT_RANGES[kind]
        if not lo <= value <= hi:
            raise FieldError(f"{where}: {value} is out of the {kind} range [{lo}, {hi}]")
        return value
    if kind in _FLOATS:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise FieldError(f"{where}: expected a number ({kind}), got {value!r}")
        return float(value)
    if kind == "boolean":
        if not isinstance(value, bool):
            raise FieldError(f"{where}: expected true or false, got {value!r}")
        return value
    if kind in ("string", "wstring") or kind.startswith(("string<", "wstring<")):
        if not isinstance(value, str):
            raise FieldError(f"{where}: expected a string, got {value!r} (quote it)")
        if "\0" in value:   # a ROS string ends at its first NUL: the receiver would see only the part before it
            raise FieldError(f"{where}: contains a NUL byte at character {value.index(chr(0))} (ROS strings end there)")
        return value
    raise FieldError(f"{where}: fields of type {kind} cannot be set from YAML here")


def set_message_fields(msg: Any, values: Mapping[str, Any] | None, where: str | None = None) -> Any:
    """Set fields of a generated message from a mapping (nested mappings for nested messages).

    Unknown fields and wrong types raise FieldError naming the field and listing the known ones."""
    where = where or type(msg).__name__
    if values is None:
        return msg
    if not isinstance(values, Mapping):
        raise FieldError(f"{where}: expected a mapping of field names to values, got {values!r}")
    fields = msg.get_fields_and_field_types()
    for name, value in values.items():
        if name not in fields:
            raise FieldError(f"{where}: unknown field {name!r} (fields: {', '.join(fields)})")
        kind = fields[name]
        current = getattr(msg, name)
        path = f"{where}.{name}"
        if hasattr(current, "get_fields_and_field_types"):
            set_message_fields(current, value, path)
        elif kind.startswith("sequence<") or kind.endswith("]"):
            if not isinstance(value, list):
                raise FieldError(f"{path}: expected a list, got {value!r}")
            inner = kind[len("sequence<"):-1] if kind.startswith("sequence<") else kind.split("[")[0]
            setattr(msg, name, [_coerce(v, inner, f"{path}[{i}]") for i, v in enumerate(value)])
        else:
            setattr(msg, name, _coerce(value, kind, path))
    return msg


def message_to_data(msg: Any) -> Any:
    """Plain dicts/lists/scalars of a message, field order kept (yaml.safe_dump-able)."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {name: message_to_data(getattr(msg, name)) for name in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple, array.array, np.ndarray)):
        return [message_to_data(v) for v in msg]
    if isinstance(msg, (np.floating, float)):
        value = float(msg)
        return value if math.isfinite(value) else str(value)
    if isinstance(msg, (np.integer,)):
        return int(msg)
    if isinstance(msg, (np.bool_,)):
        return bool(msg)
    if isinstance(msg, bytes):
        return list(msg)
    return msg
