"""logs.reader: indexed and streaming reads of complete, killed and bad MCAP files.

The fixture logs are written here with ``mcap.writer.Writer`` in the layout of logs/topics.py
(raw frames wrapped in ``mavmcap.RawFrame``, JSON channels with jsonschema, metadata ``run``,
log_time = LOG_EPOCH_NS + simulated time), independent of the recorder.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import orjson
import pytest
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer
from pymavlink.dialects.v20 import common as mavlink2

from logs.raw_frame import encode_raw_frame
from logs.reader import (
    LogError,
    _iter_streaming,
    decode_json,
    open_log,
    raw_frame_payload,
)
from logs.topics import (
    JSON_MESSAGE_ENCODING,
    JSON_SCHEMA_ENCODING,
    LOG_EPOCH_NS,
    METADATA_RUN,
    NS_PER_S,
    RAW_MESSAGE_ENCODING,
    RAW_SCHEMA_NAME,
    TOPIC_CTRL_PREFIX,
    TOPIC_EVENTS,
    TOPIC_FESO_PREFIX,
    TOPIC_TRUTH,
    log_time_ns,
    raw_topic,
)

FCU_TO_GCS = raw_topic("fcu", "gcs")
GCS_TO_FCU = raw_topic("gcs", "fcu")
TOPIC_REF = TOPIC_CTRL_PREFIX + "ref"
RUN_METADATA = {"seed": "7", "dt": "0.0025", "controller": "feso", "epoch_ns": str(LOG_EPOCH_NS)}
MISSION_JSON = b'{"items": [[0, 0, 2], [4, 0, 2], [4, 4, 2]]}'
JSON_STEP_S = 0.02  # 50 Hz truth, reference and observer messages
FRAME_STEP_S = 0.02  # 50 Hz FCU -> GCS frames
WAYPOINTS = ((0.0, 0.0, 2.0), (4.0, 0.0, 2.0), (4.0, 4.0, 2.0))


@dataclass
class FlightLog:
    """What a fixture log holds, to compare readers against."""

    path: Path
    frames: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)  # topic -> frames
    counts: dict[str, int] = field(default_factory=dict)
    start_log_time: int = 0
    end_log_time: int = 0

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


def _register_json(writer: Writer, topic: str, schema_name: str) -> int:
    schema = orjson.dumps({"title": schema_name, "type": "object"})
    schema_id = writer.register_schema(schema_name, JSON_SCHEMA_ENCODING, schema)
    return writer.register_channel(topic, JSON_MESSAGE_ENCODING, schema_id, {})


def _reference(t: float) -> tuple[float, float, float]:
    """A slow figure-eight at 2 m, climbing from the ground over the first second."""
    w = 2 * math.pi / 8.0
    return (4.0 * math.sin(w * t), 2.0 * math.sin(2 * w * t), min(2.0, 2.0 * t))


def write_flight_log(
    path: Path,
    duration_s: float = 3.0,
    chunk_size: int = 1 << 20,
    finish: bool = True,
    with_json: bool = True,
    with_raw: bool = True,
) -> FlightLog:
    """A small flight: raw FCU<->GCS frames, truth, reference, FESO and events channels.

    ``finish=False`` leaves the file as a killed writer would (no summary; the chunk in
    progress never written).
    """
    log = FlightLog(path)
    stream = path.open("wb")
    writer = Writer(stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
    writer.start(profile="", library="mars-sitl test fixture")
    writer.add_metadata(METADATA_RUN, RUN_METADATA)
    writer.add_attachment(
        LOG_EPOCH_NS, LOG_EPOCH_NS, "mission.json", "application/json", MISSION_JSON
    )
    channels: dict[str, int] = {}
    if with_raw:
        raw_schema = writer.register_schema(RAW_SCHEMA_NAME, "protobuf", b"\x0a\x00")
        for topic, port in ((FCU_TO_GCS, "14550"), (GCS_TO_FCU, "14550")):
            channels[topic] = writer.register_channel(
                topic, RAW_MESSAGE_ENCODING, raw_schema, {"link": "gcs", "udp": port}
            )
    if with_json:
        channels[TOPIC_TRUTH] = _register_json(writer, TOPIC_TRUTH, "mars.sim.Truth")
        channels[TOPIC_REF] = _register_json(writer, TOPIC_REF, "mars.ctrl.Reference")
        for axis in "xyz":
            topic = TOPIC_FESO_PREFIX + axis
            channels[topic] = _register_json(writer, topic, "mars.ctrl.Feso")
        channels[TOPIC_EVENTS] = _register_json(writer, TOPIC_EVENTS, "mars.fcu.Event")
    fcu = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    log.frames = {FCU_TO_GCS: [], GCS_TO_FCU: []} if with_raw else {}
    log.counts = dict.fromkeys(channels, 0)
    times: list[int] = []

    def add(topic: str, t_ns: int, data: bytes) -> None:
        writer.add_message(channels[topic], t_ns, data, t_ns, log.counts[topic])
        log.counts[topic] += 1
        times.append(t_ns)

    def add_json(topic: str, t_ns: int, obj: dict) -> None:
        add(topic, t_ns, orjson.dumps(obj))

    steps = round(duration_s / JSON_STEP_S)
    reached = 0
    for k in range(steps + 1):
        t = k * JSON_STEP_S
        t_ns = log_time_ns(round(t * 1e6))
        ref = _reference(t)
        d_true = (0.3 * math.sin(t), -0.2 * math.cos(0.7 * t), 0.05)
        lag = 0.1 * math.exp(-t)
        pos = (ref[0] - lag, ref[1] + 0.5 * lag, ref[2] - 0.05 * math.sin(3 * t))
        if with_raw and k % round(FRAME_STEP_S / JSON_STEP_S) == 0:
            if k % 50 == 0:
                frame = fcu.heartbeat_encode(2, 3, 0, 0, 4).pack(fcu)
                add(FCU_TO_GCS, t_ns, encode_raw_frame(frame))
                log.frames[FCU_TO_GCS].append((t_ns, frame))
                frame = gcs.heartbeat_encode(6, 8, 0, 0, 4).pack(gcs)
                add(GCS_TO_FCU, t_ns, encode_raw_frame(frame))
                log.frames[GCS_TO_FCU].append((t_ns, frame))
            elif k % 2:
                frame = fcu.attitude_encode(round(t * 1000), 0.01, -0.02, 0.5, 0, 0, 0).pack(fcu)
                add(FCU_TO_GCS, t_ns, encode_raw_frame(frame))
                log.frames[FCU_TO_GCS].append((t_ns, frame))
            else:
                n, e, d = pos[1], pos[0], -pos[2]
                frame = fcu.local_position_ned_encode(round(t * 1000), n, e, d, 0, 0, 0).pack(fcu)
                add(FCU_TO_GCS, t_ns, encode_raw_frame(frame))
                log.frames[FCU_TO_GCS].append((t_ns, frame))
        if with_json:
            add_json(TOPIC_REF, t_ns, {"pos_enu_m": list(ref), "yaw_rad": 0.0})
            add_json(
                TOPIC_TRUTH,
                t_ns,
                {
                    "pos_enu_m": list(pos),
                    "vel_enu_mps": [0.0, 0.0, 0.0],
                    "euler_rad": [0.0, 0.0, 0.0],
                    "rotor_commands": [
                        0.62 + 0.01 * math.sin(t),
                        0.6,
                        0.02 * math.sin(2 * t),
                        -0.02 * math.cos(2 * t),
                    ],
                    "disturbance_acc_enu_mps2": list(d_true),
                },
            )
            for i, axis in enumerate("xyz"):
                estimate = d_true[i] * (1 - math.exp(-3 * t))
                add_json(TOPIC_FESO_PREFIX + axis, t_ns, {"disturbance_mps2": estimate, "z": [0]})
            if reached < len(WAYPOINTS) and t >= reached * duration_s / len(WAYPOINTS):
                add_json(
                    TOPIC_EVENTS,
                    t_ns,
                    {"kind": "item_reached", "seq": reached, "pos_enu_m": list(WAYPOINTS[reached])},
                )
                reached += 1
    log.start_log_time = min(times)
    log.end_log_time = max(times)
    if finish:
        writer.finish()
        stream.close()
    else:
        stream.flush()  # what a SIGKILL leaves: completed chunks only
        stream.close()
    return log


def chunk_layout(path: Path) -> list[tuple[int, int, int]]:
    """(start offset, end offset, message count) of every chunk of a complete file."""
    layout = []
    with path.open("rb") as stream:
        reader = StreamReader(stream, emit_chunks=True)
        # StreamReader exposes no offsets, so read the chunk records and track the stream
        position = stream.tell
        start = position()
        for record in reader.records:
            end = position()
            if isinstance(record, Chunk):
                count = sum(isinstance(r, Message) for r in breakup_chunk(record))
                layout.append((start, end, count))
            start = end
    return layout


def truncate_mid_chunk(source: Path, target: Path, chunk: int) -> int:
    """Copy ``source`` cut in the middle of its chunk number ``chunk`` (0-based); return how
    many messages the chunks before it hold."""
    layout = chunk_layout(source)
    assert len(layout) > chunk + 1, f"fixture has only {len(layout)} chunks"
    start, end, _ = layout[chunk]
    data = source.read_bytes()
    target.write_bytes(data[: (start + end) // 2])
    return sum(count for _, _, count in layout[:chunk])


@pytest.fixture
def complete_log(tmp_path: Path) -> FlightLog:
    return write_flight_log(tmp_path / "flight.mcap", chunk_size=16 * 1024)


# --- complete files -------------------------------------------------------------------------


def test_complete_log_reports_channels_metadata_and_time_range(complete_log: FlightLog) -> None:
    log = open_log(complete_log.path)
    assert log.complete
    assert {t: c.count for t, c in log.channels.items()} == complete_log.counts
    assert log.message_count == complete_log.message_count
    assert log.start_log_time == complete_log.start_log_time == LOG_EPOCH_NS
    assert log.end_log_time == complete_log.end_log_time
    assert log.duration_s == pytest.approx(3.0)
    assert log.metadata == {METADATA_RUN: RUN_METADATA}
    assert [(a.name, a.data) for a in log.attachments] == [("mission.json", MISSION_JSON)]
    raw = log.channels[FCU_TO_GCS]
    assert raw.is_raw and not raw.is_json
    assert raw.schema_name == RAW_SCHEMA_NAME and raw.metadata["link"] == "gcs"
    assert log.channels[TOPIC_TRUTH].schema_encoding == JSON_SCHEMA_ENCODING
    assert sorted(log.raw_topics()) == sorted([FCU_TO_GCS, GCS_TO_FCU])


def test_iter_messages_is_in_log_time_order_and_filters(complete_log: FlightLog) -> None:
    log = open_log(complete_log.path)
    times = [m.log_time for m in log.iter_messages()]
    assert len(times) == complete_log.message_count
    assert times == sorted(times)
    frames = [(m.log_time, raw_frame_payload(m.data)) for m in log.iter_messages([FCU_TO_GCS])]
    assert frames == complete_log.frames[FCU_TO_GCS]
    start = LOG_EPOCH_NS + 2 * NS_PER_S
    later = list(log.iter_messages([FCU_TO_GCS], start_log_time=start))
    assert [m.log_time for m in later] == [
        t for t, _ in complete_log.frames[FCU_TO_GCS] if t >= start
    ]


def test_streaming_read_matches_indexed_read(complete_log: FlightLog) -> None:
    log = open_log(complete_log.path)
    assert list(_iter_streaming(log.path, None, None, None)) == list(log.iter_messages())


def test_unknown_topic_is_one_sentence(complete_log: FlightLog) -> None:
    log = open_log(complete_log.path)
    with pytest.raises(LogError, match="has no topic '/nope'"):
        list(log.iter_messages(["/nope"]))


# --- damaged files --------------------------------------------------------------------------


def test_file_cut_mid_chunk_keeps_every_complete_chunk(
    complete_log: FlightLog, tmp_path: Path
) -> None:
    """Given a file cut in the middle of its third chunk (a killed writer), the streaming
    fallback yields exactly the messages of the first two chunks, in log_time order."""
    cut = tmp_path / "cut.mcap"
    expected = truncate_mid_chunk(complete_log.path, cut, chunk=2)
    log = open_log(cut)
    assert not log.complete
    assert log.message_count == expected > 0
    messages = list(log.iter_messages())
    assert len(messages) == expected
    assert [m.log_time for m in messages] == sorted(m.log_time for m in messages)
    assert log.metadata == {METADATA_RUN: RUN_METADATA}
    assert len(log.attachments) == 1
    frames = [raw_frame_payload(m.data) for m in messages if m.topic == FCU_TO_GCS]
    assert frames == [f for _, f in complete_log.frames[FCU_TO_GCS][: len(frames)]]


def test_unfinished_writer_file_reads_by_streaming(tmp_path: Path) -> None:
    """A writer that never called finish(): the completed chunks are all there."""
    written = write_flight_log(tmp_path / "killed.mcap", chunk_size=8 * 1024, finish=False)
    log = open_log(written.path)
    assert not log.complete
    assert 0 < log.message_count < written.message_count
    assert sum(1 for _ in log.iter_messages()) == log.message_count


def test_one_byte_missing_recovers_everything(complete_log: FlightLog, tmp_path: Path) -> None:
    cut = tmp_path / "short.mcap"
    cut.write_bytes(complete_log.path.read_bytes()[:-1])
    log = open_log(cut)
    assert not log.complete
    assert log.message_count == complete_log.message_count


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        (b"", "is empty"),
        (b"timestamp,value\n1,2\n", "is not an MCAP file"),
        (b"\x89MCAP0\r\n\x01\x10", "truncated before its first complete chunk"),
    ],
    ids=["empty", "text", "header-only"],
)
def test_bad_files_raise_one_sentence(tmp_path: Path, content: bytes, expected: str) -> None:
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    with pytest.raises(LogError, match=expected) as info:
        open_log(path)
    assert "\n" not in str(info.value)


def test_missing_file_and_directory(tmp_path: Path) -> None:
    with pytest.raises(LogError, match="does not exist"):
        open_log(tmp_path / "absent.mcap")
    with pytest.raises(LogError, match="is a directory"):
        open_log(tmp_path)


# --- payload codecs -------------------------------------------------------------------------


@pytest.mark.parametrize("length", [1, 12, 127, 128, 280, 20000])
def test_raw_frame_round_trip(length: int) -> None:
    frame = bytes(i % 251 for i in range(length))
    wrapped = encode_raw_frame(frame)
    assert wrapped[0] == 0x0A
    assert raw_frame_payload(wrapped) == frame


def test_raw_frame_of_a_real_mavlink_frame() -> None:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    frame = mav.heartbeat_encode(2, 3, 0, 0, 4).pack(mav)
    assert encode_raw_frame(frame) == b"\x0a" + bytes([len(frame)]) + frame


@pytest.mark.parametrize(
    "data", [b"\x12\x01a", b"\x0a\x05abc", b"\x0a\x80", b"\x0a\x01ab"], ids=repr
)
def test_malformed_raw_frame_raises(data: bytes) -> None:
    with pytest.raises(LogError):
        raw_frame_payload(data)


def test_decode_json() -> None:
    assert decode_json(b'{"a": [1, null]}') == {"a": [1, None]}
    with pytest.raises(LogError, match="does not parse"):
        decode_json(b"{nan")
