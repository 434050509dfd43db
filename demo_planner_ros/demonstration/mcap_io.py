"""Demonstration bags: MCAP files of `demo_planner_msgs/msg/DemoFrame`, read and written without ROS.

The files are what `ros2 bag record -s mcap` would produce for the same topics (profile `ros2`,
`ros2msg` schema with the full concatenated definition, `cdr` messages), so `ros2 bag play` can
replay them and the planner can read a live recording. Reading scans the records in file order and
never needs the summary or footer: a bag cut short by a crashed recorder still yields the frames
that precede the damage (with a warning).

`DemoFrameData` is the ROS-free form of one frame; the frame <-> `Demonstration` conversions here
are shared by the bag reader and the ROS layer's topic buffer.
"""

from __future__ import annotations

import json
import os
import re
import struct
import sys
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import cache
from io import BytesIO
from pathlib import Path
from typing import Any

import numpy as np

from demo_planner_ros.demonstration.model import Demonstration
from demo_planner_ros.input_files import MAX_BAG_BYTES, InputFileError, path_exists, read_regular_file

FRAMES_TOPIC = "/demonstration/frames"
GROUND_TRUTH_TOPIC = "/demonstration/ground_truth"
DEMO_FRAME_TYPE = "demo_planner_msgs/msg/DemoFrame"
# Metadata record names: user-facing key/values, and the object order of each topic (so that a
# round trip keeps the id order even when an object is missing from the first frame).
METADATA_NAME = "demonstration"
LAYOUT_METADATA_NAME = "demonstration_layout"

# Small chunks: a truncated bag loses at most one chunk (~60 frames of 3 objects at 16 KiB).
DEFAULT_CHUNK_SIZE = 16 * 1024

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_SEPARATOR = "=" * 80
_PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring"})
_REPO_ROOT = Path(__file__).resolve().parents[2]

# Used only when no .msg file can be found (core installed without ROS): field lines of the Jazzy
# definitions, enough for any ros2msg parser.
_EMBEDDED_MSGS = {
    "demo_planner_msgs/DemoFrame": (
        "std_msgs/Header header\nstring[] object_ids\ngeometry_msgs/Pose[] poses\n"
        "bool[] grasped\nfloat32[] confidence\n"),
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "geometry_msgs/Pose": "Point position\nQuaternion orientation\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
}


class BagError(ValueError):
    """A bag that cannot be read as a demonstration (missing, not MCAP, no DemoFrame messages...)."""


# --------------------------------------------------------------------------------------------
# Frames


@dataclass
class DemoFrameData:
    """One DemoFrame without ROS types.

    stamp: frame time in seconds; poses: (k, 7) x y z qx qy qz qw in frame_id, one per object id;
    grasped: (k,) bool; confidence: (k,) or None when the estimator gives none.
    """

    stamp: float
    frame_id: str
    object_ids: list[str]
    poses: np.ndarray
    grasped: np.ndarray
    confidence: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.stamp = float(self.stamp)
        self.object_ids = [str(i) for i in self.object_ids]
        k = len(self.object_ids)
        self.poses = np.asarray(self.poses, dtype=float)
        if self.poses.size == 0:
            self.poses = np.zeros((0, 7))
        self.grasped = np.asarray(self.grasped, dtype=bool).reshape(-1)
        if self.poses.shape != (k, 7):
            raise ValueError(f"frame at t={self.stamp}: {k} object ids but poses of shape {self.poses.shape}")
        if self.grasped.shape != (k,):
            raise ValueError(f"frame at t={self.stamp}: {k} object ids but {self.grasped.size} grasped flags")
        if len(set(self.object_ids)) != k:
            raise ValueError(f"frame at t={self.stamp}: duplicate object ids {self.object_ids}")
        if self.confidence is not None:
            conf = np.asarray(self.confidence, dtype=float).reshape(-1)
            if conf.size and conf.shape != (k,):
                raise ValueError(f"frame at t={self.stamp}: {k} object ids but {conf.size} confidences")
            # The message uses an empty array for "no confidence".
            self.confidence = conf if conf.size else None

    @classmethod
    def from_mapping(cls, d: Mapping[str, Any]) -> DemoFrameData:
        return cls(stamp=d["stamp"], frame_id=d.get("frame_id", ""), object_ids=list(d["object_ids"]),
                   poses=d["poses"], grasped=d["grasped"], confidence=d.get("confidence"))

    def to_dict(self) -> dict[str, Any]:
        return {"stamp": self.stamp, "frame_id": self.frame_id, "object_ids": list(self.object_ids),
                "poses": self.poses.tolist(), "grasped": self.grasped.tolist(),
                "confidence": None if self.confidence is None else self.confidence.tolist()}


