"""One benchmark run in a process of its own: `python -m demo_planner_ros.benchmark.job < spec.json`.

Reads a `RunSpec` as JSON on stdin, calls `planning.api.plan(...)` and writes the record as one
line `RESULT <json>` on stdout. The parent (`executors.run_job`) kills this process at the spec's
time limit plus grace, so a planner that hangs or crashes costs one record, never the sweep.

Test hook (documented, off by default): with DEMO_PLANNER_BENCH_TEST_HOOKS=1 in the environment the
hidden planner names `_hang` (sleeps forever) and `_crash` (aborts the process) stand for a planner
that never returns and one that dies; without the variable they are unknown planners like any other.
"""

from __future__ import annotations

import json
import os
import sys
import time
from typing import Any

from demo_planner_ros.benchmark.records import (
    RESULT_PREFIX,
    STATUS_ERROR,
    RunSpec,
    failure_record,
    make_record,
    split_variant,
)
from demo_planner_ros.planning.api import PlannerConfig, PlanRequest, plan

TEST_HOOKS_ENV = "DEMO_PLANNER_BENCH_TEST_HOOKS"
TEST_PLANNERS = ("_hang", "_crash")


def test_hooks_enabled() -> bool:
    return os.environ.get(TEST_HOOKS_ENV) == "1"


def _run_test_hook(planner: str) -> None:
    if planner == "_hang":
        while True:
            time.sleep(3600)
    if planner == "_crash":
        os.abort()


def run_spec(spec: RunSpec) -> dict[str, Any]:
    """Plan one run in this process and return its record (bad input -> a failure record)."""
    if spec.planner in TEST_PLANNERS and test_hooks_enabled():
        _run_test_hook(spec.planner)
    start = time.perf_counter()
    try:
        outcome = plan(PlanRequest(spec.task, robot=spec.robot, robot_pose_id=spec.robot_pose_id,
                                   planner=split_variant(spec.planner)[0], seed=spec.seed,
                                   max_planning_time=spec.max_time,
                                   config=PlannerConfig().with_overrides(spec.params)))
    except (ValueError, ImportError) as exc:   # bad input, or a planner whose backend is not installed
        return failure_record(spec, STATUS_ERROR, f"error: {exc}", time.perf_counter() - start)
    wall = time.perf_counter() - start
    return make_record(
        spec, success=outcome.success, planning_time=outcome.planning_time, iterations=outcome.iterations,
        path_length=outcome.path_length, num_grasps=outcome.num_grasps, message=outcome.message,
        num_trees=outcome.num_trees, wall_time=round(wall, 3), warnings=list(outcome.warnings),
        departures=[d.to_json() for d in outcome.departures],
        profile={k: round(float(v), 4) for k, v in outcome.profile.items()})


def main() -> int:
    spec = RunSpec.from_dict(json.loads(sys.stdin.read()))
    record = run_spec(spec)
    sys.stdout.write(RESULT_PREFIX + json.dumps(record) + "\n")
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
