"""The planner node: a thin ROS 2 layer over `planning.planner.plan`.

Interfaces (names relative to the node, default /planner_node):
  ~/plan                 demo_planner_msgs/srv/PlanFromDemonstration: checks the request, queues a job
  ~/cancel               std_srvs/Trigger: cancels the running job and empties the queue
  ~/clear_demonstration  std_srvs/Trigger: empties the demonstration frame buffer
  <demonstration_topic>  demo_planner_msgs/msg/DemoFrame in: bounded buffer of checked frames
  ~/result               demo_planner_msgs/msg/PlanResult of every job (success or not)
  ~/trajectory           trajectory_msgs/JointTrajectory of every solved job
  ~/status               diagnostic_msgs/DiagnosticArray, 1 Hz and at each job start and end
  ~/scene_markers        visualization_msgs/MarkerArray (transient local): furniture, objects, base
  ~/path_markers         visualization_msgs/MarkerArray (transient local): last plan's gripper path

Threading: one worker thread plans (jobs.JobQueue); the MultiThreadedExecutor keeps serving the
service, the subscription, cancel and status meanwhile. ~/plan is in a reentrant group so that a
wait=true call blocks one executor thread on the job's Event without holding up anything else.
SIGINT/SIGTERM: the running job is cancelled, the worker joined, the executor's threads stopped.
"""

from __future__ import annotations

import importlib.util
import math
import signal
import sys
import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
import rclpy.logging
import rclpy.utilities
from demo_planner_msgs.msg import DemoFrame, PlanResult
from demo_planner_msgs.srv import PlanFromDemonstration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.exceptions import ParameterException
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from demo_planner_ros.demonstration.mcap_io import FRAMES_TOPIC, frames_to_demonstration
from demo_planner_ros.planning.planner import PLANNERS, plan
from demo_planner_ros.ros.conversions import (FrameError, check_frame, failed_result, frame_from_msg,
                                              outcome_to_result)
from demo_planner_ros.ros.jobs import JobQueue, PlanJob, QueueFull
from demo_planner_ros.ros.markers import path_markers, scene_markers
from demo_planner_ros.scene.robots import robot_spec
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import ROBOT_PLATFORM, Task, load_task

NODE_NAME = "planner_node"
FRAME_QOS = QoSProfile(depth=1000, reliability=QoSReliabilityPolicy.RELIABLE,
                       durability=QoSDurabilityPolicy.VOLATILE, history=QoSHistoryPolicy.KEEP_LAST)
LATCHED_QOS = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                         durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
RESULT_QOS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
STATUS_PERIOD_S = 1.0
WARN_THROTTLE_S = 2.0
MAX_QUEUE_THREADS = 16        # executor threads for wait=true callers are capped at this (+ 4)

