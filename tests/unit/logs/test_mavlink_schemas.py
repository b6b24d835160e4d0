"""JSON Schemas generated from pymavlink's field tables, and the objects logged for messages.

Every common-dialect message gets a valid draft 2020-12 schema; real messages of the kinds this
project sends, packed and decoded by pymavlink, validate against their schema after the round
trip a reader sees (a NaN field left out of the message). Field values sit at the ends of their
types' ranges, so the integer bounds are checked against what the wire really carries.
"""

from __future__ import annotations

import math
from typing import Any

import jsonschema
import orjson
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from logs.json_values import LEFT_OUT, LEFT_OUT_ARRAY, encode_json
from logs.mavlink_schemas import (
    JSON_SCHEMA_DIALECT,
    message_to_json,
    schema_bytes_for,
    schema_for,
    schema_name_for,
)

ALL_CLASSES = sorted(mavlink2.mavlink_map.values(), key=lambda cls: cls.msgname)

# The kinds the FCU, the plant and the GCS exchange, with a few field values that make them real.
KINDS: dict[str, dict[str, Any]] = {
    "HEARTBEAT": {"type": mavlink2.MAV_TYPE_COAXIAL, "mavlink_version": 3},
    "ODOMETRY": {"frame_id": mavlink2.MAV_FRAME_LOCAL_NED, "q": [1.0, 0.0, 0.0, 0.0]},
    "HIL_SENSOR": {"zacc": -3.72, "abs_pressure": 6.1},
    "HIL_STATE_QUATERNION": {"attitude_quaternion": [1.0, 0.0, 0.0, 0.0]},
    "HIL_ACTUATOR_CONTROLS": {"mode": mavlink2.MAV_MODE_FLAG_HIL_ENABLED},
    "MISSION_ITEM_INT": {"command": mavlink2.MAV_CMD_NAV_WAYPOINT, "x": 184_000_000},
    "PARAM_VALUE": {"param_id": "MPC_XY_P", "param_type": mavlink2.MAV_PARAM_TYPE_REAL32},
    "STATUSTEXT": {"severity": mavlink2.MAV_SEVERITY_WARNING, "text": "Gust 12 m/s"},
    "COMMAND_LONG": {"command": mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, "param1": 1.0},
    "COMMAND_ACK": {"command": mavlink2.MAV_CMD_NAV_TAKEOFF, "result": 0},
    "ATTITUDE": {"roll": 0.01, "pitch": -0.02},
    "GLOBAL_POSITION_INT": {"lat": 184_000_000, "lon": 775_000_000, "relative_alt": 12_000},
    "DEBUG_FLOAT_ARRAY": {"name": "feso_z"},
    "SERVO_OUTPUT_RAW": {"servo1_raw": 1500},
    "SYS_STATUS": {"voltage_battery": 15_800, "battery_remaining": 87},
}


def _layout(cls: type) -> list[tuple[str, str, int]]:
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
    return [(name, mtype, lengths[name]) for name, mtype in zip(cls.fieldnames, cls.fieldtypes)]


def _filler(mtype: str, length: int, extreme: str, index: int) -> Any:
    """A value at the low or high end of a field type's range; floats alternate a finite value
    and NaN (MAVLink's "unknown")."""
    if mtype == "char":
        return "x" * length  # full length: no NUL terminator on the wire
    if mtype in ("float", "double"):
        element: Any = math.nan if index % 2 else (-1.5e3 if extreme == "low" else 2.5e3)
    else:
        bits = int(mtype.removeprefix("u").removeprefix("int").removesuffix("_t"))
        signed = not mtype.startswith("u")
        if extreme == "low":
            element = -(2 ** (bits - 1)) if signed else 0
        else:
            element = 2 ** (bits - 1) - 1 if signed else 2**bits - 1
    return [element] * length if length else element


def _build(name: str, extreme: str) -> Any:
    cls = mavlink2.mavlink_map[getattr(mavlink2, f"MAVLINK_MSG_ID_{name}")]
    values = {
        field: _filler(mtype, length, extreme, i)
        for i, (field, mtype, length) in enumerate(_layout(cls))
    }
    values.update(KINDS[name])
    for field, value in values.items():
        if isinstance(value, str):
            values[field] = value.encode()
    return cls(**values)


def _wire_round_trip(msg: Any) -> Any:
    """Pack as system 42 / component 191 and decode with a fresh parser, as a receiver would."""
    sender = mavlink2.MAVLink(None, srcSystem=42, srcComponent=191)
    frame = bytes(msg.pack(sender))
    receiver = mavlink2.MAVLink(None)
    decoded = receiver.parse_char(bytearray(frame))
    assert decoded is not None and decoded.get_type() == msg.get_type(), frame.hex()
    return decoded


# --- schemas ---------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", ALL_CLASSES, ids=lambda cls: cls.msgname)
def test_every_common_message_gets_a_valid_draft_2020_12_schema(cls: type) -> None:
    schema = schema_for(cls)

    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema["$schema"] == JSON_SCHEMA_DIALECT
    assert schema["title"] == f"mavlink.{cls.msgname}" == schema_name_for(cls)
    assert set(schema["properties"]) == {"mavpackettype", *cls.fieldnames}
    assert schema["properties"]["mavpackettype"]["const"] == cls.msgname
    assert orjson.loads(schema_bytes_for(cls)) == schema


