"""HPP's manipulation planner on an exported scene; runs in its own process (`python -m ...`).

    python -m demo_planner_ros.baselines.hpp_worker SPEC.json OUT_DIR

The parent (`baselines.hpp`) starts it with LD_LIBRARY_PATH naming `cmeel.prefix/lib` (the pyhpp
libraries have no RPATH) and ROS_PACKAGE_PATH naming `cmeel.prefix/share` (mesh URIs), and kills it
on timeout or cancel. It imports nothing of this package beyond the standard library, numpy and
pinocchio, so a crash here cannot take the caller down.

Output in OUT_DIR: `result.json` (status, message, timings, roadmap size, configuration layout,
one entry per sampled elementary path: transition and the state that contains it) and
`path.npz` (`q`: HPP configurations, `segment`: index of the elementary path of each sample).
With the `hpp_shortcut` variant the raw path is written first, then replaced by the shortened
one, so a kill during the optimizer still leaves a usable answer.

Set-up choices (each one found necessary on shelf_1 with the Panda):
- collision and joint-bound configuration validation, `Discretized` path validation (step from
  the parent's settings) and a progressive path projector (without it HPP accepted a lay-down path
  whose projection jumps between IK branches);
- placement and pre-placement constraints with a 1 mm normal margin (HPP's 0.1 mm default lets a
  projected object touch its support);
- both Panda finger joints locked open across the graph;
- approach and retreat along the handle's x axis: the pregrasp <-> grasp edges get a 5-D
  constraint (gripper on the handle's approach line, orientation fixed). Without it HPP's straight
  joint-space interpolation between pregrasp and grasp swings the fingers 1-2 cm sideways, which
  with 4 mm between finger and cracker box never passes (shelf_1: no solve in 30 s; with it 2 s);
- lift and lay-down (grasp <-> pre-placement edges) keep the object's world x, y and orientation:
  a vertical move off the support (all supports here are horizontal; HPP's "preplace guide"
  would keep only x, y, yaw, letting the object tilt into the support);
- the C library's rand() is seeded with seed + 1 (glibc treats 0 as 1): HPP's configuration
  shooters draw from it (through Eigen), so a seed gives a repeatable run.
"""

from __future__ import annotations

import ctypes
import json
import sys
import time
import traceback
from pathlib import Path

import numpy as np


class _Done(Exception):
    """A planned end of the run with a failure message (not a crash)."""


def _write(out: Path, result: dict, q: np.ndarray | None = None, segment: np.ndarray | None = None) -> None:
    """Write result.json (and path.npz) atomically: the parent may read while we are killed."""
    if q is not None:
        tmp = out / "path.tmp.npz"
        np.savez(tmp, q=q, segment=segment)
        tmp.replace(out / "path.npz")
    tmp = out / "result.tmp.json"
    tmp.write_text(json.dumps(result))
    tmp.replace(out / "result.json")


def _se3(v):
    import pinocchio as pin

    return pin.XYZQUATToSE3(np.asarray(v, dtype=float))


