"""Read a mars-sitl MCAP log, complete or damaged (LOGGING.md, "Crash behaviour").

A complete file (footer and summary present) is read through the index. A file without a
summary, typically one left behind by a killed writer, is read by a streaming pass that keeps
every complete chunk and stops at the first truncated record. Every reading command of
``mars-logs`` goes through :func:`open_log`, so all of them share that fallback.
"""

from __future__ import annotations

import heapq
import itertools
import os
import struct
from collections.abc import Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, NamedTuple

import orjson
import zstandard
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from logs.raw_frame import decode_raw_frame
from logs.topics import NS_PER_S, RAW_MESSAGE_ENCODING, RAW_PREFIX, RAW_SCHEMA_NAME

MCAP_MAGIC = b"\x89MCAP0\r\n"
# Errors a damaged file raises while being read: a clean cut (EndOfFile, an McapError), a cut
# inside a fixed-size field (struct.error), garbage lengths or strings (ValueError, Unicode),
# a chunk whose compressed bytes are damaged (zstandard's own error class, no ValueError).
READ_ERRORS = (
    McapError,
    struct.error,
    ValueError,
    EOFError,
    OSError,
    MemoryError,
    zstandard.ZstdError,
)


class LogError(Exception):
    """A log that cannot be read as asked; the message is one sentence for the user."""


class LogMessage(NamedTuple):
    """One message: its channel's topic, log_time and publish_time in ns, the payload."""

    topic: str
    log_time: int
    publish_time: int
    data: bytes


@dataclass(frozen=True)
class ChannelInfo:
    """A channel as the file declares it, with the number of messages that can be read."""

    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes = field(repr=False)
    metadata: dict[str, str]
    count: int

    @property
    def is_raw(self) -> bool:
        """A raw MAVLink frame channel (``mavmcap.RawFrame`` under ``/mavlink/raw/``)."""
        return (
            self.topic.startswith(RAW_PREFIX)
            and self.schema_name == RAW_SCHEMA_NAME
            and self.message_encoding == RAW_MESSAGE_ENCODING
        )

    @property
    def is_json(self) -> bool:
        return self.message_encoding == "json"


@dataclass(frozen=True)
class LogAttachment:
    name: str
    media_type: str
    log_time: int
    create_time: int
    data: bytes = field(repr=False)


