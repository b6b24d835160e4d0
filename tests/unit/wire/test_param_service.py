"""The parameter protocol on the wire (sim_bridge.wire.param_service, mavlink-protocol.md §2.7).

Requests are real MAVLink 2 messages: built, packed by a ground station's codec (255, 190) and
parsed back by a fresh codec, so the service sees exactly what a UDP link delivers. The
server behind it is the real one over the simulator's parameter table.
"""

from __future__ import annotations

import math
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from sim_bridge.common.params import param_specs
from sim_bridge.sim_params import SimParams
from sim_bridge.wire.param_server import (
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    ParameterServer,
)
from sim_bridge.wire.param_service import (
    ParamReply,
    addressed_to,
    handle_param_message,
    param_name,
)

NAMES = [spec.name for spec in param_specs(SimParams())]
DEFAULTS = {spec.name: getattr(SimParams(), spec.field) for spec in param_specs(SimParams())}


def on_the_wire(msg: mavlink2.MAVLink_message) -> mavlink2.MAVLink_message:
    """``msg`` as the receiving link decodes it."""
    frame = msg.pack(mavlink2.MAVLink(None, srcSystem=255, srcComponent=190))
    parsed = mavlink2.MAVLink(None).parse_buffer(frame)
    assert parsed is not None and len(parsed) == 1
    return parsed[0]


def request_list() -> mavlink2.MAVLink_message:
    return on_the_wire(mavlink2.MAVLink_param_request_list_message(1, 0))


def request_read(name: str, index: int = -1) -> mavlink2.MAVLink_message:
    return on_the_wire(mavlink2.MAVLink_param_request_read_message(1, 0, name.encode(), index))


def param_set(name: str, value: float, ptype: int = MAV_PARAM_TYPE_REAL32):
    return on_the_wire(mavlink2.MAVLink_param_set_message(1, 0, name.encode(), value, ptype))


def int_on_the_wire(value: int) -> float:
    """An INT32 value encoded bytewise in the float field (PARAM_ENCODE_BYTEWISE, §2.7)."""
    return struct.unpack("<f", struct.pack("<i", value))[0]


def values(reply: ParamReply) -> list[tuple[str, float, int, int, int]]:
    """The PARAM_VALUE messages of ``reply`` after a round trip, as plain tuples."""
    out = []
    for msg in reply.messages:
        got = on_the_wire(msg)
        assert got.get_type() == "PARAM_VALUE"
        out.append(
            (
                param_name(got.param_id),
                got.param_value,
                got.param_type,
                got.param_count,
                got.param_index,
            )
        )
    return out


@pytest.fixture
def server() -> ParameterServer:
    return ParameterServer([SimParams()])


def test_list_sends_every_parameter_once_with_count_and_index(server: ParameterServer) -> None:
    """PARAM_REQUEST_LIST: one PARAM_VALUE per row, in index order, each with the count."""
    reply = handle_param_message(server, request_list())
    got = values(reply)
    assert [name for name, *_ in got] == NAMES
    assert [index for *_, index in got] == list(range(len(NAMES)))
    assert {count for *_, count, _ in got} == {len(NAMES)}
    assert reply.refusal is None and reply.changed is None


def test_read_by_name_and_by_index_give_the_same_row(server: ParameterServer) -> None:
    """PARAM_REQUEST_READ by name (index -1) and by index (name ignored, §2.7) both answer
    with that parameter's current value; an integer parameter is typed INT32 and its value
    travels bytewise."""
    by_name = values(handle_param_message(server, request_read("SIM_STALL_MS")))
    index = NAMES.index("SIM_STALL_MS")
    by_index = values(handle_param_message(server, request_read("", index)))
    assert by_name == by_index
    ((name, wire, ptype, _, got_index),) = by_name
    assert (name, ptype, got_index) == ("SIM_STALL_MS", MAV_PARAM_TYPE_INT32, index)
    assert wire == int_on_the_wire(int(DEFAULTS["SIM_STALL_MS"]))


@pytest.mark.parametrize(
    ("name", "index", "sentence"),
    [
        ("NO_SUCH_PARAM", -1, "unknown parameter 'NO_SUCH_PARAM'"),
        ("", 99, "unknown parameter index 99"),
    ],
)
def test_reading_an_unknown_parameter_sends_nothing_and_says_why(
    server: ParameterServer, name: str, index: int, sentence: str
) -> None:
    """There is no PARAM_VALUE to send for a name or index that does not exist; the reply
    carries one sentence for the STATUSTEXT instead (§2.9)."""
    reply = handle_param_message(server, request_read(name, index))
    assert reply == ParamReply((), sentence)


