"""Vehicle commands from the ground station: COMMAND_LONG with MAVSDK's retry rule (§2.4, §0).

A command is sent, and sent again with ``confirmation`` incremented when no COMMAND_ACK arrives
within :data:`ACK_TIMEOUT_S` (MAVSDK: 0.5 s, 3 retries, 4 sends in ~2 s). ``IN_PROGRESS``
keeps the wait open. Anything but ``ACCEPTED`` is a :class:`CommandError` whose sentence names
the result and quotes the FCU's STATUSTEXT explaining it, when it sent one.

Modes are set with ``MAV_CMD_DO_SET_MODE`` carrying the PX4 main and sub mode (§2.5), decoded
and encoded by :mod:`fcu.mission.flight_modes`, the one table of the PX4 layout in this project.
"""

from __future__ import annotations

import math
import time

from pymavlink.dialects.v20 import common as mavlink2

from fcu.mission.flight_modes import FlightMode, decode, parse_mode_name
from gcs.link import GcsError, GcsLink, Message

ACK_TIMEOUT_S = 0.5  # MAVSDK's per-send timeout (§0 item 5)
RETRIES = 3  # MAVSDK: 3 retries after the first send
IN_PROGRESS_TIMEOUT_S = 10.0  # how long an IN_PROGRESS command may take before we give up
STATUSTEXT_GRACE_S = 0.2  # a refusal's STATUSTEXT is sent with the ACK; allow it to arrive

MODE_NAMES = ", ".join(mode.px4_name.lower() for mode in FlightMode)


class CommandError(GcsError):
    """The vehicle refused a command, or never answered it."""


class UnknownModeError(ValueError):
    """An operator named a mode this vehicle does not fly (bad input, nothing was sent)."""


def result_name(result: int) -> str:
    entry = mavlink2.enums["MAV_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_RESULT {result}"


def command_name(command: int) -> str:
    entry = mavlink2.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else f"command {command}"


def send_command(link: GcsLink, command: int, *params: float) -> Message:
    """COMMAND_LONG (unset params NaN, as MAVSDK sends them) until its ACCEPTED COMMAND_ACK."""
    if len(params) > 7:
        raise ValueError(f"COMMAND_LONG has 7 params, got {len(params)}")
    values = [float(p) for p in params] + [math.nan] * (7 - len(params))
    system, component = link.target
    texts_before = len(link.view.statustexts)
    name = command_name(command)
    ack = None
    for confirmation in range(RETRIES + 1):
        link.mav.command_long_send(system, component, command, confirmation, *values)
        ack = link.poll("COMMAND_ACK", lambda m: m.command == command, timeout_s=ACK_TIMEOUT_S)
        if ack is not None:
            break
    if ack is None:
        raise CommandError(
            f"{name}: no COMMAND_ACK after {RETRIES + 1} sends in "
            f"{(RETRIES + 1) * ACK_TIMEOUT_S:g} s"
        )
    deadline = time.monotonic() + IN_PROGRESS_TIMEOUT_S
    while ack.result == mavlink2.MAV_RESULT_IN_PROGRESS:
        remaining = deadline - time.monotonic()
        nxt = None
        if remaining > 0:
            nxt = link.poll("COMMAND_ACK", lambda m: m.command == command, timeout_s=remaining)
        if nxt is None:
            raise CommandError(f"{name} was still in progress after {IN_PROGRESS_TIMEOUT_S:g} s")
        ack = nxt
    if ack.result != mavlink2.MAV_RESULT_ACCEPTED:
        link.receive(STATUSTEXT_GRACE_S)
        reasons = link.view.statustexts[texts_before:]
        why = f": {reasons[-1]}" if reasons else ""
        raise CommandError(f"{name} was refused ({result_name(ack.result)}){why}")
    return ack


def arm(link: GcsLink, force: bool = False) -> Message:
    """Arm once the pre-arm checks pass (:meth:`GcsLink.wait_armable`: the FCU's estimator
    levels on the pad first, as MAVSDK's examples wait for health); a forced arm does not
    wait."""
    if not force:
        link.wait_armable()
    return send_command(link, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196 if force else 0)


def disarm(link: GcsLink, force: bool = False) -> Message:
    return send_command(link, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196 if force else 0)


def takeoff(link: GcsLink, altitude_m: float) -> Message:
    """NAV_TAKEOFF to ``altitude_m`` above the ground (param7, as the FCU documents it)."""
    if not (math.isfinite(altitude_m) and altitude_m > 0):
        raise CommandError(f"take-off altitude must be a positive number of metres: {altitude_m}")
    nan = math.nan
    return send_command(
        link, mavlink2.MAV_CMD_NAV_TAKEOFF, nan, nan, nan, nan, nan, nan, altitude_m
    )


def start_mission(link: GcsLink) -> Message:
    """MISSION_START from the first item (arms on the ground, as PX4, once the pre-arm checks
    pass)."""
    link.wait_armable()
    return send_command(link, mavlink2.MAV_CMD_MISSION_START, 0, 0)


def land(link: GcsLink) -> Message:
    return send_command(link, mavlink2.MAV_CMD_NAV_LAND)


def return_to_launch(link: GcsLink) -> Message:
    return send_command(link, mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH)


def set_mode(link: GcsLink, mode: FlightMode) -> Message:
    return send_command(
        link,
        mavlink2.MAV_CMD_DO_SET_MODE,
        mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        mode.main_mode,
        mode.sub_mode,
    )


def hold(link: GcsLink) -> Message:
    return set_mode(link, FlightMode.HOLD)


def mode_by_name(text: str) -> FlightMode:
    """The mode an operator typed (hold, mission, rtl, land, takeoff, AUTO.LOITER ...)."""
    mode = parse_mode_name(text)
    if mode is None:
        raise UnknownModeError(f"unknown mode {text!r}; the vehicle flies {MODE_NAMES}")
    return mode


def heartbeat_mode(heartbeat: Message) -> FlightMode | None:
    """The mode a HEARTBEAT reports, decoded from the PX4 ``custom_mode`` layout."""
    return decode(heartbeat.custom_mode)


def heartbeat_armed(heartbeat: Message) -> bool:
    return bool(heartbeat.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
