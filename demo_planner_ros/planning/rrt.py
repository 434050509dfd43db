"""Multi-tree RRT-Connect over the demonstration's constraint graph (thesis Alg. 1-3).

Each iteration either samples a transition and roots a new tree on it (probability
`eta_sample_tree`), or grows: picks a state that has nodes (one holding several trees, where growth
can link them, ten times likelier by default), draws a target in it, extends the nearest node
towards it and tries to link the new node to the nearest other trees in that state. Where the
start's and the goal's trees both have nodes, growth often extends the smaller of the two instead
(`anchor_growth`). The search ends when the start and goal nodes are in one tree.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from demo_planner_ros.planning.forest import Forest, _StateNodes
from demo_planner_ros.planning.graph import ConstraintGraph, State
from demo_planner_ros.planning.path import Waypoint
from demo_planner_ros.planning.samplers import Sampler
from demo_planner_ros.planning.termination import Termination
from demo_planner_ros.planning.tracking import TrackingParams, track
from demo_planner_ros.planning.transitions import TransitionSample, TransitionSampler
from demo_planner_ros.scene.ik import InverseKinematics


def _weighted_index(rng: np.random.Generator, weights: np.ndarray) -> int:
    """`rng.choice(len(weights), p=weights / weights.sum())`, draw for draw (numpy's algorithm: one
    uniform number against the normalized cumulative sum), without its argument checks: the search
    draws a state every iteration, and the checks took 12 of choice's 29 us."""
    cdf = (weights / weights.sum()).cumsum()
    cdf /= cdf[-1]
    return int(cdf.searchsorted(rng.random(), side="right"))


# q, state, locked, transition, forest edge (a, b): see MultiTreeRRT._chain_waypoints.
_ChainWaypoint = tuple[np.ndarray, int, bool, int, tuple[int, int] | None]


