"""When a search stops: time limit, iteration limit, or a cancel request from another thread."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from demo_planner_ros.cancellation import CancelToken

__all__ = ["CancelToken", "Termination"]


@dataclass
class Termination:
    max_time: float = 0.0          # s; 0 = no limit
    max_iterations: int = 0        # 0 = no limit
    cancel: CancelToken | None = None
    started: float = field(default_factory=time.perf_counter)

    def elapsed(self) -> float:
        return time.perf_counter() - self.started

    def reason(self, iterations: int) -> str | None:
        """Why the search must stop now, or None to go on."""
        if self.cancel is not None and self.cancel.cancelled:
            return "cancelled"
        if self.max_iterations and iterations >= self.max_iterations:
            return f"iteration limit ({self.max_iterations}) reached"
        if self.max_time and self.elapsed() >= self.max_time:
            return f"time limit ({self.max_time:g} s) reached"
        return None
