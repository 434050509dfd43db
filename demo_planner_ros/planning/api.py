"""The one boundary between the front ends (CLI, planner node, benchmark, report) and the planners.

A front end builds a `PlanRequest` and calls `plan(request) -> PlanOutcome`. It finds the planners
in the registry (`PLANNERS`, `planner_entry`) and sets parameters through one `PlannerConfig`.

`PlannerConfig` is one frozen tree of the stages' own parameter classes: each stage reads its
section, and the defaults live in those classes, next to the measurement that chose them. Overrides
go by dotted name (`config.with_overrides({"sampling.translation_sigma": 0.1})`); the flat names
of earlier releases (`--param translation_noise=0.1`, node parameters, the `params` recorded in
docs/results/*/sweep.json) map onto them in `FLAT_NAMES`, so old commands and records stay valid.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, fields, is_dataclass, replace
from pathlib import Path
from typing import Any, Protocol

from demo_planner_ros.baselines.hpp_settings import VARIANTS as HPP_VARIANTS, HppSettings
from demo_planner_ros.cancellation import Cancelled, CancelToken, cancel_scope, phase
from demo_planner_ros.demonstration.model import Demonstration
from demo_planner_ros.demonstration.segmentation import SegmentationParams
from demo_planner_ros.planning.feasibility import FeasibilityParams
from demo_planner_ros.planning.path import ManipulationPath, ShortcutParams, Step
from demo_planner_ros.planning.placements import Departure, PlacementParams
from demo_planner_ros.planning.problem import DemonstrationProblem, build_problem, load_demonstration
from demo_planner_ros.planning.reachability import REACHABILITY_ORDERS, ReachabilityParams
from demo_planner_ros.planning.rrt import RrtParams, SearchProgress
from demo_planner_ros.planning.samplers import GuidedSamplingParams
from demo_planner_ros.planning.termination import Termination
from demo_planner_ros.planning.timing import TimedTrajectory, TimingParams
from demo_planner_ros.planning.transitions import TransitionParams
from demo_planner_ros.planning.validation import ValidationParams
from demo_planner_ros.ranges import in_range, range_text
from demo_planner_ros.scene.ik import IkParams
from demo_planner_ros.scene.scene import Scene
from demo_planner_ros.scene.task import Task, load_task, segmentation_params

# ---------------------------------------------------------------------------------------- config

@dataclass(frozen=True)
class PlannerConfig:
    """Everything tunable, by stage. The planned path is checked with `validation`, the section
    `demo-planner validate` uses, so that a path the planner calls solved passes it.

    A task file may set segmentation parameters of its own (its `segmentation:` mapping, e.g. the
    imported recordings' curated contacts). What segments a task's demonstration is, lowest first:
    the `SegmentationParams` defaults, the task file's values, the settings this configuration sets
    (named in `with_overrides`, or given a value other than the default): `segmentation_for`."""

    ik: IkParams = field(default_factory=IkParams)             # transition and reachability IK
    segmentation: SegmentationParams = field(default_factory=SegmentationParams)   # demonstration -> stages
    sampling: GuidedSamplingParams = field(default_factory=GuidedSamplingParams)   # demo_guided targets
    transitions: TransitionParams = field(default_factory=TransitionParams)
    feasibility: FeasibilityParams = field(default_factory=FeasibilityParams)   # the proof run first
    placements: PlacementParams = field(default_factory=PlacementParams)         # the robot's own placements
    reachability: ReachabilityParams = field(default_factory=ReachabilityParams)
    search: RrtParams = field(default_factory=RrtParams)
    shortcut: ShortcutParams = field(default_factory=ShortcutParams)
    timing: TimingParams = field(default_factory=TimingParams)
    validation: ValidationParams = field(default_factory=ValidationParams)
    hpp: HppSettings = field(default_factory=HppSettings)
    # Dotted names set through `with_overrides`: they win over a task file's values even when equal
    # to the default (`segmentation.refuse_resting_motion=true` on an imported recording). Not a setting.
    overridden: frozenset[str] = field(default=frozenset(), metadata={"setting": False})

    def values(self) -> dict[str, Any]:
        """Every setting by dotted name."""
        return _leaves(self)

    def get(self, name: str) -> Any:
        dotted = canonical_name(name)
        return self.values()[dotted]

    def with_overrides(self, values: Mapping[str, Any] | None) -> PlannerConfig:
        """A copy with settings replaced, by dotted or flat name. Values may be text (command line):
        they are converted to the setting's type. ValueError names an unknown setting (and the
        known ones), a value of the wrong type, or one out of its range."""
        config = self
        current = self.values()
        for name, value in (values or {}).items():
            dotted = canonical_name(name)
            converted = _convert(name, current[dotted], value)
            _check_range(name, dotted, converted, value)
            config = _replace_path(config, dotted.split("."), converted)
            config = replace(config, overridden=config.overridden | {dotted})
        return config

    def segmentation_for(self, task: Task) -> SegmentationParams:
        """The segmentation parameters of the task's demonstrations: this configuration's
        segmentation settings where it sets them, else the task file's, else the defaults."""
        defaults = SegmentationParams()
        own = {f.name: getattr(self.segmentation, f.name) for f in fields(SegmentationParams)
               if f"segmentation.{f.name}" in self.overridden
               or getattr(self.segmentation, f.name) != getattr(defaults, f.name)}
        return segmentation_params({**task.segmentation, **own})


