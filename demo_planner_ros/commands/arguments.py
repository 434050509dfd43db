"""The subcommands' arguments, one `add_<command>_arguments(parser)` each, and the checks they share.

They live here, apart from the commands' modules, so that building the parser imports nothing
heavy: `demo-planner --help` and `demo-planner COMMAND --help` stay instant, while a command's
module imports what its `run` needs at its top (cli.py imports only the command that runs).

A number that the planner cannot use is refused at the command line, with the flag and the allowed
range, instead of meaning something else later (`--max-time nan` used to mean "no limit"). Planner
parameters (`--param`) are checked by `planning.api.parse_overrides`."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

from demo_planner_ros.ranges import in_range, range_text


def number(lo: float = -math.inf, hi: float = math.inf, open_lo: bool = False,
           integer: bool = False) -> Callable[[str], float]:
    """argparse type: a finite number in the range (NaN and infinities refused)."""
    def parse(text: str) -> float:
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {'an integer' if integer else 'a number'}, "
                                             f"got {text!r}") from None
        if not in_range(value, lo, hi, open_lo):
            raise argparse.ArgumentTypeError(f"must be a finite number {range_text(lo, hi, open_lo)}, got {text}")
        return value
    return parse


def robot_poses(text: str) -> tuple[str, str]:
    robot, sep, path = text.partition("=")
    if not sep or not robot or not path:
        raise argparse.ArgumentTypeError(f"expected ROBOT=POSES.pkl, got {text!r}")
    return robot.strip(), path


def add_sweep_arguments(parser, *, tasks: str, robots: str, planners: str | None, poses: str, seeds: str,
                        max_time: float, out: bool = True, params: bool = True) -> None:
    """The sweep options shared by `bench`, `bench-planner` and `report --noise-sweep` (`parser` may be
    an argument group; planners=None leaves out --planners, out/params=False --out/--param)."""
    parser.add_argument("--tasks", default=tasks, help=f"comma list (default {tasks})")
    parser.add_argument("--robots", default=robots, help=f"comma list (default {robots})")
    if planners is not None:
        parser.add_argument("--planners", default=planners, help=f"comma list (default {planners})")
        parser.add_argument("--planner-seeds", action="append", default=[], metavar="PLANNER=SEEDS",
                            help="the seeds one planner runs, within --seeds, e.g. keypoint=1-3 (repeatable; "
                                 "default: every planner runs every seed)")
        parser.add_argument("--variant", action="append", default=[], metavar="NAME:PARAM=VALUE[,...]",
                            help="a named parameter set: --planners demo_guided,demo_guided@NAME runs both side "
                                 "by side (repeatable)")
    parser.add_argument("--poses", default=poses, help=f"robot base pose ids, e.g. 0-9 or 0,2,5 (default {poses})")
    parser.add_argument("--seeds", default=seeds, help=f"seeds, e.g. 1-10 (default {seeds})")
    parser.add_argument("--max-time", type=float, default=max_time,
                        help=f"planning time limit per run in seconds (default {max_time:g})")
    parser.add_argument("--grace", type=float, default=20.0,
                        help="seconds past --max-time before a run's process is killed (default 20)")
    parser.add_argument("--workers", type=int, default=1,
                        help="runs in parallel on this machine (default 1; parallel planners share the "
                             "cores, which slows each run down)")
    parser.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                        help="run on a Dask distributed scheduler instead of locally")
    if out:
        parser.add_argument("--out", required=True, help="output folder (results.jsonl)")
    parser.add_argument("--resume", action="store_true", help="skip runs already in OUT/results.jsonl")
    if params:
        parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                            help="planner parameter for every run, e.g. translation_noise=0.1 (repeatable)")
    parser.add_argument("--dry-run", action="store_true", help="print the runs and notes, run nothing")


# `demo-planner demo`
DEFAULT_TASK = "shelf_1"   # the bundled task `demo` plans
MAX_REPLAY_S = 30.0   # a longer bag is replayed faster so that the demo stays short


def add_tasks_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def add_demo_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", default=DEFAULT_TASK, help=f"bundled task (default {DEFAULT_TASK})")
    parser.add_argument("--output", default="results/demo", help="output folder (default results/demo)")
    parser.add_argument("--rate", type=float, default=None,
                        help=f"bag replay rate (default 1, faster if the bag lasts over {MAX_REPLAY_S:g} s)")
    parser.add_argument("--max-time", type=float, default=60.0, help="planning time limit in seconds")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--domain-id", type=int, default=None,
                        help="ROS_DOMAIN_ID (default: the exported ROS_DOMAIN_ID, else one from the pid)")


def add_robot_description_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("a robot of one's own (see README, 'Your own robot and task')")
    group.add_argument("--robot-urdf", default=None, metavar="FILE",
                       help="the robot's URDF; --robot names it (default: the URDF's robot name)")
    group.add_argument("--robot-srdf", default=None, metavar="FILE",
                       help="its SRDF: disable_collisions pairs, HPP <gripper> (the grasp frame)")
    group.add_argument("--franka-hand-flange", default=None, metavar="LINK",
                       help="mount our Franka hand at this link of a bare arm")
    group.add_argument("--franka-hand-pose", type=float, nargs=6, default=None, metavar=("X", "Y", "Z", "R", "P", "Y"),
                       help="the hand's pose in the flange link (m, rad; default identity)")
    group.add_argument("--robot-start-q", type=float, nargs="+", default=None, metavar="Q",
                       help="start configuration of the arm joints (default: the SRDF's group_state "
                            "'ready', 'home' or 'default', else zeros)")
    group.add_argument("--mesh-path", action="append", default=[], metavar="DIR",
                       help="a directory holding packages for package:// mesh URIs (repeatable; also "
                            "AMENT_PREFIX_PATH and ROS_PACKAGE_PATH are searched)")


def add_plan_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", required=True, help="bundled task name or path to a task YAML")
    parser.add_argument("--robot", default=None, help="robot name or robot YAML (default: the task's)")
    parser.add_argument("--robot-pose", type=number(0, integer=True), default=0,
                        help="index of the stored robot base pose")
    add_robot_description_arguments(parser)
    # Not argparse choices: the registry (planning.api.PLANNERS) loads the planning stack; an
    # unknown name is refused with the registered ones.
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


def add_validate_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("path_file", help="path JSON written by `demo-planner plan --save-path`")
    parser.add_argument("--task", default=None, help="task YAML to check against (default: the path's task)")
    parser.add_argument("--resolution", type=number(0.0, open_lo=True), default=None,
                        help="rad per joint between checks, > 0 (default: the planner's own, "
                             "validation.resolution of planning.api.PlannerConfig)")


def add_view_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("path_file", metavar="PATH.json", help="path saved by `plan --save-path`")
    parser.add_argument("--out", required=True, help="HTML file to write")
    parser.add_argument("--demonstration", default=None, metavar="BAG",
                        help="also draw this bag's object trajectories and its grasp and release poses")
    parser.add_argument("--task", default=None, help="task YAML to use instead of the one the path names")
    parser.add_argument("--title", default=None, help="heading shown on the page")
    parser.add_argument("--mesh-path", action="append", default=[], metavar="DIR",
                        help="a directory holding packages for the robot's package:// meshes (repeatable; "
                             "AMENT_PREFIX_PATH and ROS_PACKAGE_PATH are searched too)")
    parser.add_argument("--check", action="store_true",
                        help="then open it in headless Chromium with the network blocked and print how long "
                             "it took to draw at t=0 and t=end and which requests it tried")
    parser.add_argument("--screenshot", default=None, metavar="PNG",
                        help="then draw it in headless Chromium and save that picture (at --at)")
    parser.add_argument("--at", default="0", metavar="T",
                        help="time of the --screenshot in seconds, or end (default 0)")


def add_synth_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", required=True, help="bundled task name or path to a task YAML")
    parser.add_argument("--seed", type=int, default=1, help="seed of the one random generator")
    parser.add_argument("--out", required=True, help="MCAP bag to write, e.g. bags/shelf_1.mcap")
    parser.add_argument("--translation-noise-mm", type=float, default=None,
                        help="Gaussian position noise per axis per frame (default 5 mm)")
    parser.add_argument("--rotation-noise-deg", type=float, default=None,
                        help="Gaussian rotation noise per axis per frame (default 2 degrees)")
    parser.add_argument("--outlier-rate", type=float, default=None, help="fraction of outlier poses (default 0.02)")
    parser.add_argument("--no-noise", action="store_true", help="write the ground truth on both topics")


def add_show_demo_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", help="demonstration MCAP bag")
    parser.add_argument("--out", required=True, help="PNG file to write")
    parser.add_argument("--task", default=None, help="task name or YAML (default: the bag's metadata 'task')")


def add_import_gtamp_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("demo", help="the benchmark's demonstration pickle, e.g. tasks/data/shelf_0.pkl")
    parser.add_argument("--robot-poses", type=robot_poses, action="append", default=[],
                        metavar="ROBOT=POSES.pkl",
                        help="robot (panda, ur5, kuka_iiwa, kmr_iiwa) and its base-pose pickle; repeatable")
    parser.add_argument("--name", required=True, help="task name (also the file names)")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--description", default=None, help="task description (default: from the file)")
    parser.add_argument("--no-check", action="store_true", help="skip the start/goal collision check")
    parser.add_argument("--strict", action="store_true",
                        help="fail (exit 1) when a robot base pose's start or goal state collides")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def add_sample_poses_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", required=True, help="task name or YAML path")
    parser.add_argument("--robot", default=[], action="append",
                        help="robot name or robot YAML (repeatable; or --robot-urdf)")
    add_robot_description_arguments(parser)
    parser.add_argument("--count", type=number(1, integer=True), default=10)
    parser.add_argument("--seed", type=number(0, 2 ** 32 - 1, integer=True), default=0)
    parser.add_argument("--max-candidates", type=number(1, integer=True), default=400)
    parser.add_argument("--write", action="store_true", help="store the poses in the task YAML")
    parser.add_argument("--append", action="store_true",
                        help="keep the stored poses and add --count new ones after them")
    parser.add_argument("--attempts", type=number(1, integer=True), default=15,
                        help="IK attempts per handle and pick end before a pose is refused")
    parser.add_argument("--check", action="store_true",
                        help="check the task's stored base poses instead of drawing new ones")
    parser.add_argument("--rounds", type=number(1, integer=True), default=5,
                        help="with --check: rounds of --attempts, each with its own random stream, "
                             "before a stored pose is called failing")
    parser.add_argument("--verbose", action="store_true")


def add_feasibility_arguments(parser: argparse.ArgumentParser) -> None:
    count = number(1, integer=True)
    parser.add_argument("--task", action="append", default=[], help="task name or YAML path (repeatable)")
    parser.add_argument("--robot", action="append", default=[], help="robot name (repeatable)")
    parser.add_argument("--table", action="append", default=[], metavar="VERDICTS.jsonl",
                        help="print the summary table of records written with --out, run nothing (repeatable: "
                             "records of a later file update the same pose's)")
    parser.add_argument("--quick-only", action="store_true",
                        help="only the planner's quick check per pose (what it refuses where reachability fails)")
    parser.add_argument("--poses", default="0-10", help="base pose ids, e.g. 0-10 or 0,2 (default 0-10; "
                        "ids a robot does not have are skipped)")
    parser.add_argument("--starts", type=count, default=256, help="IK descents per handle and end (default 256)")
    parser.add_argument("--fits", type=count, default=8,
                        help="least-squares fits per handle and end no descent reached (default 8)")
    parser.add_argument("--models", choices=("exact", "planner"), default="exact",
                        help="robot collision models: the benchmark's (the UR5's meshes decide where their hulls "
                             "collide; default) or the hulls alone, the planner's first check")
    parser.add_argument("--seed", type=number(0, 2 ** 32 - 1, integer=True), default=0)
    parser.add_argument("--out", default=None, help="append one JSON line per pose to this file")
    parser.add_argument("--verbose", action="store_true", help="every end's handles, not only the failing ends'")


def add_bench_collision_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", default="shelf_3")
    parser.add_argument("--robots", default="panda,ur5,iiwa")
    parser.add_argument("--robot-pose", type=int, default=0)
    parser.add_argument("--configurations", type=int, default=4000, help="random configurations per robot")
    parser.add_argument("--ik-targets", type=int, default=200, help="IK problems per robot")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")


def add_bench_planner_arguments(parser: argparse.ArgumentParser) -> None:
    add_sweep_arguments(parser, tasks="shelf_1,shelf_2,shelf_3,tunnel", robots="panda,ur5,iiwa",
                        planners="demo_guided,keypoint", poses="0-4", seeds="1-5", max_time=180.0, out=False)
    parser.add_argument("--out", default="results/bench_planner", help="output folder (default results/bench_planner)")
    parser.add_argument("--table-only", action="store_true", help="print the table of OUT's records, run nothing")


def add_bench_overhead_arguments(parser: argparse.ArgumentParser) -> None:
    count = number(1, integer=True)
    parser.add_argument("--robots", default="panda,ur5,iiwa,kmr_iiwa")
    parser.add_argument("--poses", type=count, default=50, help="random base poses per robot")
    parser.add_argument("--tasks", default=None, help="tasks whose bag is segmented (default: every bundled "
                        "task with a bag)")
    parser.add_argument("--repeats", type=count, default=3, help="segmentations per bag (the best counts)")
    parser.add_argument("--requests", type=count, default=5, help="planning requests to the service")
    parser.add_argument("--no-service", action="store_true", help="skip the planner service")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")


def add_bench_arguments(parser: argparse.ArgumentParser) -> None:
    add_sweep_arguments(parser, tasks="shelf_1,shelf_2,shelf_3,tunnel,waiter", robots="panda,ur5,iiwa,kmr_iiwa",
                        planners="demo_guided,keypoint,hpp", poses="0-9", seeds="1-10", max_time=180.0)


def add_report_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", help="sweep folder holding results.jsonl (or a results.jsonl file)")
    parser.add_argument("--out", dest="report_out", default=None,
                        help="figures, report.md and report.html (default DIR/report)")
    parser.add_argument("--no-views", action="store_true",
                        help="no 3-D pages in report.html (they re-plan one solved run per cell)")
    noise = parser.add_argument_group("noise sweep (runs demo_guided over a noise grid, records in DIR)")
    noise.add_argument("--noise-sweep", action="store_true", help="run the noise grid first, then draw it")
    noise.add_argument("--translations", default="0,0.05,0.1,0.2,0.4",
                       help="translation noise values in m (default 0,0.05,0.1,0.2,0.4)")
    noise.add_argument("--rotations-deg", default="0,1,5,10",
                       help="rotation noise values in degrees (default 0,1,5,10)")
    # The sweep options of `bench`, for the noise grid (planner fixed to demo_guided; output = DIR).
    add_sweep_arguments(noise, tasks="shelf_1", robots="panda", planners=None, poses="0-4", seeds="1-5",
                        max_time=60.0, out=False, params=False)
