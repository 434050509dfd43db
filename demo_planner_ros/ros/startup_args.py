"""The planner node's start-up arguments, checked so that none crashes the node or is lost in silence.

rcl parses `-p NAME:=VALUE` and `--params-file FILE` as YAML in C. A value it cannot read (a nested
list, a syntax error) is dropped without a word, and a parameter the node does not declare is kept
and never used: a typo (`queue_sise:=4`) left the default in force. Before rclpy.init the values
and files are checked against the YAML bounds (bounded_yaml); once the node exists every name given
must be one it declares and must have reached it.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from demo_planner_ros.bounded_yaml import check_yaml_bounds
from demo_planner_ros.input_files import MAX_TASK_BYTES, InputFileError, read_regular_file

_PARAM_FLAGS = ("-p", "--param")
_FILE_FLAGS = ("--params-file",)
BUILTIN_PARAMETERS = ("use_sim_time",)   # every rclpy node declares it


class StartupArgumentError(ValueError):
    """A start-up argument the node refuses; the message names it."""


def _ros_args(argv: list[str]) -> Iterable[tuple[str, str]]:
    """(flag, value) pairs of the --ros-args sections of argv."""
    inside = False
    it = iter(argv)
    for arg in it:
        if arg == "--ros-args":
            inside = True
        elif arg == "--":
            inside = False
        elif inside and arg in _PARAM_FLAGS + _FILE_FLAGS:
            yield arg, next(it, "")


def given_parameters(argv: list[str]) -> dict[str, str]:
    """NAME -> VALUE text of every -p NAME:=VALUE (a `node:NAME` prefix is dropped)."""
    out = {}
    for flag, value in _ros_args(argv):
        if flag in _PARAM_FLAGS and ":=" in value:
            name, text = value.split(":=", 1)
            out[name.rsplit(":", 1)[-1]] = text
    return out


def check_before_init(argv: list[str]) -> None:
    """Refuse values and parameter files over the YAML bounds before rcl's C parser sees them."""
    for flag, value in _ros_args(argv):
        if flag in _FILE_FLAGS:
            try:
                text = read_regular_file("--params-file", Path(value).expanduser(), MAX_TASK_BYTES)
                check_yaml_bounds(text.decode("utf-8", "replace"), f"--params-file {value}")
            except InputFileError as exc:
                raise StartupArgumentError(str(exc)) from None
        elif ":=" in value:
            name, text = value.split(":=", 1)
            check_yaml_bounds(text, f"parameter {name}")


def check_applied(argv: list[str], declared: Iterable[str], overrides: Iterable[str]) -> None:
    """Every -p name must be declared by the node and must have reached it (rcl parsed its value)."""
    known = set(declared) | set(BUILTIN_PARAMETERS)
    reached = set(overrides)
    given = given_parameters(argv)
    unknown = sorted(set(given) - known)
    if unknown:
        raise StartupArgumentError(f"unknown parameter(s) {', '.join(unknown)} (parameters: "
                                   f"{', '.join(sorted(known))})")
    lost = [name for name in given if name not in reached]
    if lost:
        shown = "; ".join(f"{name}:={given[name][:60]!r}" for name in lost)
        raise StartupArgumentError(f"parameter value(s) that rcl could not read as YAML: {shown} "
                                   "(quote a string value, e.g. -p 'task:=\"...\"')")
