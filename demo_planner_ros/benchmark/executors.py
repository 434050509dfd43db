"""Where the runs of a sweep execute. Every run is a fresh `benchmark.job` process killed at its time
limit plus grace, whatever the executor: a hung or crashing planner costs one record.

- `LocalExecutor(workers)`: a pool of `workers` threads on this machine, each waiting on one job
  process (the threads only wait; the planning happens in the processes). On a 2-core machine two
  parallel planners share the cores: planning times of a sweep with --workers 2 are comparable among
  themselves, not with a --workers 1 sweep.
- `DaskExecutor(address)`: the same job function submitted to a Dask distributed scheduler
  (`tcp://HOST:PORT`); each Dask worker runs the plan in a subprocess with the same hard limit. The
  workers need this package installed (same version) and its task files/bags.

An executor's `run(specs)` yields one record per spec as runs finish (not in order).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from pathlib import Path
from typing import Any, Protocol

from demo_planner_ros.benchmark.records import RESULT_PREFIX, STATUS_CRASHED, STATUS_TIMEOUT, RunSpec, failure_record

JOB_MODULE = "demo_planner_ros.benchmark.job"
_PACKAGE_ROOT = str(Path(__file__).resolve().parents[2])

# Job processes alive in this process, so that an interrupted sweep can kill them.
_live: set[subprocess.Popen] = set()
_live_lock = threading.Lock()


class Executor(Protocol):
    def run(self, specs: Iterable[RunSpec]) -> Iterator[dict[str, Any]]: ...

    def close(self) -> None: ...


def _job_env() -> dict[str, str]:
    env = os.environ.copy()
    env["PYTHONPATH"] = os.pathsep.join(p for p in (_PACKAGE_ROOT, env.get("PYTHONPATH", "")) if p)
    # One core per planner: BLAS threads would fight the other workers for the 2 cores.
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(var, "1")
    return env


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def kill_live_jobs() -> None:
    with _live_lock:
        procs = list(_live)
    for proc in procs:
        _kill_group(proc)


def _crash_message(returncode: int, stderr: str) -> str:
    if returncode < 0:
        try:
            how = f"killed by signal {signal.Signals(-returncode).name}"
        except ValueError:
            how = f"killed by signal {-returncode}"
    else:
        how = f"exit status {returncode}"
    tail = [line for line in stderr.strip().splitlines() if line.strip()][-1:]
    return f"job crashed ({how}) without a result" + (f": {tail[0][-300:]}" if tail else "")


def run_job(spec: RunSpec, python: str | None = None) -> dict[str, Any]:
    """Run one spec in a fresh process; always returns a record. Killed (whole process group) at
    spec.max_time + spec.grace seconds."""
    limit = spec.max_time + spec.grace
    start = time.perf_counter()
    proc = subprocess.Popen([python or sys.executable, "-m", JOB_MODULE], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, env=_job_env())
    with _live_lock:
        _live.add(proc)
    try:
        try:
            out, err = proc.communicate(spec.to_json(), timeout=limit)
        except subprocess.TimeoutExpired:
            _kill_group(proc)
            proc.communicate()
            elapsed = time.perf_counter() - start
            return failure_record(spec, STATUS_TIMEOUT,
                                  f"killed after {elapsed:.1f} s: no result within the time limit "
                                  f"{spec.max_time:g} s + grace {spec.grace:g} s (planner hung or overran)",
                                  elapsed)
    finally:
        with _live_lock:
            _live.discard(proc)
        _kill_group(proc)   # children the job may have left behind
    elapsed = time.perf_counter() - start
    for line in reversed(out.splitlines()):
        if line.startswith(RESULT_PREFIX):
            record = json.loads(line[len(RESULT_PREFIX):])
            record["wall_time"] = round(elapsed, 3)
            return record
    return failure_record(spec, STATUS_CRASHED, _crash_message(proc.returncode, err), elapsed)


class LocalExecutor:
    """`workers` job processes at a time on this machine."""

    def __init__(self, workers: int = 1) -> None:
        if workers < 1:
            raise ValueError(f"--workers must be at least 1, got {workers}")
        self.workers = workers

    def run(self, specs: Iterable[RunSpec]) -> Iterator[dict[str, Any]]:
        pending = iter(specs)
        pool = ThreadPoolExecutor(max_workers=self.workers, thread_name_prefix="bench-job")
        in_flight: set[Future] = set()
        try:
            # Submit lazily, in sweep order, so the runs done first are the first of the order.
            def top_up() -> None:
                while len(in_flight) < self.workers:
                    spec = next(pending, None)
                    if spec is None:
                        return
                    in_flight.add(pool.submit(run_job, spec))

            top_up()
            while in_flight:
                finished, _ = wait(in_flight, return_when=FIRST_COMPLETED)
                for fut in finished:
                    in_flight.discard(fut)
                    yield fut.result()
                top_up()
        finally:
            if in_flight:      # interrupted: the jobs still running are killed, not waited for
                kill_live_jobs()
            pool.shutdown(wait=True, cancel_futures=True)

    def close(self) -> None:
        kill_live_jobs()


class DaskExecutor:
    """Runs on a Dask distributed cluster; `address` like tcp://HOST:PORT (or a `distributed.Client`)."""

    def __init__(self, address: Any, connect_timeout: float = 30.0) -> None:
        from distributed import Client

        if isinstance(address, Client):
            self.client, self._own_client = address, False
        else:
            self.client, self._own_client = Client(address, timeout=connect_timeout), True

    def run(self, specs: Iterable[RunSpec]) -> Iterator[dict[str, Any]]:
        from distributed import as_completed

        specs = list(specs)
        # priority: Dask runs higher numbers first, so earlier specs of the sweep order go first.
        futures = {self.client.submit(run_job, spec, pure=False, priority=len(specs) - i): spec
                   for i, spec in enumerate(specs)}
        try:
            for fut in as_completed(list(futures)):
                spec = futures[fut]
                try:
                    yield fut.result()
                except Exception as exc:  # noqa: BLE001 - a lost worker is one failed run, not the sweep
                    yield failure_record(spec, STATUS_CRASHED, f"dask task failed: {type(exc).__name__}: {exc}",
                                         0.0)
        finally:
            # Runs not started are dropped; a job already running on a worker ends at its hard limit.
            self.client.cancel([f for f in futures if not f.done()])

    def close(self) -> None:
        if self._own_client:
            self.client.close()


def make_executor(workers: int = 1, scheduler: str | None = None) -> Executor:
    return DaskExecutor(scheduler) if scheduler else LocalExecutor(workers)
