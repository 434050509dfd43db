"""Reading a demonstration bag in file order, without the summary or footer: a bag cut short by a
crashed recorder still yields the frames that precede the damage (with a warning)."""

from __future__ import annotations

import json
import os
import struct
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any

from demo_planner_ros.demonstration.mcap_io.frames import DemoFrameData, frame_from_message, frames_to_demonstration
from demo_planner_ros.demonstration.mcap_io.layout import (
    DEMO_FRAME_TYPE,
    FRAMES_TOPIC,
    GROUND_TRUTH_TOPIC,
    LAYOUT_METADATA_NAME,
    MCAP_MAGIC,
    METADATA_NAME,
    BagError,
)
from demo_planner_ros.demonstration.model import Demonstration
from demo_planner_ros.input_files import MAX_BAG_BYTES, InputFileError, path_exists, read_regular_file


@dataclass
class BagContents:
    """What a demonstration bag holds.

    metadata: the "demonstration" record (task, frame_id, ...); frames: the per-frame records of the
    main topic as read, sorted by stamp; topics: message count per topic; warnings: what was
    recovered from or dropped (truncation, undecodable messages...).
    """

    demonstration: Demonstration
    ground_truth: Demonstration | None
    metadata: dict[str, str]
    warnings: list[str] = field(default_factory=list)
    frames: list[DemoFrameData] = field(default_factory=list)
    topics: dict[str, int] = field(default_factory=dict)


@dataclass
class _Scan:
    """Records of one linear pass over an MCAP file."""

    schemas: dict[int, Any] = field(default_factory=dict)
    channels: dict[int, Any] = field(default_factory=dict)
    messages: dict[int, list[Any]] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    orphans: int = 0


class _Truncated(Exception):
    pass


def _split_records(buf: bytes, pos: int, end: int):
    """Yield (offset, opcode, body) of the records in buf[pos:end]; _Truncated at a cut record."""
    while pos < end:
        if end - pos < 9:
            raise _Truncated(pos)
        opcode = buf[pos]
        (length,) = struct.unpack_from("<Q", buf, pos + 1)
        if length > end - pos - 9:
            raise _Truncated(pos)
        yield pos, opcode, buf[pos + 9: pos + 9 + length]
        pos += 9 + length


def _scan_mcap(buf: bytes) -> _Scan:
    from mcap.data_stream import ReadDataStream
    from mcap.opcode import Opcode
    from mcap.records import Channel, Message, Metadata, Schema

    scan = _Scan()
    known = {int(op) for op in Opcode}

    def take(opcode: int, body: bytes) -> None:
        stream = ReadDataStream(BytesIO(body))
        if opcode == Opcode.SCHEMA:
            s = Schema.read(stream)
            scan.schemas[s.id] = s
        elif opcode == Opcode.CHANNEL:
            c = Channel.read(stream)
            scan.channels[c.id] = c
        elif opcode == Opcode.MESSAGE:
            m = Message.read(stream, len(body))
            scan.messages.setdefault(m.channel_id, []).append(m)
        elif opcode == Opcode.METADATA:
            md = Metadata.read(stream)
            scan.metadata[md.name] = dict(md.metadata)

    def take_chunk(body: bytes) -> None:
        # Chunk: start, end (u64), uncompressed size (u64), crc (u32), compression (str), records.
        _, _, size, crc = struct.unpack_from("<QQQI", body, 0)
        (clen,) = struct.unpack_from("<I", body, 28)
        compression = body[32:32 + clen].decode()
        (dlen,) = struct.unpack_from("<Q", body, 32 + clen)
        data = body[40 + clen: 40 + clen + dlen]
        if len(data) != dlen:
            raise ValueError("chunk data is shorter than its declared length")
        if compression == "zstd":
            import zstandard
            data = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        elif compression == "lz4":
            import lz4.frame
            data = lz4.frame.decompress(data)
        elif compression:
            raise ValueError(f"unsupported chunk compression {compression!r}")
        if crc and zlib.crc32(data) != crc:
            raise ValueError("chunk CRC mismatch")
        for _, opcode, rec in _split_records(data, 0, len(data)):
            take(opcode, rec)

    try:
        for offset, opcode, body in _split_records(buf, len(MCAP_MAGIC), len(buf)):
            if opcode == Opcode.DATA_END or opcode == Opcode.FOOTER:
                return scan  # the summary only repeats what the data section held
            if opcode not in known and opcode < 0x80:
                scan.warnings.append(f"invalid record (opcode {opcode:#x}) at byte {offset} of {len(buf)}; "
                                     "bag is corrupted from there, reading stopped")
                return scan
            try:
                if opcode == Opcode.CHUNK:
                    take_chunk(body)
                else:
                    take(opcode, body)
            except Exception as exc:  # noqa: BLE001 -- one bad record must not lose the rest
                what = Opcode(opcode).name.lower() if opcode in known else f"opcode {opcode:#x}"
                scan.warnings.append(f"unreadable {what} record at byte {offset} skipped "
                                     f"({type(exc).__name__}: {exc})")
    except _Truncated as cut:
        scan.warnings.append(f"bag is truncated (or a record length is corrupted): the record at byte "
                             f"{cut.args[0]} of {len(buf)} runs past the end; kept the frames before it")
        return scan
    scan.warnings.append("bag ends without a data-end record or footer; it may be truncated")
    return scan