def test_a_valid_set_is_applied_and_echoed(server: ParameterServer) -> None:
    """PARAM_SET within range: the echo carries the new value, the name is reported as
    changed, and a later read returns it."""
    reply = handle_param_message(server, param_set("SIM_NAV_SIGMA", 0.25))
    assert reply.refusal is None
    assert reply.changed == "SIM_NAV_SIGMA"
    ((name, wire, ptype, _, _),) = values(reply)
    assert (name, ptype) == ("SIM_NAV_SIGMA", MAV_PARAM_TYPE_REAL32)
    assert wire == pytest.approx(0.25)  # float32 on the wire
    assert server.table(SimParams).nav_sigma_m == pytest.approx(0.25)
    assert values(handle_param_message(server, request_read("SIM_NAV_SIGMA"))) == values(reply)


def test_an_integer_set_arrives_bytewise(server: ParameterServer) -> None:
    reply = handle_param_message(
        server, param_set("SIM_STALL_MS", int_on_the_wire(500), MAV_PARAM_TYPE_INT32)
    )
    assert reply.refusal is None
    assert server.table(SimParams).stall_timeout_ms == 500
    ((_, wire, ptype, _, _),) = values(reply)
    assert (wire, ptype) == (int_on_the_wire(500), MAV_PARAM_TYPE_INT32)


@pytest.mark.parametrize(
    ("value", "words"), [(7.0, "outside"), (-0.1, "outside"), (math.nan, "finite")]
)
def test_a_refused_set_echoes_the_old_value_and_says_why(
    server: ParameterServer, value: float, words: str
) -> None:
    """PARAM_SET out of range or NaN: refused with a sentence naming the parameter, nothing
    changes, and the echo still comes (§2.7: every PARAM_SET is answered) with the old
    value."""
    before = values(handle_param_message(server, request_read("SIM_NAV_SIGMA")))
    reply = handle_param_message(server, param_set("SIM_NAV_SIGMA", value))
    assert reply.refusal is not None
    assert "SIM_NAV_SIGMA" in reply.refusal and words in reply.refusal, reply.refusal
    assert reply.changed is None
    assert values(reply) == before
    assert server.table(SimParams).nav_sigma_m == DEFAULTS["SIM_NAV_SIGMA"]
    assert server.refused_sets == 1


def test_setting_an_unknown_parameter_has_no_echo(server: ParameterServer) -> None:
    reply = handle_param_message(server, param_set("NO_SUCH_PARAM", 1.0))
    assert reply.messages == ()
    assert reply.refusal is not None and "NO_SUCH_PARAM" in reply.refusal
    assert reply.changed is None


def test_a_sixteen_character_name_is_read_whole() -> None:
    """param_id is NUL-terminated unless it fills all 16 characters (§2.7)."""
    assert param_name(b"ABCDEFGHIJKLMNOP") == "ABCDEFGHIJKLMNOP"
    assert param_name(b"SIM_ACC_RND\x00\x00\x00\x00\x00") == "SIM_ACC_RND"
    assert param_name("SIM_ACC_RND") == "SIM_ACC_RND"
    sixteen = on_the_wire(mavlink2.MAVLink_param_request_read_message(1, 0, b"A" * 16, -1))
    assert param_name(sixteen.param_id) == "A" * 16


@pytest.mark.parametrize(
    ("target", "mine"),
    [((1, 1), True), ((0, 0), True), ((1, 0), True), ((2, 1), False), ((1, 2), False)],
)
def test_addressed_to_this_component_or_a_broadcast(target: tuple[int, int], mine: bool) -> None:
    """QGC asks component 0 (§2.1): a broadcast counts as addressed to us."""
    msg = on_the_wire(mavlink2.MAVLink_param_request_list_message(*target))
    assert addressed_to(msg, 1, 1) is mine


def test_a_message_that_is_not_a_parameter_request_is_a_caller_error(
    server: ParameterServer,
) -> None:
    heartbeat = on_the_wire(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    with pytest.raises(ValueError, match="HEARTBEAT"):
        handle_param_message(server, heartbeat)
