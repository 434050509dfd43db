"""Planning jobs for the node: one worker thread, a bounded queue of pending jobs, cancel. ROS-free.

The worker runs `run(job)` (the planner call) then `finish(job)` (convert and publish), and only
then sets `job.done`, so a caller waiting on `done` finds the result in place. Jobs removed from the
queue by `cancel_all` or `shutdown` are finished by the caller's thread, never silently dropped.
"""

from __future__ import annotations

import itertools
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from demo_planner_ros.planning.termination import CancelToken

QUEUED, PLANNING, DONE = "queued", "planning", "done"


@dataclass(eq=False)   # a job is itself: queue lookups compare identity, not fields
class PlanJob:
    """One planning request as the worker runs it, with its timestamps (time.perf_counter)."""

    id: int
    task: str
    robot: str | None
    robot_pose_id: int
    planner: str
    seed: int = 0
    max_planning_time: float = 60.0
    max_iterations: int = 0
    params: dict[str, Any] = field(default_factory=dict)
    demonstration: Any = None         # bag path, Demonstration or None (task's bag / placements)
    frames: list | None = None         # topic frames (DemoFrameData), stacked by the worker
    source: str = ""                   # where the demonstration comes from, for messages
    warnings: list[str] = field(default_factory=list)   # about the request's input, for the result
    wait: bool = False
    cancel: CancelToken = field(default_factory=CancelToken)
    done: threading.Event = field(default_factory=threading.Event)
    state: str = QUEUED
    received: float = field(default_factory=time.perf_counter)
    started: float | None = None       # worker picked the job up
    finished: float | None = None      # plan() returned (or failed)
    progress: Any = None               # last SearchProgress
    outcome: Any = None                # PlanOutcome when plan() returned
    error: str | None = None           # why there is no outcome
    result: Any = None                 # whatever finish() made of it (the PlanResult message)

    @property
    def phase(self) -> str:
        """What the job is doing now: queued, the plan's phase (cancellation.PHASES; loading before
        the first, while the task and scene load), or done."""
        if self.state != PLANNING:
            return self.state
        return self.cancel.phase or "loading"

    def elapsed(self) -> float:
        if self.started is None:
            return 0.0
        return (self.finished or time.perf_counter()) - self.started


class QueueFull(Exception):
    pass


class JobQueue:
    """At most one running job and `max_pending` waiting ones, served by one worker thread."""

    def __init__(self, run: Callable[[PlanJob], None], finish: Callable[[PlanJob], None],
                 max_pending: int = 1, name: str = "plan_worker"):
        self._run = run
        self._finish = finish
        self.max_pending = max(0, int(max_pending))
        self._pending: deque[PlanJob] = deque()
        self._current: PlanJob | None = None
        self._closed = False
        self._cond = threading.Condition()
        self._ids = itertools.count(1)
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    # ---------------------------------------------------------------------------------- queries
    def next_id(self) -> int:
        return next(self._ids)

    @property
    def current(self) -> PlanJob | None:
        return self._current

    def pending(self) -> list[PlanJob]:
        with self._cond:
            return list(self._pending)

    @property
    def closed(self) -> bool:
        return self._closed

    # -------------------------------------------------------------------------------- requests
    def submit(self, job: PlanJob) -> int:
        """Queue a job; returns its position (0 = starts now). QueueFull when refused."""
        with self._cond:
            if self._closed:
                raise QueueFull("the node is shutting down")
            # With no job running, the first pending one is not waiting: the worker is taking it.
            waiting = len(self._pending) - (0 if self._current is not None else 1)
            if waiting >= self.max_pending:
                running = f"job {self._current.id} is planning" if self._current else "a job is starting"
                raise QueueFull(f"queue full: {running} and {waiting} job(s) wait "
                                f"(queue_size {self.max_pending})")
            job.state = QUEUED
            self._pending.append(job)
            position = len(self._pending) - (0 if self._current is not None else 1)
            self._cond.notify_all()
            return position

    def cancel_all(self, message: str = "cancelled before it started") -> tuple[PlanJob | None, list[PlanJob]]:
        """Cancel the running job (it finishes on the worker) and finish every pending one here."""
        with self._cond:
            running = self._current
            dropped = list(self._pending)
            self._pending.clear()
        if running is not None:
            running.cancel.cancel()
        for job in dropped:
            self._finish_dropped(job, message)
        return running, dropped

    def _finish_dropped(self, job: PlanJob, message: str) -> None:
        """Finish a job taken off the queue before it ran: cancelled, its waiter released."""
        job.cancel.cancel()
        job.error = message
        try:
            self._complete(job)
        except Exception:  # noqa: BLE001 -- publishing failed; the waiter is released anyway
            pass

    def cancel(self, job: PlanJob, message: str = "cancelled before it started") -> str | None:
        """Cancel one job: "running" (it finishes on the worker), "dropped" (it was queued and is
        finished here), or None when it is already done."""
        with self._cond:
            if job in self._pending:
                self._pending.remove(job)
                queued = True
            else:
                queued = False
                running = self._current is job
        if queued:
            self._finish_dropped(job, message)
            return "dropped"
        if running:
            job.cancel.cancel()
            return "running"
        return None

    def position(self, job: PlanJob) -> int:
        """Jobs ahead of a queued one (the running job counts); 0 once it runs or is done."""
        with self._cond:
            if job not in self._pending:
                return 0
            return self._pending.index(job) + (1 if self._current is not None else 0)

    def shutdown(self, timeout: float = 1.5) -> bool:
        """Refuse new jobs, cancel everything, join the worker. True when the worker is gone."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self.cancel_all("cancelled before it started: the node is shutting down")
        self._thread.join(timeout)
        return not self._thread.is_alive()

    # ---------------------------------------------------------------------------------- worker
    def _complete(self, job: PlanJob) -> None:
        job.state = DONE
        if job.finished is None:
            job.finished = time.perf_counter()
        try:
            self._finish(job)
        finally:
            job.done.set()

    def _loop(self) -> None:
        while True:
            with self._cond:
                while not self._pending and not self._closed:
                    self._cond.wait()
                if not self._pending:
                    return  # closed and nothing left
                job = self._pending.popleft()
                self._current = job
            job.state = PLANNING
            job.started = time.perf_counter()
            try:
                self._run(job)
            except Exception as exc:  # noqa: BLE001 -- a request must never kill the worker
                job.error = job.error or f"internal error: {type(exc).__name__}: {exc}"
            job.finished = time.perf_counter()
            # No longer current before its result goes out: whoever sees the result and then asks
            # to cancel must find nothing running.
            with self._cond:
                self._current = None
            try:
                self._complete(job)
            except Exception:  # noqa: BLE001 -- publishing failed (e.g. shutting down); job is done
                pass