def demonstration_to_frames(demo: Demonstration, frame_id: str = "world") -> list[DemoFrameData]:
    """One frame per time step, every object in every frame (NaN poses are kept as NaN)."""
    frames = []
    for j, t in enumerate(demo.times):
        conf = None if demo.confidence is None else demo.confidence[:, j]
        frames.append(DemoFrameData(stamp=float(t), frame_id=frame_id, object_ids=list(demo.object_ids),
                                    poses=demo.poses[:, j, :], grasped=demo.grasped[:, j], confidence=conf))
    return frames


def frames_to_demonstration(frames: Iterable[DemoFrameData | Mapping[str, Any]],
                            metadata: Mapping[str, str] | None = None,
                            object_ids: Iterable[str] | None = None,
                            warnings: list[str] | None = None) -> Demonstration:
    """Stack frames into a Demonstration.

    Frames are sorted by stamp (duplicates keep the first). Objects are the union of ids in
    first-seen order (after `object_ids` if given). An object missing from a frame gets a NaN pose
    (the segmentation drops such frames), grasped False and confidence 0. A frame without
    confidence, when other frames have it, gets NaN confidence. Problems are appended to `warnings`.
    """
    warns = warnings if warnings is not None else []
    items = [f if isinstance(f, DemoFrameData) else DemoFrameData.from_mapping(f) for f in frames]
    if not items:
        raise ValueError("frames_to_demonstration: no frames")
    items.sort(key=lambda f: f.stamp)  # stable: equal stamps keep arrival order
    kept = [items[0]]
    for f in items[1:]:
        if f.stamp > kept[-1].stamp:
            kept.append(f)
    if len(kept) < len(items):
        warns.append(f"{len(items) - len(kept)} frame(s) with a duplicate stamp dropped")
    frame_ids = sorted({f.frame_id for f in kept})
    if len(frame_ids) > 1:
        warns.append(f"frames use several frame_ids {frame_ids}; poses are taken as they are")

    ids: list[str] = list(dict.fromkeys(object_ids or []))
    index = {oid: i for i, oid in enumerate(ids)}
    for f in kept:
        for oid in f.object_ids:
            if oid not in index:
                index[oid] = len(ids)
                ids.append(oid)
    n, t = len(ids), len(kept)
    poses = np.full((n, t, 7), np.nan)
    grasped = np.zeros((n, t), dtype=bool)
    has_conf = any(f.confidence is not None for f in kept)
    confidence = np.zeros((n, t)) if has_conf else None
    missing_conf = 0
    for j, f in enumerate(kept):
        rows = [index[oid] for oid in f.object_ids]
        poses[rows, j] = f.poses
        grasped[rows, j] = f.grasped
        if confidence is not None:
            if f.confidence is not None:
                confidence[rows, j] = f.confidence
            elif rows:
                confidence[rows, j] = np.nan
                missing_conf += 1
    if missing_conf:
        warns.append(f"{missing_conf} frame(s) carry no confidence while others do; set to NaN")
    meta = dict(metadata or {})
    if frame_ids and "frame_id" not in meta:
        meta["frame_id"] = frame_ids[0]
    return Demonstration(object_ids=ids, times=np.array([f.stamp for f in kept]), poses=poses,
                         grasped=grasped, confidence=confidence, metadata=meta)


