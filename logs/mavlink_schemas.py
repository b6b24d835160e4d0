"""JSON Schemas for decoded MAVLink messages, generated from pymavlink's own field tables.

Each decoded channel ``/mavlink/<sysid>/<compid>/<MSGNAME>`` carries JSON objects shaped like
``MAVLink_message.to_dict()`` and a schema titled ``mavlink.<MSGNAME>`` built here from the message
class (``fieldnames``, ``fieldtypes``, ``ordered_fieldnames`` with ``array_lengths``,
``fieldunits_by_name``, ``fieldenums_by_name``, ``fielddisplays_by_name``). Nothing is written by
hand, so a new dialect or a new pymavlink release brings its schemas along.

JSON mapping, per MAVLink type:

- integer types: ``integer`` with the type's range;
- ``float``/``double``: ``number``, and optional: MAVLink uses NaN for "unset" in many fields,
  and a non-finite number is left out of the logged message (:mod:`logs.json_values`; Foxglove
  reads no nullable type), as is a float array with a non-finite element;
- ``char[n]``: ``string`` (at most n characters once NUL padding is removed);
- other arrays ``T[n]``: ``array`` of exactly n items of the element type's schema;
- plus ``mavpackettype``, the message name, as ``to_dict()`` writes it.

Every other field is required. Each field's description gives its MAVLink type, unit, enum and
display, and for the float fields when it is left out.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import orjson

from logs.json_values import LEFT_OUT, LEFT_OUT_ARRAY

__all__ = [
    "JSON_SCHEMA_DIALECT",
    "message_to_json",
    "schema_bytes_for",
    "schema_for",
    "schema_name_for",
]

JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"

# Ranges of the MAVLink integer types (MAVLink XML type names, as pymavlink keeps them).
_INTEGER_RANGES: dict[str, tuple[int, int]] = {
    "uint8_t": (0, 2**8 - 1),
    "int8_t": (-(2**7), 2**7 - 1),
    "uint16_t": (0, 2**16 - 1),
    "int16_t": (-(2**15), 2**15 - 1),
    "uint32_t": (0, 2**32 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
}
_FLOAT_TYPES = frozenset({"float", "double"})


def _element_schema(mavlink_type: str) -> dict[str, Any]:
    if mavlink_type in _FLOAT_TYPES:
        return {"type": "number"}
    if mavlink_type in _INTEGER_RANGES:
        low, high = _INTEGER_RANGES[mavlink_type]
        return {"type": "integer", "minimum": low, "maximum": high}
    raise ValueError(f"unknown MAVLink field type {mavlink_type!r}")


def _description(message_class: type, name: str, mavlink_type: str, length: int) -> str:
    parts = [f"{mavlink_type}[{length}]" if length else mavlink_type]
    unit = message_class.fieldunits_by_name.get(name)
    if unit:
        parts.append(f"unit {unit}")
    enum = message_class.fieldenums_by_name.get(name)
    if enum:
        parts.append(f"enum {enum}")
    display = message_class.fielddisplays_by_name.get(name)
    if display:
        parts.append(display)
    if mavlink_type in _FLOAT_TYPES:
        parts.append(LEFT_OUT_ARRAY if length else LEFT_OUT)
    return ", ".join(parts)


def _field_layout(message_class: type) -> list[tuple[str, str, int]]:
    """(name, MAVLink type, array length or 0) in ``fieldnames`` order.

    ``fieldtypes`` follows ``fieldnames`` (the XML order), while ``array_lengths`` follows
    ``ordered_fieldnames`` (the wire order), so the lengths are matched by name.
    """
    names = getattr(message_class, "fieldnames", None)
    types = getattr(message_class, "fieldtypes", None)
    if not names or not types or len(names) != len(types):
        raise ValueError(
            f"{getattr(message_class, '__name__', message_class)!r} has no MAVLink field table "
            "(BAD_DATA or an unknown message id cannot get a schema)"
        )
    lengths = dict(zip(message_class.ordered_fieldnames, message_class.array_lengths))
    return [(name, mtype, lengths[name]) for name, mtype in zip(names, types)]


@cache
def schema_for(message_class: type) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of ``message_class`` (a ``MAVLink_<name>_message``).

    Cached per class; the returned dict is shared, so do not modify it. Raises ValueError for a
    class without a field table.
    """
    properties: dict[str, Any] = {
        "mavpackettype": {"type": "string", "const": message_class.msgname},
    }
    required = ["mavpackettype"]
    for name, mtype, length in _field_layout(message_class):
        if mtype == "char":
            field: dict[str, Any] = {"type": "string", "maxLength": max(length, 1)}
        elif length:
            field = {
                "type": "array",
                "items": _element_schema(mtype),
                "minItems": length,
                "maxItems": length,
            }
        else:
            field = _element_schema(mtype)
        field["description"] = _description(message_class, name, mtype, length)
        properties[name] = field
        if mtype not in _FLOAT_TYPES:
            required.append(name)
    schema: dict[str, Any] = {
        "$schema": JSON_SCHEMA_DIALECT,
        "title": schema_name_for(message_class),
        "type": "object",
        "properties": properties,
        "required": required,
    }
    doc = " ".join((message_class.__doc__ or "").split())
    if doc:
        schema["description"] = doc
    return schema


def schema_name_for(message_class: type) -> str:
    """``mavlink.<MSGNAME>``, the schema name of a decoded channel."""
    return f"mavlink.{message_class.msgname}"


@cache
def schema_bytes_for(message_class: type) -> bytes:
    """:func:`schema_for` serialised once, as the MCAP Schema record's data."""
    return orjson.dumps(schema_for(message_class))


@cache
def _conversions(message_class: type) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    """(field names, char fields, non-char array fields) of a message class."""
    layout = _field_layout(message_class)
    names = tuple(name for name, _, _ in layout)
    chars = tuple(name for name, mtype, _ in layout if mtype == "char")
    arrays = tuple(name for name, mtype, length in layout if length and mtype != "char")
    return names, chars, arrays


def _text(value: Any) -> str:
    text = value if isinstance(value, str) else bytes(value).decode(errors="backslashreplace")
    # A C string ends at its first NUL; what follows is padding (or stale bytes).
    end = text.find("\x00")
    return text if end < 0 else text[:end]


def message_to_json(msg: Any) -> dict[str, Any]:
    """The object logged for a decoded MAVLink message: ``msg.to_dict()`` normalised.

    char fields become ``str`` (cut at the first NUL), byte strings in numeric array fields become
    lists of ints, tuples become lists. Floats stay as they are, NaN included: the recorder's
    encoder (:func:`logs.json_values.encode_json`) leaves the non-finite ones out, as the schema
    says.
    """
    names, chars, arrays = _conversions(type(msg))
    obj: dict[str, Any] = {"mavpackettype": msg.get_type()}
    for name in names:
        obj[name] = getattr(msg, name)
    for name in chars:
        obj[name] = _text(obj[name])
    for name in arrays:
        value = obj[name]
        if not isinstance(value, list):
            obj[name] = list(value)
    return obj
