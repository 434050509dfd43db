#!/usr/bin/env python3
"""Where one planning run's time goes, phase by phase, and inside `validate` rule by rule.

Runs `plan` once under cProfile and reads the cumulative time of the functions that make each phase
(start/goal check and reachability, the search, the shortcut, the fine check, densify, timing,
validate) and of validate's parts (reading the waypoints, rule 5's placement tests, rule 6, the
collision models per state, the collision samples). Then runs `validate_path` alone on the solved path
without the profiler, for its wall time, samples and cost per sample. The profiler slows Python code
more than native calls: read the shares, and the unprofiled times for seconds. Prints a table;
`--json FILE` writes the figures.

    .venv/bin/python tools/diagnose_phases.py --task gtamp_waiter_0 --robot kmr_iiwa --seed 1
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import sys
import time

from demo_planner_ros.planning.api import PlannerConfig, PlanRequest, parse_overrides, plan
from demo_planner_ros.planning.validation import validate_path

# (phase, module file suffix, function name): cumulative time of that function.
PHASES = [
    ("start/goal + reachability", "planning/rrt.py", "check_start_goal"),
    ("start/goal + reachability", "planning/reachability.py", "check_reachability"),
    ("search (RRT)", "planning/rrt.py", "solve"),
    ("shortcut", "planning/path.py", "shortcut"),
    ("fine check", "planning/planner.py", "path_valid"),
    ("fine check", "planning/rrt.py", "invalid_edges"),
    ("densify", "planning/path.py", "densify"),
    ("timing", "planning/timing.py", "time_parameterize"),
    ("validate", "planning/validation.py", "validate_path"),
]
VALIDATE_PARTS = [
    ("read waypoints", "planning/validation.py", "_read_waypoints"),
    ("rule 5 grasped or placed", "planning/validation.py", "_placed_flags"),
    ("rule 6 placed objects do not move", "planning/validation.py", "_check_placed_motion"),
    ("segment placements (platform)", "planning/validation.py", "_segment_placements"),
    ("collision models per state", "scene/scene.py", "checker_for"),
    ("collision samples", "scene/collision.py", "first_invalid_index"),
    ("sample interpolation", "scene/collision.py", "interpolate"),
]


def _cumulative(stats: pstats.Stats, file_suffix: str, name: str,
                caller_file: str | None = None) -> tuple[float, int]:
    """Cumulative seconds and calls of a function (only its calls from `caller_file`'s functions,
    when given: the checkers and collision samples serve the search too)."""
    seconds, calls = 0.0, 0
    for (file, _line, function), (_cc, nc, _tt, ct, callers) in stats.stats.items():
        if function != name or not file.endswith(file_suffix):
            continue
        if caller_file is None:
            seconds += ct
            calls += nc
        else:
            for (cfile, _cline, _cfunction), (_ccc, cnc, _ctt, cct) in callers.items():
                if cfile.endswith(caller_file):
                    seconds += cct
                    calls += cnc
    return seconds, calls


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="gtamp_waiter_0")
    parser.add_argument("--robot", default=None)
    parser.add_argument("--robot-pose", type=int, default=0)
    parser.add_argument("--planner", default="demo_guided")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--max-time", type=float, default=300.0)
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE")
    parser.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    args = parser.parse_args(argv)
    config = PlannerConfig().with_overrides(parse_overrides(args.param))
    request = PlanRequest(args.task, args.robot, args.robot_pose, planner=args.planner, seed=args.seed,
                          max_planning_time=args.max_time, config=config)
    profiler = cProfile.Profile()
    started = time.perf_counter()
    outcome = profiler.runcall(plan, request)
    wall = time.perf_counter() - started
    stats = pstats.Stats(profiler)
    total = sum(tt for (_cc, _nc, tt, _ct, _callers) in stats.stats.values())
    figures: dict = {"task": args.task, "robot": args.robot, "robot_pose": args.robot_pose, "planner": args.planner,
                     "seed": args.seed, "success": outcome.success, "iterations": outcome.iterations,
                     "planning_time_profiled_s": outcome.planning_time, "wall_profiled_s": wall,
                     "profile": outcome.profile, "phases": {}, "validate_parts": {}}
    print(f"{args.task} {args.robot or ''} pose {args.robot_pose} {args.planner} seed {args.seed}: "
          f"{'solved' if outcome.success else outcome.message}, {outcome.iterations} iterations, "
          f"{outcome.planning_time:.2f} s under the profiler (total profiled {total:.2f} s)")
    for title, table in (("phase", PHASES), ("inside validate", VALIDATE_PARTS)):
        key = "phases" if table is PHASES else "validate_parts"
        merged: dict[str, list[float]] = {}
        for phase, file, name in table:
            seconds, calls = _cumulative(stats, file, name, None if table is PHASES else "planning/validation.py")
            entry = merged.setdefault(phase, [0.0, 0])
            entry[0] += seconds
            entry[1] += calls
        print(f"\n| {title} | profiled s | share of the run | calls |\n|---|---|---|---|")
        for phase, (seconds, calls) in merged.items():
            figures[key][phase] = {"seconds": seconds, "calls": calls}
            print(f"| {phase} | {seconds:.2f} | {100 * seconds / max(total, 1e-9):.1f} % | {calls} |")
    if outcome.path is not None:
        started = time.perf_counter()
        report = validate_path(outcome.path, config.validation)
        seconds = time.perf_counter() - started
        q = outcome.path.configurations()
        length = float(abs(q[1:] - q[:-1]).sum())
        figures["validate_unprofiled"] = {"seconds": seconds, "valid": report.valid,
                                          "waypoints": len(outcome.path.waypoints),
                                          "checked_configurations": report.checked_configurations,
                                          "path_length_l1": length}
        print(f"\nvalidate alone, no profiler: {seconds:.2f} s, {'valid' if report.valid else 'REFUSED'}, "
              f"{len(outcome.path.waypoints)} waypoints, {report.checked_configurations} configurations "
              f"checked ({1e3 * seconds / max(report.checked_configurations, 1):.3f} ms each, all rules)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(figures, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
