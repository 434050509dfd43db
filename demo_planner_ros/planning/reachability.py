"""Whether the robot can do a task's picks at all: for each pick a handle whose grasp and release
both have an executable transition (`find_pick_transitions`). The planner checks this before it
searches (`check_reachability`, whose samples root the first trees); `base_poses.check_base_pose`
asks it of a candidate robot base pose."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from demo_planner_ros.planning.graph import ConstraintGraph
from demo_planner_ros.planning.rrt import MultiTreeRRT
from demo_planner_ros.planning.termination import Termination
from demo_planner_ros.planning.transitions import TransitionSampler

REACHABILITY_ORDERS = ("handle_by_handle", "handles_in_turn")


@dataclass(frozen=True)
class ReachabilityParams:
    attempts: int = 25           # samples per handle and pick end before a handle is given up
    # A pick none of whose handles passed a round of `attempts` gets further rounds until this share
    # of the time limit is spent (no further round without a time limit): a rare but feasible
    # transition is not called infeasible. gtamp_waiter_0 seed 1 lost its platform release after
    # one round; its seed 2 found one in it.
    time_share: float = 0.25
    # "handles_in_turn" (one attempt per handle a round) or "handle_by_handle" (all attempts on one
    # handle, then the next): see find_pick_transitions. Panda and UR5 shelf_2/3, both planners, 60 s,
    # 25 runs a cell side by side: medians 0.56-0.72x with handles_in_turn, every run solved both ways.
    order: str = "handles_in_turn"


def find_pick_transitions(graph: ConstraintGraph, transitions: TransitionSampler, j: int,
                          rng: np.random.Generator, params: ReachabilityParams, seed_q: np.ndarray,
                          termination: Termination | None = None, branch_of: np.ndarray | None = None,
                          branch_probability: float = 1.0) -> tuple[list, str | None]:
    """Samples of pick j's grasp and release through one handle that allows both.

    A pick keeps its handle from grasp to release, so a handle whose grasp works but whose release
    does not is of no use. Returns (samples found, None) or (samples, why no handle works).

    Every handle gets `params.attempts` samples per end before it is given up. `params.order`:
    "handle_by_handle" spends them on one handle after the other, seeding every other attempt at
    `seed_q`; "handles_in_turn" gives each handle one attempt per round, seeding only a handle end's
    first attempt (IK from the same seed descends the same way every time), so that a working
    handle is found before the others have used their budget. A sample keeps `branch_of`'s IK
    branch with probability `branch_probability` (`RrtParams.start_branch`; no draw at 1)."""
    if params.order not in REACHABILITY_ORDERS:
        raise ValueError(f"unknown reachability order {params.order!r} "
                         f"(orders: {', '.join(REACHABILITY_ORDERS)})")
    in_turn = params.order == "handles_in_turn"
    found = []
    tried = {"grasp": 0, "release": 0}
    handles = list(rng.permutation(np.array(graph.grasps[j], dtype=object)))
    end_of = {(t.grasp, t.kind): t for t in graph.transitions if t.grasp in handles}
    pending = {state: ["grasp", 0] for state in handles}       # state -> [end it needs, attempts so far]
    while pending:
        # A round: one attempt for every handle still pending, or for the first one only.
        for state in list(pending) if in_turn else [next(iter(pending))]:
            if termination is not None and termination.reason(0) is not None:
                return found, None
            kind, attempts = pending[state]
            seeded = attempts == 0 if in_turn else attempts % 2 == 0
            branch = branch_of if branch_of is not None and (branch_probability >= 1.0
                                                             or rng.random() < branch_probability) else None
            sample = transitions.sample(end_of[(state, kind)], rng, seed_q=seed_q if seeded else None,
                                        branch_of=branch)
            if sample is not None:
                found.append(sample)
                tried[kind] += 1
                if kind == "release":
                    return found, None
                pending[state] = ["release", 0]
            elif attempts + 1 >= params.attempts:
                del pending[state]
            else:
                pending[state][1] = attempts + 1
    object_id = graph.picked_object(j)
    n = len(graph.grasps[j])
    grasped_at, released_at = graph.placement_name(j, object_id), graph.placement_name(j + 1, object_id)
    if tried["grasp"] == 0:
        why = f"cannot be grasped at its {grasped_at}"
    elif tried["release"] == 0:
        why = f"cannot be released at its {released_at}"
    else:
        why = f"has no handle that allows both the grasp at its {grasped_at} and the release at its {released_at}"
    return found, (f"object {object_id} {why}: no collision-free IK grasp found over its {n} handles "
                   f"({params.attempts} attempts per handle and end)")


def check_reachability(graph: ConstraintGraph, transitions: TransitionSampler, rrt: MultiTreeRRT,
                       rng: np.random.Generator, params: ReachabilityParams, termination: Termination,
                       refine: Callable[[], bool] | None = None, time_share: float | None = None) -> str | None:
    """Find, for every pick, a handle whose grasp and release both work; the samples seed the trees.

    A pick that has none after its first round gets a round with the fallback approach shares
    (`TransitionParams.fallback_approach_shares`), which its transitions keep for the search, then
    one after `refine()` (the planner's: `Scene.use_meshes`, the robot's meshes deciding where its
    hulls collide, for the whole search from then on) when it changes something, then further
    rounds within `params.time_share` (or `time_share`) of the time limit.

    Returns why the problem is infeasible (object and placement named), or None."""
    start_branch = rrt.params.start_branch
    for j in range(graph.num_picks):
        rounds = 0
        while True:
            # The samples root trees: on the start's IK branch as often as the search's own samples are.
            samples, why = find_pick_transitions(graph, transitions, j, rng, params, rrt.q_start, termination,
                                                 rrt.q_start if start_branch > 0 else None, start_branch)
            for sample in samples:
                rrt.add_transition_tree(sample)
            rounds += 1
            if why is None:
                break
            if transitions.allow_fallback_approach(j):
                continue    # shorter approaches are a new question, not more of the same: one round whatever the budget
            if refine is not None and refine():
                continue    # so are the meshes
            budget = (params.time_share if time_share is None else time_share) * termination.max_time
            if not budget or termination.elapsed() >= budget:
                return why if rounds == 1 else f"{why}, in {rounds} rounds ({termination.elapsed():.1f} s)"
    return None
