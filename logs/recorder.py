"""The MCAP writer every process uses: raw MAVLink frames, decoded MAVLink, JSON channels.

One :class:`Recorder` per process and file (LOGGING.md). It keeps the per-message path short:
channel ids and sequence counters live in dicts keyed by topic (or by sender and message class),
schemas are serialised once, payloads are encoded with orjson, and a number JSON cannot hold
(NaN, an infinity) is left out of its message (:mod:`logs.json_values`: the one rule of every
JSON channel, which keeps each message valid against a schema Foxglove can read).

Crash behaviour (mcap.md §1.5): a SIGKILL loses the chunk still being built in memory, so
:meth:`Recorder.maybe_flush` closes the chunk at least every ``flush_wall_s`` of wall time and
every ``flush_log_s`` of log time; a ``--speed max`` run then loses at most about a second of
simulated time. Turning SIGTERM/SIGINT into ``SystemExit`` and calling :meth:`Recorder.close` in a
``finally`` is the owning process's job; ``close()`` writes the summary a reader indexes.

When logging is off, processes use :class:`NullRecorder`, which has the same methods and does
nothing, instead of testing a flag at every call.
"""

from __future__ import annotations

import errno
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import orjson
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, IndexType, Writer

from logs.fast_writer import FastWriter
from logs.json_values import encode_json, json_default
from logs.mavlink_schemas import message_to_json, schema_bytes_for, schema_name_for
from logs.raw_frame import RAW_FRAME_DESCRIPTOR, encode_raw_frame
from logs.topics import (
    JSON_MESSAGE_ENCODING,
    JSON_SCHEMA_ENCODING,
    METADATA_RUN,
    NS_PER_S,
    RAW_MESSAGE_ENCODING,
    RAW_SCHEMA_NAME,
    decoded_topic,
)

__all__ = [
    "LIBRARY",
    "LogChannel",
    "LogRecorder",
    "NullRecorder",
    "Recorder",
    "RecorderClosedError",
    "RecorderError",
]

LIBRARY = f"mars-sitl {LIBRARY_IDENTIFIER}"  # the MCAP Header's library field

_SEQUENCE_MASK = 0xFFFF_FFFF  # MCAP message sequence numbers are u32


class RecorderError(Exception):
    """A recording could not be written as asked."""


class RecorderClosedError(RecorderError):
    """A write to a recorder after :meth:`Recorder.close`."""


class LogRecorder(Protocol):
    """What a process logs through: a :class:`Recorder` or a :class:`NullRecorder`."""

    def raw(self, topic: str, frame: bytes, log_time: int, link: Mapping[str, str]) -> None: ...

    def mavlink(self, msg: Any, log_time: int, publish_time: int | None = None) -> None: ...

    def json(
        self,
        topic: str,
        obj: Mapping[str, Any],
        log_time: int,
        *,
        schema_name: str,
        schema: Mapping[str, Any],
        publish_time: int | None = None,
    ) -> None: ...

    def raw_channel(self, topic: str, link: Mapping[str, str]) -> LogChannel: ...

    def json_channel(
        self, topic: str, schema_name: str, schema: Mapping[str, Any]
    ) -> LogChannel: ...

    def write(
        self, channel: LogChannel, log_time: int, data: bytes, publish_time: int | None = None
    ) -> None: ...

    def write_raw(self, channel: LogChannel, log_time: int, frame: bytes) -> None: ...

    def write_many(self, log_time: int, messages: Sequence[tuple[LogChannel, bytes]]) -> None: ...

    def write_raw_many(
        self, channel: LogChannel, log_time: int, frames: Sequence[bytes]
    ) -> None: ...

    def attach(self, name: str, data: bytes, media_type: str, log_time: int) -> None: ...

    def add_metadata(self, name: str, values: Mapping[str, str]) -> None: ...

    def maybe_flush(self, log_time: int) -> bool: ...

    def close(self) -> None: ...


