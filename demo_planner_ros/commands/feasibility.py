"""`demo-planner feasibility`: per task, robot and base pose, whether each moved object's start and
goal placement can be grasped at all, collision-free, through some handle (`planning.feasibility`),
with every handle's verdict and the best miss."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from demo_planner_ros.benchmark.runner import parse_int_set
from demo_planner_ros.planning.api import PlannerConfig
from demo_planner_ros.planning.feasibility import (
    FeasibilitySearch,
    moved_objects,
    planner_approach,
    pose_feasibility,
    quick_check,
)
from demo_planner_ros.scene.ik import InverseKinematics
from demo_planner_ros.scene.robots import robot_spec
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import load_task


def quick_record(task_name: str, robot: str, pose: int, args: argparse.Namespace) -> dict:
    """What the planner's quick check says of the pose (it runs where the reachability check fails)."""
    config = PlannerConfig()
    scene = Scene(load_task(task_name), robot, pose)
    quick = quick_check(scene, moved_objects(scene), InverseKinematics(scene.robot, config.ik),
                        np.random.default_rng(args.seed), config.feasibility)
    return {"task": task_name, "robot": robot, "pose": pose, "planner_quick_check": quick or "passes",
            "quick_starts": config.feasibility.quick_starts, "quick_fits": config.feasibility.quick_fits}


def pose_record(task_name: str, robot: str, pose: int, args: argparse.Namespace) -> dict:
    if args.quick_only:
        return quick_record(task_name, robot, pose, args)
    config = PlannerConfig()
    scene = Scene(load_task(task_name), robot, pose)
    if args.models == "exact":
        scene.use_meshes()     # the benchmark's robot models: the UR5's meshes decide where its hulls collide
    rng = np.random.default_rng(args.seed)
    ik = InverseKinematics(scene.robot, config.ik)
    search = FeasibilitySearch(scene, ik, rng, planner_approach(scene, ik, rng, config.transitions,
                                                                 config.search.resolution))
    verdict = pose_feasibility(search, args.starts, args.fits)
    return {
        **quick_record(task_name, robot, pose, args), "verdict": verdict.verdict, "reason": verdict.reason(),
        "shared_handles": {oid: verdict.shared_handles(oid) for oid in moved_objects(scene)},
        "ends": [{"object": e.object_id, "end": e.end, "verdict": e.verdict,
                  "best": e.best.describe() if e.best else "",
                  "handles": [{"handle": h.handle, "kind": h.kind, "text": h.describe(), "reached": h.reached,
                               "free_contacts": h.free_contacts, "approach": h.approach,
                               "miss_mm": round(h.miss_m * 1000, 1) if np.isfinite(h.miss_m) else None,
                               "miss_deg": round(float(np.rad2deg(h.miss_rad)), 1)
                               if np.isfinite(h.miss_rad) else None}
                              for h in e.handles]}
                 for e in verdict.ends],
        "starts": args.starts, "fits": args.fits, "models": args.models, "seed": args.seed,
    }


VERDICT_MARK = {"feasible": "F", "infeasible": "X", "undecided": "?"}


def table(records: list[dict]) -> str:
    """Per task and robot: the verdict of each pose (F feasible, X proven infeasible, ? undecided),
    the counts, the poses needing a regrasp (no handle of an object the demonstration picks once
    serves both its start and its goal),
    and whether the planner's quick check refused exactly among the proven poses."""
    cells: dict[tuple[str, str], list[dict]] = {}
    for r in records:
        cells.setdefault((r["task"], r["robot"]), []).append(r)
    lines = ["| task | robot | verdict per pose (0..) | feasible | infeasible (proof) | undecided | "
             "regrasp needed at | quick check refuses | refusals outside the proofs |",
             "|---|---|---|---|---|---|---|---|---|"]
    for (task, robot), rows in sorted(cells.items()):
        rows.sort(key=lambda r: r["pose"])
        marks = "".join(VERDICT_MARK[r["verdict"]] for r in rows)
        count = {v: sum(r["verdict"] == v for r in rows) for v in VERDICT_MARK}
        once = {oid for oid in rows[0]["shared_handles"] if load_task(task).sequence.count(oid) == 1}
        regrasp = [str(r["pose"]) for r in rows if r["verdict"] == "feasible"
                   and any(not handles for oid, handles in r["shared_handles"].items() if oid in once)]
        refused = [r for r in rows if r["planner_quick_check"] != "passes"]
        outside = [str(r["pose"]) for r in refused if r["verdict"] != "infeasible"]
        lines.append(f"| {task} | {robot} | `{marks}` | {count['feasible']} | {count['infeasible']} | "
                     f"{count['undecided']} | {', '.join(regrasp) or '-'} | {len(refused)} | "
                     f"{', '.join(outside) or 'none'} |")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    if args.table:
        # Records of several files merge by pose, a later file's fields winning (--quick-only ones).
        merged: dict[tuple, dict] = {}
        for path in args.table:
            for line in Path(path).read_text().splitlines():
                if line.strip():
                    r = json.loads(line)
                    merged.setdefault((r["task"], r["robot"], r["pose"]), {}).update(r)
        print(table([r for r in merged.values() if "verdict" in r]))
        return 0
    out = None
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        out = Path(args.out).open("a")
    rows = []
    try:
        for task_name in args.task:
            task = load_task(task_name)
            for robot in args.robot:
                name = robot_spec(robot).name
                count = len(task.base_poses(name))
                for pose in [p for p in parse_int_set(args.poses) if p < count]:
                    record = pose_record(task_name, name, pose, args)
                    rows.append(record)
                    if out is not None:
                        out.write(json.dumps(record) + "\n")
                        out.flush()
                    if args.quick_only:
                        print(f"{task_name} {name} pose {pose}: the planner's quick check "
                              f"{record['planner_quick_check']}", flush=True)
                    else:
                        _print_record(record, args.verbose)
    finally:
        if out is not None:
            out.close()
    return 0


def _print_record(record: dict, verbose: bool) -> None:
    print(f"{record['task']} {record['robot']} pose {record['pose']}: {record['verdict']}"
          + (f": {record['reason']}" if record["reason"] else ""), flush=True)
    shared = "; ".join(f"{oid} {', '.join(h) or 'none (regrasp)'}" for oid, h in record["shared_handles"].items())
    print(f"    one handle at start and goal: {shared}")
    if record["planner_quick_check"] != "passes":
        print(f"    planner's quick check refuses: {record['planner_quick_check']}")
    for end in record["ends"]:
        if verbose or end["verdict"] != "graspable":
            print(f"    {end['object']} {end['end']}: {end['verdict']}")
            for h in end["handles"]:
                print(f"        {h['text']}")
