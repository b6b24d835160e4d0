"""Flight modes in the PX4 ``custom_mode`` layout (mavlink-protocol.md §2.5).

MAVSDK decodes ``HEARTBEAT.custom_mode`` with the PX4 layout whenever ``base_mode`` carries
``MAV_MODE_FLAG_CUSTOM_MODE_ENABLED`` and the autopilot is not ArduPilot, and it sends
``MAV_CMD_DO_SET_MODE`` with p2 = PX4 main mode, p3 = PX4 sub mode (§0 item 2, §2.4). So our FCU
speaks that layout on the wire: bits 0-15 reserved, bits 16-23 main mode, bits 24-31 sub mode.

Only the modes this vehicle actually flies are members of :class:`FlightMode`; every other
value decodes to ``None`` so that a caller can answer "unsupported" instead of guessing.
"""

from __future__ import annotations

import math
from enum import Enum

from pymavlink.dialects.v20 import common as mavlink2

# PX4 main modes (§2.5, px4_custom_mode.h). Only those we use are named.
PX4_MAIN_MODE_POSCTL = 3
PX4_MAIN_MODE_AUTO = 4
PX4_MAIN_MODE_OFFBOARD = 6

# PX4 AUTO sub modes (§2.5): 1 READY, 2 TAKEOFF, 3 LOITER (Hold), 4 MISSION, 5 RTL, 6 LAND.
PX4_SUB_MODE_AUTO_TAKEOFF = 2
PX4_SUB_MODE_AUTO_LOITER = 3
PX4_SUB_MODE_AUTO_MISSION = 4
PX4_SUB_MODE_AUTO_RTL = 5
PX4_SUB_MODE_AUTO_LAND = 6

_MAIN_SHIFT = 16
_SUB_SHIFT = 24
_BYTE_MASK = 0xFF
_UINT32_MAX = 0xFFFF_FFFF


class FlightMode(Enum):
    """The supported modes; the value is the PX4 ``(main, sub)`` pair."""

    POSITION = (PX4_MAIN_MODE_POSCTL, 0)
    TAKEOFF = (PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_TAKEOFF)
    HOLD = (PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_LOITER)
    MISSION = (PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_MISSION)
    RTL = (PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_RTL)
    LAND = (PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_LAND)
    OFFBOARD = (PX4_MAIN_MODE_OFFBOARD, 0)  # setpoints streamed by a planner (fcu.offboard)

    @property
    def main_mode(self) -> int:
        """PX4 main mode (bits 16-23 of ``custom_mode``)."""
        return self.value[0]

    @property
    def sub_mode(self) -> int:
        """PX4 sub mode (bits 24-31 of ``custom_mode``); 0 for POSITION."""
        return self.value[1]

    @property
    def display_name(self) -> str:
        """The name QGroundControl shows for this PX4 mode."""
        return _DISPLAY_NAMES[self]

    @property
    def px4_name(self) -> str:
        """The PX4 internal name, e.g. ``AUTO.LOITER``."""
        return _PX4_NAMES[self]


_DISPLAY_NAMES: dict[FlightMode, str] = {
    FlightMode.POSITION: "Position",
    FlightMode.TAKEOFF: "Takeoff",
    FlightMode.HOLD: "Hold",
    FlightMode.MISSION: "Mission",
    FlightMode.RTL: "Return",
    FlightMode.LAND: "Land",
    FlightMode.OFFBOARD: "Offboard",
}

_PX4_NAMES: dict[FlightMode, str] = {
    FlightMode.POSITION: "POSCTL",
    FlightMode.TAKEOFF: "AUTO.TAKEOFF",
    FlightMode.HOLD: "AUTO.LOITER",
    FlightMode.MISSION: "AUTO.MISSION",
    FlightMode.RTL: "AUTO.RTL",
    FlightMode.LAND: "AUTO.LAND",
    FlightMode.OFFBOARD: "OFFBOARD",
}

# Every spelling an operator or a script might type; keys are upper case.
_NAME_ALIASES: dict[str, FlightMode] = {
    "POSCTL": FlightMode.POSITION,
    "POSITION": FlightMode.POSITION,
    "TAKEOFF": FlightMode.TAKEOFF,
    "AUTO.TAKEOFF": FlightMode.TAKEOFF,
    "HOLD": FlightMode.HOLD,
    "LOITER": FlightMode.HOLD,
    "AUTO.LOITER": FlightMode.HOLD,
    "MISSION": FlightMode.MISSION,
    "AUTO.MISSION": FlightMode.MISSION,
    "RTL": FlightMode.RTL,
    "RETURN": FlightMode.RTL,
    "AUTO.RTL": FlightMode.RTL,
    "LAND": FlightMode.LAND,
    "AUTO.LAND": FlightMode.LAND,
    "OFFBOARD": FlightMode.OFFBOARD,
}

_BY_MAIN_SUB: dict[tuple[int, int], FlightMode] = {mode.value: mode for mode in FlightMode}


def encode(mode: FlightMode) -> int:
    """``HEARTBEAT.custom_mode`` for ``mode`` (e.g. MISSION -> 0x04040000 = 67371008, §2.5)."""
    return (mode.main_mode << _MAIN_SHIFT) | (mode.sub_mode << _SUB_SHIFT)


def decode_main_sub(main_mode: float, sub_mode: float) -> FlightMode | None:
    """The mode for a PX4 ``(main, sub)`` pair, or ``None`` if it is not one we support.

    Accepts floats because ``MAV_CMD_DO_SET_MODE`` carries them in p2/p3 (§2.4); NaN,
    infinities and non-integral values are simply unsupported.
    """
    if not (math.isfinite(main_mode) and math.isfinite(sub_mode)):
        return None
    if main_mode != int(main_mode) or sub_mode != int(sub_mode):
        return None
    return _BY_MAIN_SUB.get((int(main_mode), int(sub_mode)))


def decode(custom_mode: int) -> FlightMode | None:
    """The mode encoded in ``custom_mode``, or ``None`` if unknown; never raises.

    The reserved low 16 bits are ignored, as PX4 leaves them free.
    """
    if not isinstance(custom_mode, int) or not 0 <= custom_mode <= _UINT32_MAX:
        return None
    main_mode = (custom_mode >> _MAIN_SHIFT) & _BYTE_MASK
    sub_mode = (custom_mode >> _SUB_SHIFT) & _BYTE_MASK
    return _BY_MAIN_SUB.get((main_mode, sub_mode))


def parse_mode_name(text: str) -> FlightMode | None:
    """The mode an operator named (``"hold"``, ``"AUTO.LOITER"``, ``"posctl"`` ...), or ``None``."""
    return _NAME_ALIASES.get(text.strip().upper())


def base_mode(armed: bool) -> int:
    """``HEARTBEAT.base_mode``: CUSTOM_MODE_ENABLED always, SAFETY_ARMED when armed (§2.1, §2.5).

    CUSTOM_MODE_ENABLED is what makes MAVSDK decode ``custom_mode`` with the PX4 layout; MAVSDK
    reads the armed state from SAFETY_ARMED.
    """
    flags = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if armed:
        flags |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    return flags
