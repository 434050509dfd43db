"""Hostile input and load against a real planner_node process (issue 12); prints three tables.

    .venv/bin/python tools/hostile_node.py [--goals 5] [--domain 42]

1. Cases: each bad input (request field, frames, action goal), the node's answer, and whether the
   node still serves the next valid request (a keypoint plan of shelf_1 that must solve).
2. Bursts: 100 requests sent at once (wait false, then wait true): answered, accepted, lost.
3. Cancel -> result latency per goal through the PlanDemonstration action, for a planning goal
   and a queued one.
At the end the node gets SIGINT; its exit status and "worker joined" are reported.
Everything stays on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, a domain of its own).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

ROOT = Path(__file__).resolve().parents[1]
BLOCKED_TASK = ROOT / "test" / "ros" / "data" / "blocked_tunnel.yaml"
TIMEOUT_S = 30.0


def _short(text: str, n: int = 96) -> str:
    text = " ".join(text.split())
    return text if len(text) <= n else text[: n - 3] + "..."


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--goals", type=int, default=5, help="goals cancelled for the latency table")
    parser.add_argument("--domain", type=int, default=42, help="ROS_DOMAIN_ID used (default 42)")
    args = parser.parse_args()
    os.environ["ROS_DOMAIN_ID"] = str(args.domain)

    import rclpy
    from action_msgs.msg import GoalStatus
    from demo_planner_msgs.action import PlanDemonstration
    from demo_planner_msgs.msg import DemoFrame
    from geometry_msgs.msg import Pose
    from rclpy.action import ActionClient
    from rclpy.qos import qos_profile_sensor_data

    from demo_planner_ros.input_files import MAX_BAG_BYTES
    from demo_planner_ros.ros.plan_client import PlanClient

    scratch = Path(tempfile.mkdtemp(prefix="hostile_"))
    fifo = scratch / "fifo.mcap"
    os.mkfifo(fifo)
    (scratch / "dir").mkdir()
    huge = scratch / "huge.mcap"
    with open(huge, "wb") as f:
        f.truncate(MAX_BAG_BYTES + 1)
    junk = scratch / "junk.mcap"
    junk.write_bytes(b"not a bag")
    latin = scratch / "latin1.yaml"
    latin.write_bytes(b"name: caf\xe9\n")
    long_name = "/tmp/" + "x" * 300 + ".mcap"

    name = f"hostile_{uuid.uuid4().hex[:6]}"
    topic = f"/frames_{name}"
    node = subprocess.Popen([sys.executable, "-m", "demo_planner_ros.ros.planner_node", "--ros-args",
                             "-r", f"__node:={name}", "-p", "planner:=keypoint", "-p", f"demonstration_topic:={topic}",
                             "-p", "queue_size:=4"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    rclpy.init()
    client = PlanClient(f"/{name}/plan", node_name=f"probe_{name}", action=False)
    rows: list[tuple[str, str, str]] = []
    try:
        if not client.wait_for_service(60.0):
            print("planner_node did not come up", file=sys.stderr)
            return 1

        def serves() -> str:
            if node.poll() is not None:
                return f"NO (exited {node.returncode})"
            try:
                r = client.plan(task="shelf_1", planner="keypoint", seed=1, wait=True, timeout=TIMEOUT_S)
            except Exception as exc:  # noqa: BLE001 -- a hang or a crash is what this row reports
                return f"NO ({type(exc).__name__}: {exc})"
            return "yes" if r.accepted and r.result.success else \
                f"NO ({_short(r.message if not r.accepted else r.result.message, 60)})"

        def request(case: str, clear: bool = False, **fields) -> None:
            try:
                r = client.plan(fields, wait=True, timeout=TIMEOUT_S)
                answer = (f"refused: {r.message}" if not r.accepted else
                          f"accepted, {'solved' if r.result.success else 'failed: ' + r.result.message}")
            except Exception as exc:  # noqa: BLE001
                answer = f"NO ANSWER ({type(exc).__name__}: {exc})"
            if clear:    # refused frames fail every topic request until ~/clear_demonstration
                client.clear_demonstration()
            rows.append((case + (" (then ~/clear_demonstration)" if clear else ""), _short(answer), serves()))

        def settle_frames() -> None:
            """Wait until the node's buffered-frame count stops changing (best-effort frames in flight)."""
            last = None
            for _ in range(20):     # ~/status comes at 1 Hz: compare two of them
                client.spin_until(lambda: False, 1.1)
                now = client.statuses[-1].get("buffered_frames") if client.statuses else None
                if now == last:
                    return
                last = now

        for field in ("task", "demonstration"):
            request(f"{field}: name of 305 bytes", **{field: long_name})
            request(f"{field}: a directory", **{field: str(scratch / 'dir')})
            request(f"{field}: /dev/zero", **{field: "/dev/zero"})
            request(f"{field}: a FIFO", **{field: str(fifo)})
        request("demonstration: 256 MiB + 1 byte (sparse)", demonstration=str(huge))
        request("demonstration: not an MCAP file", demonstration=str(junk))
        request("task: a Latin-1 YAML", task=str(latin))
        request("planner: 100000 characters", planner="p" * 100_000)
        request("max_planning_time: nan", max_planning_time=float("nan"))
        request("max_planning_time: -1", max_planning_time=-1.0)
        request("robot_pose_id: -5", robot_pose_id=-5)
        request("robot: unknown", robot="r2d2")

        publisher = client.node.create_publisher(DemoFrame, topic, qos_profile_sensor_data)
        client.spin_until(lambda: publisher.get_subscription_count() > 0, 10.0)
        other = DemoFrame(object_ids=["sugar_box"], poses=[Pose()], grasped=[False])
        nan = DemoFrame(object_ids=["cracker_box"], poses=[Pose()], grasped=[False])
        nan.poses[0].position.x = float("nan")
        def rejected() -> int:
            return int(client.statuses[-1].get("rejected_frames", 0)) if client.statuses else 0
        before = rejected()
        for _ in range(5):     # best effort: a sample sent before the reader matched is lost; resend
            for msg in (other, nan):
                publisher.publish(msg)
            if client.spin_until(lambda: rejected() >= before + 2, 2.5):
                break
        request("frames of another task + all-NaN frame, then ~/plan", clear=True, planner="keypoint")

        from demo_planner_ros.demonstration.mcap_io import read_demonstration_bag
        from demo_planner_ros.ros.conversions import frame_to_msg
        from demo_planner_ros.scene.task import load_task
        frames = [frame_to_msg(f) for f in read_demonstration_bag(load_task("shelf_1").demonstration).frames]
        for msg in frames:
            publisher.publish(msg)
            time.sleep(0.002)
        settle_frames()
        r = client.plan(planner="keypoint", wait=True, timeout=TIMEOUT_S)
        rows.append((f"{len(frames)} best-effort frames (shelf_1 bag), then ~/plan",
                     _short(f"accepted, {'solved' if r.result.success else 'failed'}, demonstration: "
                            f"{r.result.demonstration}"), serves()))
        client.clear_demonstration()
        for i in range(3000):
            publisher.publish(frames[i % len(frames)])
        settle_frames()
        cleared = client.clear_demonstration()
        rows.append(("flood of 3000 frames at full speed", _short(cleared.message), serves()))

        action = ActionClient(client.node, PlanDemonstration, f"/{name}/plan_demonstration")
        action.wait_for_server(10.0)

        def goal_result(goal: PlanDemonstration.Goal, until_planning: bool = False):
            """Send a goal; with until_planning, return once its feedback shows search iterations."""
            feedback: list = []
            sent = action.send_goal_async(goal, feedback_callback=lambda m: feedback.append(m.feedback))
            client.spin_until(sent.done, 10.0)
            handle = sent.result()
            result = handle.get_result_async()
            if until_planning:
                client.spin_until(lambda: feedback and feedback[-1].state == "planning"
                                  and feedback[-1].iterations > 0, 10.0)
            return handle, result

        handle, result = goal_result(PlanDemonstration.Goal(demonstration=str(fifo)))
        client.spin_until(result.done, 10.0)
        rows.append(("action goal, demonstration: a FIFO",
                     _short(f"status {result.result().status}, {result.result().result.message}"), serves()))
        action.destroy()

        # A client process that sends a 60 s goal and is then stopped (SIGINT) or killed (SIGKILL).
        leaver_code = f"""
import rclpy
from rclpy.action import ActionClient
from demo_planner_msgs.action import PlanDemonstration
rclpy.init(); n = rclpy.create_node('leaver')
c = ActionClient(n, PlanDemonstration, '/{name}/plan_demonstration'); c.wait_for_server(10)
f = c.send_goal_async(PlanDemonstration.Goal(task='{BLOCKED_TASK}', max_planning_time=60.0))
rclpy.spin_until_future_complete(n, f, timeout_sec=10); print('sent', flush=True)
rclpy.spin(n)
"""
        for sig, label in ((signal.SIGINT, "stopped (SIGINT)"), (signal.SIGKILL, "killed (SIGKILL)")):
            leaver = subprocess.Popen([sys.executable, "-c", leaver_code], stdout=subprocess.PIPE,
                                      stderr=subprocess.DEVNULL, text=True)
            leaver.stdout.readline()
            client.results.clear()
            client.spin_until(lambda: client.statuses and client.statuses[-1].get("state") == "planning"
                              and int(client.statuses[-1].get("iterations", 0)) > 0, 10.0)
            left = time.perf_counter()
            leaver.send_signal(sig)
            leaver.wait()
            ok = client.spin_until(lambda: any(r.message.startswith("cancelled") for r in client.results), 45.0)
            took = time.perf_counter() - left
            rows.append((f"action client process {label} during a 60 s goal",
                         _short(f"{client.results[-1].message}, {took:.2f} s after the client left" if ok
                                else "the job went on"), serves()))

        print("## Cases\n")
        print("| input | answer | serves the next valid request |")
        print("| --- | --- | --- |")
        for case, answer, served in rows:
            print(f"| {case} | {answer.replace('|', '/')} | {served} |")

        print("\n## Bursts of 100 requests from one client\n")
        print("| requests | answered | accepted | refused | lost |")
        print("| --- | --- | --- | --- | --- |")
        for wait in (False, True):
            futures = [client.plan_async(task="shelf_1", planner="keypoint", seed=i, wait=wait) for i in range(100)]
            client.spin_until(lambda futures=futures: all(f.done() for f in futures), 120.0)
            answered = [f.result() for f in futures if f.done()]
            accepted = sum(r.accepted for r in answered)
            print(f"| 100, wait {str(wait).lower()} | {len(answered)} | {accepted} | {len(answered) - accepted} "
                  f"| {100 - len(answered)} |")
            client.cancel()
            time.sleep(0.2)

        print("\n## Cancel -> result through the action (blocked_tunnel task, keypoint, 30 s limit)\n")
        print("| goal | state when cancelled | iterations | cancel -> result (ms) | status |")
        print("| --- | --- | --- | --- | --- |")
        action = ActionClient(client.node, PlanDemonstration, f"/{name}/plan_demonstration")
        action.wait_for_server(10.0)
        for k in range(args.goals):
            goal = PlanDemonstration.Goal(task=str(BLOCKED_TASK), max_planning_time=30.0, seed=k)
            running, running_result = goal_result(goal, until_planning=True)
            queued, queued_result = goal_result(goal)
            client.spin_until(lambda: False, 0.3)
            for label, handle, result in (("queued", queued, queued_result), ("planning", running, running_result)):
                started = time.perf_counter()
                handle.cancel_goal_async()
                client.spin_until(result.done, 10.0)
                latency = (time.perf_counter() - started) * 1e3
                answer = result.result()
                status = "CANCELED" if answer.status == GoalStatus.STATUS_CANCELED else \
                    f"{answer.status}: {_short(answer.result.message + ' ' + answer.result.result.message, 60)}"
                print(f"| {k + 1} | {label} | {answer.result.result.iterations} | {latency:.0f} | {status} |")
        action.destroy()
    finally:
        client.close()
        rclpy.try_shutdown()
        if node.poll() is None:
            node.send_signal(2)
            try:
                out, _ = node.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                node.kill()
                out, _ = node.communicate()
            joined = "worker joined" in out
            print(f"\nSIGINT: planner_node exited {node.returncode} "
                  f"({'worker joined' if joined else 'worker NOT joined'})")
        else:
            print(f"\nplanner_node had exited with {node.returncode}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
