"""A fast MAVLink 2 codec for the lockstep hot path, built from pymavlink's own message layouts.

pymavlink packs a frame by building a message object, a header object, two CRC objects and a
bytearray, and parses a datagram one byte buffer at a time. A lockstep step exchanges four
frames each way of the HIL link, so that overhead is a large part of a step. This module packs
and parses the same frames directly with each message's precompiled ``struct.Struct``
(``unpacker``), its field order and its CRC_EXTRA, taken from the pymavlink dialect (nothing
is re-declared here), and the compiled CRC pymavlink itself uses (``fastcrc``'s MCRF4XX).

- :func:`pack_frame` gives the bytes pymavlink's ``msg.pack(mav)`` gives (MAVLink 2, trailing
  zeros of the payload truncated), except that the link's sequence number advances with every
  frame, as the protocol wants (mavlink-protocol.md: seq counts frames per link).
- :func:`parse_datagram` returns the same pymavlink message objects ``mav.parse_buffer`` would,
  but only for a datagram made of whole, unsigned MAVLink 2 frames of known ids with good CRCs;
  for anything else it returns None and the caller parses with pymavlink, so malformed,
  signed or MAVLink 1 input is handled exactly as before.
- :class:`FrameHeader` reads the source and the sequence number's place in a frame packed
  elsewhere (a routed one) and gives it another sequence number with the CRC that goes with it
  (the CRC covers the seq byte), so that a link can number the frames it forwards per source.
"""

from __future__ import annotations

import struct
from collections.abc import Container, Mapping
from dataclasses import dataclass
from typing import Any

from fastcrc import crc16
from pymavlink.dialects.v20 import common as mavlink2

_MAGIC_V2 = mavlink2.PROTOCOL_MARKER_V2
_MAGIC_V1 = mavlink2.PROTOCOL_MARKER_V1
_HEADER_LEN_V1 = 6  # magic, len, seq, sys, comp, id
_SIGNED = mavlink2.MAVLINK_IFLAG_SIGNED
_SIGNATURE_LEN = mavlink2.MAVLINK_SIGNATURE_BLOCK_LEN
_HEADER = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sys, comp, id lo, hi
_HEADER_LEN = _HEADER.size
_CRC = struct.Struct("<H")
_FRAME_OVERHEAD = _HEADER_LEN + _CRC.size
_mcrf4xx = crc16.mcrf4xx


