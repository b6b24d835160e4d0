"""The MCAP writer: RawFrame codec, Foxglove schemas, and Recorder files read back by the
official mcap reader (indexed for finished files, streaming for killed ones).

The crash tests follow mcap.md §1.5: a killed writer leaves every flushed chunk on disk and no
summary, so the streaming reader must recover everything up to the last flush.
"""

from __future__ import annotations

import math
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import jsonschema
import orjson
import pytest
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from pymavlink.dialects.v20 import common as mavlink2

from logs.foxglove_schemas import (
    FRAME_MAP_ENU,
    FRAME_MAP_NED,
    FRAME_TRANSFORM_SCHEMA,
    LOG_LEVEL_FROM_MAV_SEVERITY,
    LOG_SCHEMA,
    MAP_ENU_TO_MAP_NED_ROTATION_XYZW,
    POSE_IN_FRAME_SCHEMA,
    SCHEMA_FRAME_TRANSFORM,
    SCHEMA_LOG,
    SCHEMA_POSE_IN_FRAME,
    foxglove_time,
    frame_transform,
    log_entry,
    log_level_from_mav_severity,
    log_level_from_python,
    pose_in_frame,
    static_map_enu_to_map_ned,
)
from logs.mavlink_schemas import schema_for
from logs.raw_frame import (
    RAW_FRAME_DESCRIPTOR,
    RAW_FRAME_FILE_NAME,
    decode_raw_frame,
    encode_raw_frame,
)
from logs.recorder import (
    LogRecorder,
    NullRecorder,
    Recorder,
    RecorderClosedError,
    RecorderError,
)
from logs.topics import (
    LOG_EPOCH_NS,
    METADATA_RUN,
    NS_PER_S,
    RAW_SCHEMA_NAME,
    TOPIC_LOG,
    TOPIC_POSE_TRUTH,
    TOPIC_TF,
    TOPIC_TRUTH,
    decoded_topic,
    raw_topic,
)
from sim_bridge.common.frames import quat_rotate

REPO_ROOT = Path(__file__).resolve().parents[3]
DT_NS = 10_000_000  # 0.01 s steps
LINK_FCU_TO_GCS = {
    "link": "gcs",
    "src": "fcu",
    "dst": "gcs",
    "udp": "127.0.0.1:14550",
    "mavlink": "2",
    "dialect": "common",
    "recorded_by": "fcu",
}
TRUTH_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mars.sim.Truth",
    "type": "object",
    "properties": {
        "step": {"type": "integer"},
        **{name: {"type": "number"} for name in ("x", "y", "z", "vx", "vy", "vz")},
    },
    "required": ["step"],  # a number is left out when it is not finite
}


class FrozenClock:
    """A wall clock that only moves when told to (s)."""

    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


def _truth(step: int) -> dict[str, Any]:
    return {"step": step, "x": 0.1 * step, "y": -0.2, "z": 1.0, "vx": 0.0, "vy": 0.0, "vz": 0.5}


def _frames(count: int) -> list[bytes]:
    """Real MAVLink 2 frames of several kinds and lengths, as the FCU sends them."""
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    frames = []
    for i in range(count):
        if i % 3 == 0:
            msg: Any = mavlink2.MAVLink_heartbeat_message(13, 12, 1, 0, 4, 3)
        elif i % 3 == 1:
            msg = mavlink2.MAVLink_attitude_message(i, 0.01 * i, -0.02, 1.5, 0.0, 0.0, 0.1)
        else:
            msg = mavlink2.MAVLink_statustext_message(6, f"step {i}".encode(), 0, 0)
        frames.append(bytes(msg.pack(mav)))
    return frames


def _stream_messages(path: Path) -> tuple[list[Any], dict[int, Channel], dict[int, Schema]]:
    """Every message a streaming read recovers from a possibly unfinished file."""
    messages: list[Message] = []
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Message):
                    messages.append(record)
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Schema):
                    schemas[record.id] = record
        except (McapError, EOFError, ValueError):
            pass  # the end of what a killed writer left on disk
    return messages, channels, schemas


# --- RawFrame ----------------------------------------------------------------------------------


