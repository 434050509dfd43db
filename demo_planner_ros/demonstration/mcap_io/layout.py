"""What a demonstration bag holds: its topics, message type and metadata records, and the error of a
bag that cannot be read as one."""

from __future__ import annotations

FRAMES_TOPIC = "/demonstration/frames"
GROUND_TRUTH_TOPIC = "/demonstration/ground_truth"
DEMO_FRAME_TYPE = "demo_planner_msgs/msg/DemoFrame"
# Metadata record names: user-facing key/values, and the object order of each topic (so that a
# round trip keeps the id order even when an object is missing from the first frame).
METADATA_NAME = "demonstration"
LAYOUT_METADATA_NAME = "demonstration_layout"

# Small chunks: a truncated bag loses at most one chunk (~60 frames of 3 objects at 16 KiB).
DEFAULT_CHUNK_SIZE = 16 * 1024

MCAP_MAGIC = b"\x89MCAP0\r\n"


# Object ids one DemoFrame may list: tasks have 1-6 objects; a frame of 20 001 (1.5 MB) was neither
# refused nor buffered by the node, and read whole from a bag (2026-12-24).
MAX_FRAME_OBJECTS = 1000


class BagError(ValueError):
    """A bag that cannot be read as a demonstration (missing, not MCAP, no DemoFrame messages...)."""
