"""The library entry point: `plan(...) -> PlanOutcome`.

Planners: `demo_guided` (whole demonstration: guided targets in grasp states), `keypoint` (only the
demonstration's key poses: uniform targets), `hpp` (the baseline, see `baselines.hpp`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from demo_planner_ros.demonstration.model import Demonstration
from demo_planner_ros.planning.graph import ConstraintGraph
from demo_planner_ros.planning.path import (ManipulationPath, densify, manipulation_steps, path_length,
                                            shortcut, validated_samples)
from demo_planner_ros.planning.problem import DemonstrationProblem, build_problem, load_demonstration
from demo_planner_ros.planning.rrt import MultiTreeRRT, RrtParams, SearchProgress
from demo_planner_ros.planning.samplers import DemonstrationGuidedSampler, GuidedSamplingParams, UniformSampler
from demo_planner_ros.planning.termination import CancelToken, Termination
from demo_planner_ros.planning.validation import DEFAULT_PARAMS as VALIDATION, validate_path
from demo_planner_ros.planning.timing import TimedTrajectory, TimingParams, time_parameterize
from demo_planner_ros.planning.transitions import TransitionParams, TransitionSampler
from demo_planner_ros.scene.ik import InverseKinematics
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import Task, load_task

PLANNERS = ("demo_guided", "keypoint", "hpp")


@dataclass
class PlannerParams:
    """Everything tunable, with the thesis's defaults; `params` dicts override fields by name."""

    translation_noise: float = 0.2            # m, sigma of guided targets
    rotation_noise: float = float(np.deg2rad(1.0))   # rad
    follow_probability: float = 0.2          # demo_guided: grasp-state growth along the demo (0.2 beat 0.1-0.8)
    # Growth weight of a state whose nodes are all in one tree (others: 1). 0.1 against the thesis's
    # 1.0, 60 s runs, medians: iterations / 1.4 to 9.5 on shelf_2/3 panda, shelf_3 ur5 and tunnel/ur5
    # with either planner; iiwa shelf_2 demo_guided solved 10 of 10 runs instead of 7.
    single_tree_state_weight: float = 0.1
    eta_sample_tree: float = 0.1             # 0.1 beat 0.2 and 0.35 on shelf_2/3 (demo_guided, panda)
    extend_step: float = 0.6
    seed_ik_from_start: float = 0.5           # transition IK seeds, see RrtParams
    seed_ik_from_nodes: float = 0.0
    seed_noise: float = 0.0
    start_branch: float = 0.0                 # see RrtParams
    resolution: float = 0.01                  # rad per joint, planning collision checks
    # The fine check of the returned path and its waypoint spacing are validation.DEFAULT_PARAMS.
    shortcut_attempts: int = 150
    reachability_attempts: int = 25           # samples per handle and pick end before a handle is given up
    # A pick none of whose handles passed a round of reachability_attempts gets further rounds until
    # this share of the time limit is spent (no further round without a time limit): a rare but
    # feasible transition is not called infeasible. gtamp_waiter_0 seed 1 lost its platform release
    # after one round; its seed 2 found one in it.
    reachability_time_share: float = 0.25
    reachability_order: str = "handle_by_handle"   # or "handles_in_turn": see find_pick_transitions
    sample_period: float = 0.05               # s between trajectory points
    hpp_variant: str = "hpp"                  # HPP baseline: "hpp" or "hpp_shortcut" (random shortcut)

    @classmethod
    def from_dict(cls, values: dict[str, Any] | None) -> PlannerParams:
        params = cls()
        for key, value in (values or {}).items():
            if not hasattr(params, key):
                raise ValueError(f"unknown planner parameter {key!r} (known: {', '.join(vars(params))})")
            setattr(params, key, type(getattr(params, key))(value))
        return params