@pytest.mark.parametrize("length", [0, 1, 12, 127, 128, 280, 16_383, 16_384, 70_000])
def test_raw_frame_round_trip_is_byte_exact(length: int) -> None:
    frame = bytes((i * 7 + 3) % 256 for i in range(length))
    encoded = encode_raw_frame(frame)
    assert encoded[0] == 0x0A
    assert decode_raw_frame(encoded) == frame
    assert len(encoded) - len(frame) == 2 + (length >= 128) + (length >= 16_384)


@pytest.mark.parametrize(
    "data",
    [
        b"",
        b"\x0a",
        b"\x12\x01a",  # field 2
        b"\x0a\x02a",  # length says 2, carries 1
        b"\x0a\x01ab",  # trailing bytes
        b"\x0a\x80",  # varint never ends
        b"\x0a\x01a\x10\x01",  # a second field
    ],
)
def test_decode_raw_frame_rejects_anything_else(data: bytes) -> None:
    with pytest.raises(ValueError, match="RawFrame"):
        decode_raw_frame(data)


def _read_fields(data: bytes) -> list[tuple[int, int, Any]]:
    """A minimal protobuf reader: (field number, wire type, int or bytes) in order."""
    fields = []
    pos = 0

    def varint() -> int:
        nonlocal pos
        value, shift = 0, 0
        for _ in range(10):
            byte = data[pos]
            pos += 1
            value |= (byte & 0x7F) << shift
            shift += 7
            if byte < 0x80:
                return value
        raise AssertionError("varint longer than 10 bytes")

    while pos < len(data):
        key = varint()
        number, wire_type = key >> 3, key & 7
        if wire_type == 0:
            fields.append((number, wire_type, varint()))
        elif wire_type == 2:
            length = varint()
            fields.append((number, wire_type, data[pos : pos + length]))
            pos += length
        else:
            raise AssertionError(f"unexpected wire type {wire_type}")
    assert pos == len(data), "message overran its buffer"
    return fields


def _only(fields: list[tuple[int, int, Any]], number: int) -> Any:
    values = [value for n, _, value in fields if n == number]
    assert len(values) == 1, (number, fields)
    return values[0]


def test_raw_frame_descriptor_declares_mavmcap_raw_frame_with_bytes_data_1() -> None:
    # FileDescriptorSet.file (1) -> FileDescriptorProto: name 1, package 2, message_type 4,
    # syntax 12 -> DescriptorProto: name 1, field 2 -> FieldDescriptorProto: name 1, number 3,
    # label 4, type 5 (descriptor.proto).
    file = _read_fields(_only(_read_fields(RAW_FRAME_DESCRIPTOR), 1))
    assert _only(file, 1) == RAW_FRAME_FILE_NAME.encode()
    assert _only(file, 2) == b"mavmcap"
    assert _only(file, 12) == b"proto3"
    message = _read_fields(_only(file, 4))
    assert f"mavmcap.{_only(message, 1).decode()}" == RAW_SCHEMA_NAME
    field = _read_fields(_only(message, 2))
    assert _only(field, 1) == b"data"
    assert _only(field, 3) == 1  # field number
    assert _only(field, 4) == 1  # LABEL_OPTIONAL
    assert _only(field, 5) == 12  # TYPE_BYTES


# --- Foxglove schemas ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("schema", "title"),
    [
        (FRAME_TRANSFORM_SCHEMA, SCHEMA_FRAME_TRANSFORM),
        (POSE_IN_FRAME_SCHEMA, SCHEMA_POSE_IN_FRAME),
        (LOG_SCHEMA, SCHEMA_LOG),
    ],
)
def test_foxglove_schemas_are_valid_and_named_exactly(schema: dict, title: str) -> None:
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema["title"] == title
    assert title in {"foxglove.FrameTransform", "foxglove.PoseInFrame", "foxglove.Log"}


