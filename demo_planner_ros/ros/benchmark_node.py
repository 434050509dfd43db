"""`benchmark_node`: the benchmark sweep of `demo-planner bench` as a ROS 2 node.

Parameters (sweep syntax as on the command line):
  tasks, robots, planners (comma lists), poses, seeds (ranges "0-9", "1,3,5-7"), max_time (s per run),
  grace (s past max_time before a run's process is killed), workers, out (folder of results.jsonl),
  resume, planner_params ("name=value,..."), run_on_start,
  use_service (plan through a running planner_node's service instead of in job processes),
  planner_service (default /planner_node/plan), service_wait (s to wait for that service).
Interfaces:
  ~/run       std_srvs/Trigger             start the sweep (refused while one runs)
  ~/progress  diagnostic_msgs/DiagnosticArray   while running: done/total, solved, ETA, last run
  ~/summary   std_msgs/String              JSON summary when a sweep ends (latched: transient local)
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from std_srvs.srv import Trigger

from demo_planner_ros.benchmark.executors import LocalExecutor
from demo_planner_ros.benchmark.progress import format_duration
from demo_planner_ros.benchmark.records import (
    STATUS_ERROR,
    STATUS_TIMEOUT,
    RunSpec,
    failure_record,
    make_record,
    read_results,
)
from demo_planner_ros.benchmark.runner import SweepConfig, expand, run_sweep, summarize
from demo_planner_ros.planning.api import parse_overrides

PARAMETER_DESCRIPTIONS = {
    "tasks": "Comma list of bundled task names or task YAML paths to sweep.",
    "robots": "Comma list of robots (panda, ur5, iiwa, kmr_iiwa); a task lacking one skips it.",
    "planners": "Comma list of planners: demo_guided, keypoint, hpp.",
    "poses": "Robot base pose indices: a range '0-9', a list '1,3,5-7' or one integer.",
    "seeds": "Seeds per run: a range '1-10', a list '1,3,5-7' or one integer.",
    "max_time": "Time limit of one run in seconds.",
    "grace": "Seconds past max_time before a run's process is killed and recorded as a timeout.",
    "workers": "Runs in parallel, each in a job process of its own.",
    "out": "Folder of results.jsonl (and the sweep's config).",
    "resume": "true: skip runs already in out/results.jsonl; false: refuse a folder that has results.",
    "planner_params": "Planner parameter overrides, 'name=value,...' (e.g. translation_noise=0.1).",
    "run_on_start": "true: start the sweep when the node starts, without calling ~/run.",
    "use_service": "true: plan through a running planner_node's service instead of job processes.",
    "planner_service": "The planner_node service used with use_service.",
    "service_wait": "Seconds to wait for planner_service to appear before a run is recorded as an error.",
}

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class ServiceExecutor:
    """Runs each spec through a planner_node's PlanFromDemonstration service (wait=true), one at a
    time, to measure the service end to end. The node that owns the client must be spinning in another
    thread (the sweep thread only waits)."""

    def __init__(self, node: Node, service: str, wait_for_service: float = 10.0) -> None:
        from demo_planner_msgs.srv import PlanFromDemonstration

        self._srv_type = PlanFromDemonstration
        self.service = service
        self.wait_for_service = wait_for_service
        self.client = node.create_client(PlanFromDemonstration, service, callback_group=ReentrantCallbackGroup())
        self._closed = threading.Event()

    def run(self, specs: Iterable[RunSpec]) -> Iterator[dict[str, Any]]:
        for spec in specs:
            if self._closed.is_set():
                return
            yield self._call(spec)

    def _call(self, spec: RunSpec) -> dict[str, Any]:
        start = time.perf_counter()
        if not self.client.wait_for_service(timeout_sec=self.wait_for_service):
            return failure_record(spec, STATUS_ERROR, f"planner service {self.service} not available", 0.0)
        request = self._srv_type.Request(task=spec.task, demonstration="", robot=spec.robot,
                                         robot_pose_id=spec.robot_pose_id, planner=spec.planner, seed=spec.seed,
                                         max_planning_time=float(spec.max_time), max_iterations=0, wait=True)
        future = self.client.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(spec.max_time + spec.grace):
            self.client.remove_pending_request(future)
            elapsed = time.perf_counter() - start
            return failure_record(spec, STATUS_TIMEOUT, f"no answer from {self.service} within "
                                  f"{spec.max_time:g} s + grace {spec.grace:g} s", elapsed)
        elapsed = time.perf_counter() - start
        response = future.result()
        if response is None or not response.accepted:
            why = response.message if response is not None else "no response"
            return failure_record(spec, STATUS_ERROR, f"refused by {self.service}: {why}", elapsed)
        r = response.result
        return make_record(spec, success=r.success, planning_time=r.planning_time, iterations=r.iterations,
                           path_length=r.path_length, num_grasps=r.num_grasps, message=r.message,
                           num_trees=r.num_trees, wall_time=round(elapsed, 3), job_id=int(response.job_id),
                           via="service")

    def close(self) -> None:
        self._closed.set()


def _parse_params(text: str) -> dict[str, str]:
    return parse_overrides([item for item in text.split(",") if item.strip()], "planner_params:")


class BenchmarkNode(Node):
    def __init__(self, node_name: str = "benchmark_node", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        defaults = {"tasks": "shelf_1,shelf_2,shelf_3,tunnel,waiter", "robots": "panda,ur5,iiwa,kmr_iiwa",
                    "planners": "demo_guided,keypoint,hpp", "poses": "0-9", "seeds": "1-10", "max_time": 180.0,
                    "grace": 20.0, "workers": 1, "out": "benchmark_results", "resume": False,
                    "planner_params": "", "run_on_start": False, "use_service": False,
                    "planner_service": "/planner_node/plan", "service_wait": 10.0}
        # Dynamic typing: `-p seeds:=3` arrives as an integer, `-p poses:=[0,2]` as an array and
        # `-p max_time:=10` as an integer; `_param` converts to the default's type.
        self._defaults = defaults
        for name, value in defaults.items():
            self.declare_parameter(name, value, ParameterDescriptor(
                name=name, description=PARAMETER_DESCRIPTIONS[name], dynamic_typing=True))
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._running = False     # set by start(), cleared by the sweep thread before ~/summary
        self._stop = threading.Event()
        self._executor = None
        self._state: dict[str, Any] = {}
        group = ReentrantCallbackGroup()
        self._progress_pub = self.create_publisher(DiagnosticArray, "~/progress", 10)
        self._summary_pub = self.create_publisher(String, "~/summary", LATCHED)
        self.create_service(Trigger, "~/run", self._on_run, callback_group=group)
        self._timer = self.create_timer(1.0, self._publish_progress, callback_group=group)
        if self.get_parameter("run_on_start").value:
            ok, message = self.start()
            (self.get_logger().info if ok else self.get_logger().error)(message)

    @property
    def running(self) -> bool:
        return self._running

    def _param(self, name: str) -> Any:
        value = self.get_parameter(name).value
        kind = type(self._defaults[name])
        if kind is str and isinstance(value, (list, tuple)) or (kind is str and hasattr(value, "tolist")):
            return ",".join(str(v) for v in value)
        if kind is bool and isinstance(value, str):
            return value.strip().lower() in ("1", "true", "yes")
        try:
            return kind(value)
        except (TypeError, ValueError):
            raise ValueError(f"parameter {name}: expected {kind.__name__}, got {value!r}") from None

    def start(self) -> tuple[bool, str]:
        """Start a sweep from the current parameters; (accepted, message)."""
        with self._lock:
            if self.running:
                return False, "a sweep is already running"
            try:
                p = {name: self._param(name) for name in self._defaults}
                params = _parse_params(p["planner_params"])
                config = SweepConfig.parse(p["tasks"], p["robots"], p["planners"], p["poses"], p["seeds"],
                                           p["max_time"], p["grace"], params)
                notes: list[str] = []
                specs = expand(config, notes)
                if p["use_service"] and params:
                    raise ValueError("planner_params cannot be sent through the planner service")
                executor = (ServiceExecutor(self, p["planner_service"], p["service_wait"]) if p["use_service"]
                            else LocalExecutor(p["workers"]))
            except ValueError as exc:
                return False, f"bad sweep parameters: {exc}"
            if not specs:
                return False, "the sweep has no valid runs: " + "; ".join(notes)
            out = Path(p["out"]).expanduser()
            existing = read_results(out)
            if existing and not p["resume"]:
                return False, (f"{out}/results.jsonl already holds {len(existing)} runs: set resume to "
                               "continue it or choose another out folder")
            for note in notes:
                self.get_logger().info(f"note: {note}")
            self._executor = executor
            self._stop.clear()
            self._state = {"total": len(specs), "done": 0, "solved": 0, "failed": 0, "start": time.monotonic(),
                           "last": "", "out": str(out), "notes": notes, "todo": len(specs)}
            self._thread = threading.Thread(target=self._sweep, args=(specs, config, out, p["resume"]),
                                            name="benchmark-sweep", daemon=True)
            self._running = True
            self._thread.start()
            via = f"service {p['planner_service']}" if p["use_service"] else "job processes"
            return True, f"started {len(specs)} runs via {via}, results in {out}/results.jsonl"

    def _on_run(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = self.start()
        return response

    def _on_record(self, record: dict[str, Any]) -> None:
        s = self._state
        s["done"] += 1
        s["solved" if record["success"] else "failed"] += 1
        s["last"] = (f"{record['task']}/{record['robot']}/pose {record['robot_pose_id']}/seed {record['seed']}/"
                     f"{record['planner']}: {'solved' if record['success'] else 'failed'} "
                     f"({record['planning_time']:.2f} s)")
        self._publish_progress(force=True)

    def _publish_progress(self, force: bool = False) -> None:
        if not (force or self.running) or not self._state:
            return
        s = self._state
        elapsed = time.monotonic() - s["start"]
        todo = s["todo"]
        eta = elapsed / s["done"] * (todo - s["done"]) if s["done"] else None
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name=f"{self.get_name()}: sweep",
                                  hardware_id=s["out"],
                                  message=f"{s['done']}/{todo} runs, {s['solved']} solved")
        values = {"done": s["done"], "total": todo, "solved": s["solved"], "failed": s["failed"],
                  "elapsed_s": round(elapsed, 1), "eta": format_duration(eta) if eta is not None else "?",
                  "last_run": s["last"]}
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._progress_pub.publish(msg)

    def _sweep(self, specs: list[RunSpec], config: SweepConfig, out: Path, resume: bool) -> None:
        summary: dict[str, Any] = {"out": str(out), "results": str(out / "results.jsonl"), "runs": len(specs)}
        try:
            result = run_sweep(specs, out, self._executor, resume=resume, on_record=self._on_record,
                               config=config, should_stop=self._stop.is_set)
            self._state["todo"] = len(specs) - result.skipped_done
            summary.update(summarize(result.records))
            summary.update({"runs": len(specs), "ran": len(result.records), "skipped_done": result.skipped_done,
                            "interrupted": result.interrupted, "notes": self._state.get("notes", [])})
        except Exception as exc:  # noqa: BLE001 - a broken sweep must still say so on ~/summary
            self.get_logger().error(f"sweep failed: {exc}")
            summary["error"] = f"{type(exc).__name__}: {exc}"
        finally:
            self._executor.close()
        summary["wall_time_s"] = round(time.monotonic() - self._state["start"], 2)
        with self._lock:
            self._running = False
        self._summary_pub.publish(String(data=json.dumps(summary)))
        self.get_logger().info(f"sweep done: {summary.get('solved', 0)}/{summary.get('ran', 0)} solved -> "
                               f"{summary['results']}")

    def stop(self, timeout: float = 10.0) -> None:
        """Stop a running sweep: jobs still running are killed, records so far stay."""
        self._stop.set()
        if self._executor is not None:
            self._executor.close()
        if self._thread is not None:
            self._thread.join(timeout)

    def destroy_node(self) -> None:
        self.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor

    rclpy.init(args=args)
    node = BenchmarkNode()
    executor = MultiThreadedExecutor(num_threads=2)
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
