"""The node's ROS-free parts of issue 32: the frame buffer's generations and counts, and who a goal's
client is (goal_liveness)."""

from __future__ import annotations

import time

from demo_planner_ros.ros.frame_buffer import FrameBuffer
from demo_planner_ros.ros.goal_liveness import Callers


def test_a_frame_written_before_the_clear_is_stale_whenever_it_is_taken() -> None:
    buffer = FrameBuffer(max_frames=2)
    written_before = time.time_ns()
    assert buffer.add("a", 0.0, written_before) == (True, False)
    n, since = buffer.clear()
    assert n == 1 and since.stale == 0
    assert buffer.add("late", 0.1, written_before) == (False, False)       # taken after the clear
    assert buffer.refuse("bad frame", written_before) == 0                  # stale, not a refusal
    assert buffer.add("new", 0.2, time.time_ns()) == (True, False)
    assert buffer.add("unstamped", 0.3, None) == (True, False)              # no source time: kept
    assert buffer.add("third", 0.4, time.time_ns()) == (True, True)         # full: the oldest goes
    pairs, since = buffer.snapshot()
    assert [f for f, _ in pairs] == ["unstamped", "third"]
    assert (since.stale, since.dropped, since.refused, since.lost) == (2, 1, 0, 0)
    buffer.lost(5)
    buffer.refuse("nan pose", time.time_ns())
    _, since = buffer.clear()
    assert (since.lost, since.refused, since.dropped) == (5, 1, 1)
    assert buffer.totals["received"] == 7 and buffer.totals["stale"] == 2 and buffer.totals["lost"] == 5


def _gid(participant: int, entity: int) -> bytes:
    return participant.to_bytes(12, "big") + entity.to_bytes(4, "big")


def test_a_goal_belongs_to_the_one_process_new_since_the_previous_goal() -> None:
    present = {_gid(1, 7)}                      # a long-lived client (participant 1)
    callers = Callers(lambda: set(present))
    first = callers.on_goal()                   # its goal: participant 1 is new
    assert first.owner == _gid(1, 0)[:12]
    present.add(_gid(2, 9))                     # a second client process starts and sends a goal
    second = callers.on_goal()
    assert second.owner == _gid(2, 0)[:12]
    present.discard(_gid(2, 9))                 # it leaves; participant 1 stays
    assert callers.gone(second) and not callers.gone(first)
    third = callers.on_goal()                   # nobody new: the goal's clients are all present ones
    assert third.owner is None and not callers.gone(third)
    present.clear()
    assert callers.gone(third)


def test_a_client_never_seen_is_gone_only_where_clients_must_be_seen() -> None:
    goals, calls = Callers(set), Callers(set, unseen_is_gone=False)
    goal, call = goals.on_goal(), calls.on_goal()
    goal.began = call.began = time.monotonic() - 10.0
    assert goals.gone(goal) and not calls.gone(call)