def test_builders_produce_messages_their_schemas_accept() -> None:
    t_ns = LOG_EPOCH_NS + 1_234_567_891
    transform = frame_transform(t_ns, FRAME_MAP_NED, "base_frd", (1, 2, -3), (0, 0, 0, 1))
    pose = pose_in_frame(t_ns, FRAME_MAP_NED, (1.0, 2.0, -3.0), (0.0, 0.0, 0.0, 1.0))
    entry = log_entry(t_ns, log_level_from_mav_severity(4), "Gust", "fcu", "nav.py", 12)

    jsonschema.validate(orjson.loads(orjson.dumps(transform)), FRAME_TRANSFORM_SCHEMA)
    jsonschema.validate(orjson.loads(orjson.dumps(pose)), POSE_IN_FRAME_SCHEMA)
    jsonschema.validate(orjson.loads(orjson.dumps(entry)), LOG_SCHEMA)
    assert transform["timestamp"] == {"sec": 1_767_225_601, "nsec": 234_567_891}
    assert transform["translation"] == {"x": 1.0, "y": 2.0, "z": -3.0}
    assert pose["pose"]["orientation"]["w"] == 1.0
    assert entry["level"] == 3


def test_foxglove_time_rejects_negative_times() -> None:
    assert foxglove_time(NS_PER_S - 1) == {"sec": 0, "nsec": 999_999_999}
    with pytest.raises(ValueError, match="negative"):
        foxglove_time(-1)


def test_log_entry_rejects_levels_outside_foxglove_log_level() -> None:
    with pytest.raises(ValueError, match=r"0\.\.5"):
        log_entry(0, 6, "x", "fcu")


def test_mav_severity_maps_onto_foxglove_levels() -> None:
    # EMERGENCY, ALERT, CRITICAL -> FATAL; ERROR; WARNING; NOTICE, INFO -> INFO; DEBUG
    assert [LOG_LEVEL_FROM_MAV_SEVERITY[s] for s in range(8)] == [5, 5, 5, 4, 3, 2, 2, 1]
    assert log_level_from_mav_severity(mavlink2.MAV_SEVERITY_DEBUG) == 1
    assert log_level_from_mav_severity(99) == 0
    assert [log_level_from_python(n) for n in (0, 5, 10, 20, 30, 40, 50)] == [0, 1, 1, 2, 3, 4, 5]


@pytest.mark.parametrize(
    ("v_ned", "v_enu"),
    [
        ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),  # north -> +y
        ((0.0, 1.0, 0.0), (1.0, 0.0, 0.0)),  # east -> +x
        ((0.0, 0.0, 1.0), (0.0, 0.0, -1.0)),  # down -> -z
        ((3.0, -2.0, 5.0), (-2.0, 3.0, -5.0)),
    ],
)
def test_static_map_enu_to_map_ned_maps_ned_axes_into_enu(v_ned: tuple, v_enu: tuple) -> None:
    # Given the transform's rotation, the orientation of map_ned in map_enu (x, y, z, w)
    transform = static_map_enu_to_map_ned(LOG_EPOCH_NS)
    rot = transform["rotation"]
    q_wxyz = (rot["w"], rot["x"], rot["y"], rot["z"])  # frames.py order
    # When a NED vector is rotated into the parent frame
    rotated = quat_rotate(q_wxyz, v_ned)
    # Then it has its ENU components
    assert rotated == pytest.approx(v_enu, abs=1e-12)
    assert (transform["parent_frame_id"], transform["child_frame_id"]) == (
        FRAME_MAP_ENU,
        FRAME_MAP_NED,
    )
    assert transform["translation"] == {"x": 0.0, "y": 0.0, "z": 0.0}
    rotation_xyzw = MAP_ENU_TO_MAP_NED_ROTATION_XYZW
    assert rotation_xyzw == pytest.approx((math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0))


# --- Recorder: finished files ----------------------------------------------------------------


