"""`demo-planner view PATH.json --out plan.html`: a saved path as a self-contained, animated 3-D page."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("path_file", metavar="PATH.json", help="path saved by `plan --save-path`")
    parser.add_argument("--out", required=True, help="HTML file to write")
    parser.add_argument("--demonstration", default=None, metavar="BAG",
                        help="also draw this bag's object trajectories and its grasp and release poses")
    parser.add_argument("--task", default=None, help="task YAML to use instead of the one the path names")
    parser.add_argument("--title", default=None, help="heading shown on the page")


def describe(info) -> str:
    return (f"wrote {info.out} ({info.size_bytes / 1e6:.2f} MB; {info.duration:.1f} s of motion over "
            f"{info.waypoints} waypoints, {info.mesh_faces} mesh faces, {info.keyframes} keyframes); "
            f"open {info.out}#t=end for the last pose")


def run(args: argparse.Namespace) -> int:
    from demo_planner_ros.visualization.plan_page import write_plan_page

    demonstration = None
    if args.demonstration:
        from demo_planner_ros.demonstration.mcap_io import read_demonstration_bag

        contents = read_demonstration_bag(args.demonstration)
        for w in contents.warnings:
            print(f"warning: {w}")
        demonstration = contents.demonstration
    info = write_plan_page(args.path_file, args.out, demonstration, title=args.title, task_path=args.task)
    print(describe(info))
    return 0
