"""The parameter protocol core over the declared tables (mavlink-protocol.md §2.7)."""

from __future__ import annotations

import math

import pytest

from fcu.control.flat_gains import FlatGains
from fcu.control.pid import PidGains
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.wire.param_server import (
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    ParameterServer,
    decode_bytewise,
    encode_bytewise,
)


@pytest.fixture
def server() -> ParameterServer:
    return ParameterServer([VehicleParams(), FlatGains(), PidGains()])


def test_list_covers_every_row_with_stable_indices(server: ParameterServer) -> None:
    """Given three tables, the list has one PARAM_VALUE per row, indexed 0..n-1 in order,
    each carrying the total count, and reading by index gives the same row."""
    values = server.list_all()
    assert [v.index for v in values] == list(range(server.count))
    assert all(v.count == server.count for v in values)
    assert len({v.name for v in values}) == server.count
    assert server.read("", 5) == values[5]
    assert server.read(values[7].name) == values[7]


def test_set_applies_and_echoes_the_new_value(server: ParameterServer) -> None:
    outcome = server.set("BS_XY_KSR", 0.8, MAV_PARAM_TYPE_REAL32)
    assert outcome.refusal is None
    assert outcome.echo is not None and outcome.echo.wire_value == pytest.approx(0.8)
    assert server.table(FlatGains).xy_sliding_ratio == pytest.approx(0.8)


@pytest.mark.parametrize(
    ("name", "value", "words"),
    [("VEH_MASS", math.nan, "finite"), ("VEH_MASS", 1e9, "outside"), ("FLT_FF", 0.5, "whole")],
)
def test_refused_set_still_echoes_the_current_value(
    server: ParameterServer, name: str, value: float, words: str
) -> None:
    """Given a NaN, out-of-range or fractional integer value, the write is refused with a
    sentence, counted, and the echo carries the unchanged current value (the spec requires
    an echo even when the write fails)."""
    before = server.read(name)
    ptype = MAV_PARAM_TYPE_REAL32
    outcome = server.set(name, value, ptype)
    assert outcome.refusal is not None and words in outcome.refusal
    assert outcome.echo == before
    assert server.refused_sets == 1


def test_unknown_name_is_refused_without_echo(server: ParameterServer) -> None:
    outcome = server.set("NO_SUCH_PARAM", 1.0, MAV_PARAM_TYPE_REAL32)
    assert outcome.echo is None and outcome.refusal is not None
    assert server.read("NO_SUCH_PARAM") is None and server.read("", 10_000) is None


def test_integer_parameters_travel_bytewise(server: ParameterServer) -> None:
    """FLT_FF is INT32: its value travels as the float with the same bits (MAVSDK and PX4
    convention), and a bytewise-encoded set is decoded back to the integer."""
    echo = server.read("FLT_FF")
    assert echo is not None and echo.param_type == MAV_PARAM_TYPE_INT32
    assert decode_bytewise(echo.wire_value, MAV_PARAM_TYPE_INT32) == 1.0
    outcome = server.set("FLT_FF", encode_bytewise(0, MAV_PARAM_TYPE_INT32), MAV_PARAM_TYPE_INT32)
    assert outcome.refusal is None and server.table(FlatGains).feedforward == 0


def test_guard_vetoes_a_write(server: ParameterServer) -> None:
    guarded = ParameterServer([FlatGains()], guard=lambda name, value: "not while flying")
    outcome = guarded.set("BS_XY_KSR", 0.8, MAV_PARAM_TYPE_REAL32)
    assert outcome.refusal == "not while flying"
    assert guarded.table(FlatGains).xy_sliding_ratio == FlatGains().xy_sliding_ratio


def test_duplicate_names_across_tables_are_refused_at_start() -> None:
    with pytest.raises(ValueError, match="declared twice"):
        ParameterServer([FlatGains(), FlatGains()])


@pytest.mark.parametrize("value", [0, 1, -7, 2**31 - 1, -(2**31)])
def test_bytewise_round_trip(value: int) -> None:
    wire = encode_bytewise(value, MAV_PARAM_TYPE_INT32)
    assert decode_bytewise(wire, MAV_PARAM_TYPE_INT32) == value