def test_round_trip_of_a_finished_file(tmp_path: Path) -> None:
    # Given a recording with every kind of content
    path = tmp_path / "missing" / "dirs" / "fcu.mcap"
    frames = _frames(30)
    sender = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    decoder = mavlink2.MAVLink(None)
    decoded = [
        decoder.parse_char(bytearray(mavlink2.MAVLink_attitude_message(i, *[0.1] * 6).pack(sender)))
        for i in range(5)
    ]
    decoded.append(
        decoder.parse_char(
            bytearray(mavlink2.MAVLink_heartbeat_message(13, 12, 1, 0, 4, 3).pack(sender))
        )
    )
    with Recorder(path, metadata={"seed": "7", "dt": "0.0025"}) as rec:
        for i, frame in enumerate(frames):
            rec.raw(raw_topic("fcu", "gcs"), frame, LOG_EPOCH_NS + i * DT_NS, link=LINK_FCU_TO_GCS)
        for i, msg in enumerate(decoded):
            rec.mavlink(msg, LOG_EPOCH_NS + i * DT_NS, publish_time=LOG_EPOCH_NS + i)
        for i in range(20):
            t_ns = LOG_EPOCH_NS + i * DT_NS
            truth = _truth(i) | {"vx": math.nan}
            rec.json(TOPIC_TRUTH, truth, t_ns, schema_name="mars.sim.Truth", schema=TRUTH_SCHEMA)
            pose = pose_in_frame(t_ns, FRAME_MAP_NED, (i, 0, -1), (0, 0, 0, 1))
            rec.json(
                TOPIC_POSE_TRUTH,
                pose,
                t_ns,
                schema_name=SCHEMA_POSE_IN_FRAME,
                schema=POSE_IN_FRAME_SCHEMA,
            )
        rec.json(
            TOPIC_TF,
            static_map_enu_to_map_ned(LOG_EPOCH_NS),
            LOG_EPOCH_NS,
            schema_name=SCHEMA_FRAME_TRANSFORM,
            schema=FRAME_TRANSFORM_SCHEMA,
        )
        rec.json(
            TOPIC_LOG,
            log_entry(LOG_EPOCH_NS, 2, "armed", "fcu"),
            LOG_EPOCH_NS,
            schema_name=SCHEMA_LOG,
            schema=LOG_SCHEMA,
        )
        rec.attach("mission.plan", b'{"items": []}', "application/json", LOG_EPOCH_NS)
        rec.add_metadata("vehicle", {"mass_kg": "1.8"})
        assert rec.messages == 30 + 6 + 40 + 2
        assert rec.bytes_raw == sum(len(f) for f in frames)
        assert rec.channels == 1 + 2 + 4
    assert rec.closed

    # When it is read back with the indexed reader
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        by_topic: dict[str, list[tuple[Schema, Channel, Message]]] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            by_topic.setdefault(channel.topic, []).append((schema, channel, message))
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = list(reader.iter_attachments())
        header = reader.get_header()

    # Then raw frames come back byte-exact, in order, with the link as channel metadata
    raw = by_topic["/mavlink/raw/fcu_to_gcs"]
    assert [decode_raw_frame(m.data) for _, _, m in raw] == frames
    assert [m.sequence for _, _, m in raw] == list(range(1, 31))
    schema, channel, _ = raw[0]
    assert (schema.name, schema.encoding, schema.data) == (
        RAW_SCHEMA_NAME,
        "protobuf",
        RAW_FRAME_DESCRIPTOR,
    )
    assert (channel.message_encoding, channel.metadata) == ("protobuf", LINK_FCU_TO_GCS)

    # and decoded MAVLink is one channel per sender and type, with the generated schema
    attitude = by_topic[decoded_topic(1, 1, "ATTITUDE")]
    assert len(attitude) == 5 and decoded_topic(1, 1, "HEARTBEAT") in by_topic
    schema, channel, message = attitude[0]
    assert schema.name == "mavlink.ATTITUDE" and schema.encoding == "jsonschema"
    assert orjson.loads(schema.data) == schema_for(mavlink2.MAVLink_attitude_message)
    assert channel.metadata == {"dialect": "common", "msgid": "30"}
    assert message.publish_time == LOG_EPOCH_NS and message.log_time == LOG_EPOCH_NS
    assert orjson.loads(message.data)["time_boot_ms"] == 0

    # and every JSON message validates against its channel's registered schema
    for topic, entries in by_topic.items():
        if topic.startswith("/mavlink/raw/"):
            continue
        for schema, channel, message in entries:
            assert channel.message_encoding == "json"
            jsonschema.validate(orjson.loads(message.data), orjson.loads(schema.data))
    truth = [orjson.loads(m.data) for _, _, m in by_topic[TOPIC_TRUTH]]
    assert [t["step"] for t in truth] == list(range(20))
    assert all("vx" not in t and t["vy"] == 0.0 for t in truth)  # NaN: the field left out
    assert by_topic[TOPIC_TF][0][0].name == "foxglove.FrameTransform"
    assert by_topic[TOPIC_LOG][0][0].name == "foxglove.Log"

    # and the run metadata, the extra metadata and the attachment are there
    assert metadata == {METADATA_RUN: {"seed": "7", "dt": "0.0025"}, "vehicle": {"mass_kg": "1.8"}}
    assert [(a.name, a.media_type, a.data) for a in attachments] == [
        ("mission.plan", "application/json", b'{"items": []}')
    ]
    assert header.library.startswith("mars-sitl mcap-python/")
    assert summary.statistics is not None
    assert summary.statistics.message_count == 78


