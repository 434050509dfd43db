"""One benchmark run: what is asked (`RunSpec`) and what is recorded (a flat JSON dict, one line of
results.jsonl per run).

A record has exactly the keys of `RECORD_KEYS`, plus optional extras (`status`, `wall_time`,
`num_trees`, `profile`, `params`, `max_time`, `warnings`: what the planner warned of, e.g. a
demonstration's resting object that moved, or edges the fine check made it replan..., `departures`:
the placements of the planner's own, `api.PlanOutcome.departures`). Readers must
tolerate a truncated last line: a sweep killed while writing leaves one.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

RECORD_KEYS = ("task", "robot", "robot_pose_id", "seed", "planner", "success", "planning_time",
               "iterations", "path_length", "num_grasps", "message")

# Why a run has no planner result. "ok": the planner answered (success or not).
STATUS_OK, STATUS_ERROR, STATUS_TIMEOUT, STATUS_CRASHED = "ok", "error", "timeout", "crashed"

RESULTS_FILE = "results.jsonl"
# A job process prints its record on one stdout line after this (benchmark.job -> executors.run_job).
RESULT_PREFIX = "RESULT "


@dataclass(frozen=True)
class RunSpec:
    """One planning run of a sweep; everything a job process needs."""

    task: str
    robot: str
    robot_pose_id: int
    seed: int
    planner: str
    max_time: float
    params: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)
    grace: float = 20.0       # s past max_time before the job process is killed

    @property
    def key(self) -> tuple:
        return run_key(asdict(self))

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunSpec:
        return cls(task=str(d["task"]), robot=str(d["robot"]), robot_pose_id=int(d["robot_pose_id"]),
                   seed=int(d["seed"]), planner=str(d["planner"]), max_time=float(d["max_time"]),
                   params=dict(d.get("params") or {}), grace=float(d.get("grace", 20.0)))

    def label(self) -> str:
        return f"{self.task}/{self.robot}/pose {self.robot_pose_id}/seed {self.seed}/{self.planner}"


VARIANT_SEPARATOR = "@"


def split_variant(planner: str) -> tuple[str, str | None]:
    """"demo_guided@linked" -> ("demo_guided", "linked"): a planner run with a named parameter set
    (`--variant`), side by side with the plain planner in one sweep."""
    base, sep, variant = planner.partition(VARIANT_SEPARATOR)
    return base, (variant if sep else None)


def run_key(d: dict[str, Any]) -> tuple:
    """Identity of a run for --resume: task, robot, pose, seed, planner; planner parameters join the
    key only when set (a noise sweep runs the same seed under several parameter sets)."""
    params = d.get("params") or {}
    return (str(d["task"]), str(d["robot"]), int(d["robot_pose_id"]), int(d["seed"]), str(d["planner"]),
            json.dumps(params, sort_keys=True) if params else "")


def make_record(spec: RunSpec, *, success: bool, planning_time: float, iterations: int = 0,
                path_length: float = 0.0, num_grasps: int = 0, message: str = "",
                status: str = STATUS_OK, **extras: Any) -> dict[str, Any]:
    record: dict[str, Any] = {
        "task": spec.task, "robot": spec.robot, "robot_pose_id": spec.robot_pose_id, "seed": spec.seed,
        "planner": spec.planner, "success": bool(success), "planning_time": round(float(planning_time), 4),
        "iterations": int(iterations), "path_length": round(float(path_length), 4),
        "num_grasps": int(num_grasps), "message": str(message), "status": status,
        "max_time": spec.max_time}
    if spec.params:
        record["params"] = dict(spec.params)
    record.update(extras)
    return record


def failure_record(spec: RunSpec, status: str, message: str, elapsed: float) -> dict[str, Any]:
    """A run the planner never answered (killed, crashed, bad input)."""
    return make_record(spec, success=False, planning_time=elapsed, message=message, status=status,
                       wall_time=round(elapsed, 3))


def read_results(path: str | Path) -> list[dict[str, Any]]:
    """Records of a results.jsonl; lines that are not complete JSON objects (a write cut short) are
    skipped."""
    path = Path(path)
    if path.is_dir():
        path = path / RESULTS_FILE
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line:
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(record, dict) and all(k in record for k in RECORD_KEYS):
            out.append(record)
    return out


class ResultsWriter:
    """Appends records to results.jsonl, one flushed (and fsynced) line each, so that an interrupted
    sweep loses at most the run being written."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # A line cut short by a kill would glue onto the next record: start on a fresh line.
        needs_newline = self.path.exists() and self.path.stat().st_size > 0 and \
            self.path.read_bytes()[-1:] != b"\n"
        self._file = self.path.open("a", encoding="utf-8")
        if needs_newline:
            self._file.write("\n")

    def write(self, record: dict[str, Any]) -> None:
        self._file.write(json.dumps(record, sort_keys=False) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> ResultsWriter:
        return self

    def __exit__(self, *_exc) -> None:
        self.close()


def done_keys(records: Iterable[dict[str, Any]]) -> set[tuple]:
    return {run_key(r) for r in records}

