"""Whether the client of an action goal (or of a wait=true ~/plan call) is still there, per goal.
ROS-free: it sees endpoint gids of the clients, the action's feedback subscriptions (every
rclpy/rclcpp action client has one) or the service's request writers.

rclpy does not tell a server which client sent a request (its request header carries only the
sequence number), so the client is inferred from the graph. A ROS 2 process is one DDS participant,
and an endpoint gid starts with its participant's 12-byte GUID prefix. When exactly one participant
with a feedback subscription appeared since the previous goal, that participant sent this goal (a
process that starts, sends a goal and waits): the goal's client is gone when that participant has
no feedback subscription left, whatever other clients exist. Otherwise (several new participants,
or none: a long-lived client sending again) the goal's clients are the feedback subscriptions
present when it began, and it is orphaned when all of them have left. (A long-lived client that
sends after another process created an action client, which sent nothing yet, has its goal taken
for that process's.) A wait=true ~/plan caller
is followed the same way through the request writers of ~/plan. Before this, a goal whose
client was SIGKILLed ran to its 60 s limit while another action client of the node was alive
(2026-12-24). A SIGKILLed process leaves the graph when its DDS lease ends: 18 s on this machine.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

PREFIX_BYTES = 12          # DDS GUID prefix: one per participant, i.e. per ROS 2 process (context)
# A goal's client subscribes to feedback before it sends the goal; its subscription is on the node's
# graph within milliseconds on loopback. A goal with no feedback subscriber after this long has none.
CLIENT_DISCOVERY_S = 2.0


def participant(gid: bytes) -> bytes:
    return bytes(gid[:PREFIX_BYTES])


@dataclass
class Caller:
    """Who a goal's client is: one participant, or the client endpoints present at its start."""

    owner: bytes | None                        # the participant that sent it, when the graph tells
    subscriptions: set = field(default_factory=set)
    began: float = field(default_factory=time.monotonic)


class Callers:
    """Attributes goals (calls) to clients as they arrive, and tells when a goal's client has left."""

    def __init__(self, endpoints: Callable[[], set], unseen_is_gone: bool = True):
        self._subscriptions = endpoints     # () -> gids (bytes) of the clients' endpoints present now
        # A client never seen on the graph: gone (an action client always has a feedback
        # subscription), or not known to be (a graph that lists no service request writers).
        self._unseen_is_gone = unseen_is_gone
        self._known: set[bytes] = set()                   # participants seen at the previous goal

    def on_goal(self) -> Caller:
        present = self._subscriptions()
        participants = {participant(g) for g in present}
        new = participants - self._known
        self._known = participants
        return Caller(next(iter(new)) if len(new) == 1 else None, present)

    def gone(self, client: Caller) -> bool:
        present = self._subscriptions()
        if client.owner is not None:
            return not any(participant(g) == client.owner for g in present)
        if not client.subscriptions:
            client.subscriptions = present    # the client's subscription had not been discovered yet
        if client.subscriptions:
            return not client.subscriptions & present
        return self._unseen_is_gone and time.monotonic() - client.began > CLIENT_DISCOVERY_S   # none ever seen