def test_shared_schema_name_is_registered_once(tmp_path: Path) -> None:
    with Recorder(tmp_path / "a.mcap", metadata={}) as rec:
        for topic in ("/viz/pose_truth", "/viz/pose_est"):
            pose = pose_in_frame(LOG_EPOCH_NS, FRAME_MAP_NED, (0, 0, 0), (0, 0, 0, 1))
            rec.json(
                topic,
                pose,
                LOG_EPOCH_NS,
                schema_name=SCHEMA_POSE_IN_FRAME,
                schema=POSE_IN_FRAME_SCHEMA,
            )
        with pytest.raises(RecorderError, match="differs"):
            rec.json("/viz/other", {}, LOG_EPOCH_NS, schema_name=SCHEMA_POSE_IN_FRAME, schema={})
    with open(tmp_path / "a.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    assert [s.name for s in summary.schemas.values()] == [SCHEMA_POSE_IN_FRAME]
    assert len(summary.channels) == 2


def test_a_topic_belongs_to_one_kind_of_channel(tmp_path: Path) -> None:
    heartbeat = mavlink2.MAVLink_heartbeat_message(13, 12, 1, 0, 4, 3)
    heartbeat.pack(mavlink2.MAVLink(None, srcSystem=1, srcComponent=1))  # sets the sender
    with Recorder(tmp_path / "t.mcap", metadata={}) as rec:
        rec.mavlink(heartbeat, LOG_EPOCH_NS)
        with pytest.raises(RecorderError, match="decoded MAVLink"):
            rec.json(decoded_topic(1, 1, "HEARTBEAT"), {}, LOG_EPOCH_NS, schema_name="x", schema={})
        rec.json(decoded_topic(2, 1, "HEARTBEAT"), {}, LOG_EPOCH_NS, schema_name="x", schema={})
        with pytest.raises(RecorderError, match="already used"):
            rec.mavlink(_with_sender(heartbeat, 2, 1), LOG_EPOCH_NS)


def _with_sender(msg: Any, system_id: int, component_id: int) -> Any:
    msg.pack(mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id))
    return msg


def test_writing_after_close_raises_and_close_is_idempotent(tmp_path: Path) -> None:
    rec = Recorder(tmp_path / "closed.mcap", metadata={"seed": "1"})
    rec.json(TOPIC_TRUTH, _truth(0), LOG_EPOCH_NS, schema_name="t", schema=TRUTH_SCHEMA)
    rec.close()
    rec.close()

    with pytest.raises(RecorderClosedError, match="closed"):
        rec.json(TOPIC_TRUTH, _truth(1), LOG_EPOCH_NS, schema_name="t", schema=TRUTH_SCHEMA)
    with pytest.raises(RecorderClosedError):
        rec.raw(raw_topic("fcu", "gcs"), b"\xfd", LOG_EPOCH_NS, link=LINK_FCU_TO_GCS)
    with pytest.raises(RecorderClosedError):
        rec.maybe_flush(LOG_EPOCH_NS)
    with pytest.raises(RecorderClosedError):
        rec.attach("x", b"", "text/plain", LOG_EPOCH_NS)


def test_an_existing_file_is_never_written_over(tmp_path: Path) -> None:
    """Two runs given one name must not share a file: the second writer is refused and the
    first one's bytes stay as they were."""
    path = tmp_path / "taken.mcap"
    first = Recorder(path, metadata={"seed": "1"})
    before = path.read_bytes()
    with pytest.raises(FileExistsError, match="never overwrites") as refused:
        Recorder(path, metadata={"seed": "2"})
    assert refused.value.filename == str(path)
    assert path.read_bytes() == before
    first.close()


