"""QoS of the planner node's interfaces, shared by the node and its clients so that they match."""

from __future__ import annotations

from rclpy.qos import (
    QoSDurabilityPolicy,
    QoSHistoryPolicy,
    QoSProfile,
    QoSReliabilityPolicy,
    qos_profile_services_default,
)

# Demonstration frames: best effort matches reliable publishers (bag_play) and sensor-data ones
# (pose estimators use qos_profile_sensor_data); a RELIABLE subscription never matched the latter,
# so their frames were lost without a word (issue 12).
# KEEP_ALL: a KEEP_LAST history overwrote frames the node had not taken yet without any report (a flood
# of 18 000 frames kept 1 108, DDS reported none lost); with KEEP_ALL the reader keeps what it can hold
# and Fast DDS reports every frame it could not keep as lost (18 000 sent = 5 068 taken + 12 936
# reported lost, 2026-12-24), which the node counts (frame_buffer).
FRAME_QOS = QoSProfile(depth=1000, reliability=QoSReliabilityPolicy.BEST_EFFORT,
                       durability=QoSDurabilityPolicy.VOLATILE, history=QoSHistoryPolicy.KEEP_ALL)
# ~/result, ~/trajectory, ~/scene_markers, ~/path_markers: the last one reaches late subscribers.
LATCHED_QOS = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                         durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
STATUS_QOS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)

# Services and the action's services keep every request: with KEEP_LAST the request history (depth
# 10 by default, then 100 + queue + waiters) overwrote what the executor had not taken yet, and the
# caller waited for good: 191 of 300 requests sent at once by 10 clients were never answered
# (2026-12-24; 214 of 260 with depth 10, issue 12). KEEP_ALL with reliable delivery keeps each
# request until it is taken and each response until the client has it; every request is taken and
# answered at once (accepted, queued or refused), so what is kept stays small.
# `depth` is ignored with KEEP_ALL: the argument stays for callers that name one.
REQUEST_BURST = 100


def service_qos(depth: int = REQUEST_BURST) -> QoSProfile:
    """Service QoS: reliable, volatile, KEEP_ALL (no request or response is overwritten)."""
    return QoSProfile(depth=max(int(depth), REQUEST_BURST), history=QoSHistoryPolicy.KEEP_ALL,
                      reliability=qos_profile_services_default.reliability,
                      durability=qos_profile_services_default.durability)
