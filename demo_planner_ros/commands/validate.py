"""`demo-planner validate FILE`: re-check a saved path; one line per problem, exit 0 only if valid."""

from __future__ import annotations

import argparse

from demo_planner_ros.input_files import MAX_BAG_BYTES, check_regular_file
from demo_planner_ros.planning.api import PlannerConfig
from demo_planner_ros.planning.path import ManipulationPath
from demo_planner_ros.planning.validation import validate_path


def run(args: argparse.Namespace) -> int:
    check_regular_file("path_file", args.path_file, MAX_BAG_BYTES)   # path files are of a bag's order
    # A NaN waypoint or a bad resolution is a ValueError from validation: one clear line, exit 2.
    # The planner's validation section, the one `plan` checks its paths with.
    params = PlannerConfig().with_overrides({} if args.resolution is None else
                                            {"validation.resolution": args.resolution}).validation
    path = ManipulationPath.load(args.path_file)
    report = validate_path(path, params, task=args.task)
    for problem in report.problems:
        print(problem)
    if report.valid:
        print(f"valid: {len(path.waypoints)} waypoints, {report.checked_configurations} configurations checked")
        return 0
    return 1