def test_close_after_a_failed_write_still_closes_the_file(tmp_path: Path) -> None:
    rec = Recorder(tmp_path / "err.mcap", metadata={})
    rec.json(TOPIC_TRUTH, _truth(0), LOG_EPOCH_NS, schema_name="t", schema=TRUTH_SCHEMA)
    with pytest.raises(TypeError, match="not JSON serializable"):
        rec.json(TOPIC_TRUTH, {"x": object()}, LOG_EPOCH_NS, schema_name="t", schema=TRUTH_SCHEMA)
    rec.close()
    with open(tmp_path / "err.mcap", "rb") as f:
        messages = list(make_reader(f).iter_messages())
    assert len(messages) == 1


def test_metadata_values_must_be_strings(tmp_path: Path) -> None:
    with pytest.raises(TypeError, match="str to str"):
        Recorder(tmp_path / "bad.mcap", metadata={"seed": 1})  # type: ignore[dict-item]
    with Recorder(tmp_path / "ok.mcap", metadata={}) as rec, pytest.raises(TypeError):
        rec.add_metadata("params", {"MPC_XY_P": 0.95})  # type: ignore[dict-item]


def test_numpy_values_are_logged_as_plain_numbers(tmp_path: Path) -> None:
    import numpy as np

    with Recorder(tmp_path / "np.mcap", metadata={}) as rec:
        obj = {"a": np.float64(1.5), "v": np.array([1.0, 2.0]), "w": np.array([1.0, np.nan])}
        rec.json("/x", obj, LOG_EPOCH_NS, schema_name="x", schema={"type": "object"})
    with open(tmp_path / "np.mcap", "rb") as f:
        (_, _, message) = next(iter(make_reader(f).iter_messages()))
    # the array with a NaN is left out as a whole (logs/json_values.py)
    assert orjson.loads(message.data) == {"a": 1.5, "v": [1.0, 2.0]}


def test_null_recorder_takes_every_call_and_writes_nothing(tmp_path: Path) -> None:
    null = NullRecorder()
    null.raw(raw_topic("fcu", "gcs"), b"\xfd", 0, link=LINK_FCU_TO_GCS)
    null.mavlink(mavlink2.MAVLink_heartbeat_message(13, 12, 1, 0, 4, 3), 0)
    null.json(TOPIC_TRUTH, _truth(0), 0, schema_name="t", schema=TRUTH_SCHEMA)
    null.attach("m", b"", "text/plain", 0)
    null.add_metadata("run", {})
    assert null.maybe_flush(10 * NS_PER_S) is False
    null.close()
    assert (null.messages, null.flushes, null.enabled) == (0, 0, False)
    assert list(tmp_path.iterdir()) == []
    protocol_methods = {
        name for name in vars(LogRecorder) if not name.startswith("_") and name != "enabled"
    }
    for cls in (Recorder, NullRecorder):
        assert protocol_methods <= set(dir(cls)), cls


# --- Recorder: flushing and crashes ----------------------------------------------------------


def test_maybe_flush_by_log_time_and_by_wall_time(tmp_path: Path) -> None:
    clock = FrozenClock()
    with Recorder(
        tmp_path / "f.mcap", metadata={}, flush_wall_s=1.0, flush_log_s=0.5, wall_clock=clock
    ) as rec:
        # Log time alone: 2 s in 0.01 s steps with the wall clock standing still
        flushed_at = [
            step
            for step in range(201)
            if rec.maybe_flush(LOG_EPOCH_NS + step * DT_NS)  # first call sets the reference
        ]
        assert flushed_at == [50, 100, 150, 200]
        # Wall time alone: log time standing still, the wall clock moving
        t_ns = LOG_EPOCH_NS + 200 * DT_NS
        clock.now_s += 0.9
        assert not rec.maybe_flush(t_ns)
        clock.now_s += 0.1
        assert rec.maybe_flush(t_ns)
        assert rec.flushes == 5


