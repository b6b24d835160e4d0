"""Raw MAVLink frames wrapped as protobuf ``mavmcap.RawFrame { bytes data = 1; }``.

Foxglove decodes every channel whose encoding it knows, and flags custom encodings, so raw frames
travel as a one-field protobuf message (mcap.md §3.1). The wire form of that message is simply the
tag byte 0x0A (field 1, wire type 2), a varint length and the frame, so it is written by hand and
protobuf is not needed at run time. The schema, a serialized ``FileDescriptorSet``, is built here
once by the same small encoder.
"""

from __future__ import annotations

__all__ = [
    "RAW_FRAME_DESCRIPTOR",
    "RAW_FRAME_FILE_NAME",
    "decode_raw_frame",
    "encode_raw_frame",
    "encode_varint",
]

RAW_FRAME_FILE_NAME = "mavmcap/raw_frame.proto"

# Protobuf wire types (protobuf encoding spec).
_WIRE_VARINT = 0
_WIRE_LEN = 2

_DATA_TAG = 0x0A  # field 1, wire type 2 (length-delimited)


# --- a minimal protobuf encoder ------------------------------------------------------------


def encode_varint(value: int) -> bytes:
    """Base-128 varint of a non-negative integer, least significant group first."""
    if value < 0:
        raise ValueError(f"varint of a negative value {value}")
    out = bytearray()
    while value >= 0x80:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


def _key(field_number: int, wire_type: int) -> bytes:
    return encode_varint((field_number << 3) | wire_type)


def _len_field(field_number: int, payload: bytes) -> bytes:
    """A length-delimited field: string, bytes or embedded message."""
    return _key(field_number, _WIRE_LEN) + encode_varint(len(payload)) + payload


def _string_field(field_number: int, text: str) -> bytes:
    return _len_field(field_number, text.encode())


def _varint_field(field_number: int, value: int) -> bytes:
    return _key(field_number, _WIRE_VARINT) + encode_varint(value)


# --- the RawFrame message ------------------------------------------------------------------

# The tag and length of every frame a MAVLink link carries (at most 280 bytes, signed), made
# once: the common case skips the general varint loop.
_PREFIX = tuple(bytes((_DATA_TAG,)) + encode_varint(n) for n in range(512))


def encode_raw_frame(frame: bytes) -> bytes:
    """The protobuf ``RawFrame`` message carrying ``frame`` byte for byte.

    An empty frame would be left out entirely by proto3; this always writes the field, which the
    protobuf decoders accept (it never happens for a MAVLink frame, the shortest of which is 12 B).
    """
    n = len(frame)
    if n < len(_PREFIX):
        return _PREFIX[n] + frame
    return b"\x0a" + encode_varint(n) + frame


def decode_raw_frame(data: bytes) -> bytes:
    """The frame inside a ``RawFrame`` message written by :func:`encode_raw_frame`.

    Strict: anything but exactly one field 1 of wire type 2 whose length matches the rest of the
    message raises ValueError (other fields, a truncated varint, a wrong length).
    """
    if len(data) < 2 or data[0] != _DATA_TAG:
        raise ValueError(
            f"not a RawFrame message: starts with {bytes(data[:1])!r}, expected b'\\n'"
        )
    length = 0
    shift = 0
    pos = 1
    while True:
        if pos >= len(data) or shift > 63:
            raise ValueError("RawFrame length varint is truncated or too long")
        byte = data[pos]
        pos += 1
        length |= (byte & 0x7F) << shift
        shift += 7
        if byte < 0x80:
            break
    if len(data) - pos != length:
        raise ValueError(
            f"RawFrame length field says {length} B, the message carries {len(data) - pos} B"
        )
    return bytes(data[pos:])


# --- the schema: FileDescriptorSet of mavmcap/raw_frame.proto -------------------------------

# Field numbers and enum values from google/protobuf/descriptor.proto.
_FDS_FILE = 1  # FileDescriptorSet.file
_FILE_NAME, _FILE_PACKAGE, _FILE_MESSAGE_TYPE, _FILE_SYNTAX = 1, 2, 4, 12
_MSG_NAME, _MSG_FIELD = 1, 2
_FIELD_NAME, _FIELD_NUMBER, _FIELD_LABEL, _FIELD_TYPE, _FIELD_JSON_NAME = 1, 3, 4, 5, 10
_LABEL_OPTIONAL = 1
_TYPE_BYTES = 12


def _raw_frame_descriptor() -> bytes:
    """``package mavmcap; message RawFrame { bytes data = 1; }`` (proto3) as a serialized
    FileDescriptorSet, fields in number order as protoc writes them."""
    data_field = (
        _string_field(_FIELD_NAME, "data")
        + _varint_field(_FIELD_NUMBER, 1)
        + _varint_field(_FIELD_LABEL, _LABEL_OPTIONAL)
        + _varint_field(_FIELD_TYPE, _TYPE_BYTES)
        + _string_field(_FIELD_JSON_NAME, "data")
    )
    message = _string_field(_MSG_NAME, "RawFrame") + _len_field(_MSG_FIELD, data_field)
    file = (
        _string_field(_FILE_NAME, RAW_FRAME_FILE_NAME)
        + _string_field(_FILE_PACKAGE, "mavmcap")
        + _len_field(_FILE_MESSAGE_TYPE, message)
        + _string_field(_FILE_SYNTAX, "proto3")
    )
    return _len_field(_FDS_FILE, file)


RAW_FRAME_DESCRIPTOR: bytes = _raw_frame_descriptor()
