"""The planner node's start-up arguments, checked so that none crashes the node or is lost in silence.

rcl parses `-p NAME:=VALUE` and `--params-file FILE` as YAML in C. A value it cannot read (a nested
list, a syntax error) is dropped without a word, and a parameter the node does not declare is kept
and never used: a typo (`queue_sise:=4`, on the command line or in a parameter file) left the
default in force. Before rclpy.init the values
and files are checked against the YAML bounds (bounded_yaml); once the node exists every name given
must be one it declares and must have reached it.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import yaml

from demo_planner_ros.bounded_yaml import check_yaml_bounds, load_yaml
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


def file_parameters(argv: list[str], node_names: Iterable[str]) -> dict[str, str]:
    """NAME -> its file, for the parameters that the --params-file files of argv give the node
    (under `/**`, `**` or one of `node_names`); nested mappings give dotted names."""
    out: dict[str, str] = {}
    keys = {"/**", "**", *node_names}
    for flag, file in _ros_args(argv):
        if flag not in _FILE_FLAGS:
            continue
        try:
            data = load_yaml(read_regular_file("--params-file", Path(file).expanduser(), MAX_TASK_BYTES)
                             .decode("utf-8", "replace"), f"--params-file {file}")
        except (ValueError, yaml.YAMLError):
            continue      # rcl reported it already, or check_before_init refused it
        for key, section in (data.items() if isinstance(data, dict) else ()):
            params = section.get("ros__parameters") if isinstance(section, dict) else None
            if str(key) in keys and isinstance(params, dict):
                out.update(dict.fromkeys(_dotted(params), file))
    return out


def _dotted(params: dict, prefix: str = "") -> Iterable[str]:
    for name, value in params.items():
        if isinstance(value, dict):
            yield from _dotted(value, f"{prefix}{name}.")
        else:
            yield f"{prefix}{name}"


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


def check_applied(argv: list[str], declared: Iterable[str], overrides: Iterable[str],
                  node_names: Iterable[str] = ()) -> None:
    """Every -p name, and every name a --params-file gives this node (named by any of
    `node_names`), must be declared by the node; every -p must have reached it (rcl parsed its value)."""
    known = set(declared) | set(BUILTIN_PARAMETERS)
    reached = set(overrides)
    given = given_parameters(argv)
    unknown = sorted(set(given) - known)
    in_files = file_parameters(argv, node_names)
    unknown += sorted(f"{name} (in {file})" for name, file in in_files.items() if name not in known)
    if unknown:
        raise StartupArgumentError(f"unknown parameter(s) {', '.join(unknown)} (parameters: "
                                   f"{', '.join(sorted(known))})")
    lost = [name for name in given if name not in reached]
    if lost:
        shown = "; ".join(f"{name}:={given[name][:60]!r}" for name in lost)
        raise StartupArgumentError(f"parameter value(s) that rcl could not read as YAML: {shown} "
                                   "(quote a string value, e.g. -p 'task:=\"...\"')")
