"""The official ``mcap`` writer with a lean message path for the 400 Hz lockstep loop.

``mcap.writer.Writer.add_message`` builds a ``Message`` record object and writes it field by
field (about 3 µs per message here); at ~15 messages per lockstep step that alone would take
a large part of the logging budget. :class:`FastWriter` keeps the official writer for
everything (header, schemas, channels, chunk finalisation and compression, indexes, summary)
and only replaces how a message enters the current chunk: one ``struct`` pack of the record
header and the same bookkeeping the chunk builder and the statistics do. The file format is
unchanged, which the tests check by reading files back with the official reader.

It relies on private attributes of ``mcap`` 1.6's writer and chunk builder, so the package
is pinned to the 1.6 series; :func:`FastWriter` checks them at construction and fails loudly
if a new version moved them.
"""

from __future__ import annotations

import struct
from itertools import chain

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import Writer

_MESSAGE_OPCODE = 0x05
# opcode u8, record length u64, channel id u16, sequence u32, log_time u64, publish_time u64
_HEADER = struct.Struct("<BQHIQQ")
_FIXED_LEN = 2 + 4 + 8 + 8  # the record body before the data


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
        self._builder = builder
        self._stats = self._Writer__statistics  # type: ignore[attr-defined]
        self._chunk_size = self._Writer__chunk_size  # type: ignore[attr-defined]
        self._finalize = self._Writer__finalize_chunk  # type: ignore[attr-defined]

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        stats = self._stats
        if stats.message_count == 0 or log_time < stats.message_start_time:
            stats.message_start_time = log_time
        if log_time > stats.message_end_time:
            stats.message_end_time = log_time
        stats.channel_message_counts[channel_id] += 1
        stats.message_count += 1

        builder = self._builder
        buffer = builder.record_writer._buffer
        offset = buffer.tell()
        if builder.num_messages == 0:
            builder.message_start_time = log_time
            builder.message_end_time = log_time
        else:
            if log_time < builder.message_start_time:
                builder.message_start_time = log_time
            if log_time > builder.message_end_time:
                builder.message_end_time = log_time
        index = builder.message_indices.get(channel_id)
        if index is None:
            index = builder.message_indices[channel_id] = PackedMessageIndex(
                channel_id=channel_id, records=[]
            )
        index.records.append((log_time, offset))
        builder.num_messages += 1
        buffer.write(
            _HEADER.pack(
                _MESSAGE_OPCODE,
                _FIXED_LEN + len(data),
                channel_id,
                sequence,
                log_time,
                publish_time,
            )
        )
        buffer.write(data)
        if offset > self._chunk_size:
            self._finalize()
