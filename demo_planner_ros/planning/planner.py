"""The demonstration planners `demo_guided` (whole demonstration: guided targets in grasp states) and
`keypoint` (only the demonstration's key poses: uniform targets): reachability check, multi-tree
RRT search, shortcut, fine check, densify, time parameterization, validation. Front ends reach
them through `api.plan`, which registers them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from demo_planner_ros.cancellation import phase
from demo_planner_ros.planning.api import PlannerConfig, PlannerEntry, PlanOutcome, PlanRequest
from demo_planner_ros.planning.feasibility import FeasibilitySearch, planner_approach, quick_check
from demo_planner_ros.planning.graph import ConstraintGraph
from demo_planner_ros.planning.placements import regrasp, split_pick
from demo_planner_ros.planning.path import (ManipulationPath, Waypoint, densify, manipulation_steps, path_length,
                                            shortcut, validated_samples)
from demo_planner_ros.planning.problem import DemonstrationProblem
from demo_planner_ros.planning.reachability import check_reachability
from demo_planner_ros.planning.rrt import MultiTreeRRT, SearchProgress, SearchResult
from demo_planner_ros.planning.samplers import (DemonstrationGuidedSampler, PlatformGuide, UniformSampler, hand_paths,
                                                 transition_base_seed)
from demo_planner_ros.planning.termination import Termination
from demo_planner_ros.planning.timing import time_parameterize
from demo_planner_ros.planning.transitions import TransitionSampler
from demo_planner_ros.planning.validation import ValidationParams, validate_path
from demo_planner_ros.scene.ik import InverseKinematics
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import ROBOT_PLATFORM


# The quick feasibility check's random stream, apart from the search's (np.random.default_rng([seed, this])).
FEASIBILITY_STREAM = 31
PLACEMENT_STREAM = 32     # the regrasp chooser's


def solve(problem: DemonstrationProblem, planner: PlannerEntry, request: PlanRequest,
          termination: Termination) -> PlanOutcome:
    """The registry's entry point (`api.Solver`)."""
    return plan_problem(problem, planner, request.seed, termination, request.config, request.progress)


@dataclass
class _Search:
    """The search's parts for one problem (rebuilt when a regrasp adds a placement stage)."""

    graph: ConstraintGraph
    ik: InverseKinematics
    transitions: TransitionSampler
    sampler: UniformSampler | DemonstrationGuidedSampler
    rrt: MultiTreeRRT

    @classmethod
    def build(cls, problem: DemonstrationProblem, planner: PlannerEntry, config: PlannerConfig,
              rng: np.random.Generator) -> _Search:
        scene = problem.scene
        graph = ConstraintGraph(scene, problem.picks)
        robot = scene.robot
        ik = InverseKinematics(robot, config.ik)
        q_start = scene.start_configuration()
        uniform = UniformSampler(robot, q_start, config.search.sample_start_branch)
        guided = planner.guided_sampling
        platform = _platform_guide(problem) if guided else None
        transitions = TransitionSampler(graph, ik, config.transitions, resolution=config.search.resolution,
                                        base_seed=transition_base_seed(platform, config.sampling) if platform else None)
        if guided:
            # A mobile robot's contacts on its tray move with its base: a line between where they are at
            # the start is no guide, so the transit targets are for fixed arms.
            paths = (hand_paths(graph, lambda t: transitions.contact_pose(t, q_start), robot.gripper_pose(q_start))
                     if scene.base_q_indices.size == 0 else None)
            sampler = DemonstrationGuidedSampler(uniform, ik, problem.in_hand_poses, config.sampling, paths, platform)
        else:
            sampler = uniform
        rrt = MultiTreeRRT(graph, sampler, transitions, rng, config.search,
                           tracking_ik=InverseKinematics(robot, sampler.ik.params) if guided else None)
        return cls(graph, ik, transitions, sampler, rrt)


