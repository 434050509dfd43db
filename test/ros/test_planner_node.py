"""The planner node over real DDS: service, queue, cancel, status, frame buffer, bag replay, shutdown.

Most tests run the node in this process on a MultiThreadedExecutor thread; the shutdown tests run
`python -m demo_planner_ros.ros.planner_node` as a subprocess (signals need a process of its own).

A reliable long job: BLOCKED_TASK is the tunnel task with one direct pick from one side of the
tunnel's invisible walls to the other and an opening too small for the box. Grasp and release are
both reachable (the start-up checks pass) but the carried box can never cross the wall plane, so
the planner searches until its time limit or a cancel (hundreds of iterations a second,
progress reported every second).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from demo_planner_msgs.msg import DemoFrame
from demo_planner_msgs.srv import PlanFromDemonstration
from geometry_msgs.msg import Pose
from rclpy.parameter import Parameter
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from demo_planner_ros.demonstration.mcap_io import write_demonstration_bag
from demo_planner_ros.demonstration.model import Demonstration
from demo_planner_ros.geometry import xyzquat_from_se3
from demo_planner_ros.planning.termination import CancelToken
from demo_planner_ros.ros.conversions import trajectory_positions
from demo_planner_ros.ros.jobs import JobQueue, PlanJob, QueueFull
from demo_planner_ros.ros.plan_client import PlanClient
from demo_planner_ros.scene.task import TASKS_DIR, load_task
from ros_harness import TIMEOUT_S, ServedNode, unique_suffix

LATCHED = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE, durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)


# --------------------------------------------------------------------------------------------
# Fixtures: tasks, bags, the node in this process


# The tunnel task's table and sugar box, one direct pick across the tunnel's wall plane, an opening
# too small for the box, and one panda base pose from which both ends are reachable. Written out in
# full so that edits of config/tasks/tunnel.yaml cannot turn it into a solvable problem.
_BOX_QUAT = [-0.001713807612, 0.005794301926, 0.707093872456, 0.707093872456]
BLOCKED_TASK = {
    "name": "blocked_tunnel",
    "description": "a direct transfer through invisible walls: infeasible by construction (a long job)",
    "default_robot": "panda",
    "furniture": [
        {"id": "table", "type": "table", "pose": {"xyz": [0.0, 0.0, 0.75], "quat_xyzw": [0, 0, 0, 1]},
         "params": {"desk_size": [0.8, 1.1, 0.75], "leg_display": True}},
        {"id": "tunnel", "type": "tunnel", "pose": {"xyz": [0.0, 0.0, 0.75], "quat_xyzw": [0, 0, 0, 1]},
         "params": {"lengths": [0.055, 0.02, 0.02], "tunnel_walls_thickness": 0.16,
                    "collision_walls_thickness": 0.1}},
    ],
    "objects": [{"id": "sugar_box", "type": "YCBV_03", "placements": [
        {"support": "table", "pose": {"xyz": [-0.22, 0.0, 0.841036823], "quat_xyzw": _BOX_QUAT}},
        {"support": "table", "pose": {"xyz": [0.22, 0.0, 0.841036823], "quat_xyzw": _BOX_QUAT}}]}],
    "sequence": ["sugar_box"],
    "robots": {"panda": {"base_poses": [
        {"xyz": [0.068480844, -0.446042657, 0.76778497], "quat_xyzw": [0.0, 0.0, 0.517273450361, 0.85582017828]}]}},
}


@pytest.fixture(scope="module")
def task_dir(tmp_path_factory) -> Path:
    """blocked.yaml (see the module docstring) and no_bag.yaml (shelf_1 without its bag)."""
    folder = tmp_path_factory.mktemp("tasks")
    (folder / "blocked.yaml").write_text(yaml.safe_dump(BLOCKED_TASK))
    shelf = yaml.safe_load((TASKS_DIR / "shelf_1.yaml").read_text())
    shelf.pop("demonstration", None)
    shelf["name"] = "shelf_1_no_bag"
    (folder / "no_bag.yaml").write_text(yaml.safe_dump(shelf))
    return folder


def synthetic_demonstration(goal_shift=(0.0, 0.0, 0.0), rate: float = 30.0) -> Demonstration:
    """shelf_1's box: rests, is lifted, carried above the shelf, put down (goal moved by goal_shift)."""
    obj = load_task("shelf_1").objects[0]
    a = obj.placements[0].pose
    b = obj.placements[-1].pose.copy()
    b.translation = b.translation + np.asarray(goal_shift)
    lift = max(a.translation[2], b.translation[2]) + 0.15
    corners = [a.translation, a.translation.copy(), b.translation.copy(), b.translation]
    corners[1][2] = corners[2][2] = lift
    poses, grasped = [xyzquat_from_se3(a)] * 20, [False] * 20
    for seg in range(3):
        for k in range(20):
            s = (seg * 20 + k + 1) / 60
            p = corners[seg] + (corners[seg + 1] - corners[seg]) * (k + 1) / 20
            poses.append(xyzquat_from_se3(pin.SE3(pin.SE3.Interpolate(a, b, s).rotation, p)))
            grasped.append(True)
    poses += [xyzquat_from_se3(b)] * 20
    grasped += [False] * 20
    return Demonstration([obj.id], np.arange(len(poses)) / rate + 100.0, np.array(poses)[None],
                         np.array(grasped)[None], metadata={"task": "shelf_1"})