# Flat names of earlier releases (PlannerParams fields) -> dotted names.
FLAT_NAMES: dict[str, str] = {
    "translation_noise": "sampling.translation_sigma",
    "rotation_noise": "sampling.rotation_sigma",
    "follow_probability": "search.follow_probability",
    "single_tree_state_weight": "search.single_tree_state_weight",
    "eta_sample_tree": "search.eta_sample_tree",
    "extend_step": "search.extend_step",
    "seed_ik_from_start": "search.seed_ik_from_start",
    "seed_ik_from_nodes": "search.seed_ik_from_nodes",
    "seed_noise": "search.seed_noise",
    "start_branch": "search.start_branch",
    "sample_start_branch": "search.sample_start_branch",
    "resolution": "search.resolution",
    "shortcut_attempts": "shortcut.attempts",
    "reachability_attempts": "reachability.attempts",
    "reachability_time_share": "reachability.time_share",
    "reachability_order": "reachability.order",
    "sample_period": "timing.sample_period",
    "hpp_variant": "hpp.variant",
}

# dotted name -> (lowest, highest, lowest excluded): values the stage cannot use are refused here
# instead of meaning something else later (a negative sigma, a zero step).
_PROBABILITY = (0.0, 1.0, False)
_NON_NEGATIVE = (0.0, math.inf, False)
_POSITIVE = (0.0, math.inf, True)
RANGES: dict[str, tuple[float, float, bool]] = {
    **dict.fromkeys(("search.follow_probability", "search.eta_sample_tree", "search.seed_ik_from_start",
                     "search.seed_ik_from_nodes", "search.start_branch", "search.sample_start_branch",
                     "search.anchor_growth", "reachability.time_share", "sampling.transit_probability",
                     "sampling.base_grasp_probability", "sampling.base_transit_probability",
                     "sampling.base_transition_probability"), _PROBABILITY),
    **dict.fromkeys(("sampling.translation_sigma", "search.single_tree_state_weight", "search.seed_noise",
                     "shortcut.attempts", "sampling.transit_translation_sigma", "sampling.base_translation_sigma"),
                    _NON_NEGATIVE),
    **dict.fromkeys(("search.extend_step", "search.resolution", "timing.sample_period"), _POSITIVE),
    **dict.fromkeys(("ik.stall_window", "sampling.ik_stall_window", "ik.memo_size"), (0, math.inf, False)),
    "ik.stall_ratio": (0.0, 1.0, True),
    **dict.fromkeys(("sampling.rotation_sigma", "sampling.retry_rotation_sigma", "sampling.transit_rotation_sigma",
                     "sampling.base_rotation_sigma"),
                    (0.0, math.pi, False)),
    "reachability.attempts": (1, math.inf, False),
    "feasibility.quick_starts": (1, math.inf, False),
    "feasibility.quick_fits": (0, math.inf, False),
    **dict.fromkeys(("placements.candidates", "placements.starts", "placements.pool"), (1, math.inf, False)),
    "placements.radius": _POSITIVE,
}
CHOICES: dict[str, tuple[str, ...]] = {
    "reachability.order": REACHABILITY_ORDERS,
    "hpp.variant": HPP_VARIANTS,
}


def canonical_name(name: str) -> str:
    """The dotted name of a setting given by dotted or flat name (ValueError if there is none)."""
    dotted = FLAT_NAMES.get(name, name)
    if dotted not in _DEFAULT_VALUES:
        raise ValueError(f"{name!r} is not a planner parameter (known: {', '.join(_DEFAULT_VALUES)}; "
                         f"flat names: {', '.join(FLAT_NAMES)})")
    return dotted


