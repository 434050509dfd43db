"""The HPP baseline (`planner: hpp`): HPP's manipulation planner on the task's start and goal only.

HPP sees no demonstration: the objects at the first and last placement stage and the robot's start
configuration (start = goal for the robot). The scene is exported to URDF/SRDF (`hpp_export`), HPP
runs in a subprocess (`hpp_worker`, so a crash or a hang never reaches the caller and a time limit
or cancel can always stop it), and its path comes back sampled finely enough for our format. The
answer counts as solved only if our own `validate_path` accepts it, as for every planner.

Reading HPP's path: every elementary path belongs to one transition of HPP's graph; the state
that contains the transition says whether the object is held ("<gripper> grasps <object>/<handle>")
or resting ("free"). Consecutive elementary paths in different states meet at one configuration,
which becomes two waypoints with equal q (our grasp / release events).

The trajectory is our `time_parameterize` on the path with collinear samples dropped (HPP's
unconstrained elementary paths are straight in joint space; curved ones keep every sample).

Variants: `hpp` (raw path) and `hpp_shortcut` (HPP's RandomShortcut after solving). The planner
name stays "hpp"; the message says which variant ran. PlanOutcome.iterations = HPP roadmap nodes,
num_trees = roadmap connected components.

Determinism: the worker seeds the C library's rand() (which HPP's samplers draw from) with the
request's seed; the same seed on the same machine repeats a run (solve times vary, the path does
not), different seeds differ.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

import numpy as np

from demo_planner_ros.baselines.hpp_export import export_scene
from demo_planner_ros.baselines.hpp_settings import VARIANTS, HppSettings
from demo_planner_ros.geometry import pose_to_dict, se3_from_xyzquat, xyzquat_from_se3
from demo_planner_ros.planning.api import PlannerConfig, PlannerEntry, PlanOutcome, PlanRequest
from demo_planner_ros.planning.graph import State, StateLabel
from demo_planner_ros.planning.path import (
    ManipulationPath,
    PathPoint,
    Step,
    Waypoint,
    append_step,
    path_length,
)
from demo_planner_ros.planning.problem import DemonstrationProblem
from demo_planner_ros.planning.termination import Termination
from demo_planner_ros.planning.timing import TimedTrajectory, TimingParams, time_parameterize
from demo_planner_ros.planning.validation import validate_path
from demo_planner_ros.scene.joint_space import interpolate
from demo_planner_ros.scene.scene import Grasp, Scene

KILL_MARGIN = 1.0          # s after the time limit before the worker is killed
POLL_PERIOD = 0.05         # s between checks of the worker, the clock and the cancel token
RESERVE = 0.3              # s the worker keeps after HPP's time out to sample and write the path
MAX_PROBLEMS = 5           # validation problems quoted in a failure message
EVENT_TOLERANCE = 1e-6     # rad: HPP's consecutive elementary paths share their end (about 1e-12 here)


def hpp_prefix() -> Path | None:
    """`<site-packages>/cmeel.prefix` holding libhpp-manipulation, or None if HPP is not installed."""
    for entry in sys.path:
        prefix = Path(entry or ".") / "cmeel.prefix"
        if (prefix / "lib" / "libhpp-manipulation.so").exists():
            return prefix
    return None


def _worker_env(prefix: Path) -> dict[str, str]:
    env = dict(os.environ)
    lib = str(prefix / "lib")
    env["LD_LIBRARY_PATH"] = lib + (os.pathsep + env["LD_LIBRARY_PATH"] if env.get("LD_LIBRARY_PATH") else "")
    share = str(prefix / "share")
    env["ROS_PACKAGE_PATH"] = share + (os.pathsep + env["ROS_PACKAGE_PATH"] if env.get("ROS_PACKAGE_PATH") else "")
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _tail(path: Path, lines: int = 5) -> str:
    try:
        text = path.read_text(errors="replace").strip().splitlines()
    except OSError:
        return ""
    return " | ".join(text[-lines:])


def held_in_hpp_state(hpp_state: str) -> tuple[str, str] | None:
    """(object id, handle name) held in a state named by HPP's graph factory, "<gripper> grasps
    <object>/<handle>"; None for "free" and states of several grasps. The one reader of HPP's names."""
    if " grasps " not in hpp_state:
        return None
    held = hpp_state.split(" grasps ", 1)[1].strip()
    if " : " in held or "/" not in held:
        return None
    object_id, handle = held.split("/", 1)
    return object_id, handle