def plan_problem(problem: DemonstrationProblem, planner: PlannerEntry, seed: int, termination: Termination,
                 config: PlannerConfig, progress: Callable[[SearchProgress], None] | None = None) -> PlanOutcome:
    rng = np.random.default_rng(seed)
    scene = problem.scene
    robot = scene.robot
    parts = _Search.build(problem, planner, config, rng)
    outcome = PlanOutcome(False, "", planner.name, warnings=list(problem.warnings))
    validation = config.validation

    def reachability(search: _Search, time_share: float | None = None) -> str | None:
        """Why some pick of `search` has no handle whose grasp and release can be sampled, or None."""
        return check_reachability(search.graph, search.transitions, search.rrt, rng, config.reachability,
                                  termination, refine=scene.use_meshes, time_share=time_share)

    phase("reachability")
    infeasible = parts.rrt.check_start_goal()
    adapt = config.placements.adapt and bool(problem.picks)
    check = config.feasibility.check
    unreached = False       # the reachability check's first rounds left a pick without a handle
    if infeasible is None:
        # With adapt or the feasibility check, the further rounds wait until they have had their say.
        infeasible = reachability(parts, time_share=0.0 if adapt or check else None)
        unreached = infeasible is not None
    feasibility_s = 0.0
    if unreached and check:
        # Is some start or goal out of reach whatever the planner does? On its own random stream and
        # IK, and only where the reachability check failed: a search it passes is the one it was.
        started = termination.elapsed()
        proof = quick_check(scene, problem.picks, InverseKinematics(robot, config.ik),
                            np.random.default_rng([seed, FEASIBILITY_STREAM]), config.feasibility)
        feasibility_s = termination.elapsed() - started
        if proof is not None:
            infeasible, unreached = proof, False
    earlier_ik_s = 0.0
    adapter = _Adapter(problem, planner, config, seed, rng, outcome) if adapt else None
    if unreached and adapter is not None and termination.reason(0) is None:
        # No handle of some pick may do both its ends: a put-down placement of the planner's own splits it.
        split = adapter.split(parts)
        if split is not None:
            earlier_ik_s += parts.ik.stats.seconds
            problem, parts = split
            infeasible = parts.rrt.check_start_goal() or reachability(parts)
        else:
            infeasible = reachability(parts)
    elif unreached and check:     # its further rounds, which waited for the feasibility check
        infeasible = reachability(parts)
    graph, ik, transitions, sampler, rrt = parts.graph, parts.ik, parts.transitions, parts.sampler, parts.rrt
    reachability_ik_s = ik.stats.seconds
    if infeasible is not None:
        result = None
        outcome.message = infeasible
    else:
        fine = _FineCheck(graph, validation)
        iterations = 0
        # With adapt, a pick whose carry no tree has made within a share of the time limit is split
        # by a put-down placement (once a run, and not after a regrasp the check above made).
        carry_limit = (Termination(max_time=config.placements.carry_share * termination.max_time,
                                   max_iterations=termination.max_iterations, cancel=termination.cancel,
                                   started=termination.started)
                       if adapter is not None and not outcome.departures and config.placements.carry_share > 0
                       and termination.max_time else None)
        while True:
            phase("search")
            result = rrt.solve(carry_limit or termination, progress)
            iterations += result.iterations
            if not result.solved and carry_limit is not None and termination.reason(0) is None:
                carry_limit = None
                split = adapter.split(parts, undone_carry(parts), result.planning_time)
                if split is not None:
                    earlier_ik_s += ik.stats.seconds
                    problem, parts = split
                    graph, ik, transitions, sampler, rrt = (parts.graph, parts.ik, parts.transitions, parts.sampler,
                                                            parts.rrt)
                    fine = _FineCheck(graph, validation)
                    # Its own share of the time limit, from now.
                    share = min(1.0, termination.elapsed() / termination.max_time + config.reachability.time_share)
                    infeasible = rrt.check_start_goal() or reachability(parts, time_share=share)
                    reachability_ik_s = ik.stats.seconds
                    if infeasible is not None:
                        result = SearchResult(False, infeasible, 0, 0, 0, termination.elapsed())
                        break
                continue        # the new search, or the same one on to the time limit
            if not result.solved:
                break
            # The search checks motions at `resolution`; the returned path must also pass the finer
            # check `validate` applies. It is made after the shortcut, which checked its own segments
            # and leaves 21-28 % of the search's motion (shelf_2/shelf_3, Panda/UR5/iiwa, seed 1).
            # Search edges that fail it are dropped and the search goes on.
            phase("shortcut")
            short = shortcut(result.waypoints, graph, rng, config.shortcut.attempts, fine)
            if fine.path_valid(short):
                break
            bad = rrt.invalid_edges(fine)
            if not bad:
                break   # a failing segment no search edge explains: `validate` below reports it
            outcome.warnings.append(f"{len(bad)} edge(s) failed the fine check and were replanned")
            rrt.drop_edges(bad)
        outcome.message = result.message
        outcome.iterations = iterations
        outcome.num_trees = result.num_trees
    outcome.planning_time = termination.elapsed()
    validation_s = 0.0
    if result is not None and result.solved:
        phase("timing")
        _finish(outcome, graph, result.waypoints, short, config)
        phase("validation")
        started = termination.elapsed()
        _require_valid(outcome, scene, validation)
        validation_s = termination.elapsed() - started
    outcome.planning_time = termination.elapsed()
    collision_s = sum(c.seconds for c in scene.state_checkers())
    # IK time by what asked for it: the reachability check's and the search's transition samples,
    # demo_guided's targets in grasp states, and its tracking of the demonstrated motion.
    ik_split = {"ik_reachability_s": reachability_ik_s, "ik_transition_s": ik.stats.seconds - reachability_ik_s,
                "ik_guided_s": sampler.ik.stats.seconds if planner.guided_sampling else 0.0,
                "ik_tracking_s": rrt.tracking_ik.stats.seconds if rrt.tracking_ik is not None else 0.0,
                "ik_regrasp_s": earlier_ik_s + (adapter.ik.stats.seconds if adapter is not None else 0.0)}
    ik_s = sum(ik_split.values())
    solvers = [ik] + [x for x in (getattr(sampler, "ik", None), rrt.tracking_ik) if x]
    ik_calls = sum(x.stats.calls for x in solvers)
    outcome.profile = {"collision_s": collision_s, "ik_s": ik_s,
                       "other_s": max(0.0, outcome.planning_time - collision_s - ik_s - validation_s - feasibility_s),
                       "ik_calls": float(ik_calls), **ik_split,
                       "ik_memo_hits": float(sum(x.stats.memo_hits for x in solvers)),
                       "transition_samples": float(transitions.attempts),
                       "transition_successes": float(transitions.successes), "validation_s": validation_s,
                       "feasibility_s": feasibility_s}
    return outcome


