"""Demonstration bags: round trips, metadata, damaged files, and compatibility with ROS' own CDR."""

from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np
import pytest
from mcap.opcode import Opcode

# Network rule, before anything can import rclpy.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

from demo_planner_ros.demonstration.mcap_io import (
    DEMO_FRAME_TYPE,
    FRAMES_TOPIC,
    GROUND_TRUTH_TOPIC,
    BagError,
    DemoFrameData,
    demonstration_to_frames,
    frames_to_demonstration,
    full_message_definition,
    read_demonstration_bag,
    write_demonstration_bag,
)
from demo_planner_ros.demonstration.model import Demonstration

REPO = Path(__file__).resolve().parents[2]


def make_demo(n_frames: int = 300, ids: tuple[str, ...] = ("cracker_box", "sugar_box", "mug"),
              seed: int = 0, confidence: bool = True) -> Demonstration:
    rng = np.random.default_rng(seed)
    n = len(ids)
    quat = rng.normal(size=(n, n_frames, 4))
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    poses = np.concatenate([rng.uniform(-1.0, 1.0, (n, n_frames, 3)), quat], axis=-1)
    return Demonstration(
        object_ids=list(ids), times=1.25 + np.arange(n_frames) / 30.0, poses=poses,
        grasped=rng.random((n, n_frames)) < 0.3,
        confidence=rng.random((n, n_frames)) if confidence else None,
        metadata={"source": "synthetic"})


@pytest.fixture(scope="module")
def demo() -> Demonstration:
    return make_demo()


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory, demo: Demonstration) -> Path:
    path = tmp_path_factory.mktemp("bags") / "demo.mcap"
    write_demonstration_bag(path, demo, task="stack_boxes", extra_metadata={"operator": "alice"})
    return path


