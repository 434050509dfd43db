"""A benchmark sweep: expand the grid of tasks x robots x planners x poses x seeds into runs (invalid
combinations skipped with a note), run them on an executor, append the records to results.jsonl.

Order: seeds outermost, then poses, tasks, robots, planners innermost, so a sweep stopped midway has
every cell (task, robot, pose, planner) sampled with the same seeds, planners side by side.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from demo_planner_ros.benchmark.job import TEST_PLANNERS, test_hooks_enabled
from demo_planner_ros.benchmark.records import (
    RESULTS_FILE,
    VARIANT_SEPARATOR,
    ResultsWriter,
    RunSpec,
    done_keys,
    read_results,
    split_variant,
)
from demo_planner_ros.planning.api import PLANNERS, parse_overrides, planner_entry
from demo_planner_ros.scene.robots import robot_spec
from demo_planner_ros.scene.task import TaskError, load_task

SWEEP_FILE = "sweep.json"
DEFAULT_TASKS = ("shelf_1", "shelf_2", "shelf_3", "tunnel", "waiter")
DEFAULT_ROBOTS = ("panda", "ur5", "iiwa", "kmr_iiwa")
DEFAULT_PLANNERS = PLANNERS


def parse_list(text: str | Iterable[str]) -> list[str]:
    """"a,b, c" -> [a, b, c] (a list passes through)."""
    items = text.split(",") if isinstance(text, str) else list(text)
    return [s.strip() for s in items if s.strip()]


def parse_int_set(text: str | Iterable[int]) -> list[int]:
    """"0-9" / "1,3,5-7" / "4" -> sorted unique ints (a list of ints passes through)."""
    if not isinstance(text, str):
        return sorted({int(v) for v in text})
    out: set[int] = set()
    for part in parse_list(text):
        lo, sep, hi = part.partition("-")
        try:
            if sep:
                a, b = int(lo), int(hi)
                if b < a:
                    raise ValueError
                out.update(range(a, b + 1))
            else:
                out.add(int(part))
        except ValueError:
            raise ValueError(f"bad range {part!r}: expected N, N-M or a comma list of them") from None
    return sorted(out)


def _variant_items(values: str) -> list[str]:
    """"a=1,b=0.5,0.25" -> ["a=1", "b=0.5,0.25"]: a chunk without "=" continues the previous value
    (a list setting such as transitions.lift_heights)."""
    items: list[str] = []
    for chunk in values.split(","):
        if "=" in chunk or not items:
            items.append(chunk)
        else:
            items[-1] += "," + chunk
    return [item for item in items if item.strip()]


@dataclass
class SweepConfig:
    tasks: list[str] = field(default_factory=lambda: list(DEFAULT_TASKS))
    robots: list[str] = field(default_factory=lambda: list(DEFAULT_ROBOTS))
    planners: list[str] = field(default_factory=lambda: list(DEFAULT_PLANNERS))
    poses: list[int] = field(default_factory=lambda: list(range(10)))
    seeds: list[int] = field(default_factory=lambda: list(range(1, 11)))
    max_time: float = 180.0
    grace: float = 20.0
    params: dict[str, Any] = field(default_factory=dict)
    # planner -> the seeds it runs (within `seeds`); planners not named run every seed. The thesis's
    # protocol gives each planner its own number of seeds (demo_guided 10, keypoint 3, hpp 1).
    planner_seeds: dict[str, list[int]] = field(default_factory=dict)
    # name -> planner parameters of the variant; "demo_guided@name" runs demo_guided with them.
    variants: dict[str, dict[str, Any]] = field(default_factory=dict)

    @classmethod
    def parse(cls, tasks: str, robots: str, planners: str, poses: str, seeds: str, max_time: float,
              grace: float = 20.0, params: dict[str, Any] | None = None,
              planner_seeds: Iterable[str] = (), variants: Iterable[str] = ()) -> SweepConfig:
        named = {}
        for text in variants:
            name, sep, values = text.partition(":")
            if not sep or not name.strip() or VARIANT_SEPARATOR in name:
                raise ValueError(f"--variant: expected NAME:PARAM=VALUE[,PARAM=VALUE] (e.g. "
                                 f"linked:seed_noise=0.1), got {text!r}")
            named[name.strip()] = parse_overrides(_variant_items(values), "--variant")
        limits = {}
        for text in planner_seeds:
            planner, sep, ids = text.partition("=")
            if not sep or not planner.strip():
                raise ValueError(f"--planner-seeds: expected PLANNER=SEEDS (e.g. keypoint=1-3), got {text!r}")
            limits[planner.strip()] = parse_int_set(ids)
        return cls(parse_list(tasks), parse_list(robots), parse_list(planners), parse_int_set(poses),
                   parse_int_set(seeds), float(max_time), float(grace), dict(params or {}), limits, named)


def _known_planners() -> tuple[str, ...]:
    return PLANNERS + (TEST_PLANNERS if test_hooks_enabled() else ())


def _needs_demonstration(planner: str) -> bool:
    """Whether a planner (or a variant of one) refuses a task without a demonstration."""
    base = split_variant(planner)[0]
    return base in PLANNERS and planner_entry(base).needs_demonstration


def _robot_note(task, robot: str, spec) -> str:
    task_mobile = [r for r in task.robots if robot_spec(r).mobile]
    if spec.mobile and not task_mobile:
        return f"task {task.name} is a fixed-base task: mobile robot {robot} skipped"
    if not spec.mobile and task_mobile and len(task_mobile) == len(task.robots):
        return f"task {task.name} needs a mobile robot: fixed-base robot {robot} skipped"
    return f"task {task.name} has no base poses for robot {robot}: skipped"


def _ranges(ids: list[int]) -> str:
    parts, start = [], None
    for i, v in enumerate(ids):
        if start is None:
            start = v
        if i + 1 == len(ids) or ids[i + 1] != v + 1:
            parts.append(f"{start}" if start == v else f"{start}-{v}")
            start = None
    return ",".join(parts)


def expand(config: SweepConfig, notes: list[str] | None = None) -> list[RunSpec]:
    """The runs of a sweep in sweep order. Combinations that cannot run are left out, each with one
    line in `notes`; unknown robot or planner names raise ValueError (typos, not combinations)."""
    notes = notes if notes is not None else []
    known = _known_planners()
    for planner in list(config.planners) + list(config.planner_seeds):
        base, variant = split_variant(planner)
        if base not in known:
            raise ValueError(f"unknown planner {base!r} (planners: {', '.join(known)})")
        if variant is not None and variant not in config.variants:
            raise ValueError(f"planner {planner!r}: no --variant named {variant!r} "
                             f"(variants: {', '.join(config.variants) or 'none'})")
    specs_by_name = {r: robot_spec(r) for r in config.robots}
    if config.max_time <= 0:
        raise ValueError(f"--max-time must be positive, got {config.max_time}")
    planners = list(config.planners)
    for planner in [p for p in planners if p in PLANNERS and not planner_entry(p).available()]:
        notes.append(f"planner {planner}: its module ({planner_entry(planner).module}) is not installed: skipped")
        planners.remove(planner)

    # (task, robot) -> (valid pose ids, planners that can run)
    cells: dict[tuple[str, str], tuple[set[int], list[str]]] = {}
    for name in config.tasks:
        try:
            task = load_task(name)
        except TaskError as exc:
            notes.append(f"task {name}: {exc}: skipped")
            continue
        task_planners = list(planners)
        if task.demonstration is None or not task.demonstration.exists():
            where = task.demonstration if task.demonstration is not None else "none set"
            for planner in [p for p in task_planners if _needs_demonstration(p)]:
                notes.append(f"task {task.name}: no demonstration bag ({where}): planner {planner} skipped")
                task_planners.remove(planner)
        if not task_planners:
            continue
        for robot in config.robots:
            spec = specs_by_name[robot]
            if spec.name not in task.robots:
                notes.append(_robot_note(task, spec.name, spec))
                continue
            n = len(task.robots[spec.name])
            if n == 0:
                notes.append(f"task {task.name}, robot {spec.name}: no stored base poses: skipped")
                continue
            valid = {p for p in config.poses if 0 <= p < n}
            invalid = sorted(set(config.poses) - valid)
            if invalid:
                notes.append(f"task {task.name}, robot {spec.name}: pose ids {_ranges(invalid)} out of range "
                             f"(the task has {n} poses, 0-{n - 1}): skipped")
            if valid:
                cells[(name, spec.name)] = (valid, task_planners)

    runs = []
    for seed in config.seeds:
        for pose in config.poses:
            for (task, robot), (valid, task_planners) in cells.items():
                if pose not in valid:
                    continue
                for planner in task_planners:
                    if planner in config.planner_seeds and seed not in config.planner_seeds[planner]:
                        continue
                    variant = split_variant(planner)[1]
                    params = {**config.params, **(config.variants[variant] if variant else {})}
                    runs.append(RunSpec(task, robot, pose, seed, planner, config.max_time, params, config.grace))
    return runs


@dataclass
class SweepResult:
    out_dir: Path
    total: int                     # runs of the sweep
    skipped_done: int              # already in results.jsonl (--resume)
    records: list[dict[str, Any]]  # the runs this call made
    interrupted: bool = False

    @property
    def results_path(self) -> Path:
        return self.out_dir / RESULTS_FILE


def run_sweep(specs: list[RunSpec], out_dir: str | Path, executor, *, resume: bool = False,
              progress: Any | None = None, on_record: Callable[[dict[str, Any]], None] | None = None,
              config: SweepConfig | None = None,
              should_stop: Callable[[], bool] | None = None) -> SweepResult:
    """Run `specs` on `executor`, appending each record to out_dir/results.jsonl as it finishes.

    Without `resume` an existing non-empty results.jsonl is an error (it would mix two sweeps);
    with it, runs already recorded are skipped. `progress` is a ProgressBar-like object with
    `update(record)` (its total is set here). Ctrl-C stops the sweep: running jobs are killed, the
    records written so far stay, and `--resume` continues."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    results = out_dir / RESULTS_FILE
    existing = read_results(results)
    if existing and not resume:
        raise ValueError(f"{results} already holds {len(existing)} runs: pass --resume to continue that "
                         "sweep, or choose another --out")
    done = done_keys(existing) if resume else set()
    todo = [s for s in specs if s.key not in done]
    if config is not None:
        meta = {"config": asdict(config), "runs": len(specs), "started": time.strftime("%Y-%m-%dT%H:%M:%S")}
        (out_dir / SWEEP_FILE).write_text(json.dumps(meta, indent=1) + "\n")
    if progress is not None:
        progress.total = len(todo)
    result = SweepResult(out_dir, len(specs), len(specs) - len(todo), [])
    stream = executor.run(todo)
    try:
        with ResultsWriter(results) as writer:
            for record in stream:
                # A stop kills the running jobs; their "crashed" records are not results.
                if should_stop is not None and should_stop():
                    result.interrupted = True
                    break
                writer.write(record)
                result.records.append(record)
                if progress is not None:
                    progress.update(record)
                if on_record is not None:
                    on_record(record)
    except KeyboardInterrupt:
        result.interrupted = True
    finally:
        stream.close()    # kills jobs still running
        if progress is not None and hasattr(progress, "finish"):
            progress.finish()
    return result


def summarize(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts per planner (for the CLI's last lines and the ROS node's summary)."""
    by_planner: dict[str, dict[str, Any]] = {}
    for r in records:
        s = by_planner.setdefault(r["planner"], {"runs": 0, "solved": 0, "planning_time_sum": 0.0})
        s["runs"] += 1
        s["solved"] += bool(r["success"])
        s["planning_time_sum"] += float(r["planning_time"])
    for s in by_planner.values():
        s["success_rate"] = round(s["solved"] / s["runs"], 4) if s["runs"] else 0.0
        s["mean_planning_time"] = round(s.pop("planning_time_sum") / s["runs"], 4) if s["runs"] else 0.0
    return {"runs": len(records), "solved": sum(bool(r["success"]) for r in records), "planners": by_planner}
