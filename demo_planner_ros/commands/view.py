"""`demo-planner view PATH.json --out plan.html`: a saved path as a self-contained, animated 3-D page."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from demo_planner_ros.demonstration.mcap_io import read_demonstration_bag
from demo_planner_ros.scene.package_paths import add_mesh_paths
from demo_planner_ros.visualization.browser import offline_browser
from demo_planner_ros.visualization.plan_page import write_plan_page


def describe(info) -> str:
    return (f"wrote {info.out} ({info.size_bytes / 1e6:.2f} MB; {info.duration:.1f} s of motion over "
            f"{info.waypoints} waypoints, {info.mesh_faces} mesh faces, {info.keyframes} keyframes); "
            f"open {info.out}#t=end for the last pose")


def run(args: argparse.Namespace) -> int:
    add_mesh_paths(args.mesh_path)
    demonstration = None
    if args.demonstration:
        contents = read_demonstration_bag(args.demonstration)
        for w in contents.warnings:
            print(f"warning: {w}")
        demonstration = contents.demonstration
    info = write_plan_page(args.path_file, args.out, demonstration, title=args.title, task_path=args.task)
    print(describe(info))
    if args.screenshot:
        screenshot(info.out, args.screenshot, args.at)
    return check(info.out) if args.check else 0


def screenshot(page: str, png: str, at: str = "0") -> None:
    """The page as headless Chromium draws it at time `at` (seconds or "end"), saved as a PNG."""
    with offline_browser() as view:
        view.open(page, f"t={at}")
        Path(png).parent.mkdir(parents=True, exist_ok=True)
        Path(png).write_bytes(view.screenshot())
    print(f"wrote {png} (the page at t={at})")


def check(page: str) -> int:
    """Open the page offline in headless Chromium; print a table; non-zero if it is not self-contained."""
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