def _resolve_bag_file(path: Path) -> Path:
    if path_exists(path) and path.is_dir():  # a rosbag2 bag folder
        files = sorted(path.glob("*.mcap"))
        if len(files) != 1:
            raise BagError(f"{path}: expected one .mcap file in the bag folder, found {len(files)}")
        return files[0]
    if not path_exists(path):
        raise BagError(f"{path}: file not found")
    return path


def _decode_topic(scan: _Scan, topic: str, path: Path, warnings: list[str]) -> list[DemoFrameData] | None:
    """Frames of `topic`, None if the topic has no messages at all."""
    from mcap_ros2.decoder import DecoderFactory

    channels = [c for c in scan.channels.values() if c.topic == topic]
    messages = [m for c in channels for m in scan.messages.get(c.id, [])]
    if not messages:
        return None
    factory = DecoderFactory()
    decoders = {}
    for c in channels:
        schema = scan.schemas.get(c.schema_id)
        if schema is None:
            raise BagError(f"{path}: topic {topic} has no schema record")
        if schema.name.split("/")[0] != "demo_planner_msgs" or schema.name.split("/")[-1] != "DemoFrame":
            raise BagError(f"{path}: topic {topic} carries {schema.name}, not {DEMO_FRAME_TYPE}")
        try:
            decoder = factory.decoder_for(c.message_encoding, schema)
        except Exception as exc:  # a broken schema text
            raise BagError(f"{path}: cannot parse the {schema.name} schema of topic {topic} ({exc})") from exc
        if decoder is None:
            raise BagError(f"{path}: topic {topic} uses encoding {c.message_encoding!r}/{schema.encoding!r}, "
                           "expected cdr/ros2msg")
        decoders[c.id] = decoder
    frames, bad, first_error = [], 0, ""
    for m in messages:
        try:
            frames.append(frame_from_message(decoders[m.channel_id](m.data)))
        except Exception as exc:  # noqa: BLE001 -- corrupted payloads are dropped one by one
            bad += 1
            first_error = first_error or f"{type(exc).__name__}: {exc}"
    if bad:
        warnings.append(f"{topic}: {bad} of {len(messages)} message(s) could not be decoded "
                        f"and were dropped (first: {first_error})")
    return frames


def read_demonstration_bag(path: str | os.PathLike, topic: str = FRAMES_TOPIC,
                           ground_truth_topic: str | None = GROUND_TRUTH_TOPIC) -> BagContents:
    """Read a demonstration (and its ground truth, if the bag has that topic) from an MCAP bag.

    `path` may be an .mcap file or a rosbag2 folder holding one. Damaged bags give the frames that
    could be read, with warnings; a bag with nothing usable raises BagError.
    """
    path = Path(path)
    file = _resolve_bag_file(path)
    try:
        buf = read_regular_file("demonstration", file, MAX_BAG_BYTES)
    except InputFileError as exc:
        raise BagError(str(exc)) from None
    except OSError as exc:
        raise BagError(f"{file}: cannot read ({exc.strerror or exc})") from exc
    if not buf.startswith(MCAP_MAGIC):
        hint = " (it looks like a rosbag2 SQLite .db3 bag)" if buf.startswith(b"SQLite format 3") else ""
        raise BagError(f"{file}: not an MCAP file{hint}")
    scan = _scan_mcap(buf)
    warnings = list(scan.warnings)
    orphans = sum(len(v) for cid, v in scan.messages.items() if cid not in scan.channels)
    if orphans:
        warnings.append(f"{orphans} message(s) reference a channel whose record was lost; dropped")
    topics = {c.topic: len(scan.messages.get(c.id, [])) for c in scan.channels.values()}

    frames = _decode_topic(scan, topic, file, warnings)
    if not frames:
        found = ", ".join(f"{t} ({n})" for t, n in topics.items()) or "none"
        detail = f"; {' ; '.join(warnings)}" if warnings else ""
        raise BagError(f"{file}: no DemoFrame messages on topic {topic} (topics found: {found}){detail}")

    metadata = dict(scan.metadata.get(METADATA_NAME, {}))
    layout = scan.metadata.get(LAYOUT_METADATA_NAME, {})
    demo = frames_to_demonstration(frames, metadata, _layout_ids(layout, topic, warnings), warnings)
    gt = None
    if ground_truth_topic and ground_truth_topic != topic:
        try:
            gt_frames = _decode_topic(scan, ground_truth_topic, file, warnings)
        except BagError as exc:
            warnings.append(f"ground truth ignored: {exc}")
            gt_frames = None
        if gt_frames:
            gt = frames_to_demonstration(gt_frames, metadata, _layout_ids(layout, ground_truth_topic, warnings),
                                         warnings)
    frames.sort(key=lambda f: f.stamp)
    return BagContents(demonstration=demo, ground_truth=gt, metadata=metadata, warnings=warnings,
                       frames=frames, topics=topics)


def _layout_ids(layout: Mapping[str, str], topic: str, warnings: list[str]) -> list[str] | None:
    if topic not in layout:
        return None
    try:
        ids = json.loads(layout[topic])
        if isinstance(ids, list) and all(isinstance(i, str) for i in ids):
            return ids
    except ValueError:
        pass
    warnings.append(f"unreadable object order for {topic} in the bag metadata; using first-seen order")
    return None
