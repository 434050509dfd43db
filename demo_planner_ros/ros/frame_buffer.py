"""The planner node's buffer of demonstration frames from the topic: bounded, ordered with respect to
~/clear_demonstration, and accounting for every frame it did not keep. ROS-free (the node feeds it).

A clear starts a new generation. Frames still in the DDS reader's queue when the clear is answered
are taken after it: 946-953 of 960 frames published just before a clear landed after its answer
and became the next plan's demonstration (2026-12-24). So each frame carries the time its publisher
wrote it (the DDS source timestamp, the system clock of a publisher on this machine), and a frame
written before the last clear is counted as stale and dropped, whenever it is taken.

Nothing is lost in silence: since the last clear, the buffer counts frames refused (with their
reasons), dropped because it was full (the oldest go), lost before the node could take them (DDS
reported them lost: a flood past the reader's history, or a frame too large to arrive), and stale.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Any

REASONS_KEPT = 5      # distinct refusal reasons quoted; the others are counted together


@dataclass
class Since:
    """What happened to the frames of one generation (since the last clear)."""

    refusals: Counter = field(default_factory=Counter)   # reason -> frames refused for it
    dropped: int = 0      # buffer full: the oldest dropped
    lost: int = 0         # DDS lost them before the node could take them
    stale: int = 0        # written before the clear, taken after it

    @property
    def refused(self) -> int:
        return sum(self.refusals.values())


class FrameBuffer:
    """Thread-safe; `max_frames` frames of the current generation, with their arrival times."""

    def __init__(self, max_frames: int):
        self._lock = threading.Lock()
        self._frames: deque = deque(maxlen=max_frames)   # (frame, arrival time) pairs
        self.totals = Counter()     # since start: received, rejected, dropped, lost, stale
        self.since = Since()
        self.cleared_at_ns = 0      # system clock (ns) of the last clear

    @property
    def max_frames(self) -> int:
        return self._frames.maxlen

    def __len__(self) -> int:
        with self._lock:
            return len(self._frames)

    def add(self, frame: Any, arrival: float, written_ns: int | None) -> tuple[bool, bool]:
        """Keep a checked frame. Returns (kept, dropped_oldest): a frame written before the last clear
        is not kept (stale); a full buffer drops its oldest frame for the new one."""
        with self._lock:
            self.totals["received"] += 1
            if written_ns is not None and 0 < written_ns <= self.cleared_at_ns:
                self.totals["stale"] += 1
                self.since.stale += 1
                return False, False
            full = len(self._frames) == self._frames.maxlen
            if full:
                self.totals["dropped"] += 1
                self.since.dropped += 1
            self._frames.append((frame, arrival))
            return True, full

    def refuse(self, reason: str, written_ns: int | None) -> int:
        """Count a refused frame (a stale one is only stale). Returns the refusals so far."""
        with self._lock:
            self.totals["received"] += 1
            if written_ns is not None and 0 < written_ns <= self.cleared_at_ns:
                self.totals["stale"] += 1
                self.since.stale += 1
                return self.totals["rejected"]
            self.totals["rejected"] += 1
            key = reason if reason in self.since.refusals or len(self.since.refusals) < REASONS_KEPT \
                else "(other reasons)"
            self.since.refusals[key] += 1
            return self.totals["rejected"]

    def lost(self, count: int) -> None:
        """DDS reports `count` more frames lost (the subscription's message-lost event)."""
        with self._lock:
            self.totals["lost"] += count
            self.since.lost += count

    def clear(self) -> tuple[int, Since]:
        """Start a new generation: (frames dropped, what happened since the previous clear)."""
        with self._lock:
            n = len(self._frames)
            self._frames.clear()
            before, self.since = self.since, Since()
            self.cleared_at_ns = time.time_ns()
            return n, before

    def snapshot(self) -> tuple[list, Since]:
        """The buffered (frame, arrival) pairs and a copy of what happened since the clear."""
        with self._lock:
            s = self.since
            return list(self._frames), Since(Counter(s.refusals), s.dropped, s.lost, s.stale)
