"""Which runs of a grid have a pick whose first reachability round finds no handle, so that the
fallback approach shares (`transitions.fallback_approach_shares`) change their search. A run whose
list is empty searches exactly as it would without them.

Each run is planned to its first iteration (the check comes before it), with the planner's own
random stream. One JSON line per run on stdout.

Usage: .venv/bin/python tools/fallback_rounds.py --tasks shelf_2,shelf_3 --robots iiwa,panda,ur5 \
           --poses 0-4 --seeds 1-5 > fallback_rounds.jsonl
"""

from __future__ import annotations

import argparse
import itertools
import json

from demo_planner_ros.benchmark.runner import parse_int_set
from demo_planner_ros.planning import transitions
from demo_planner_ros.planning.api import PlanRequest, plan


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", required=True)
    parser.add_argument("--robots", required=True)
    parser.add_argument("--poses", default="0-4")
    parser.add_argument("--seeds", default="1-5")
    parser.add_argument("--planners", default="demo_guided,keypoint")
    args = parser.parse_args()

    allowed: list[int] = []
    plain = transitions.TransitionSampler.allow_fallback_approach

    def recording(sampler, pick: int) -> bool:
        granted = plain(sampler, pick)
        if granted:         # a later failed round asks again, and changes nothing
            allowed.append(pick)
        return granted

    transitions.TransitionSampler.allow_fallback_approach = recording
    grid = itertools.product(args.tasks.split(","), args.robots.split(","), parse_int_set(args.poses),
                             parse_int_set(args.seeds), args.planners.split(","))
    for task, robot, pose, seed, planner in grid:
        allowed.clear()
        outcome = plan(PlanRequest(task, robot, pose, planner=planner, seed=seed, max_planning_time=60,
                                   max_iterations=1))
        print(json.dumps({"task": task, "robot": robot, "pose": pose, "seed": seed, "planner": planner,
                          "fallback_picks": list(allowed), "message": outcome.message[:100]}), flush=True)


if __name__ == "__main__":
    main()
