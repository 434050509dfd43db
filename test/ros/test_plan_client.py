"""`plan_client` as a user runs it, against a planner node over real DDS: wait: false tells where the
result will be, --action prints feedback and Ctrl-C cancels the goal."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from ros_harness import ServedNode

TIMEOUT_S = 60.0


@pytest.fixture
def served(ros_domain):
    node = ServedNode(ros_domain, "client_test")
    yield node
    node.close()


def _plan_client(served: ServedNode, *args: str) -> list[str]:
    return [sys.executable, "-m", "demo_planner_ros.ros.plan_client", "--service", f"/{served.name}/plan", *args]


def test_wait_false_prints_the_job_and_where_its_result_goes(served) -> None:
    done = subprocess.run(_plan_client(served, "{planner: keypoint, seed: 1, wait: false}"), env=dict(os.environ),
                          capture_output=True, text=True, timeout=TIMEOUT_S)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "response:" not in done.stdout          # no empty result block
    job = int(done.stdout.split("job ", 1)[1].split(":", 1)[0])
    assert f"ros2 topic echo --once /{served.name}/result" in done.stdout
    result = served.client.result_of(job, TIMEOUT_S)
    assert result is not None and result.success


def test_action_mode_prints_the_result(served) -> None:
    done = subprocess.run(_plan_client(served, "--action", "{planner: keypoint, seed: 1}"), env=dict(os.environ),
                          capture_output=True, text=True, timeout=TIMEOUT_S)
    assert done.returncode == 0, done.stdout + done.stderr
    result = yaml.safe_load(done.stdout.split("result:\n", 1)[1])
    assert result["accepted"] is True and result["result"]["success"] is True
    assert result["result"]["trajectory"]["points"].endswith(" points>")


def test_action_mode_feedback_and_ctrl_c_cancels_the_goal(served) -> None:
    process = subprocess.Popen(_plan_client(served, "--action", "{task: waiter, robot: kmr_iiwa, planner: keypoint}"),
                               env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    try:
        deadline = time.monotonic() + TIMEOUT_S
        while time.monotonic() < deadline:
            line = process.stdout.readline()
            if not line:
                break
            lines.append(line)
            if line.startswith("feedback:") and " search:" in line:
                break
        assert any(line.startswith("feedback: job ") for line in lines), "".join(lines)
        job = int(lines[-1].split("job ", 1)[1].split()[0])
        process.send_signal(signal.SIGINT)
        rest, _ = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 130, "".join(lines) + rest
    assert "cancelled the goal" in rest
    result = served.client.result_of(job, TIMEOUT_S)
    assert result is not None and not result.success and result.message.startswith("cancelled"), result
