"""The planner node: a thin ROS 2 layer over `planning.api.plan`.

Interfaces (names relative to the node, default /planner_node):
  ~/plan                 demo_planner_msgs/srv/PlanFromDemonstration: checks the request, queues a job
  ~/plan_demonstration   demo_planner_msgs/action/PlanDemonstration: the same as a goal, with search
                         progress as feedback and a cancel per goal; a goal whose client is gone is
                         cancelled (goal_liveness), and so is the job of a wait=true caller gone
  ~/cancel               std_srvs/Trigger: cancels the running job and empties the queue
  ~/clear_demonstration  std_srvs/Trigger: starts a new generation of the frame buffer (frame_buffer)
  <demonstration_topic>  demo_planner_msgs/msg/DemoFrame in (best effort, KEEP_ALL): bounded buffer of
                         checked frames; frames refused, dropped, lost or stale are counted
  ~/result               demo_planner_msgs/msg/PlanResult of every job, success or not (latched)
  ~/trajectory           trajectory_msgs/JointTrajectory of every solved job (latched, stamp zero)
  ~/status               diagnostic_msgs/DiagnosticArray, 1 Hz and at each job start, phase and end
  ~/scene_markers        visualization_msgs/MarkerArray (transient local): furniture, objects, base
  ~/path_markers         visualization_msgs/MarkerArray (transient local): last plan's gripper path

Every request is checked before it is queued, and every refusal names the field and the reason:
path fields must name regular files (input_files), frames refused or lost since the last clear fail
a request that would plan from the topic, instead of the task's bag standing in for them. Start-up
arguments are checked as well (startup_args).

Threading: one worker thread plans (jobs.JobQueue); the MultiThreadedExecutor keeps serving the
service, the subscription, cancel and status meanwhile. ~/plan and the action are in a reentrant
group so that a wait=true call or a goal blocks one executor thread on the job's Event without
holding up anything else. SIGINT/SIGTERM: the running job is cancelled (every phase checks its
token: cancellation), the worker joined, the executor's threads stopped, the process ended.
"""

from __future__ import annotations

import itertools
import math
import os
import signal
import sys
import threading
import time
import traceback
from collections import Counter, deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
import rclpy.logging
import rclpy.utilities
from demo_planner_msgs.action import PlanDemonstration
from demo_planner_msgs.msg import DemoFrame, PlanResult
from demo_planner_msgs.srv import PlanFromDemonstration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import MultiThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from demo_planner_ros.cancellation import Cancelled, CancelToken, cancel_scope, phase
from demo_planner_ros.demonstration.mcap_io import FRAMES_TOPIC, DemoFrameData, frames_to_demonstration
from demo_planner_ros.input_files import MAX_BAG_BYTES, MAX_TASK_BYTES, InputFileError, check_regular_file
from demo_planner_ros.planning.api import PLANNERS, PlannerConfig, PlanRequest, plan, planner_entry
from demo_planner_ros.ros import startup_args
from demo_planner_ros.ros.conversions import FrameError, check_frame, failed_result, frame_from_msg, outcome_to_result
from demo_planner_ros.ros.frame_buffer import FrameBuffer
from demo_planner_ros.ros.goal_liveness import Caller, Callers
from demo_planner_ros.ros.jobs import JobQueue, PlanJob, QueueFull
from demo_planner_ros.ros.markers import path_markers, scene_markers
from demo_planner_ros.ros.qos import FRAME_QOS, LATCHED_QOS, REQUEST_BURST, STATUS_QOS, service_qos
from demo_planner_ros.ros.robot_description import PARAMETER_HELP as DESCRIPTION_PARAMETERS, RobotDescriptionSource
from demo_planner_ros.scene.description import DescriptionError
from demo_planner_ros.scene.robots import robot_spec
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import ROBOT_PLATFORM, Task, load_task

NODE_NAME = "planner_node"
STATUS_PERIOD_S = 1.0
FEEDBACK_PERIOD_S = 0.25      # action feedback, and how often a goal's client is looked for
WARN_THROTTLE_S = 2.0
CANCEL_WAIT_S = 2.0           # ~/cancel waits this long for the running job to stop before it answers
MAX_QUEUE_THREADS = 16        # executor threads for wait=true callers are capped at this (+ 4)
MAX_FIELD_CHARS = 4096        # string fields of a request (paths are at most PATH_MAX = 4096 bytes)
TRAJECTORY_JOINTS = ("all", "arm")
PLANNER_SETTINGS = ("translation_noise", "rotation_noise")   # node parameters that set the PlannerConfig

_P = ParameterType


@dataclass(frozen=True)
class ParameterSpec:
    default: Any
    kind: int
    read_only: bool
    description: str
    # Inclusive; declared in the descriptor, so `ros2 param describe` shows it.
    range: tuple[float, float] | None = None


