"""planner_node driven by the real `ros2` command-line tool, as a ROS user drives it.

The `ros2` here is ros2cli's own jazzy sources (../shared/ros2cli, installed into the venv by
`make test`), not a client of ours. One `planner_node` process serves the module on a DDS domain of
its own. Every `ros2 ...` line of the README's ROS section is run here, exactly as written: the
README and this file cannot drift apart (test_readme_ros2_lines_are_the_ones_tested)."""

from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import next_domain_id

REPO = Path(__file__).resolve().parents[2]
ROS2 = Path(sys.executable).with_name("ros2")
SHARED_CLI = REPO.parent / "shared" / "ros2cli"
NODE = "/planner_node"
CALL_TIMEOUT_S = 60.0

if not ROS2.exists():
    reason = (f"no `ros2` in {ROS2.parent}: `make test` installs it from {SHARED_CLI}"
              if SHARED_CLI.exists() else
              f"{SHARED_CLI} is absent (the real ros2 CLI is not a wheel): these tests need it")
    pytest.skip(reason, allow_module_level=True)


def readme_ros2_lines() -> list[str]:
    """The `ros2 ...` command lines of the README's code blocks, comments cut off."""
    text = (REPO / "README.md").read_text()
    lines = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.DOTALL):
        for line in block.splitlines():
            line = line.strip()
            if line.startswith("ros2 "):
                lines.append(line.split("  #")[0].strip())
    return lines


@pytest.fixture(scope="module")
def cli_env():
    """The environment of a user's terminal: this test's own domain, loopback only, the venv's
    interfaces on AMENT_PREFIX_PATH (as sourcing a ROS install sets it)."""
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(next_domain_id()), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               AMENT_PREFIX_PATH=os.pathsep.join(filter(None, [sys.prefix, env.get("AMENT_PREFIX_PATH")])),
               PYTHONUNBUFFERED="1")
    env["PATH"] = os.pathsep.join([str(ROS2.parent), env.get("PATH", "")])
    return env


