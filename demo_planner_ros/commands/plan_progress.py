"""The running plan on one redrawn line of a terminal: its phase, and in the search its iterations,
trees and nodes. Off a terminal (logs, pipes) it writes nothing: the summary is the run's one line."""

from __future__ import annotations

import sys
import threading
import time
from typing import TextIO

from demo_planner_ros.cancellation import CancelToken
from demo_planner_ros.planning.rrt import SearchProgress

REDRAW_S = 0.25


class PlanProgressLine:
    """Context manager around a plan: `on_search` is the request's progress callback, the phase is
    read from the plan's cancel token."""

    def __init__(self, token: CancelToken, stream: TextIO | None = None, tty: bool | None = None) -> None:
        self.token = token
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.search: SearchProgress | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._started = time.monotonic()
        self._width = 0

    def on_search(self, progress: SearchProgress) -> None:
        self.search = progress

    def line(self) -> str:
        phase = self.token.phase or "starting"
        text = f"plan: {phase}"
        if phase == "search" and self.search is not None:
            s = self.search
            text += f", {s.iterations} iterations, {s.trees} trees, {s.nodes} nodes"
        return text + f", {time.monotonic() - self._started:.1f} s"

    def _draw(self, text: str) -> None:
        self.stream.write("\r" + text.ljust(self._width))
        self.stream.flush()
        self._width = max(self._width, len(text))

    def _run(self) -> None:
        while not self._stop.wait(REDRAW_S):
            self._draw(self.line())

    def __enter__(self) -> PlanProgressLine:
        if self.tty:
            self._thread = threading.Thread(target=self._run, name="plan-progress", daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *_) -> None:
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._draw("")          # the line is cleared for the summary
            self.stream.write("\r")
            self.stream.flush()