def to_manipulation_path(problem: DemonstrationProblem, result: dict, q_hpp: np.ndarray,
                         segment: np.ndarray, max_waypoint_step: float) -> tuple[ManipulationPath, int]:
    """Our path format from HPP samples; returns (path, number of grasps). `max_waypoint_step`: the
    validation's, the spacing of the finger motions added at both ends."""
    scene = problem.scene
    robot_ranks = np.asarray(result["robot_ranks"], dtype=int)
    object_ranks = list(result["object_ranks"])
    segments = result["segments"]
    model = scene.robot.model
    joint_names = [model.names[j] for j in range(1, model.njoints)]
    out = ManipulationPath(task=scene.task.name, robot=scene.robot.spec.name, robot_pose_id=scene.robot_pose_id,
                           robot_base_pose=pose_to_dict(scene.robot.base_pose), joint_names=joint_names,
                           object_ids=list(scene.object_ids))
    grasps = releases = 0
    label = StateLabel(0)
    steps: list[Step] = []
    emit = partial(append_step, steps)

    def add(q: np.ndarray) -> None:
        objects = [xyzquat_from_se3(se3_from_xyzquat(q[rank:rank + 7])) for rank in object_ranks]
        out.waypoints.append(PathPoint(q[robot_ranks], objects, label))

    approach_edges = {i for i, s in enumerate(segments) if s["transition"][-3:] in ("_12", "_21")}
    for i, seg in enumerate(segments):
        samples = q_hpp[segment == i]
        if len(samples) == 0:
            continue
        grasp = held_in_hpp_state(seg["state"])
        if grasp is not None and grasp[0] not in scene.object_ids:
            grasp = None
        if out.waypoints and grasp != ((label.object_id, label.handle) if label.is_grasp else None):
            # Event at the shared configuration: the last waypoint again, in the new state.
            first = len(out.waypoints) - 1
            last_q = out.waypoints[-1].q
            if grasp is not None:
                label = StateLabel(grasps, *grasp)
                grasps += 1
                emit("grasp", label.object_id, label.handle, first, first + 1)
            else:
                emit("release", label.object_id, label.handle, first, first + 1)
                releases += 1
                label = StateLabel(releases)
            q_event = samples[0].copy()
            if np.max(np.abs(q_event[robot_ranks] - last_q)) <= EVENT_TOLERANCE:
                q_event[robot_ranks] = last_q   # exactly equal, as validation wants at an event
            add(q_event)                        # else validation reports the jump
            samples = samples[1:]
        elif out.waypoints:
            samples = samples[1:]         # shared end point of two paths in the same state
        elif grasp is not None:
            label = StateLabel(grasps, *grasp)
            grasps += 1
        start = len(out.waypoints) - 1
        for q in samples:
            add(q)
        end = len(out.waypoints) - 1
        if end > max(start, 0):
            if label.is_grasp:
                action, oid, hname = "transfer", label.object_id, label.handle
            elif i in approach_edges:
                nxt = next((s for s in segments[i + 1:] if held_in_hpp_state(s["state"]) is not None
                            or s["transition"][-3:] not in ("_12", "_21")), None)
                action = ("approach" if nxt is not None and held_in_hpp_state(nxt["state"]) is not None
                          else "retreat")
                oid, hname = "", ""
            else:
                action, oid, hname = "transit", "", ""
            emit(action, oid, hname, max(start, 0), end)
    out.steps = steps
    _start_and_end_at_task_start(scene, out, max_waypoint_step)
    return out, grasps