def undone_carry(parts: _Search) -> int:
    """The first pick no tree has made the carry of yet (none holds nodes of both its placement
    stages), or the last pick."""
    graph, forest = parts.graph, parts.rrt.forest
    for j in range(graph.num_picks):
        if not forest.trees_in(graph.placements[j].index) & forest.trees_in(graph.placements[j + 1].index):
            return j
    return graph.num_picks - 1


class _Adapter:
    """Splits a pick by a put-down placement of the planner's own (`placements`) and rebuilds the
    search for the problem with one more placement stage; the departure goes to the outcome."""

    def __init__(self, problem: DemonstrationProblem, planner: PlannerEntry, config: PlannerConfig, seed: int,
                 rng: np.random.Generator, outcome: PlanOutcome):
        self.problem, self.planner, self.config, self.rng, self.outcome = problem, planner, config, rng, outcome
        scene = problem.scene
        self.ik = InverseKinematics(scene.robot, config.ik)
        self._rng = np.random.default_rng([seed, PLACEMENT_STREAM])
        self.search = FeasibilitySearch(scene, self.ik, self._rng, planner_approach(
            scene, self.ik, self._rng, config.transitions, config.search.resolution))

    def split(self, parts: _Search, pick: int | None = None, searched: float = 0.0
              ) -> tuple[DemonstrationProblem, _Search] | None:
        """pick None: the first pick no handle does both ends of (`placements.regrasp`); else that
        pick, whose carry `searched` seconds of search did not make."""
        problem, scene, params = self.problem, self.problem.scene, self.config.placements
        if pick is None:
            split = regrasp(scene, scene.stages, problem.picks, self.search, self._rng, params)
        else:
            object_id = problem.picks[pick]
            split = split_pick(scene, scene.stages, problem.picks, pick, self.search, self._rng, params,
                               why=f"no tree carried it from its {parts.graph.placement_name(pick, object_id)} to "
                                   f"its {parts.graph.placement_name(pick + 1, object_id)} in one grasp "
                                   f"within {searched:.1f} s")
        if split is None:
            return None
        stages, picks, j, departure = split
        held = problem.in_hand_poses    # the demonstrated carry guides both halves of the split pick
        self.problem = replace(problem, picks=picks, in_hand_poses=held[:j] + [held[j], held[j]] + held[j + 1:])
        scene.set_stages(stages)
        self.outcome.departures.append(departure)
        return self.problem, _Search.build(self.problem, self.planner, self.config, self.rng)


