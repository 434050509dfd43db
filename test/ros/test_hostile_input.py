"""planner_node under hostile input and load, over real DDS (issue 12): path fields that are not
regular files, a 100-request burst, a frame flood, refused and best-effort frames, the
PlanDemonstration action (feedback, per-goal cancel, a client that leaves), parameter ranges,
latched outputs, arm-only trajectories, a second node of the same name; the CLI's argument checks.

One node serves the whole module (it starts once); each test leaves it idle with an empty buffer.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from action_msgs.msg import GoalStatus
from demo_planner_msgs.action import PlanDemonstration
from demo_planner_msgs.msg import DemoFrame, PlanResult
from demo_planner_msgs.srv import PlanFromDemonstration
from geometry_msgs.msg import Pose
from rcl_interfaces.msg import ParameterType
from rclpy.action import ActionClient
from rclpy.logging import LoggingSeverity
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
from trajectory_msgs.msg import JointTrajectory

from demo_planner_ros.demonstration.mcap_io import read_demonstration_bag
from demo_planner_ros.input_files import MAX_BAG_BYTES
from demo_planner_ros.ros.conversions import frame_to_msg
from demo_planner_ros.ros.plan_client import PlanClient
from demo_planner_ros.ros.planner_node import PlannerNode, StartupError
from demo_planner_ros.scene.task import load_task
from ros_harness import TIMEOUT_S, ServedNode, unique_suffix

LATCHED = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE, durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
SHELF_BAG = load_task("shelf_1").demonstration
FINGERS = {"panda_finger_joint1", "panda_finger_joint2"}


class Served(ServedNode):
    """The node with a service-only PlanClient (no action client here: a goal's client is any action
    client present when it began), its log silenced, and a queue of 4."""

    def __init__(self, context, **params):
        super().__init__(context, "hostile", LoggingSeverity.FATAL, action=False, **{"queue_size": 4, **params})

    def action_client(self) -> ActionClient:
        client = ActionClient(self.client.node, PlanDemonstration, f"/{self.name}/plan_demonstration")
        assert client.wait_for_server(TIMEOUT_S)
        return client

    def serves(self) -> bool:
        """The node still answers a valid request with a solved plan."""
        response = self.client.plan(task="shelf_1", planner="keypoint", seed=1, wait=True, timeout=30)
        return response.accepted and response.result.success


@pytest.fixture(scope="module")
def served(ros_module_domain):
    node = Served(ros_module_domain)
    yield node
    node.close()


@pytest.fixture(autouse=True)
def _idle_and_clear(request):
    yield
    if "served" in request.fixturenames:
        served = request.getfixturevalue("served")
        served.client.cancel()
        served.client.clear_demonstration()


def _wait_until_quiet(served: Served, quiet: float = 0.5, timeout: float = 30.0) -> None:
    """Until no frame has been taken or reported lost for `quiet` seconds (a flood drained)."""
    counts = served.node.frame_counts
    last, since = None, time.monotonic()
    deadline = since + timeout
    while time.monotonic() < deadline:
        now = counts["received"] + counts["lost"]
        if now != last:
            last, since = now, time.monotonic()
        elif time.monotonic() - since >= quiet:
            return
        served.client.spin_until(lambda: False, 0.05)


def _spin_until_done(client: PlanClient, futures: list, timeout: float) -> bool:
    return client.spin_until(lambda: all(f.done() for f in futures), timeout)


# --------------------------------------------------------------------------------------------
# Path fields


@pytest.fixture(scope="module")
def hostile_paths(tmp_path_factory) -> dict[str, str]:
    folder = tmp_path_factory.mktemp("hostile")
    fifo = folder / "fifo.mcap"
    os.mkfifo(fifo)
    huge = folder / "huge.mcap"
    with open(huge, "wb") as f:                 # sparse: no disk space, but st_size over the bound
        f.truncate(MAX_BAG_BYTES + 1)
    (folder / "empty_dir").mkdir()
    return {"long name": "/tmp/" + "x" * 300 + ".mcap", "directory": str(folder / "empty_dir"),
            "/dev/zero": "/dev/zero", "FIFO": str(fifo), "huge file": str(huge),
            "missing": str(folder / "missing.mcap")}


EXPECTED_REASON = {"long name": "305 bytes long (at most 255)", "directory": "is a directory",
                   "/dev/zero": "is a character device", "FIFO": "is a FIFO", "huge file": "MiB bound",
                   "missing": "not found"}


@pytest.mark.parametrize("field", ["task", "demonstration"])
def test_path_fields_refuse_what_is_not_a_regular_file(served: Served, hostile_paths: dict, field: str) -> None:
    for case, path in hostile_paths.items():
        # A node that read /dev/zero or opened the FIFO would not answer within the call's 10 s.
        response = served.client.plan({field: path}, wait=True, timeout=10)
        assert not response.accepted, (case, response.message)
        assert response.message.startswith(f"{field}:"), (case, response.message)
        assert EXPECTED_REASON[case] in response.message, (case, response.message)   # refused before reading
    assert served.serves()


@pytest.mark.timeout(10)   # a reader that waited for a writer would block here for good
def test_a_fifo_swapped_in_after_the_check_does_not_block_the_reader(tmp_path: Path) -> None:
    # The worker reads through input_files too: a FIFO in the place of the bag is refused, not waited on.
    fifo = tmp_path / "late.mcap"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match="FIFO"):
        read_demonstration_bag(fifo)


def test_action_goal_refusal_names_the_field(served: Served, hostile_paths: dict) -> None:
    client = served.action_client()
    try:
        goal = client.send_goal_async(PlanDemonstration.Goal(demonstration=hostile_paths["FIFO"]))
        assert _spin_until_done(served.client, [goal], TIMEOUT_S)
        result = goal.result().get_result_async()
        assert _spin_until_done(served.client, [result], TIMEOUT_S)
        answer = result.result()
        assert answer.status == GoalStatus.STATUS_ABORTED
        assert not answer.result.accepted and answer.result.message.startswith("demonstration:")
        assert "is a FIFO" in answer.result.message
    finally:
        client.destroy()


# --------------------------------------------------------------------------------------------
# Load


def test_a_burst_of_100_requests_is_answered_in_full(served: Served) -> None:
    client = served.client
    # Each job runs its whole 3 s (the blocked tunnel cannot be solved), longer than the burst takes to be
    # answered, so none finishes and frees a place in the queue meanwhile: with 50-iteration jobs one
    # did on a 3-5x slower machine (6 accepted, 2026-12-17).
    futures = [client.plan_async(task=str(BLOCKED_TASK), planner="keypoint", seed=i, max_planning_time=3.0,
                                 wait=False) for i in range(100)]
    assert _spin_until_done(client, futures, 30.0), f"{sum(not f.done() for f in futures)} of 100 unanswered"
    responses = [f.result() for f in futures]
    accepted = [r for r in responses if r.accepted]
    refused = [r for r in responses if not r.accepted]
    print(f"\nburst of 100 (wait=false): {len(accepted)} accepted, {len(refused)} refused, 0 lost")
    assert 1 <= len(accepted) <= 1 + served.node.config.queue_size
    assert all("queue full" in r.message for r in refused)
    # Every accepted job reports on ~/result.
    assert all(client.result_of(r.job_id, 30.0) is not None for r in accepted)

    # wait=true callers: as many as there are threads for them wait; the others are refused at once.
    futures = [client.plan_async(task="shelf_1", planner="keypoint", seed=i, wait=True) for i in range(100)]
    assert _spin_until_done(client, futures, 60.0), f"{sum(not f.done() for f in futures)} of 100 unanswered"
    responses = [f.result() for f in futures]
    solved = [r for r in responses if r.accepted and r.result.success]
    assert solved and all(r.accepted == r.result.success for r in responses)
    assert all("queue full" in r.message or "already wait" in r.message for r in responses if not r.accepted)
    assert served.serves()


def test_a_frame_flood_is_bounded_and_the_node_keeps_serving(ros_domain) -> None:
    under = Served(ros_domain, max_buffered_frames=200)
    try:
        publisher = under.client.node.create_publisher(DemoFrame, under.topic, qos_profile_sensor_data)
        assert under.client.wait_for_reader(publisher, TIMEOUT_S)
        frame = DemoFrame(object_ids=["cracker_box"], poses=[Pose()], grasped=[False])
        frame.header.frame_id = "world"
        # Bursts as fast as Python publishes, until the node has taken in twice its bound. Best-effort
        # DDS drops part of a burst on a loaded machine (CI once received 171 of 3000), so the count of
        # bursts is not fixed; the bound must hold however many arrive.
        sent = 0
        deadline = time.monotonic() + TIMEOUT_S
        while under.node.frame_counts["received"] <= 400 and time.monotonic() < deadline:
            for _ in range(500):
                frame.header.stamp.sec, frame.header.stamp.nanosec = divmod(sent * 10_000_000, 1_000_000_000)
                publisher.publish(frame)
                sent += 1
            time.sleep(0.05)
        response = under.client.plan(planner="keypoint", task="shelf_1", demonstration=str(SHELF_BAG),
                                     wait=True, timeout=30)
        assert response.accepted and response.result.success, response.message
        counts = under.node.frame_counts
        assert counts["received"] > 400, (counts, sent)
        assert under.node.buffered_frames() <= 200
        assert counts["dropped"] == counts["received"] - under.node.buffered_frames()
    finally:
        under.close()


def test_frames_published_before_a_clear_never_reach_a_later_plan(served: Served) -> None:
    """The clear race: 960 frames published, ~/clear_demonstration called at once. Frames still in
    the reader's queue when the clear is answered are taken after it (they were 946-953 of 960 and the
    next plan's demonstration, 2026-12-24): they must be stale, not buffered."""
    publisher = served.client.node.create_publisher(DemoFrame, served.topic, 1000)     # reliable
    assert served.client.wait_for_reader(publisher, TIMEOUT_S)
    frames = _bag_frames()
    before = dict(served.node.frame_counts)
    for k in range(960):
        publisher.publish(frames[k % len(frames)])
    cleared = served.client.clear_demonstration()
    assert cleared.success
    counts = served.node.frame_counts

    def accounted() -> int:     # frames taken or reported lost since the burst began
        return counts["received"] + counts["lost"] - before.get("received", 0) - before.get("lost", 0)
    assert served.client.spin_until(lambda: accounted() >= 960, TIMEOUT_S), dict(counts)
    stale = counts["stale"] - before.get("stale", 0)
    print(f"\nclear race: {cleared.message!r}; then {stale} stale frames taken, "
          f"{served.node.buffered_frames()} buffered")
    assert served.node.buffered_frames() == 0
    response = served.client.plan(wait=True, timeout=30)
    assert response.accepted and response.result.demonstration == f"the task's bag {SHELF_BAG}", response.message
    if stale:
        assert f"{stale} frame(s) written before the last ~/clear_demonstration were left out" in \
            response.result.message


