"""Whether a robot at a base pose can grasp each object at its start and its goal at all.

The benchmark's checker fixes every object's first and last placement (facts sheet 7.4, rule 2), so
an object that moves must be grasped where it starts and released where it ends, whatever the
planner does between. For each such end and each usable handle this module searches for a
configuration with the gripper frame on the handle that is free of collision against the furniture
(the base's box included), the object itself and the robot: the other objects are left out, since a
planner may move them first, so a pose refused here is refused whatever the order of the picks.

The search per handle and end: `starts` IK descents from random configurations (the planner's
compiled damped least squares, joint limits enforced), then, when none reached the handle, `fits`
bounded least-squares fits (scipy) of the gripper onto it, which measure by how much it is missed.
Both are local searches from random starts: "out of reach" is the verdict of many of them, not of a
global optimizer, and the reported miss is the smallest one found.
A handle end ends as one of

- free: a collision-free contact configuration exists (a witness, `HandleReach.q`); with
  `approach=True` also a pre-grasp and a lift the planner's transitions allow (`TransitionParams`);
- out of reach: no start came within 1 mm and 1 deg (the best miss is reported);
- hand in collision: the hand or a finger hits the object or the furniture at the contact. The
  hand's pose there is the handle's, so no arm configuration changes it (fingers open, as the
  planner and the benchmark's reference paths hold them);
- object in collision: the object itself collides there (the UR5's pose 10 base box overlaps the
  bottle's goal in gtamp_shelf_1 and the box's start in gtamp_tunnel_0);
- arm in collision: every configuration that reached it had an arm link in collision. This one is
  a sampling verdict, not a proof: another configuration may be free.

An end is proven ungraspable when every handle is out of reach or has the hand or the object in collision
(`EndVerdict.proven`). Where its reachability check's first rounds fail, the planner runs the quick
form (`FeasibilityParams`: fewer fits, stops at the first free handle) and refuses such a pose at
once (`quick_check`); `demo-planner feasibility` runs the wide form and prints every handle's verdict.
"""

from __future__ import annotations

import collections
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from demo_planner_ros.planning.transitions import TransitionParams, backed_off, first_free, lifted
from demo_planner_ros.scene.collision import StateValidityChecker
from demo_planner_ros.scene.ik import InverseKinematics
from demo_planner_ros.scene.scene import Grasp, Scene
from demo_planner_ros.scene.task import Placement
from demo_planner_ros.scene.types import Handle

REACHED_M = 1e-3                     # a gripper this close to the handle has reached it
REACHED_RAD = float(np.deg2rad(1.0))
ROTATION_WEIGHT = 0.1                # m per rad in the least-squares residual: 1 deg weighs like 1.7 mm
ENDS = ("start", "goal")


@dataclass(frozen=True)
class FeasibilityParams:
    """The `feasibility` section of `api.PlannerConfig`: the planner's quick check before it searches."""

    # false: no check (the search's own reachability check still runs). It runs only where the
    # reachability check's first rounds left a pick without a handle.
    check: bool = True
    # IK descents per handle and end, then least-squares fits for a handle none of them reached
    # (a fit costs about 90 ms, 50 descents). With 6 descents and 3 fits it refused gtamp_shelf_2
    # Panda and iiwa pose 4, whose bottle start the wide form grasps after up to 256 descents
    # (docs/results/feasibility_2026_12_24): it takes the wide form's descents.
    quick_starts: int = 256
    quick_fits: int = 3


