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
FRAME_QOS = QoSProfile(depth=1000, reliability=QoSReliabilityPolicy.BEST_EFFORT,
                       durability=QoSDurabilityPolicy.VOLATILE, history=QoSHistoryPolicy.KEEP_LAST)
# ~/result, ~/trajectory, ~/scene_markers, ~/path_markers: the last one reaches late subscribers.
LATCHED_QOS = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                         durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
STATUS_QOS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)

# Requests a burst may bring at once on top of the queue and the waiting callers. The services'
# default history (depth 10) dropped requests before the node saw them: 214 of 260 sent in bursts
# of 30-100 were never answered (issue 12). Each request is answered at once, so the history only
# has to hold what arrives while the executor takes them.
REQUEST_BURST = 100


def service_qos(depth: int = REQUEST_BURST) -> QoSProfile:
    """Service QoS (reliable, volatile) whose request and response histories hold `depth` calls."""
    return QoSProfile(depth=max(int(depth), REQUEST_BURST), history=QoSHistoryPolicy.KEEP_LAST,
                      reliability=qos_profile_services_default.reliability,
                      durability=qos_profile_services_default.durability)