PARAMETERS: dict[str, ParameterSpec] = {
    "task": ParameterSpec("shelf_1", _P.PARAMETER_STRING, True,
                          "Bundled task name or path to a task YAML; its scene is loaded at start-up. "
                          "Requests with an empty task use it."),
    "robot": ParameterSpec("", _P.PARAMETER_STRING, True,
                           "Robot for requests with an empty robot on this task; empty = the task's default robot."),
    "robot_pose_id": ParameterSpec(0, _P.PARAMETER_INTEGER, True,
                                   "Stored robot base pose loaded at start-up and used by requests whose "
                                   "robot_pose_id is -1 (the field's default).", (0, 999)),
    "planner": ParameterSpec("demo_guided", _P.PARAMETER_STRING, False,
                             f"Planner for requests with an empty planner: {', '.join(PLANNERS)}."),
    "max_planning_time": ParameterSpec(60.0, _P.PARAMETER_DOUBLE, False,
                                       "Time limit in seconds (a float, e.g. 30.0) for requests whose "
                                       "max_planning_time is 0.", (0.001, 86400.0)),
    # The planner configuration's settings by their flat names (planning.api.FLAT_NAMES), defaults from it.
    "translation_noise": ParameterSpec(PlannerConfig().get("translation_noise"), _P.PARAMETER_DOUBLE, False,
                                       "Sigma in metres of the demonstration-guided sampler's position noise.",
                                       (0.0, 10.0)),
    "rotation_noise": ParameterSpec(PlannerConfig().get("rotation_noise"), _P.PARAMETER_DOUBLE, False,
                                    "Sigma in radians (not degrees) of the guided sampler's rotation noise; "
                                    "default 0.01745 rad = 1 degree.", (0.0, math.pi)),
    "demonstration_topic": ParameterSpec(FRAMES_TOPIC, _P.PARAMETER_STRING, True,
                                         "Topic of demo_planner_msgs/msg/DemoFrame whose frames are buffered "
                                         "for requests with an empty demonstration."),
    "frame_id": ParameterSpec("world", _P.PARAMETER_STRING, True,
                              "World frame: frames in another frame are refused; outputs are stamped with it."),
    "max_buffered_frames": ParameterSpec(10000, _P.PARAMETER_INTEGER, True,
                                         "Frames kept from the topic; the oldest are dropped (with a warning).",
                                         (1, 1_000_000)),
    "queue_size": ParameterSpec(1, _P.PARAMETER_INTEGER, True,
                                "Jobs allowed to wait while one plans; further requests are refused.", (0, 1000)),
    # A node already running shows up in a new process's graph after 0.26-2.64 s on this machine
    # (12 starts, Fast DDS on loopback; it re-announces every 3 s): the default waits one period more.
    "name_check_time": ParameterSpec(3.5, _P.PARAMETER_DOUBLE, True,
                                     "Seconds to look for another node of this name before serving (the "
                                     "task loads meanwhile); one is found: the node refuses to start. 0 = no check.",
                                     (0.0, 30.0)),
    "trajectory_joints": ParameterSpec("all", _P.PARAMETER_STRING, False,
                                       "Joints of the trajectories sent (~/trajectory and results): all = arm "
                                       "and fingers, arm = without the finger joints, for an arm controller."),
    "view_dir": ParameterSpec("", _P.PARAMETER_STRING, True,
                              "Folder for one self-contained 3-D HTML page per solved job (job_<id>.html); "
                              "empty = none."),
}


class StartupError(RuntimeError):
    """The node cannot start (bad parameter, task or scene); the message says which and why."""


class RequestError(ValueError):
    """A ~/plan request refused before anything is queued."""


@dataclass(frozen=True)
class NodeConfig:
    task: str
    robot: str
    robot_pose_id: int
    planner: str
    max_planning_time: float
    translation_noise: float
    rotation_noise: float
    demonstration_topic: str
    frame_id: str
    max_buffered_frames: int
    queue_size: int
    name_check_time: float
    trajectory_joints: str
    view_dir: str


def _descriptor(name: str, spec: ParameterSpec) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(name=name, type=spec.kind, description=spec.description,
                                     read_only=spec.read_only)
    if spec.range is not None:
        lo, hi = spec.range
        if spec.kind == _P.PARAMETER_INTEGER:
            descriptor.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            descriptor.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return descriptor


def check_tunable(name: str, value: Any) -> str | None:
    """Why a value of a runtime-settable parameter is refused, or None (NaN slips past a range check)."""
    if name == "planner" and value not in PLANNERS:
        return f"planner must be one of {', '.join(PLANNERS)}, got {value!r}"
    if name == "trajectory_joints" and value not in TRAJECTORY_JOINTS:
        return f"trajectory_joints must be one of {', '.join(TRAJECTORY_JOINTS)}, got {value!r}"
    if name == "max_planning_time" and not (math.isfinite(value) and value > 0):
        return f"max_planning_time must be > 0 s, got {value}"
    if name in PLANNER_SETTINGS:
        try:
            PlannerConfig().with_overrides({name: value})
        except ValueError as exc:
            return str(exc)
    return None


def _unavailable(planner: str) -> str | None:
    """Why a registered planner cannot run in this installation (its module is missing), or None."""
    entry = planner_entry(planner)
    return None if entry.available() else f"planner {planner} is not available ({entry.module} is missing)"


def _bag_file(path: Path) -> Path:
    """The file a demonstration field names: the path, or the one .mcap of a rosbag2 folder."""
    try:
        is_dir = path.is_dir()
    except (OSError, ValueError):     # a name too long for the file system: check_regular_file says so
        return path
    if not is_dir:
        return path
    files = list(itertools.islice(path.glob("*.mcap"), 2))   # a huge directory is not listed in full
    if len(files) != 1:
        raise InputFileError(f"demonstration: {path} is a directory, not a regular file "
                             f"(nor a rosbag2 folder with one .mcap file)")
    return files[0]


def _drop_finger_joints(trajectory: JointTrajectory, robot: str) -> None:
    """Keep the arm's joints only (trajectory_joints: arm), in place."""
    fingers = set(robot_spec(robot).finger_joint_names)
    keep = [i for i, name in enumerate(trajectory.joint_names) if name not in fingers]
    trajectory.joint_names = [trajectory.joint_names[i] for i in keep]
    for point in trajectory.points:
        for attr in ("positions", "velocities", "accelerations"):
            values = list(getattr(point, attr))
            if values:
                setattr(point, attr, [values[i] for i in keep])


