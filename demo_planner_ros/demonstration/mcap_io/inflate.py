"""The records of an MCAP chunk, decompressed as a stream within a budget of bytes and messages.

The file bound (input_files.MAX_BAG_BYTES) says nothing of what a chunk inflates to: a 27 KB bag
whose one zstd chunk inflates to 256 MiB of 1.7 M messages took 75 s and 3 GB of memory to read
with mcap's `breakup_chunk`, which inflates a chunk whole and keeps every record (2026-12-24).
Here a chunk is refused before it is inflated when it declares more than the bounds allow, and is
never inflated past what it declares (a large one piece by piece while its records are parsed); the
bytes and the messages of the whole bag are counted against a `ReadBudget`, and the read stops with
BagError naming the bound as soon as one is passed. Every 1024 records it is a cancellation checkpoint.
"""

from __future__ import annotations

import io
import zlib
from collections.abc import Iterator
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Schema

from demo_planner_ros.cancellation import checkpoint
from demo_planner_ros.demonstration.mcap_io.layout import BagError
from demo_planner_ros.input_files import MIB

# A 2-minute 30 Hz recording of 20 objects (with its ground-truth topic) inflates to about 10 MB
# in 7 200 messages: the bounds leave room for recordings 25 times as long (a DemoFrame of 20
# objects is 1.4 KB). Reading stops at the message bound after 1.4 s and 0.12 GB (the bomb above, spread
# over chunks that each pass the chunk bound).
MAX_BAG_INFLATED_BYTES = 256 * MIB
MAX_BAG_MESSAGES = 200_000
# Writers chunk at 16 KiB (ours), 768 KiB (rosbag2) or 1 MiB (mcap's default): a chunk that declares
# more than this is refused before it is inflated.
MAX_CHUNK_INFLATED_BYTES = 64 * MIB
_CHECK_EVERY = 1024      # records between cancellation checkpoints (a record parses in about 2 us)
# Chunks up to this size are inflated in one bounded read and parsed from memory; larger ones as a
# stream. shelf_3's bag, fastest of 40 reads: mcap's breakup_chunk 62 ms, all chunks streamed 83 ms,
# small chunks whole 68 ms (2026-12-24, a loaded machine).
_WHOLE_CHUNK_BYTES = 4 * MIB


class BagBoundError(BagError):
    """A bag over a read bound: the read stops (no frames of a partly read bag are kept)."""


class ReadBudget:
    """What one bag may still inflate to, in bytes and in messages."""

    def __init__(self, where: str, max_bytes: int = MAX_BAG_INFLATED_BYTES, max_messages: int = MAX_BAG_MESSAGES):
        self.where = where
        self.max_bytes, self.max_messages = max_bytes, max_messages
        self.bytes = self.messages = 0

    def take_bytes(self, n: int) -> None:
        self.bytes += n
        if self.bytes > self.max_bytes:
            raise BagBoundError(f"{self.where}: its chunks inflate to more than {self.max_bytes / MIB:g} MiB "
                           f"(the bound on what a bag decompresses to)")

    def take_message(self) -> None:
        self.messages += 1
        if self.messages > self.max_messages:
            raise BagBoundError(f"{self.where}: more than {self.max_messages} messages (the bound on messages per bag)")


class _Counted(io.RawIOBase):
    """A decompressed stream whose bytes are counted against the chunk's declared size and the budget."""

    def __init__(self, raw: Any, declared: int, budget: ReadBudget, crc: bool):
        self._raw, self._declared, self._budget = raw, declared, budget
        self.count = 0
        self.crc = 0 if crc else None

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        n = self._raw.readinto(buffer)
        if n:
            self.count += n
            if self.count > self._declared:
                raise BagError(f"{self._budget.where}: a chunk inflates past its declared "
                               f"{self._declared} bytes")
            self._budget.take_bytes(n)
            if self.crc is not None:
                self.crc = zlib.crc32(memoryview(buffer)[:n], self.crc)
        return n


def _decompressed(chunk: Chunk) -> Any:
    source = io.BytesIO(chunk.data)
    if chunk.compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().stream_reader(source, read_across_frames=True)
    if chunk.compression == "lz4":
        import lz4.frame

        return lz4.frame.LZ4FrameFile(source, mode="rb")
    if chunk.compression == "":
        return source
    raise BagError(f"unsupported chunk compression {chunk.compression!r}")


def chunk_records(chunk: Chunk, budget: ReadBudget) -> Iterator[Any]:
    """The Schema, Channel and Message records of a chunk (others skipped), within the budget. A
    chunk that declares more than the chunk bound or the budget's rest is refused before anything is
    inflated; one that inflates past what it declares is refused as it does."""
    if chunk.uncompressed_size > MAX_CHUNK_INFLATED_BYTES:
        raise BagBoundError(f"{budget.where}: a chunk declares {chunk.uncompressed_size / MIB:.1f} MiB inflated, over "
                            f"the {MAX_CHUNK_INFLATED_BYTES / MIB:g} MiB bound per chunk")
    if chunk.uncompressed_size > budget.max_bytes - budget.bytes:
        raise BagBoundError(f"{budget.where}: a chunk declares {chunk.uncompressed_size / MIB:.1f} MiB inflated, over "
                            f"the {budget.max_bytes / MIB:g} MiB bound on what a bag decompresses to")
    counted = _Counted(_decompressed(chunk), chunk.uncompressed_size, budget, chunk.uncompressed_crc != 0)
    if chunk.uncompressed_size <= _WHOLE_CHUNK_BYTES:
        data = io.BufferedReader(counted, buffer_size=chunk.uncompressed_size + 1).read(chunk.uncompressed_size + 1)
        stream = ReadDataStream(io.BytesIO(data))
    else:
        stream = ReadDataStream(io.BufferedReader(counted, buffer_size=256 * 1024))
    records = 0
    while stream.count < chunk.uncompressed_size:
        records += 1
        if records % _CHECK_EVERY == 0:
            checkpoint()
        opcode = stream.read1()
        length = stream.read8()
        if opcode == Opcode.MESSAGE:
            budget.take_message()
            yield Message.read(stream, length)
        elif opcode == Opcode.CHANNEL:
            yield Channel.read(stream)
        elif opcode == Opcode.SCHEMA:
            yield Schema.read(stream)
        else:
            stream.read(length)
    if counted.crc is not None and counted.crc != chunk.uncompressed_crc:
        raise BagError(f"{budget.where}: chunk CRC mismatch (the chunk is damaged)")
