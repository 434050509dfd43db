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
    parser.add_argument("--check", action="store_true",
                        help="then open it in headless Chromium with the network blocked and print how long "
                             "it took to draw at t=0 and t=end and which requests it tried")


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
    return check(info.out) if args.check else 0


def check(page: str) -> int:
    """Open the page offline in headless Chromium; print a table; non-zero if it is not self-contained."""
    import time

    from demo_planner_ros.visualization.browser import offline_browser

    started = time.perf_counter()
    with offline_browser() as view:
        launched = time.perf_counter() - started
        first = view.open(page, "t=0")
        before = time.perf_counter()
        view.show("t=end")
        end = time.perf_counter() - before
        blocked, failed, errors = list(view.blocked), list(view.failed), list(view.errors)
    rows = [("browser start (headless Chromium)", f"{launched:.2f} s"),
            ("load and first frame at t=0", f"{first:.2f} s"), ("jump to t=end and draw", f"{end:.2f} s"),
            ("requests leaving the file (blocked)", str(len(blocked))), ("failed requests", str(len(failed))),
            ("JavaScript errors", str(len(errors)))]
    width = max(len(r[0]) for r in rows)
    for name, value in rows:
        print(f"  {name:<{width}}  {value}")
    for item in blocked + errors:
        print(f"  {item}")
    return 0 if not (blocked or failed or errors) else 1