def _start_and_end_at_task_start(scene, path: ManipulationPath, max_waypoint_step: float) -> None:
    """HPP keeps the fingers locked open over its whole graph, but the task starts (and ends) at its
    start q, where the benchmark's recordings have the fingers closed: add the finger motion from
    that q to HPP's first one and back from HPP's last one, as transit steps. Only finger joints are
    moved; any other difference is left for validation to report. The added segments are checked
    by `validate_path` like the rest."""
    q_start = scene.start_configuration()
    fingers = np.zeros(len(q_start), dtype=bool)
    fingers[list(scene.robot.finger_q_indices)] = True

    def finger_motion_only(q: np.ndarray) -> bool:
        return (np.max(np.abs(q - q_start)) > 0.0 and
                np.max(np.abs((q - q_start)[~fingers]), initial=0.0) <= EVENT_TOLERANCE)

    if not path.waypoints:
        return
    first_q = path.waypoints[0].q
    if finger_motion_only(first_q):
        # q_start .. HPP's first q, at most the validation's waypoint step apart (one step for 0.04 m).
        added = [replace(path.waypoints[0], q=q) for q in interpolate(q_start, first_q, max_waypoint_step)[:-1]]
        path.waypoints[:0] = added
        path.steps = [replace(st, first=st.first + len(added), last=st.last + len(added)) for st in path.steps]
        if path.steps and path.steps[0].action == "transit":
            path.steps[0] = replace(path.steps[0], first=0)
        else:
            path.steps.insert(0, Step("transit", "", "", 0, len(added)))
    last_q = path.waypoints[-1].q
    if finger_motion_only(last_q):
        begin = len(path.waypoints) - 1
        path.waypoints += [replace(path.waypoints[-1], q=q) for q in
                           interpolate(last_q, q_start, max_waypoint_step, include_start=False)]
        end = len(path.waypoints) - 1
        if path.steps and path.steps[-1].action == "transit":
            path.steps[-1] = replace(path.steps[-1], last=end)
        else:
            path.steps.append(Step("transit", "", "", begin, end))


def _keep_indices(q: np.ndarray, fixed: set[int], tolerance: float = 1e-7) -> list[int]:
    """Waypoints to keep so that dropping the others changes no straight joint-space segment:
    interior points on the line between kept neighbours go (HPP's unconstrained elementary paths
    are straight in joint space), curved runs (approach, lift) keep every sample; `fixed` stay."""
    keep = [0]
    a, n = 0, len(q)
    for j in range(1, n - 1):
        if j in fixed:
            keep.append(j)
            a = j
            continue
        b = j + 1
        d = q[b] - q[a]
        s = np.clip(((q[a + 1:b] - q[a]) @ d) / max(float(d @ d), 1e-300), 0.0, 1.0)
        off = np.abs(q[a] + s[:, None] * d[None, :] - q[a + 1:b]).max()
        if off > tolerance:
            keep.append(j)
            a = j
    keep.append(n - 1)
    return keep


@dataclass(frozen=True)
class HppPathStates:
    """The states of a converted HPP path, in order of first visit (`timing.PathStates`): HPP's
    path is in none of our constraint graphs, it may pick objects in any order."""

    scene: Scene
    states: Sequence[State]


def hpp_trajectory(problem: DemonstrationProblem, path: ManipulationPath,
                   params: TimingParams) -> TimedTrajectory:
    """Timed trajectory of a converted HPP path (rest-to-rest on each straight piece, fingers closing
    onto the object at grasps, as for our planner)."""
    scene = problem.scene
    labels: dict[StateLabel, int] = {}
    states: list[State] = []
    for w in path.waypoints:
        label = w.state
        if label not in labels:
            grasp = None
            if label.is_grasp:
                grasp = Grasp(label.object_id, scene.object_types[label.object_id].handle(label.handle))
            labels[label] = len(states)
            states.append(State(len(states), label.step, grasp))
    q = path.configurations()
    fixed = {k for st in path.steps for k in (st.first, st.last)}
    fixed |= {k for k in range(1, len(q)) if path.waypoints[k].state != path.waypoints[k - 1].state}
    fixed |= {k - 1 for k in fixed if k > 0 and path.waypoints[k].state != path.waypoints[k - 1].state}
    keep = _keep_indices(q, fixed)
    index = {k: i for i, k in enumerate(keep)}
    waypoints = [Waypoint(q[k], labels[path.waypoints[k].state]) for k in keep]
    steps = [replace(st, first=index[st.first], last=index[st.last]) for st in path.steps]
    return time_parameterize(HppPathStates(scene, states), waypoints, steps, params)


