"""`demo-planner bench`: a benchmark sweep (tasks x robots x planners x poses x seeds), one isolated
process per run, records appended to OUT/results.jsonl; `demo-planner report OUT` draws it."""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys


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


@contextlib.contextmanager
def stop_on_sigterm():
    """SIGTERM stops a sweep like Ctrl-C: running jobs are killed, the records so far stay (the job
    processes run in sessions of their own, so nothing else would stop them)."""
    def handler(*_):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_sweep_arguments(parser, tasks="shelf_1,shelf_2,shelf_3,tunnel,waiter", robots="panda,ur5,iiwa,kmr_iiwa",
                        planners="demo_guided,keypoint,hpp", poses="0-9", seeds="1-10", max_time=180.0)


def execute_sweep(config, args: argparse.Namespace, out: str, *, quiet_notes: bool = False):
    """Expand, print notes, run with a progress bar. Returns (SweepResult | None for a dry run, notes)."""
    from demo_planner_ros.benchmark.executors import make_executor
    from demo_planner_ros.benchmark.progress import ProgressBar
    from demo_planner_ros.benchmark.runner import expand, run_sweep

    notes: list[str] = []
    specs = expand(config, notes)
    if not quiet_notes:
        for note in notes:
            print(f"note: {note}")
    if args.dry_run:
        for s in specs:
            print(s.label())
        print(f"{len(specs)} runs")
        return None, notes
    if not specs:
        raise ValueError("the sweep has no valid runs (see the notes above)")
    cores = os.cpu_count() or 1
    if not args.scheduler and args.workers > 1:
        print(f"note: {args.workers} parallel runs on {cores} cores share the CPU: each run is slower than "
              "alone, so compare planning times only within sweeps run with the same --workers")
    executor = make_executor(args.workers, args.scheduler)
    where = args.scheduler or f"{args.workers} local worker{'s' if args.workers != 1 else ''}"
    print(f"{len(specs)} runs on {where}, results in {out}/results.jsonl", flush=True)
    with stop_on_sigterm():
        try:
            result = run_sweep(specs, out, executor, resume=args.resume, progress=ProgressBar(len(specs)),
                               config=config)
        finally:
            executor.close()
    if result.skipped_done:
        print(f"resume: {result.skipped_done} runs already done were skipped")
    if result.interrupted:
        print(f"interrupted after {len(result.records)} runs: rerun with --resume to continue", file=sys.stderr)
    return result, notes


def run(args: argparse.Namespace) -> int:
    from demo_planner_ros.benchmark.runner import SweepConfig, summarize
    from demo_planner_ros.planning.api import parse_overrides

    config = SweepConfig.parse(args.tasks, args.robots, args.planners, args.poses, args.seeds, args.max_time,
                               args.grace, parse_overrides(args.param), args.planner_seeds,
                               args.variant)
    result, _notes = execute_sweep(config, args, args.out)
    if result is None:
        return 0
    summary = summarize(result.records)
    for planner, s in summary["planners"].items():
        print(f"  {planner:<12} {s['solved']}/{s['runs']} solved, mean planning time {s['mean_planning_time']:.2f} s")
    print(f"done: {summary['runs']} runs, {summary['solved']} solved -> {result.results_path} "
          f"(figures: demo-planner report {args.out})")
    return 130 if result.interrupted else 0
