"""`demo-planner tasks [--json]`: the bundled tasks, their robots and stored robot base poses."""

from __future__ import annotations

import argparse
import json

from demo_planner_ros.scene.task import bundled_task_names, load_task


def task_summaries() -> list[dict]:
    out = []
    for name in bundled_task_names():
        task = load_task(name)
        out.append({
            "task": task.name,
            "description": task.description,
            "objects": [{"id": o.id, "type": o.type, "placements": len(o.placements)} for o in task.objects],
            "num_grasps": len(task.sequence),
            "default_robot": task.default_robot,
            "robots": {robot: len(poses) for robot, poses in task.robots.items()},
            "demonstration": str(task.demonstration) if task.demonstration else None,
        })
    return out


def run(args: argparse.Namespace) -> int:
    summaries = task_summaries()
    if args.json:
        print(json.dumps({"tasks": summaries}, indent=2))
        return 0
    print(f"{'task':<10} {'objects':<48} {'grasps':>6}  robots (stored base poses)")
    for s in summaries:
        objects = ", ".join(o["id"] for o in s["objects"])
        robots = ", ".join(f"{r} ({n})" for r, n in s["robots"].items())
        print(f"{s['task']:<10} {objects:<48} {s['num_grasps']:>6}  {robots}")
    return 0
