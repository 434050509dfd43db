#!/usr/bin/env python3
"""Where a sweep's IK time goes: per cell, IK's share of planning time and its split by caller.

Reads the `profile` of each solved run in a results.jsonl (or its directory): `ik_s` and its parts
`ik_reachability_s` (the reachability check), `ik_transition_s` (transition samples),
`ik_guided_s` (demo_guided's targets) and `ik_tracking_s` (Cartesian tracking along a carry).
Shares are sums over the cell's solved runs, so long runs weigh as much as they cost.

    .venv/bin/python tools/ik_split.py docs/results/ik_kernel/main docs/results/ik_kernel/kernel
"""

from __future__ import annotations

import argparse
from collections import defaultdict

from demo_planner_ros.benchmark.records import read_results

PARTS = ("reachability", "transition", "guided", "tracking")


def split_rows(records: list[dict]) -> list[list[str]]:
    sums: dict[tuple, dict[str, float]] = defaultdict(lambda: defaultdict(float))
    for record in records:
        profile = record.get("profile") or {}
        if not record.get("success") or "ik_s" not in profile:
            continue
        cell = sums[(record["task"], record["robot"], record["planner"])]
        cell["runs"] += 1
        cell["planning"] += record["planning_time"]
        cell["ik"] += profile["ik_s"]
        for part in PARTS:
            cell[part] += profile.get(f"ik_{part}_s", 0.0)
    rows = []
    for (task, robot, planner), cell in sorted(sums.items()):
        ik = cell["ik"] or 1.0
        rows.append([task, robot, planner, f"{cell['runs']:.0f}", f"{cell['ik'] / cell['runs']:.3f}",
                     f"{100 * cell['ik'] / cell['planning']:.0f}%",
                     *(f"{100 * cell[part] / ik:.0f}%" for part in PARTS)])
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="+", help="results.jsonl files or their directories")
    args = parser.parse_args(argv)
    header = ["task", "robot", "planner", "solved", "IK s/run", "IK share", *(f"{p} (of IK)" for p in PARTS)]
    for path in args.results:
        rows = [header] + split_rows(read_results(path))
        widths = [max(len(row[i]) for row in rows) for i in range(len(header))]
        print(path)
        for k, row in enumerate(rows):
            print("  ".join(cell.ljust(width) for cell, width in zip(row, widths)).rstrip())
            if k == 0:
                print("  ".join("-" * width for width in widths))
        print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