def test_frames_that_cannot_be_taken_are_counted_and_refuse_a_topic_plan(served: Served) -> None:
    """Frames of 20 001 ids (1.5 MB) and a flood past the reader's history: each is refused with the
    bound or reported lost, and a topic plan is refused instead of the task's bag standing in."""
    publisher = served.client.node.create_publisher(DemoFrame, served.topic, qos_profile_sensor_data)
    assert served.client.wait_for_reader(publisher, TIMEOUT_S)
    wide = DemoFrame(object_ids=[f"o{i}" for i in range(20001)], poses=[Pose()] * 20001, grasped=[False] * 20001)
    counts = served.node.frame_counts
    before, lost_before = counts["rejected"] + counts["lost"], counts["lost"]
    for _ in range(3):
        publisher.publish(wide)
    frame = DemoFrame(object_ids=["cracker_box"], poses=[Pose()], grasped=[False])
    for _ in range(20000):       # the flood: Fast DDS's KEEP_ALL reader holds about 5 000
        publisher.publish(frame)
    # The wide frames are refused with their bound (or reported lost). Whether Fast DDS reports the
    # flood's frames past its reader's ~5 000 as lost depends on the machine: under load it did
    # (12 936 of 18 000), on an idle one it dropped 14 000 unreported (2026-12-24; see the note of
    # that date): the node counts what DDS tells it.
    assert served.client.spin_until(lambda: counts["rejected"] + counts["lost"] >= before + 3, TIMEOUT_S), dict(counts)
    if counts["lost"] > lost_before:
        status = served.client.spin_until(lambda: served.client.statuses and
                                          int(served.client.statuses[-1].get("lost_frames", 0)) > 0, 5.0)
        assert status, served.client.statuses[-1:]
    response = served.client.plan(wait=True, timeout=10)
    assert not response.accepted, response.message
    assert "were lost before the node could take them" in response.message or \
        "20001 object ids (at most 1000 per frame)" in response.message, response.message
    # Every frame taken or reported lost before the clear: the flood must not spill into the next test.
    _wait_until_quiet(served)
    cleared = served.client.clear_demonstration()
    assert ("lost before the node took them" in cleared.message) == (counts["lost"] > lost_before), cleared.message