def _platform_guide(problem: DemonstrationProblem) -> PlatformGuide | None:
    """The demonstrated platform's poses for a mobile robot's base targets, when the demonstration
    tracks the platform (its `robot_platform` row)."""
    scene, segmentation = problem.scene, problem.segmentation
    if scene.base_q_indices.size == 0 or segmentation is None:
        return None
    track = segmentation.support_tracks.get(ROBOT_PLATFORM)
    if track is None or len(segmentation.grasps) != len(problem.in_hand_poses):
        return None
    return PlatformGuide.for_robot(scene.robot.model, scene.base_q_indices, scene.platform_pose,
                                   scene.start_configuration(), track,
                                   [g.frame_indices for g in segmentation.grasps],
                                   [stage.frames for stage in segmentation.placements])


def _require_valid(outcome: PlanOutcome, scene: Scene, params: ValidationParams) -> None:
    """Solved means the path passed `validate` (the same check, the same parameters, against the
    task itself, not the demonstration's placements): otherwise the outcome is a failure naming
    what the check refused, with no trajectory (the refused path stays, for `--save-path`)."""
    report = validate_path(outcome.path, params, task=scene.task)
    if report.valid:
        return
    outcome.success = False
    outcome.message = "the path failed validation: " + "; ".join(report.problems[:10])
    outcome.trajectory, outcome.steps = None, []


def _finish(outcome: PlanOutcome, graph: ConstraintGraph, waypoints: list[Waypoint], short: list[Waypoint],
            config: PlannerConfig) -> None:
    """Fill a solved outcome from the search's waypoints and their shortcut."""
    space = graph.scene.robot.space
    outcome.path_length_before_shortcut = path_length([w.q for w in waypoints], space)
    outcome.path_length = path_length([w.q for w in short], space)
    dense = densify(short, config.validation.max_waypoint_step, space)
    steps = manipulation_steps(dense, graph)
    outcome.path = ManipulationPath.build(graph, dense, steps)
    outcome.steps = outcome.path.steps
    outcome.num_grasps = sum(1 for s in steps if s.action == "grasp")
    outcome.trajectory = time_parameterize(graph, short, manipulation_steps(short, graph), config.timing)
    outcome.success = True
    outcome.message = "solved"


class _FineCheck:
    """`validate`'s check of one motion (the samples of `path.validated_samples`) against the search's
    collision models, remembered per segment: the shortened path's check then pays only for the
    search edges the shortcut kept, not again for the segments the shortcut itself checked."""

    def __init__(self, graph: ConstraintGraph, params: ValidationParams):
        self._graph = graph
        self._params = params
        self._known: dict[tuple[int, bytes, bytes], bool] = {}

    def __call__(self, q0: np.ndarray, q1: np.ndarray, state: int) -> bool:
        key = (state, q0.tobytes(), q1.tobytes())
        valid = self._known.get(key)
        if valid is None:
            samples = validated_samples(q0, q1, self._params.max_waypoint_step, self._params.resolution,
                                        self._graph.scene.robot.space)
            valid = self._graph.checker(self._graph.states[state]).first_invalid_index(samples) is None
            self._known[key] = valid
        return valid

    def path_valid(self, waypoints: list[Waypoint]) -> bool:
        """Every motion inside a state passes (a grasp or release between states does not move)."""
        return all(self(a.q, b.q, a.state) for a, b in zip(waypoints, waypoints[1:]) if a.state == b.state)