@dataclass(frozen=True, slots=True)
class MessageLayout:
    """How one message id is laid out on the wire (from pymavlink's generated class)."""

    cls: type
    msg_id: int
    crc_extra_byte: bytes
    payload: struct.Struct
    names_in_wire_order: tuple[str, ...]
    array_lengths_in_wire_order: tuple[int, ...]  # 0: a scalar or a char string
    wire_index_of_field: tuple[int, ...]  # for each field in declaration order
    # for each field in declaration order: where it is in the unpacked payload (an index, or
    # a slice for an array) and whether it is an array
    flat_of_field: tuple[tuple[int | slice, bool], ...]
    scalar_only: bool
    char_fields: tuple[int, ...]  # declaration-order indices of char[] fields
    declared_names: tuple[str, ...]
    instance_template: Mapping[str, Any]  # what the class's __init__ sets besides the fields

    @classmethod
    def of(cls, msg_cls: type) -> MessageLayout:
        ordered = tuple(msg_cls.ordered_fieldnames)
        declared = tuple(msg_cls.fieldnames)
        types = dict(zip(declared, msg_cls.fieldtypes, strict=True))  # declaration order
        wire_lengths = tuple(  # array_lengths is in wire order
            0 if types[name] == "char" else length
            for name, length in zip(ordered, msg_cls.array_lengths, strict=True)
        )
        char_fields = tuple(i for i, name in enumerate(declared) if types[name] == "char")
        flat_at: dict[str, tuple[int | slice, bool]] = {}
        position = 0
        for name, length in zip(ordered, wire_lengths, strict=True):
            if length:
                flat_at[name] = (slice(position, position + length), True)
                position += length
            else:
                flat_at[name] = (position, False)
                position += 1
        layout = cls(
            cls=msg_cls,
            msg_id=msg_cls.id,
            crc_extra_byte=bytes((msg_cls.crc_extra,)),
            payload=msg_cls.unpacker,
            names_in_wire_order=ordered,
            array_lengths_in_wire_order=wire_lengths,
            wire_index_of_field=tuple(ordered.index(name) for name in declared),
            flat_of_field=tuple(flat_at[name] for name in declared),
            scalar_only=not any(wire_lengths),
            char_fields=char_fields,
            declared_names=declared,
            instance_template={},
        )
        # one instance built the slow way gives the attributes __init__ sets
        template = dict(msg_cls(*layout.decode_payload(b"")).__dict__)
        for name in declared:
            del template[name]
        object.__setattr__(layout, "instance_template", template)
        return layout

    def new_message(self, values: list[Any]) -> mavlink2.MAVLink_message:
        """The message object ``cls(*values)`` gives, without running its ``__init__`` (which
        stores the fields, and keeps char[] fields both as bytes and decoded to text)."""
        msg = self.cls.__new__(self.cls)
        attributes = msg.__dict__
        attributes.update(self.instance_template)
        attributes.update(zip(self.declared_names, values))
        for i in self.char_fields:  # as pymavlink's __init__: the bytes, and the text
            name = self.declared_names[i]
            raw = values[i]
            attributes[f"_{name}_raw"] = raw
            attributes[name] = raw.split(b"\x00", 1)[0].decode("ascii", errors="replace")
        return msg

    def payload_values(self, fields: Mapping[str, Any]) -> list[Any]:
        """The flat argument list of ``payload.pack`` from field values by name."""
        if self.scalar_only:
            return [fields[name] for name in self.names_in_wire_order]
        values: list[Any] = []
        for name, length in zip(
            self.names_in_wire_order, self.array_lengths_in_wire_order, strict=True
        ):
            if length:
                values.extend(fields[name][:length])
            else:
                values.append(fields[name])
        return values

    def decode_payload(self, payload: bytes) -> list[Any]:
        """Field values in declaration order, as pymavlink's decoder gives them."""
        size = self.payload.size
        if len(payload) < size:
            payload = payload + bytes(size - len(payload))  # MAVLink 2 truncated zeros
        flat = self.payload.unpack_from(payload)
        if self.scalar_only:
            values = [flat[i] for i in self.wire_index_of_field]
        else:
            values = [list(flat[at]) if array else flat[at] for at, array in self.flat_of_field]
        for i in self.char_fields:
            values[i] = values[i].rstrip(b"\x00")
        return values


_LAYOUTS: dict[int, MessageLayout] = {}


def layout(msg_id: int) -> MessageLayout | None:
    """The layout of a message id of the common dialect (built once), None if unknown."""
    found = _LAYOUTS.get(msg_id)
    if found is None:
        msg_cls = mavlink2.mavlink_map.get(msg_id)
        if msg_cls is None:
            return None
        found = _LAYOUTS[msg_id] = MessageLayout.of(msg_cls)
    return found


def layout_of(msg_cls: type) -> MessageLayout:
    found = layout(msg_cls.id)
    assert found is not None and found.cls is msg_cls
    return found


def pack_frame(mav: mavlink2.MAVLink, message: MessageLayout, fields: Mapping[str, Any]) -> bytes:
    """One unsigned MAVLink 2 frame of ``message`` with ``mav``'s ids and next seq number."""
    payload = message.payload.pack(*message.payload_values(fields))
    end = len(payload)
    while end > 1 and payload[end - 1] == 0:  # MAVLink 2 truncates trailing zeros
        end -= 1
    if end != len(payload):
        payload = payload[:end]
    seq = mav.seq
    mav.seq = (seq + 1) & 0xFF
    msg_id = message.msg_id
    header = _HEADER.pack(
        _MAGIC_V2, end, 0, 0, seq, mav.srcSystem, mav.srcComponent, msg_id & 0xFFFF, msg_id >> 16
    )
    body = header[1:] + payload
    crc = _mcrf4xx(message.crc_extra_byte, _mcrf4xx(body, 0xFFFF))
    return header + payload + _CRC.pack(crc)