def test_unfinished_file_holds_every_message_up_to_the_last_flush(tmp_path: Path) -> None:
    # Given 5 s of log time in 0.01 s steps, flushed by log time, and the file never closed
    path = tmp_path / "open.mcap"
    rec = Recorder(path, metadata={"seed": "3"}, flush_log_s=1.0, wall_clock=FrozenClock())
    try:
        last_flush_step = -1
        steps = 500
        for step in range(steps + 1):
            t_ns = LOG_EPOCH_NS + step * DT_NS
            rec.json(TOPIC_TRUTH, _truth(step), t_ns, schema_name="t", schema=TRUTH_SCHEMA)
            if rec.maybe_flush(t_ns):
                last_flush_step = step
        assert last_flush_step == 500

        # When the file is read as it is, without a summary
        with open(path, "rb") as f, pytest.raises(McapError):
            make_reader(f).get_summary()  # no footer yet
        messages, channels, schemas = _stream_messages(path)

        # Then every message up to the last flush is there, in order
        steps_read = [orjson.loads(m.data)["step"] for m in messages]
        assert steps_read == list(range(last_flush_step + 1))
        end_ns = LOG_EPOCH_NS + steps * DT_NS
        assert end_ns - messages[-1].log_time <= NS_PER_S
        assert [c.topic for c in channels.values()] == [TOPIC_TRUTH]
        assert [s.name for s in schemas.values()] == ["t"]
    finally:
        rec.close()


_KILLED_WRITER = """
import sys
from pathlib import Path

from logs.recorder import Recorder
from logs.topics import LOG_EPOCH_NS

SCHEMA = {"type": "object", "properties": {"step": {"type": "integer"}}}
LINK = {"link": "gcs", "src": "fcu", "dst": "gcs", "mavlink": "2", "dialect": "common"}
rec = Recorder(Path(sys.argv[1]), metadata={"seed": "1"}, flush_log_s=0.5, flush_wall_s=3600.0)
print("started", flush=True)
for step in range(50_000_000):  # far more than a second's worth; the parent kills it
    t_ns = LOG_EPOCH_NS + step * 2_500_000  # 400 Hz
    rec.json("/sim/truth/state", {"step": step, "x": 0.5, "vz": float("nan")}, t_ns,
             schema_name="t", schema=SCHEMA)
    rec.raw("/mavlink/raw/fcu_to_gcs", step.to_bytes(8, "little"), t_ns, link=LINK)
    rec.maybe_flush(t_ns)
    if step % 200 == 0:
        print("wrote", step, t_ns, flush=True)
"""


def test_sigkill_loses_at_most_the_last_flush_interval(tmp_path: Path) -> None:
    # Given a writer process recording at full speed with flush_log_s = 0.5
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-c", _KILLED_WRITER, str(path)],
        cwd=REPO_ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    output = b""
    first_report = None
    try:
        # When it has reported progress for about a second, it is killed with SIGKILL
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and proc.poll() is None:
            ready, _, _ = select.select([proc.stdout], [], [], 0.1)
            if ready:
                output += os.read(proc.stdout.fileno(), 65536)  # type: ignore[union-attr]
            if first_report is None and b"wrote" in output:
                first_report = time.monotonic()
            if first_report is not None and time.monotonic() - first_report >= 1.0:
                break
        alive_at_kill = proc.poll() is None
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        output += proc.stdout.read()  # type: ignore[union-attr]
        stderr = proc.stderr.read()  # type: ignore[union-attr]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        proc.stdout.close()  # type: ignore[union-attr]
        proc.stderr.close()  # type: ignore[union-attr]
    assert first_report is not None, f"no progress report within 30 s; stderr: {stderr!r}"
    assert alive_at_kill, f"the writer ended before the kill; stderr: {stderr!r}"
    assert proc.returncode == -signal.SIGKILL

    # Complete report lines only: the kill may cut the last one short
    lines = output.decode().split("\n")[:-1]
    reports = [line.split() for line in lines if line.startswith("wrote ")]
    assert reports, f"no complete progress line in {output[-200:]!r}"
    last_step, last_t_ns = int(reports[-1][1]), int(reports[-1][2])

    # Then a streaming read recovers an unbroken run of messages reaching to within 1.5 s of
    # log time of the last step the writer reported
    messages, channels, _ = _stream_messages(path)
    topics = {c.id: c.topic for c in channels.values()}
    truth = [m for m in messages if topics[m.channel_id] == TOPIC_TRUTH]
    raw = [m for m in messages if topics[m.channel_id] == "/mavlink/raw/fcu_to_gcs"]
    assert truth, f"nothing recovered from {path.stat().st_size} B"
    assert [orjson.loads(m.data)["step"] for m in truth] == list(range(len(truth)))
    assert [m.sequence for m in truth] == list(range(1, len(truth) + 1))
    assert [int.from_bytes(decode_raw_frame(m.data), "little") for m in raw] == list(
        range(len(raw))
    )
    lost_s = (last_t_ns - truth[-1].log_time) / NS_PER_S
    assert lost_s <= 1.5, (
        f"recovered up to step {len(truth) - 1}, the writer reported step {last_step}: "
        f"{lost_s:.3f} s of log time lost, limit 1.5 s"
    )


