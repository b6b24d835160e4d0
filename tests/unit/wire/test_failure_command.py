"""MAV_CMD_INJECT_FAILURE through a real FcuNode's services over loopback UDP.

A ground link sends COMMAND_LONG and PARAM_SET to the node's GCS link and the node's own run
loop answers: DENIED with the reason while SYS_FAILURE_EN is 0, ACCEPTED (and a WARNING
STATUSTEXT) once it is 1, UNSUPPORTED naming a unit the vehicle lacks, one COMMAND_ACK per
command; setting it back to 0 clears the failures in force and says so.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable

import pytest
from fcu_loopback import loopback_link
from pymavlink.dialects.v20 import common as mavlink2

from fcu.fcu_node import FcuNode
from fcu.health.failure_injection import FailureInjector, FailureType, FailureUnit, failure_rng
from fcu.services.commands import inject_failure
from sim_bridge.wire.link import LOOPBACK, UdpLink

DEADLINE_S = 2.0  # loopback answers in microseconds: reached only when something is broken
INJECT = mavlink2.MAV_CMD_INJECT_FAILURE


@pytest.fixture
def ground(node: FcuNode):
    link = loopback_link("ground", (LOOPBACK, node.links.gcs.local_port), system=255)
    try:
        yield link
    finally:
        link.close()


def exchange(
    node: FcuNode,
    ground: UdpLink,
    msg: mavlink2.MAVLink_message,
    done: Callable[[list[mavlink2.MAVLink_message]], bool],
    what: str,
) -> list[mavlink2.MAVLink_message]:
    """Send ``msg``, run the node until what the ground received satisfies ``done``."""
    got: list[mavlink2.MAVLink_message] = []
    ground.send(msg)
    deadline = time.monotonic() + DEADLINE_S
    start = time.monotonic()

    def stop() -> bool:
        got.extend(m for m in ground.receive() if m.get_type() != "HEARTBEAT")
        return done(got) or time.monotonic() > deadline

    node.run(stop)
    assert done(got), (
        f"{what}: not within {DEADLINE_S:g} s ({time.monotonic() - start:.2f} s);"
        f" got {[m.get_type() for m in got]}"
    )
    return got


def command(unit: int, kind: int, instance: float = 0.0) -> mavlink2.MAVLink_message:
    return mavlink2.MAVLink_command_long_message(
        1, 1, INJECT, 0, unit, kind, instance, math.nan, math.nan, math.nan, math.nan
    )


def acks(got: list[mavlink2.MAVLink_message]) -> list[mavlink2.MAVLink_message]:
    return [m for m in got if m.get_type() == "COMMAND_ACK"]


def texts(got: list[mavlink2.MAVLink_message]) -> list[tuple[int, str]]:
    return [(m.severity, m.text) for m in got if m.get_type() == "STATUSTEXT"]


def set_failure_en(value: int) -> mavlink2.MAVLink_message:
    wire = struct.unpack("<f", struct.pack("<i", value))[0]  # bytewise INT32
    return mavlink2.MAVLink_param_set_message(
        1, 1, b"SYS_FAILURE_EN", wire, mavlink2.MAV_PARAM_TYPE_INT32
    )


def with_ack_and_text(got: list[mavlink2.MAVLink_message]) -> bool:
    return bool(acks(got)) and bool(texts(got))


def test_refused_while_disabled_accepted_once_enabled_cleared_when_disabled(
    node: FcuNode, ground: UdpLink
) -> None:
    vio, off = FailureUnit.SENSOR_VIO, FailureType.OFF
    got = exchange(node, ground, command(vio, off), with_ack_and_text, "the refusal")
    assert [a.result for a in acks(got)] == [mavlink2.MAV_RESULT_DENIED]
    assert acks(got)[0].command == INJECT
    assert (mavlink2.MAV_SEVERITY_WARNING, "failure injection disabled (SYS_FAILURE_EN = 0)") in (
        texts(got)
    )

    exchange(
        node,
        ground,
        set_failure_en(1),
        lambda got: any(m.get_type() == "PARAM_VALUE" for m in got),
        "PARAM_VALUE of SYS_FAILURE_EN",
    )
    assert node.failures.enabled

    got = exchange(node, ground, command(vio, off), with_ack_and_text, "the injection")
    assert [a.result for a in acks(got)] == [mavlink2.MAV_RESULT_ACCEPTED]
    assert texts(got) == [
        (mavlink2.MAV_SEVERITY_WARNING, "failure injected: vio off (all instances)")
    ]
    assert node.failures.active() == ((vio, off),)

    got = exchange(
        node, ground, command(FailureUnit.SENSOR_MAG, off), with_ack_and_text, "unsupported"
    )
    assert [a.result for a in acks(got)] == [mavlink2.MAV_RESULT_UNSUPPORTED]
    assert "mag unsupported" in texts(got)[0][1], texts(got)

    got = exchange(
        node, ground, set_failure_en(0), lambda got: bool(texts(got)), "the clearing text"
    )
    assert (mavlink2.MAV_SEVERITY_INFO, "failure cleared: vio off (SYS_FAILURE_EN = 0)") in (
        texts(got)
    )
    assert node.failures.active() == () and not node.failures.enabled
    assert node.counters.handler_errors == 0


def test_the_parameters_are_read_as_px4_reads_them() -> None:
    """Unit and type rounded (lroundf), NaN instance = all; NaN unit denied with a reason;
    a clearing is INFO, a refusal and an injection WARNING."""
    failures = FailureInjector(failure_rng(0), enabled=True)
    outcome, severity = inject_failure(failures, (7.2, 1.9, math.nan))
    assert outcome.result == mavlink2.MAV_RESULT_ACCEPTED, outcome
    assert severity == mavlink2.MAV_SEVERITY_WARNING
    assert failures.active() == ((FailureUnit.SENSOR_DISTANCE_SENSOR, FailureType.STUCK),)
    outcome, severity = inject_failure(failures, (7.0, 0.0, 0.0))
    assert outcome.result == mavlink2.MAV_RESULT_ACCEPTED
    assert severity == mavlink2.MAV_SEVERITY_INFO and "cleared" in outcome.text
    outcome, severity = inject_failure(failures, (math.nan, 1.0, 0.0))
    assert outcome.result == mavlink2.MAV_RESULT_DENIED and "param1" in outcome.text
    assert severity == mavlink2.MAV_SEVERITY_WARNING
