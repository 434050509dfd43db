"""`plan_client "<yaml request>"`: what `ros2 service call /planner_node/plan
demo_planner_msgs/srv/PlanFromDemonstration "<yaml>"` does, without the ros2 CLI.

    plan_client "{task: shelf_1, planner: demo_guided, wait: true}" [--service /planner_node/plan]
                [--timeout S] [--full] [--action]

Prints the response as YAML, the trajectory as its point count unless --full (a plan's points run
to hundreds of kilobytes). With `wait: false` it prints the job id and where its result will be.
--action sends the request as a goal of ~/plan_demonstration instead (`wait` does not apply): one
line per feedback message, Ctrl-C cancels the goal. Exit status: 0 accepted (and, with wait or
--action, solved); 1 refused or failed; 2 bad request text; 3 service not found or no answer in
time; 130 cancelled by Ctrl-C.

`PlanClient` is the same client as a class (used by `demo-planner demo` and the tests): one node on
its own executor, spun only while a call or a wait is in progress (no background thread).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from typing import Any

import rclpy
import rclpy.utilities
import yaml
from demo_planner_msgs.action import PlanDemonstration
from demo_planner_msgs.msg import PlanResult
from demo_planner_msgs.srv import PlanFromDemonstration
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.action import ActionClient
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger

from demo_planner_ros.bounded_yaml import YamlBoundError, load_yaml
from demo_planner_ros.ros.bag_play import SETTLE_S
from demo_planner_ros.ros.conversions import FieldError, message_to_data, set_message_fields
from demo_planner_ros.ros.qos import STATUS_QOS, service_qos

DEFAULT_SERVICE = "/planner_node/plan"
# Transient local: the node's latched last result reaches a client that subscribes after it; the
# depth keeps every result of a burst until the client reads them.
RESULT_QOS = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE,
                        durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)


class ServiceUnavailable(RuntimeError):
    """The service was not found, or did not answer in time."""


def request_from_yaml(text: str) -> PlanFromDemonstration.Request:
    """Request from YAML flow or block text (`{task: shelf_1, wait: true}`); FieldError if malformed."""
    try:
        values = load_yaml(text, "request") if text.strip() else {}
    except yaml.YAMLError as exc:
        raise FieldError(f"request is not valid YAML: {exc}") from None
    except YamlBoundError as exc:
        raise FieldError(str(exc)) from None
    return set_message_fields(PlanFromDemonstration.Request(), values or {}, "PlanFromDemonstration request")


def response_to_yaml(response: PlanFromDemonstration.Response | PlanDemonstration.Result, brief: bool = False) -> str:
    data = message_to_data(response)
    if brief:
        points = data["result"]["trajectory"]["points"]
        data["result"]["trajectory"]["points"] = f"<{len(points)} points>"
    return yaml.safe_dump(data, sort_keys=False, width=120)


def base_name(service: str) -> str:
    """/planner_node/plan -> /planner_node (the node's other interfaces sit next to its service)."""
    return service.rsplit("/", 1)[0] or "/"


class PlanClient:
    """Client of one planner node: ~/plan, ~/cancel, ~/clear_demonstration, and ~/status, ~/result."""

    def __init__(self, service: str = DEFAULT_SERVICE, context: Context | None = None,
                 node_name: str | None = None, action: bool = True):
        self._own_context = context is None
        if context is None:
            context = Context()
            rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
        self.context = context
        self.node = rclpy.create_node(node_name or f"plan_client_{os.getpid()}", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        base = base_name(service)
        self.service = service
        # A burst of requests from this client gets a burst of answers: the default depth (10) loses them.
        self._plan = self.node.create_client(PlanFromDemonstration, service, qos_profile=service_qos())
        # Without the action client (action=False) this client is no candidate owner of a goal, for
        # the node's client-gone check.
        self.action = ActionClient(self.node, PlanDemonstration, f"{base}/plan_demonstration") if action else None
        self._cancel = self.node.create_client(Trigger, f"{base}/cancel")
        self._clear = self.node.create_client(Trigger, f"{base}/clear_demonstration")
        self.statuses: list[dict[str, str]] = []
        self.results: list[PlanResult] = []
        self.node.create_subscription(DiagnosticArray, f"{base}/status", self._on_status, STATUS_QOS)
        self.node.create_subscription(PlanResult, f"{base}/result", self.results.append, RESULT_QOS)

    def _on_status(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self.statuses.append({kv.key: kv.value for kv in status.values})

    def close(self) -> None:
        if self.action is not None:
            self.action.destroy()
        self.executor.shutdown()
        self.node.destroy_node()
        if self._own_context:
            self.context.try_shutdown()

    def __enter__(self) -> PlanClient:
        return self

    def __exit__(self, *_: Any) -> None:
        self.close()

    # ------------------------------------------------------------------------------ calls
    def wait_for_service(self, timeout: float = 10.0) -> bool:
        """True once ~/plan (and its siblings, the action among them) are discovered, spinning meanwhile."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if (all(c.service_is_ready() for c in (self._plan, self._cancel, self._clear))
                    and (self.action is None or self.action.server_is_ready())):
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return False

    def _call(self, client: Any, request: Any, timeout: float) -> Any:
        started = time.monotonic()
        if not client.wait_for_service(timeout_sec=min(timeout, 10.0)):
            raise ServiceUnavailable(f"service {client.service_name} not found")
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=max(0.0, timeout - (time.monotonic() - started)))
        if not future.done():
            client.remove_pending_request(future)
            raise ServiceUnavailable(f"no answer from {client.service_name} within {timeout:g} s")
        return future.result()

    def plan(self, request: PlanFromDemonstration.Request | dict | None = None, timeout: float = 120.0,
             **fields: Any) -> PlanFromDemonstration.Response:
        """Call ~/plan with a request (message, mapping, or keyword fields)."""
        if not isinstance(request, PlanFromDemonstration.Request):
            request = set_message_fields(PlanFromDemonstration.Request(), {**(request or {}), **fields})
        return self._call(self._plan, request, timeout)

    def plan_async(self, request: PlanFromDemonstration.Request | dict | None = None, **fields: Any) -> Any:
        """Send a ~/plan request and return its rclpy Future (spin `executor` to complete it)."""
        if not isinstance(request, PlanFromDemonstration.Request):
            request = set_message_fields(PlanFromDemonstration.Request(), {**(request or {}), **fields})
        return self._plan.call_async(request)

    def send_goal_async(self, goal: PlanDemonstration.Goal | dict | None = None,
                        feedback_callback: Callable[[Any], None] | None = None, **fields: Any) -> Any:
        """Send a ~/plan_demonstration goal; the Future gives its ClientGoalHandle (spin `executor`)."""
        if not isinstance(goal, PlanDemonstration.Goal):
            goal = set_message_fields(PlanDemonstration.Goal(), {**(goal or {}), **fields})
        return self.action.send_goal_async(goal, feedback_callback=feedback_callback)

    def cancel(self, timeout: float = 5.0) -> Trigger.Response:
        return self._call(self._cancel, Trigger.Request(), timeout)

    def clear_demonstration(self, timeout: float = 5.0) -> Trigger.Response:
        return self._call(self._clear, Trigger.Request(), timeout)

    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Spin until condition() holds (True) or the timeout passes (False)."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() >= deadline:
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def wait_for_reader(self, publisher, timeout: float, settle: float = SETTLE_S) -> bool:
        """Spin until `publisher` has matched a reader (False after `timeout`), then `settle` more
        seconds: the reader may match the writer after the writer matched it, and a best-effort
        reader drops what comes before (`bag_play.SETTLE_S`)."""
        if not self.spin_until(lambda: publisher.get_subscription_count() > 0, timeout):
            return False
        settled = time.monotonic() + settle
        self.spin_until(lambda: time.monotonic() >= settled, settle + 1.0)
        return True

    def plan_goal(self, goal: PlanDemonstration.Goal, timeout: float,
                  on_feedback: Callable[[Any], None] | None = None) -> PlanDemonstration.Result:
        """Send a goal and wait for its result, calling on_feedback(feedback) meanwhile. Ctrl-C
        (KeyboardInterrupt) cancels the goal and waits for the node to end it, then re-raises."""
        if self.action is None or not self.action.wait_for_server(timeout_sec=min(timeout, 10.0)):
            raise ServiceUnavailable(f"action {base_name(self.service)}/plan_demonstration not found")
        deadline = time.monotonic() + timeout
        sent = self.action.send_goal_async(
            goal, feedback_callback=(lambda msg: on_feedback(msg.feedback)) if on_feedback else None)
        handle = None
        try:
            self.spin_until(sent.done, max(0.0, deadline - time.monotonic()))
            if not sent.done():
                raise ServiceUnavailable(f"goal not answered within {timeout:g} s")
            handle = sent.result()
            if not handle.accepted:
                return PlanDemonstration.Result(accepted=False, message="goal rejected by the node")
            finished = handle.get_result_async()
            if not self.spin_until(finished.done, max(0.0, deadline - time.monotonic())):
                raise ServiceUnavailable(f"no result within {timeout:g} s")
            return finished.result().result
        except KeyboardInterrupt:
            if handle is not None and handle.accepted:
                cancelling = handle.cancel_goal_async()
                self.spin_until(cancelling.done, 5.0)
            raise

    def result_of(self, job_id: int, timeout: float) -> PlanResult | None:
        """The ~/result message of a job, waiting for it up to `timeout`."""
        found = lambda: next((r for r in self.results if r.job_id == job_id), None)
        self.spin_until(lambda: found() is not None, timeout)
        return found()


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(prog="plan_client", description=__doc__.split("\n\n")[0])
    parser.add_argument("request", nargs="?", default="{}",
                        help='request fields as YAML, e.g. "{task: shelf_1, planner: keypoint, wait: true}"')
    parser.add_argument("--service", default=DEFAULT_SERVICE, help=f"service name (default {DEFAULT_SERVICE})")
    parser.add_argument("--timeout", type=float, default=None,
                        help="seconds to wait for the answer (default: max_planning_time + 30, or 120)")
    parser.add_argument("--full", action="store_true", help="print the trajectory's points, not only their count")
    parser.add_argument("--brief", action="store_true", help="the default: the trajectory's point count only")
    parser.add_argument("--action", action="store_true",
                        help="send it as a ~/plan_demonstration goal: feedback as it comes, Ctrl-C cancels")
    args = parser.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    try:
        request = request_from_yaml(args.request)
    except FieldError as exc:
        print(f"plan_client: error: {exc}", file=sys.stderr)
        return 2
    timeout = args.timeout or ((request.max_planning_time + 30.0) if request.max_planning_time > 0 else 120.0)
    if args.action:
        return _run_goal(args, request, timeout)
    print(f"requester: making request: {yaml.safe_dump(message_to_data(request), default_flow_style=True).strip()}")
    try:
        with PlanClient(args.service) as client:
            response = client.plan(request, timeout=timeout)
    except ServiceUnavailable as exc:
        print(f"plan_client: error: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        return 130
    if response.accepted and not request.wait:
        base = base_name(args.service)
        print(f"job {response.job_id}: {response.message}\n"
              f"its result will be on {base}/result (latched): ros2 topic echo --once {base}/result; "
              f"cancel it with: ros2 service call {base}/cancel std_srvs/srv/Trigger")
        return 0
    print("response:")
    print(response_to_yaml(response, brief=not args.full), end="")
    ok = response.accepted and (not request.wait or response.result.success)
    return 0 if ok else 1


def feedback_line(feedback: Any) -> str:
    """One line of a goal's feedback."""
    where = f", {feedback.queue_position} ahead" if feedback.state == "queued" else ""
    return (f"feedback: job {feedback.job_id} {feedback.state}{where}: {feedback.iterations} iterations, "
            f"{feedback.trees} trees, {feedback.nodes} nodes, {feedback.elapsed:.1f} s")


def _run_goal(args: argparse.Namespace, request: PlanFromDemonstration.Request, timeout: float) -> int:
    values = message_to_data(request)
    values.pop("wait")
    goal = set_message_fields(PlanDemonstration.Goal(), values, "PlanDemonstration goal")
    print(f"sending goal: {yaml.safe_dump(values, default_flow_style=True).strip()}", flush=True)
    try:
        with PlanClient(args.service) as client:
            result = client.plan_goal(goal, timeout, on_feedback=lambda f: print(feedback_line(f), flush=True))
    except ServiceUnavailable as exc:
        print(f"plan_client: error: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print("plan_client: cancelled the goal (Ctrl-C)", flush=True)
        return 130
    print("result:")
    print(response_to_yaml(result, brief=not args.full), end="")
    return 0 if result.accepted and result.result.success else 1


if __name__ == "__main__":
    sys.exit(main())