@dataclass
class HandleReach:
    """One handle at one end: what the search found."""

    handle: str
    starts: int
    reached: int = 0                       # starts whose configuration reached the handle
    free_contacts: int = 0                 # of those, collision-free
    q: np.ndarray | None = None            # a collision-free contact (one with approach and lift if found)
    approach: bool | None = None           # a free contact also had the planner's pre-grasp and lift
    miss_m: float = np.inf                 # best translation miss among fits within 1 deg
    miss_rad: float = np.inf               # best rotation miss
    pairs: collections.Counter = field(default_factory=collections.Counter)   # colliding pairs at reached starts
    hand_pair: tuple[str, str] | None = None   # a pair of the hand with the object or the furniture
    # The object itself collides there (with the furniture, the base's box or a resting object): no
    # configuration of the robot helps.
    static_pair: tuple[str, str] | None = None

    @property
    def free(self) -> bool:
        return self.q is not None

    @property
    def kind(self) -> str:
        if self.free:
            return "free"
        if self.static_pair is not None:
            return "object in collision"
        if self.hand_pair is not None:
            return "hand in collision"
        if self.reached:
            return "arm in collision"
        return "out of reach"

    @property
    def proven(self) -> bool:
        """Not graspable whatever the arm's configuration (reach, or the hand's own pose)."""
        return self.kind in ("object in collision", "hand in collision", "out of reach")

    def miss_text(self) -> str:
        if np.isfinite(self.miss_m):
            return f"{self.miss_m * 1000:.0f} mm off"
        return f"{np.rad2deg(self.miss_rad):.0f} deg off"

    def describe(self) -> str:
        kind = self.kind
        if kind == "free":
            extra = "" if self.approach is None else (", with approach and lift" if self.approach
                                                      else ", but no approach or lift the planner allows")
            return f"{self.handle}: free ({self.free_contacts}/{self.reached} reached starts free{extra})"
        if kind == "out of reach":
            return f"{self.handle}, {self.miss_text()}"
        if kind == "object in collision":
            return f"{self.handle}: the object itself collides there ({self.static_pair[0]} - {self.static_pair[1]})"
        if kind == "hand in collision":
            return f"{self.handle}, {self.hand_pair[0]} hits {self.hand_pair[1]}"
        (a, b), n = self.pairs.most_common(1)[0]
        return f"{self.handle}, arm in collision at {self.reached} reached starts ({a} - {b} at {n})"

    def rank(self) -> tuple:
        """Nearer to a grasp first: free, arm in collision, then the smallest miss, hand collisions last."""
        order = {"free": 0, "arm in collision": 1, "out of reach": 2, "hand in collision": 3,
                 "object in collision": 4}[self.kind]
        miss = self.miss_m if np.isfinite(self.miss_m) else 1.0 + self.miss_rad
        return order, miss


@dataclass
class EndVerdict:
    object_id: str
    end: str                              # "start" or "goal"
    handles: list[HandleReach]

    @property
    def graspable(self) -> bool:
        return any(h.free for h in self.handles)

    @property
    def proven(self) -> bool:
        """Proven ungraspable: every handle out of reach or with its hand in collision."""
        return bool(self.handles) and all(h.proven for h in self.handles)

    @property
    def best(self) -> HandleReach | None:
        return min(self.handles, key=HandleReach.rank) if self.handles else None

    @property
    def verdict(self) -> str:
        if self.graspable:
            return "graspable"
        return "ungraspable (proof)" if self.proven else "no grasp found (arm collisions: not a proof)"

    def message(self) -> str:
        """The planner's refusal, naming the object, the end and the nearest miss."""
        kinds = collections.Counter(h.kind for h in self.handles)
        counts = ", ".join(f"{n} {kind}" for kind, n in sorted(kinds.items()))
        return (f"the {self.end} placement of {self.object_id} cannot be grasped from this base pose "
                f"(best: {self.best.describe()}; {len(self.handles)} handles: {counts})")


def moved_objects(scene: Scene, picks: list[str] | None = None) -> list[str]:
    """The objects whose start and goal differ (they must be grasped at both), in task order, or
    those `picks` names."""
    if picks is not None:
        return [oid for oid in scene.object_ids if oid in picks]
    out = []
    for oid in scene.object_ids:
        ends = scene.task.object(oid).placements
        if ends[0] != ends[-1]:
            out.append(oid)
    return out


def end_placement(scene: Scene, object_id: str, end: str) -> Placement:
    placements = scene.task.object(object_id).placements
    return placements[0] if end == "start" else placements[-1]