@dataclass
class PlanOutcome:
    success: bool
    message: str
    planner: str
    iterations: int = 0
    planning_time: float = 0.0
    path_length: float = 0.0
    path_length_before_shortcut: float = 0.0
    num_grasps: int = 0
    num_trees: int = 0
    path: ManipulationPath | None = None
    trajectory: TimedTrajectory | None = None
    steps: list[dict] = field(default_factory=list)
    profile: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        """JSON-ready fields (no path)."""
        return {"success": self.success, "message": self.message, "planner": self.planner,
                "iterations": self.iterations, "planning_time": round(self.planning_time, 4),
                "path_length": round(self.path_length, 4),
                "path_length_before_shortcut": round(self.path_length_before_shortcut, 4),
                "num_grasps": self.num_grasps, "num_trees": self.num_trees,
                "trajectory_duration": round(self.trajectory.duration, 3) if self.trajectory else 0.0,
                "steps": self.steps, "profile": {k: round(v, 4) for k, v in self.profile.items()},
                "warnings": self.warnings}


def _stage_name(graph: ConstraintGraph, stage: int) -> str:
    if stage == 0:
        return "start placement (stage 0)"
    if stage == graph.num_picks:
        return f"goal placement (stage {stage})"
    return f"intermediate placement (stage {stage})"


REACHABILITY_ORDERS = ("handle_by_handle", "handles_in_turn")


def find_pick_transitions(graph: ConstraintGraph, transitions: TransitionSampler, j: int,
                          rng: np.random.Generator, attempts_per_end: int, seed_q: np.ndarray,
                          termination: Termination | None = None, branch_of: np.ndarray | None = None,
                          order: str = "handle_by_handle") -> tuple[list, str | None]:
    """Samples of pick j's grasp and release through one handle that allows both.

    A pick keeps its handle from grasp to release, so a handle whose grasp works but whose release
    does not is of no use. Returns (samples found, None) or (samples, why no handle works).

    Every handle gets `attempts_per_end` samples per end before it is given up. `order`:
    "handle_by_handle" spends them on one handle after the other, seeding every other attempt at
    `seed_q`; "handles_in_turn" gives each handle one attempt per round, seeding only a handle end's
    first attempt (IK from the same seed descends the same way every time), so that a working
    handle is found before the others have used their budget."""
    if order not in REACHABILITY_ORDERS:
        raise ValueError(f"unknown reachability order {order!r} (orders: {', '.join(REACHABILITY_ORDERS)})")
    found = []
    tried = {"grasp": 0, "release": 0}
    handles = list(rng.permutation(np.array(graph.grasps[j], dtype=object)))
    end_of = {(t.grasp, t.kind): t for t in graph.transitions if t.grasp in handles}
    if order == "handles_in_turn":
        pending = {state: ["grasp", 0] for state in handles}       # state -> [end it needs, attempts]
        while pending:
            for state in list(pending):
                if termination is not None and termination.reason(0) is not None:
                    return found, None
                kind, attempts = pending[state]
                sample = transitions.sample(end_of[(state, kind)], rng, seed_q=seed_q if attempts == 0 else None,
                                            branch_of=branch_of)
                if sample is not None:
                    found.append(sample)
                    tried[kind] += 1
                    if kind == "release":
                        return found, None
                    pending[state] = ["release", 0]
                elif attempts + 1 >= attempts_per_end:
                    del pending[state]
                else:
                    pending[state][1] = attempts + 1
    else:
        for state in handles:
            ends = {}
            for kind in ("grasp", "release"):
                for k in range(attempts_per_end):
                    if termination is not None and termination.reason(0) is not None:
                        return found, None
                    sample = transitions.sample(end_of[(state, kind)], rng, seed_q=seed_q if k % 2 == 0 else None,
                                                branch_of=branch_of)
                    if sample is not None:
                        ends[kind] = sample
                        found.append(sample)
                        break
                tried[kind] += kind in ends
                if kind not in ends:
                    break
            if len(ends) == 2:
                return found, None
    object_id = graph.picked_object(j)
    n = len(graph.grasps[j])
    if tried["grasp"] == 0:
        why = f"cannot be grasped at its {_stage_name(graph, j)}"
    elif tried["release"] == 0:
        why = f"cannot be released at its {_stage_name(graph, j + 1)}"
    else:
        why = (f"has no handle that allows both the grasp at its {_stage_name(graph, j)} and the "
               f"release at its {_stage_name(graph, j + 1)}")
    return found, (f"object {object_id} {why}: no collision-free IK grasp found over its {n} handles "
                   f"({attempts_per_end} attempts per handle and end)")


