"""Writing a demonstration bag, as `ros2 bag record -s mcap` would for the same topics."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path

import yaml

from demo_planner_ros.demonstration.mcap_io import layout as bag_layout
from demo_planner_ros.demonstration.mcap_io.frames import demonstration_to_frames, frame_to_message, seconds_to_ns
from demo_planner_ros.demonstration.mcap_io.schema import full_message_definition
from demo_planner_ros.demonstration.model import Demonstration


def write_demonstration_bag(path: str | os.PathLike, demo: Demonstration,
                            ground_truth: Demonstration | None = None, task: str = "",
                            frame_id: str = "world", extra_metadata: Mapping[str, str] | None = None,
                            chunk_size: int = bag_layout.DEFAULT_CHUNK_SIZE) -> Path:
    """Write `demo` (and `ground_truth`) as DemoFrame messages on FRAMES_TOPIC (GROUND_TRUTH_TOPIC).

    log_time = publish_time = frame time in ns; the two topics are interleaved in time like a live
    recording. Metadata record "demonstration" holds demo.metadata, "task" (the argument, else
    demo.metadata["task"]), "frame_id" and `extra_metadata`. Written to a temporary file and renamed,
    so a failed write never leaves a half bag under `path`. Returns the path.
    """
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    path = Path(path)
    streams = [(bag_layout.FRAMES_TOPIC, demonstration_to_frames(demo, frame_id))]
    if ground_truth is not None:
        streams.append((bag_layout.GROUND_TRUTH_TOPIC, demonstration_to_frames(ground_truth, frame_id)))
    # Messages as (log_time, order, topic, frame); validates the times before anything is written.
    timeline = sorted((seconds_to_ns(f.stamp), k, j, topic, f)
                      for k, (topic, frames) in enumerate(streams) for j, f in enumerate(frames))

    meta = {str(k): str(v) for k, v in demo.metadata.items()}
    meta["task"] = task or meta.get("task", "")
    meta["frame_id"] = frame_id
    meta.update({str(k): str(v) for k, v in (extra_metadata or {}).items()})
    layout = {bag_layout.FRAMES_TOPIC: json.dumps(list(demo.object_ids))}
    if ground_truth is not None:
        layout[bag_layout.GROUND_TRUTH_TOPIC] = json.dumps(list(ground_truth.object_ids))

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    try:
        with open(tmp, "wb") as stream:
            writer = Writer(stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
            # Metadata first: it lands before the chunks and survives a truncation.
            writer.add_metadata(bag_layout.METADATA_NAME, meta)
            writer.add_metadata(bag_layout.LAYOUT_METADATA_NAME, layout)
            writer.add_metadata("rosbag2", _rosbag2_metadata(timeline, meta))
            frame_type = bag_layout.DEMO_FRAME_TYPE
            schema = writer.register_msgdef(frame_type, full_message_definition(frame_type))
            for seq, (ns, _, _, topic, frame) in enumerate(timeline):
                writer.write_message(topic, schema, frame_to_message(frame), log_time=ns,
                                     publish_time=ns, sequence=seq)
            writer.finish()
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _rosbag2_metadata(timeline: list[tuple], meta: Mapping[str, str]) -> dict[str, str]:
    """The "rosbag2" record rosbag2_storage_mcap writes: a BagMetadata YAML (it reads back
    custom_data and ros_distro from it) and ROS_DISTRO."""
    counts: dict[str, int] = {}
    for _, _, _, topic, _ in timeline:
        counts[topic] = counts.get(topic, 0) + 1
    start = timeline[0][0] if timeline else 0
    end = timeline[-1][0] if timeline else 0
    bag = {
        "version": 9, "storage_identifier": "mcap",
        "duration": {"nanoseconds": end - start}, "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": len(timeline),
        "topics_with_message_count": [
            {"topic_metadata": {"name": topic, "type": bag_layout.DEMO_FRAME_TYPE, "serialization_format": "cdr",
                                "offered_qos_profiles": [], "type_description_hash": ""},
             "message_count": n} for topic, n in counts.items()],
        "compression_format": "", "compression_mode": "", "relative_file_paths": [], "files": [],
        "custom_data": dict(meta), "ros_distro": "jazzy",
    }
    return {"serialized_metadata": yaml.safe_dump(bag, sort_keys=False), "ROS_DISTRO": "jazzy"}
