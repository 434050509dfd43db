"""Reading a demonstration bag in file order, without the summary or footer: a bag cut short by a
crashed recorder still yields the frames that precede the damage (with a warning)."""

from __future__ import annotations

import json
import os
import struct
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any

from mcap.exceptions import EndOfFile, RecordLengthLimitExceeded
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from demo_planner_ros.cancellation import checkpoint
from demo_planner_ros.demonstration.mcap_io.frames import DemoFrameData, frame_from_message, frames_to_demonstration
from demo_planner_ros.demonstration.mcap_io.inflate import BagBoundError, ReadBudget, chunk_records
from demo_planner_ros.demonstration.mcap_io.layout import (
    DEMO_FRAME_TYPE,
    FRAMES_TOPIC,
    GROUND_TRUTH_TOPIC,
    LAYOUT_METADATA_NAME,
    MAX_FRAME_OBJECTS,
    MCAP_MAGIC,
    METADATA_NAME,
    BagError,
)
from demo_planner_ros.demonstration.model import Demonstration
from demo_planner_ros.input_files import MAX_BAG_BYTES, InputFileError, path_exists, read_regular_file

_OPCODES = {int(op) for op in Opcode}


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

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: dict[int, list[Message]] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    def take(self, record: Any) -> None:
        if isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            self.channels[record.id] = record
        elif isinstance(record, Message):
            self.messages.setdefault(record.channel_id, []).append(record)
        elif isinstance(record, Metadata):
            self.metadata[record.name] = dict(record.metadata)


class _RecordStream:
    """The top-level records of an MCAP file in order (mcap's StreamReader, chunks left whole), with
    the byte offset of the record being read: where damage starts, and where reading resumes."""

    def __init__(self, buf: bytes):
        self.buf = buf
        self.offset = len(MCAP_MAGIC)

    def records(self) -> Iterator[Any]:
        source = BytesIO(self.buf)
        source.seek(self.offset)
        # A record longer than the file is a cut or corrupted one (the default limit is 4 GiB).
        reader = StreamReader(source, skip_magic=True, emit_chunks=True, record_size_limit=len(self.buf))
        for record in reader.records:
            # StreamReader reads a record's fields from the file, not from its declared length: a
            # corrupted field length reads into the next records. Such a record is refused here, and
            # reading resumes after its declared length. (Unknown opcodes are skipped unyielded, so
            # the record at `offset` is then not the one yielded: no check.)
            opcode, length = struct.unpack_from("<BQ", self.buf, self.offset)
            if opcode in _OPCODES and source.tell() != self.offset + 9 + length:
                raise ValueError(f"its fields take {source.tell() - self.offset - 9} bytes, its length says {length}")
            yield record
            self.offset = source.tell()


def _scan_mcap(buf: bytes, budget: ReadBudget) -> _Scan:
    """One pass over the data section, within the budget (BagBoundError past it). A damaged chunk (bad
    compressed data, CRC mismatch) or a record whose fields do not parse is skipped with a warning;
    records of unknown opcodes are skipped as MCAP readers do; a record that runs past the end of the
    file ends the pass (truncation)."""
    scan = _Scan()
    stream = _RecordStream(buf)
    while True:
        try:
            for record in stream.records():
                checkpoint()
                if isinstance(record, (DataEnd, Footer)):
                    return scan  # the summary only repeats what the data section held
                if not isinstance(record, Chunk):
                    if isinstance(record, Message):
                        budget.take_message()
                    scan.take(record)
                    continue
                try:
                    inner = list(chunk_records(record, budget))   # all of a chunk or none of it
                except BagBoundError:
                    raise
                except Exception as exc:  # noqa: BLE001 -- one bad chunk must not lose the rest
                    scan.warnings.append(f"unreadable chunk record at byte {stream.offset} skipped "
                                         f"({type(exc).__name__}: {exc})")
                    continue
                for r in inner:
                    scan.take(r)
        except BagBoundError:
            raise
        except (EndOfFile, struct.error, RecordLengthLimitExceeded):
            if stream.offset >= len(buf):
                scan.warnings.append("bag ends without a data-end record or footer; it may be truncated")
            else:
                scan.warnings.append(f"bag is truncated (or a record length is corrupted): the record at byte "
                                     f"{stream.offset} of {len(buf)} runs past the end; kept the frames before it")
            return scan
        except Exception as exc:  # noqa: BLE001 -- one bad record must not lose the rest
            opcode, length = struct.unpack_from("<BQ", buf, stream.offset)
            what = Opcode(opcode).name.lower() if opcode in _OPCODES else f"opcode {opcode:#x}"
            scan.warnings.append(f"unreadable {what} record at byte {stream.offset} skipped "
                                 f"({type(exc).__name__}: {exc})")
            stream.offset += 9 + length  # opcode (1 byte), length (8), then the record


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
    for k, m in enumerate(messages):
        if k % 256 == 0:
            checkpoint()
        try:
            decoded = decoders[m.channel_id](m.data)
        except Exception as exc:  # noqa: BLE001 -- corrupted payloads are dropped one by one
            bad += 1
            first_error = first_error or f"{type(exc).__name__}: {exc}"
            continue
        if len(decoded.object_ids) > MAX_FRAME_OBJECTS:
            raise BagError(f"demonstration: {path}: message {k} on {topic} lists {len(decoded.object_ids)} object "
                           f"ids (at most {MAX_FRAME_OBJECTS} per frame)")
        try:
            frames.append(frame_from_message(decoded))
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
    scan = _scan_mcap(buf, ReadBudget(f"demonstration: {file}"))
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
