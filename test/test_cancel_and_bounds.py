"""Cancel reaches every phase of a plan, and a bag is read within bounds (issue 32).

The cancel latency of each phase is measured by `tools/hostile_node.py` (a table); here each phase
must stop the plan where it is: the outcome says cancelled and the work never got past that phase.
"""

from __future__ import annotations

import dataclasses
import threading
from pathlib import Path

import pytest

from demo_planner_ros.cancellation import PHASES, CancelToken
from demo_planner_ros.demonstration.mcap_io import BagError, read_demonstration_bag
from demo_planner_ros.demonstration.mcap_io.inflate import ReadBudget, chunk_records
from demo_planner_ros.planning.api import PlanRequest, plan
from hostile_inputs import bomb_bag, wide_frame_bag


class CancelIn(CancelToken):
    """Cancels itself `delay` s after the work enters phase `target`; remembers the phases entered."""

    def __init__(self, target: str, delay: float):
        super().__init__()
        self.target, self.delay, self.entered_phases = target, delay, []

    def entered(self, name: str) -> None:
        super().entered(name)
        self.entered_phases.append(name)
        if name == self.target:
            if self.delay > 0:
                threading.Timer(self.delay, self.cancel).start()
            else:
                self.cancel()


# A cancel as the plan enters each phase: the phase's own checks stop it there. (A cancel 20 ms into
# each phase of shelf_3 with the iiwa landed inside it while validate took 50-400 ms; since validate
# takes under 20 ms on an idle machine (2026-12-24) the plan was solved first. The latency inside
# each phase is tools/hostile_node.py's table.)
@pytest.mark.parametrize("phase", PHASES)
def test_a_cancel_stops_the_plan_in_every_phase(phase: str) -> None:
    token = CancelIn(phase, 0.0)
    outcome = plan(PlanRequest("shelf_3", robot="iiwa", planner="demo_guided", seed=1, cancel=token))
    assert not outcome.success and outcome.message == "cancelled", outcome.message
    # Stopped in that phase, or at the next one's entry (its first checkpoint).
    assert token.entered_phases.index(token.phase) - token.entered_phases.index(phase) <= 1, token.entered_phases


def test_a_bag_being_read_is_cancelled(tmp_path: Path) -> None:
    bag = bomb_bag(tmp_path / "bomb.mcap", chunks=5)      # 1.4 s of reading up to the message bound
    token = CancelIn("reading the demonstration", 0.05)
    outcome = plan(PlanRequest("shelf_1", planner="keypoint", demonstration=str(bag), cancel=token))
    assert outcome.message == "cancelled" and token.phase == "reading the demonstration"


def test_a_decompression_bomb_is_refused_naming_the_bound(tmp_path: Path) -> None:
    bag = bomb_bag(tmp_path / "bomb.mcap")               # 26 KB: one chunk inflating to 256 MiB
    assert bag.stat().st_size < 30_000
    with pytest.raises(BagError, match=r"bomb.mcap: a chunk declares 256.0 MiB inflated, over the 64 MiB bound"):
        read_demonstration_bag(bag)
    spread = bomb_bag(tmp_path / "spread.mcap", chunks=5)
    with pytest.raises(BagError, match=r"spread.mcap: more than 200000 messages \(the bound on messages per bag\)"):
        read_demonstration_bag(spread)


def test_a_chunk_is_read_against_the_budget(tmp_path: Path) -> None:
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    bag = bomb_bag(tmp_path / "small.mcap", inflated_bytes=2 * 1024 * 1024)
    with open(bag, "rb") as f:
        chunk = next(r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk))
    assert sum(1 for _ in chunk_records(chunk, ReadBudget("x"))) > 1000
    with pytest.raises(BagError, match="x: more than 1000 messages"):
        list(chunk_records(chunk, ReadBudget("x", max_messages=1000)))
    with pytest.raises(BagError, match="x: a chunk declares 2.0 MiB inflated, over the 1 MiB bound on what a bag"):
        list(chunk_records(chunk, ReadBudget("x", max_bytes=1024 * 1024)))
    lying = dataclasses.replace(chunk, uncompressed_size=1000)     # a chunk that inflates past what it declares
    with pytest.raises(BagError, match="x: a chunk inflates past its declared 1000 bytes"):
        list(chunk_records(lying, ReadBudget("x")))


def test_a_frame_with_too_many_ids_is_refused(tmp_path: Path) -> None:
    bag = wide_frame_bag(tmp_path / "wide.mcap")
    with pytest.raises(BagError, match="message 0 on /demonstration/frames lists 20001 object ids "
                                       r"\(at most 1000 per frame\)"):
        read_demonstration_bag(bag)
