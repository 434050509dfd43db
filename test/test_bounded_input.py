"""Bounded parsing (issue 32): YAML nested past the C composer's stack is refused, not a SIGSEGV, in
task files, request arguments and the node's start-up arguments; files that cannot be read name
their field; the small CLI cases (bag_play's rate and topic, validate on unreadable files)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from demo_planner_ros.bounded_yaml import MAX_YAML_DEPTH, YamlBoundError, check_yaml_bounds, load_yaml
from demo_planner_ros.ros.startup_args import StartupArgumentError, check_applied, check_before_init
from demo_planner_ros.scene.task import TASKS_DIR, TaskError, load_task

# 30 000 levels took the process down with SIGSEGV (exit 139) before the bound (2026-12-24).
DEEP = {"flow": "name: " + "[" * 30000 + "]" * 30000, "block": "- " * 30000 + "x",
        "mapping": "{a: " * 30000 + "}" * 30000}


@pytest.mark.parametrize("kind", sorted(DEEP))
def test_deep_yaml_is_refused_naming_where_and_the_bound(kind: str) -> None:
    with pytest.raises(YamlBoundError, match=rf"^task: deep.yaml: YAML nested more than {MAX_YAML_DEPTH} levels"):
        check_yaml_bounds(DEEP[kind], "task: deep.yaml")


def test_the_bound_leaves_room_for_real_files() -> None:
    assert load_yaml("[" * MAX_YAML_DEPTH + "]" * MAX_YAML_DEPTH, "x") is not None
    for path in TASKS_DIR.glob("*.yaml"):
        check_yaml_bounds(path.read_text(), str(path))


def test_a_deep_task_file_is_a_task_error_in_process(tmp_path: Path) -> None:
    deep = tmp_path / "deep.yaml"
    deep.write_text(DEEP["flow"])
    with pytest.raises(TaskError, match=f"task: {deep}: YAML nested more than"):
        load_task(deep)


def _cli(*args: str, module: str = "demo_planner_ros.cli") -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=60)


def test_plan_and_validate_refuse_what_they_cannot_read(tmp_path: Path) -> None:
    deep = tmp_path / "deep.yaml"
    deep.write_text(DEEP["block"])
    done = _cli("plan", "--task", str(deep))
    assert done.returncode == 2 and "YAML nested more than" in done.stderr, (done.returncode, done.stderr)
    binary = tmp_path / "path.json"
    binary.write_bytes(b"\xff\xfe\x00junk")
    for path, reason in ((binary, f"path_file: {binary}: not UTF-8 text"),
                         ("/proc/self/mem", "path_file: cannot read /proc/self/mem")):
        done = _cli("validate", str(path))
        assert done.returncode == 2 and reason in done.stderr, done.stderr
        assert "Traceback" not in done.stderr


def test_task_proc_self_mem_names_the_field() -> None:
    with pytest.raises(TaskError, match=r"^task: cannot read /proc/self/mem \(Input/output error\)"):
        load_task("/proc/self/mem")


# ------------------------------------------------------------------------------ start-up arguments

def test_start_up_values_and_files_over_the_bound_are_refused_before_rcl(tmp_path: Path) -> None:
    with pytest.raises(YamlBoundError, match="parameter robot: YAML nested"):
        check_before_init(["planner_node", "--ros-args", "-p", "robot:=" + "[" * 100 + "]" * 100])
    params = tmp_path / "params.yaml"
    params.write_text("planner_node:\n  ros__parameters:\n    robot: " + DEEP["flow"][6:] + "\n")
    with pytest.raises(YamlBoundError, match=f"--params-file {params}: YAML nested"):
        check_before_init(["planner_node", "--ros-args", "--params-file", str(params)])
    with pytest.raises(StartupArgumentError, match="--params-file: /dev/zero is a character device"):
        check_before_init(["planner_node", "--ros-args", "--params-file", "/dev/zero"])


def test_unknown_and_unread_start_up_parameters_are_named() -> None:
    argv = ["planner_node", "--ros-args", "-p", "queue_sise:=3"]
    with pytest.raises(StartupArgumentError, match=r"unknown parameter\(s\) queue_sise"):
        check_applied(argv, ["queue_size"], {"queue_sise": 3})
    argv = ["planner_node", "--ros-args", "-p", "robot:=[[a]"]    # rcl drops what it cannot parse
    with pytest.raises(StartupArgumentError, match="rcl could not read as YAML: robot"):
        check_applied(argv, ["robot"], {})
    check_applied(["planner_node", "--ros-args", "-p", "planner_node:robot:=ur5"], ["robot"], {"robot": "ur5"})


def test_unknown_names_in_a_parameter_file_are_named(tmp_path: Path) -> None:
    params = tmp_path / "params.yaml"
    params.write_text("planner_node:\n  ros__parameters:\n    queue_sise: 3\n    robot: ur5\n"
                      "other_node:\n  ros__parameters:\n    anything: 1\n")
    argv = ["planner_node", "--ros-args", "--params-file", str(params)]
    with pytest.raises(StartupArgumentError, match=rf"unknown parameter\(s\) queue_sise \(in {params}\)"):
        check_applied(argv, ["queue_size", "robot"], {"robot": "ur5"}, ["planner_node", "/planner_node"])
    check_applied(argv, ["queue_size", "robot"], {"robot": "ur5"}, ["renamed"])    # not this node's section


@pytest.mark.parametrize("args, expected", [
    (["-p", "queue_sise:=3"], "unknown parameter(s) queue_sise"),
    (["-p", "task:="], "Couldn't parse parameter override rule: '-p task:='"),
    (["-p", "demonstration_topic:=bad topic"], "demonstration_topic: failed to resolve name"),
    (["-p", "robot:=" + "[" * 100 + "]" * 100], "parameter robot: YAML nested more than"),
    # A declared parameter of the robot description: read (and refused for what it says), not unknown.
    (["-p", "robot_description:=<robot", "-p", "franka_hand_flange:=link_eef"], "robot_description: "),
])
def test_the_node_refuses_bad_start_up_arguments_in_one_line(args: list[str], expected: str) -> None:
    done = _cli("--ros-args", *args, "-p", "name_check_time:=0.0", module="demo_planner_ros.ros.planner_node")
    assert done.returncode == 2, done.stdout + done.stderr
    assert expected in done.stdout + done.stderr and "Traceback" not in done.stderr, done.stdout + done.stderr


@pytest.mark.parametrize("args, expected", [
    (["--rate", "1e-9"], "--rate must be within [0.001, 1000], got 1e-09"),
    (["--rate", "nan"], "--rate must be within"),
    (["--topic", "bad topic", "--wait-for-subscriber", "0"], "--topic 'bad topic'"),
])
def test_bag_play_refuses_bad_arguments_in_one_line(args: list[str], expected: str) -> None:
    bag = load_task("shelf_1").demonstration
    done = _cli(str(bag), *args, module="demo_planner_ros.ros.bag_play")
    assert done.returncode == 1 and expected in done.stderr, done.stderr
    assert "Traceback" not in done.stderr