def assert_same_demo(got: Demonstration, want: Demonstration) -> None:
    assert got.object_ids == want.object_ids
    np.testing.assert_allclose(got.times, want.times, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(got.poses, want.poses)  # float64 on the wire: exact
    np.testing.assert_array_equal(got.grasped, want.grasped)
    if want.confidence is None:
        assert got.confidence is None
    else:
        np.testing.assert_array_equal(got.confidence, want.confidence.astype(np.float32))


def test_round_trip_is_exact(bag: Path, demo: Demonstration) -> None:
    contents = read_demonstration_bag(bag)
    assert contents.warnings == []
    assert contents.ground_truth is None
    assert_same_demo(contents.demonstration, demo)
    assert contents.topics == {FRAMES_TOPIC: 300}
    assert len(contents.frames) == 300 and contents.frames[0].frame_id == "world"


def test_round_trip_without_confidence_and_with_nan_poses(tmp_path: Path) -> None:
    demo = make_demo(40, confidence=False)
    demo.poses[1, 5:9] = np.nan  # an occluded object stays in the frame with a NaN pose
    path = write_demonstration_bag(tmp_path / "d.mcap", demo)
    got = read_demonstration_bag(path).demonstration
    assert got.confidence is None
    assert np.isnan(got.poses[1, 5:9]).all() and not np.isnan(got.poses[1, 9:]).any()
    np.testing.assert_array_equal(got.grasped, demo.grasped)


def test_ground_truth_and_metadata_survive(tmp_path: Path, demo: Demonstration) -> None:
    truth = make_demo(150, ids=("mug", "cracker_box"), seed=1)
    path = write_demonstration_bag(tmp_path / "gt.mcap", demo, ground_truth=truth, task="stack_boxes",
                                   frame_id="map", extra_metadata={"operator": "bob", "fps": "30"})
    contents = read_demonstration_bag(path)
    assert_same_demo(contents.demonstration, demo)
    assert contents.ground_truth is not None
    assert_same_demo(contents.ground_truth, truth)
    assert contents.topics == {FRAMES_TOPIC: 300, GROUND_TRUTH_TOPIC: 150}
    assert contents.metadata == {"source": "synthetic", "task": "stack_boxes", "frame_id": "map",
                                 "operator": "bob", "fps": "30"}
    assert contents.demonstration.metadata["task"] == "stack_boxes"
    assert all(f.frame_id == "map" for f in contents.frames)


def test_file_layout_is_a_ros2_bag(bag: Path) -> None:
    import yaml
    from mcap.reader import make_reader

    with open(bag, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        (schema,) = summary.schemas.values()
        (channel,) = summary.channels.values()
        records = {m.name: m.metadata for m in reader.iter_metadata()}
        first = next(reader.iter_messages())
    assert (schema.name, schema.encoding) == (DEMO_FRAME_TYPE, "ros2msg")
    text = schema.data.decode()
    assert text.startswith((REPO / "msg_schemas/msg/DemoFrame.msg").read_text())
    for dep in ("geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion", "std_msgs/Header",
                "builtin_interfaces/Time"):
        assert text.count(f"\n{'=' * 80}\nMSG: {dep}\n") == 1
    assert (channel.topic, channel.message_encoding) == (FRAMES_TOPIC, "cdr")
    _, _, message = first
    assert message.log_time == message.publish_time == 1_250_000_000
    assert records["demonstration"]["operator"] == "alice"
    rosbag2 = yaml.safe_load(records["rosbag2"]["serialized_metadata"])
    assert rosbag2["message_count"] == 300 and rosbag2["custom_data"]["task"] == "stack_boxes"


def test_schema_text_parses_with_mcap_ros2() -> None:
    from mcap_ros2._dynamic import generate_dynamic

    decoders = generate_dynamic(DEMO_FRAME_TYPE, full_message_definition())
    assert {"demo_planner_msgs/DemoFrame", "std_msgs/Header", "builtin_interfaces/Time",
            "geometry_msgs/Point"} <= set(decoders)


def test_ros_deserializes_written_message(bag: Path, demo: Demonstration) -> None:
    pytest.importorskip("demo_planner_msgs.msg")
    from demo_planner_msgs.msg import DemoFrame
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message

    with open(bag, "rb") as f:
        raw = [m.data for _, _, m in make_reader(f).iter_messages()]
    j = 7
    msg = deserialize_message(raw[j], DemoFrame)
    assert msg.header.frame_id == "world"
    assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == round(demo.times[j] * 1e9)
    assert list(msg.object_ids) == demo.object_ids
    got = np.array([[p.position.x, p.position.y, p.position.z, p.orientation.x, p.orientation.y,
                     p.orientation.z, p.orientation.w] for p in msg.poses])
    np.testing.assert_array_equal(got, demo.poses[:, j])
    assert list(msg.grasped) == demo.grasped[:, j].tolist()
    np.testing.assert_array_equal(np.asarray(msg.confidence), demo.confidence[:, j].astype(np.float32))


def test_truncated_bag_recovers_leading_frames(tmp_path: Path, bag: Path, demo: Demonstration) -> None:
    data = bag.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    contents = read_demonstration_bag(cut)
    got = contents.demonstration
    assert 0 < got.num_frames < demo.num_frames
    assert any("truncated" in w for w in contents.warnings)
    np.testing.assert_array_equal(got.poses, demo.poses[:, : got.num_frames])  # a prefix, intact
    assert contents.metadata["task"] == "stack_boxes"  # metadata is written before the chunks


def test_corrupted_chunk_is_skipped_not_fatal(tmp_path: Path, bag: Path, demo: Demonstration) -> None:
    from mcap.reader import make_reader

    with open(bag, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) >= 3
    data = bytearray(bag.read_bytes())
    middle = chunks[1]
    start = middle.chunk_start_offset + middle.chunk_length // 2
    data[start:start + 64] = bytes(64)  # zero out compressed bytes inside the second chunk
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(bytes(data))
    contents = read_demonstration_bag(broken)
    assert any("chunk" in w for w in contents.warnings)
    assert 0 < contents.demonstration.num_frames < demo.num_frames
    # Frames after the damaged chunk are still there.
    assert contents.demonstration.times[-1] == pytest.approx(demo.times[-1])


def _top_level_records(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, length) of an intact file's top-level records, by its framing."""
    out, pos = [], 8
    while pos < len(data) - 8:
        opcode, length = struct.unpack_from("<BQ", data, pos)
        out.append((pos, opcode, length))
        pos += 9 + length
    return out


def test_cut_between_records_and_unknown_records(tmp_path: Path, bag: Path, demo: Demonstration) -> None:
    data = bag.read_bytes()
    records = _top_level_records(data)
    chunks = [(pos, length) for pos, opcode, length in records if opcode == Opcode.CHUNK]
    # Cut right after the third chunk: every record is whole, the end records are missing.
    end = chunks[2][0] + 9 + chunks[2][1]
    cut = tmp_path / "cut_between.mcap"
    cut.write_bytes(data[:end])
    contents = read_demonstration_bag(cut)
    assert contents.warnings == ["bag ends without a data-end record or footer; it may be truncated"]
    assert 0 < contents.demonstration.num_frames < demo.num_frames
    # A record of a private opcode (0x80-0xff) before the chunks is skipped, as MCAP readers do.
    first = chunks[0][0]
    private = bytes([0x80]) + struct.pack("<Q", 5) + b"hello"
    extended = tmp_path / "private.mcap"
    extended.write_bytes(data[:first] + private + data[first:])
    contents = read_demonstration_bag(extended)
    assert contents.warnings == []
    assert_same_demo(contents.demonstration, demo)


def test_record_whose_fields_overrun_its_length_is_skipped(tmp_path: Path, bag: Path, demo: Demonstration) -> None:
    data = bytearray(bag.read_bytes())
    # Metadata: name (u32 length + bytes), then the map's byte length (u32). The "rosbag2" record's map
    # is made to run 1000 bytes past the record.
    pos, _, length = next(r for r in _top_level_records(bytes(data)) if r[1] == Opcode.METADATA
                          and data[r[0] + 13:r[0] + 20] == b"rosbag2")
    (name_length,) = struct.unpack_from("<I", data, pos + 9)
    struct.pack_into("<I", data, pos + 9 + 4 + name_length, length + 1000)
    broken = tmp_path / "overrun.mcap"
    broken.write_bytes(bytes(data))
    contents = read_demonstration_bag(broken)
    assert len(contents.warnings) == 1
    assert contents.warnings[0].startswith(f"unreadable metadata record at byte {pos} skipped")
    assert_same_demo(contents.demonstration, demo)  # every frame, from the records after it
    assert contents.metadata["task"] == "stack_boxes"


def test_garbage_missing_and_wrong_topic_raise_bag_error(tmp_path: Path, bag: Path) -> None:
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(BagError, match="not an MCAP file"):
        read_demonstration_bag(garbage)
    with pytest.raises(BagError, match="file not found"):
        read_demonstration_bag(tmp_path / "nope.mcap")
    with pytest.raises(BagError, match=r"no DemoFrame messages on topic /other.*/demonstration/frames \(300\)"):
        read_demonstration_bag(bag, topic="/other")
    # Magic only, nothing after it: still a clear error.
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(bag.read_bytes()[:8])
    with pytest.raises(BagError, match="no DemoFrame messages"):
        read_demonstration_bag(empty)


def test_bag_on_another_topic_names_topics_found(tmp_path: Path, demo: Demonstration) -> None:
    from mcap_ros2.writer import Writer

    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        writer = Writer(f)
        schema = writer.register_msgdef(DEMO_FRAME_TYPE, full_message_definition())
        frame = demonstration_to_frames(demo)[0]
        writer.write_message("/estimator/objects", schema,
                             {"header": {"frame_id": "world"}, "object_ids": frame.object_ids,
                              "poses": [], "grasped": [], "confidence": []}, log_time=1)
        writer.finish()
    with pytest.raises(BagError, match=r"topics found: /estimator/objects \(1\)"):
        read_demonstration_bag(path)


def test_frames_with_varying_ids_are_merged() -> None:
    pose = lambda x: [x, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    frames = [
        DemoFrameData(0.0, "world", ["a"], [pose(1)], [False], [0.9]),
        {"stamp": 0.2, "frame_id": "world", "object_ids": ["b", "a"], "poses": [pose(2), pose(3)],
         "grasped": [True, False], "confidence": [0.5, 0.8]},
        DemoFrameData(0.1, "world", ["b"], [pose(4)], [True], None),  # out of order, no confidence
        DemoFrameData(0.2, "world", ["a"], [pose(9)], [True], [0.1]),  # duplicate stamp: dropped
    ]
    warnings: list[str] = []
    demo = frames_to_demonstration(frames, {"task": "t"}, warnings=warnings)
    assert demo.object_ids == ["a", "b"]
    np.testing.assert_allclose(demo.times, [0.0, 0.1, 0.2])
    np.testing.assert_array_equal(demo.poses[0, :, 0], [1.0, np.nan, 3.0])
    np.testing.assert_array_equal(demo.poses[1, :, 0], [np.nan, 4.0, 2.0])
    np.testing.assert_array_equal(demo.grasped, [[False, False, False], [False, True, True]])
    np.testing.assert_array_equal(demo.confidence, [[0.9, 0.0, 0.8], [0.0, np.nan, 0.5]])
    assert len(warnings) == 2 and "duplicate" in warnings[0]
    assert demo.metadata == {"task": "t", "frame_id": "world"}


def test_frame_validation_and_dict_round_trip() -> None:
    with pytest.raises(ValueError, match=r"2 object ids but poses of shape \(1, 7\)"):
        DemoFrameData(0.0, "world", ["a", "b"], [[0, 0, 0, 0, 0, 0, 1]], [False, False])
    with pytest.raises(ValueError, match="duplicate"):
        DemoFrameData(0.0, "world", ["a", "a"], np.zeros((2, 7)), [False, False])
    frame = DemoFrameData(0.5, "world", ["a"], [[1, 2, 3, 0, 0, 0, 1]], [True], [])
    assert frame.confidence is None  # empty array = no confidence, as on the wire
    again = DemoFrameData.from_mapping(frame.to_dict())
    np.testing.assert_array_equal(again.poses, frame.poses)
    assert again.object_ids == ["a"] and again.grasped.tolist() == [True]


def test_negative_time_is_refused_before_writing(tmp_path: Path) -> None:
    demo = make_demo(5)
    demo.times = demo.times - 2.0
    with pytest.raises(ValueError, match="non-negative"):
        write_demonstration_bag(tmp_path / "neg.mcap", demo)
    assert list(tmp_path.iterdir()) == []  # no half-written file left behind


def test_embedded_fallback_definitions_match_the_msg_files() -> None:
    from demo_planner_ros.demonstration.mcap_io.schema import EMBEDDED_MSGS

    def fields(text: str) -> list[str]:
        lines = (line.split("#", 1)[0].split() for line in text.splitlines())
        return [" ".join(parts) for parts in lines if parts]

    for type_name, embedded in EMBEDDED_MSGS.items():
        pkg, name = type_name.split("/")
        path = (REPO / "msg_schemas/msg" / f"{name}.msg" if pkg == "demo_planner_msgs"
                else REPO / ".venv/share" / pkg / "msg" / f"{name}.msg")
        if not path.is_file():
            pytest.skip(f"{path} not available")
        assert fields(embedded) == fields(path.read_text()), type_name


def test_reads_a_rosbag2_folder(tmp_path: Path) -> None:
    demo = make_demo(10)
    write_demonstration_bag(tmp_path / "bag" / "bag_0.mcap", demo)
    assert_same_demo(read_demonstration_bag(tmp_path / "bag").demonstration, demo)
