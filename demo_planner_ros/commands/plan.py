"""`demo-planner plan`: plan a task from its demonstration and print the outcome."""

from __future__ import annotations

import argparse
import json
import signal

from demo_planner_ros.commands.arguments import number


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", required=True, help="bundled task name or path to a task YAML")
    parser.add_argument("--robot", default=None, help="robot name (default: the task's)")
    parser.add_argument("--robot-pose", type=number(0, integer=True), default=0,
                        help="index of the stored robot base pose")
    # Not argparse choices: the registry (planning.api.PLANNERS) loads the planning stack, and
    # `--help` stays instant; an unknown name is refused with the registered ones.
    parser.add_argument("--planner", default="demo_guided", help="a registered planner: demo_guided (default), "
                        "keypoint, hpp")
    parser.add_argument("--seed", type=number(0, 2 ** 32 - 1, integer=True), default=1)
    parser.add_argument("--max-time", type=number(0.0, open_lo=True), default=60.0, help="time limit in seconds (> 0)")
    parser.add_argument("--max-iterations", type=number(0, integer=True), default=0, help="0 = unlimited")
    parser.add_argument("--demonstration", default=None, help="demonstration MCAP bag (default: the task's)")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="planner parameter override by dotted or flat name, e.g. "
                             "sampling.translation_sigma=0.1 or translation_noise=0.1 (repeatable)")
    parser.add_argument("--json", action="store_true", help="print one JSON object (no path)")
    parser.add_argument("--save-path", default=None, help="write the full path as JSON to this file")
    parser.add_argument("--save-trajectory", default=None, help="write the timed trajectory as JSON")
    parser.add_argument("--view", default=None, metavar="PLAN.html",
                        help="write the solved path as a self-contained, animated 3-D page")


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
    for w in outcome.warnings:
        print(f"  warning: {w}")


def run(args: argparse.Namespace) -> int:
    from demo_planner_ros.planning.api import PlannerConfig, PlanRequest, parse_overrides, plan
    from demo_planner_ros.planning.termination import CancelToken

    config = PlannerConfig().with_overrides(parse_overrides(args.param))
    cancel = CancelToken()
    previous = signal.signal(signal.SIGINT, lambda *_: cancel.cancel())
    try:
        outcome = plan(PlanRequest(args.task, robot=args.robot, robot_pose_id=args.robot_pose,
                                   demonstration=args.demonstration, planner=args.planner, seed=args.seed,
                                   max_planning_time=args.max_time, max_iterations=args.max_iterations,
                                   config=config, cancel=cancel))
    finally:
        signal.signal(signal.SIGINT, previous)
    if args.save_path and outcome.path is not None:
        outcome.path.save(args.save_path)
    if args.save_trajectory and outcome.trajectory is not None:
        from pathlib import Path

        Path(args.save_trajectory).parent.mkdir(parents=True, exist_ok=True)
        Path(args.save_trajectory).write_text(json.dumps(trajectory_json(outcome)))
    if args.json:
        print(json.dumps(outcome.summary()))
    else:
        print_summary(outcome)
    if args.view and outcome.path is not None:
        from demo_planner_ros.commands.view import describe
        from demo_planner_ros.visualization.plan_page import write_plan_page

        demonstration = None
        if args.demonstration:   # drawn too when named; the task's own bag is not
            from demo_planner_ros.demonstration.mcap_io import read_demonstration_bag

            demonstration = read_demonstration_bag(args.demonstration).demonstration
        info = write_plan_page(outcome.path, args.view, demonstration)
        if not args.json:
            print(describe(info))
    return 0 if outcome.success else 1