# --------------------------------------------------------------------------------------------
# Demonstrations: never substituted


def _bag_frames() -> list[DemoFrame]:
    return [frame_to_msg(f) for f in read_demonstration_bag(SHELF_BAG).frames]


def test_best_effort_frames_are_planned_from_and_named(served: Served) -> None:
    publisher = served.client.node.create_publisher(DemoFrame, served.topic, qos_profile_sensor_data)
    assert served.client.wait_for_reader(publisher, TIMEOUT_S)
    frames = _bag_frames()
    for msg in frames:
        publisher.publish(msg)
        time.sleep(0.001)
    assert served.client.spin_until(lambda: served.node.buffered_frames() == len(frames), TIMEOUT_S), \
        (served.node.frame_counts, len(frames), dict(served.node.frames.since.refusals))
    # The bag's first frame is stamped 0: it stays first (it used to take the arrival time and sort last).
    job = served.node.make_job(PlanFromDemonstration.Request())
    assert job.frames[0].stamp == 0.0 and not job.warnings
    response = served.client.plan(wait=True, timeout=30)
    assert response.accepted and response.result.success, response.message
    assert response.result.demonstration == f"{len(frames)} frame(s) from {served.topic}"


def test_refused_frames_fail_the_request_instead_of_the_tasks_bag(served: Served) -> None:
    publisher = served.client.node.create_publisher(DemoFrame, served.topic, qos_profile_sensor_data)
    assert served.client.wait_for_reader(publisher, TIMEOUT_S)
    other_task = DemoFrame(object_ids=["sugar_box"], poses=[Pose()], grasped=[False])
    all_nan = DemoFrame(object_ids=["cracker_box"], poses=[Pose()], grasped=[False])
    all_nan.poses[0].position.x = all_nan.poses[0].orientation.w = float("nan")
    before = served.node.frame_counts["rejected"]      # a total: earlier tests refused frames too
    for msg in (other_task, all_nan):
        publisher.publish(msg)
    assert served.client.spin_until(lambda: served.node.frame_counts["rejected"] >= before + 2, TIMEOUT_S)
    response = served.client.plan(wait=True, timeout=10)
    assert not response.accepted and response.message.startswith("demonstration: 2 frame(s)"), response.message
    assert "unknown object id(s) 'sugar_box'" in response.message and "NaN or infinite pose" in response.message
    # An explicit bag is no substitution: it is planned from, and the result says so.
    response = served.client.plan(demonstration=str(SHELF_BAG), wait=True, timeout=30)
    assert response.accepted and response.result.success and response.result.demonstration == f"bag {SHELF_BAG}"
    assert served.client.clear_demonstration().message == "cleared 0 demonstration frame(s) and 2 refusal(s)"
    response = served.client.plan(wait=True, timeout=30)
    assert response.accepted and response.result.demonstration == f"the task's bag {SHELF_BAG}"


