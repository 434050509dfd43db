#!/usr/bin/env python3
"""Which handles can do a whole pick? Per base pose and handle of pick J: how many of N IK attempts
find a collision-free grasp at the pick's placement and at its release placement, and, with
`--slide DX,DY,DZ`, how many of the grasps at one end (`--slide-at`, the release by default) can
slide the object straight by that vector (world frame) without collision, as `sample-poses`' passage
check does (`base_poses.slides_out`). A handle that cannot grasp at both ends cannot do the pick
without a regrasp the demonstration does not have.

    .venv/bin/python tools/handle_ends.py --task gtamp_tunnel_0 --robot iiwa --poses 0-9 --pick 0 \
        --slide 0.145,0,0
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

from demo_planner_ros.benchmark.runner import parse_int_set
from demo_planner_ros.planning.base_poses import pick_ends, slides_out
from demo_planner_ros.planning.graph import ConstraintGraph
from demo_planner_ros.scene.ik import InverseKinematics
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import load_task

DISTINCT_TOLERANCE = 0.1  # rad on some joint: two grasps farther apart are distinct (another IK branch)


@dataclass
class HandleEnds:
    handle: str
    grasps: dict[str, list[np.ndarray]]   # "pick" / "release" -> collision-free grasp configurations found
    slid: int | None                      # grasps at the sliding end that slid all the way (None: no slide)

    def distinct(self, end: str, tolerance: float = DISTINCT_TOLERANCE) -> list[np.ndarray]:
        """The grasps at `end` that differ from each other by more than `tolerance` on some joint."""
        out: list[np.ndarray] = []
        for q in self.grasps[end]:
            if all(np.max(np.abs(q - r)) > tolerance for r in out):
                out.append(q)
        return out


def handle_ends(task_name: str, robot: str, pose: int, pick: int, attempts: int, restarts: int,
                slide: np.ndarray | None, slide_at: str, seed: int,
                handles: set[str] | None = None) -> list[HandleEnds]:
    scene = Scene(load_task(task_name), robot, pose)
    graph = ConstraintGraph(scene)
    ik = InverseKinematics(scene.robot)
    rng = np.random.default_rng(seed)
    ends = pick_ends(graph, pick)
    rows = []
    for state in graph.grasps[pick]:
        if handles and state.grasp.handle.name not in handles:
            continue
        checker = graph.checker(state)
        handle = state.grasp.handle.placement
        row = HandleEnds(state.grasp.handle.name, {}, 0 if slide is not None else None)
        for end_name, object_pose in ends.items():
            found = [q for q in (ik.solve(object_pose * handle, rng, restarts=restarts, accept=checker.is_valid)
                                 for _ in range(attempts)) if q is not None]
            row.grasps[end_name] = found
            if slide is not None and end_name == slide_at:
                row.slid = sum(slides_out(q, object_pose, handle, slide, ik, checker, rng) for q in found)
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", required=True)
    parser.add_argument("--robot", required=True)
    parser.add_argument("--poses", default="0", help="base pose ids: 0-9, or 0,5,6")
    parser.add_argument("--pick", type=int, default=0)
    parser.add_argument("--attempts", type=int, default=30, help="IK attempts per handle and end")
    parser.add_argument("--restarts", type=int, default=5, help="random restarts per IK attempt")
    parser.add_argument("--slide", default=None, help="DX,DY,DZ [m]: slide the object from one end")
    parser.add_argument("--slide-at", choices=("pick", "release"), default="release")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--handles", default="", help="comma-separated handle names (default: all)")
    parser.add_argument("--solutions", action="store_true",
                        help=f"print the distinct grasps found (> {DISTINCT_TOLERANCE} rad apart on some joint)")
    args = parser.parse_args(argv)
    slide = np.array([float(v) for v in args.slide.split(",")]) if args.slide else None
    print(f"{args.task} {args.robot} pick {args.pick}: per handle, of {args.attempts} IK attempts "
          f"({args.restarts} restarts), collision-free grasps at the placement / at the release"
          + (f" / slides by {args.slide} m from the {args.slide_at}" if slide is not None else ""))
    for pose in parse_int_set(args.poses):
        rows = handle_ends(args.task, args.robot, pose, args.pick, args.attempts, args.restarts, slide, args.slide_at,
                           args.seed, set(filter(None, args.handles.split(","))))
        cells = [f"{r.handle} {len(r.grasps['pick'])}/{len(r.grasps['release'])}"
                 + (f"/{r.slid}" if r.slid is not None else "")
                 for r in rows if r.grasps["pick"] or r.grasps["release"]]
        both = [r.handle for r in rows if r.grasps["pick"] and r.grasps["release"] and (r.slid is None or r.slid)]
        print(f"pose {pose}: " + ", ".join(cells) + f"  -> whole pick: {', '.join(both) or 'none'}", flush=True)
        if args.solutions:
            for r in rows:
                for end in ("pick", "release"):
                    for q in r.distinct(end):
                        print(f"    {r.handle} at the {end}: q = {np.array2string(q, precision=2)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
