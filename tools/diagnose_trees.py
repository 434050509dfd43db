#!/usr/bin/env python3
"""Why do a planner's transition trees link, or pile up? One run, instrumented.

Runs `plan` with the multi-tree RRT wrapped so that it records, per state of the constraint graph:
the number of trees over time, the joint-space distance from each new transition root to the nearest
node of another tree in its state, and every link attempt with where it stopped (reached, or blocked
by a collision after some share of the way). It also records where the two trees that must meet,
the start's and the goal's, have nodes over the iterations, and, in each state they share, how far
apart their nearest nodes are: a search that waits shows the state it waits in. Prints tables;
`--json` writes the raw records.

    .venv/bin/python tools/diagnose_trees.py --task shelf_3 --robot iiwa --robot-pose 0 --seed 1
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict

import numpy as np
from scipy.spatial import cKDTree

from demo_planner_ros.planning import planner as planner_module
from demo_planner_ros.planning.api import PlannerConfig, PlanRequest, parse_overrides, plan
from demo_planner_ros.planning.rrt import MultiTreeRRT


class InstrumentedRRT(MultiTreeRRT):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.roots: list[dict] = []        # one per transition-tree end
        self.links: list[dict] = []        # one per link attempt
        self.tree_counts: list[tuple[int, list[int]]] = []   # (iteration, trees per state)
        # (iteration, states of the start's tree, states of the goal's tree, {shared state: joint-space
        # distance between the two trees' nearest nodes there})
        self.anchors: list[tuple[int, list[int], list[int], dict[int, float]]] = []
        self._iteration = 0
        self._context = "growth"

    def trees_per_state(self) -> list[int]:
        return [len(self.forest._state_roots[s]) for s in range(len(self.graph.states))]

    def anchor_states(self) -> tuple[list[int], list[int], dict[int, float]]:
        forest = self.forest
        start, goal = forest.root(self._start), forest.root(self._goal)
        of_start = [s for s in range(len(self.graph.states)) if start in forest._state_roots[s]]
        of_goal = [s for s in range(len(self.graph.states)) if goal in forest._state_roots[s]]
        gaps = {}
        # Called while the search runs, so the two trees are distinct: one KD-tree query per shared
        # state (a Python loop over node pairs made a 23 000-iteration run take 120 s).
        for state in set(of_start) & set(of_goal):
            nodes = forest._by_state[state]
            q = nodes.q[:nodes.count]
            roots = forest.roots_of(nodes.ids[:nodes.count])
            gaps[state] = float(cKDTree(q[roots == goal]).query(q[roots == start])[0].min())
        return of_start, of_goal, gaps

    def add_transition_tree(self, sample) -> None:
        for q, state in (sample.placement_end, sample.grasp_end):
            nearest = self.forest.nearest_per_tree(state.index, q, limit=1)
            distance = float(np.linalg.norm(self.forest.q[nearest[0]] - q)) if nearest else None
            self.roots.append({"iteration": self._iteration, "state": state.index, "placement": not state.is_grasp,
                               "nearest_other_tree": distance})
        self._context = "root"
        super().add_transition_tree(sample)
        self._context = "growth"

    def _grow_from(self, from_node: int, target, max_distance):
        if max_distance is not None:            # an extension; links walk all the way (None)
            return super()._grow_from(from_node, target, max_distance)
        distance = float(np.linalg.norm(target - self.forest.q[from_node]))
        node, reached = super()._grow_from(from_node, target, max_distance)
        travelled = 0.0 if node is None else float(np.linalg.norm(self.forest.q[node] - self.forest.q[from_node]))
        self.links.append({"iteration": self._iteration, "state": self.forest.state[from_node],
                           "from": self._context, "distance": distance, "reached": bool(reached),
                           "share": travelled / distance if distance > 0 else 1.0})
        return node, reached

    def solve(self, termination, progress=None, progress_period: float = 1.0):
        outer = self

        class Counting:
            def reason(self, iterations):
                outer._iteration = iterations
                if iterations % 500 == 0:
                    outer.tree_counts.append((iterations, outer.trees_per_state()))
                if iterations % 100 == 0 and outer._start is not None:
                    outer.anchors.append((iterations, *outer.anchor_states()))
                return termination.reason(iterations)

            def elapsed(self):
                return termination.elapsed()

            @property
            def max_time(self):
                return termination.max_time

        return super().solve(Counting(), progress, progress_period)


def _quantiles(values: list[float]) -> str:
    if not values:
        return "-"
    q = np.percentile(values, [10, 50, 90])
    return f"{q[0]:.2f} / {q[1]:.2f} / {q[2]:.2f}"


def _print_anchors(rrt: InstrumentedRRT, iterations: int) -> None:
    """Where the start's and the goal's trees are, every time that changes, and the states they share
    with the joint-space distance between their nearest nodes (every 100 iterations, first and last
    of each stretch), so that the state a slow run waits in stands out."""
    print("\nthe start's and the goal's trees: states with nodes of each, and the states both have with"
          " the joint-space distance [rad] between their nearest nodes there")
    last = None
    for k, (iteration, of_start, of_goal, gaps) in enumerate(rrt.anchors):
        changed = last is None or (of_start, of_goal) != last
        following = rrt.anchors[k + 1][1:3] if k + 1 < len(rrt.anchors) else None
        ends_stretch = following != (of_start, of_goal)
        if changed or ends_stretch:
            shared = ", ".join(f"{s}: {d:.2f}" for s, d in sorted(gaps.items())) or "-"
            print(f"  {iteration:>7}  start {of_start}  goal {of_goal}  shared {shared}")
        last = (of_start, of_goal)
    if rrt.anchors:
        waited = _longest_wait(rrt.anchors, iterations)
        if waited is not None:
            state, since = waited
            print(f"  longest wait: state {state} ({rrt.graph.states[state].label}), shared from iteration "
                  f"{since} to {iterations}")


def _longest_wait(anchors, iterations: int) -> tuple[int, int] | None:
    """The shared state the two trees held longest without meeting, with the iteration it was first
    shared from (the run ends when they meet)."""
    first_shared: dict[int, int] = {}
    for iteration, _, _, gaps in anchors:
        for state in gaps:
            first_shared.setdefault(state, iteration)
    if not first_shared:
        return None
    state = min(first_shared, key=first_shared.get)
    return state, first_shared[state]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="shelf_3")
    parser.add_argument("--robot", default="iiwa")
    parser.add_argument("--robot-pose", type=int, default=0)
    parser.add_argument("--planner", default="demo_guided")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--max-time", type=float, default=60.0)
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE")
    parser.add_argument("--json", metavar="FILE")
    args = parser.parse_args(argv)

    made: list[InstrumentedRRT] = []

    def factory(*a, **k):
        made.append(InstrumentedRRT(*a, **k))
        return made[-1]

    planner_module.MultiTreeRRT = factory
    config = PlannerConfig().with_overrides(parse_overrides(args.param))
    outcome = plan(PlanRequest(args.task, args.robot, args.robot_pose, planner=args.planner, seed=args.seed,
                               max_planning_time=args.max_time, config=config))
    rrt = made[0]
    states = rrt.graph.states
    print(f"{args.task} {args.robot} pose {args.robot_pose} {args.planner} seed {args.seed}: "
          f"{outcome.message}, {outcome.iterations} iterations, {outcome.num_trees} trees, "
          f"{outcome.planning_time:.1f} s")
    print(f"IK {outcome.profile.get('ik_s', 0):.1f} s, collision {outcome.profile.get('collision_s', 0):.1f} s; "
          f"transition samples {outcome.profile.get('transition_samples', 0):.0f}, "
          f"succeeded {outcome.profile.get('transition_successes', 0):.0f}")

    print("\ntrees per state over iterations (state: label)")
    header = "iteration " + " ".join(f"{s.index:>5}" for s in states)
    print(header)
    for iteration, counts in rrt.tree_counts[:: max(1, len(rrt.tree_counts) // 12)] + rrt.tree_counts[-1:]:
        print(f"{iteration:>9} " + " ".join(f"{c:>5}" for c in counts))
    for s in states:
        print(f"  {s.index}: {s.label}")

    print("\nnew transition roots: joint-space distance to the nearest node of another tree (p10/p50/p90)")
    by_kind = defaultdict(list)
    for r in rrt.roots:
        if r["nearest_other_tree"] is not None:
            by_kind["placement" if r["placement"] else "grasp"].append(r["nearest_other_tree"])
    for kind, values in by_kind.items():
        print(f"  {kind:<9} end: n={len(values):>5}  {_quantiles(values)}")

    print("\nlink attempts (from a new root, or from a grown node)")
    print(f"  {'from':<7} {'n':>6} {'reached':>8} {'distance p10/p50/p90 (all)':>30} "
          f"{'blocked: share of way p10/p50/p90':>36}")
    for context in ("root", "growth"):
        links = [link for link in rrt.links if link["from"] == context]
        if not links:
            continue
        reached = sum(link["reached"] for link in links)
        blocked = [link["share"] for link in links if not link["reached"]]
        print(f"  {context:<7} {len(links):>6} {reached / len(links):>8.1%} "
              f"{_quantiles([link['distance'] for link in links]):>30} {_quantiles(blocked):>36}")
    reached_distances = [link["distance"] for link in rrt.links if link["reached"]]
    print(f"  reached links' distance p10/p50/p90: {_quantiles(reached_distances)}")
    _print_anchors(rrt, outcome.iterations)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"roots": rrt.roots, "links": rrt.links, "tree_counts": rrt.tree_counts,
                       "anchors": [{"iteration": i, "start_states": a, "goal_states": b,
                                    "shared_gaps": {str(k): v for k, v in g.items()}}
                                   for i, a, b, g in rrt.anchors],
                       "summary": outcome.summary()}, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
