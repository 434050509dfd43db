"""Hostile input files for the fault tests and `tools/hostile_node.py` (issue 32): a YAML nested past the
C composer's stack, an MCAP decompression bomb, a bag of frames with too many object ids."""

from __future__ import annotations

import zlib
from pathlib import Path

from mcap.data_stream import RecordBuilder
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Schema

from demo_planner_ros.demonstration.mcap_io.layout import DEMO_FRAME_TYPE, FRAMES_TOPIC, MCAP_MAGIC
from demo_planner_ros.demonstration.mcap_io.schema import full_message_definition

MIB = 1024 * 1024
# The size the probe of 2026-12-24 used: 27 KB on disk, 256 MiB and 1.7 M messages inflated.
BOMB_INFLATED_BYTES = 256 * MIB


def deep_yaml(path: Path, depth: int = 30000) -> Path:
    """A task file `name: [[[...]]]` nested `depth` deep (60 KB for 30 000: SIGSEGV before the bound)."""
    path.write_text("name: " + "[" * depth + "]" * depth + "\n")
    return path


def _frame_cdr(n_ids: int) -> bytes:
    """A CDR DemoFrame with n_ids objects (ids o0, o1, ...), identity poses, not grasped."""
    from demo_planner_msgs.msg import DemoFrame
    from geometry_msgs.msg import Pose
    from rclpy.serialization import serialize_message

    msg = DemoFrame(object_ids=[f"o{i}" for i in range(n_ids)], poses=[Pose() for _ in range(n_ids)],
                    grasped=[False] * n_ids)
    msg.header.frame_id = "world"
    return serialize_message(msg)


def _record(record) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


def _chunk(body_pieces, first: bytes = b"") -> Chunk:
    """A zstd chunk of `first` then the byte strings of `body_pieces`, compressed as a stream."""
    import zstandard

    compressor = zstandard.ZstdCompressor(level=3).compressobj()
    out, crc, size = [compressor.compress(first)], zlib.crc32(first), len(first)
    for piece in body_pieces:
        out.append(compressor.compress(piece))
        crc, size = zlib.crc32(piece, crc), size + len(piece)
    out.append(compressor.flush())
    return Chunk(compression="zstd", data=b"".join(out), message_start_time=0, message_end_time=0,
                 uncompressed_crc=crc, uncompressed_size=size)


def _bag(path: Path, chunks: list[Chunk]) -> Path:
    with open(path, "wb") as f:
        f.write(MCAP_MAGIC)
        f.write(_record(Header(profile="ros2", library="hostile_inputs")))
        f.writelines(_record(chunk) for chunk in chunks)
        f.write(_record(DataEnd(data_section_crc=0)))
        f.write(_record(Footer(summary_start=0, summary_offset_start=0, summary_crc=0)))
        f.write(MCAP_MAGIC)
    return path


def _schema_and_channel() -> bytes:
    schema = Schema(id=1, name=DEMO_FRAME_TYPE, encoding="ros2msg",
                    data=full_message_definition(DEMO_FRAME_TYPE).encode())
    channel = Channel(id=1, schema_id=1, topic=FRAMES_TOPIC, message_encoding="cdr", metadata={})
    return _record(schema) + _record(channel)


def bomb_bag(path: Path, inflated_bytes: int = BOMB_INFLATED_BYTES, chunks: int = 1) -> Path:
    """`chunks` zstd chunks that inflate to `inflated_bytes` in all, of one-object DemoFrame messages
    (about 1.7 M for 256 MiB), built as a stream (never 256 MiB in memory)."""
    message = _record(Message(channel_id=1, sequence=0, log_time=0, publish_time=0, data=_frame_cdr(1)))
    per_chunk = inflated_bytes // chunks // len(message)

    def pieces(n: int):
        while n:
            k = min(n, 4096)
            yield message * k
            n -= k
    return _bag(path, [_chunk(pieces(per_chunk), _schema_and_channel() if i == 0 else b"") for i in range(chunks)])


def wide_frame_bag(path: Path, n_ids: int = 20001, frames: int = 3) -> Path:
    """A bag of `frames` DemoFrames with n_ids objects each (20 001 ids: 1.5 MB a frame)."""
    data = _frame_cdr(n_ids)
    body = (_record(Message(channel_id=1, sequence=k, log_time=k * 10**8, publish_time=k * 10**8, data=data))
            for k in range(frames))
    return _bag(path, [_chunk(body, _schema_and_channel())])
