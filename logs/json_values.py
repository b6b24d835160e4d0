"""How the log's JSON messages hold numbers that JSON cannot: they are left out.

JSON has no NaN and no infinity (orjson writes them as ``null``), and Foxglove reads a JSON
Schema only when every field has exactly one type, so a schema cannot say "a number or null".
The log's rule, for every JSON channel (the FCU's and simulator's records and the decoded
MAVLink messages): a field whose value is not a finite number, or has no value (``None``), is
left out of that message. A number array is left out as a whole when one of its elements is
(JSON arrays have no holes). The schemas list such fields as optional and say so in their
description (:data:`LEFT_OUT`, :data:`LEFT_OUT_ARRAY`); a reader takes a missing number as NaN.

The hot path pays one substring search per message: orjson writes every NaN, infinity and
``None`` as ``null``, so a message whose bytes hold no ``null`` is written as orjson wrote it.
Only the rare message with one is rebuilt without those fields (a string holding the text
"null" is rebuilt too, to the same bytes).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import orjson

__all__ = ["LEFT_OUT", "LEFT_OUT_ARRAY", "encode_json", "json_default", "without_non_finite"]

LEFT_OUT = "left out of the message when not a finite number (NaN: unknown or unset)"
LEFT_OUT_ARRAY = "left out of the message when an element is not a finite number (NaN: unset)"

_NULL = b"null"
_MISSING = object()  # what a value JSON cannot hold becomes, before its field is left out


def json_default(value: Any) -> Any:
    """orjson fallback for values it does not serialise itself (numpy scalars and arrays,
    read-only mappings); anything else is a TypeError naming the type."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, Mapping):
        return dict(value)
    raise TypeError(f"cannot log a value of type {type(value).__name__} as JSON")


def _kept(value: Any) -> Any:
    """``value`` without its non-finite numbers and Nones; ``_MISSING`` when it has to go."""
    if value is None:
        return _MISSING
    if isinstance(value, float):
        return value if math.isfinite(value) else _MISSING
    if isinstance(value, Mapping):
        kept = ((key, _kept(item)) for key, item in value.items())
        return {key: item for key, item in kept if item is not _MISSING}
    if isinstance(value, list | tuple):
        items = [_kept(item) for item in value]
        return _MISSING if any(item is _MISSING for item in items) else items
    if hasattr(value, "tolist"):
        return _kept(value.tolist())  # numpy: an array, or a scalar such as float32
    return value


def without_non_finite(obj: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of the message ``obj`` with the fields the log leaves out removed (at any
    depth): non-finite numbers, Nones, and arrays holding one of those."""
    kept = _kept(obj)
    if not isinstance(kept, dict):
        raise TypeError(f"a logged message is a JSON object, not {type(obj).__name__}")
    return kept


def encode_json(obj: Mapping[str, Any]) -> bytes:
    """The JSON bytes of the message ``obj``, without the fields the log leaves out."""
    data = orjson.dumps(obj, default=json_default)
    if _NULL not in data:
        return data
    return orjson.dumps(without_non_finite(obj), default=json_default)
