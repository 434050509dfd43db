#!/usr/bin/env python3
"""One results.jsonl from the records of several sweeps: a table and report over runs made at
different times, where each part is the newest measurement of its cells.

Each SOURCE is DIR, optionally followed by `:` and filters: `key=value` keeps the records whose
field has that value, `key!=value` drops them; comma-separated filters must all hold (values are
compared as text, so `robot_pose_id=3` works). A run (task, robot, pose, seed, planner) taken
from two sources is an error: the sources must not overlap.

    .venv/bin/python tools/merge_records.py OUT \
        "docs/results/gtamp_transit:planner=demo_guided" \
        "docs/results/gtamp_2026_12_20:planner!=demo_guided"
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from demo_planner_ros.benchmark.records import RESULTS_FILE, read_results, run_key


def parse_source(text: str) -> tuple[Path, list[tuple[str, bool, str]]]:
    """DIR[:key=value,key!=value,...] -> (DIR, [(key, keep, value)])."""
    directory, _, filters = text.partition(":")
    parsed = []
    for part in filter(None, filters.split(",")):
        if "!=" in part:
            key, value = part.split("!=", 1)
            parsed.append((key, False, value))
        elif "=" in part:
            key, value = part.split("=", 1)
            parsed.append((key, True, value))
        else:
            raise SystemExit(f"bad filter {part!r} in {text!r}: expected key=value or key!=value")
    return Path(directory), parsed


def selected(record: dict, filters: list[tuple[str, bool, str]]) -> bool:
    return all((str(record.get(key)) == value) == keep for key, keep, value in filters)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", type=Path, help="folder of the merged results.jsonl")
    parser.add_argument("sources", nargs="+", help="DIR[:key=value,key!=value,...]")
    args = parser.parse_args(argv)
    merged: dict[tuple, dict] = {}
    for text in args.sources:
        directory, filters = parse_source(text)
        records = read_results(directory)
        if not records:
            raise SystemExit(f"{directory}: no records")
        taken = 0
        for record in records:
            if not selected(record, filters):
                continue
            key = run_key(record)
            if key in merged:
                raise SystemExit(f"{text}: run {key} (task, robot, pose, seed, planner, parameters) is also "
                                 "in an earlier source")
            merged[key] = record
            taken += 1
        print(f"{text}: {taken} of {len(records)} records")
    args.out.mkdir(parents=True, exist_ok=True)
    with (args.out / RESULTS_FILE).open("w", encoding="utf-8") as f:
        for record in merged.values():
            f.write(json.dumps(record) + "\n")
    print(f"wrote {len(merged)} records to {args.out / RESULTS_FILE}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