@dataclass
class _Scan:
    """What one streaming pass over a file found."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    attachments: list[Attachment] = field(default_factory=list)
    start_log_time: int | None = None
    end_log_time: int | None = None
    bad_chunks: int = 0
    stop_reason: str | None = None  # why the pass ended before a footer, if it did


def _stop_reason(exc: BaseException) -> str:
    if isinstance(exc, EndOfFile | struct.error):
        return "a record cut short by the end of the file"
    return f"a damaged record ({type(exc).__name__}: {exc})"


def _stream_records(stream: BinaryIO, scan: _Scan) -> Iterator[Any]:
    """Every record of a file in order, chunks opened; ends quietly at damage.

    A chunk that fails to decompress or whose CRC is wrong is skipped and counted in
    ``scan.bad_chunks``; the first error in the record framing itself ends the pass, with the
    reason in ``scan.stop_reason``.
    """
    reader = StreamReader(stream, emit_chunks=True, record_size_limit=1 << 32)
    records = reader.records
    while True:
        try:
            record = next(records)
        except StopIteration:
            return
        except READ_ERRORS as exc:
            scan.stop_reason = _stop_reason(exc)
            return
        if isinstance(record, Chunk):
            try:
                inner = breakup_chunk(record, validate_crc=True)
            except READ_ERRORS:
                scan.bad_chunks += 1
                continue
            yield from inner
        else:
            yield record


def _scan_file(path: Path) -> _Scan:
    """One streaming pass: schemas, channels, per-channel counts, time range, metadata."""
    scan = _Scan()
    with path.open("rb") as stream:
        for record in _stream_records(stream, scan):
            if isinstance(record, Message):
                if record.channel_id not in scan.channels:
                    continue  # its channel record was lost with a damaged chunk
                scan.counts[record.channel_id] = scan.counts.get(record.channel_id, 0) + 1
                t = record.log_time
                if scan.start_log_time is None or t < scan.start_log_time:
                    scan.start_log_time = t
                if scan.end_log_time is None or t > scan.end_log_time:
                    scan.end_log_time = t
            elif isinstance(record, Schema):
                scan.schemas.setdefault(record.id, record)
            elif isinstance(record, Channel):
                scan.channels.setdefault(record.id, record)
            elif isinstance(record, Metadata):
                scan.metadata.append(record)
            elif isinstance(record, Attachment):
                scan.attachments.append(record)
    return scan


def _iter_streaming(
    path: Path,
    topics: Collection[str] | None,
    start_log_time: int | None,
    end_log_time: int | None,
) -> Iterator[LogMessage]:
    """Messages of a file without a usable index, in log_time order.

    Chunks are read in file order; messages of one chunk are held in a heap and released once
    the next chunk starts later than they do, so overlapping chunks still come out sorted
    while memory stays at about one chunk.
    """
    scan = _Scan()
    channels: dict[int, Channel] = {}
    pending: list[tuple[int, int, LogMessage]] = []
    order = itertools.count()
    with path.open("rb") as stream:
        reader = StreamReader(stream, emit_chunks=True, record_size_limit=1 << 32)
        records = reader.records
        while True:
            try:
                record = next(records)
            except (StopIteration, *READ_ERRORS):
                break
            if isinstance(record, Chunk):
                while pending and pending[0][0] <= record.message_start_time:
                    yield heapq.heappop(pending)[2]
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except READ_ERRORS:
                    scan.bad_chunks += 1
                    continue
            else:
                inner = [record]
            for item in inner:
                if isinstance(item, Channel):
                    channels.setdefault(item.id, item)
                elif isinstance(item, Message):
                    channel = channels.get(item.channel_id)
                    if channel is None or (topics is not None and channel.topic not in topics):
                        continue
                    t = item.log_time
                    if start_log_time is not None and t < start_log_time:
                        continue
                    if end_log_time is not None and t >= end_log_time:
                        continue
                    message = LogMessage(channel.topic, t, item.publish_time, item.data)
                    heapq.heappush(pending, (t, next(order), message))
            if not isinstance(record, Chunk):
                # an unchunked message is released as soon as nothing earlier can follow
                while pending and pending[0][0] <= getattr(record, "log_time", -1):
                    yield heapq.heappop(pending)[2]
    while pending:
        yield heapq.heappop(pending)[2]


@dataclass
class LogFile:
    """An opened log. Build it with :func:`open_log`.

    ``complete`` is True when the file ends with a footer and a summary, i.e. the writer
    finished it; otherwise every query reads the file by streaming.
    """

    path: Path
    complete: bool
    channels: dict[str, ChannelInfo]
    metadata: dict[str, dict[str, str]]
    attachments: list[LogAttachment]
    message_count: int
    start_log_time: int | None  # ns, None when the file has no message
    end_log_time: int | None
    bad_chunks: int = 0  # chunks skipped by the streaming read (corrupt, not just cut)
    stop_reason: str | None = None  # where the streaming read of a damaged file stopped

    @property
    def duration_s(self) -> float:
        if self.start_log_time is None or self.end_log_time is None:
            return 0.0
        return (self.end_log_time - self.start_log_time) / NS_PER_S

    def raw_topics(self) -> list[str]:
        return [topic for topic, info in self.channels.items() if info.is_raw]

    def json_topics(self) -> list[str]:
        return [topic for topic, info in self.channels.items() if info.is_json]

    def check_topics(self, topics: Collection[str]) -> None:
        """Raise :class:`LogError` naming the first topic the file does not have."""
        for topic in topics:
            if topic not in self.channels:
                known = ", ".join(sorted(self.channels)) or "none"
                raise LogError(f"{self.path.name} has no topic {topic!r} (topics: {known})")

    def iter_messages(
        self,
        topics: Collection[str] | None = None,
        start_log_time: int | None = None,
        end_log_time: int | None = None,
    ) -> Iterator[LogMessage]:
        """Messages in log_time order, optionally of some topics and from ``start_log_time``
        (inclusive, ns) to ``end_log_time`` (exclusive, ns).

        Unknown topics raise :class:`LogError`. The indexed reader seeks through the chunk
        index; a file without a summary is read by streaming.
        """
        if topics is not None:
            topics = set(topics)
            self.check_topics(topics)
        if self.complete:
            yield from self._iter_indexed(topics, start_log_time, end_log_time)
        else:
            yield from _iter_streaming(self.path, topics, start_log_time, end_log_time)

    def _iter_indexed(
        self, topics: set[str] | None, start: int | None, end: int | None
    ) -> Iterator[LogMessage]:
        with self.path.open("rb") as stream:
            # chunk CRCs checked: a damaged chunk is named, not decoded into garbage messages
            reader = SeekingReader(stream, validate_crcs=True, record_size_limit=1 << 32)
            try:
                for _schema, channel, message in reader.iter_messages(
                    topics=None if topics is None else sorted(topics),
                    starting_at=start,
                    ending_before=end,
                    log_time_order=True,
                ):
                    yield LogMessage(
                        channel.topic, message.log_time, message.publish_time, message.data
                    )
            except READ_ERRORS as exc:
                raise LogError(f"{self.path.name} is damaged inside its data ({exc})") from exc


def _check_header(path: Path) -> None:
    if not path.exists():
        raise LogError(f"{path} does not exist")
    if path.is_dir():
        raise LogError(f"{path} is a directory, not an MCAP file")
    try:
        size = path.stat().st_size
        with path.open("rb") as stream:
            head = stream.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise LogError(f"{path} cannot be read ({exc.strerror or exc})") from exc
    if size == 0:
        raise LogError(
            f"{path} is empty (a writer killed before its first chunk leaves nothing to read)"
        )
    if head != MCAP_MAGIC:
        raise LogError(f"{path} is not an MCAP file (its first bytes are not the MCAP magic)")


def _read_summary(path: Path):
    """The summary of a finished file, or None when the file has no footer or no summary."""
    with path.open("rb") as stream:
        try:
            reader = SeekingReader(stream, record_size_limit=1 << 32)
            summary = reader.get_summary()
            if summary is None:
                return None, [], []
            metadata = list(reader.iter_metadata())
            attachments = list(reader.iter_attachments())
        except READ_ERRORS:
            return None, [], []
    return summary, metadata, attachments


def _channel_infos(
    channels: dict[int, Channel], schemas: dict[int, Schema], counts: dict[int, int]
) -> dict[str, ChannelInfo]:
    infos: dict[str, ChannelInfo] = {}
    for channel_id, channel in sorted(channels.items()):
        schema = schemas.get(channel.schema_id)
        count = counts.get(channel_id, 0)
        if channel.topic in infos:  # two channels on one topic: report them as one
            count += infos[channel.topic].count
        infos[channel.topic] = ChannelInfo(
            topic=channel.topic,
            message_encoding=channel.message_encoding,
            schema_name=schema.name if schema else "",
            schema_encoding=schema.encoding if schema else "",
            schema_data=schema.data if schema else b"",
            metadata=dict(channel.metadata),
            count=count,
        )
    return infos


def _attachments(records: list[Attachment]) -> list[LogAttachment]:
    return [
        LogAttachment(a.name, a.media_type, a.log_time, a.create_time, bytes(a.data))
        for a in records
    ]


def open_log(path: str | os.PathLike[str]) -> LogFile:
    """Open a log for reading; :class:`LogError` (one sentence) if that is impossible.

    A file without a summary is scanned once by streaming to learn its channels and counts;
    if that scan finds no complete record after the header, there is nothing to read.
    """
    path = Path(path)
    _check_header(path)
    summary, metadata, attachments = _read_summary(path)
    if summary is not None and summary.statistics is not None and summary.chunk_indexes:
        stats = summary.statistics
        return LogFile(
            path=path,
            complete=True,
            channels=_channel_infos(
                summary.channels, summary.schemas, dict(stats.channel_message_counts)
            ),
            metadata={m.name: dict(m.metadata) for m in metadata},
            attachments=_attachments(attachments),
            message_count=stats.message_count,
            start_log_time=stats.message_start_time if stats.message_count else None,
            end_log_time=stats.message_end_time if stats.message_count else None,
        )
    scan = _scan_file(path)
    complete = summary is not None and scan.stop_reason is None
    if not complete and not scan.channels and not scan.metadata and not scan.attachments:
        raise LogError(
            f"{path} is truncated before its first complete chunk, so it holds nothing to read"
        )
    message_count = sum(scan.counts.values())
    return LogFile(
        path=path,
        complete=complete,
        channels=_channel_infos(scan.channels, scan.schemas, scan.counts),
        metadata={m.name: dict(m.metadata) for m in scan.metadata},
        attachments=_attachments(scan.attachments),
        message_count=message_count,
        start_log_time=scan.start_log_time,
        end_log_time=scan.end_log_time,
        bad_chunks=scan.bad_chunks,
        stop_reason=scan.stop_reason,
    )


# --- payload codecs -------------------------------------------------------------------------


def decode_json(data: bytes) -> Any:
    """The object of a JSON message; :class:`LogError` if the payload is not JSON."""
    try:
        return orjson.loads(data)
    except orjson.JSONDecodeError as exc:
        raise LogError(f"a JSON message does not parse: the log is damaged there ({exc})") from exc


def raw_frame_payload(data: bytes) -> bytes:
    """The MAVLink frame inside a ``mavmcap.RawFrame`` message; :class:`LogError` if the
    payload is not one (the codec itself is :mod:`logs.raw_frame`)."""
    try:
        return decode_raw_frame(data)
    except ValueError as exc:
        raise LogError(f"a raw-frame message is malformed: {exc}") from None


# --- recovery -------------------------------------------------------------------------------


@dataclass(frozen=True)
class RecoveryReport:
    messages: int
    channels: int
    metadata: int
    attachments: int
    bad_chunks: int
    start_log_time: int | None
    end_log_time: int | None
    source_complete: bool
    stop_reason: str | None


def recover_log(
    source: str | os.PathLike[str], output: str | os.PathLike[str], chunk_size: int = 1 << 20
) -> RecoveryReport:
    """Rewrite everything a streaming read of ``source`` finds as a complete MCAP at
    ``output``: schemas, channels (with their ids' order), messages with their sequence
    numbers, metadata and attachments. Messages are written in file order."""
    source = Path(source)
    output = Path(output)
    _check_header(source)
    if output.exists() and output.resolve() == source.resolve():
        raise LogError("the output of recover must be a new file, not the damaged one")
    summary, _, _ = _read_summary(source)
    scan = _Scan()
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    schemas: dict[int, Schema] = {}
    messages = 0
    start = end = None
    tmp = output.with_name(output.name + ".part")
    with source.open("rb") as stream, tmp.open("wb") as out:
        writer = Writer(out, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        writer.start(profile="", library="mars-sitl logs.reader recover")
        for record in _stream_records(stream, scan):
            if isinstance(record, Schema):
                schemas.setdefault(record.id, record)
            elif isinstance(record, Channel):
                if record.id in channel_ids:
                    continue
                schema_id = 0
                if record.schema_id:
                    schema = schemas.get(record.schema_id)
                    if schema is None:
                        continue  # its schema was lost; messages on it cannot be decoded
                    if record.schema_id not in schema_ids:
                        schema_ids[record.schema_id] = writer.register_schema(
                            schema.name, schema.encoding, schema.data
                        )
                    schema_id = schema_ids[record.schema_id]
                channel_ids[record.id] = writer.register_channel(
                    record.topic, record.message_encoding, schema_id, dict(record.metadata)
                )
            elif isinstance(record, Message):
                channel_id = channel_ids.get(record.channel_id)
                if channel_id is None:
                    continue
                writer.add_message(
                    channel_id,
                    log_time=record.log_time,
                    data=record.data,
                    publish_time=record.publish_time,
                    sequence=record.sequence,
                )
                messages += 1
                t = record.log_time
                start = t if start is None else min(start, t)
                end = t if end is None else max(end, t)
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, dict(record.metadata))
                scan.metadata.append(record)
            elif isinstance(record, Attachment):
                writer.add_attachment(
                    record.create_time,
                    record.log_time,
                    record.name,
                    record.media_type,
                    record.data,
                )
                scan.attachments.append(record)
        writer.finish()
    if messages == 0 and not channel_ids and not scan.metadata and not scan.attachments:
        tmp.unlink(missing_ok=True)
        raise LogError(f"{source} holds no complete record after its header; nothing recovered")
    os.replace(tmp, output)
    return RecoveryReport(
        messages=messages,
        channels=len(channel_ids),
        metadata=len(scan.metadata),
        attachments=len(scan.attachments),
        bad_chunks=scan.bad_chunks,
        start_log_time=start,
        end_log_time=end,
        source_complete=summary is not None and scan.stop_reason is None,
        stop_reason=scan.stop_reason,
    )