class HppSession:
    """Device, problem and constraint graph of one exported scene."""

    def __init__(self, spec: dict, directory: Path = Path(".")):
        import pinocchio as pin
        from pyhpp.constraints import (
            ComparisonType,
            ComparisonTypes,
            Implicit,
            LockedJoint,
            RelativeTransformation,
            Transformation,
        )
        from pyhpp.core import Discretized, ProgressiveProjector, Straight
        from pyhpp.manipulation import Device, Graph, Problem, urdf
        from pyhpp.manipulation.constraint_graph_factory import ConstraintGraphFactory

        self.spec = spec
        solver = spec["solver"]

        def file(name: str) -> str:
            return str(directory / name)   # absolute names stay as they are

        robot = spec["robot"]
        dev = Device(spec.get("task", "scene"))
        urdf.loadModel(dev, 0, robot["prefix"], "anchor", file(robot["urdf"]), file(robot["srdf"]),
                       _se3(robot["base_pose"]))
        for piece in spec["furniture"]:
            urdf.loadModel(dev, 0, piece["id"], "anchor", file(piece["urdf"]), file(piece["srdf"]), pin.SE3.Identity())
        for obj in spec["objects"]:
            urdf.loadModel(dev, 0, obj["id"], "freeflyer", file(obj["urdf"]), file(obj["srdf"]), pin.SE3.Identity())
            dev.setJointBounds(f"{obj['id']}/root_joint", obj["bounds"])
        self.device = dev
        model = dev.model()
        self.model = model
        self.removed_pairs = self._remove_robot_ignored_pairs()

        # Configuration layout, checked by name.
        self.robot_ranks = []
        for name in robot["joint_names"]:
            jid = model.getJointId(f"{robot['prefix']}/{name}")
            if jid >= model.njoints or model.joints[jid].nq != 1:
                raise _Done(f"HPP model has no 1-dof joint {robot['prefix']}/{name}")
            self.robot_ranks.append(int(model.joints[jid].idx_q))
        self.object_ranks = []
        for obj in spec["objects"]:
            jid = model.getJointId(f"{obj['id']}/root_joint")
            if jid >= model.njoints or model.joints[jid].nq != 7:
                raise _Done(f"HPP model has no free-flyer joint {obj['id']}/root_joint")
            self.object_ranks.append(int(model.joints[jid].idx_q))

        problem = Problem(dev)
        problem.addConfigValidation("CollisionValidation")
        problem.addConfigValidation("JointBoundValidation")
        problem.steeringMethod(Straight(problem))
        problem.pathValidation(Discretized(dev, float(solver["validation_step"])))
        if solver.get("projector_step", 0.0) > 0.0:
            problem.pathProjector(ProgressiveProjector(problem.distance(), problem.steeringMethod(),
                                                       float(solver["projector_step"])))
        self.problem = problem

        graph = Graph("graph", dev, problem)
        graph.maxIterations(40)
        graph.errorThreshold(1e-4)
        env = [c for piece in spec["furniture"] for c in piece["contacts"]] + list(robot.get("contacts", []))
        margin = float(solver["placement_margin"])
        constraints = {}
        for obj in spec["objects"]:
            name = f"place_{obj['id']}"
            placement, complement, both = graph.createPlacementConstraint(name, obj["contacts"], env, margin)
            constraints[name] = placement
            constraints[name + "/complement"] = complement
            if both is not None:
                constraints[name + "/hold"] = both
            constraints[f"pre{name}"] = graph.createPrePlacementConstraint(
                f"pre{name}", obj["contacts"], env, float(solver["preplace_distance"]), margin)
        factory = ConstraintGraphFactory(graph, constraints)
        factory.setGrippers([robot["gripper"]])
        factory.setObjects([o["id"] for o in spec["objects"]], [o["handles"] for o in spec["objects"]],
                           [o["contacts"] for o in spec["objects"]])
        factory.environmentContacts(env)
        factory.generate()

        locks = [LockedJoint(dev, f"{robot['prefix']}/{j}", np.array([float(robot["finger_open"])]))
                 for j in robot["finger_joints"]]
        graph.addNumericalConstraintsToGraph(locks)

        def zero(n):
            cts = ComparisonTypes()
            cts[:] = tuple([ComparisonType.EqualToZero] * n)
            return cts

        def equal(n):
            cts = ComparisonTypes()
            cts[:] = tuple([ComparisonType.Equality] * n)
            return cts

        names = list(graph.getTransitionNames())
        hand = model.frames[model.getFrameId(robot["gripper_frame"])]
        joint_M_gripper = hand.placement * _se3(robot["gripper_placement"])
        for obj in spec["objects"]:
            jo = model.getJointId(f"{obj['id']}/root_joint")
            for handle in obj["handles"]:
                # Edge names of the factory: "<gripper> > <handle> | <from>_12" and "... < ... _21"
                # join pregrasp and grasp; "_23" / "_32" join grasp and pre-placement.
                approach = [n for n in names if f" {handle} |" in n and n[-3:] in ("_12", "_21")]
                lift = [n for n in names if f" {handle} |" in n and n[-3:] in ("_23", "_32")]
                if solver.get("straight_approach", True) and approach:
                    f = RelativeTransformation(f"approach {handle}", dev, hand.parentJoint, jo, joint_M_gripper,
                                               _se3(obj["handle_placements"][handle]),
                                               [False, True, True, True, True, True])
                    c = Implicit(f, zero(5), [True] * 5)
                    for n in approach:
                        graph.addNumericalConstraintsToTransition(graph.getTransition(n), [c])
                if solver.get("straight_lift", True) and lift:
                    f = Transformation(f"lift {handle}", dev, jo, pin.SE3.Identity(), pin.SE3.Identity(),
                                       [True, True, False, True, True, True])
                    c = Implicit(f, equal(5), [True] * 5)
                    for n in lift:
                        graph.addNumericalConstraintsToTransition(graph.getTransition(n), [c])
        graph.initialize()
        problem.constraintGraph(graph)
        self.graph = graph

    def _remove_robot_ignored_pairs(self) -> int:
        """Robot vs the tunnel's blocking walls: only carried objects collide with those."""
        import pinocchio as pin

        ignored = {name for piece in self.spec["furniture"] for name in piece["robot_ignored_links"]}
        if not ignored:
            return 0
        prefix = self.spec["robot"]["prefix"] + "/"
        gm = self.device.geomModel()
        frame_of = [self.model.frames[g.parentFrame].name for g in gm.geometryObjects]
        drop = []
        for pair in gm.collisionPairs:
            a, b = frame_of[pair.first], frame_of[pair.second]
            if (a in ignored and b.startswith(prefix)) or (b in ignored and a.startswith(prefix)):
                drop.append(pin.CollisionPair(pair.first, pair.second))
        for pair in drop:
            gm.removeCollisionPair(pair)
        return len(drop)

    def configuration(self, objects: list[list[float]]) -> np.ndarray:
        q = np.zeros(self.model.nq)
        q[self.robot_ranks] = np.asarray(self.spec["q_start"], dtype=float)
        for rank, pose in zip(self.object_ranks, objects):
            q[rank:rank + 7] = pose
        return q

    def project_free(self, q: np.ndarray, what: str) -> np.ndarray:
        free = self.graph.getState("free")
        ok, qp, err = self.graph.applyStateConstraints(free, q)
        if not ok:
            raise _Done(f"the {what} configuration cannot be projected on HPP's free state (error {err:.2e})")
        valid, report = self.problem.isConfigValid(qp)
        if not valid:
            raise _Done(f"the {what} configuration is invalid in HPP: {str(report).strip()}")
        return qp


