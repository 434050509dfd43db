"""Progress of a sweep on stderr: tqdm's bar on a terminal, one plain line per run otherwise (logs,
CI, pipes: a redrawn bar would be noise there)."""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

from tqdm import tqdm


def format_duration(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else (f"{m}m{s:02d}s" if m else f"{s}s")


class ProgressBar:
    """Counts finished runs; `total` may be set after construction (a resumed sweep runs fewer)."""

    def __init__(self, total: int, stream: TextIO | None = None, tty: bool | None = None) -> None:
        self.done = 0
        self.successes = 0
        self.failures = 0
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.start = time.monotonic()
        # Elapsed time and ETA at the throughput so far (which counts parallel workers by itself).
        self._bar = tqdm(total=total, file=self.stream, unit="run", dynamic_ncols=True, mininterval=0.0,
                         disable=not self.tty, bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} runs{postfix}, "
                         "elapsed {elapsed}, ETA {remaining}", postfix="0 solved, 0 failed")
        self._total = total

    @property
    def total(self) -> int:
        return self._total

    @total.setter
    def total(self, value: int) -> None:
        self._total = value
        if self.tty:
            self._bar.total = value
            self._bar.refresh()

    def eta(self) -> float | None:
        """Seconds left at the throughput so far."""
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
            self._bar.set_postfix_str(f"{self.successes} solved, {self.failures} failed", refresh=False)
            self._bar.update(1)
            if self.done >= self.total:
                self._bar.close()
            return
        what = (f"{record['task']}/{record['robot']}/pose {record['robot_pose_id']}/seed {record['seed']}/"
                f"{record['planner']}: {'solved' if record.get('success') else 'failed'} in "
                f"{record.get('planning_time', 0.0):.2f} s")
        self.stream.write(f"[{self.line()}] {what}\n")
        self.stream.flush()

    def finish(self) -> None:
        self._bar.close()
