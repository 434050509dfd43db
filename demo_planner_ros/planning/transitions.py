"""Sampling a grasp or release transition as an executable little path.

A transition of the constraint graph is a configuration where the gripper is on a handle of the
object at its resting pose. To make it executable on a robot it is sampled together with its
neighbours: the pre-grasp (gripper backed off along its approach axis by the handle's clearance) in
the placement state, and the lifted configuration (object raised along the support normal) in the
grasp state. The four waypoints, placement side first, are

    (q_pregrasp, P) -> (q_contact, P) -> (q_contact, G) -> (q_lift, G)

and every one of them and both short segments are collision-checked in their state.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from demo_planner_ros.planning.graph import ConstraintGraph, State, Transition
from demo_planner_ros.scene.ik import InverseKinematics

# (transition, seed configuration, rng) -> the seed with its mobile base parked elsewhere, or None.
BaseSeed = Callable[[Transition, np.ndarray, np.random.Generator], "np.ndarray | None"]


@dataclass(frozen=True)
class TransitionParams:
    # m along the support normal, tried in order: under a roof (a tunnel) the arm has no room for
    # the first, and a lower lift still clears the support.
    lift_heights: tuple[float, ...] = (0.03, 0.01, 0.005)
    approach_margin: float = 0.0       # m added to the handle clearance
    # Shares of that approach distance tried in order for the pre-grasp (and post-release retreat).
    # The benchmark's checker asks for no pre-grasp distance; a shorter one only makes the retreat
    # shorter.
    approach_shares: tuple[float, ...] = (1.0,)
    # Shares tried after those, only for a pick the reachability check found no handle for in its
    # first round (`TransitionSampler.allow_fallback_approach`): at the edge of the arm's reach the
    # full distance may have no IK while a shorter one does (gtamp_shelf_1, Panda pose 8: the
    # mustard bottle's release through handleXpy had contact IK in 39 of 40 tries and a pre-grasp
    # at 8 cm in none). Not for every pick: given to all of them, on bundled shelf_3 the UR5 took
    # 2035 iterations on average instead of 934 (25 runs side by side, docs/results/bench_13_retry).
    # Empty: never.
    fallback_approach_shares: tuple[float, ...] = (0.5, 0.25)
    ik_restarts: int = 4

    def __post_init__(self) -> None:
        if not self.approach_shares or not all(0.0 < share <= 1.0 for share in self.approach_shares):
            raise ValueError(f"transitions.approach_shares must be shares in (0, 1], got {self.approach_shares}")
        if not all(0.0 < share <= 1.0 for share in self.fallback_approach_shares):
            raise ValueError("transitions.fallback_approach_shares must be shares in (0, 1], "
                             f"got {self.fallback_approach_shares}")


@dataclass(frozen=True)
class TransitionSample:
    transition: Transition
    waypoints: tuple[tuple[np.ndarray, State], ...]   # placement side first

    @property
    def placement_end(self) -> tuple[np.ndarray, State]:
        return self.waypoints[0]

    @property
    def grasp_end(self) -> tuple[np.ndarray, State]:
        return self.waypoints[-1]


class TransitionSampler:
    def __init__(self, graph: ConstraintGraph, ik: InverseKinematics, params: TransitionParams | None = None, *,
                 resolution: float, base_seed: BaseSeed | None = None):
        """resolution: rad per joint between checked configurations of the short segments, the
        search's (RrtParams.resolution). base_seed: where to park a mobile base for a transition onto
        or off its platform (demo_guided: near the demonstrated platform), else the seed's or a
        uniform base."""
        self.graph = graph
        self.base_seed = base_seed
        self.ik = ik
        self.params = params or TransitionParams()
        self.resolution = resolution
        self.attempts = 0
        self.successes = 0
        # Per transition index of the graph: [successes, attempts].
        self.stats = [[0, 0] for _ in graph.transitions]
        self._index = {id(t): k for k, t in enumerate(graph.transitions)}
        self._fallback_picks: set[int] = set()

    def allow_fallback_approach(self, pick: int) -> bool:
        """From now on, pick `pick`'s transitions also try `params.fallback_approach_shares`.
        False when that changes nothing (none, or allowed before)."""
        if not self.params.fallback_approach_shares or pick in self._fallback_picks:
            return False
        self._fallback_picks.add(pick)
        return True

    def approach_shares(self, transition: Transition) -> tuple[float, ...]:
        if transition.step in self._fallback_picks:
            return self.params.approach_shares + self.params.fallback_approach_shares
        return self.params.approach_shares

    def placement(self, transition: Transition):
        """Resting placement of the picked object at the transition (before the pick or after the release)."""
        stage = transition.step if transition.kind == "grasp" else transition.step + 1
        return self.graph.scene.stages[stage][transition.grasp.grasp.object_id]

    def object_pose(self, transition: Transition, q: np.ndarray | None = None) -> pin.SE3:
        return self.graph.scene.object_pose(self.placement(transition), q)

    def contact_pose(self, transition: Transition, q: np.ndarray | None = None) -> pin.SE3:
        """Gripper pose on the transition's handle, the object at its resting placement."""
        return self.object_pose(transition, q) * transition.grasp.grasp.handle.placement

    def sample(self, transition: Transition, rng: np.random.Generator, seed_q: np.ndarray | None = None,
               branch_of: np.ndarray | None = None) -> TransitionSample | None:
        """A transition sample, or None. IK starts at `seed_q` (when given), then at random seeds,
        on `branch_of`'s IK branch when given (`InverseKinematics.solve`)."""
        self.attempts += 1
        record = self.stats[self._index[id(transition)]]
        record[1] += 1
        p = self.params
        placement_state, grasp_state = transition.placement, transition.grasp
        in_placement = self.graph.checker(placement_state)
        in_grasp = self.graph.checker(grasp_state)
        if not (in_placement.state_feasible and in_grasp.state_feasible):
            return None
        handle = grasp_state.grasp.handle
        scene = self.graph.scene
        frozen = None
        if seed_q is not None:
            # Every transition configuration has the fingers open; a seed may not (the start of a
            # task whose robot starts with them closed, as the benchmark's do): IK keeps the seed's.
            seed_q = seed_q.copy()
            scene.robot.open_fingers(seed_q)
        if self.placement(transition).on_robot:
            # The object rides on the mobile base's platform: park the base (seed's or a random
            # one) and solve for the arm only, so the handle's pose is known.
            seed_q = (seed_q if seed_q is not None else scene.robot.start_configuration()).copy()
            parked = self.base_seed(transition, seed_q, rng) if self.base_seed is not None else None
            if parked is not None:
                seed_q = parked
            elif rng.random() < 0.5:
                base = scene.base_q_indices
                seed_q[base] = rng.uniform(scene.robot.lower[base], scene.robot.upper[base])
            frozen = scene.base_q_indices
        contact = self.contact_pose(transition, seed_q)
        q_contact = self.ik.solve(contact, rng, seed_q=seed_q, restarts=p.ik_restarts,
                                  accept=lambda q: in_placement.is_valid(q) and in_grasp.is_valid(q),
                                  frozen=frozen, branch_of=branch_of)
        if q_contact is None:
            return None
        q_pre = self._pregrasp(contact, handle.clearance + p.approach_margin, self.approach_shares(transition),
                               q_contact, in_placement, rng, frozen)
        if q_pre is None:
            return None
        q_lift = self._lift(contact, q_contact, in_grasp, rng, frozen)
        if q_lift is None:
            return None
        self.successes += 1
        record[0] += 1
        return TransitionSample(transition, ((q_pre, placement_state), (q_contact, placement_state),
                                             (q_contact, grasp_state), (q_lift, grasp_state)))

    def _pregrasp(self, contact: pin.SE3, distance: float, shares: tuple[float, ...], q_contact: np.ndarray,
                  in_placement, rng: np.random.Generator, frozen: np.ndarray | None) -> np.ndarray | None:
        """The backed-off configuration of the first approach share that is reachable and free."""
        return first_free(self.ik, backed_off(contact, distance, shares), q_contact, in_placement, rng, frozen,
                          self.resolution, towards_contact=True)

    def _lift(self, contact: pin.SE3, q_contact: np.ndarray, in_grasp, rng: np.random.Generator,
              frozen: np.ndarray | None) -> np.ndarray | None:
        """The lifted configuration of the first lift height that is reachable and collision-free."""
        return first_free(self.ik, lifted(contact, self.params.lift_heights), q_contact, in_grasp, rng, frozen,
                          self.resolution, towards_contact=False)


def backed_off(contact: pin.SE3, distance: float, shares: tuple[float, ...]):
    """Gripper poses backed off from `contact` along its approach axis by each share of `distance`."""
    return (contact * pin.SE3(np.eye(3), np.array([-share * distance, 0.0, 0.0])) for share in shares)


def lifted(contact: pin.SE3, heights: tuple[float, ...]):
    """Gripper poses raised from `contact` by each height (world z: the supports are level)."""
    return (pin.SE3(np.eye(3), np.array([0.0, 0.0, height])) * contact for height in heights)


def first_free(ik: InverseKinematics, targets, q_contact: np.ndarray, checker, rng: np.random.Generator,
               frozen: np.ndarray | None, resolution: float, towards_contact: bool) -> np.ndarray | None:
    """IK from the contact configuration onto the first of `targets` that is reachable and whose
    straight segment to (towards_contact) or from the contact configuration is collision-free."""
    for target in targets:
        q = ik.solve(target, rng, seed_q=q_contact, restarts=0, accept=checker.is_valid, frozen=frozen)
        if q is None:
            continue
        segment = (q, q_contact) if towards_contact else (q_contact, q)
        if checker.segment_valid(*segment, resolution):
            return q
    return None