def test_schemas_are_cached_per_class() -> None:
    cls = mavlink2.MAVLink_odometry_message
    assert schema_for(cls) is schema_for(cls)
    assert schema_bytes_for(cls) is schema_bytes_for(cls)


def test_array_lengths_are_matched_by_name_not_position() -> None:
    # ODOMETRY lists frame_id before x in the XML but after the covariances on the wire, so a
    # positional match of fieldtypes and array_lengths would give q the wrong length.
    props = schema_for(mavlink2.MAVLink_odometry_message)["properties"]

    assert (props["q"]["minItems"], props["q"]["maxItems"]) == (4, 4)
    assert props["pose_covariance"]["maxItems"] == 21
    assert props["frame_id"] == {
        "type": "integer",
        "minimum": 0,
        "maximum": 255,
        "description": "uint8_t, enum MAV_FRAME",
    }
    assert props["x"]["type"] == "number"
    assert "unit m" in props["x"]["description"] and LEFT_OUT in props["x"]["description"]
    # floats are optional (left out when not finite), everything else is required
    required = schema_for(mavlink2.MAVLink_odometry_message)["required"]
    assert "frame_id" in required and "time_usec" in required
    assert "x" not in required and "q" not in required


def test_integer_ranges_follow_the_mavlink_types() -> None:
    timesync = schema_for(mavlink2.MAVLink_timesync_message)["properties"]
    assert (timesync["ts1"]["minimum"], timesync["ts1"]["maximum"]) == (-(2**63), 2**63 - 1)
    heartbeat = schema_for(mavlink2.MAVLink_heartbeat_message)["properties"]
    assert (heartbeat["custom_mode"]["minimum"], heartbeat["custom_mode"]["maximum"]) == (
        0,
        2**32 - 1,
    )
    assert "bitmask" in heartbeat["base_mode"]["description"]
    wheel = schema_for(mavlink2.MAVLink_wheel_distance_message)["properties"]
    assert wheel["distance"]["items"] == {"type": "number"}
    assert LEFT_OUT_ARRAY in wheel["distance"]["description"]
    statustext = schema_for(mavlink2.MAVLink_statustext_message)["properties"]
    assert statustext["text"] == {"type": "string", "maxLength": 50, "description": "char[50]"}


def test_classes_without_a_field_table_are_rejected() -> None:
    with pytest.raises(ValueError, match="no MAVLink field table"):
        schema_for(mavlink2.MAVLink_bad_data)


# --- logged objects --------------------------------------------------------------------------


@pytest.mark.parametrize("extreme", ["low", "high"])
@pytest.mark.parametrize("name", sorted(KINDS))
def test_decoded_message_validates_after_the_orjson_round_trip(name: str, extreme: str) -> None:
    # Given a real message of this kind, packed and decoded by pymavlink
    decoded = _wire_round_trip(_build(name, extreme))
    # When it is logged and read back
    obj = orjson.loads(encode_json(message_to_json(decoded)))
    # Then it validates, with every finite field present and the NaN ones left out
    validator = jsonschema.Draft202012Validator(schema_for(type(decoded)))
    errors = [f"{list(e.path)}: {e.message}" for e in validator.iter_errors(obj)]
    assert not errors, errors
    assert obj["mavpackettype"] == name
    assert obj == {key: value for key, value in decoded.to_dict().items() if _finite(value)}


def _finite(value: Any) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, list):
        return all(map(_finite, value))
    return True


def test_non_finite_fields_are_left_out() -> None:
    attitude = mavlink2.MAVLink_attitude_message(1000, 0.1, math.nan, 0.3, 0.0, 0.0, math.inf)
    obj = orjson.loads(encode_json(message_to_json(_wire_round_trip(attitude))))
    assert "pitch" not in obj and "yawspeed" not in obj
    assert obj["roll"] == pytest.approx(0.1) and obj["time_boot_ms"] == 1000


def test_char_fields_end_at_the_first_nul_and_byte_arrays_become_lists() -> None:
    # A constructed (not decoded) message holds bytes as its caller gave them.
    statustext = mavlink2.MAVLink_statustext_message(6, b"armed\x00stale", 0, 0)
    rtcm = mavlink2.MAVLink_gps_rtcm_data_message(0, 3, bytes(range(180)))

    assert message_to_json(statustext)["text"] == "armed"
    assert message_to_json(rtcm)["data"] == list(range(180))
    jsonschema.validate(
        orjson.loads(encode_json(message_to_json(rtcm))),
        schema_for(mavlink2.MAVLink_gps_rtcm_data_message),
    )


def test_out_of_range_values_do_not_validate() -> None:
    obj = message_to_json(mavlink2.MAVLink_statustext_message(4, b"hot", 0, 0))
    obj["severity"] = 256
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(obj, schema_for(mavlink2.MAVLink_statustext_message))
