"""`demo-planner report DIR`: the thesis's figures (PNG), a Markdown table of a sweep's results, and
report.html (the same with a 3-D page of one solved run per cell, planned again; --no-views skips it).

With --noise-sweep it first runs (through the benchmark runner, records in DIR/results.jsonl) the grid
of demonstration noise values of the thesis's section 5.1 for demo_guided, then draws it as heat maps.
"""

from __future__ import annotations

import argparse
import math

from demo_planner_ros.benchmark.executors import make_executor
from demo_planner_ros.benchmark.progress import ProgressBar
from demo_planner_ros.benchmark.report import make_report
from demo_planner_ros.benchmark.runner import SweepConfig, expand, run_sweep
from demo_planner_ros.commands.bench import stop_on_sigterm


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"bad number list {text!r}") from None


def run_noise_sweep(args: argparse.Namespace) -> None:
    specs, notes = [], []
    translations, rotations = _floats(args.translations), _floats(args.rotations_deg)
    # Noise values outermost-inner: seeds stay outermost, so an interrupted grid is evenly sampled.
    per_cell = []
    for t in translations:
        for r in rotations:
            config = SweepConfig.parse(args.tasks, args.robots, "demo_guided", args.poses, args.seeds,
                                       args.max_time, args.grace,
                                       {"translation_noise": t, "rotation_noise": math.radians(r)})
            per_cell.append(expand(config, notes if not per_cell else None))
    for k in range(max(len(c) for c in per_cell)):
        specs += [c[k] for c in per_cell if k < len(c)]
    for note in notes:
        print(f"note: {note}")
    if args.dry_run:
        for s in specs:
            print(s.label(), s.params)
        print(f"{len(specs)} runs")
        return
    if not specs:
        raise ValueError("the noise sweep has no valid runs (see the notes above)")
    print(f"noise sweep: {len(translations)} x {len(rotations)} noise values, {len(specs)} runs, "
          f"results in {args.dir}/results.jsonl", flush=True)
    executor = make_executor(args.workers, args.scheduler)
    with stop_on_sigterm():
        try:
            result = run_sweep(specs, args.dir, executor, resume=args.resume, progress=ProgressBar(len(specs)))
        finally:
            executor.close()
    if result.interrupted:
        raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    if args.noise_sweep:
        run_noise_sweep(args)
        if args.dry_run:
            return 0
    files = make_report(args.dir, args.report_out, views=not args.no_views)
    for f in files:
        print(f)
    return 0