def sample_path(path, graph, robot_ranks: list[int], step: float, max_samples: int = 4096):
    """Flatten an HPP path and sample every elementary path so that no robot joint moves more than
    `step` between consecutive samples. Returns (q array, segment index per sample, segments)."""
    import pyhpp.core.path as core_path
    from pyhpp.manipulation import Graph

    flat = core_path.Vector(path.outputSize(), path.outputDerivativeSize())
    path.flatten(flat)
    configs, seg_index, segments = [], [], []
    offset = 0.0
    for i in range(flat.numberPaths()):
        sub = flat.pathAtRank(i)
        tr = sub.timeRange()
        t0, t1 = float(tr.first), float(tr.second)
        length = t1 - t0
        transition = Graph.transitionAtParam(flat, offset + 0.5 * length)
        offset += length
        q0, _ = sub.eval(t0)
        q1, _ = sub.eval(t1)
        n = max(1, int(np.ceil(np.max(np.abs(np.asarray(q1)[robot_ranks] - np.asarray(q0)[robot_ranks])) / step)))
        while True:
            qs, ok = [], True
            for t in np.linspace(t0, t1, n + 1):
                q, success = sub.eval(float(t))
                ok = ok and bool(success)
                qs.append(np.array(q, dtype=float))
            qs = np.array(qs)
            jump = float(np.max(np.abs(np.diff(qs[:, robot_ranks], axis=0)))) if n else 0.0
            if jump <= step or n >= max_samples:
                break
            n *= 2
        segments.append({"transition": transition.name(), "state": graph.getContainingNode(transition),
                         "projected": ok, "max_step": jump, "length": length})
        configs.append(qs)
        seg_index += [i] * len(qs)
    return np.concatenate(configs), np.array(seg_index, dtype=int), segments