def _fail(message: str, **fields) -> PlanOutcome:
    return PlanOutcome(False, message, "hpp", **fields)


def solve(problem: DemonstrationProblem, planner: PlannerEntry, request: PlanRequest,
          termination: Termination) -> PlanOutcome:
    """The registry's entry point (`api.Solver`)."""
    return plan_with_hpp(problem, request.seed, termination, request.config)


def plan_with_hpp(problem: DemonstrationProblem, seed: int, termination: Termination,
                  config: PlannerConfig | None = None, variant: str | None = None,
                  settings: HppSettings | None = None, keep_files: str | Path | None = None) -> PlanOutcome:
    """Solve the task's start -> goal with HPP in a subprocess; never raises for planning failures.

    `config` gives the HPP settings (its `hpp` section, unless `settings` are given), the timing and
    the validation; `variant` ("hpp" or "hpp_shortcut") overrides the settings' variant;
    `keep_files` copies the exported scene and HPP's output there."""
    config = config or PlannerConfig()
    settings = settings or config.hpp
    variant = variant or settings.variant
    if variant not in VARIANTS:
        raise ValueError(f"unknown HPP variant {variant!r} (variants: {', '.join(VARIANTS)})")
    warnings = list(problem.warnings) + ["HPP sees only the start and goal, not the demonstration"]
    prefix = hpp_prefix()
    if prefix is None:
        return _fail("HPP is not installed (pip install -r requirements/hpp.txt)", warnings=warnings)
    wall_start = time.perf_counter()
    remaining = termination.max_time - termination.elapsed() if termination.max_time else None
    deadline_unix = None if remaining is None else time.time() + remaining
    kill_at = None if remaining is None else wall_start + remaining + KILL_MARGIN
    if remaining is not None and remaining <= 0:
        return _fail(f"time limit ({termination.max_time:g} s) reached before HPP started", warnings=warnings)
    if termination.cancel is not None and termination.cancel.cancelled:
        return _fail("cancelled", warnings=warnings)

    with tempfile.TemporaryDirectory(prefix="hpp_") as tmp:
        work = Path(tmp)
        exported = export_scene(problem.scene, work / "model", settings.gripper_clearance)
        exported.spec["solver"] = {
            "seed": int(seed), "variant": variant,
            "deadline_unix": deadline_unix,
            "reserve": RESERVE, "max_iterations": int(termination.max_iterations),
            "validation_step": settings.validation_step, "sample_step": settings.sample_step,
            "placement_margin": settings.placement_margin, "preplace_distance": settings.preplace_distance,
            "projector_step": settings.projector_step, "straight_approach": settings.straight_approach,
            "straight_lift": settings.straight_lift,
        }
        spec_path = exported.save()
        out_dir = work / "out"
        out_dir.mkdir()
        stop_reason = _run_worker(spec_path, out_dir, prefix, termination, kill_at)
        wall = time.perf_counter() - wall_start
        if keep_files is not None:
            shutil.copytree(work, Path(keep_files), dirs_exist_ok=True)
        result_file = out_dir / "result.json"
        result = json.loads(result_file.read_text()) if result_file.exists() else None
        outcome = PlanOutcome(False, "", "hpp", warnings=warnings)
        if result is not None:
            outcome.iterations = int(result.get("roadmap_nodes", 0))
            outcome.num_trees = int(result.get("connected_components", 0))
            outcome.planning_time = float(result.get("setup_time", 0.0) + result.get("solve_time", 0.0)
                                          + result.get("optimize_time", 0.0))
            outcome.profile = {"hpp_setup_s": float(result.get("setup_time", 0.0)),
                               "hpp_solve_s": float(result.get("solve_time", 0.0)),
                               "hpp_optimize_s": float(result.get("optimize_time", 0.0)),
                               "wall_s": wall}
        else:
            outcome.planning_time = wall
            outcome.profile = {"wall_s": wall}
        tag = f"[{variant}; iterations = HPP roadmap nodes]"
        solved = result is not None and result.get("status") == "solved" and (out_dir / "path.npz").exists()
        if not solved:
            if stop_reason is not None:
                outcome.message = f"{stop_reason} {tag}"
            elif result is None:
                outcome.message = (f"HPP worker ended without a result; stderr: "
                                   f"{_tail(out_dir / 'stderr.txt')} {tag}")
            else:
                outcome.message = f"{result.get('message', 'HPP failed')} {tag}"
            if result is not None and result.get("status") == "error":
                outcome.message = f"HPP worker error: {outcome.message}"
            return outcome
        if stop_reason is not None and variant == "hpp_shortcut" and not result.get("optimized"):
            warnings.append(f"HPP's shortcut did not finish ({stop_reason}): raw path returned")

        validate_start = time.perf_counter()
        data = np.load(out_dir / "path.npz")
        path, grasps = to_manipulation_path(problem, result, data["q"], data["segment"],
                                            config.validation.max_waypoint_step)
        report = validate_path(path, config.validation, task=problem.scene.task, max_problems=MAX_PROBLEMS)
        outcome.profile["validate_s"] = time.perf_counter() - validate_start
        outcome.path_length = path_length(path.configurations(), problem.scene.robot.space)
        outcome.path_length_before_shortcut = outcome.path_length
        outcome.num_grasps = grasps
        if not report.valid:
            outcome.message = (f"HPP returned a path that our validation refuses: "
                               f"{'; '.join(report.problems[:MAX_PROBLEMS])} {tag}")
            return outcome
        outcome.success = True
        outcome.path = path
        outcome.steps = path.steps
        try:
            outcome.trajectory = hpp_trajectory(problem, path, config.timing)
        except (RuntimeError, ValueError) as exc:
            warnings.append(f"no time parameterization of HPP's path: {exc}")
        shortcut = " after HPP's RandomShortcut" if result.get("optimized") else ""
        outcome.message = f"solved by HPP{shortcut} ({len(path.waypoints)} waypoints, {grasps} grasps) {tag}"
        return outcome