def parse_overrides(items: Iterable[str], flag: str = "--param") -> dict[str, str]:
    """NAME=VALUE texts -> {NAME: VALUE}, every one checked against `PlannerConfig` (ValueError
    quoting `flag` and the reason otherwise)."""
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"{flag} {item!r}: expected NAME=VALUE")
        out[name.strip()] = value.strip()
    try:
        PlannerConfig().with_overrides(out)
    except ValueError as exc:
        raise ValueError(f"{flag} {exc}") from None
    return out


def _leaves(obj: Any, prefix: str = "") -> dict[str, Any]:
    out = {}
    for f in fields(obj):
        if not f.metadata.get("setting", True):
            continue
        value = getattr(obj, f.name)
        if is_dataclass(value):
            out.update(_leaves(value, f"{prefix}{f.name}."))
        else:
            out[prefix + f.name] = value
    return out


def _replace_path(obj: Any, path: list[str], value: Any) -> Any:
    head, *rest = path
    return replace(obj, **{head: _replace_path(getattr(obj, head), rest, value) if rest else value})


def _convert(name: str, default: Any, value: Any) -> Any:
    """`value` as the type of the setting's default (text is parsed)."""
    def refuse(kind: str) -> ValueError:
        return ValueError(f"{name} expects {kind}, got {value!r}")

    if isinstance(default, bool):
        if isinstance(value, str) and value.lower() in ("true", "false"):
            return value.lower() == "true"
        if not isinstance(value, bool):
            raise refuse("true or false")
        return value
    if isinstance(default, (int, float)) and isinstance(value, bool):
        raise refuse("a number")
    if isinstance(default, int):
        if isinstance(value, float) and value.is_integer():
            return int(value)
        if isinstance(value, int):
            return value
        if isinstance(value, str):
            try:
                return int(value)
            except ValueError:
                pass
        raise refuse("an integer")
    if isinstance(default, float):
        if not isinstance(value, (int, float, str)):
            raise refuse("a number")
        try:
            number = float(value)
        except ValueError:
            raise refuse("a number") from None
        if not math.isfinite(number):
            raise ValueError(f"{name} must be a finite number, got {value}")
        return number
    if isinstance(default, str):
        if not isinstance(value, str):
            raise refuse("text")
        return value
    if isinstance(default, tuple):
        if value == "" or (isinstance(value, (list, tuple)) and not value):
            return ()       # an empty list; the stage's class refuses it where it needs items
        items = value.split(",") if isinstance(value, str) else value
        if not isinstance(items, (list, tuple)):
            raise refuse("a comma list")
        kind = type(default[0]) if default else float
        return tuple(_convert(name, kind(), item) for item in items)
    raise refuse(type(default).__name__)


def _check_range(name: str, dotted: str, value: Any, given: Any) -> None:
    shown = given if isinstance(given, str) else f"{given!r}"
    if dotted in CHOICES and value not in CHOICES[dotted]:
        raise ValueError(f"{name} must be one of {', '.join(CHOICES[dotted])}, got {shown}")
    if dotted in RANGES:
        lo, hi, open_lo = RANGES[dotted]
        if not in_range(value, lo, hi, open_lo):   # finite already (_convert)
            raise ValueError(f"{name} must be a finite number {range_text(lo, hi, open_lo)}, got {shown}")


_DEFAULT_VALUES = _leaves(PlannerConfig())


# ---------------------------------------------------------------------------------------- request / outcome