class _StatusToken(CancelToken):
    """A job's cancel token that publishes ~/status as the job enters each phase."""

    def __init__(self, publish: Any):
        super().__init__()
        self._publish = publish

    def entered(self, name: str) -> None:
        super().entered(name)
        self._publish()


@dataclass
class _Goal:
    """An action goal being planned: its job and who its client is (goal_liveness)."""

    handle: Any
    job: PlanJob
    client: Caller
    cancel_accepted: bool = False     # its client asked to cancel it (not ~/cancel, not a client gone)


class PlannerNode(Node):
    """See the module docstring. Raises StartupError when parameters or the task are unusable, or
    when another node of the same name is running."""

    def __init__(self, node_name: str = NODE_NAME, argv: list[str] | None = None, **node_kwargs: Any):
        self._created = time.monotonic()
        self._argv = argv or []     # the process's arguments: every -p in them must reach the node
        super().__init__(node_name, **node_kwargs)
        try:
            self._setup()
        except Exception:
            self.destroy_node()
            raise

    def _refuse_duplicate_name(self, wait: float) -> None:
        """Two nodes of one name would both serve every request (both plan, both answer)."""
        me = (self.get_name(), self.get_namespace())
        deadline = self._created + wait
        while True:
            if self.get_node_names_and_namespaces().count(me) > 1:
                raise StartupError(f"another node named {self.get_fully_qualified_name()} is already running; "
                                   "stop it or start this one under another name (-r __node:=NAME)")
            if time.monotonic() >= deadline:
                return
            time.sleep(0.02)

    def _setup(self) -> None:
        self.config = self._declare_parameters()
        self._view_dir = self.config.view_dir
        cfg = self.config
        try:
            self.descriptions = RobotDescriptionSource(self, cfg.robot, self.get_logger().error)
        except DescriptionError as exc:
            raise StartupError(f"robot_description: {exc}") from None
        try:
            self.task: Task = load_task(cfg.task)
            self.scene = Scene(self.task, cfg.robot or self.descriptions.active, cfg.robot_pose_id)
        except ValueError as exc:
            raise StartupError(f"cannot load task {cfg.task!r}: {exc}") from None
        self.robot_name = self.scene.robot.spec.name
        self._known_ids = set(self.task.object_ids)
        if any(p.on_robot for o in self.task.objects for p in o.placements):
            # Demonstrations of tasks with a tray carry its pose as the pseudo-object robot_platform.
            self._known_ids.add(ROBOT_PLATFORM)
        # Scenes for path markers, by (task source, robot, pose); the worker is their only user.
        self._scenes: dict[tuple, Scene] = {(str(self.task.source), self.robot_name, cfg.robot_pose_id): self.scene}

        self._lock = threading.Lock()
        self.frames = FrameBuffer(cfg.max_buffered_frames)
        self._waiters = 0
        self.executor_threads = min(cfg.queue_size, MAX_QUEUE_THREADS) + 4
        self._max_waiters = self.executor_threads - 3   # keep threads for frames, status and cancel
        self._last_job: PlanJob | None = None
        self._goals: dict[bytes, _Goal] = {}
        self.timings: deque = deque(maxlen=100)          # per job: queue and response overheads (s)

        plan_group = ReentrantCallbackGroup()
        control_group = MutuallyExclusiveCallbackGroup()
        frames_group = MutuallyExclusiveCallbackGroup()
        status_group = MutuallyExclusiveCallbackGroup()
        self._result_pub = self.create_publisher(PlanResult, "~/result", LATCHED_QOS)
        self._trajectory_pub = self.create_publisher(JointTrajectory, "~/trajectory", LATCHED_QOS)
        self._status_pub = self.create_publisher(DiagnosticArray, "~/status", STATUS_QOS)
        self._scene_markers_pub = self.create_publisher(MarkerArray, "~/scene_markers", LATCHED_QOS)
        self._path_markers_pub = self.create_publisher(MarkerArray, "~/path_markers", LATCHED_QOS)
        self.create_subscription(DemoFrame, cfg.demonstration_topic, self._on_frame, FRAME_QOS,
                                 callback_group=frames_group,
                                 event_callbacks=SubscriptionEventCallbacks(message_lost=self._on_frames_lost))
        self._refuse_duplicate_name(cfg.name_check_time)    # before any service exists
        # Every request is kept until taken (KEEP_ALL, qos.service_qos) and answered at once.
        requests = service_qos(REQUEST_BURST + cfg.queue_size + self._max_waiters)
        self.create_service(PlanFromDemonstration, "~/plan", self._on_plan, qos_profile=requests,
                            callback_group=plan_group)
        self.create_service(Trigger, "~/cancel", self._on_cancel, callback_group=control_group)
        self.create_service(Trigger, "~/clear_demonstration", self._on_clear, callback_group=control_group)
        self._action = ActionServer(self, PlanDemonstration, "~/plan_demonstration", self._execute_goal,
                                    goal_callback=self._on_goal, cancel_callback=self._on_goal_cancel,
                                    goal_service_qos_profile=requests, result_service_qos_profile=requests,
                                    cancel_service_qos_profile=requests, callback_group=plan_group)
        self._feedback_topic = self.resolve_topic_name("~/plan_demonstration") + "/_action/feedback"
        self._goal_clients = Callers(self._feedback_clients)
        plan_requests = "rq" + self.resolve_service_name("~/plan") + "Request"    # the DDS topic of its requests
        self._plan_callers = Callers(lambda: {bytes(i.endpoint_gid) for i in
                                              self.get_publishers_info_by_topic(plan_requests, no_mangle=True)},
                                     unseen_is_gone=False)
        self.create_timer(STATUS_PERIOD_S, self.publish_status, callback_group=status_group)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._scene_markers_pub.publish(scene_markers(self.scene, cfg.frame_id, self.get_clock().now().to_msg()))
        self.jobs = JobQueue(self._run_job, self._finish_job, cfg.queue_size)
        self.get_logger().info(
            f"ready: task {self.task.name}, robot {self.robot_name} pose {cfg.robot_pose_id}, planner "
            f"{cfg.planner}, frames from {self.resolve_topic_name(cfg.demonstration_topic)}, "
            f"service {self.resolve_service_name('~/plan')}, action {self.resolve_topic_name('~/plan_demonstration')}")

    # ------------------------------------------------------------------------------ parameters
    def _declare_parameters(self) -> NodeConfig:
        values = {}
        for name, spec in PARAMETERS.items():
            try:
                values[name] = self.declare_parameter(name, spec.default, _descriptor(name, spec)).value
            except ParameterException as exc:
                raise StartupError(f"parameter {name}: {exc}") from None
        try:
            startup_args.check_applied(self._argv, [*PARAMETERS, *DESCRIPTION_PARAMETERS], self._parameter_overrides,
                                       (self.get_name(), self.get_fully_qualified_name()))
        except ValueError as exc:
            raise StartupError(str(exc)) from None
        problems = [why for name, value in values.items() if (why := check_tunable(name, value))]
        try:
            self.resolve_topic_name(values["demonstration_topic"])
        except (NameValidationException, _rclpy.RCLError) as exc:
            problems.append(f"demonstration_topic: {' '.join(str(exc).split())}")
        if not values["frame_id"]:
            problems.append("frame_id must not be empty")
        if values["planner"] in PLANNERS and (why := _unavailable(values["planner"])):
            problems.append(why)
        if problems:
            raise StartupError("; ".join(problems))
        return NodeConfig(**values)

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        if why := self.descriptions.on_set_parameters(params):
            return SetParametersResult(successful=False, reason=why)
        for p in params:
            why = check_tunable(p.name, p.value)
            if why:
                return SetParametersResult(successful=False, reason=why)
        return SetParametersResult(successful=True)

    def _tunable(self, name: str) -> Any:
        return self.get_parameter(name).value

    # ------------------------------------------------------------------------------ frames
    @property
    def frame_counts(self) -> Counter:
        """Frames since start: received, rejected, dropped (buffer full), lost (DDS), stale (before a clear)."""
        return self.frames.totals

    def _on_frame(self, msg: DemoFrame, info: Any) -> None:
        arrival = self.get_clock().now().nanoseconds * 1e-9
        written = info.get("source_timestamp") if isinstance(info, dict) else None
        try:
            frame = frame_from_msg(msg)     # a stamp of 0 is a stamp (the bundled bags start at t = 0)
            check_frame(frame, self._known_ids, self.config.frame_id)
        except FrameError as exc:
            rejected = self.frames.refuse(str(exc), written)
            self.get_logger().warning(f"demonstration frame refused ({rejected} so far): {exc}",
                                      throttle_duration_sec=WARN_THROTTLE_S)
            return
        _, dropped_oldest = self.frames.add(frame, arrival, written)
        if dropped_oldest:
            self.get_logger().warning(
                f"demonstration buffer full ({self.frames.max_frames} frames): dropping the oldest "
                f"({self.frame_counts['dropped']} so far; call ~/clear_demonstration between demonstrations)",
                throttle_duration_sec=WARN_THROTTLE_S)

    def _on_frames_lost(self, event: Any) -> None:
        self.frames.lost(int(event.total_count_change))
        self.get_logger().warning(
            f"{event.total_count} demonstration frame(s) lost before the node could take them (a flood past "
            "the reader's history, or frames too large to arrive); topic plans are refused until "
            "~/clear_demonstration", throttle_duration_sec=WARN_THROTTLE_S)

    def buffered_frames(self) -> int:
        return len(self.frames)

    def _on_clear(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        n, since = self.frames.clear()
        response.success = True
        response.message = f"cleared {n} demonstration frame(s)" + \
            (f" and {since.refused} refusal(s)" if since.refused else "")
        others = [f"{k} {what}" for k, what in ((since.dropped, "dropped (buffer full)"),
                                                  (since.lost, "lost before the node took them"),
                                                  (since.stale, "stale (written before the previous clear)")) if k]
        if others:
            response.message += f"; since the previous clear: {', '.join(others)}"
        self.get_logger().info(response.message)
        return response

    def _topic_frames(self, job: PlanJob, topic: str, task: Task) -> None:
        """Put the buffered frames into the job, or refuse it when frames were refused since the clear
        or when they do not show the requested task's objects (another task's demonstration)."""
        pairs, since = self.frames.snapshot()
        if since.refused:
            reasons = "; ".join(f"{n} x {why}" for why, n in since.refusals.items())
            raise RequestError(
                f"demonstration: {since.refused} frame(s) on {topic} were refused since the last "
                f"~/clear_demonstration ({reasons}); fix the publisher and call ~/clear_demonstration, "
                "or give demonstration: <bag path>")
        if since.lost:
            raise RequestError(
                f"demonstration: {since.lost} frame(s) on {topic} were lost before the node could take them "
                f"since the last ~/clear_demonstration ({len(pairs)} kept): a flood past the reader's history, or "
                "frames too large to arrive; call ~/clear_demonstration and publish slower (bag_play --rate), "
                "or give demonstration: <bag path>")
        if since.dropped:
            job.warnings.append(f"{since.dropped} oldest frame(s) were dropped since the last clear: the buffer "
                                f"holds {self.frames.max_frames} (max_buffered_frames)")
        if since.stale:
            job.warnings.append(f"{since.stale} frame(s) written before the last ~/clear_demonstration were left out")
        if not pairs:
            return
        frames = [f for f, _ in pairs]
        shown = set().union(*(f.object_ids for f in frames)) - {ROBOT_PLATFORM}
        if missing := [oid for oid in task.object_ids if oid not in shown]:
            raise RequestError(
                f"demonstration: the {len(frames)} frame(s) buffered from {topic} show {', '.join(sorted(shown))}, "
                f"not task {task.name}'s {', '.join(missing)} (a demonstration of another task?): call "
                "~/clear_demonstration to drop them, or give demonstration: <bag path> in the request")
        stamps = np.array([f.stamp for f in frames])
        if len(frames) > 1 and np.all(stamps == stamps[0]):
            # One stamp for every frame: the publisher does not stamp; the arrival order is all there is.
            frames = [DemoFrameData(stamp=arrival, frame_id=f.frame_id, object_ids=f.object_ids, poses=f.poses,
                                    grasped=f.grasped, confidence=f.confidence) for f, arrival in pairs]
            job.warnings.append(f"all {len(frames)} frames carry the stamp {stamps[0]:g} s; "
                                "ordered by arrival time instead")
        else:
            backwards = int(np.sum(np.diff(stamps) < 0))
            if backwards:
                job.warnings.append(f"{backwards} frame(s) arrived stamped earlier than the frame before "
                                    "(stamps run backwards); planned from the frames sorted by stamp")
        job.frames, job.source = frames, f"{len(frames)} frame(s) from {topic}"

    # ------------------------------------------------------------------------------ requests
    def make_job(self, request: Any, wait: bool | None = None) -> PlanJob:
        """The job a ~/plan request or an action goal asks for, with every default resolved;
        RequestError, naming the field, if refused."""
        cfg = self.config
        for name in ("task", "demonstration", "robot", "planner"):
            value = getattr(request, name)
            if len(value) > MAX_FIELD_CHARS:
                raise RequestError(f"{name}: {len(value)} characters (at most {MAX_FIELD_CHARS})")
        task_name = request.task.strip()
        same_task = not task_name or task_name == cfg.task
        try:
            if not same_task and (task_name.endswith((".yaml", ".yml")) or "/" in task_name):
                check_regular_file("task", Path(task_name).expanduser(), MAX_TASK_BYTES)
            task = self.task if same_task else load_task(task_name)
        except ValueError as exc:
            why = str(exc)
            raise RequestError(why if why.startswith("task:") else f"task: {why}") from None
        robot = request.robot.strip() or ((cfg.robot or self.descriptions.active or task.default_robot)
                                          if same_task else task.default_robot)
        try:
            robot = robot_spec(robot).name
            poses = task.base_poses(robot)
        except ValueError as exc:
            raise RequestError(f"robot: {exc}") from None
        pose_id = int(request.robot_pose_id)
        if pose_id < -1:
            raise RequestError(f"robot_pose_id {pose_id} is invalid (-1 = default, else 0..{len(poses) - 1})")
        if pose_id == -1:
            pose_id = cfg.robot_pose_id if same_task and robot == self.robot_name else 0
        if pose_id >= len(poses):
            raise RequestError(f"robot_pose_id {pose_id} out of range: task {task.name} has {len(poses)} "
                               f"base poses for {robot} (0..{len(poses) - 1})")
        planner = request.planner.strip() or self._tunable("planner")
        if planner not in PLANNERS:
            raise RequestError(f"planner: unknown planner {planner!r} (planners: {', '.join(PLANNERS)})")
        if why := _unavailable(planner):
            raise RequestError(f"planner: {why}")
        max_time = float(request.max_planning_time)
        if not math.isfinite(max_time) or max_time < 0:
            raise RequestError(f"max_planning_time must be >= 0 s (0 = the node's default), got {max_time}")
        if max_time == 0:
            max_time = float(self._tunable("max_planning_time"))

        job = PlanJob(id=0, task=str(task.source or task_name), robot=robot, robot_pose_id=pose_id,
                      cancel=_StatusToken(self.publish_status),
                      planner=planner, seed=int(request.seed), max_planning_time=max_time,
                      max_iterations=int(request.max_iterations),
                      wait=bool(request.wait) if wait is None else wait,
                      params={name: float(self._tunable(name)) for name in PLANNER_SETTINGS})
        bag = request.demonstration.strip()
        if bag:
            path = Path(bag).expanduser()
            try:
                file = _bag_file(path)
                check_regular_file("demonstration", file, MAX_BAG_BYTES)
            except InputFileError as exc:
                raise RequestError(str(exc)) from None
            job.demonstration, job.source = str(path), f"bag {path}"
            return job
        topic = self.resolve_topic_name(cfg.demonstration_topic)
        self._topic_frames(job, topic, task)
        if job.frames is not None:
            return job
        if task.demonstration is not None and Path(task.demonstration).exists():
            job.source = f"the task's bag {task.demonstration}"
        elif planner_entry(planner).needs_demonstration:
            raise RequestError(f"demonstration: planner {planner} needs a demonstration: no frames received "
                               f"on {topic} "
                               f"and task {task.name} has no bag; replay one (bag_play) or give "
                               "demonstration: <bag path>")
        else:
            job.source = f"the placements of task {task.name} (no demonstration)"
        return job

    def _submit(self, job: PlanJob) -> int:
        """Queue a job (its id set); QueueFull or RequestError when refused. Returns its position."""
        with self._lock:
            if job.wait and self._waiters >= self._max_waiters:
                raise RequestError(f"{self._waiters} requests and goals already wait for their result "
                                   f"(the most with queue_size {self.config.queue_size}); send a ~/plan "
                                   "request with wait: false, or try again later")
            job.id = self.jobs.next_id()
            position = self.jobs.submit(job)
            if job.wait:
                self._waiters += 1
        return position

    def _wait_done(self, job: PlanJob, tick: Any = None) -> None:
        """Block (an executor thread) until the job is done, calling tick() every FEEDBACK_PERIOD_S."""
        try:
            while not job.done.wait(FEEDBACK_PERIOD_S if tick is not None else None):
                tick()
        finally:
            with self._lock:
                self._waiters -= 1

    def _accepted_message(self, job: PlanJob, position: int) -> str:
        where = "started" if position == 0 else f"queued behind {position} job(s)"
        return (f"job {job.id} {where}: {job.planner} on {Path(job.task).stem} ({job.robot} pose "
                f"{job.robot_pose_id}), demonstration: {job.source}")

    def _on_plan(self, request: PlanFromDemonstration.Request,
                 response: PlanFromDemonstration.Response) -> PlanFromDemonstration.Response:
        received = time.perf_counter()
        try:
            job = self.make_job(request)
            job.received = received
            position = self._submit(job)
        except (RequestError, QueueFull) as exc:
            response.accepted = False
            response.message = str(exc)
            self.get_logger().warning(f"plan request refused: {exc}")
            return response
        except Exception as exc:  # noqa: BLE001 -- a bug must refuse the request, not kill the node
            response.accepted = False
            response.message = f"internal error: {type(exc).__name__}: {exc}"
            self.get_logger().error(f"plan request failed:\n{traceback.format_exc()}")
            return response
        response.accepted = True
        response.job_id = job.id
        response.message = self._accepted_message(job, position)
        self.get_logger().info(response.message)
        if job.wait:
            caller = self._plan_callers.on_goal()
            self._wait_done(job, lambda: self._caller_tick(job, caller))
            response.result = self._result_of(job)
            self._record_response(job)
        return response

    def _caller_tick(self, job: PlanJob, caller: Caller) -> None:
        """Cancel the job of a wait=true caller that is gone (no one would get its answer)."""
        if not job.cancel.cancelled and self._plan_callers.gone(caller):
            self.get_logger().warning(f"job {job.id}: the wait=true caller is gone; cancelling")
            job.warnings.append("the caller is gone")
            self.jobs.cancel(job, "cancelled before it started: the caller is gone")

    def _result_of(self, job: PlanJob) -> PlanResult:
        return job.result or failed_result(job.id, job.planner, "the node shut down before the job finished",
                                           job.elapsed(), self.config.frame_id)

    def _record_response(self, job: PlanJob) -> None:
        now = time.perf_counter()
        finished = job.finished or now
        timing = {"job_id": job.id, "request_to_start": (job.started or finished) - job.received,
                  "plan": job.elapsed(), "finish_to_response": now - finished}
        self.timings.append(timing)
        self.get_logger().debug(f"job {job.id} overhead: request->start {timing['request_to_start'] * 1e3:.1f} ms, "
                                f"plan returned->response {timing['finish_to_response'] * 1e3:.1f} ms")

    def _on_cancel(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        running, dropped = self.jobs.cancel_all()
        parts = []
        if running is not None:
            # Say "cancelled" only once the job has stopped: a job that is still reading its input
            # (or stuck in one long C call) is reported as such.
            if running.done.wait(CANCEL_WAIT_S):
                parts.append(f"cancelled job {running.id}")
            else:
                parts.append(f"asked job {running.id} to stop, but it is still running after "
                             f"{CANCEL_WAIT_S:g} s")
        if dropped:
            parts.append(f"dropped queued job(s) {', '.join(str(j.id) for j in dropped)}")
        response.success = bool(parts) and (running is None or running.done.is_set())
        response.message = " and ".join(parts) if parts else "nothing to cancel: no job is planning or queued"
        self.get_logger().info(response.message)
        return response

    # ------------------------------------------------------------------------------ action
    def _on_goal(self, _goal: PlanDemonstration.Goal) -> GoalResponse:
        # Every goal is taken: a refused one ends at once with accepted false and the reason, which
        # a goal response (accept / reject, no text) could not carry.
        return GoalResponse.REJECT if self.jobs.closed else GoalResponse.ACCEPT

    def _on_goal_cancel(self, goal_handle: Any) -> CancelResponse:
        goal = self._goals.get(bytes(goal_handle.goal_id.uuid))
        if goal is not None:
            goal.cancel_accepted = True
            self.jobs.cancel(goal.job)
        return CancelResponse.ACCEPT

    def _feedback_clients(self) -> set:
        return {bytes(info.endpoint_gid) for info in self.get_subscriptions_info_by_topic(self._feedback_topic)}

    def _execute_goal(self, goal_handle: Any) -> PlanDemonstration.Result:
        client = self._goal_clients.on_goal()    # every goal, refused ones too: who is new since the last
        try:
            job = self.make_job(goal_handle.request, wait=True)
            position = self._submit(job)
        except (RequestError, QueueFull) as exc:
            self.get_logger().warning(f"plan goal refused: {exc}")
            goal_handle.abort()
            return PlanDemonstration.Result(accepted=False, message=str(exc))
        except Exception as exc:  # noqa: BLE001 -- a bug must refuse the goal, not kill the node
            self.get_logger().error(f"plan goal failed:\n{traceback.format_exc()}")
            goal_handle.abort()
            return PlanDemonstration.Result(accepted=False, message=f"internal error: {type(exc).__name__}: {exc}")
        message = self._accepted_message(job, position)
        self.get_logger().info(f"goal: {message}")
        key = bytes(goal_handle.goal_id.uuid)
        goal = _Goal(goal_handle, job, client)
        self._goals[key] = goal
        if goal_handle.is_cancel_requested:    # cancelled before its job existed
            self.jobs.cancel(job)
        self._send_feedback(goal)      # at once: a plan shorter than the feedback period gets one too
        try:
            self._wait_done(job, lambda: self._goal_tick(goal))
        finally:
            self._goals.pop(key, None)
        result = self._result_of(job)
        if goal.cancel_accepted and not result.success:
            # The goal turns CANCELING once _on_goal_cancel has returned: its job may be done before that.
            deadline = time.monotonic() + 1.0
            while not goal_handle.is_cancel_requested and time.monotonic() < deadline:
                time.sleep(0.001)
        if result.success:
            goal_handle.succeed()
        elif goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:
            goal_handle.abort()
        return PlanDemonstration.Result(accepted=True, job_id=job.id, message=message, result=result)

    def _goal_tick(self, goal: _Goal) -> None:
        """Feedback, and the cancel of a goal whose client left the graph."""
        job = goal.job
        if not job.cancel.cancelled and self._goal_clients.gone(goal.client):
            self.get_logger().warning(f"job {job.id}: the action client is gone; cancelling")
            job.warnings.append("the action client is gone")
            self.jobs.cancel(job, "cancelled before it started: the action client is gone")
        self._send_feedback(goal)

    def _send_feedback(self, goal: _Goal) -> None:
        job, progress = goal.job, goal.job.progress
        goal.handle.publish_feedback(PlanDemonstration.Feedback(
            job_id=job.id, state=job.phase, queue_position=self.jobs.position(job),
            iterations=progress.iterations if progress else 0, trees=progress.trees if progress else 0,
            nodes=progress.nodes if progress else 0, elapsed=job.elapsed()))

    # ------------------------------------------------------------------------------ worker side
    def _run_job(self, job: PlanJob) -> None:
        self.publish_status()
        demonstration = job.demonstration
        try:
            if job.frames is not None:
                with cancel_scope(job.cancel):
                    phase("reading the demonstration")
                    demonstration = frames_to_demonstration(
                        job.frames, metadata={"source": self.config.demonstration_topic}, warnings=job.warnings)
            job.outcome = plan(PlanRequest(
                job.task, robot=job.robot, robot_pose_id=job.robot_pose_id, demonstration=demonstration,
                planner=job.planner, seed=job.seed, max_planning_time=job.max_planning_time,
                max_iterations=job.max_iterations, config=PlannerConfig().with_overrides(job.params),
                progress=lambda p: setattr(job, "progress", p), cancel=job.cancel))
        except Cancelled:
            job.error = "cancelled"
        except ValueError as exc:   # bad bag, demonstration, task...: the request's fault
            job.error = str(exc)
        except Exception as exc:  # noqa: BLE001 -- a bug must fail the job, not the node
            job.error = f"internal error: {type(exc).__name__}: {exc}"
            self.get_logger().error(f"job {job.id} failed:\n{traceback.format_exc()}")

    def _finish_job(self, job: PlanJob) -> None:
        frame_id = self.config.frame_id
        stamp = self.get_clock().now().to_msg()
        outcome = job.outcome
        if outcome is not None:
            # Trajectory stamp zero: a controller starts it when it arrives (JointTrajectory convention).
            result = outcome_to_result(job.id, outcome, frame_id)
            warnings = list(outcome.warnings) + job.warnings
            if job.cancel.cancelled and not outcome.success:
                result.message = "cancelled"
                for gone in ("the action client is gone", "the caller is gone"):
                    if gone in job.warnings:
                        result.message += f": {gone}"
            elif warnings:
                result.message += "; warnings: " + "; ".join(warnings)
            if self._tunable("trajectory_joints") == "arm":
                _drop_finger_joints(result.trajectory, job.robot)
        else:
            result = failed_result(job.id, job.planner, job.error or "failed", job.elapsed(), frame_id)
        result.demonstration = job.source
        job.result = result
        self._last_job = job
        self._result_pub.publish(result)
        if result.success:
            self._trajectory_pub.publish(result.trajectory)
        job.done.set()   # a wait=true caller answers now; markers (FK over the path) can follow
        if result.success:
            self._publish_path_markers(job, result, stamp)
            if self._view_dir:
                # Here, not at the top: the page's mesh tools (scipy.spatial, ...) add 0.25 s to the
                # node's 1.0 s import (python -X importtime), and only a node with view_dir uses them.
                from demo_planner_ros.visualization.plan_page import write_job_page

                page, why_not = write_job_page(job.outcome.path, self._view_dir, f"job_{job.id}")
                if page is None:
                    self.get_logger().warning(f"job {job.id}: no 3-D page ({why_not})")
                else:
                    self.get_logger().info(f"job {job.id}: 3-D page {page}")
        self.get_logger().info(
            f"job {job.id} {'solved' if result.success else 'failed'}: {result.message} "
            f"({result.planning_time:.2f} s, {result.iterations} iterations, {result.num_trees} trees)")
        self.publish_status()

    def _publish_path_markers(self, job: PlanJob, result: PlanResult, stamp: Any) -> None:
        try:
            key = (job.task, job.robot, job.robot_pose_id)
            scene = self._scenes.get(key)
            if scene is None:
                scene = Scene(load_task(job.task), job.robot, job.robot_pose_id)
                if len(self._scenes) >= 4:
                    self._scenes.pop(next(iter(self._scenes)))
                self._scenes[key] = scene
            positions = np.array([p.positions for p in job.outcome.trajectory.points])
            self._path_markers_pub.publish(path_markers(scene, positions, result.steps, self.config.frame_id, stamp))
        except Exception as exc:  # noqa: BLE001 -- pictures must never fail a job
            self.get_logger().warning(f"job {job.id}: no path markers ({type(exc).__name__}: {exc})")

    # ------------------------------------------------------------------------------ status
    def status_values(self) -> dict[str, str]:
        job = self.jobs.current
        last = self._last_job
        shown = job or last
        progress = shown.progress if shown is not None else None
        with self._lock:
            values = {"state": "planning" if job is not None else "idle",
                      "phase": job.phase if job is not None else "",
                      "job_id": str(shown.id) if shown else "",
                      "planner": shown.planner if shown else "",
                      "task": Path(shown.task).stem if shown else "",
                      "iterations": str(progress.iterations if progress else 0),
                      "trees": str(progress.trees if progress else 0),
                      "nodes": str(progress.nodes if progress else 0),
                      "elapsed": f"{shown.elapsed():.2f}" if shown else "0.00",
                      "queued": str(len(self.jobs.pending())),
                      "buffered_frames": str(len(self.frames)),
                      "rejected_frames": str(self.frame_counts["rejected"]),
                      "dropped_frames": str(self.frame_counts["dropped"]),
                      "lost_frames": str(self.frame_counts["lost"]),
                      "stale_frames": str(self.frame_counts["stale"]),
                      "last_result": "" if last is None or last.result is None else
                      ("success" if last.result.success else last.result.message)}
        return values

    def publish_status(self) -> None:
        values = self.status_values()
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name=f"{self.get_name()}: planning",
                                  hardware_id=self.get_fully_qualified_name())
        if values["state"] == "planning":
            status.message = (f"job {values['job_id']} planning ({values['elapsed']} s, "
                              f"{values['iterations']} iterations, {values['trees']} trees)")
        else:
            status.message = "idle"
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        try:
            self._status_pub.publish(array)
        except Exception:  # noqa: BLE001 -- context already shut down
            pass

    # ------------------------------------------------------------------------------ shutdown
    def close(self, timeout: float = 1.5) -> bool:
        """Cancel the running job, finish the queued ones, join the worker. True when it is gone.

        A worker stuck past the timeout (one long C call) still releases its wait=true caller, so
        that no executor thread stays blocked."""
        gone = self.jobs.shutdown(timeout)
        stuck = self.jobs.current
        if not gone and stuck is not None:
            stuck.done.set()
        return gone


# ----------------------------------------------------------------------------------------------
# Process entry point

USAGE = """usage: planner_node [--ros-args -p NAME:=VALUE ... -r __node:=NAME]

Parameters:
""" + "\n".join(f"  {name} (default {s.default!r}{', read-only' if s.read_only else ''}"
                f"{f', {s.range[0]}..{s.range[1]}' if s.range else ''}): {s.description}"
                for name, s in PARAMETERS.items()) + "\n" + \
    "\n".join(f"  {name} (default {default!r}): {text}" for name, (default, text) in DESCRIPTION_PARAMETERS.items())


def main(argv: list[str] | None = None, exit_process: bool = True) -> int:
    """The planner_node process. With exit_process it ends with os._exit once the node is down: the
    interpreter's own teardown (freeing the pinocchio and coal models) took 0.75 s more, past the
    1 s a SIGINT or SIGTERM may take (2026-12-24)."""
    code = _serve(argv)
    if exit_process:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def _serve(argv: list[str] | None) -> int:
    argv = list(sys.argv if argv is None else argv)
    logger = rclpy.logging.get_logger(NODE_NAME)
    try:
        startup_args.check_before_init(argv)
        extra = rclpy.utilities.remove_ros_args(argv)[1:]
    except (ValueError, _rclpy.RCLError) as exc:   # rcl's "Failed to parse ROS arguments" is an RCLError
        print(f"planner_node: cannot start: {exc}", file=sys.stderr)
        return 2
    if extra:
        print(USAGE, file=sys.stderr if extra not in (["-h"], ["--help"]) else sys.stdout)
        return 0 if extra in (["-h"], ["--help"]) else 2
    # Own signal handling: on SIGINT/SIGTERM the context must stay up until the job is cancelled
    # and its result published.
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        try:
            node = PlannerNode(argv=argv)
        except StartupError as exc:
            logger.fatal(f"cannot start: {exc}")
            return 2
        logger = node.get_logger()
        executor = MultiThreadedExecutor(num_threads=node.executor_threads)
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        started = time.perf_counter()
        running = node.jobs.current
        logger.info("stopping: cancelling jobs" + (f" (job {running.id} in {running.cancel.phase or 'set-up'})"
                                                   if running is not None else ""))
        # Bounded so that the process ends within 1 s whatever a job does (it checks its cancel token
        # every few ms: tools/hostile_node.py measures it per phase).
        worker_gone = node.close(timeout=0.6)
        callbacks_done = executor.shutdown(timeout_sec=0.3)
        pool = getattr(executor, "_executor", None)   # rclpy never joins its thread pool itself
        if callbacks_done and pool is not None:
            pool.shutdown(wait=True)
        node.destroy_node()
        left = [t.name for t in threading.enumerate() if t is not threading.main_thread()]
        logger.info(f"stopped in {time.perf_counter() - started:.2f} s "
                    f"(worker {'joined' if worker_gone else 'STILL RUNNING'}; "
                    f"threads left: {', '.join(left) or 'none'})")
        return 0 if worker_gone else 1
    finally:
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)


if __name__ == "__main__":
    sys.exit(main())
