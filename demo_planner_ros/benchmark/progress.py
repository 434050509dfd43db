"""Progress of a sweep on stderr: a redrawn bar on a terminal, one plain line per run otherwise (logs,
CI, pipes)."""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO


def format_duration(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else (f"{m}m{s:02d}s" if m else f"{s}s")


class ProgressBar:
    def __init__(self, total: int, stream: TextIO | None = None, width: int = 28,
                 tty: bool | None = None) -> None:
        self.total = total
        self.done = 0
        self.successes = 0
        self.failures = 0
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.tty = self.stream.isatty() if tty is None else tty
        self.start = time.monotonic()

    def eta(self) -> float | None:
        """Seconds left at the throughput so far (counts parallel workers by itself)."""
        if self.done == 0:
            return None
        return (time.monotonic() - self.start) / self.done * (self.total - self.done)

    def line(self) -> str:
        eta = self.eta()
        pct = 100.0 * self.done / self.total if self.total else 100.0
        return (f"{self.done}/{self.total} runs ({pct:.0f}%), {self.successes} solved, "
                f"{self.failures} failed, elapsed {format_duration(time.monotonic() - self.start)}, "
                f"ETA {format_duration(eta) if eta is not None else '?'}")

    def update(self, record: dict[str, Any]) -> None:
        self.done += 1
        if record.get("success"):
            self.successes += 1
        else:
            self.failures += 1
        if self.tty:
            filled = int(self.width * self.done / self.total) if self.total else self.width
            bar = "#" * filled + "-" * (self.width - filled)
            self.stream.write(f"\r[{bar}] {self.line()}\x1b[K")
            if self.done >= self.total:
                self.stream.write("\n")
        else:
            what = (f"{record['task']}/{record['robot']}/pose {record['robot_pose_id']}/seed {record['seed']}/"
                    f"{record['planner']}: {'solved' if record.get('success') else 'failed'} in "
                    f"{record.get('planning_time', 0.0):.2f} s")
            self.stream.write(f"[{self.line()}] {what}\n")
        self.stream.flush()

    def finish(self) -> None:
        if self.tty and self.done < self.total:
            self.stream.write("\n")
            self.stream.flush()