class NodeUnderTest(ServedNode):
    """The node with a PlanClient of its services and its action, and the client's last status."""

    def __init__(self, context, **params):
        super().__init__(context, "planner", **params)

    def status(self) -> dict[str, str]:
        return self.client.statuses[-1] if self.client.statuses else {}


@pytest.fixture
def planner(ros_domain):
    under_test = NodeUnderTest(ros_domain)
    yield under_test
    under_test.close()


def _subscribe(planner: NodeUnderTest, msg_type, name: str, qos=10) -> list:
    received: list = []
    planner.client.node.create_subscription(msg_type, f"/{planner.name}/{name}", received.append, qos)
    return received


# --------------------------------------------------------------------------------------------
# Job queue (no ROS)


def test_job_queue_order_limits_and_cancel() -> None:
    log: list[tuple[str, int]] = []
    release = threading.Event()

    def run(job: PlanJob) -> None:
        log.append(("run", job.id))
        while not job.cancel.cancelled and not release.is_set():
            time.sleep(0.005)
        job.outcome = "cancelled" if job.cancel.cancelled else "done"

    def finish(job: PlanJob) -> None:
        assert not job.done.is_set()          # results are in place before waiters wake up
        log.append(("finish", job.id))

    queue = JobQueue(run, finish, max_pending=1)
    jobs = [PlanJob(id=queue.next_id(), task="t", robot=None, robot_pose_id=0, planner="keypoint") for _ in range(4)]
    assert queue.submit(jobs[0]) == 0
    assert _wait_for(lambda: queue.current is jobs[0], 2.0)
    assert queue.submit(jobs[1]) == 1
    with pytest.raises(QueueFull, match="queue full: job 1 is planning"):
        queue.submit(jobs[2])
    running, dropped = queue.cancel_all()
    assert running is jobs[0] and dropped == [jobs[1]]
    assert jobs[0].done.wait(2.0) and jobs[0].outcome == "cancelled"
    assert jobs[1].done.is_set() and jobs[1].error == "cancelled before it started" and jobs[1].started is None
    assert queue.submit(jobs[3]) == 0
    release.set()
    assert jobs[3].done.wait(2.0) and jobs[3].outcome == "done"
    assert jobs[3].started >= jobs[3].received and jobs[3].finished >= jobs[3].started
    assert log == [("run", 1), ("finish", 2), ("finish", 1), ("run", 4), ("finish", 4)]
    assert queue.shutdown(1.0)
    with pytest.raises(QueueFull, match="shutting down"):
        queue.submit(PlanJob(id=9, task="t", robot=None, robot_pose_id=0, planner="keypoint"))