def _run_worker(spec_path: Path, out_dir: Path, prefix: Path, termination: Termination,
                kill_at: float | None) -> str | None:
    """Run the worker to its end, killing it on cancel or at `kill_at` (perf_counter time).

    Returns why it was stopped (None if it ended by itself) or, if it crashed without writing a
    result, a message with its exit code."""
    deadline = kill_at
    with open(out_dir / "stdout.txt", "wb") as stdout, open(out_dir / "stderr.txt", "wb") as stderr:
        proc = subprocess.Popen([sys.executable, "-m", "demo_planner_ros.baselines.hpp_worker", str(spec_path),
                                 str(out_dir)], stdout=stdout, stderr=stderr, stdin=subprocess.DEVNULL,
                                env=_worker_env(prefix), cwd=str(out_dir))
        try:
            while proc.poll() is None:
                if termination.cancel is not None and termination.cancel.cancelled:
                    _kill(proc)
                    return "cancelled"
                if deadline is not None and time.perf_counter() > deadline:
                    _kill(proc)
                    return (f"time limit ({termination.max_time:g} s) reached: HPP worker killed "
                            f"{KILL_MARGIN:g} s after it")
                time.sleep(POLL_PERIOD)
        except BaseException:
            _kill(proc)
            raise
    if proc.returncode != 0 and not (out_dir / "result.json").exists():
        return f"HPP worker crashed (exit code {proc.returncode}): {_tail(out_dir / 'stderr.txt')}"
    return None


def _kill(proc: subprocess.Popen) -> None:
    proc.kill()
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        pass