def _check_reachability(graph: ConstraintGraph, transitions: TransitionSampler, rrt: MultiTreeRRT,
                        rng: np.random.Generator, attempts: int, termination: Termination,
                        time_share: float = 0.0, order: str = "handle_by_handle") -> str | None:
    """Find, for every pick, a handle whose grasp and release both work; the samples seed the trees.

    Returns why the problem is infeasible (object and placement named), or None."""
    for j in range(graph.num_picks):
        rounds = 0
        while True:
            # The samples root trees: on the start's IK branch when the search keeps to it.
            branch = rrt.q_start if rrt.params.start_branch == 1.0 else None
            samples, why = find_pick_transitions(graph, transitions, j, rng, attempts, rrt.q_start, termination,
                                                 branch, order)
            for sample in samples:
                rrt.add_transition_tree(sample)
            rounds += 1
            if why is None:
                break
            budget = time_share * termination.max_time
            if not budget or termination.elapsed() >= budget:
                return why if rounds == 1 else f"{why}, in {rounds} rounds ({termination.elapsed():.1f} s)"
    return None


def plan(task: str | Path | Task, robot: str | None = None, robot_pose_id: int = 0,
         demonstration: str | Path | Demonstration | None = None, planner: str = "demo_guided",
         seed: int = 0, max_planning_time: float = 60.0, max_iterations: int = 0,
         params: dict[str, Any] | PlannerParams | None = None,
         progress: Callable[[SearchProgress], None] | None = None,
         cancel: CancelToken | None = None) -> PlanOutcome:
    """Plan a robot path that does what the demonstration shows. Never raises for bad input:
    failures come back as `success=False` with the reason (bad task/robot/demonstration raise
    ValueError subclasses only before anything is planned: callers report them as errors)."""
    termination = Termination(max_time=max_planning_time, max_iterations=max_iterations, cancel=cancel)
    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r} (planners: {', '.join(PLANNERS)})")
    p = params if isinstance(params, PlannerParams) else PlannerParams.from_dict(params)
    task_obj = task if isinstance(task, Task) else load_task(task)
    scene = Scene(task_obj, robot, robot_pose_id)
    demo = load_demonstration(demonstration, scene)
    problem = build_problem(scene, demo)
    if planner == "hpp":
        from demo_planner_ros.baselines.hpp import plan_with_hpp

        return plan_with_hpp(problem, seed, termination, p)
    if planner == "demo_guided" and problem.segmentation is None:
        raise ValueError(f"planner demo_guided needs a demonstration; task {task_obj.name} has no bag "
                         "and none was given")
    return plan_problem(problem, planner, seed, termination, p, progress)


