"""The `demo-planner` command. Each subcommand lives in the module that owns its work; this file only
parses arguments and turns library errors into one clear line and a non-zero exit status."""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys

# name -> (module, help). Each module has `add_arguments(parser)` and `run(args) -> int`; heavy
# imports stay inside `run` so that `--help` is instant.
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "tasks": ("demo_planner_ros.commands.tasks", "list tasks, robots and stored robot base poses"),
    "demo": ("demo_planner_ros.commands.demo", "run the main job on the bundled default task"),
    "plan": ("demo_planner_ros.commands.plan", "plan a task from its demonstration"),
    "validate": ("demo_planner_ros.commands.validate", "re-check a saved path"),
    "view": ("demo_planner_ros.commands.view", "a saved path as a self-contained, animated 3-D HTML page"),
    "synth": ("demo_planner_ros.commands.synth", "synthesize a demonstration bag for a task"),
    "show-demo": ("demo_planner_ros.commands.show_demo", "draw a demonstration bag to a PNG"),
    "import-gtamp": ("demo_planner_ros.commands.import_gtamp",
                     "import a GuidedTAMPBenchmark recording as a task + bag"),
    "sample-poses": ("demo_planner_ros.commands.sample_poses",
                     "sample robot base poses from which every placement is graspable"),
    "bench-collision": ("demo_planner_ros.commands.bench_collision",
                        "collision-check and IK speed per robot on shelf_3"),
    "bench-planner": ("demo_planner_ros.commands.bench_planner", "planner benchmark table"),
    "bench-overhead": ("demo_planner_ros.commands.bench_overhead",
                       "costs outside the search: robot at a new base pose, segmentation, planner service"),
    "bench": ("demo_planner_ros.commands.bench", "benchmark sweep (ours vs HPP)"),
    "report": ("demo_planner_ros.commands.report", "figures and tables of a sweep"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="demo-planner",
        description="Plan robot manipulation tasks by following a human demonstration (core library CLI).")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (module, help_text) in SUBCOMMANDS.items():
        if importlib.util.find_spec(module) is None:
            continue
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        importlib.import_module(module).add_arguments(p)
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
