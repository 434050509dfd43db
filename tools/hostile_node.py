"""Hostile input and load against real planner_node processes (issues 12 and 32); prints tables and
checks the floors of issue 32. Exit status 0 when every floor holds.

    .venv/bin/python tools/hostile_node.py [--short] [--goals 5] [--domain 42]

1. Cases: each bad input (request field, bag, frames, action goal), the node's answer, and whether
   the node still serves the next valid request (a keypoint plan of shelf_1 that must solve).
2. Bursts: N requests sent at once by C client processes (wait false and true): answered, lost.
3. Frames: the clear race, frames of 20 001 ids, a flood: what the node kept, refused, lost.
4. Orphans: a client process that leaves during a 60 s goal while another client stays; a wait=true
   caller that leaves: how long until its job is cancelled.
5. Cancel per phase, in process (`plan()` with a token cancelled inside the phase): cancel -> return.
6. Cancel -> result through the action, for a planning goal and a queued one.
7. SIGINT / SIGTERM per phase: the phase the job was in, and how long the node took to exit.
8. Floors: each of issue 32's floors, measured.
--short (the test suite's form, 39 s): the new cases, the clear race, one orphan, a burst of 300 from 3
clients, cancel in two phases, SIGTERM with a bomb bag in flight.
Everything stays on this machine (LOCALHOST, a domain of its own).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))     # hostile_inputs: the bags and files the tests use too
BLOCKED_TASK = ROOT / "test" / "ros" / "data" / "blocked_tunnel.yaml"
TIMEOUT_S = 30.0
PHASE_TASK = {"task": "shelf_3", "robot": "iiwa", "planner": "demo_guided"}   # every phase lasts 50-400 ms


def _short(text: str, n: int = 96) -> str:
    text = " ".join(text.split())
    return text if len(text) <= n else text[: n - 3] + "..."


def _table(title: str, header: list[str], rows: list[list]) -> None:
    print(f"\n## {title}\n")
    print("| " + " | ".join(header) + " |")
    print("|" + " --- |" * len(header))
    for row in rows:
        print("| " + " | ".join(str(c).replace("|", "/") for c in row) + " |")


def start_node(name: str, *params: str) -> subprocess.Popen:
    """A planner_node process; its log goes to a file (`node.log`): a pipe nobody reads fills up with
    the refusals' warnings and then blocks the node's logging."""
    args = [sys.executable, "-m", "demo_planner_ros.ros.planner_node", "--ros-args", "-r", f"__node:={name}",
            "-p", "name_check_time:=0.0"]
    for p in params:
        args += ["-p", p]
    log = Path(tempfile.mkstemp(prefix=f"{name}_", suffix=".log")[1])
    with open(log, "w") as out:
        node = subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT, text=True)
    node.log = log
    return node


def wait_exit(node: subprocess.Popen, timeout: float) -> str | None:
    """The node's log once it has exited, None if it is still running after `timeout`."""
    try:
        node.wait(timeout)
    except subprocess.TimeoutExpired:
        return None
    return node.log.read_text(errors="replace")


def peak_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


# ------------------------------------------------------------------------------------------ client code

BURST_CLIENT = """
import json, sys, rclpy
from demo_planner_ros.ros.plan_client import PlanClient
rclpy.init()
c = PlanClient(sys.argv[1], node_name='burst_' + sys.argv[2], action=False)
assert c.wait_for_service(60)
print('ready', flush=True); sys.stdin.readline()
fs = [c.plan_async(task='shelf_1', planner='keypoint', seed=i, wait=sys.argv[4] == 'true')
      for i in range(int(sys.argv[3]))]
c.spin_until(lambda: all(f.done() for f in fs), float(sys.argv[5]))
done = [f.result() for f in fs if f.done()]
print(json.dumps({'answered': len(done), 'accepted': sum(r.accepted for r in done)}), flush=True)
c.close(); rclpy.shutdown()
"""

