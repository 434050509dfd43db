"""`demo-planner import-gtamp DEMO.pkl --robot-poses ROBOT=POSES.pkl ... --name NAME --out DIR`:
a GuidedTAMPBenchmark recording as DIR/NAME.yaml (task) + DIR/NAME.mcap (its demonstration bag)."""

from __future__ import annotations

import argparse
import json
import sys

from demo_planner_ros.demonstration.gtamp import GtampImportError, import_gtamp


def run(args: argparse.Namespace) -> int:
    files: dict[str, str] = {}
    for robot, path in args.robot_poses:
        if robot in files:
            raise GtampImportError(f"--robot-poses: robot {robot} given twice")
        files[robot] = path
    result = import_gtamp(args.demo, files, args.name, args.out, args.description, check=not args.no_check)
    bad = [c for c in result.pose_checks if not c.valid]
    task = result.task
    if args.json:
        print(json.dumps({
            "task": str(result.yaml_path), "bag": str(result.bag_path),
            "objects": [{"id": o.id, "type": o.type, "supports": [p.support for p in o.placements]}
                        for o in task.objects],
            "sequence": task.sequence,
            "robots": {r: len(p) for r, p in task.robots.items()},
            "demo_offsets_m": result.demo_offsets,
            "colliding_poses": [{"robot": c.robot, "pose_id": c.pose_id} for c in bad],
            "warnings": result.warnings,
        }, indent=2))
    else:
        print(f"wrote {result.yaml_path} and {result.bag_path}")
        for o in task.objects:
            print(f"  {o.id} ({o.type}): " + " -> ".join(p.support for p in o.placements))
        print(f"  sequence: {', '.join(task.sequence)}; robots: "
              + ", ".join(f"{r} ({len(p)} poses)" for r, p in task.robots.items()))
        for p in result.placements:
            where = f"subgoal {p.subgoal}" if p.subgoal is not None else "the demonstration"
            print(f"  {p.object_id} from {where}: face {p.face} on {p.support}/{p.surface} at "
                  f"{p.min_height * 1000:.2f}..{p.max_height * 1000:.2f} mm")
        for oid, (first, last) in result.demo_offsets.items():
            print(f"  {oid}: first demo frame {first * 1000:.1f} mm from the start subgoal, "
                  f"last frame {last * 1000:.1f} mm from the goal subgoal")
        for w in result.warnings:
            print(f"warning: {w}", file=sys.stderr)
    return 1 if args.strict and bad else 0
