"""`demo-planner show-demo BAG --out FILE.png`: draw a demonstration bag (scene, trajectories, contacts)."""

from __future__ import annotations

import argparse

from demo_planner_ros.demonstration.mcap_io import read_demonstration_bag
from demo_planner_ros.demonstration.plot import plot_demonstration
from demo_planner_ros.scene.task import ROBOT_PLATFORM, TaskError, load_task


def run(args: argparse.Namespace) -> int:
    contents = read_demonstration_bag(args.bag)
    for w in contents.warnings:
        print(f"warning: {w}")
    name = args.task or contents.metadata.get("task") or None
    task = None
    if name:
        task = load_task(name)
    else:
        print("warning: no task given and none in the bag's metadata; drawing without furniture")
    if task is not None:
        # The moving tray (robot platform) is a pseudo-object of waiter demonstrations.
        unknown = [o for o in contents.demonstration.object_ids
                   if o not in task.object_ids and o != ROBOT_PLATFORM]
        if unknown:
            raise TaskError(f"bag objects {', '.join(unknown)} are not in task {task.name}")
    out = plot_demonstration(contents.demonstration, args.out, task, contents.ground_truth)
    print(f"wrote {out}")
    return 0