LEAVER = """
import sys, rclpy
from rclpy.action import ActionClient
from demo_planner_msgs.action import PlanDemonstration
rclpy.init(); n = rclpy.create_node('leaver')
c = ActionClient(n, PlanDemonstration, sys.argv[1]); c.wait_for_server(10)
f = c.send_goal_async(PlanDemonstration.Goal(task=sys.argv[2], max_planning_time=60.0))
rclpy.spin_until_future_complete(n, f, timeout_sec=10); print('sent', flush=True)
rclpy.spin(n)
"""

WAITER = """
import sys, rclpy
from demo_planner_ros.ros.plan_client import PlanClient
rclpy.init(); c = PlanClient(sys.argv[1], node_name='waiter', action=False); c.wait_for_service(10)
f = c.plan_async(task=sys.argv[2], max_planning_time=60.0, wait=True); print('sent', flush=True)
c.spin_until(f.done, 120)
"""


def burst(service: str, total: int, clients: int, wait: bool, timeout: float = 120.0) -> dict:
    """`total` requests sent at once by `clients` processes: answered and accepted counts, seconds."""
    procs = [subprocess.Popen([sys.executable, "-c", BURST_CLIENT, service, f"{uuid.uuid4().hex[:6]}_{k}",
                               str(total // clients), str(wait).lower(), str(timeout)],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
             for k in range(clients)]
    for p in procs:
        p.stdout.readline()
    started = time.perf_counter()
    for p in procs:
        p.stdin.write("go\n")
        p.stdin.flush()
    answers = []
    for p in procs:
        line = p.stdout.readline()
        answers.append(json.loads(line) if line.strip() else {"answered": 0, "accepted": 0})
        p.wait(10)
    return {"answered": sum(a["answered"] for a in answers), "accepted": sum(a["accepted"] for a in answers),
            "seconds": time.perf_counter() - started}


# ------------------------------------------------------------------------------------------ in process

def cancel_per_phase(bomb: Path, short: bool) -> list[list]:
    """plan() with a token that cancels itself inside a phase: cancel -> return, in ms."""
    from demo_planner_ros.cancellation import PHASES, CancelToken
    from demo_planner_ros.planning.api import PlanRequest, plan

    class CancelIn(CancelToken):
        def __init__(self, target: str, delay: float):
            super().__init__()
            self.target, self.delay, self.at_cancel = target, delay, ""

        def entered(self, name: str) -> None:
            super().entered(name)
            if name == self.target:
                threading.Timer(self.delay, self._fire).start()

        def _fire(self) -> None:
            self.at_cancel = self.phase
            self.cancel()

    cases = [(p, PHASE_TASK, 0.02) for p in PHASES]
    cases.append(("reading the demonstration", {"task": "shelf_1", "planner": "keypoint",
                                                "demonstration": str(bomb)}, 0.5))
    if short:
        cases = [cases[3], cases[-1]]
    rows = []
    for target, fields, delay in cases:
        token = CancelIn(target, delay)
        outcome = plan(PlanRequest(seed=1, cancel=token, max_planning_time=60.0, **fields))
        latency = (time.perf_counter() - token.cancelled_at) * 1e3 if token.cancelled_at else float("nan")
        what = "bomb bag, 5 chunks" if "demonstration" in fields else f"{fields['task']} {fields.get('robot', '')}"
        rows.append([target, what, f"{delay * 1e3:.0f}", token.at_cancel or "(never cancelled)",
                     f"{latency:.1f}", outcome.message])
    return rows


def solved_and_validated() -> tuple[int, int]:
    """Plans that must solve, each path checked again by validate: (solved, refused by validate)."""
    from demo_planner_ros.planning.api import PlanRequest, plan
    from demo_planner_ros.planning.validation import validate_path

    solved = refused = 0
    for fields in ({"task": "shelf_1", "planner": "keypoint"}, {"task": "shelf_1", "planner": "demo_guided"},
                   PHASE_TASK):
        outcome = plan(PlanRequest(seed=1, **fields))
        if outcome.success:
            solved += 1
            refused += not validate_path(outcome.path).valid
    return solved, refused


# ------------------------------------------------------------------------------------------ signals

def signal_when(node: subprocess.Popen, client, target: str, sig: int, fields: dict) -> list:
    """Send one request to a running node and, when ~/status shows its job in `target`, send `sig`:
    the phase the job was in, the exit time, the exit status."""
    client.plan_async(max_planning_time=60.0, seed=1, **fields)
    seen = client.spin_until(lambda: client.statuses and client.statuses[-1].get("phase") == target, 30.0)
    sent = time.perf_counter()
    node.send_signal(sig)
    out = wait_exit(node, 10.0)
    took = time.perf_counter() - sent
    if out is None:
        node.kill()
        node.wait()
        return [target, signal.Signals(sig).name, "?", "HANG (killed after 10 s)", "", ""]
    at = re.search(r"stopping: cancelling jobs \(job \d+ in ([^)]*)\)", out)
    inner = re.search(r"stopped in ([0-9.]+) s \(worker (\w+)", out)
    return [target if seen else f"{target} (not seen)", signal.Signals(sig).name, at.group(1) if at else "idle",
            f"{took:.2f}", f"{inner.group(1)} s, worker {inner.group(2)}" if inner else "", node.returncode]


def signal_in_phase(target: str, sig: int, fields: dict, prefix: str) -> list:
    """signal_when on a node of its own."""
    from demo_planner_ros.ros.plan_client import PlanClient

    name = f"{prefix}_{uuid.uuid4().hex[:4]}"
    node = start_node(name, "planner:=keypoint")
    client = PlanClient(f"/{name}/plan", node_name=f"sig_{name}", action=False)
    try:
        if not client.wait_for_service(60.0):
            return [target, signal.Signals(sig).name, "node did not come up", "", "", ""]
        return signal_when(node, client, target, sig, fields)
    finally:
        client.close()
        if node.poll() is None:
            node.kill()
            node.wait()


# ------------------------------------------------------------------------------------------ main

def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--short", action="store_true", help="the test suite's short form (39 s on 2 loaded cores)")
    parser.add_argument("--goals", type=int, default=5, help="goals cancelled for the action latency table")
    parser.add_argument("--domain", type=int, default=42, help="ROS_DOMAIN_ID used (default 42)")
    args = parser.parse_args()
    os.environ["ROS_DOMAIN_ID"] = str(args.domain)
    short = args.short

    import rclpy
    from action_msgs.msg import GoalStatus
    from demo_planner_msgs.action import PlanDemonstration
    from demo_planner_msgs.msg import DemoFrame
    from geometry_msgs.msg import Pose
    from rclpy.action import ActionClient
    from rclpy.qos import qos_profile_sensor_data

    from demo_planner_ros.demonstration.mcap_io import read_demonstration_bag
    from demo_planner_ros.input_files import MAX_BAG_BYTES
    from demo_planner_ros.ros.conversions import frame_to_msg
    from demo_planner_ros.ros.plan_client import PlanClient
    from demo_planner_ros.scene.task import load_task
    from hostile_inputs import bomb_bag, deep_yaml, wide_frame_bag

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
    deep = deep_yaml(scratch / "deep.yaml")
    bomb = bomb_bag(scratch / "bomb.mcap")
    bomb5 = bomb_bag(scratch / "bomb5.mcap", chunks=5)
    wide = wide_frame_bag(scratch / "wide.mcap")
    long_name = "/tmp/" + "x" * 300 + ".mcap"
    floors: dict[str, tuple[str, bool]] = {}
    crashes = hangs = 0

    name = f"hostile_{uuid.uuid4().hex[:6]}"
    topic = f"/frames_{name}"
    node = start_node(name, "planner:=keypoint", f"demonstration_topic:={topic}", "queue_size:=4")
    rclpy.init()
    client = PlanClient(f"/{name}/plan", node_name=f"probe_{name}", action=False)
    rows: list[list] = []
    rss_after_bombs = rss_end = float("nan")
    bomb_signal = ["reading the demonstration", "SIGTERM", "not run", "", "", ""]
    try:
        if not client.wait_for_service(60.0):
            print("planner_node did not come up", file=sys.stderr)
            return 1

        def serves() -> str:
            nonlocal crashes
            if node.poll() is not None:
                crashes += 1
                return f"NO (exited {node.returncode})"
            try:
                r = client.plan(task="shelf_1", planner="keypoint", seed=1, wait=True, timeout=TIMEOUT_S)
            except Exception as exc:  # noqa: BLE001 -- a hang or a crash is what this row reports
                return f"NO ({type(exc).__name__}: {exc})"
            return "yes" if r.accepted and r.result.success else \
                f"NO ({_short(r.message if not r.accepted else r.result.message, 60)})"

        def request(case: str, clear: bool = False, **fields) -> None:
            nonlocal hangs
            try:
                r = client.plan(fields, wait=True, timeout=TIMEOUT_S)
                answer = (f"refused: {r.message}" if not r.accepted else
                          f"accepted, {'solved' if r.result.success else 'failed: ' + r.result.message}")
            except Exception as exc:  # noqa: BLE001
                hangs += 1
                answer = f"NO ANSWER ({type(exc).__name__}: {exc})"
            if clear:    # refused frames fail every topic request until ~/clear_demonstration
                client.clear_demonstration()
            rows.append([case + (" (then ~/clear_demonstration)" if clear else ""), _short(answer), serves()])

        def cancel_all() -> None:
            nonlocal hangs
            try:
                client.cancel()
            except Exception as exc:  # noqa: BLE001 -- no answer from ~/cancel is a hang
                hangs += 1
                rows.append(["~/cancel", f"NO ANSWER ({exc})", serves()])

        def settle_frames() -> dict:
            """Wait until the node's frame counts stop changing (best-effort frames in flight)."""
            last = None
            for _ in range(20):     # ~/status comes at 1 Hz: compare two of them
                client.spin_until(lambda: False, 1.1)
                now = client.statuses[-1] if client.statuses else None
                keys = ("buffered_frames", "rejected_frames", "lost_frames", "stale_frames")
                if now is not None and last is not None and all(now.get(k) == last.get(k) for k in keys):
                    return now
                last = now
            return last or {}

        # ---------------------------------------------------------------------- 1. cases
        request("task: YAML nested 30 000 deep (60 KB)", task=str(deep))
        request("demonstration: 26 KB bomb, one chunk inflating to 256 MiB", demonstration=str(bomb))
        request("demonstration: bomb over 5 chunks (1.7 M messages)", demonstration=str(bomb5))
        request("demonstration: frames of 20 001 object ids", demonstration=str(wide))
        request("task: /proc/self/mem", task="/proc/self/mem")
        if not short:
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
        try:
            client.plan(task="shelf_1\0junk", wait=True, timeout=TIMEOUT_S)
            nul = "sent (the node would have seen 'shelf_1')"
        except ValueError as exc:
            nul = f"refused by the client: {exc}"
        rows.append(["task: 'shelf_1\\0junk' (NUL byte)", _short(nul), serves()])
        rss_after_bombs = peak_rss_mb(node.pid)

        # ---------------------------------------------------------------------- 3. frames
        frame_rows: list[list] = []
        publisher = client.node.create_publisher(DemoFrame, topic, qos_profile_sensor_data)
        reliable = client.node.create_publisher(DemoFrame, topic, 1000)
        client.wait_for_reader(publisher, 10.0)
        frames = [frame_to_msg(f) for f in read_demonstration_bag(load_task("shelf_1").demonstration).frames]
        other = DemoFrame(object_ids=["sugar_box"], poses=[Pose()], grasped=[False])
        nan = DemoFrame(object_ids=["cracker_box"], poses=[Pose()], grasped=[False])
        nan.poses[0].position.x = float("nan")
        for msg in (other, nan):
            reliable.publish(msg)
        settle_frames()
        request("frames of another task + all-NaN frame, then ~/plan", clear=True, planner="keypoint")
        # The clear race: 960 frames, then ~/clear_demonstration at once; then the shelf_1 bag.
        for k in range(960):
            reliable.publish(frames[k % len(frames)])
        cleared = client.clear_demonstration()
        after = settle_frames()
        stale_buffered = int(after.get("buffered_frames", -1))
        for msg in frames:
            reliable.publish(msg)
            time.sleep(0.001)
        after = settle_frames()
        r = client.plan(planner="keypoint", wait=True, timeout=TIMEOUT_S)
        from_topic = r.accepted and r.result.demonstration == f"{len(frames)} frame(s) from {topic}"
        frame_rows.append(["960 frames, ~/clear_demonstration at once, then the 192 frames of the shelf_1 bag",
                           _short(cleared.message, 50), f"{after.get('stale_frames')} stale",
                           f"{stale_buffered} buffered after the clear; plan: "
                           f"{r.result.demonstration if r.accepted else r.message}"])
        floors["0 frames from before a clear planned after it"] = (
            f"{stale_buffered} buffered after the clear, plan from {len(frames)} frames: {from_topic}",
            stale_buffered == 0 and from_topic)
        client.clear_demonstration()
        frame_cases = [] if short else ["wide", "flood"]
        wide_msg = DemoFrame(object_ids=[f"o{i}" for i in range(20001)], poses=[Pose()] * 20001,
                             grasped=[False] * 20001)

        def frame_row(case: str, counted: str) -> None:
            """A topic plan and a clear after the frames of `case`; `counted` names the status counts shown."""
            counts = settle_frames()
            r = client.plan(planner="keypoint", wait=True, timeout=TIMEOUT_S)
            cleared = client.clear_demonstration()
            frame_rows.append([case, _short(cleared.message, 90),
                               f"{counted} {counts.get(f'{counted}_frames')}, lost {counts.get('lost_frames')} "
                               "(since start)", _short(r.message if not r.accepted else
                                                       "ACCEPTED: " + r.result.demonstration, 90)])

        if "wide" in frame_cases:
            for _ in range(3):
                reliable.publish(wide_msg)
            frame_row("3 frames of 20 001 ids (1.5 MB each), reliable", "rejected")
        if "flood" in frame_cases:
            for k in range(18000):
                publisher.publish(frames[k % len(frames)])
            frame_row("flood of 18 000 frames at full speed, best effort", "buffered")
        rows.append(["(after the frame cases)", "", serves()])

        # ---------------------------------------------------------------------- 4. orphans
        orphan_rows: list[list] = []
        staying = ActionClient(client.node, PlanDemonstration, f"/{name}/plan_demonstration")
        staying.wait_for_server(10.0)
        handle_fifo = staying.send_goal_async(PlanDemonstration.Goal(demonstration=str(fifo)))
        client.spin_until(handle_fifo.done, 10.0)
        res = handle_fifo.result().get_result_async()
        client.spin_until(res.done, 10.0)
        rows.append(["action goal, demonstration: a FIFO",
                     _short(f"status {res.result().status}, {res.result().result.message}"), serves()])
        leavers = [(LEAVER, signal.SIGINT, "action client process stopped (SIGINT)")]
        if not short:
            leavers += [(LEAVER, signal.SIGKILL, "action client process killed (SIGKILL)"),
                        (WAITER, signal.SIGKILL, "wait=true ~/plan caller killed (SIGKILL)")]
        for code, sig, label in leavers:
            target = f"/{name}/plan_demonstration" if code is LEAVER else f"/{name}/plan"
            leaver = subprocess.Popen([sys.executable, "-c", code, target, str(BLOCKED_TASK)], stdout=subprocess.PIPE,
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
            orphan_rows.append([label + ", a second action client alive",
                                _short(client.results[-1].message if ok else "the job went on (60 s limit)"),
                                f"{took:.2f}" if ok else "> 45"])
            floors.setdefault("work follows its caller (orphaned jobs cancelled)", ("", True))
            text, held = floors["work follows its caller (orphaned jobs cancelled)"]
            when = f"{took:.1f} s" if ok else "NOT cancelled"
            floors["work follows its caller (orphaned jobs cancelled)"] = (
                (text + "; " if text else "") + f"{label}: {when}", held and ok)
            cancel_all()

        # ---------------------------------------------------------------------- 6. cancel via the action
        action_rows: list[list] = []
        action_latencies: list[float] = []
        for k in range(0 if short else args.goals):     # (test_hostile_input covers these in short)
            goal = PlanDemonstration.Goal(task=str(BLOCKED_TASK), max_planning_time=30.0, seed=k)
            handles = []
            for until_planning in (True, False):
                feedback: list = []
                sent = staying.send_goal_async(goal, feedback_callback=lambda m, fb=feedback: fb.append(m.feedback))
                client.spin_until(sent.done, 10.0)
                handle = sent.result()
                if until_planning:
                    client.spin_until(lambda fb=feedback: fb and fb[-1].state == "search" and fb[-1].iterations > 0,
                                      10.0)
                handles.append((handle, handle.get_result_async()))
            client.spin_until(lambda: False, 0.3)
            for label, (handle, result) in (("queued", handles[1]), ("planning", handles[0])):
                started = time.perf_counter()
                handle.cancel_goal_async()
                client.spin_until(result.done, 10.0)
                latency = (time.perf_counter() - started) * 1e3
                action_latencies.append(latency)
                answer = result.result()
                status = "CANCELED" if answer.status == GoalStatus.STATUS_CANCELED else f"{answer.status}"
                action_rows.append([k + 1, label, answer.result.result.iterations, f"{latency:.0f}", status])
        staying.destroy()
        rows.append(["(after the orphans and the action cancels)", "", serves()])

        # ---------------------------------------------------------------------- 2. bursts
        burst_rows: list[list] = []
        plans = [(300, 3, False)] if short else [(100, 1, False), (100, 1, True), (300, 1, False), (300, 10, False),
                                                  (300, 10, True), (1000, 10, False), (1000, 10, True)]
        for total, clients, wait in plans:
            b = burst(f"/{name}/plan", total, clients, wait)
            burst_rows.append([total, clients, str(wait).lower(), b["answered"], b["accepted"],
                               b["answered"] - b["accepted"], total - b["answered"], f"{b['seconds']:.1f}"])
            if total == 1000 or short:
                key = f"0 unanswered in the {total}-request burst from {clients} clients"
                text, held = floors.get(key, ("", True))
                floors[key] = ((text + "; " if text else "") + f"wait {str(wait).lower()}: "
                               f"{total - b['answered']} unanswered", held and b["answered"] == total)
            cancel_all()
            time.sleep(0.2)
        rows.append(["(after the bursts)", "", serves()])
        # The last case: SIGTERM with a bomb bag in flight (the node then exits; its peak RSS first).
        rss_end = peak_rss_mb(node.pid)
        bomb_signal = signal_when(node, client, "reading the demonstration", signal.SIGTERM,
                                  {"task": "shelf_1", "demonstration": str(bomb5)})
        bomb_signal[0] += " (bomb bag, 5 chunks; the cases' node)"
    finally:
        client.close()
        if node.poll() is None:
            node.kill()
            node.wait()
            hangs += 1
        elif node.returncode != 0:
            crashes += 1
    end = f"the cases' node: peak RSS {rss_after_bombs:.0f} MB after the bomb bags, {rss_end:.0f} MB after every case"

    _table("Cases (one node, serial)", ["input", "answer", "serves the next valid request"], rows)
    _table("Frames", ["published", "~/clear_demonstration answered", "node counts", "next topic plan"], frame_rows)
    _table("Orphaned work", ["caller", "result", "left -> cancelled (s)"], orphan_rows)
    if action_rows:
        _table("Cancel -> result through the action (blocked_tunnel task, keypoint)",
               ["goal", "state when cancelled", "iterations", "cancel -> result (ms)", "status"], action_rows)
    _table("Bursts: requests sent at once by client processes (shelf_1, keypoint, queue_size 4)",
           ["requests", "clients", "wait", "answered", "accepted", "refused", "lost", "s to all answers"], burst_rows)
    print(f"\n{end}")

    # -------------------------------------------------------------------------- 5. and 7. per phase
    phase_rows = cancel_per_phase(bomb5, short)
    _table("Cancel per phase, in process (plan() with its token cancelled `delay` ms into the phase)",
           ["phase", "problem", "delay (ms)", "phase at the cancel", "cancel -> return (ms)", "outcome"], phase_rows)
    from demo_planner_ros.cancellation import PHASES

    signal_cases = [] if short else \
        [(p, s, PHASE_TASK) for p in PHASES for s in (signal.SIGINT, signal.SIGTERM)] + \
        [("reading the demonstration", signal.SIGINT, {"task": "shelf_1", "demonstration": str(bomb5)})] + \
        [("search", s, {"task": str(BLOCKED_TASK)}) for s in (signal.SIGINT, signal.SIGTERM)]
    signal_rows = [bomb_signal] + [signal_in_phase(p, s, f, f"sig_{name}") for p, s, f in signal_cases]
    _table("SIGINT / SIGTERM per phase (one node each; the signal is sent when ~/status shows the phase)",
           ["phase targeted", "signal", "job's phase at the signal", "signal -> exit (s)", "node's own count",
            "exit status"], signal_rows)

    solved, refused = (0, 0) if short else solved_and_validated()
    latencies = [float(r[4]) for r in phase_rows]
    exits = [float(r[3]) for r in signal_rows if re.fullmatch(r"[0-9.]+", str(r[3]))]
    floors["0 crashes and 0 hangs over the suite"] = (f"{crashes} crashes, {hangs} hangs", crashes == 0 and hangs == 0)
    floors["cancel < 100 ms in every phase (token cancelled -> plan() returns)"] = (
        f"max {max(latencies):.0f} ms over {len(latencies)} cancels", max(latencies) < 100)
    if action_latencies:
        ordered = sorted(action_latencies)
        floors["cancel < 100 ms through the action, end to end (client -> DDS -> node -> result)"] = (
            f"median {ordered[len(ordered) // 2]:.0f} ms, max {ordered[-1]:.0f} ms over {len(ordered)} goals "
            f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)", ordered[-1] < 100)
    floors["SIGINT/SIGTERM end the node < 1 s in every phase"] = (
        f"max {max(exits):.2f} s over {len(exits)} of {len(signal_rows)} runs, exit status "
        f"{sorted({r[5] for r in signal_rows}, key=str)}", len(exits) == len(signal_rows) and max(exits) < 1.0
        and all(r[5] == 0 for r in signal_rows))
    floors["peak RSS under the bomb bags < 1 GB"] = (f"{rss_end:.0f} MB", rss_end < 1024)
    if not short:
        floors["0 successes validate refuses"] = (f"{refused} of {solved} solved plans refused", refused == 0)
    rclpy.try_shutdown()
    _table("Floors (issue 32)", ["floor", "measured", "holds"],
           [[k, v, "yes" if ok else "NO"] for k, (v, ok) in floors.items()])
    return 0 if all(ok for _, ok in floors.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
