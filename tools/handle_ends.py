#!/usr/bin/env python3
"""Which handles can do a whole pick? Per base pose and handle of pick J: how many of N IK attempts
find a collision-free grasp at the pick's placement and at its release placement, and, with
`--slide DX,DY,DZ`, how many of the grasps at one end (`--slide-at`, the release by default) can
slide the object straight by that vector (world frame, tracked in 5 mm IK steps) without collision.
A handle that cannot grasp at both ends cannot do the pick without a regrasp the demonstration does
not have.

    .venv/bin/python tools/handle_ends.py --task gtamp_tunnel_0 --robot iiwa --poses 0,5 --pick 0 \
        --slide 0.12,0,0

The sliding end is taken 3 mm above its placement (the benchmark's placements touch their support).
"""

from __future__ import annotations

import argparse

import numpy as np
import pinocchio as pin

from demo_planner_ros.planning.graph import ConstraintGraph
from demo_planner_ros.planning.tracking import TrackingParams, track
from demo_planner_ros.scene.ik import InverseKinematics
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import load_task

SLIDE_STEP = 0.005      # m per tracked IK step
SLIDE_LIFT = 0.003      # m above the release placement before sliding
SLIDE_RESOLUTION = 0.01  # rad per joint between collision-checked configurations


def handle_ends(task_name: str, robot: str, pose: int, pick: int, attempts: int, restarts: int,
                slide: np.ndarray | None, slide_at: str, seed: int) -> list[tuple[str, int, int, int | None]]:
    """(handle, grasps at the placement, grasps at the release, slides from `slide_at` that went
    all the way; None without `slide`)."""
    scene = Scene(load_task(task_name), robot, pose)
    graph = ConstraintGraph(scene)
    ik = InverseKinematics(scene.robot)
    rng = np.random.default_rng(seed)
    obj = graph.picked_object(pick)
    placed = scene.object_pose(scene.stages[pick][obj])
    released = scene.object_pose(scene.stages[pick + 1][obj])
    rows = []
    for state in graph.grasps[pick]:
        checker = graph.checker(state)
        handle = state.grasp.handle.placement
        counts, slid = {}, (0 if slide is not None else None)
        for end_name, pose_at in (("pick", placed), ("release", released)):
            counts[end_name] = 0
            for _ in range(attempts):
                q = ik.solve(pose_at * handle, rng, restarts=restarts, accept=checker.is_valid)
                if q is None:
                    continue
                counts[end_name] += 1
                if slide is not None and end_name == slide_at and _slides(q, pose_at, handle, slide, ik, checker,
                                                                          rng):
                    slid += 1
        rows.append((state.grasp.handle.name, counts["pick"], counts["release"], slid))
    return rows


def _slides(q, object_pose: pin.SE3, handle: pin.SE3, slide: np.ndarray, ik, checker, rng) -> bool:
    steps = max(1, int(np.ceil(np.linalg.norm(slide) / SLIDE_STEP)))
    lifted = object_pose.translation + np.array([0.0, 0.0, SLIDE_LIFT])
    end = pin.SE3(object_pose.rotation, lifted + slide)
    params = TrackingParams(translation_step=SLIDE_STEP, max_steps=steps, max_joint_jump=0.15)
    return len(track(q, end * handle, ik, checker, rng, SLIDE_RESOLUTION, params)) == steps


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", required=True)
    parser.add_argument("--robot", required=True)
    parser.add_argument("--poses", default="0", help="comma-separated base pose ids")
    parser.add_argument("--pick", type=int, default=0)
    parser.add_argument("--attempts", type=int, default=30, help="IK attempts per handle and end")
    parser.add_argument("--restarts", type=int, default=5, help="random restarts per IK attempt")
    parser.add_argument("--slide", default=None, help="DX,DY,DZ [m]: slide from the release placement")
    parser.add_argument("--slide-at", choices=("pick", "release"), default="release")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    slide = np.array([float(v) for v in args.slide.split(",")]) if args.slide else None
    print(f"{args.task} {args.robot} pick {args.pick}: per handle, of {args.attempts} IK attempts "
          f"({args.restarts} restarts), collision-free grasps at the placement / at the release"
          + (f" / slides by {args.slide} m from the {args.slide_at}" if slide is not None else ""))
    for pose in (int(p) for p in args.poses.split(",")):
        rows = handle_ends(args.task, args.robot, pose, args.pick, args.attempts, args.restarts, slide, args.slide_at,
                           args.seed)
        cells = [f"{name} {a}/{b}" + (f"/{c}" if c is not None else "") for name, a, b, c in rows if a or b]
        both = [name for name, a, b, c in rows if a and b and (c is None or c)]
        print(f"pose {pose}: " + ", ".join(cells) + f"  -> whole pick: {', '.join(both) or 'none'}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