@dataclass(frozen=True)
class PlanRequest:
    """One planning query: what to do (task, robot at a base pose, demonstration), with which planner
    and configuration, and when to stop (time and iteration limits, a cancel token)."""

    task: str | Path | Task
    robot: str | None = None                 # None: the task's default robot
    robot_pose_id: int = 0
    demonstration: str | Path | Demonstration | None = None   # None: the task's bag, if any
    planner: str = "demo_guided"
    seed: int = 0
    max_planning_time: float = 60.0          # s; 0 = no limit
    max_iterations: int = 0                  # 0 = no limit
    config: PlannerConfig = field(default_factory=PlannerConfig)
    progress: Callable[[SearchProgress], None] | None = None
    cancel: CancelToken | None = None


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
    steps: list[Step] = field(default_factory=list)        # over the path's waypoints
    profile: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    # Placements of the planner's own, where the demonstration's could not be done (placements.adapt).
    departures: list[Departure] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        """JSON-ready fields (no path)."""
        return {"success": self.success, "message": self.message, "planner": self.planner,
                "iterations": self.iterations, "planning_time": round(self.planning_time, 4),
                "path_length": round(self.path_length, 4),
                "path_length_before_shortcut": round(self.path_length_before_shortcut, 4),
                "num_grasps": self.num_grasps, "num_trees": self.num_trees,
                "trajectory_duration": round(self.trajectory.duration, 3) if self.trajectory else 0.0,
                # The trajectory's point indices, as the text output and PlanResult give them; the
                # saved path's own (denser) waypoint indices under path_steps.
                "steps": [s.to_json() for s in self.trajectory.steps] if self.trajectory else [],
                "path_steps": [s.to_json() for s in self.steps],
                "profile": {k: round(v, 4) for k, v in self.profile.items()}, "warnings": self.warnings,
                "departures": [d.to_json() for d in self.departures]}


# ---------------------------------------------------------------------------------------- registry

class Solver(Protocol):
    def __call__(self, problem: DemonstrationProblem, planner: PlannerEntry, request: PlanRequest,
                 termination: Termination) -> PlanOutcome:
        ...


@dataclass(frozen=True)
class PlannerEntry:
    """A planner and its traits. Its module is imported when it first plans: the HPP adapter is
    optional, and the planners' modules import this one."""

    name: str
    description: str
    module: str
    function: str = "solve"
    needs_demonstration: bool = False   # refuses a task with no demonstration to segment
    guided_sampling: bool = False       # grasp-state targets near the demonstrated in-hand poses
    # Sees only the task's start and goal (a reference for the report, which re-creates no path of it).
    baseline: bool = False

    def available(self) -> bool:
        return importlib.util.find_spec(self.module) is not None

    def solver(self) -> Solver:
        return getattr(importlib.import_module(self.module), self.function)


_REGISTRY: dict[str, PlannerEntry] = {}


def register(entry: PlannerEntry) -> None:
    if entry.name in _REGISTRY:
        raise ValueError(f"planner {entry.name!r} is already registered")
    _REGISTRY[entry.name] = entry


def planner_entry(name: str) -> PlannerEntry:
    entry = _REGISTRY.get(name)
    if entry is None:
        raise ValueError(f"unknown planner {name!r} (planners: {', '.join(_REGISTRY)})")
    return entry


register(PlannerEntry("demo_guided", "whole demonstration: guided targets in grasp states",
                      "demo_planner_ros.planning.planner", needs_demonstration=True, guided_sampling=True))
register(PlannerEntry("keypoint", "only the demonstration's key poses: uniform targets",
                      "demo_planner_ros.planning.planner"))
register(PlannerEntry("hpp", "HPP's manipulation planner on start and goal (baselines.hpp)",
                      "demo_planner_ros.baselines.hpp", baseline=True))
PLANNERS: tuple[str, ...] = tuple(_REGISTRY)


# ---------------------------------------------------------------------------------------- entry point

def plan(request: PlanRequest) -> PlanOutcome:
    """Plan a robot path that does what the demonstration shows. Never raises for planning
    failures: they come back as `success=False` with the reason (bad task/robot/demonstration/
    planner raise ValueError subclasses before anything is planned: callers report them as errors)."""
    termination = Termination(max_time=request.max_planning_time, max_iterations=request.max_iterations,
                              cancel=request.cancel)
    entry = planner_entry(request.planner)
    task = request.task if isinstance(request.task, Task) else load_task(request.task)
    scene = Scene(task, request.robot, request.robot_pose_id)
    with cancel_scope(request.cancel):
        try:
            phase("reading the demonstration")
            demonstration = load_demonstration(request.demonstration, scene)
            phase("segmentation")
            problem = build_problem(scene, demonstration, request.config.segmentation_for(task))
            if entry.needs_demonstration and problem.segmentation is None:
                raise ValueError(f"planner {entry.name} needs a demonstration; task {task.name} has no bag "
                                 "and none was given")
            return entry.solver()(problem, entry, request, termination)
        except Cancelled as exc:    # a phase outside the search saw the cancel
            return PlanOutcome(False, "cancelled", entry.name, planning_time=termination.elapsed(),
                               warnings=[str(exc)])
