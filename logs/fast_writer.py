"""The official ``mcap`` writer with a lean message path for the 400 Hz lockstep loop.

``mcap.writer.Writer.add_message`` builds a ``Message`` record object and writes it field by
field, and updates the file's statistics and the chunk's bounds message by message (about
3 µs per message here); at ~15 messages per lockstep step that alone would take a large part
of the logging budget. :class:`FastWriter` keeps the official writer for everything else
(header, schemas, channels, attachments, metadata, summary) and replaces two things:

- how a message enters the current chunk: one ``struct`` pack of the record header, the
  bytes, and its entry in the chunk's message index. The chunk's time bounds and the file's
  statistics (counts per channel, first and last log time) are worked out from that index
  when the chunk is closed, once per chunk instead of once per message;
- how a chunk is closed: the same records in the same order (Chunk, its Message Index
  records, its Chunk Index for the summary), compressed with zstd level 1 instead of the
  library's fixed default (level 3). Measured on this stack's lockstep chunks (about 0.9 MB of
  JSON and raw frames each), level 1 is twice as fast (1.75 vs 3.30 ms a chunk) and even
  compresses them slightly better (27 % vs 28 % of their size). Any zstd reader reads either.

The file format is unchanged, which the tests check by reading files back with the official
reader. It relies on private attributes of ``mcap`` 1.6's writer and chunk builder, so the
package is pinned to the 1.6 series; :class:`FastWriter` checks them at construction and
fails loudly if a new version moved them.
"""

from __future__ import annotations

import struct
import zlib
from itertools import chain

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import Chunk, ChunkIndex, MessageIndex
from mcap.writer import CompressionType, IndexType, Writer

_MESSAGE_OPCODE = 0x05
# opcode u8, record length u64, channel id u16, sequence u32, log_time u64, publish_time u64
_HEADER = struct.Struct("<BQHIQQ")
_FIXED_LEN = 2 + 4 + 8 + 8  # the record body before the data
_RECORD_OVERHEAD = 1 + 8 + _FIXED_LEN  # a message record's bytes besides its data
ZSTD_LEVEL = 1  # see the module's docstring
_NO_START = 1 << 64  # above every log time (u64)


class PackedMessageIndex(MessageIndex):
    """A Message Index record written with one ``struct`` pack instead of two calls per
    entry: the same bytes as :meth:`MessageIndex.write` (a chunk of a lockstep log indexes
    thousands of messages, and writing them one by one cost more than compressing it)."""

    def write(self, stream: RecordBuilder) -> None:
        records = self.records
        count = len(records)
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write(
            struct.pack(
                f"<HI{2 * count}Q", self.channel_id, 16 * count, *chain.from_iterable(records)
            )
        )
        stream.finish_record()


class FastWriter(Writer):
    """``mcap.writer.Writer`` with a faster ``add_message`` for chunked files."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        builder = self._Writer__chunk_builder  # type: ignore[attr-defined]
        if builder is None or not hasattr(builder, "record_writer"):
            raise RuntimeError("FastWriter needs a chunked mcap 1.6 writer")
        if (
            self._Writer__compression != CompressionType.ZSTD  # type: ignore[attr-defined]
            or self._Writer__index_types != IndexType.ALL  # type: ignore[attr-defined]
            or not self._Writer__enable_crcs  # type: ignore[attr-defined]
        ):
            raise RuntimeError("FastWriter writes zstd chunks with CRCs and every index")
        self._builder = builder
        self._buffer = builder.record_writer._buffer
        self._stats = self._Writer__statistics  # type: ignore[attr-defined]
        self._chunk_size = self._Writer__chunk_size  # type: ignore[attr-defined]
        self._finalize = self._Writer__finalize_chunk  # type: ignore[attr-defined]
        self._compressor = zstandard.ZstdCompressor(level=ZSTD_LEVEL)

    def _Writer__finalize_chunk(self) -> None:  # the writer calls this name: ours replaces it
        """Close the chunk in progress as the official writer does, with our zstd level; the
        chunk's time bounds and the file's statistics come from its message index."""
        builder = self._builder
        indices = builder.message_indices
        if not indices:
            return  # no message yet (a chunk holding only channel records waits for one)
        stats = self._stats
        counts = stats.channel_message_counts
        start_ns, end_ns = _NO_START, -1
        for channel_id, index in indices.items():
            records = index.records
            counts[channel_id] += len(records)
            stats.message_count += len(records)
            first, last = min(records)[0], max(records)[0]
            start_ns, end_ns = min(start_ns, first), max(end_ns, last)
        if stats.chunk_count == 0 or start_ns < stats.message_start_time:
            stats.message_start_time = start_ns
        stats.message_end_time = max(stats.message_end_time, end_ns)
        stats.chunk_count += 1
        data = builder.end()
        compressed = self._compressor.compress(data)
        write_pending = self._Writer__flush  # type: ignore[attr-defined]
        stream = self._Writer__stream  # type: ignore[attr-defined]
        records_out = self._Writer__record_builder  # type: ignore[attr-defined]
        chunk = Chunk(
            compression="zstd",
            data=compressed,
            message_start_time=start_ns,
            message_end_time=end_ns,
            uncompressed_crc=zlib.crc32(data),
            uncompressed_size=len(data),
        )
        write_pending()
        chunk_offset = stream.tell()
        chunk.write(records_out)
        chunk_length = records_out.count
        write_pending()
        index_offset = stream.tell()
        offsets = {}
        for channel_id, index in indices.items():
            offsets[channel_id] = index_offset + records_out.count
            index.write(records_out)
        index_length = records_out.count
        write_pending()
        self._Writer__chunk_indices.append(  # type: ignore[attr-defined]
            ChunkIndex(
                message_start_time=start_ns,
                message_end_time=end_ns,
                chunk_start_offset=chunk_offset,
                chunk_length=chunk_length,
                message_index_offsets=offsets,
                message_index_length=index_length,
                compression="zstd",
                compressed_size=len(compressed),
                uncompressed_size=len(data),
            )
        )
        builder.reset()
        self._buffer = builder.record_writer._buffer  # end() gave the builder a new one

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        header = _HEADER.pack(
            _MESSAGE_OPCODE, _FIXED_LEN + len(data), channel_id, sequence, log_time, publish_time
        )  # first: a bad argument raises before anything of the message is written
        buffer = self._buffer
        offset = buffer.tell()
        buffer.write(header)
        buffer.write(data)
        index = self._builder.message_indices.get(channel_id)
        if index is None:
            index = self._builder.message_indices[channel_id] = PackedMessageIndex(
                channel_id=channel_id, records=[]
            )
        index.records.append((log_time, offset))
        if offset + _RECORD_OVERHEAD + len(data) > self._chunk_size:  # as the official writer
            self._finalize()