class FeasibilitySearch:
    """The search of one scene: IK on the scene's robot, checkers with one object each."""

    def __init__(self, scene: Scene, ik: InverseKinematics, rng: np.random.Generator,
                 approach: Callable[[Handle, pin.SE3, np.ndarray, dict[str, Placement], str], bool] | None = None):
        """approach(handle, contact pose, contact q, resting placements, object id): whether the
        planner's pre-grasp and lift exist from that contact (None: the contact alone is asked for)."""
        self.scene = scene
        self.ik = ik
        self.rng = rng
        self.approach = approach
        robot = scene.robot
        self._hand_names = {robot.collision_model.geometryObjects[i].name for i in robot.hand_geometry_ids}
        self._robot_names = {g.name for g in robot.collision_model.geometryObjects}
        arm = np.array(robot.arm_q_indices, dtype=int)
        self._active = arm if scene.base_q_indices.size == 0 else np.union1d(arm, scene.base_q_indices)

    def end(self, object_id: str, end: str, starts: int, fits: int, stop_at_first: bool = False) -> EndVerdict:
        """Every usable handle of the object at that end (`stop_at_first`: until one is free)."""
        placement = end_placement(self.scene, object_id, end)
        return self.at(object_id, end, {object_id: placement}, starts, fits, stop_at_first)

    def at(self, object_id: str, end: str, placements: dict[str, Placement], starts: int, fits: int,
           stop_at_first: bool = False, handles: set[str] | None = None, count_all: bool = False) -> EndVerdict:
        """The object's handles (those named in `handles`, or all) at `placements[object_id]`, the
        other objects of `placements` resting where it says.

        IK descents on every handle come first; the least-squares fits, which cost more, only for
        the handles no descent reached, and with `stop_at_first` only when no handle is free yet.
        A handle's descents stop at its first witness, or with `count_all` go on (its free contacts
        then count the collision-free ones of all `starts`)."""
        placement = placements[object_id]
        checker = self.scene.checker_for(placements)
        pose = self.scene.object_pose(placement)
        verdict = EndVerdict(object_id, end, [])
        chosen = [h for h in self.scene.handles(object_id) if handles is None or h.name in handles]
        if checker.static_collisions:
            verdict.handles = [HandleReach(h.name, 0, static_pair=checker.static_collisions[0]) for h in chosen]
            return verdict
        judge = {}
        for handle in chosen:
            target = pose * handle.placement
            reach = HandleReach(handle.name, starts)
            judge[handle.name] = (lambda q, r=reach, h=handle, t=target:
                                  self._judge(r, q, checker, h, t, placements, object_id))
            verdict.handles.append(reach)
            for _ in range(starts):
                q = self.ik.solve(target, self.rng, restarts=0)
                if q is not None and judge[handle.name](q) and not count_all:
                    break
            if stop_at_first and reach.free:
                return verdict
        for handle, reach in zip(chosen, verdict.handles):
            if reach.reached or not fits:
                continue
            for _ in range(fits):
                q = self._fit(pose * handle.placement, reach)
                if q is not None and judge[handle.name](q):
                    break
            if stop_at_first and reach.free:
                return verdict
        return verdict

    def _judge(self, out: HandleReach, q: np.ndarray, checker: StateValidityChecker, handle: Handle,
               target: pin.SE3, placements: dict[str, Placement], object_id: str) -> bool:
        """Record a configuration that reached the handle; True when it is the witness sought."""
        out.reached += 1
        out.miss_m, out.miss_rad = 0.0, 0.0
        pairs = checker.collisions(q)
        if pairs:
            out.pairs[pairs[0]] += 1
            for a, b in pairs:
                if a in self._hand_names and b not in self._robot_names:
                    out.hand_pair = out.hand_pair or (a, b)
                elif b in self._hand_names and a not in self._robot_names:
                    out.hand_pair = out.hand_pair or (b, a)
            return False
        out.free_contacts += 1
        if out.q is None:
            out.q = q          # a free contact: graspable, by the benchmark's rules
        if self.approach is None or out.approach:
            return True
        # The planner also needs a pre-grasp and a lift: the search goes on for a contact that has them.
        ok = self.approach(handle, target, q, placements, object_id)
        out.approach = bool(out.approach) or ok
        if ok:
            out.q = q
        return ok

    def _fit(self, target: pin.SE3, out: HandleReach) -> np.ndarray | None:
        """A bounded least-squares fit from a random start; updates the best miss, returns the
        configuration polished by the IK when it reached the handle."""
        # Imported here: the planner imports this module, and fits only where it refuses.
        from scipy.optimize import least_squares
        robot, active = self.scene.robot, self._active
        model, data, frame = robot.model, robot.model.createData(), robot.gripper_frame_id
        template = self.scene.start_configuration()
        robot.open_fingers(template)       # as every transition holds them (a recording's start has them closed)
        weights = np.r_[np.ones(3), ROTATION_WEIGHT * np.ones(3)]

        def configuration(x):
            q = template.copy()
            q[active] = x
            return q

        def error(x):
            pin.framesForwardKinematics(model, data, configuration(x))
            return target.actInv(data.oMf[frame])

        def residual(x):
            return weights * pin.log6(error(x)).vector

        def jacobian(x):
            q = configuration(x)
            local = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL)
            return weights[:, None] * (pin.Jlog6(error(x)) @ local[:, active])

        lower, upper = robot.lower[active], robot.upper[active]
        fit = least_squares(residual, self.rng.uniform(lower, upper), jac=jacobian, bounds=(lower, upper),
                            xtol=1e-10, ftol=1e-12, max_nfev=200)
        miss = error(fit.x)
        rotation = float(np.linalg.norm(pin.log3(miss.rotation)))
        out.miss_rad = min(out.miss_rad, rotation)
        if rotation > REACHED_RAD:
            return None
        distance = float(np.linalg.norm(miss.translation))
        out.miss_m = min(out.miss_m, distance)
        if distance > REACHED_M:
            return None
        seed = configuration(fit.x)
        return self.ik.solve(target, self.rng, seed_q=seed, restarts=0)