class LogChannel:
    """A registered channel and its running sequence number (what :meth:`Recorder.write`
    takes: a caller logging one topic at every step looks it up once)."""

    __slots__ = ("id", "sequence")

    def __init__(self, channel_id: int) -> None:
        self.id = channel_id
        self.sequence = 0


def _string_map(what: str, values: Mapping[str, str]) -> dict[str, str]:
    """``values`` as a plain dict, checked to be str -> str as MCAP requires."""
    out = dict(values)
    for key, value in out.items():
        if not isinstance(key, str) or not isinstance(value, str):
            raise TypeError(
                f"{what} must map str to str; {key!r} -> {value!r} ({type(value).__name__})"
            )
    return out


class Recorder:
    """Writes one MCAP file: zstd chunks of ``chunk_size`` bytes, every index, a summary at
    :meth:`close`.

    ``metadata`` is written at once as the ``run`` metadata record (seed, dt, epoch, ...), and the
    header and that record are flushed to disk, so even a process killed at once leaves a file
    that names its run. Times are integer ns on the log_time base of :mod:`logs.topics`;
    ``publish_time`` defaults to ``log_time`` (MCAP spec). A missing parent directory of ``path``
    is created; a file already at ``path`` is never written over (FileExistsError, an OSError,
    with a sentence). ``wall_clock`` (s) is injectable for tests.

    Counters: ``messages`` (all channels), ``bytes_raw`` (raw MAVLink frame bytes, without the
    wrapper), ``flushes`` and ``channels``.
    """

    enabled = True

    def __init__(
        self,
        path: Path,
        *,
        metadata: Mapping[str, str],
        chunk_size: int = 1 << 20,
        flush_wall_s: float = 1.0,
        flush_log_s: float = 1.0,
        wall_clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if flush_wall_s <= 0 or flush_log_s <= 0:
            raise ValueError(
                f"flush intervals must be positive (wall {flush_wall_s} s, log {flush_log_s} s)"
            )
        run_metadata = _string_map("run metadata", metadata)
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.flush_wall_s = flush_wall_s
        self.flush_log_s = flush_log_s
        self._flush_log_ns = round(flush_log_s * NS_PER_S)
        self._wall_clock = wall_clock

        self.messages = 0
        self.bytes_raw = 0
        self.flushes = 0
        self.channels = 0

        self._channels: dict[str, LogChannel] = {}  # raw and JSON channels by topic
        self._mavlink_channels: dict[tuple[int, int, type], LogChannel] = {}
        self._mavlink_topics: set[str] = set()
        self._json_schema_ids: dict[str, tuple[int, bytes]] = {}  # name -> (id, schema data)
        self._mavlink_schema_ids: dict[type, int] = {}
        self._raw_schema_id = 0

        try:
            # exclusive: a log is never written over another file (two runs given one name)
            self._file = open(self.path, "xb")  # noqa: SIM115 - owned until close()
        except FileExistsError:
            raise FileExistsError(
                errno.EEXIST, "it exists already, and a log never overwrites a file", str(path)
            ) from None
        try:
            self._writer: Writer | None = FastWriter(
                self._file,
                chunk_size=chunk_size,
                compression=CompressionType.ZSTD,
                index_types=IndexType.ALL,
            )
            self._writer.start(profile="", library=LIBRARY)
            self._writer.add_metadata(METADATA_RUN, run_metadata)
            self._writer.flush()
        except BaseException:
            self._file.close()
            self._writer = None
            raise
        self._last_flush_wall = wall_clock()
        self._last_flush_log: int | None = None

    # --- writing ---------------------------------------------------------------------------

    def _live_writer(self) -> Writer:
        writer = self._writer
        if writer is None:
            raise RecorderClosedError(f"recorder for {self.path} is closed")
        return writer

    def raw(self, topic: str, frame: bytes, log_time: int, link: Mapping[str, str]) -> None:
        """Log one exact MAVLink frame on the raw channel ``topic`` (see ``topics.raw_topic``).

        ``link`` becomes the channel metadata when the topic is first used (link, src, dst, udp,
        mavlink, dialect, recorded_by); later values for the same topic are not compared.
        """
        self.write_raw(self.raw_channel(topic, link), log_time, frame)

    def raw_channel(self, topic: str, link: Mapping[str, str]) -> LogChannel:
        """The raw channel ``topic`` for :meth:`write_raw`, registered as :meth:`raw` does."""
        self._live_writer()
        channel = self._channels.get(topic)
        return channel if channel is not None else self._open_raw(topic, link)

    def json_channel(self, topic: str, schema_name: str, schema: Mapping[str, Any]) -> LogChannel:
        """The JSON channel ``topic`` for :meth:`write`, registered as :meth:`json` does."""
        self._live_writer()
        channel = self._channels.get(topic)
        return channel if channel is not None else self._open_json(topic, schema_name, schema)

    def write(
        self, channel: LogChannel, log_time: int, data: bytes, publish_time: int | None = None
    ) -> None:
        """One message, already encoded (:meth:`encode_json`), on a registered channel."""
        writer = self._writer
        if writer is None:
            raise RecorderClosedError(f"recorder for {self.path} is closed")
        channel.sequence = sequence = (channel.sequence + 1) & _SEQUENCE_MASK
        writer.add_message(
            channel.id, log_time, data, log_time if publish_time is None else publish_time, sequence
        )
        self.messages += 1

    def write_raw(self, channel: LogChannel, log_time: int, frame: bytes) -> None:
        """One exact MAVLink frame on a registered raw channel."""
        self.write_raw_many(channel, log_time, (frame,))

    def write_many(self, log_time: int, messages: Sequence[tuple[LogChannel, bytes]]) -> None:
        """:meth:`write` of several messages of the same ``log_time`` (a control step's), in
        order; ``messages`` counts those written if one fails."""
        writer = self._writer
        if writer is None:
            raise RecorderClosedError(f"recorder for {self.path} is closed")
        add = writer.add_message
        for channel, data in messages:
            channel.sequence = sequence = (channel.sequence + 1) & _SEQUENCE_MASK
            add(channel.id, log_time, data, log_time, sequence)
            self.messages += 1

    def write_raw_many(self, channel: LogChannel, log_time: int, frames: Sequence[bytes]) -> None:
        """:meth:`write_raw` of several frames that crossed one link at ``log_time``."""
        writer = self._writer
        if writer is None:
            raise RecorderClosedError(f"recorder for {self.path} is closed")
        add = writer.add_message
        for frame in frames:
            channel.sequence = sequence = (channel.sequence + 1) & _SEQUENCE_MASK
            add(channel.id, log_time, encode_raw_frame(frame), log_time, sequence)
            self.messages += 1
            self.bytes_raw += len(frame)

    def mavlink(self, msg: Any, log_time: int, publish_time: int | None = None) -> None:
        """Log a decoded pymavlink message on ``/mavlink/<src sys>/<src comp>/<TYPE>`` as JSON,
        with the schema generated from its class (``mavlink.<TYPE>``)."""
        self._live_writer()
        key = (msg.get_srcSystem(), msg.get_srcComponent(), type(msg))
        channel = self._mavlink_channels.get(key)
        if channel is None:
            channel = self._open_mavlink(key)
        self.write(channel, log_time, encode_json(message_to_json(msg)), publish_time)

    def json(
        self,
        topic: str,
        obj: Mapping[str, Any],
        log_time: int,
        *,
        schema_name: str,
        schema: Mapping[str, Any],
        publish_time: int | None = None,
    ) -> None:
        """Log ``obj`` as JSON on ``topic``. The schema (a JSON Schema, named ``schema_name``)
        and the channel are registered the first time the topic is used; a schema name shared
        by several topics is registered once."""
        self.json_bytes(
            topic,
            self.encode_json(obj),
            log_time,
            schema_name=schema_name,
            schema=schema,
            publish_time=publish_time,
        )

    # ``obj`` as the JSON bytes :meth:`json` logs, non-finite numbers left out
    encode_json: Callable[[Mapping[str, Any]], bytes] = staticmethod(encode_json)

    def json_bytes(
        self,
        topic: str,
        data: bytes,
        log_time: int,
        schema_name: str,
        schema: Mapping[str, Any],
        publish_time: int | None = None,
    ) -> None:
        """:meth:`json` of an object already encoded by :meth:`encode_json`."""
        self.write(self.json_channel(topic, schema_name, schema), log_time, data, publish_time)

    def attach(
        self, name: str, data: bytes, media_type: str, log_time: int, *, create_time: int = 0
    ) -> None:
        """Attach a file (the mission, the gust profile, the parameter set). ``create_time`` is
        0 when unknown, as the MCAP spec asks."""
        self._live_writer().add_attachment(
            create_time=create_time,
            log_time=log_time,
            name=name,
            media_type=media_type,
            data=bytes(data),
        )

    def add_metadata(self, name: str, values: Mapping[str, str]) -> None:
        """Add a key/value metadata record (str -> str)."""
        self._live_writer().add_metadata(name, _string_map(f"metadata {name!r}", values))

    # --- registration ----------------------------------------------------------------------

    def _register_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: Mapping[str, str]
    ) -> LogChannel:
        channel_id = self._live_writer().register_channel(
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=dict(metadata),
        )
        self.channels += 1
        return LogChannel(channel_id)

    def _check_free(self, topic: str) -> None:
        if topic in self._mavlink_topics:
            raise RecorderError(f"topic {topic} is already used by a decoded MAVLink channel")

    def _open_raw(self, topic: str, link: Mapping[str, str]) -> LogChannel:
        self._check_free(topic)
        if not self._raw_schema_id:
            self._raw_schema_id = self._live_writer().register_schema(
                name=RAW_SCHEMA_NAME, encoding=RAW_MESSAGE_ENCODING, data=RAW_FRAME_DESCRIPTOR
            )
        metadata = _string_map(f"link metadata of {topic}", link)
        channel = self._register_channel(topic, RAW_MESSAGE_ENCODING, self._raw_schema_id, metadata)
        self._channels[topic] = channel
        return channel

    def _open_mavlink(self, key: tuple[int, int, type]) -> LogChannel:
        system_id, component_id, message_class = key
        schema_id = self._mavlink_schema_ids.get(message_class)
        if schema_id is None:
            data = schema_bytes_for(message_class)  # ValueError for BAD_DATA / unknown ids
            schema_id = self._live_writer().register_schema(
                name=schema_name_for(message_class), encoding=JSON_SCHEMA_ENCODING, data=data
            )
            self._mavlink_schema_ids[message_class] = schema_id
        topic = decoded_topic(system_id, component_id, message_class.msgname)
        if topic in self._channels:
            raise RecorderError(f"topic {topic} is already used by a raw or JSON channel")
        dialect = message_class.__module__.rpartition(".")[2]
        metadata = {"dialect": dialect, "msgid": str(message_class.id)}
        channel = self._register_channel(topic, JSON_MESSAGE_ENCODING, schema_id, metadata)
        self._mavlink_channels[key] = channel
        self._mavlink_topics.add(topic)
        return channel

    def _open_json(self, topic: str, schema_name: str, schema: Mapping[str, Any]) -> LogChannel:
        self._check_free(topic)
        data = orjson.dumps(schema, default=json_default)
        known = self._json_schema_ids.get(schema_name)
        if known is None:
            schema_id = self._live_writer().register_schema(
                name=schema_name, encoding=JSON_SCHEMA_ENCODING, data=data
            )
            self._json_schema_ids[schema_name] = (schema_id, data)
        else:
            schema_id, known_data = known
            if known_data != data:
                raise RecorderError(
                    f"schema {schema_name!r} for {topic} differs from the one already "
                    "registered under that name"
                )
        channel = self._register_channel(topic, JSON_MESSAGE_ENCODING, schema_id, {})
        self._channels[topic] = channel
        return channel

    # --- flushing and closing --------------------------------------------------------------

    def maybe_flush(self, log_time: int) -> bool:
        """Flush if ``flush_wall_s`` of wall time or ``flush_log_s`` of log time have passed
        since the last flush; True if it flushed. Call it once per step."""
        if self._writer is None:
            raise RecorderClosedError(f"recorder for {self.path} is closed")
        last_log = self._last_flush_log
        if last_log is None:
            # The first call sets the log-time reference; the wall clock runs from the start.
            self._last_flush_log = last_log = log_time
        if (
            log_time - last_log >= self._flush_log_ns
            or self._wall_clock() - self._last_flush_wall >= self.flush_wall_s
        ):
            self.flush(log_time)
            return True
        return False

    def flush(self, log_time: int | None = None) -> None:
        """Close the chunk in progress and hand everything to the operating system (no fsync:
        that survives a process kill, not a power cut)."""
        self._live_writer().flush()
        self.flushes += 1
        self._last_flush_wall = self._wall_clock()
        if log_time is not None:
            self._last_flush_log = log_time

    @property
    def closed(self) -> bool:
        return self._writer is None

    def close(self) -> None:
        """Write the summary and close the file. Idempotent; after a failed write it still
        closes the file (and raises RecorderError if the summary could not be written)."""
        writer = self._writer
        if writer is None:
            return
        self._writer = None
        try:
            writer.finish()
        except Exception as exc:
            raise RecorderError(
                f"could not finish {self.path}; the completed chunks can be recovered "
                "with a streaming read"
            ) from exc
        finally:
            self._file.close()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self.closed else "open"
        return f"Recorder({str(self.path)!r}, {state}, {self.messages} messages)"


