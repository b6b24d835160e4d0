"""PX4 custom_mode encoding of our flight modes (mavlink-protocol.md §2.5) against known values."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from fcu.mission.flight_modes import (
    FlightMode,
    base_mode,
    decode,
    decode_main_sub,
    encode,
    parse_mode_name,
)

# (mode, PX4 main, PX4 sub, name QGroundControl shows) — §2.5 main/sub numbers
KNOWN_MODES = [
    (FlightMode.POSITION, 3, 0, "Position"),
    (FlightMode.TAKEOFF, 4, 2, "Takeoff"),
    (FlightMode.HOLD, 4, 3, "Hold"),
    (FlightMode.MISSION, 4, 4, "Mission"),
    (FlightMode.RTL, 4, 5, "Return"),
    (FlightMode.LAND, 4, 6, "Land"),
    (FlightMode.OFFBOARD, 6, 0, "Offboard"),
]


@pytest.mark.parametrize(("mode", "main", "sub", "display"), KNOWN_MODES)
def test_encode_puts_main_in_bits_16_23_and_sub_in_bits_24_31(mode, main, sub, display):
    """Given a supported mode, when encoded, then custom_mode = main << 16 | sub << 24."""
    assert encode(mode) == (main << 16) | (sub << 24)
    assert mode.display_name == display


def test_offboard_encodes_as_px4_main_mode_6():
    """Given OFFBOARD, when encoded, then 6 << 16 = 393216, what MAVSDK's offboard watchdog
    looks for in HEARTBEAT.custom_mode (offboard.md §2.5)."""
    assert encode(FlightMode.OFFBOARD) == 0x00060000 == 393216


def test_mission_encodes_to_the_reference_example():
    """Given AUTO.MISSION, when encoded, then it is 0x04040000 = 67371008 as §2.5 states."""
    assert encode(FlightMode.MISSION) == 0x04040000 == 67371008


@pytest.mark.parametrize("mode", list(FlightMode))
def test_decode_inverts_encode(mode):
    """Given any supported mode, when encoded and decoded, then the same mode comes back."""
    assert decode(encode(mode)) is mode
    assert decode_main_sub(float(mode.main_mode), float(mode.sub_mode)) is mode


@pytest.mark.parametrize(
    "custom_mode",
    [
        0,
        1 << 16,  # MANUAL
        (2 << 16),  # ALTCTL
        (3 << 16) | (1 << 24),  # POSCTL with a sub mode (orbit) we do not fly
        (4 << 16) | (1 << 24),  # AUTO.READY
        (4 << 16) | (8 << 24),  # AUTO.FOLLOW_TARGET
        (6 << 16) | (1 << 24),  # OFFBOARD has no sub modes
        -1,
        1 << 32,
    ],
)
def test_decode_of_unsupported_value_is_none(custom_mode):
    """Given a custom_mode that is not one of our modes, when decoded, then None, no exception."""
    assert decode(custom_mode) is None


def test_decode_ignores_the_reserved_low_bits():
    """Given HOLD with bits 0-15 set, when decoded, then HOLD (PX4 leaves them reserved)."""
    assert decode(encode(FlightMode.HOLD) | 0xFFFF) is FlightMode.HOLD


@given(st.integers(min_value=-(2**40), max_value=2**40))
@settings(max_examples=300, deadline=None)
def test_decode_never_raises(custom_mode):
    """Given any integer, when decoded, then a mode whose encoding matches or None."""
    mode = decode(custom_mode)
    assert mode is None or encode(mode) == custom_mode & 0xFFFF0000


@pytest.mark.parametrize(
    ("main", "sub"),
    [(float("nan"), 4.0), (4.0, float("nan")), (4.0, 4.5), (float("inf"), 0.0), (4.0, 7.0)],
)
def test_decode_main_sub_of_set_mode_params_rejects_garbage(main, sub):
    """Given DO_SET_MODE p2/p3 that are NaN, infinite, fractional or unknown, then None."""
    assert decode_main_sub(main, sub) is None


@pytest.mark.parametrize(
    ("text", "mode"),
    [
        ("HOLD", FlightMode.HOLD),
        ("hold", FlightMode.HOLD),
        ("LOITER", FlightMode.HOLD),
        ("auto.loiter", FlightMode.HOLD),
        ("MISSION", FlightMode.MISSION),
        ("AUTO.MISSION", FlightMode.MISSION),
        ("RTL", FlightMode.RTL),
        ("Return", FlightMode.RTL),
        ("LAND", FlightMode.LAND),
        ("TAKEOFF", FlightMode.TAKEOFF),
        ("POSCTL", FlightMode.POSITION),
        ("Position", FlightMode.POSITION),
        ("  posctl ", FlightMode.POSITION),
    ],
)
def test_parse_mode_name_accepts_the_usual_spellings(text, mode):
    """Given a mode name in any case, when parsed, then the matching mode."""
    assert parse_mode_name(text) is mode


@pytest.mark.parametrize("text", ["", "MANUAL", "AUTO", "AUTO.READY", "GUIDED"])
def test_parse_mode_name_of_unsupported_name_is_none(text):
    """Given a name of a mode we do not fly, when parsed, then None."""
    assert parse_mode_name(text) is None


@pytest.mark.parametrize("mode", list(FlightMode))
def test_display_and_px4_names_parse_back(mode):
    """Given a mode, when its QGC name or PX4 name is parsed, then the same mode."""
    assert parse_mode_name(mode.display_name) is mode
    assert parse_mode_name(mode.px4_name) is mode


@pytest.mark.parametrize(
    ("armed", "expected"),
    [
        (False, mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
        (True, mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink2.MAV_MODE_FLAG_SAFETY_ARMED),
    ],
)
def test_base_mode_flags(armed, expected):
    """Given the armed state, when base_mode is built, then CUSTOM_MODE_ENABLED (+ SAFETY_ARMED)."""
    assert base_mode(armed) == expected
    assert base_mode(armed) in (1, 129)  # the values MAVSDK sends in DO_SET_MODE p1 (§2.4)