def test_stamps_that_run_backwards_are_reported(served: Served) -> None:
    publisher = served.client.node.create_publisher(DemoFrame, served.topic, 10)
    assert served.client.wait_for_reader(publisher, TIMEOUT_S)
    for sec in (3, 2, 5):
        msg = DemoFrame(object_ids=["cracker_box"], poses=[Pose()], grasped=[False])
        msg.header.stamp.sec = sec
        publisher.publish(msg)
    assert served.client.spin_until(lambda: served.node.buffered_frames() == 3, TIMEOUT_S)
    job = served.node.make_job(PlanFromDemonstration.Request())
    assert job.warnings == ["1 frame(s) arrived stamped earlier than the frame before (stamps run "
                            "backwards); planned from the frames sorted by stamp"]


# --------------------------------------------------------------------------------------------
# The action


# The tunnel task with a pick through its invisible walls: a search that runs until it is cancelled.
BLOCKED_TASK = Path(__file__).parent / "data" / "blocked_tunnel.yaml"


@pytest.fixture(scope="module")
def blocked_task() -> str:
    return str(BLOCKED_TASK)


def test_action_feedback_and_cancel_per_goal(served: Served, blocked_task: str) -> None:
    client = served.action_client()
    spin = served.client
    feedback: dict[bytes, list] = {}     # goal id -> its feedback messages
    try:
        handles = []
        for _ in range(2):
            sent = client.send_goal_async(PlanDemonstration.Goal(task=blocked_task, max_planning_time=30.0),
                                          feedback_callback=lambda m: feedback.setdefault(bytes(m.goal_id.uuid),
                                                                                          []).append(m.feedback))
            assert _spin_until_done(spin, [sent], TIMEOUT_S) and sent.result().accepted
            handles.append(sent.result())

        def planning() -> bool:
            states = sorted(f[-1].state for f in feedback.values())
            return states == ["queued", "search"] and max(f[-1].iterations for f in feedback.values()) > 0
        assert spin.spin_until(planning, 8.0), feedback
        # The goals' jobs start in the order their execute callbacks run, not always the order sent.
        handles.sort(key=lambda h: feedback[bytes(h.goal_id.uuid)][-1].state == "queued")
        running, queued = (feedback[bytes(h.goal_id.uuid)][-1] for h in handles)
        assert running.elapsed > 0 and running.trees > 0 and running.queue_position == 0
        assert queued.queue_position == 1 and queued.job_id != running.job_id

        # Cancel the queued goal: it ends, the running one goes on.
        # (The 10 s bounds are for a hang: the goals plan for 30 s. How fast a cancel is answered:
        # `demo-planner bench-overhead`.)
        results = [h.get_result_async() for h in handles]
        assert _spin_until_done(spin, [handles[1].cancel_goal_async()], TIMEOUT_S)
        assert _spin_until_done(spin, [results[1]], 10.0)
        assert results[1].result().status == GoalStatus.STATUS_CANCELED
        assert results[1].result().result.result.message == "cancelled before it started"
        assert not results[0].done() and served.node.jobs.current is not None

        assert _spin_until_done(spin, [handles[0].cancel_goal_async()], TIMEOUT_S)
        assert _spin_until_done(spin, [results[0]], 10.0)
        answer = results[0].result()
        assert answer.status == GoalStatus.STATUS_CANCELED and answer.result.accepted
        assert answer.result.result.message == "cancelled" and answer.result.result.iterations > 0

        # A goal that plans: succeeded, with the result, the demonstration named.
        sent = client.send_goal_async(PlanDemonstration.Goal(task="shelf_1", seed=1))
        assert _spin_until_done(spin, [sent], TIMEOUT_S)
        result = sent.result().get_result_async()
        assert _spin_until_done(spin, [result], 30.0)
        assert result.result().status == GoalStatus.STATUS_SUCCEEDED
        assert result.result().result.result.success
        assert result.result().result.result.demonstration == f"the task's bag {SHELF_BAG}"
    finally:
        client.destroy()