@dataclass(frozen=True)
class RrtParams:
    # Probability of sampling a transition (new tree) per iteration: 0.1 beat 0.2 and 0.35 on
    # shelf_2/3 (demo_guided, panda).
    eta_sample_tree: float = 0.1
    # Max joint-space distance of one extension. Bundled shelf_2/3 x Panda/UR5/iiwa, poses 0-4,
    # seeds 1-5, 60 s, side by side: 0.4 took more iterations everywhere (1.33x on shelf_3);
    # 0.9 fewer in 11 of 12 cells (both planners), but its longer extensions cost more per
    # iteration: medians 0.82-1.09x, 1.00x on iiwa shelf_3 demo_guided, 1.08x on Panda shelf_3
    # (docs/results/search_steps_s18, docs/results/bench_13_s19/extend_step_09).
    extend_step: float = 0.6
    # rad (m) per joint between collision-checked configurations of the search and of transition
    # samples. The returned path also passes the finer check of `ValidationParams` (0.005): an edge
    # that fails it is dropped and the search goes on. A valid extension checks every sample, so the
    # step sets most of the collision time. 0.03 against 0.01, bundled shelf_2 / shelf_3 x iiwa,
    # Panda, UR5, poses 0-4, seeds 1-3 and 4-6, side by side: every run solved (one 0.01 run did
    # not in 120 s), median time 0.58-0.97x in all 12 cell pairs, iterations level (geometric mean
    # 0.59-1.21, each within about a standard error); 0.05 was mixed (shelf_3 iiwa 1.43x).
    # docs/results/resolution.
    resolution: float = 0.03
    min_progress: float = 0.05       # a blocked extension shorter than this adds no node
    seed_ik_from_start: float = 0.5  # probability that transition IK starts at the start configuration
    # Probability that transition IK starts at the node nearest the handle (gripper position) among
    # the nodes, in the transition's two states, of the trees holding the start or the goal: the root
    # then lies on the IK branch of a tree it has to join (taken before seed_ik_from_start; the rest
    # start at random). Nodes of other trees would not do: on a redundant arm they are the roots of
    # earlier samples on other branches, near the handle in space and far from everything in joints.
    seed_ik_from_nodes: float = 0.0
    # rad, sigma of Gaussian noise on every joint of a transition IK seed (start or node): the same
    # seed always descends to the same root, a duplicate of an earlier tree.
    seed_noise: float = 0.0
    # Probability that a transition's random IK seeds keep the start configuration's signs on the
    # robot's branch joints (RobotSpec.branch_joints): its root lies on the start's IK branch.
    # Probability that a uniform target (keypoint's grasp-state targets, every planner's placement-
    # state targets) keeps them too (UniformSampler): trees grow on the start's branch instead of
    # towards the other seven. Both 1 (they change nothing on the Panda and the UR5, which have no
    # branch joints); iiwa, 60 s, side by side (docs/results/iiwa_trees.md): demo_guided with
    # start_branch solved shelf_2/3 in 92 % of 25 runs each against 80 / 88 % without; keypoint
    # with both (and handles_in_turn) 100 / 80 % of 10 against 70 / 30 %, medians 0.54x / 0.46x.
    start_branch: float = 1.0
    sample_start_branch: float = 1.0
    # A new node tries to join at most this many nearest other trees. 2 took 1.25x the iterations
    # on Panda shelf_3, 8 was level with 4 (docs/results/search_steps_s18).
    link_trees: int = 4
    # Grasp-state growth that follows the demonstration (when it can; demo_guided): 0.2 beat 0.1-0.8;
    # 0.4 on the real tunnel took 1.15 / 0.91 / 1.24x the iterations on iiwa / Panda / UR5
    # (docs/results/gtamp_side_by_side_s20/guided_sigma).
    follow_probability: float = 0.2
    # Relative chance of growing a state whose nodes are all in one tree: there, growth links
    # nothing until a transition roots another tree in it (1.0: every state alike, as in the thesis).
    # 0.1 against 1.0, 60 s runs, medians: iterations / 1.4 to 9.5 on shelf_2/3 panda, shelf_3 ur5
    # and tunnel/ur5 with either planner; iiwa shelf_2 demo_guided solved 10 of 10 runs instead of 7.
    single_tree_state_weight: float = 0.1
    # Probability that growth in a state holding nodes of both the start's and the goal's trees
    # grows the smaller of the two: an extension from its node nearest the target instead of the
    # nearest node of any tree, a demonstration-following step from one of its nodes instead of any
    # node. The big tree's nodes are everywhere and win nearly every nearest-node query and random
    # pick, so a small one that reached the state through a narrow place (the box held in the
    # compartment before its release) grew only when a target fell in its small Voronoi region.
    # RRT-Connect's balance between its two trees, for the two that must meet. 0.5 against 0, iiwa,
    # poses 0-4, seeds 9-16 side by side (40 runs a task): median / p90 iterations shelf_2 3 556 /
    # 7 703 -> 2 600 / 6 994, shelf_3 4 080 / 14 458 -> 2 903 / 8 038; Panda and UR5 medians
    # 0.83-1.02x; every run solved (docs/results/anchor_growth).
    anchor_growth: float = 0.5
    tracking: TrackingParams = field(default_factory=TrackingParams)


@dataclass
class SearchProgress:
    iterations: int = 0
    trees: int = 0
    nodes: int = 0
    elapsed: float = 0.0


@dataclass
class SearchResult:
    solved: bool
    message: str
    iterations: int
    num_trees: int
    num_nodes: int
    planning_time: float
    waypoints: list[Waypoint] = field(default_factory=list)    # start -> goal