def _frame_to_message(frame: DemoFrameData) -> dict[str, Any]:
    """The frame as the nested dict mcap_ros2's encoder takes."""
    ns = _seconds_to_ns(frame.stamp)
    sec, nanosec = divmod(ns, 1_000_000_000)
    poses = [{"position": {"x": p[0], "y": p[1], "z": p[2]},
              "orientation": {"x": p[3], "y": p[4], "z": p[5], "w": p[6]}} for p in frame.poses.tolist()]
    conf = [] if frame.confidence is None else frame.confidence.astype(np.float32).tolist()
    return {"header": {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": frame.frame_id},
            "object_ids": list(frame.object_ids), "poses": poses, "grasped": frame.grasped.tolist(),
            "confidence": conf}


def _frame_from_message(msg: Any) -> DemoFrameData:
    """Frame from a decoded DemoFrame (attribute access, as mcap_ros2 decodes it)."""
    stamp = (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) / 1e9
    poses = np.array([[p.position.x, p.position.y, p.position.z, p.orientation.x, p.orientation.y,
                       p.orientation.z, p.orientation.w] for p in msg.poses], dtype=float).reshape(-1, 7)
    conf = np.asarray(msg.confidence, dtype=np.float32)
    return DemoFrameData(stamp=stamp, frame_id=msg.header.frame_id, object_ids=list(msg.object_ids),
                         poses=poses, grasped=np.asarray(msg.grasped, dtype=bool),
                         confidence=conf.astype(float) if conf.size else None)


def _seconds_to_ns(t: float) -> int:
    if not np.isfinite(t) or t < 0:
        raise ValueError(f"frame time {t} s cannot be stored (MCAP times are non-negative nanoseconds)")
    return int(round(t * 1e9))


# --------------------------------------------------------------------------------------------
# Schema text


def _share_dirs() -> list[Path]:
    dirs = [Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    dirs += [Path(sys.prefix) / "share", Path(sys.executable).parent.parent / "share",
             _REPO_ROOT / ".venv" / "share", Path("/opt/ros/jazzy/share")]
    return list(dict.fromkeys(dirs))


def _msg_text(type_name: str) -> str:
    """Text of a .msg file for `pkg/Name`: the repo's msg_schemas for our package, else a ROS share
    folder, else the embedded copy."""
    pkg, name = type_name.split("/")
    candidates = [_REPO_ROOT / "msg_schemas" / "msg" / f"{name}.msg"] if pkg == "demo_planner_msgs" else []
    candidates += [d / pkg / "msg" / f"{name}.msg" for d in _share_dirs()]
    for path in candidates:
        if path.is_file():
            return path.read_text()
    if type_name in _EMBEDDED_MSGS:
        return _EMBEDDED_MSGS[type_name]
    raise FileNotFoundError(f"no .msg definition found for {type_name}")


def _msg_dependencies(text: str, package: str) -> list[str]:
    """Sorted `pkg/Name` of the non-primitive field types (rosbag2 keeps them in a std::set)."""
    deps = set()
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        ftype = re.split(r"[\s\[<]", line, maxsplit=1)[0]
        if ftype in _PRIMITIVE_TYPES:
            continue
        parts = ftype.split("/")
        deps.add(f"{parts[0]}/{parts[-1]}" if len(parts) > 1 else f"{package}/{ftype}")
    return sorted(deps)


@cache
def full_message_definition(type_name: str = DEMO_FRAME_TYPE) -> str:
    """The `ros2msg` concatenated definition, laid out as rosbag2's LocalMessageDefinitionSource does:
    the message text, then depth-first each dependency once as `\\n` + 80 `=` + `MSG: pkg/Name`."""
    pkg, *_, name = type_name.split("/")
    seen: set[str] = set()

    def expand(short: str) -> str:
        text = _msg_text(short)
        out = text
        for dep in _msg_dependencies(text, short.split("/")[0]):
            if dep not in seen:
                seen.add(dep)
                out += f"\n{_SEPARATOR}\nMSG: {dep}\n" + expand(dep)
        return out

    return expand(f"{pkg}/{name}")


# --------------------------------------------------------------------------------------------
# Writing


def write_demonstration_bag(path: str | os.PathLike, demo: Demonstration,
                            ground_truth: Demonstration | None = None, task: str = "",
                            frame_id: str = "world", extra_metadata: Mapping[str, str] | None = None,
                            chunk_size: int = DEFAULT_CHUNK_SIZE) -> Path:
    """Write `demo` (and `ground_truth`) as DemoFrame messages on FRAMES_TOPIC (GROUND_TRUTH_TOPIC).

    log_time = publish_time = frame time in ns; the two topics are interleaved in time like a live
    recording. Metadata record "demonstration" holds demo.metadata, "task" (the argument, else
    demo.metadata["task"]), "frame_id" and `extra_metadata`. Written to a temporary file and renamed,
    so a failed write never leaves a half bag under `path`. Returns the path.
    """
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    path = Path(path)
    streams = [(FRAMES_TOPIC, demonstration_to_frames(demo, frame_id))]
    if ground_truth is not None:
        streams.append((GROUND_TRUTH_TOPIC, demonstration_to_frames(ground_truth, frame_id)))
    # Messages as (log_time, order, topic, frame); validates the times before anything is written.
    timeline = sorted((_seconds_to_ns(f.stamp), k, j, topic, f)
                      for k, (topic, frames) in enumerate(streams) for j, f in enumerate(frames))

    meta = {str(k): str(v) for k, v in demo.metadata.items()}
    meta["task"] = task or meta.get("task", "")
    meta["frame_id"] = frame_id
    meta.update({str(k): str(v) for k, v in (extra_metadata or {}).items()})
    layout = {FRAMES_TOPIC: json.dumps(list(demo.object_ids))}
    if ground_truth is not None:
        layout[GROUND_TRUTH_TOPIC] = json.dumps(list(ground_truth.object_ids))

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    try:
        with open(tmp, "wb") as stream:
            writer = Writer(stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
            # Metadata first: it lands before the chunks and survives a truncation.
            writer.add_metadata(METADATA_NAME, meta)
            writer.add_metadata(LAYOUT_METADATA_NAME, layout)
            writer.add_metadata("rosbag2", _rosbag2_metadata(timeline, meta))
            schema = writer.register_msgdef(DEMO_FRAME_TYPE, full_message_definition(DEMO_FRAME_TYPE))
            for seq, (ns, _, _, topic, frame) in enumerate(timeline):
                writer.write_message(topic, schema, _frame_to_message(frame), log_time=ns,
                                     publish_time=ns, sequence=seq)
            writer.finish()
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _rosbag2_metadata(timeline: list[tuple], meta: Mapping[str, str]) -> dict[str, str]:
    """The "rosbag2" record rosbag2_storage_mcap writes: a BagMetadata YAML (it reads back
    custom_data and ros_distro from it) and ROS_DISTRO."""
    import yaml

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
            {"topic_metadata": {"name": topic, "type": DEMO_FRAME_TYPE, "serialization_format": "cdr",
                                "offered_qos_profiles": [], "type_description_hash": ""},
             "message_count": n} for topic, n in counts.items()],
        "compression_format": "", "compression_mode": "", "relative_file_paths": [], "files": [],
        "custom_data": dict(meta), "ros_distro": "jazzy",
    }
    return {"serialized_metadata": yaml.safe_dump(bag, sort_keys=False), "ROS_DISTRO": "jazzy"}


# --------------------------------------------------------------------------------------------
# Reading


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
        for offset, opcode, body in _split_records(buf, len(_MCAP_MAGIC), len(buf)):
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
            frames.append(_frame_from_message(decoders[m.channel_id](m.data)))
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
    if not buf.startswith(_MCAP_MAGIC):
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