def plan_problem(problem: DemonstrationProblem, planner: str, seed: int, termination: Termination,
                 p: PlannerParams, progress: Callable[[SearchProgress], None] | None = None) -> PlanOutcome:
    rng = np.random.default_rng(seed)
    scene = problem.scene
    graph = ConstraintGraph(scene, problem.picks)
    robot = scene.robot
    ik = InverseKinematics(robot)
    fixed = {i: robot.spec.finger_open for i in robot.finger_q_indices}
    uniform = UniformSampler(robot.lower, robot.upper, fixed)
    if planner == "demo_guided":
        sampler = DemonstrationGuidedSampler(uniform, ik, problem.in_hand_poses, GuidedSamplingParams(
            translation_sigma=p.translation_noise, rotation_sigma=p.rotation_noise))
    else:
        sampler = uniform
    transitions = TransitionSampler(graph, ik, TransitionParams(resolution=p.resolution))
    rrt = MultiTreeRRT(graph, sampler, transitions, rng, RrtParams(
        eta_sample_tree=p.eta_sample_tree, extend_step=p.extend_step, resolution=p.resolution,
        follow_probability=p.follow_probability, single_tree_state_weight=p.single_tree_state_weight,
        seed_ik_from_start=p.seed_ik_from_start, seed_ik_from_nodes=p.seed_ik_from_nodes,
        seed_noise=p.seed_noise, start_branch=p.start_branch),
        tracking_ik=InverseKinematics(robot, sampler.ik.params) if planner == "demo_guided" else None)
    outcome = PlanOutcome(False, "", planner, warnings=list(problem.warnings))

    infeasible = rrt.check_start_goal()
    if infeasible is None:
        infeasible = _check_reachability(graph, transitions, rrt, rng, p.reachability_attempts, termination,
                                         p.reachability_time_share, p.reachability_order)
    reachability_ik_s = ik.stats.seconds
    if infeasible is not None:
        result = None
        outcome.message = infeasible
    else:
        def fine_valid(q0: np.ndarray, q1: np.ndarray, state: int) -> bool:
            samples = validated_samples(q0, q1, VALIDATION.max_waypoint_step, VALIDATION.resolution)
            return graph.checker(graph.states[state]).first_invalid_index(samples) is None

        iterations = 0
        while True:
            result = rrt.solve(termination, progress)
            iterations += result.iterations
            if not result.solved:
                break
            # The search checks motions at `resolution`; the returned path must also pass the finer
            # check `validate` applies. Edges that fail it are dropped and the search goes on.
            bad = rrt.invalid_edges(fine_valid)
            if not bad:
                break
            outcome.warnings.append(f"{len(bad)} edge(s) failed the fine check and were replanned")
            rrt.drop_edges(bad)
        outcome.message = result.message
        outcome.iterations = iterations
        outcome.num_trees = result.num_trees
    outcome.planning_time = termination.elapsed()
    validation_s = 0.0
    if result is not None and result.solved:
        _finish(outcome, graph, result.waypoints, rng, p, fine_valid)
        started = termination.elapsed()
        _require_valid(outcome, scene)
        validation_s = termination.elapsed() - started
    outcome.planning_time = termination.elapsed()
    collision_s = sum(c.seconds for c in scene.state_checkers())
    # IK time by what asked for it: the reachability check's and the search's transition samples,
    # demo_guided's targets in grasp states, and its tracking of the demonstrated motion.
    ik_split = {"ik_reachability_s": reachability_ik_s, "ik_transition_s": ik.stats.seconds - reachability_ik_s,
                "ik_guided_s": sampler.ik.stats.seconds if planner == "demo_guided" else 0.0,
                "ik_tracking_s": rrt.tracking_ik.stats.seconds if rrt.tracking_ik is not None else 0.0}
    ik_s = sum(ik_split.values())
    ik_calls = ik.stats.calls + sum(x.stats.calls for x in (getattr(sampler, "ik", None), rrt.tracking_ik) if x)
    outcome.profile = {"collision_s": collision_s, "ik_s": ik_s,
                       "other_s": max(0.0, outcome.planning_time - collision_s - ik_s - validation_s),
                       "ik_calls": float(ik_calls), **ik_split, "transition_samples": float(transitions.attempts),
                       "transition_successes": float(transitions.successes), "validation_s": validation_s}
    return outcome


def _require_valid(outcome: PlanOutcome, scene: Scene) -> None:
    """Solved means the path passed `validate` (the same check, the same parameters, against the
    task itself, not the demonstration's placements): otherwise the outcome is a failure naming
    what the check refused, with no trajectory (the refused path stays, for `--save-path`)."""
    report = validate_path(outcome.path, VALIDATION, task=scene.task)
    if report.valid:
        return
    outcome.success = False
    outcome.message = "the path failed validation: " + "; ".join(report.problems[:10])
    outcome.trajectory, outcome.steps = None, []


def _finish(outcome: PlanOutcome, graph: ConstraintGraph, waypoints, rng: np.random.Generator,
            p: PlannerParams, fine_valid) -> None:
    outcome.path_length_before_shortcut = path_length([w[0] for w in waypoints])
    short = shortcut(waypoints, graph, rng, p.shortcut_attempts, fine_valid)
    outcome.path_length = path_length([w[0] for w in short])
    dense = densify(short, VALIDATION.max_waypoint_step)
    steps = manipulation_steps(dense, graph)
    outcome.path = ManipulationPath.build(graph, dense, steps)
    outcome.steps = outcome.path.steps
    outcome.num_grasps = sum(1 for s in steps if s.action == "grasp")
    outcome.trajectory = time_parameterize(graph, short, manipulation_steps(short, graph),
                                           TimingParams(sample_period=p.sample_period))
    outcome.success = True
    outcome.message = "solved"
