"""`demo-planner bench`: a benchmark sweep (tasks x robots x planners x poses x seeds), one isolated
process per run, records appended to OUT/results.jsonl; `demo-planner report OUT` draws it."""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys

from demo_planner_ros.benchmark.executors import make_executor
from demo_planner_ros.benchmark.progress import ProgressBar
from demo_planner_ros.benchmark.runner import SweepConfig, expand, run_sweep, summarize
from demo_planner_ros.planning.api import parse_overrides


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


def execute_sweep(config, args: argparse.Namespace, out: str, *, quiet_notes: bool = False):
    """Expand, print notes, run with a progress bar. Returns (SweepResult | None for a dry run, notes)."""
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


def sweep_config(args: argparse.Namespace) -> SweepConfig:
    """The sweep the options of `bench` (and `bench-planner`) name."""
    return SweepConfig.parse(args.tasks, args.robots, args.planners, args.poses, args.seeds, args.max_time,
                             args.grace, parse_overrides(args.param), args.planner_seeds, args.variant)


def run(args: argparse.Namespace) -> int:
    result, _notes = execute_sweep(sweep_config(args), args, args.out)
    if result is None:
        return 0
    summary = summarize(result.records)
    for planner, s in summary["planners"].items():
        print(f"  {planner:<12} {s['solved']}/{s['runs']} solved, mean planning time {s['mean_planning_time']:.2f} s")
    print(f"done: {summary['runs']} runs, {summary['solved']} solved -> {result.results_path} "
          f"(figures: demo-planner report {args.out})")
    return 130 if result.interrupted else 0