def run(spec_path: Path, out: Path) -> None:
    started = time.perf_counter()
    result: dict = {"status": "error", "message": "", "setup_time": 0.0, "solve_time": 0.0,
                    "optimize_time": 0.0, "roadmap_nodes": 0, "connected_components": 0}
    try:
        spec = json.loads(spec_path.read_text())
        solver = spec["solver"]
        # glibc treats srand(0) as srand(1): shift so that seeds 0 and 1 differ.
        ctypes.CDLL(None).srand((int(solver["seed"]) + 1) & 0xFFFFFFFF)
        from pyhpp.manipulation import ManipulationPlanner

        session = HppSession(spec, spec_path.resolve().parent)
        q_init = session.project_free(session.configuration(spec["start_objects"]), "start")
        q_goal = session.project_free(session.configuration(spec["goal_objects"]), "goal")
        session.problem.initConfig(q_init)
        session.problem.addGoalConfig(q_goal)
        planner = ManipulationPlanner(session.problem)
        planner.maxIterations(int(solver["max_iterations"]) or 10**9)
        deadline = solver.get("deadline_unix")
        result.update(setup_time=time.perf_counter() - started, removed_pairs=session.removed_pairs,
                      robot_ranks=session.robot_ranks, object_ranks=session.object_ranks,
                      num_states=len(session.graph.getStateNames()))
        budget = 1e7 if deadline is None else deadline - time.time() - float(solver["reserve"])
        if budget <= 0.0:
            raise _Done("no time left for HPP after its set-up")
        planner.timeOut(budget)
        solve_start = time.perf_counter()
        try:
            path = planner.solve()
            solved_message = None
        except RuntimeError as exc:   # HPP's time out / iteration limit
            path, solved_message = None, str(exc).strip()
        result["solve_time"] = time.perf_counter() - solve_start
        roadmap = planner.roadmap()
        result["roadmap_nodes"] = len(roadmap.nodes())
        result["connected_components"] = int(roadmap.numberConnectedComponents())
        if path is None:
            result.update(status="failed", message=f"HPP: {solved_message}")
            _write(out, result)
            return
        q, segment, segments = sample_path(path, session.graph, session.robot_ranks, float(solver["sample_step"]))
        result.update(status="solved", message="solved", segments=segments, hpp_length=float(path.length()),
                      optimized=False)
        _write(out, result, q, segment)
        if solver["variant"] == "hpp_shortcut":
            from pyhpp.manipulation import RandomShortcut

            opt_start = time.perf_counter()
            try:
                short = RandomShortcut(session.problem).optimize(path)
            except RuntimeError as exc:
                result["optimize_error"] = str(exc).strip()
                short = None
            result["optimize_time"] = time.perf_counter() - opt_start
            if short is not None:
                q, segment, segments = sample_path(short, session.graph, session.robot_ranks,
                                                   float(solver["sample_step"]))
                result.update(segments=segments, hpp_length=float(short.length()), optimized=True)
                _write(out, result, q, segment)
            else:
                _write(out, result)
    except _Done as exc:
        result.update(status="failed", message=str(exc))
        _write(out, result)
    except Exception as exc:  # noqa: BLE001 - reported to the parent, which never raises
        result.update(status="error", message=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc())
        _write(out, result)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m demo_planner_ros.baselines.hpp_worker SPEC.json OUT_DIR", file=sys.stderr)
        return 2
    out = Path(args[1])
    out.mkdir(parents=True, exist_ok=True)
    run(Path(args[0]), out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
