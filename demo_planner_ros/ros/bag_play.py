"""`bag_play BAG [--rate R] [--topic T] [--loop]`: replay a demonstration bag's DemoFrames with their
recorded timing, as `ros2 bag play` does for this one topic (headers keep their recorded stamps).

Frames are read with `mcap_io.read_demonstration_bag` (damaged bags replay what could be read, with
the reader's warnings). Playback starts --settle seconds after a subscriber is matched, or after
--wait-for-subscriber seconds with a warning; it ends when every frame was published and
acknowledged (reliable QoS).
Exit status: 0 played, 1 unreadable bag or bad arguments, 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
import time

import rclpy
import rclpy.utilities
from demo_planner_msgs.msg import DemoFrame
from rclpy.duration import Duration
from rclpy.exceptions import NameValidationException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from demo_planner_ros.demonstration.mcap_io import FRAMES_TOPIC, BagError, read_demonstration_bag
from demo_planner_ros.ros.conversions import frame_to_msg

PLAY_QOS = QoSProfile(depth=1000, reliability=QoSReliabilityPolicy.RELIABLE,
                      durability=QoSDurabilityPolicy.VOLATILE)
# Discovery is two-sided: the publisher may see the subscriber before the subscriber has matched the
# publisher, and a best-effort reader (the planner node's) drops samples from a writer it has not
# matched yet: the likely way a CI run lost frames. Measured with Subscription.get_publisher_count against
# Publisher.get_subscription_count, 20 fresh pairs on a loaded 2-core machine: the reader's match came
# at most 1 ms after the writer's. The default waits 250 times that.
SETTLE_S = 0.25
# Playback speed factors accepted: a 30 s recording plays in 8.3 h at the slowest, 0.03 s at the fastest
# (--rate 1e-9 used to replay it over 950 years).
MIN_RATE, MAX_RATE = 1e-3, 1e3


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bag_play", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", help="demonstration MCAP bag (file or rosbag2 folder)")
    parser.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1.0)")
    parser.add_argument("--topic", default=FRAMES_TOPIC, help=f"topic to publish on (default {FRAMES_TOPIC})")
    parser.add_argument("--read-topic", default=FRAMES_TOPIC, help="topic of the bag to read (default %(default)s)")
    parser.add_argument("--loop", action="store_true", help="replay until interrupted")
    parser.add_argument("--wait-for-subscriber", type=float, default=10.0, metavar="S",
                        help="seconds to wait for a subscriber before playing anyway (default 10)")
    parser.add_argument("--settle", type=float, default=SETTLE_S, metavar="S",
                        help="seconds between a subscriber's match and the first frame (default %(default)s)")
    parser.add_argument("--node-name", default="bag_play", help="name of the publishing node")
    return parser


def play(node, topic: str, frames: list, rate: float, loop: bool, wait_for_subscriber: float,
         settle: float = SETTLE_S) -> int:
    """Publish frames with their recorded spacing divided by `rate`; returns how many were published."""
    messages = [frame_to_msg(f) for f in frames]
    stamps = [f.stamp for f in frames]
    publisher = node.create_publisher(DemoFrame, topic, PLAY_QOS)
    deadline = time.monotonic() + wait_for_subscriber
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.02)
    if publisher.get_subscription_count() == 0:
        node.get_logger().warning(f"no subscriber on {topic} after {wait_for_subscriber:g} s; playing anyway")
    else:
        time.sleep(settle)
    published = 0
    while True:
        start = time.monotonic()
        for stamp, msg in zip(stamps, messages):
            delay = start + (stamp - stamps[0]) / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            publisher.publish(msg)
            published += 1
        if not loop:
            break
    # Reliable delivery: do not tear the publisher down while frames are still in flight.
    publisher.wait_for_all_acked(Duration(seconds=5.0))
    return published


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    args = build_parser().parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    if not MIN_RATE <= args.rate <= MAX_RATE:     # NaN fails too
        print(f"bag_play: error: --rate must be within [{MIN_RATE:g}, {MAX_RATE:g}], got {args.rate}",
              file=sys.stderr)
        return 1
    if not args.settle >= 0:
        print(f"bag_play: error: --settle must be >= 0, got {args.settle}", file=sys.stderr)
        return 1
    try:
        contents = read_demonstration_bag(args.bag, topic=args.read_topic, ground_truth_topic=None)
    except BagError as exc:
        print(f"bag_play: error: {exc}", file=sys.stderr)
        return 1
    for warning in contents.warnings:
        print(f"bag_play: warning: {warning}", file=sys.stderr)
    frames = contents.frames
    duration = frames[-1].stamp - frames[0].stamp
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node(args.node_name)
        node.resolve_topic_name(args.topic)
    except (NameValidationException, _rclpy.RCLError) as exc:
        print(f"bag_play: error: --topic {args.topic!r} / --node-name {args.node_name!r}: "
              f"{' '.join(str(exc).split())}", file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    try:
        node.get_logger().info(f"playing {len(frames)} frames ({duration:.1f} s recorded) of {args.bag} "
                               f"on {args.topic} at rate {args.rate:g}")
        started = time.monotonic()
        n = play(node, args.topic, frames, args.rate, args.loop, args.wait_for_subscriber, args.settle)
        node.get_logger().info(f"published {n} frames in {time.monotonic() - started:.1f} s")
        return 0
    except KeyboardInterrupt:
        return 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