def test_packed_message_index_writes_the_official_bytes() -> None:
    """The lean index record (logs/fast_writer.py) is byte for byte mcap's own."""
    import random

    from mcap.data_stream import RecordBuilder
    from mcap.records import MessageIndex

    from logs.fast_writer import PackedMessageIndex

    rng = random.Random(5)
    for count in (0, 1, 7, 3000):
        records = [(rng.randrange(2**64), rng.randrange(2**40)) for _ in range(count)]
        ours, theirs = RecordBuilder(), RecordBuilder()
        PackedMessageIndex(channel_id=9, records=records).write(ours)
        MessageIndex(channel_id=9, records=records).write(theirs)
        assert ours.end() == theirs.end(), count


def test_fast_writer_writes_what_the_official_writer_writes(tmp_path: Path) -> None:
    """FastWriter (logs/fast_writer.py) keeps the chunk bounds and the file statistics from
    the chunks' indexes and compresses at zstd level 1: the summary (statistics, chunk
    indexes) and every message must be those of mcap's own writer for the same calls; only
    the compressed bytes differ, and they are level 1's."""
    import random

    import zstandard
    from mcap.records import Chunk
    from mcap.writer import CompressionType, IndexType, Writer

    from logs.fast_writer import ZSTD_LEVEL, FastWriter

    rng = random.Random(11)
    # out-of-order log times within and across chunks, three channels, small chunks
    calls = [(rng.randrange(3), 1_000 + i * 10 + rng.randrange(-25, 25)) for i in range(3000)]
    summaries = []
    for cls in (FastWriter, Writer):
        path = tmp_path / f"{cls.__name__}.mcap"
        with path.open("wb") as stream:
            writer = cls(
                stream,
                chunk_size=4096,
                compression=CompressionType.ZSTD,
                index_types=IndexType.ALL,
            )
            writer.start(profile="", library="test")
            schema = writer.register_schema("s", "jsonschema", b"{}")
            ids = [writer.register_channel(f"/c{k}", "json", schema) for k in range(3)]
            for n, (k, log_time) in enumerate(calls):
                writer.add_message(ids[k], log_time, b'{"n":%d}' % n, log_time + 1, n)
                if n == 1700:
                    writer.flush()  # a chunk closed early, as the recorder's timed flushes do
            writer.finish()
        reader = make_reader(path.open("rb"))
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        chunks = [
            (c.message_start_time, c.message_end_time, c.uncompressed_size, c.compression)
            for c in summary.chunk_indexes
        ]
        messages = [(c.topic, m.log_time, m.data, m.sequence) for _, c, m in reader.iter_messages()]
        summaries.append((summary.statistics, chunks, messages, path))
    ours, theirs = summaries
    assert ours[0] == theirs[0]  # message count, per channel counts, first and last log time
    assert len(ours[1]) > 10 and ours[1] == theirs[1]
    assert ours[2] == theirs[2] and len(ours[2]) == len(calls)
    compressor = zstandard.ZstdCompressor(level=ZSTD_LEVEL)
    records = StreamReader(ours[3].open("rb"), emit_chunks=True).records
    chunk_records = [r for r in records if isinstance(r, Chunk)]
    for chunk in chunk_records:
        data = zstandard.decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        assert chunk.data == compressor.compress(data)
