"""Cancelling one piece of work from another thread, in whatever phase it is (ROS-free).

A `CancelToken` is shared by the requester (node, CLI signal handler) and the worker. The search
reads it through `Termination`; every other phase (reading the bag, segmentation, shortcut, timing,
validation) calls `checkpoint()` in its loops, which raises `Cancelled` once the token of the
current thread's `cancel_scope` is cancelled. The scope is per thread, so the phases need no token
argument threaded through them, and code run outside any scope (tests, tools) is never cancelled.

`phase(name)` names what the worker is doing (the node's status shows it) and is a checkpoint too.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

# The phases of a plan, in order; action feedback and ~/status name the running one ("queued" before).
PHASES = ("reading the demonstration", "segmentation", "reachability", "search", "shortcut", "timing",
          "validation")


class Cancelled(BaseException):
    """The current scope's token was cancelled: the work stops where it is. A BaseException, as
    asyncio.CancelledError is, so that the `except Exception` of a phase that skips bad input (a
    damaged chunk, an undecodable message) does not take it for one."""


class CancelToken:
    """Thread-safe cancel flag, with the phase the work it cancels is in."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self.phase = ""
        self.cancelled_at: float | None = None    # time.perf_counter() of the first cancel()

    def cancel(self) -> None:
        if self.cancelled_at is None:
            self.cancelled_at = time.perf_counter()
        self._event.set()

    @property
    def cancelled(self) -> bool:
        return self._event.is_set()

    def entered(self, name: str) -> None:
        """Called when the work enters phase `name` (a hook for measurements)."""
        self.phase = name


class _Scope(threading.local):
    token: CancelToken | None = None     # a class default: no attribute lookup fails (that cost 2 us)


_local = _Scope()


def current_token() -> CancelToken | None:
    return _local.token


@contextmanager
def cancel_scope(token: CancelToken | None) -> Iterator[None]:
    """checkpoint() in this thread raises Cancelled once `token` is cancelled (None: never)."""
    previous = current_token()
    _local.token = token if token is not None else previous
    try:
        yield
    finally:
        _local.token = previous


def checkpoint() -> None:
    """Raise Cancelled if the current scope's token is cancelled. Costs 0.3-0.4 us (in a scope or not):
    call it per loop step that may take a millisecond or more."""
    token = _local.token
    if token is not None and token._event.is_set():
        raise Cancelled(f"cancelled during {token.phase or 'the job'}")


def phase(name: str) -> None:
    """The current work enters phase `name` (one of PHASES); a checkpoint."""
    token = current_token()
    if token is not None:
        token.entered(name)
    checkpoint()