def test_a_goal_whose_client_is_gone_is_cancelled(served: Served, blocked_task: str) -> None:
    leaving = ActionClient(served.client.node, PlanDemonstration, f"/{served.name}/plan_demonstration")
    assert leaving.wait_for_server(TIMEOUT_S)
    sent = leaving.send_goal_async(PlanDemonstration.Goal(task=blocked_task, max_planning_time=30.0))
    assert _spin_until_done(served.client, [sent], TIMEOUT_S) and sent.result().accepted
    assert served.client.spin_until(lambda: served.node.jobs.current is not None
                                    and served.node.jobs.current.progress is not None, 8.0)
    job_id = served.node.jobs.current.id
    leaving.destroy()
    result = served.client.result_of(job_id, 10.0)       # the goal plans for 30 s if it goes on
    assert result is not None, "the goal went on after its client left"
    assert result.message == "cancelled: the action client is gone"
    assert served.serves()


def test_a_goal_whose_client_process_leaves_is_cancelled_while_another_client_stays(
        served: Served, blocked_task: str) -> None:
    """Per goal, not per node: the goal of a client process that stops is cancelled although this
    process's action client (a feedback subscriber since before that goal) is still there. (SIGINT:
    the process leaves the graph at once; a SIGKILLed one leaves when its DDS lease ends, 18 s here,
    which tools/hostile_node.py measures.)"""
    staying = served.action_client()
    code = f"""
import rclpy
from rclpy.action import ActionClient
from demo_planner_msgs.action import PlanDemonstration
rclpy.init(); n = rclpy.create_node('leaver')
c = ActionClient(n, PlanDemonstration, '/{served.name}/plan_demonstration'); c.wait_for_server(10)
f = c.send_goal_async(PlanDemonstration.Goal(task='{blocked_task}', max_planning_time=30.0))
rclpy.spin_until_future_complete(n, f, timeout_sec=10); print('sent', flush=True)
rclpy.spin(n)
"""
    try:
        result = _result_once_the_caller_leaves(served, code)   # the goal plans for 30 s if it goes on
        assert result is not None, "the goal went on after its client process left"
        assert result.message == "cancelled: the action client is gone"
    finally:
        staying.destroy()
    assert served.serves()


