"""The `demo-planner` command. Each subcommand lives in the module that owns its work; this file only
parses arguments and turns library errors into one clear line and a non-zero exit status."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable

from demo_planner_ros.commands import arguments as a

# name -> (module, help, its arguments). Each module has `run(args) -> int` and imports what it needs
# at its top; the arguments live in the light commands.arguments, so that building the parser
# (every `--help`) imports no command: only the one that runs is imported.
SUBCOMMANDS: dict[str, tuple[str, str, Callable[[argparse.ArgumentParser], None]]] = {
    "tasks": ("demo_planner_ros.commands.tasks", "list tasks, robots and stored robot base poses",
              a.add_tasks_arguments),
    "demo": ("demo_planner_ros.commands.demo", "run the main job on the bundled default task", a.add_demo_arguments),
    "plan": ("demo_planner_ros.commands.plan", "plan a task from its demonstration", a.add_plan_arguments),
    "validate": ("demo_planner_ros.commands.validate", "re-check a saved path", a.add_validate_arguments),
    "view": ("demo_planner_ros.commands.view", "a saved path as a self-contained, animated 3-D HTML page",
             a.add_view_arguments),
    "synth": ("demo_planner_ros.commands.synth", "synthesize a demonstration bag for a task", a.add_synth_arguments),
    "show-demo": ("demo_planner_ros.commands.show_demo", "draw a demonstration bag to a PNG",
                  a.add_show_demo_arguments),
    "import-gtamp": ("demo_planner_ros.commands.import_gtamp",
                     "import a GuidedTAMPBenchmark recording as a task + bag", a.add_import_gtamp_arguments),
    "sample-poses": ("demo_planner_ros.commands.sample_poses",
                     "sample robot base poses from which every placement is graspable", a.add_sample_poses_arguments),
    "feasibility": ("demo_planner_ros.commands.feasibility",
                    "whether each object's start and goal can be grasped from a base pose (a proof for those "
                    "that cannot)", a.add_feasibility_arguments),
    "bench-collision": ("demo_planner_ros.commands.bench_collision",
                        "collision-check and IK speed per robot on shelf_3", a.add_bench_collision_arguments),
    "bench-planner": ("demo_planner_ros.commands.bench_planner", "planner benchmark table",
                      a.add_bench_planner_arguments),
    "bench-overhead": ("demo_planner_ros.commands.bench_overhead",
                       "costs outside the search: robot at a new base pose, segmentation, planner service",
                       a.add_bench_overhead_arguments),
    "bench": ("demo_planner_ros.commands.bench", "benchmark sweep (ours vs HPP)", a.add_bench_arguments),
    "report": ("demo_planner_ros.commands.report", "figures and tables of a sweep", a.add_report_arguments),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="demo-planner",
        description="Plan robot manipulation tasks by following a human demonstration (core library CLI).")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (module, help_text, add_arguments) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        add_arguments(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    module = importlib.import_module(args._module)
    try:
        return int(module.run(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except (ValueError, OSError, KeyError) as exc:
        # Library errors (TaskError, PoseError, BagError, DemonstrationError...) are ValueErrors
        # whose message is meant for the user.
        message = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"demo-planner {args.command}: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