@dataclass(frozen=True, slots=True)
class FrameHeader:
    """What routing and renumbering need of one whole MAVLink 1 or 2 frame of a known id."""

    source: tuple[int, int]  # (system, component)
    seq_at: int  # index of the sequence number
    crc_at: int  # index of the CRC, which covers frame[1:crc_at] and then the CRC_EXTRA
    crc_extra_byte: bytes
    signed: bool

    @classmethod
    def of(cls, frame: bytes) -> FrameHeader | None:
        """The header of ``frame``; None unless it is exactly one whole frame of a message
        id of the dialect (whose CRC_EXTRA is known), with no incompatibility flag but the
        signed one."""
        if len(frame) < 2:
            return None
        if frame[0] == _MAGIC_V2 and len(frame) >= _FRAME_OVERHEAD:
            incompat = frame[2]
            if incompat & ~_SIGNED:
                return None
            signed = bool(incompat & _SIGNED)
            crc_at = _HEADER_LEN + frame[1]
            size = crc_at + 2 + (_SIGNATURE_LEN if signed else 0)
            msg_id = frame[7] | (frame[8] << 8) | (frame[9] << 16)
            source, seq_at = (frame[5], frame[6]), 4
        elif frame[0] == _MAGIC_V1 and len(frame) >= _HEADER_LEN_V1 + 2:
            crc_at = _HEADER_LEN_V1 + frame[1]
            size = crc_at + 2
            signed = False
            msg_id = frame[5]
            source, seq_at = (frame[3], frame[4]), 2
        else:
            return None
        message = layout(msg_id)
        if message is None or len(frame) != size:
            return None
        return cls(source, seq_at, crc_at, message.crc_extra_byte, signed)

    def renumbered(self, frame: bytes, seq: int) -> bytes:
        """``frame`` (whose header this is) with sequence number ``seq`` and its CRC
        recomputed; a signed frame comes without its signature (which covered the old seq),
        for a caller that signs it again."""
        crc_at = self.crc_at
        out = bytearray(frame[:crc_at])
        out[self.seq_at] = seq
        if self.signed:
            out[2] &= ~_SIGNED & 0xFF
        crc = _mcrf4xx(self.crc_extra_byte, _mcrf4xx(bytes(out[1:]), 0xFFFF))
        out += _CRC.pack(crc)
        return bytes(out)


def parse_datagram(
    data: bytes, undecoded: Container[int] = ()
) -> list[mavlink2.MAVLink_message | bytes] | None:
    """The messages of a datagram of whole, unsigned, known, CRC-valid MAVLink 2 frames, in
    order; None as soon as anything else is found (the caller then uses pymavlink). A frame
    whose message id is in ``undecoded`` is checked all the same but comes as its bytes (a
    receiver that only logs it need not decode it)."""
    messages: list[mavlink2.MAVLink_message | bytes] = []
    offset = 0
    total = len(data)
    if total == 0:
        return None  # an empty datagram is a rejected one: the caller counts it
    while offset < total:
        if total - offset < _FRAME_OVERHEAD or data[offset] != _MAGIC_V2:
            return None
        _, length, incompat, compat, seq, src_sys, src_comp, id_lo, id_hi = _HEADER.unpack_from(
            data, offset
        )
        end = offset + _HEADER_LEN + length + 2
        if incompat != 0 or end > total:
            return None  # signed (or unknown flags) or cut short: pymavlink decides
        msg_id = id_lo | (id_hi << 16)
        message = layout(msg_id)
        if message is None:
            return None
        body = data[offset + 1 : end - 2]
        crc = _CRC.unpack_from(data, end - 2)[0]
        if _mcrf4xx(message.crc_extra_byte, _mcrf4xx(body, 0xFFFF)) != crc:
            return None
        frame = data[offset:end]
        if msg_id in undecoded:
            messages.append(frame)
            offset = end
            continue
        payload = body[_HEADER_LEN - 1 :]
        msg = message.new_message(message.decode_payload(payload))
        msg._msgbuf = bytearray(frame)
        msg._payload = msg._msgbuf[6:-2]  # sic: what pymavlink's decode keeps
        msg._crc = crc
        msg._header = mavlink2.MAVLink_header(
            msg_id, incompat, compat, length, seq, src_sys, src_comp
        )
        messages.append(msg)
        offset = end
    return messages