def _result_once_the_caller_leaves(served: Served, code: str):
    """Run the client script `code` (it prints "sent" once its request is out), SIGINT it once the
    node plans its job, and return the job's result within 10 s (None: the job went on)."""
    caller = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                              text=True, env=dict(os.environ))
    try:
        assert caller.stdout.readline().strip() == "sent"
        assert served.client.spin_until(lambda: served.node.jobs.current is not None
                                        and served.node.jobs.current.progress is not None, 10.0)
        job_id = served.node.jobs.current.id
        caller.send_signal(signal.SIGINT)
        caller.wait(10)
        return served.client.result_of(job_id, 10.0)
    finally:
        if caller.poll() is None:
            caller.kill()


def test_the_job_of_a_wait_true_caller_that_leaves_is_cancelled(served: Served, blocked_task: str) -> None:
    code = f"""
import rclpy
from demo_planner_ros.ros.plan_client import PlanClient
rclpy.init(); c = PlanClient('/{served.name}/plan', node_name='waiter', action=False); c.wait_for_service(10)
f = c.plan_async(task='{blocked_task}', max_planning_time=30.0, wait=True); print('sent', flush=True)
c.spin_until(f.done, 60)
"""
    result = _result_once_the_caller_leaves(served, code)       # the job plans for 30 s if it goes on
    assert result is not None, "the job went on after its wait=true caller left"
    assert result.message == "cancelled: the caller is gone"
    assert served.serves()


# --------------------------------------------------------------------------------------------
# ROS conventions


def test_parameters_declare_their_ranges(served: Served) -> None:
    params = AsyncParameterClient(served.client.node, served.name)
    assert params.wait_for_services(TIMEOUT_S)
    names = ["translation_noise", "max_planning_time", "queue_size", "trajectory_joints"]
    described = params.describe_parameters(names)
    assert _spin_until_done(served.client, [described], TIMEOUT_S)
    by_name = {d.name: d for d in described.result().descriptors}
    noise = by_name["translation_noise"].floating_point_range[0]
    assert (noise.from_value, noise.to_value) == (0.0, 10.0)
    assert by_name["queue_size"].integer_range[0].from_value == 0 and by_name["queue_size"].read_only
    assert by_name["trajectory_joints"].type == ParameterType.PARAMETER_STRING
    refused = params.set_parameters([Parameter("translation_noise", value=-1.0),
                                     Parameter("max_planning_time", value=float("nan")),
                                     Parameter("trajectory_joints", value="fingers")])
    assert _spin_until_done(served.client, [refused], TIMEOUT_S)
    outcomes = refused.result().results
    assert [r.successful for r in outcomes] == [False, False, False]
    assert "trajectory_joints must be one of all, arm" in outcomes[2].reason
    assert served.node.get_parameter("translation_noise").value == 0.2
    with pytest.raises(StartupError, match="queue_size"):
        PlannerNode(f"bad_{unique_suffix()}", context=served.context, parameter_overrides=[
            Parameter("queue_size", value=-1), Parameter("name_check_time", value=0.0)])