def quick_check(scene: Scene, picks: list[str], ik: InverseKinematics, rng: np.random.Generator,
                params: FeasibilityParams) -> str | None:
    """The planner's check before it searches: why the start or goal of a picked object cannot be
    grasped whatever the planner does (`EndVerdict.message`), or None. It refuses only proofs
    (every handle out of reach, or its hand in collision); an end whose handles only met arm
    collisions is left to the search's own reachability check."""
    search = FeasibilitySearch(scene, ik, rng)
    for object_id in moved_objects(scene, picks):
        for end in ENDS:
            if end_placement(scene, object_id, end).on_robot:
                continue    # its pose moves with the base: the search's own check asks
            verdict = search.end(object_id, end, params.quick_starts, params.quick_fits, stop_at_first=True)
            if not verdict.graspable and verdict.proven:
                return verdict.message()
    return None


def planner_approach(scene: Scene, ik: InverseKinematics, rng: np.random.Generator, params: TransitionParams,
                     resolution: float) -> Callable[[Handle, pin.SE3, np.ndarray, dict[str, Placement], str], bool]:
    """`FeasibilitySearch`'s approach test with the planner's variations: a pre-grasp at any of its
    approach shares (the fallback ones included) and a lift at any of its heights, each with a free
    straight segment to the contact (`transitions.first_free`), among the same resting objects."""
    def approach(handle: Handle, contact: pin.SE3, q: np.ndarray, placements: dict[str, Placement],
                 object_id: str) -> bool:
        in_placement = scene.checker_for(placements)
        shares = params.approach_shares + params.fallback_approach_shares
        distance = handle.clearance + params.approach_margin
        if first_free(ik, backed_off(contact, distance, shares), q, in_placement, rng, None, resolution,
                      towards_contact=True) is None:
            return False
        in_grasp = scene.checker_for(placements, Grasp(object_id, handle))
        return first_free(ik, lifted(contact, params.lift_heights), q, in_grasp, rng, None, resolution,
                          towards_contact=False) is not None
    return approach


@dataclass
class PoseVerdict:
    """Every moved object's start and goal from one base pose."""

    ends: list[EndVerdict]

    @property
    def verdict(self) -> str:
        """"feasible" (every end has a free grasp), "infeasible" (some end is proven ungraspable),
        else "undecided" (some end met only arm collisions)."""
        if all(e.graspable for e in self.ends):
            return "feasible"
        if any(e.proven for e in self.ends if not e.graspable):
            return "infeasible"
        return "undecided"

    def reason(self) -> str:
        failing = [e for e in self.ends if not e.graspable]
        failing.sort(key=lambda e: not e.proven)
        return failing[0].message() if failing else ""

    def shared_handles(self, object_id: str) -> list[str]:
        """Handles free at both the start and the goal of the object (none: a regrasp is needed)."""
        free = [{h.handle for h in e.handles if h.free} for e in self.ends if e.object_id == object_id]
        return sorted(set.intersection(*free)) if free else []


def pose_feasibility(search: FeasibilitySearch, starts: int, fits: int) -> PoseVerdict:
    """The wide search over every handle of every moved object's start and goal."""
    ends = []
    for object_id in moved_objects(search.scene):
        for end in ENDS:
            if not end_placement(search.scene, object_id, end).on_robot:
                ends.append(search.end(object_id, end, starts, fits))
    return PoseVerdict(ends)