def test_job_queue_survives_a_failing_job() -> None:
    def run(job: PlanJob) -> None:
        raise RuntimeError("boom")

    finished: list[PlanJob] = []
    queue = JobQueue(run, finished.append, max_pending=0)
    job = PlanJob(id=1, task="t", robot=None, robot_pose_id=0, planner="keypoint", cancel=CancelToken())
    queue.submit(job)
    assert job.done.wait(2.0)
    assert job.error == "internal error: RuntimeError: boom" and finished == [job]
    assert queue.shutdown(1.0)


def _wait_for(condition, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


# --------------------------------------------------------------------------------------------
# The node


def test_plan_wait_true_returns_and_publishes(planner: NodeUnderTest) -> None:
    trajectories = _subscribe(planner, JointTrajectory, "trajectory")
    scene_markers = _subscribe(planner, MarkerArray, "scene_markers", LATCHED)   # subscribed after start
    path_markers = _subscribe(planner, MarkerArray, "path_markers", LATCHED)
    response = planner.client.plan(task="shelf_1", robot="panda", robot_pose_id=0, planner="keypoint",
                                   seed=1, wait=True, timeout=30)
    assert response.accepted, response.message
    result = response.result
    assert result.success, result.message
    assert result.job_id == response.job_id and result.planner == "keypoint" and result.num_grasps == 1
    names = list(result.trajectory.joint_names)
    assert names == [f"panda_joint{i}" for i in range(1, 8)] + ["panda_finger_joint1", "panda_finger_joint2"]
    n = len(result.trajectory.points)
    assert n > 10 and result.steps[-1].last_point == n - 1

    assert planner.client.spin_until(lambda: trajectories and path_markers and scene_markers, TIMEOUT_S)
    published = trajectories[0]
    assert list(published.joint_names) == names and len(published.points) == n
    np.testing.assert_allclose(trajectory_positions(published), trajectory_positions(result.trajectory))
    assert planner.client.result_of(response.job_id, TIMEOUT_S) == result
    line = path_markers[-1].markers[1]
    assert line.type == Marker.LINE_STRIP and len(line.points) == n
    namespaces = {m.ns for m in scene_markers[0].markers}
    assert {"furniture", "objects", "robot_base"} <= namespaces

    # The node timed the job's overheads (`demo-planner bench-overhead` reports them).
    timing = planner.node.timings[-1]
    assert timing["job_id"] == response.job_id and timing["plan"] > 0
    assert timing["request_to_start"] >= 0 and timing["finish_to_response"] >= 0


def test_plan_client_command(planner: NodeUnderTest) -> None:
    command = [sys.executable, "-m", "demo_planner_ros.ros.plan_client", "--service", f"/{planner.name}/plan"]
    done = subprocess.run(command + ["{planner: keypoint, seed: 2, wait: true}", "--brief", "--timeout", "30"],
                          env=dict(os.environ), capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr
    response = yaml.safe_load(done.stdout.split("response:\n", 1)[1])
    assert response["accepted"] is True and response["result"]["success"] is True
    assert response["result"]["trajectory"]["points"].endswith(" points>")
    refused = subprocess.run(command + ["{planner: nope, wait: true}"], env=dict(os.environ),
                             capture_output=True, text=True, timeout=60)
    assert refused.returncode == 1
    answer = yaml.safe_load(refused.stdout.split("response:\n", 1)[1])
    assert answer["accepted"] is False and "unknown planner 'nope'" in answer["message"]
    typo = subprocess.run(command + ["{planer: keypoint}"], env=dict(os.environ), capture_output=True, text=True,
                          timeout=60)
    assert typo.returncode == 2 and "unknown field 'planer'" in typo.stderr


def test_wait_false_queue_status_and_cancel(planner: NodeUnderTest, task_dir: Path) -> None:
    client = planner.client
    long_job = {"task": str(task_dir / "blocked.yaml"), "planner": "keypoint", "max_planning_time": 30.0}
    # Answered within the call's 5 s while the job plans for up to 30 s: wait=false does not wait.
    first = client.plan(long_job, wait=False, timeout=5)
    assert first.accepted and first.job_id > 0 and "started" in first.message, first.message
    assert len(first.result.trajectory.points) == 0
    second = client.plan(long_job, wait=False, timeout=5)
    assert second.accepted and second.job_id == first.job_id + 1 and "queued behind 1" in second.message
    third = client.plan(planner="keypoint", wait=False, timeout=5)
    assert not third.accepted and "queue full" in third.message and "queue_size 1" in third.message

    # Status while planning: the job, its state, and growing iteration counts from the progress callback.
    def planning_with_progress() -> bool:
        s = planner.status()
        return s.get("state") == "planning" and s.get("job_id") == str(first.job_id) and int(s["iterations"]) > 0
    assert client.spin_until(planning_with_progress, 6.0), client.statuses[-3:]
    assert planner.status()["queued"] == "1" and float(planner.status()["elapsed"]) > 0.5

    answer = client.cancel()
    assert answer.success and f"cancelled job {first.job_id}" in answer.message
    assert f"dropped queued job(s) {second.job_id}" in answer.message
    result = client.result_of(first.job_id, 10.0)     # (how fast: `demo-planner bench-overhead`)
    assert result is not None, "no result within 10 s of the cancel"
    assert not result.success and result.message == "cancelled" and result.iterations > 0
    dropped = client.result_of(second.job_id, 1.0)
    assert dropped is not None and dropped.message == "cancelled before it started"
    assert not client.cancel().success      # nothing left to cancel

    again = client.plan(planner="keypoint", wait=True, timeout=30)
    assert again.accepted and again.result.success, again.message


def test_request_defaults_and_bounded_buffer(ros_domain) -> None:
    # Empty fields take the node's parameters; another task takes its own default robot and pose 0.
    under_test = NodeUnderTest(ros_domain, robot_pose_id=3, max_planning_time=12.5, translation_noise=0.05,
                               max_buffered_frames=3)
    try:
        node = under_test.node
        # The buffer keeps the newest max_buffered_frames frames.
        client = under_test.client
        publisher = client.node.create_publisher(DemoFrame, under_test.topic, 10)
        assert client.wait_for_reader(publisher, TIMEOUT_S)
        for sec in range(1, 6):
            frame = DemoFrame(object_ids=["cracker_box"], poses=[Pose()], grasped=[False])
            frame.header.stamp.sec = sec
            publisher.publish(frame)
        assert client.spin_until(lambda: node.frame_counts["received"] == 5, TIMEOUT_S)
        assert node.frame_counts["dropped"] == 2 and node.buffered_frames() == 3
        assert [f.stamp for f in node.make_job(PlanFromDemonstration.Request()).frames] == [3.0, 4.0, 5.0]
        job = node.make_job(PlanFromDemonstration.Request(robot_pose_id=-1))
        assert (Path(job.task).stem, job.robot, job.robot_pose_id, job.planner) == ("shelf_1", "panda", 3, "keypoint")
        assert job.max_planning_time == 12.5 and job.params["translation_noise"] == 0.05
        assert job.params["rotation_noise"] == pytest.approx(np.deg2rad(1.0))
        # (Frames of shelf_1's box would refuse a tunnel request: they go first.)
        assert client.clear_demonstration().success
        other = node.make_job(PlanFromDemonstration.Request(task="tunnel", robot_pose_id=-1, planner="demo_guided",
                                                            max_planning_time=2.0, seed=7))
        assert (Path(other.task).stem, other.robot, other.robot_pose_id) == ("tunnel", "panda", 0)
        assert (other.planner, other.max_planning_time, other.seed) == ("demo_guided", 2.0, 7)
        assert node.get_parameter("rotation_noise").value == pytest.approx(np.deg2rad(1.0))
        refused = node.set_parameters([Parameter("planner", value="rrt")])[0]
        assert not refused.successful and "planner must be one of" in refused.reason
        assert not node.set_parameters([Parameter("task", value="tunnel")])[0].successful   # read-only
    finally:
        under_test.close()


def test_refusals_and_bad_input_keep_the_node_serving(planner: NodeUnderTest, task_dir: Path,
                                                      tmp_path: Path) -> None:
    client = planner.client
    refusals = {
        "unknown planner 'rrt_star'": {"planner": "rrt_star"},
        "unknown task 'nope'": {"task": "nope"},
        "unknown robot 'r2d2'": {"robot": "r2d2"},
        "is not set up for this task": {"robot": "kmr_iiwa"},
        "max_planning_time must be >= 0": {"max_planning_time": -1.0},
        "robot_pose_id 10 out of range": {"robot_pose_id": 10},
        "robot_pose_id -2 is invalid": {"robot_pose_id": -2},
        "not found": {"demonstration": str(tmp_path / "missing.mcap")},
        "demo_guided needs a demonstration: no frames received": {"task": str(task_dir / "no_bag.yaml"),
                                                                  "planner": "demo_guided"},
    }
    for expected, fields in refusals.items():
        response = client.plan(fields, wait=True, timeout=10)
        assert not response.accepted and expected in response.message, (fields, response.message)
        assert response.job_id == 0

    # Accepted but unusable input: the job fails with the reader's error; the node lives on.
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not a bag at all")
    response = client.plan(demonstration=str(junk), wait=True, timeout=10)
    assert response.accepted and not response.result.success
    assert "not an MCAP file" in response.result.message

    # Malformed frames are refused one by one; the good one is kept.
    publisher = client.node.create_publisher(DemoFrame, planner.topic, 10)
    good = DemoFrame(object_ids=["cracker_box"], poses=[Pose()], grasped=[False])
    good.header.frame_id, good.header.stamp.sec = "world", 5
    bad = [DemoFrame(object_ids=["cracker_box"], poses=[Pose(), Pose()], grasped=[False]),
           DemoFrame(object_ids=["cracker_box"], poses=[Pose()], grasped=[False], confidence=[0.5, 0.5]),
           DemoFrame(object_ids=["mug"], poses=[Pose()], grasped=[False])]
    nan = DemoFrame(object_ids=["cracker_box"], poses=[Pose()], grasped=[False])
    nan.poses[0].position.x = float("nan")
    unnormed = DemoFrame(object_ids=["cracker_box"], poses=[Pose()], grasped=[False])
    unnormed.poses[0].orientation.w = 2.0
    assert client.wait_for_reader(publisher, TIMEOUT_S)
    for msg in [good, *bad, nan, unnormed]:
        publisher.publish(msg)
    assert client.spin_until(lambda: planner.node.frame_counts["received"] == 6, TIMEOUT_S)
    assert planner.node.frame_counts["rejected"] == 5 and planner.node.buffered_frames() == 1

    # Frames were refused since the last clear: the request fails with the reasons, rather than
    # planning from the one good frame or from the task's bag.
    response = client.plan(wait=True, timeout=10)
    assert not response.accepted and "5 frame(s) on" in response.message, response.message
    assert "unknown object id(s) 'mug'" in response.message and "NaN or infinite pose" in response.message
    cleared = client.clear_demonstration()
    assert cleared.success and cleared.message == "cleared 1 demonstration frame(s) and 5 refusal(s)"
    assert planner.node.buffered_frames() == 0

    # One frame is no demonstration: the job fails (the segmentation's ValueError), the node answers.
    publisher.publish(good)
    assert client.spin_until(lambda: planner.node.buffered_frames() == 1, TIMEOUT_S)
    response = client.plan(wait=True, timeout=10)
    assert response.accepted and "1 frame(s) from" in response.message
    assert not response.result.success and response.result.message
    assert response.result.demonstration == f"1 frame(s) from {planner.topic}"
    client.clear_demonstration()
    response = client.plan(wait=True, timeout=30)
    assert response.accepted and response.result.success, response.result.message


def test_bag_play_frames_are_what_the_planner_uses(planner: NodeUnderTest, tmp_path: Path) -> None:
    # The demonstration puts the box 10 cm off the task's goal. The task's goal is the truth a path is
    # judged by, so the request fails naming the object and the distance: that answer came from the
    # replayed frames (the task's bundled bag agrees with it), and nothing was substituted.
    shift = np.array([-0.10, 0.0, 0.0])
    demo = synthetic_demonstration(goal_shift=shift)
    bag = write_demonstration_bag(tmp_path / "shifted.mcap", demo, task="shelf_1")
    started = time.perf_counter()
    played = subprocess.run([sys.executable, "-m", "demo_planner_ros.ros.bag_play", str(bag),
                             "--topic", planner.topic, "--rate", "4", "--node-name", f"play_{unique_suffix()}"],
                            env=dict(os.environ), capture_output=True, text=True, timeout=60)
    took = time.perf_counter() - started
    assert played.returncode == 0, played.stderr
    assert f"published {demo.num_frames} frames" in played.stderr
    recorded = demo.times[-1] - demo.times[0]
    assert took > recorded / 4 * 0.9          # the recorded timing, sped up 4x, is kept
    assert _wait_for(lambda: planner.node.buffered_frames() == demo.num_frames, 5.0), planner.node.frame_counts
    assert planner.node.frame_counts["rejected"] == 0

    for planner_name in ("keypoint", "demo_guided"):
        response = planner.client.plan(planner=planner_name, seed=1, wait=True, timeout=60)
        assert response.accepted and f"{demo.num_frames} frame(s) from {planner.topic}" in response.message
        result = response.result
        assert not result.success and len(result.trajectory.points) == 0
        assert "goal placement of object cracker_box (stage 1): 100.0 mm" in result.message, result.message

    # A request for another task while these frames are buffered: refused, saying what to do next.
    other = planner.client.plan(task="shelf_2", planner="keypoint", seed=1, wait=False, timeout=30)
    assert not other.accepted and "not task shelf_2's mustard_bottle" in other.message, other.message
    assert "call ~/clear_demonstration" in other.message and "demonstration: <bag path>" in other.message
    assert planner.client.clear_demonstration().success
    again = planner.client.plan(task="shelf_2", planner="keypoint", seed=1, wait=False, timeout=30)
    assert again.accepted and "the task's bag" in again.message, again.message


# --------------------------------------------------------------------------------------------
# The node as a process: start-up failure and signals


def _start_node(name: str, *params: str) -> subprocess.Popen:
    args = [sys.executable, "-m", "demo_planner_ros.ros.planner_node", "--ros-args", "-r", f"__node:={name}",
            "-p", "name_check_time:=0.0"]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(args, env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_startup_failure_is_fast_and_clear(ros_domain) -> None:
    proc = _start_node(f"planner_{unique_suffix()}", "task:=no_such_task")
    out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 2
    assert "cannot start: cannot load task 'no_such_task': unknown task" in out


def test_sigint_during_planning_cancels_the_job_and_exits(ros_domain, task_dir: Path) -> None:
    name = f"planner_{unique_suffix()}"
    proc = _start_node(name, f"demonstration_topic:=/frames_{unique_suffix()}")
    try:
        with PlanClient(f"/{name}/plan", context=ros_domain, node_name=f"client_{unique_suffix()}") as client:
            assert client.wait_for_service(20.0), "planner_node process did not come up"
            # A wait=true call blocks an executor thread: shutdown must release it too.
            future = client.plan_async(task=str(task_dir / "blocked.yaml"), planner="keypoint",
                                       max_planning_time=30.0, wait=True)
            assert client.spin_until(lambda: client.statuses and client.statuses[-1].get("state") == "planning",
                                     8.0)
            proc.send_signal(signal.SIGINT)
            # Bounds for a hang only: a node that waited for its job would take the job's 30 s.
            client.executor.spin_until_future_complete(future, timeout_sec=10.0)
            out, _ = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, out
    assert "worker joined; threads left: none" in out, out
    assert future.done() and future.result().accepted
    assert future.result().result.message == "cancelled"


def test_sigterm_when_idle(ros_domain) -> None:
    name = f"planner_{unique_suffix()}"
    proc = _start_node(name, f"demonstration_topic:=/frames_{unique_suffix()}", "queue_size:=0")
    try:
        with PlanClient(f"/{name}/plan", context=ros_domain, node_name=f"client_{unique_suffix()}") as client:
            assert client.wait_for_service(20.0)
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=10)         # (raises if the node does not exit)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0 and "threads left: none" in out, out