def test_latched_outputs_arm_trajectory_and_zero_stamp(served: Served) -> None:
    served.node.set_parameters([Parameter("trajectory_joints", value="arm")])
    try:
        response = served.client.plan(task="shelf_1", seed=3, wait=True, timeout=30)
        assert response.accepted and response.result.success, response.message
        # Subscribers that join after the plan still get it (transient local, depth 1).
        late = served.client.node
        results: list = []
        trajectories: list = []
        late.create_subscription(PlanResult, f"/{served.name}/result", results.append, LATCHED)
        late.create_subscription(JointTrajectory, f"/{served.name}/trajectory", trajectories.append, LATCHED)
        assert served.client.spin_until(lambda: results and trajectories, TIMEOUT_S)
        assert results[-1].job_id == response.job_id
        trajectory = trajectories[-1]
        assert list(trajectory.joint_names) == [f"panda_joint{i}" for i in range(1, 8)]
        assert not FINGERS & set(response.result.trajectory.joint_names)
        assert all(len(p.positions) == 7 for p in trajectory.points)
        assert (trajectory.header.stamp.sec, trajectory.header.stamp.nanosec) == (0, 0)
    finally:
        served.node.set_parameters([Parameter("trajectory_joints", value="all")])


def test_request_default_pose_is_the_nodes_parameter(ros_domain) -> None:
    assert PlanFromDemonstration.Request().robot_pose_id == -1
    assert PlanDemonstration.Goal().robot_pose_id == -1
    under = Served(ros_domain, robot_pose_id=3)
    try:
        assert under.node.make_job(PlanFromDemonstration.Request()).robot_pose_id == 3
    finally:
        under.close()


def _start_node(name: str) -> subprocess.Popen:
    args = [sys.executable, "-m", "demo_planner_ros.ros.planner_node", "--ros-args", "-r", f"__node:={name}",
            "-p", f"demonstration_topic:=/frames_{unique_suffix()}"]
    return subprocess.Popen(args, env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_a_second_node_of_the_same_name_refuses_to_start(ros_domain) -> None:
    name = f"twin_{unique_suffix()}"
    first = _start_node(name)
    try:
        with PlanClient(f"/{name}/plan", context=ros_domain, node_name=f"client_{unique_suffix()}",
                        action=False) as client:
            assert client.wait_for_service(20.0), "first planner_node did not come up"
            second = _start_node(name)
            out, _ = second.communicate(timeout=30)
            assert second.returncode == 2, out
            assert f"another node named /{name} is already running" in out
            assert client.plan(task="shelf_1", planner="keypoint", wait=True, timeout=30).result.success
    finally:
        first.terminate()
        first.communicate(timeout=10)


# --------------------------------------------------------------------------------------------
# The CLI


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "demo_planner_ros.cli", *args], capture_output=True, text=True,
                          timeout=60)


@pytest.mark.parametrize("args, expected", [
    (["plan", "--task", "shelf_1", "--max-time", "nan"], "argument --max-time: must be a finite number > 0, got nan"),
    (["plan", "--task", "shelf_1", "--param", "translation_noise=-1"],
     "--param translation_noise must be a finite number >= 0, got -1"),
    (["plan", "--task", "/dev/zero"], "task: /dev/zero is a character device"),
    (["validate", "x.json", "--resolution", "0"], "argument --resolution: must be a finite number > 0, got 0"),
    (["validate", "/dev/zero"], "path_file: /dev/zero is a character device"),
])
def test_cli_refuses_bad_arguments(args: list[str], expected: str) -> None:
    done = _cli(*args)
    assert done.returncode == 2 and expected in done.stderr, done.stderr
    assert "Traceback" not in done.stderr


def test_cli_validate_names_a_nan_waypoint(tmp_path: Path) -> None:
    path = tmp_path / "path.json"
    assert _cli("plan", "--task", "shelf_1", "--planner", "keypoint", "--save-path", str(path)).returncode == 0
    data = yaml.safe_load(path.read_text())
    data["waypoints"][2]["q"][0] = float("nan")
    path.write_text(json.dumps(data))
    done = _cli("validate", str(path))
    # An invalid path, not a crash: exit 1, the problem names the waypoint.
    assert done.returncode == 1 and "waypoint 2: q has non-finite values" in done.stdout, done.stdout
    assert "Traceback" not in done.stderr


def test_plan_client_prints_the_point_count_by_default(served: Served) -> None:
    done = subprocess.run([sys.executable, "-m", "demo_planner_ros.ros.plan_client", "--service",
                           f"/{served.name}/plan", "{task: shelf_1, planner: keypoint, wait: true}"],
                          env=dict(os.environ), capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr
    assert len(done.stdout) < 10_000 and " points>" in done.stdout
