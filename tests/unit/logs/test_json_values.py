"""The log's rule for numbers JSON cannot hold, in memory: they are left out of the message.

The encoder must give exactly orjson's bytes for a message without a NaN, an infinity or a
None (the common case at 400 Hz), and for any other message the same object without those
fields, at any depth, with a number array left out as a whole.
"""

from __future__ import annotations

import math

import numpy as np
import orjson
import pytest
from hypothesis import given
from hypothesis import strategies as st

from logs.json_values import encode_json, json_default, without_non_finite


def test_a_finite_message_is_written_as_orjson_writes_it() -> None:
    message = {"t_s": 0.0025, "time_usec": 2500, "pos_enu_m": [1.0, -2.5, 3e-9], "ok": True}
    assert encode_json(message) == orjson.dumps(message)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, None])
def test_a_non_finite_number_or_none_is_left_out(bad: float | None) -> None:
    message = {"a": 1.5, "b": bad, "v": [1.0, bad], "w": [1.0, 2.0], "n": {"x": bad, "y": 2}}
    assert orjson.loads(encode_json(message)) == {"a": 1.5, "w": [1.0, 2.0], "n": {"y": 2}}


def test_strings_that_read_null_are_kept() -> None:
    # the fast check looks for the bytes null; a string holding them takes the slow path and
    # must come out unchanged
    message = {"message": "null pointer", "level": 2, "x": 0.5}
    assert encode_json(message) == orjson.dumps(message)


def test_numpy_values_follow_the_same_rule() -> None:
    message = {
        "f32": np.float32(0.5),
        "nan32": np.float32("nan"),
        "v": np.array([1.0, 2.0]),
        "w": np.array([np.nan, 1.0]),
        "i": np.int64(7),
    }
    assert orjson.loads(encode_json(message)) == {"f32": 0.5, "v": [1.0, 2.0], "i": 7}


def test_tuples_and_mappings_are_cleaned_like_lists_and_dicts() -> None:
    from types import MappingProxyType

    message = {"q": (1.0, math.nan), "m": MappingProxyType({"a": math.nan, "b": 1})}
    assert without_non_finite(message) == {"m": {"b": 1}}


def test_unknown_types_are_refused_with_their_name() -> None:
    with pytest.raises(TypeError, match="object"):
        json_default(object())
    with pytest.raises(TypeError, match="JSON object"):
        without_non_finite([1.0])  # type: ignore[arg-type]


_numbers = st.floats(allow_nan=True, allow_infinity=True) | st.none() | st.integers(-9, 9)
_values = st.recursive(
    _numbers | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner),
    max_leaves=12,
)


def _has_null(value: object) -> bool:
    if isinstance(value, dict):
        return any(map(_has_null, value.values()))
    if isinstance(value, list):
        return any(map(_has_null, value))
    return value is None


@given(st.dictionaries(st.text(max_size=6), _values, max_size=6))
def test_what_is_written_holds_no_null_and_keeps_every_finite_field(message: dict) -> None:
    written = orjson.loads(encode_json(message))
    assert not _has_null(written)
    for key, value in message.items():
        finite = not isinstance(value, float) or math.isfinite(value)
        if value is not None and finite and not isinstance(value, list | dict):
            assert written[key] == value
