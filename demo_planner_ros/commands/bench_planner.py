"""`demo-planner bench-planner`: the planner issue's table. demo_guided and keypoint side by side on
shelf_1..3 and tunnel x panda/ur5/iiwa x poses 0-4 x seeds 1-5 (narrow with the options), run through
the benchmark runner (records in OUT/results.jsonl), then one table per cell: success rate, planning
time (median, 90th percentile), median iterations and path length, time per iteration and the share
of time in collision checking / IK / the rest, plus the ratios demo_guided / keypoint."""

from __future__ import annotations

import argparse
from pathlib import Path

from demo_planner_ros.benchmark.records import read_results
from demo_planner_ros.benchmark.report import planner_table
from demo_planner_ros.commands.bench import execute_sweep, sweep_config


def run(args: argparse.Namespace) -> int:
    interrupted = False
    if not args.table_only:
        result, _ = execute_sweep(sweep_config(args), args, args.out)
        if result is None:
            return 0
        interrupted = result.interrupted
    records = read_results(args.out)
    if not records:
        raise ValueError(f"no records in {args.out}/results.jsonl")
    table, ratios = planner_table(records)
    text = table + ("\n\n" + ratios if ratios else "")
    print()
    print(text)
    Path(args.out, "table.txt").write_text(text + "\n")
    return 130 if interrupted else 0
