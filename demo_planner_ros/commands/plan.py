"""`demo-planner plan`: plan a task from its demonstration and print the outcome."""

from __future__ import annotations

import argparse
import json
import signal
from pathlib import Path

from demo_planner_ros.commands.plan_progress import PlanProgressLine
from demo_planner_ros.commands.robot_option import register_cli_robot
from demo_planner_ros.commands.view import describe
from demo_planner_ros.demonstration.mcap_io import read_demonstration_bag
from demo_planner_ros.planning.api import PlannerConfig, PlanRequest, parse_overrides, plan
from demo_planner_ros.planning.termination import CancelToken
from demo_planner_ros.visualization.plan_page import write_plan_page


def trajectory_json(outcome) -> dict:
    traj = outcome.trajectory
    return {"joint_names": traj.joint_names,
            "points": [{"time_from_start": p.time, "positions": p.positions.tolist(),
                        "velocities": p.velocities.tolist()} for p in traj.points],
            "steps": [s.to_json() for s in traj.steps]}


def print_summary(outcome) -> None:
    print(f"planner {outcome.planner}: {'SUCCESS' if outcome.success else 'FAILED'} ({outcome.message})")
    print(f"  planning time {outcome.planning_time:.2f} s, iterations {outcome.iterations}, "
          f"trees {outcome.num_trees}")
    if outcome.success:
        print(f"  path length {outcome.path_length:.2f} (before shortcut {outcome.path_length_before_shortcut:.2f}), "
              f"grasps {outcome.num_grasps}, trajectory {outcome.trajectory.duration:.1f} s, "
              f"{len(outcome.trajectory.points)} points")
        for s in outcome.trajectory.steps:
            print(f"    {s.action:<9} {s.object_id or '-':<16} {s.handle or '-':<14} points {s.first}-{s.last}")
    for d in outcome.departures:
        print(f"  departure from the demonstration: {d.text()}")
    for w in outcome.warnings:
        print(f"  warning: {w}")


def run(args: argparse.Namespace) -> int:
    robot, _ = register_cli_robot(args, args.robot)
    config = PlannerConfig().with_overrides(parse_overrides(args.param))
    cancel = CancelToken()
    previous = signal.signal(signal.SIGINT, lambda *_: cancel.cancel())
    try:
        with PlanProgressLine(cancel) as shown:
            outcome = plan(PlanRequest(args.task, robot=robot, robot_pose_id=args.robot_pose,
                                       demonstration=args.demonstration, planner=args.planner, seed=args.seed,
                                       max_planning_time=args.max_time, max_iterations=args.max_iterations,
                                       config=config, cancel=cancel, progress=shown.on_search))
    finally:
        signal.signal(signal.SIGINT, previous)
    if args.save_path and outcome.path is not None:
        outcome.path.save(args.save_path)
    if args.save_trajectory and outcome.trajectory is not None:
        Path(args.save_trajectory).parent.mkdir(parents=True, exist_ok=True)
        Path(args.save_trajectory).write_text(json.dumps(trajectory_json(outcome)))
    if args.json:
        print(json.dumps(outcome.summary()))
    else:
        print_summary(outcome)
    if args.view and outcome.path is not None:
        demonstration = None
        if args.demonstration:   # drawn too when named; the task's own bag is not
            demonstration = read_demonstration_bag(args.demonstration).demonstration
        info = write_plan_page(outcome.path, args.view, demonstration)
        if not args.json:
            print(describe(info))
    return 0 if outcome.success else 1