class NullRecorder:
    """The recorder used when logging is off: the same calls, no work."""

    enabled = False
    path: Path | None = None
    messages = 0
    bytes_raw = 0
    flushes = 0
    channels = 0
    closed = False

    def raw(self, topic: str, frame: bytes, log_time: int, link: Mapping[str, str]) -> None:
        pass

    def mavlink(self, msg: Any, log_time: int, publish_time: int | None = None) -> None:
        pass

    def json(
        self,
        topic: str,
        obj: Mapping[str, Any],
        log_time: int,
        *,
        schema_name: str,
        schema: Mapping[str, Any],
        publish_time: int | None = None,
    ) -> None:
        pass

    def raw_channel(self, topic: str, link: Mapping[str, str]) -> LogChannel:
        return LogChannel(0)

    def json_channel(self, topic: str, schema_name: str, schema: Mapping[str, Any]) -> LogChannel:
        return LogChannel(0)

    def write(
        self, channel: LogChannel, log_time: int, data: bytes, publish_time: int | None = None
    ) -> None:
        pass

    def write_raw(self, channel: LogChannel, log_time: int, frame: bytes) -> None:
        pass

    def write_many(self, log_time: int, messages: Sequence[tuple[LogChannel, bytes]]) -> None:
        pass

    def write_raw_many(self, channel: LogChannel, log_time: int, frames: Sequence[bytes]) -> None:
        pass

    def attach(
        self, name: str, data: bytes, media_type: str, log_time: int, *, create_time: int = 0
    ) -> None:
        pass

    def add_metadata(self, name: str, values: Mapping[str, str]) -> None:
        pass

    def maybe_flush(self, log_time: int) -> bool:
        return False

    def flush(self, log_time: int | None = None) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self) -> NullRecorder:
        return self

    def __exit__(self, *exc_info: object) -> None:
        pass
