"""MAV_CMD_INJECT_FAILURE against a real ``python -m fcu`` and simulator pair, from pymavlink.

One ``mars-sitl run --speed max`` (started with the flight-6 scenario knob on the simulator,
to check that ``--sim-param`` reaches the new SIM_VIO_* rows): the FCU refuses the command
with DENIED and says why while SYS_FAILURE_EN is 0 (its default, as PX4's), accepts it once a
PARAM_SET made it 1, says so by a WARNING STATUSTEXT, refuses a unit the vehicle lacks with
UNSUPPORTED, and answers every command with exactly one COMMAND_ACK. Waits are wall-clock
with the harness's timeouts and fail with what they last saw.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator

import pytest
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import GroundStation, running_sitl

INJECT = mavlink2.MAV_CMD_INJECT_FAILURE
VIO = mavlink2.FAILURE_UNIT_SENSOR_VIO
SIM_COMPONENT_ID = 25
SLIP_T_S = 20.0
QUIET_S = 1.0  # after the last command: long enough for any second ACK to arrive on loopback


def int32(msg: mavlink2.MAVLink_message) -> int:
    """A PARAM_VALUE's INT32 value (bytewise encoding)."""
    return struct.unpack("<i", struct.pack("<f", msg.param_value))[0]


@pytest.fixture(scope="module")
def gcs() -> Iterator[GroundStation]:
    with running_sitl(extra=(f"--sim-param=SIM_VIO_SLIP_T={SLIP_T_S!r}",)) as sitl:
        station = GroundStation(sitl)
        try:
            station.wait_heartbeat()
            station.wait_armable()  # the simulator is stepping the FCU
            yield station
        finally:
            station.close()


def read_param(gcs: GroundStation, name: str, component: int = 1) -> mavlink2.MAVLink_message:
    gcs.mav.param_request_read_send(gcs.target_system, component, name.encode(), -1)
    return gcs.wait(
        "PARAM_VALUE",
        lambda m: m.param_id == name,
        timeout_s=5.0,
        what=f"PARAM_VALUE of {name} from component {component}",
        from_component=component,
    )


def test_inject_failure_denied_until_sys_failure_en_then_accepted(gcs: GroundStation) -> None:
    acks: list[mavlink2.MAVLink_message] = []
    gcs.listeners.append(
        lambda m: acks.append(m) if m.get_type() == "COMMAND_ACK" and m.command == INJECT else None
    )
    sent = 0

    value = read_param(gcs, "SYS_FAILURE_EN")
    assert value.param_type == mavlink2.MAV_PARAM_TYPE_INT32, value
    assert int32(value) == 0, f"SYS_FAILURE_EN starts at {int32(value)}, PX4's default is 0"

    ack = gcs.command(INJECT, VIO, mavlink2.FAILURE_TYPE_OFF, 0)
    sent += 1
    assert ack.result == mavlink2.MAV_RESULT_DENIED, f"with SYS_FAILURE_EN 0: {ack}"
    gcs.wait_statustext("failure injection disabled (SYS_FAILURE_EN = 0)")

    echo = gcs.param_set("SYS_FAILURE_EN", 1, mavlink2.MAV_PARAM_TYPE_INT32)
    assert int32(echo) == 1, f"SYS_FAILURE_EN echoed {int32(echo)}"

    ack = gcs.command(INJECT, VIO, mavlink2.FAILURE_TYPE_OFF, 0)
    sent += 1
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED, f"with SYS_FAILURE_EN 1: {ack}"
    gcs.wait_statustext("failure injected: vio off (all instances)")

    ack = gcs.command(INJECT, mavlink2.FAILURE_UNIT_SENSOR_GPS, mavlink2.FAILURE_TYPE_OFF, 0)
    sent += 1
    assert ack.result == mavlink2.MAV_RESULT_UNSUPPORTED, f"GPS on Mars: {ack}"
    gcs.wait_statustext("failure unit gps unsupported")

    ack = gcs.command(INJECT, VIO, mavlink2.FAILURE_TYPE_OK, 0)
    sent += 1
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED, f"clearing: {ack}"
    gcs.wait_statustext("failure cleared: vio off")

    echo = gcs.param_set("SYS_FAILURE_EN", 0, mavlink2.MAV_PARAM_TYPE_INT32)
    assert int32(echo) == 0, f"SYS_FAILURE_EN echoed {int32(echo)}"
    gcs.poll("COMMAND_ACK", lambda m: False, timeout_s=QUIET_S)  # any late, second ACK
    assert len(acks) == sent, f"{len(acks)} COMMAND_ACKs for {sent} commands: {acks}"


def test_sim_param_reaches_the_visual_odometry_scenario_rows(gcs: GroundStation) -> None:
    """``--sim-param SIM_VIO_SLIP_T=20`` on the command line is the simulator's value."""
    gcs.wait_component(SIM_COMPONENT_ID)
    value = read_param(gcs, "SIM_VIO_SLIP_T", component=SIM_COMPONENT_ID)
    assert value.param_value == pytest.approx(SLIP_T_S), value