_P = ParameterType
# name -> (default, type, read-only after start, description)
PARAMETERS: dict[str, tuple[Any, int, bool, str]] = {
    "task": ("shelf_1", _P.PARAMETER_STRING, True,
             "Bundled task name or path to a task YAML; its scene is loaded at start-up. Requests "
             "with an empty task use it."),
    "robot": ("", _P.PARAMETER_STRING, True,
              "Robot for requests with an empty robot on this task; empty = the task's default robot."),
    "robot_pose_id": (0, _P.PARAMETER_INTEGER, True,
                      "Stored robot base pose loaded at start-up and used by requests whose "
                      "robot_pose_id is -1."),
    "planner": ("demo_guided", _P.PARAMETER_STRING, False,
                f"Planner for requests with an empty planner: {', '.join(PLANNERS)}."),
    "max_planning_time": (60.0, _P.PARAMETER_DOUBLE, False,
                          "Time limit in seconds (a float, e.g. 30.0) for requests whose "
                          "max_planning_time is 0."),
    "translation_noise": (0.2, _P.PARAMETER_DOUBLE, False,
                          "Sigma in metres of the demonstration-guided sampler's position noise."),
    "rotation_noise": (float(np.deg2rad(1.0)), _P.PARAMETER_DOUBLE, False,
                       "Sigma in radians (not degrees) of the guided sampler's rotation noise; "
                       "default 0.01745 rad = 1 degree."),
    "demonstration_topic": (FRAMES_TOPIC, _P.PARAMETER_STRING, True,
                            "Topic of demo_planner_msgs/msg/DemoFrame whose frames are buffered for "
                            "requests with an empty demonstration."),
    "frame_id": ("world", _P.PARAMETER_STRING, True,
                 "World frame: frames in another frame are refused; outputs are stamped with it."),
    "max_buffered_frames": (10000, _P.PARAMETER_INTEGER, True,
                            "Frames kept from the topic; the oldest are dropped (with a warning)."),
    "queue_size": (1, _P.PARAMETER_INTEGER, True,
                   "Jobs allowed to wait while one plans; further requests are refused."),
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


def check_tunable(name: str, value: Any) -> str | None:
    """Why a value of a runtime-settable parameter is refused, or None."""
    if name == "planner" and value not in PLANNERS:
        return f"planner must be one of {', '.join(PLANNERS)}, got {value!r}"
    if name == "max_planning_time" and not (math.isfinite(value) and value > 0):
        return f"max_planning_time must be > 0 s, got {value}"
    if name in ("translation_noise", "rotation_noise") and not (math.isfinite(value) and value >= 0):
        return f"{name} must be >= 0, got {value}"
    return None


def _hpp_available() -> bool:
    return importlib.util.find_spec("demo_planner_ros.baselines.hpp") is not None


class PlannerNode(Node):
    """See the module docstring. Raises StartupError when parameters or the task are unusable."""

    def __init__(self, node_name: str = NODE_NAME, **node_kwargs: Any):
        super().__init__(node_name, **node_kwargs)
        try:
            self._setup()
        except Exception:
            self.destroy_node()
            raise

    def _setup(self) -> None:
        self.config = self._declare_parameters()
        self._view_dir = self.declare_parameter("view_dir", "", ParameterDescriptor(
            name="view_dir", type=ParameterType.PARAMETER_STRING, read_only=True,
            description="Folder for one self-contained 3-D HTML page per solved job (job_<id>.html); "
                        "empty = none.")).value
        cfg = self.config
        try:
            self.task: Task = load_task(cfg.task)
            self.scene = Scene(self.task, cfg.robot or None, cfg.robot_pose_id)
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
        self._frames: deque = deque(maxlen=cfg.max_buffered_frames)
        self.frame_counts = {"received": 0, "rejected": 0, "dropped": 0}
        self._waiters = 0
        self.executor_threads = min(cfg.queue_size, MAX_QUEUE_THREADS) + 4
        self._max_waiters = self.executor_threads - 3   # keep threads for frames, status and cancel
        self._last_job: PlanJob | None = None
        self.timings: deque = deque(maxlen=100)          # per job: queue and response overheads (s)

        plan_group = ReentrantCallbackGroup()
        control_group = MutuallyExclusiveCallbackGroup()
        frames_group = MutuallyExclusiveCallbackGroup()
        status_group = MutuallyExclusiveCallbackGroup()
        self._result_pub = self.create_publisher(PlanResult, "~/result", RESULT_QOS)
        self._trajectory_pub = self.create_publisher(JointTrajectory, "~/trajectory", RESULT_QOS)
        self._status_pub = self.create_publisher(DiagnosticArray, "~/status", RESULT_QOS)
        self._scene_markers_pub = self.create_publisher(MarkerArray, "~/scene_markers", LATCHED_QOS)
        self._path_markers_pub = self.create_publisher(MarkerArray, "~/path_markers", LATCHED_QOS)
        self.create_subscription(DemoFrame, cfg.demonstration_topic, self._on_frame, FRAME_QOS,
                                 callback_group=frames_group)
        self.create_service(PlanFromDemonstration, "~/plan", self._on_plan, callback_group=plan_group)
        self.create_service(Trigger, "~/cancel", self._on_cancel, callback_group=control_group)
        self.create_service(Trigger, "~/clear_demonstration", self._on_clear, callback_group=control_group)
        self.create_timer(STATUS_PERIOD_S, self.publish_status, callback_group=status_group)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._scene_markers_pub.publish(scene_markers(self.scene, cfg.frame_id, self.get_clock().now().to_msg()))
        self.jobs = JobQueue(self._run_job, self._finish_job, cfg.queue_size)
        self.get_logger().info(
            f"ready: task {self.task.name}, robot {self.robot_name} pose {cfg.robot_pose_id}, planner "
            f"{cfg.planner}, frames from {self.resolve_topic_name(cfg.demonstration_topic)}, "
            f"service {self.resolve_service_name('~/plan')}")

    # ------------------------------------------------------------------------------ parameters
    def _declare_parameters(self) -> NodeConfig:
        values = {}
        for name, (default, kind, read_only, description) in PARAMETERS.items():
            descriptor = ParameterDescriptor(name=name, type=kind, description=description, read_only=read_only)
            try:
                values[name] = self.declare_parameter(name, default, descriptor).value
            except ParameterException as exc:
                raise StartupError(f"parameter {name}: {exc}") from None
        problems = [why for name, value in values.items() if (why := check_tunable(name, value))]
        if values["robot_pose_id"] < 0:
            problems.append(f"robot_pose_id must be >= 0, got {values['robot_pose_id']}")
        if values["max_buffered_frames"] < 1:
            problems.append(f"max_buffered_frames must be >= 1, got {values['max_buffered_frames']}")
        if values["queue_size"] < 0:
            problems.append(f"queue_size must be >= 0, got {values['queue_size']}")
        if not values["frame_id"]:
            problems.append("frame_id must not be empty")
        if values["planner"] == "hpp" and not _hpp_available():
            problems.append("planner hpp is not available (demo_planner_ros.baselines.hpp is missing)")
        if problems:
            raise StartupError("; ".join(problems))
        return NodeConfig(**values)

    def _on_set_parameters(self, params: list) -> SetParametersResult:
        for p in params:
            why = check_tunable(p.name, p.value)
            if why:
                return SetParametersResult(successful=False, reason=why)
        return SetParametersResult(successful=True)

    def _tunable(self, name: str) -> Any:
        return self.get_parameter(name).value

    # ------------------------------------------------------------------------------ frames
    def _on_frame(self, msg: DemoFrame) -> None:
        counts = self.frame_counts
        stamp = None
        if msg.header.stamp.sec == 0 and msg.header.stamp.nanosec == 0:
            stamp = self.get_clock().now().nanoseconds * 1e-9   # unstamped: arrival time
        try:
            frame = frame_from_msg(msg, stamp)
            check_frame(frame, self._known_ids, self.config.frame_id)
        except FrameError as exc:
            with self._lock:
                counts["received"] += 1
                counts["rejected"] += 1
                rejected = counts["rejected"]
            self.get_logger().warning(f"demonstration frame refused ({rejected} so far): {exc}",
                                      throttle_duration_sec=WARN_THROTTLE_S)
            return
        with self._lock:
            counts["received"] += 1
            full = len(self._frames) == self._frames.maxlen
            if full:
                counts["dropped"] += 1
            self._frames.append(frame)
            dropped = counts["dropped"]
        if full:
            self.get_logger().warning(
                f"demonstration buffer full ({self._frames.maxlen} frames): dropping the oldest "
                f"({dropped} so far; call ~/clear_demonstration between demonstrations)",
                throttle_duration_sec=WARN_THROTTLE_S)

    def buffered_frames(self) -> int:
        with self._lock:
            return len(self._frames)

    def _on_clear(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            n = len(self._frames)
            self._frames.clear()
        response.success = True
        response.message = f"cleared {n} demonstration frame(s)"
        self.get_logger().info(response.message)
        return response

    # ------------------------------------------------------------------------------ requests
    def make_job(self, request: PlanFromDemonstration.Request) -> PlanJob:
        """The job a request asks for, with every default resolved; RequestError if refused."""
        cfg = self.config
        task_name = request.task.strip()
        same_task = not task_name or task_name == cfg.task
        try:
            task = self.task if same_task else load_task(task_name)
        except ValueError as exc:
            raise RequestError(str(exc)) from None
        robot = request.robot.strip() or ((cfg.robot or task.default_robot) if same_task else task.default_robot)
        try:
            robot = robot_spec(robot).name
            poses = task.base_poses(robot)
        except ValueError as exc:
            raise RequestError(str(exc)) from None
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
            raise RequestError(f"unknown planner {planner!r} (planners: {', '.join(PLANNERS)})")
        if planner == "hpp" and not _hpp_available():
            raise RequestError("planner hpp is not available in this installation")
        max_time = float(request.max_planning_time)
        if not math.isfinite(max_time) or max_time < 0:
            raise RequestError(f"max_planning_time must be >= 0 s (0 = the node's default), got {max_time}")
        if max_time == 0:
            max_time = float(self._tunable("max_planning_time"))

        job = PlanJob(id=0, task=str(task.source or task_name), robot=robot, robot_pose_id=pose_id,
                      planner=planner, seed=int(request.seed), max_planning_time=max_time,
                      max_iterations=int(request.max_iterations), wait=bool(request.wait),
                      params={"translation_noise": float(self._tunable("translation_noise")),
                              "rotation_noise": float(self._tunable("rotation_noise"))})
        bag = request.demonstration.strip()
        if bag:
            path = Path(bag).expanduser()
            if not path.exists():
                raise RequestError(f"demonstration bag {bag} not found")
            job.demonstration, job.source = str(path), f"bag {path}"
            return job
        with self._lock:
            frames = list(self._frames)
        topic = self.resolve_topic_name(cfg.demonstration_topic)
        if frames:
            job.frames, job.source = frames, f"{len(frames)} frame(s) from {topic}"
        elif task.demonstration is not None and Path(task.demonstration).exists():
            job.source = f"the task's bag {task.demonstration}"
        elif planner == "demo_guided":
            raise RequestError(f"planner demo_guided needs a demonstration: no frames received on {topic} "
                               f"and task {task.name} has no bag; replay one (bag_play) or give "
                               "demonstration: <bag path>")
        else:
            job.source = f"the placements of task {task.name} (no demonstration)"
        return job

    def _on_plan(self, request: PlanFromDemonstration.Request,
                 response: PlanFromDemonstration.Response) -> PlanFromDemonstration.Response:
        received = time.perf_counter()
        try:
            job = self.make_job(request)
            job.received = received
            with self._lock:
                if job.wait and self._waiters >= self._max_waiters:
                    raise RequestError(f"{self._waiters} requests already wait for their result; "
                                       "send this one with wait: false")
                job.id = self.jobs.next_id()
                position = self.jobs.submit(job)
                if job.wait:
                    self._waiters += 1
        except (RequestError, QueueFull) as exc:
            response.accepted = False
            response.message = str(exc)
            self.get_logger().warning(f"plan request refused: {exc}")
            return response
        response.accepted = True
        response.job_id = job.id
        where = "started" if position == 0 else f"queued behind {position} job(s)"
        response.message = (f"job {job.id} {where}: {job.planner} on {Path(job.task).stem} ({job.robot} pose "
                            f"{job.robot_pose_id}), demonstration: {job.source}")
        self.get_logger().info(response.message)
        if job.wait:
            try:
                job.done.wait()
            finally:
                with self._lock:
                    self._waiters -= 1
            response.result = job.result or failed_result(
                job.id, job.planner, "the node shut down before the job finished", job.elapsed(),
                self.config.frame_id)
            self._record_response(job)
        return response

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
            parts.append(f"cancelled job {running.id}")
        if dropped:
            parts.append(f"dropped queued job(s) {', '.join(str(j.id) for j in dropped)}")
        response.success = bool(parts)
        response.message = " and ".join(parts) if parts else "nothing to cancel: no job is planning or queued"
        self.get_logger().info(response.message)
        return response

    # ------------------------------------------------------------------------------ worker side
    def _run_job(self, job: PlanJob) -> None:
        self.publish_status()
        demonstration = job.demonstration
        try:
            if job.frames is not None:
                demonstration = frames_to_demonstration(
                    job.frames, metadata={"source": self.config.demonstration_topic})
            job.outcome = plan(job.task, robot=job.robot, robot_pose_id=job.robot_pose_id,
                               demonstration=demonstration, planner=job.planner, seed=job.seed,
                               max_planning_time=job.max_planning_time, max_iterations=job.max_iterations,
                               params=job.params, progress=lambda p: setattr(job, "progress", p),
                               cancel=job.cancel)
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
            result = outcome_to_result(job.id, outcome, frame_id, stamp)
            if job.cancel.cancelled and not outcome.success:
                result.message = "cancelled"
            elif outcome.warnings:
                result.message += "; warnings: " + "; ".join(outcome.warnings)
        else:
            result = failed_result(job.id, job.planner, job.error or "failed", job.elapsed(), frame_id)
        job.result = result
        self._last_job = job
        self._result_pub.publish(result)
        if result.success:
            self._trajectory_pub.publish(result.trajectory)
        job.done.set()   # a wait=true caller answers now; markers (FK over the path) can follow
        if result.success:
            self._publish_path_markers(job, result, stamp)
            if self._view_dir:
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
                      "job_id": str(shown.id) if shown else "",
                      "planner": shown.planner if shown else "",
                      "task": Path(shown.task).stem if shown else "",
                      "iterations": str(progress.iterations if progress else 0),
                      "trees": str(progress.trees if progress else 0),
                      "nodes": str(progress.nodes if progress else 0),
                      "elapsed": f"{shown.elapsed():.2f}" if shown else "0.00",
                      "queued": str(len(self.jobs.pending())),
                      "buffered_frames": str(len(self._frames)),
                      "rejected_frames": str(self.frame_counts["rejected"]),
                      "dropped_frames": str(self.frame_counts["dropped"]),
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

USAGE = f"""usage: planner_node [--ros-args -p NAME:=VALUE ... -r __node:=NAME]

Parameters:
""" + "\n".join(f"  {name} (default {default!r}{', read-only' if ro else ''}): {desc}"
                for name, (default, _, ro, desc) in PARAMETERS.items())


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    extra = rclpy.utilities.remove_ros_args(argv)[1:]
    if extra:
        print(USAGE, file=sys.stderr if extra not in (["-h"], ["--help"]) else sys.stdout)
        return 0 if extra in (["-h"], ["--help"]) else 2
    # Own signal handling: on SIGINT/SIGTERM the context must stay up until the job is cancelled
    # and its result published.
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    logger = rclpy.logging.get_logger(NODE_NAME)
    try:
        try:
            node = PlannerNode()
        except StartupError as exc:
            logger.fatal(f"cannot start: {exc}")
            return 2
        logger = node.get_logger()
        executor = MultiThreadedExecutor(num_threads=node.executor_threads)
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        started = time.perf_counter()
        logger.info("stopping: cancelling jobs")
        worker_gone = node.close()
        callbacks_done = executor.shutdown(timeout_sec=1.0)
        pool = getattr(executor, "_executor", None)   # rclpy never joins its thread pool itself
        if callbacks_done and pool is not None:
            pool.shutdown(wait=True)
        node.destroy_node()
        left = [t.name for t in threading.enumerate() if t is not threading.main_thread()]
        logger.info(f"stopped in {time.perf_counter() - started:.2f} s "
                    f"(worker {'joined' if worker_gone else 'STILL RUNNING'}; threads left: {', '.join(left) or 'none'})")
        return 0 if worker_gone else 1
    finally:
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)


if __name__ == "__main__":
    sys.exit(main())