class MultiTreeRRT:
    def __init__(self, graph: ConstraintGraph, sampler: Sampler, transitions: TransitionSampler,
                 rng: np.random.Generator, params: RrtParams | None = None,
                 tracking_ik: InverseKinematics | None = None):
        """tracking_ik: with a sampler that has `follow_target` (the demonstration-guided one), grasp
        states also grow by tracking the demonstrated object motion with this IK."""
        self.graph = graph
        self.sampler = sampler
        self.transitions = transitions
        self.rng = rng
        self.params = params or RrtParams()
        self._follow_target = getattr(sampler, "follow_target", None) if tracking_ik is not None else None
        self.tracking_ik = tracking_ik
        scene = graph.scene
        self.q_start = scene.start_configuration()
        self._space = scene.robot.space
        self.forest = Forest(scene.robot.model.nq, len(graph.states), space=self._space)
        self._model = scene.robot.model
        self._data = self._model.createData()
        self._gripper_frame = scene.robot.gripper_frame_id
        # Gripper position of every node, per state: a cheap seed index for guided IK.
        self._gripper_positions = [_StateNodes(3) for _ in graph.states]
        self._start: int | None = None
        self._goal: int | None = None

    # ------------------------------------------------------------------------------ helpers
    def _add(self, q: np.ndarray, state: int, tree: int) -> int:
        node = self.forest.add_node(q, state, tree)
        pin.forwardKinematics(self._model, self._data, q)
        self._gripper_positions[state].add(node, pin.updateFramePlacement(
            self._model, self._data, self._gripper_frame).translation)
        return node

    def seed_for(self, state: State, target: pin.SE3) -> np.ndarray | None:
        """Configuration of the node of `state` whose gripper is nearest to the target position."""
        nodes = self._gripper_positions[state.index]
        if nodes.count == 0:
            return None
        return self.forest.q[int(nodes.ids[int(np.argmin(nodes.ranking(target.translation)))])]

    def _steer(self, from_node: int, target: np.ndarray, max_distance: float | None) -> tuple[np.ndarray, bool]:
        """Walk the straight segment from a node towards target (at most max_distance); return the
        furthest valid configuration and whether target itself was reached."""
        q_from = self.forest.q[from_node]
        space = self._space
        delta = space.difference(q_from, target)
        distance = float(np.linalg.norm(delta))
        reached_target = True
        if max_distance is not None and distance > max_distance:
            target = space.normalize(q_from + delta * (max_distance / distance))
            reached_target = False
        checker = self.graph.checker(self.graph.states[self.forest.state[from_node]])
        samples = space.interpolate(q_from, target, self.params.resolution, include_start=False)
        bad = checker.first_invalid_index(samples)
        if bad is None:
            return target, reached_target
        # Keep one sample of margin before the collision.
        return (samples[bad - 2] if bad >= 2 else q_from), False

    def _grow_from(self, from_node: int, target: np.ndarray, max_distance: float | None) -> tuple[int | None, bool]:
        """Extend a node's tree towards target; returns (new or reached node, reached)."""
        q_new, reached = self._steer(from_node, target, max_distance)
        if self._space.distance(self.forest.q[from_node], q_new) < self.params.min_progress and not reached:
            return None, False
        state = self.forest.state[from_node]
        node = self._add(q_new, state, self.forest.root(from_node))
        self.forest.connect(from_node, node)
        return node, reached

    def _link_to_other_trees(self, node: int) -> None:
        """Try to join `node` with each other tree that has nodes in its state (RRT-Connect)."""
        state = self.forest.state[node]
        q = self.forest.q[node]
        others = self.forest.nearest_per_tree(state, q, exclude_root=self.forest.root(node),
                                              limit=self.params.link_trees)
        for other in others:
            if self.forest.same_tree(other, node):
                continue   # merged meanwhile through another tree
            reached_node, reached = self._grow_from(other, q, None)
            if reached and reached_node is not None:
                # The tree of `other` walked all the way: the new end node coincides with `node`.
                self.forest.connect(reached_node, node)

    def _pick_transition(self):
        """A transition drawn with probability ~ (successes + 1) / (attempts + 2): handles that
        cannot work at a placement (a bottom grasp on the table) stop eating IK time."""
        stats = self.transitions.stats
        weights = np.array([(stats[k][0] + 1.0) / (stats[k][1] + 2.0) for k in range(len(self.graph.transitions))])
        return self.graph.transitions[_weighted_index(self.rng, weights)]

    def _transition_seed(self, transition) -> np.ndarray | None:
        """Where transition IK starts: a node near the handle, the start configuration, or random."""
        p = self.params
        draw = self.rng.random()
        seed = None
        if draw < p.seed_ik_from_nodes:
            seed = self._anchored_seed(transition)
        if seed is None and draw < p.seed_ik_from_nodes + p.seed_ik_from_start:
            seed = self.q_start
        if seed is None or p.seed_noise == 0.0:
            return seed
        robot = self.graph.scene.robot
        return np.clip(seed + self.rng.normal(0.0, p.seed_noise, seed.shape), robot.lower, robot.upper)

    def _anchored_seed(self, transition) -> np.ndarray | None:
        """The node of the start's or the goal's tree, in either state of the transition, whose
        gripper is nearest the transition's handle; None while those trees have no node there."""
        anchors = np.array([self.forest.root(self._start), self.forest.root(self._goal)])
        handle = self.transitions.contact_pose(transition, self.q_start).translation
        best, best_distance = None, np.inf
        for state in (transition.placement, transition.grasp):
            nodes = self._gripper_positions[state.index]
            if nodes.count == 0:
                continue
            ids = nodes.ids[:nodes.count]
            ranking = np.where(np.isin(self.forest.roots_of(ids), anchors), nodes.ranking(handle), np.inf)
            k = int(np.argmin(ranking))
            if ranking[k] < best_distance:      # same target: rankings of both states compare
                best, best_distance = int(ids[k]), ranking[k]
        return None if best is None else self.forest.q[best]

    def _sample_transition(self) -> bool:
        transition = self._pick_transition()
        seed = self._transition_seed(transition)
        branch = self.q_start if self.params.start_branch and self.rng.random() < self.params.start_branch else None
        sample = self.transitions.sample(transition, self.rng, seed_q=seed, branch_of=branch)
        if sample is None:
            return False
        self.add_transition_tree(sample)
        return True

    def add_transition_tree(self, sample: TransitionSample) -> None:
        """Root a new tree on a sampled transition and try to link both ends to the other trees."""
        tree = self.forest.new_tree()
        (q_a, state_a), (q_b, state_b) = sample.placement_end, sample.grasp_end
        a = self._add(q_a, state_a.index, tree)
        b = self._add(q_b, state_b.index, tree)
        via = tuple((q.copy(), s.index) for q, s in sample.waypoints[1:-1])
        self.forest.connect(a, b, via)
        self._link_to_other_trees(a)
        self._link_to_other_trees(b)

    def _follow(self, state: State) -> None:
        """Grow a random node of a grasp state (of the smaller anchor tree, see `anchor_growth`)
        along the demonstrated object motion."""
        tree = self._starved_anchor_tree(state.index)
        node = (self.forest.random_node(state.index, self.rng) if tree is None
                else self.forest.random_node_in_tree(state.index, tree, self.rng))
        q = self.forest.q[node]
        handle = state.grasp.handle
        target = self._follow_target(state, self.graph.scene.held_object_pose(q, handle), self.rng)
        if target is None:
            return
        path = track(q, target * handle.placement, self.tracking_ik, self.graph.checker(state), self.rng,
                     self.params.resolution, self.params.tracking)
        for q_next in path:
            new = self._add(q_next, state.index, self.forest.root(node))
            self.forest.connect(node, new)
            node = new
        if path:
            self._link_to_other_trees(node)

    def _pick_growth_state(self) -> int:
        states = self.forest.states_with_nodes()
        w_single = self.params.single_tree_state_weight
        if w_single == 1.0:
            return states[self.rng.integers(len(states))]
        weights = np.array([1.0 if self.forest.holds_several_trees(s) else w_single for s in states])
        return states[_weighted_index(self.rng, weights)]

    def _starved_anchor_tree(self, state: int) -> int | None:
        """With probability `anchor_growth`, where the start's and the goal's trees both have nodes
        in `state`: the one with fewer nodes there; None otherwise."""
        p = self.params.anchor_growth
        if not p or self.rng.random() >= p:
            return None
        return self.forest.smaller_tree(state, self.forest.root(self._start), self.forest.root(self._goal))

    def _grow(self) -> None:
        state = self.graph.states[self._pick_growth_state()]
        if (state.is_grasp and self._follow_target is not None
                and self.rng.random() < self.params.follow_probability):
            self._follow(state)
            return
        q_rand = self.sampler.sample(state, self.rng, self.seed_for)
        tree = self._starved_anchor_tree(state.index)
        near = (self.forest.nearest(state.index, q_rand) if tree is None
                else self.forest.nearest_in_tree(state.index, q_rand, tree))
        node, _ = self._grow_from(near, q_rand, self.params.extend_step)
        if node is not None:
            self._link_to_other_trees(node)

    # --------------------------------------------------------------------------------- solve
    def check_start_goal(self) -> str | None:
        """Add the start and goal nodes; returns why they are invalid, or None."""
        if self._start is not None:
            return None
        graph = self.graph
        for name, state in (("start", graph.start_state), ("goal", graph.goal_state)):
            checker = graph.checker(state)
            if not checker.is_valid(self.q_start):
                pairs = ", ".join(f"{a} - {b}" for a, b in checker.collisions(self.q_start)[:4])
                return f"invalid {name} configuration: collision {pairs}"
        self._start = self._add(self.q_start, graph.start_state.index, self.forest.new_tree())
        self._goal = self._add(self.q_start, graph.goal_state.index, self.forest.new_tree())
        if graph.start_state == graph.goal_state:
            self.forest.connect(self._start, self._goal)
        return None

    def solve(self, termination: Termination,
              progress: Callable[[SearchProgress], None] | None = None,
              progress_period: float = 0.1) -> SearchResult:
        """Grow the forest until start and goal share a tree or `termination` says stop. `progress`
        gets the counts every `progress_period` seconds and once at the end: the node's feedback
        (every 0.25 s) and the CLI's progress line read the latest."""
        invalid = self.check_start_goal()
        if invalid is not None:
            return SearchResult(False, invalid, 0, 0, 0, termination.elapsed())
        start, goal = self._start, self._goal
        iterations = 0
        last_report = time.perf_counter()
        stop = None
        while not self.forest.same_tree(start, goal):
            stop = termination.reason(iterations)
            if stop is not None:
                break
            iterations += 1
            if self.rng.random() < self.params.eta_sample_tree:
                self._sample_transition()
            else:
                self._grow()
            if progress is not None and time.perf_counter() - last_report >= progress_period:
                last_report = time.perf_counter()
                progress(SearchProgress(iterations, self.forest.num_trees, self.forest.num_nodes,
                                        termination.elapsed()))
        elapsed = termination.elapsed()
        if progress is not None:
            progress(SearchProgress(iterations, self.forest.num_trees, self.forest.num_nodes, elapsed))
        if stop is not None:
            return SearchResult(False, stop, iterations, self.forest.num_trees, self.forest.num_nodes, elapsed)
        return SearchResult(True, "solved", iterations, self.forest.num_trees, self.forest.num_nodes, elapsed,
                            self._waypoints(start, goal))

    def _waypoints(self, start: int, goal: int) -> list[Waypoint]:
        return [Waypoint(q, state, locked, transition)
                for q, state, locked, transition, _ in self._chain_waypoints(start, goal)]

    def _chain_waypoints(self, start: int, goal: int) -> list[_ChainWaypoint]:
        """Waypoints start -> goal: q, state, locked, the transition the motion ending there belongs to
        (its edge's place along the chain, -1 for a free motion), and the forest edge (a, b) of that motion."""
        out: list[_ChainWaypoint] = []
        chain = self.forest.path(start, goal)
        for k, (node, edge) in enumerate(chain):
            link = (chain[k - 1][0], node) if k > 0 else None
            transition = k if edge is not None and edge.via else -1
            if transition >= 0:
                for q, state in edge.via:
                    out.append((q, state, True, transition, link))
            # Nodes at either end of a transition edge are its pre-grasp / lift: lock them too.
            locked = transition >= 0 or (
                k + 1 < len(chain) and bool(chain[k + 1][1] is not None and chain[k + 1][1].via))
            out.append((self.forest.q[node], self.forest.state[node], locked, transition, link))
        return out

    def invalid_edges(self, segment_valid: Callable[[np.ndarray, np.ndarray, int], bool]) -> list[tuple[int, int]]:
        """Edges of the current start-goal path whose motion fails `segment_valid(q0, q1, state)`
        (a finer check than the search's)."""
        bad = []
        waypoints = self._chain_waypoints(self._start, self._goal)
        for (q0, s0, *_), (q1, s1, _, _, link) in zip(waypoints, waypoints[1:]):
            if s0 == s1 and link is not None and link not in bad and not segment_valid(q0, q1, s0):
                bad.append(link)
        return bad

    def drop_edges(self, edges: list[tuple[int, int]]) -> None:
        for a, b in edges:
            self.forest.remove_edge(a, b)
        self.forest.rebuild_trees()