@pytest.fixture(scope="module")
def node(cli_env):
    """`planner_node` as the README starts it (keypoint by default: the plans here take 0.1-0.3 s)."""
    args = [str(ROS2.with_name("planner_node")), "--ros-args", "-p", "task:=shelf_1", "-p", "robot:=panda",
            "-p", "planner:=keypoint", "-p", "name_check_time:=0.0"]
    process = subprocess.Popen(args, env=cli_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + CALL_TIMEOUT_S
        while time.monotonic() < deadline:
            assert process.poll() is None, process.stdout.read()
            listed = ros2("service", "list", env=cli_env, check=False)
            if f"{NODE}/plan\n" in listed.stdout:
                break
            time.sleep(0.5)
        else:
            pytest.fail("planner_node's ~/plan never showed in `ros2 service list`")
        yield process
    finally:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        subprocess.run([str(ROS2), "daemon", "stop"], env=cli_env, capture_output=True, timeout=30)


def ros2(*args: str, env: dict, check: bool = True, timeout: float = CALL_TIMEOUT_S) -> subprocess.CompletedProcess:
    result = subprocess.run([str(ROS2), *args], env=env, capture_output=True, text=True, timeout=timeout)
    if check:
        assert result.returncode == 0, f"ros2 {shlex.join(args)} failed:\n{result.stdout}\n{result.stderr}"
    return result


def run_line(line: str, env: dict, check: bool = True) -> subprocess.CompletedProcess:
    words = shlex.split(line)
    assert words[0] == "ros2"
    return ros2(*words[1:], env=env, check=check)


def _lines_starting(prefix: str) -> list[str]:
    found = [line for line in readme_ros2_lines() if line.startswith(prefix)]
    assert found, f"the README shows no `{prefix} ...` line"
    return found


# What each README line must show, by the line's start. A README line that none of these covers
# fails test_readme_ros2_lines_are_the_ones_tested.
COVERED = (
    "ros2 interface show demo_planner_msgs/",
    "ros2 service call /planner_node/plan ",
    "ros2 topic echo --once /planner_node/result",
    "ros2 topic echo --once /planner_node/trajectory",
    "ros2 action send_goal --feedback /planner_node/plan_demonstration ",
    "ros2 param list /planner_node",
    "ros2 param describe /planner_node ",
    "ros2 param set /planner_node ",
    "ros2 service call /planner_node/clear_demonstration ",
    "ros2 service call /planner_node/cancel ",
    "ros2 service call /planner_node/plan_demonstration/_action/cancel_goal ",
    "ros2 node info /planner_node",
    "ros2 action info /planner_node/plan_demonstration",
)


def test_readme_ros2_lines_are_the_ones_tested() -> None:
    lines = readme_ros2_lines()
    assert lines, "the README shows no ros2 command"
    uncovered = [line for line in lines if not line.startswith(COVERED)]
    assert not uncovered, f"README ros2 lines no test runs: {uncovered}"


def test_interface_show(cli_env) -> None:
    for line in _lines_starting("ros2 interface show demo_planner_msgs/"):
        shown = run_line(line, cli_env).stdout
        assert "string task" in shown and "uint32 seed" in shown, shown


def test_service_call_wait_true_and_false(node, cli_env) -> None:
    lines = _lines_starting("ros2 service call /planner_node/plan ")
    waited = [line for line in lines if "wait: true" in line]
    queued = [line for line in lines if "wait: false" in line]
    assert waited and queued, "the README shows ~/plan with wait: true and wait: false"

    answer = run_line(waited[0], cli_env).stdout
    assert "accepted=True" in answer and "success=True" in answer, answer
    assert "ManipulationStep(action='grasp', object_id='cracker_box'" in answer, answer

    answer = run_line(queued[0], cli_env).stdout
    assert "accepted=True" in answer, answer
    job_id = int(re.search(r"job_id=(\d+)", answer).group(1))
    # The job runs after the answer; its result is latched on ~/result.
    deadline = time.monotonic() + CALL_TIMEOUT_S
    while time.monotonic() < deadline:
        echoed = run_line(_lines_starting("ros2 topic echo --once /planner_node/result")[0], cli_env).stdout
        if f"job_id: {job_id}\n" in echoed:
            break
        time.sleep(0.2)
    else:
        pytest.fail(f"job {job_id}'s result never latched on ~/result: {echoed}")
    assert "success: true" in echoed, echoed


def test_topic_echo_latched_trajectory(node, cli_env) -> None:
    run_line(_lines_starting("ros2 service call /planner_node/plan ")[0], cli_env)
    echoed = run_line(_lines_starting("ros2 topic echo --once /planner_node/trajectory")[0], cli_env).stdout
    assert "- panda_joint1" in echoed and "time_from_start:" in echoed, echoed


def test_action_send_goal_with_feedback(node, cli_env) -> None:
    line = _lines_starting("ros2 action send_goal --feedback /planner_node/plan_demonstration ")[0]
    shown = run_line(line, cli_env).stdout
    assert "Goal accepted" in shown, shown
    assert "Feedback:" in shown and "job_id:" in shown, shown
    assert "Goal finished with status: SUCCEEDED" in shown, shown
    assert "success: true" in shown, shown


# A plan that takes seconds (the KMR iiwa's waiter), to be cancelled while it plans.
LONG_GOAL = "{task: waiter, robot: kmr_iiwa, planner: keypoint, seed: 1}"


def _goal_planning(env: dict) -> tuple[subprocess.Popen, list[str], int]:
    """`ros2 action send_goal --feedback` of LONG_GOAL, read until its feedback says it searches."""
    process = subprocess.Popen(
        [str(ROS2), "action", "send_goal", "--feedback", f"{NODE}/plan_demonstration",
         "demo_planner_msgs/action/PlanDemonstration", LONG_GOAL],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    seen: list[str] = []
    deadline = time.monotonic() + CALL_TIMEOUT_S
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        if not line:
            break
        seen.append(line)
        if line.strip() == "state: search":
            break
    job = re.search(r"job_id: (\d+)", "".join(seen))
    if line.strip() != "state: search" or job is None:
        process.kill()
        pytest.fail("the goal never reported planning:\n" + "".join(seen))
    return process, seen, int(job.group(1))


def _finish(process: subprocess.Popen, seen: list[str]) -> str:
    try:
        rest, _ = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    return "".join(seen) + rest


def _latched_result(job_id: int, env: dict) -> str:
    deadline = time.monotonic() + CALL_TIMEOUT_S
    while time.monotonic() < deadline:
        echoed = ros2("topic", "echo", "--once", f"{NODE}/result", env=env).stdout
        if f"job_id: {job_id}\n" in echoed:
            return echoed
        time.sleep(0.2)
    pytest.fail(f"job {job_id}'s result never latched on ~/result")


def test_action_goal_cancelled_through_cancel_goal(node, cli_env) -> None:
    process, seen, _ = _goal_planning(cli_env)
    cancel = _lines_starting("ros2 service call /planner_node/plan_demonstration/_action/cancel_goal ")[0]
    answer = run_line(cancel, cli_env).stdout
    assert "goals_canceling=[action_msgs.msg.GoalInfo(" in answer, answer
    shown = _finish(process, seen)
    assert "Goal finished with status: CANCELED" in shown, shown
    assert "message: cancelled" in shown, shown


def test_action_goal_cancelled_by_ctrl_c(node, cli_env) -> None:
    # Jazzy's ros2cli (0.32.2) often prints "Exception while canceling goal: None" on Ctrl-C: rclpy's
    # own SIGINT handler has shut its context down before the cancel answer comes (ros2/rclpy#1390).
    # The node cancels the goal all the same, since its client has left.
    process, seen, job_id = _goal_planning(cli_env)
    process.send_signal(signal.SIGINT)
    _finish(process, seen)
    echoed = _latched_result(job_id, cli_env)
    # Cancelled by the request where it got out, else by the node when the client left.
    assert "success: false" in echoed and re.search(r"message: '?cancelled", echoed), echoed
    # The node is free again: the next plan is served at once.
    answer = run_line(_lines_starting("ros2 service call /planner_node/plan ")[0], cli_env).stdout
    assert "success=True" in answer, answer


def test_param_list_is_what_planner_node_help_lists(node, cli_env) -> None:
    listed = run_line(_lines_starting("ros2 param list /planner_node")[0], cli_env).stdout.split()
    ours = set(listed) - {"/planner_node:", "use_sim_time", "start_type_description_service"}
    helped = subprocess.run([str(ROS2.with_name("planner_node")), "--help"], env=cli_env, capture_output=True,
                            text=True, timeout=CALL_TIMEOUT_S).stdout
    documented = set(re.findall(r"^  (\w+) \(default", helped, flags=re.MULTILINE))
    assert ours and ours == documented, (sorted(ours - documented), sorted(documented - ours))


def test_param_describe_and_out_of_range_set(node, cli_env) -> None:
    described = run_line(_lines_starting("ros2 param describe /planner_node ")[0], cli_env).stdout
    assert "Type: double" in described and "Min value:" in described and "Max value:" in described, described
    for line in _lines_starting("ros2 param set /planner_node "):
        answer = run_line(line, cli_env, check=False)
        assert "Setting parameter failed" in answer.stdout + answer.stderr, answer


def test_trigger_services_and_node_info(node, cli_env) -> None:
    cleared = run_line(_lines_starting("ros2 service call /planner_node/clear_demonstration ")[0], cli_env).stdout
    assert "success=True" in cleared, cleared
    cancelled = run_line(_lines_starting("ros2 service call /planner_node/cancel ")[0], cli_env).stdout
    assert "std_srvs.srv.Trigger_Response(" in cancelled, cancelled
    action = run_line(_lines_starting("ros2 action info /planner_node/plan_demonstration")[0], cli_env).stdout
    assert "Action servers: 1\n    /planner_node" in action, action
    info = run_line(_lines_starting("ros2 node info /planner_node")[0], cli_env).stdout
    for name in ("/planner_node/plan:", "/planner_node/plan_demonstration:", "/planner_node/result:",
                 "/demonstration/frames:"):
        assert name in info, info
