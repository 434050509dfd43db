"""`demo-planner validate FILE`: re-check a saved path; one line per problem, exit 0 only if valid."""

from __future__ import annotations

import argparse

from demo_planner_ros.commands.arguments import number


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("path_file", help="path JSON written by `demo-planner plan --save-path`")
    parser.add_argument("--task", default=None, help="task YAML to check against (default: the path's task)")
    parser.add_argument("--resolution", type=number(0.0, open_lo=True), default=0.005,
                        help="rad per joint between checks (> 0)")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from demo_planner_ros.input_files import MAX_BAG_BYTES, check_regular_file
    from demo_planner_ros.planning.path import ManipulationPath
    from demo_planner_ros.planning.validation import ValidationParams, validate_path

    check_regular_file("path_file", args.path_file, MAX_BAG_BYTES)   # path files are of a bag's order
    path = ManipulationPath.load(args.path_file)
    try:
        q = np.array([w["q"] for w in path.waypoints], dtype=float)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{args.path_file}: waypoints must each have a q of numbers ({exc})") from None
    bad = np.flatnonzero(~np.all(np.isfinite(q.reshape(len(q), -1)), axis=1)) if q.size else []
    if len(bad):
        raise ValueError(f"{args.path_file}: waypoint {int(bad[0])} has a NaN or infinite joint value "
                         f"({len(bad)} such waypoint(s))")
    report = validate_path(path, ValidationParams(resolution=args.resolution), task_path=args.task)
    for problem in report.problems:
        print(problem)
    if report.valid:
        print(f"valid: {len(path.waypoints)} waypoints, {report.checked_configurations} configurations checked")
        return 0
    return 1
