"""Mission items and whole-mission validation (mavlink-protocol.md §2.6, Appendix A).

:class:`MissionItem` mirrors ``MISSION_ITEM_INT``. :func:`validate_mission` checks a complete
mission before it may replace the active one and answers with the precise
``MAV_MISSION_RESULT`` code the GCS will show, plus a one-sentence reason naming the item.

Coordinates: x/y are degE7 integers in every global frame. The spec wants unscaled values in
the non-INT global frames 0 and 3 of MISSION_ITEM_INT, but MAVSDK and QGC send them scaled by
1e7 (§2.6), so we treat all global frames alike. In LOCAL_NED x/y are metres x 1e4 (§2.6).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

from pymavlink.dialects.v20 import common as mavlink2

from sim_bridge.common.geodesy import DEGE7_PER_DEG, LAT_LIMIT_DEG, LON_LIMIT_DEG

ALT_LIMIT_M = 10_000.0  # beyond ±10 km the item is a unit or frame mistake, not a Mars flight
DEFAULT_MAX_ITEMS = 500

GLOBAL_FRAMES = frozenset(
    {
        mavlink2.MAV_FRAME_GLOBAL,
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink2.MAV_FRAME_GLOBAL_INT,
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    }
)
SUPPORTED_FRAMES = GLOBAL_FRAMES | {mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_MISSION}

# Commands whose x/y/z are a position; the others ignore them (and usually use frame MISSION).
POSITIONAL_COMMANDS = frozenset(
    {
        mavlink2.MAV_CMD_NAV_WAYPOINT,
        mavlink2.MAV_CMD_NAV_LOITER_TIME,
        mavlink2.MAV_CMD_NAV_LOITER_UNLIM,
        mavlink2.MAV_CMD_NAV_LOITER_TURNS,
        mavlink2.MAV_CMD_NAV_LAND,
        mavlink2.MAV_CMD_NAV_TAKEOFF,
        mavlink2.MAV_CMD_DO_SET_ROI_LOCATION,
    }
)
SUPPORTED_COMMANDS = POSITIONAL_COMMANDS | {
    mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    mavlink2.MAV_CMD_NAV_DELAY,
    mavlink2.MAV_CMD_DO_CHANGE_SPEED,
    mavlink2.MAV_CMD_DO_JUMP,
    mavlink2.MAV_CMD_DO_SET_ROI_NONE,
    mavlink2.MAV_CMD_DO_SET_HOME,
    mavlink2.MAV_CMD_CONDITION_YAW,
}

# Positional commands whose altitude may be NaN in a global frame: the leg is flown at the
# altitude the vehicle is at (QGroundControl leaves it null for a terrain-relative altitude it
# could not compute, as in its PX4 multicopter test plan); a landing does not use it.
ALTITUDE_OPTIONAL_COMMANDS = frozenset(
    {
        mavlink2.MAV_CMD_NAV_WAYPOINT,
        mavlink2.MAV_CMD_NAV_LOITER_TIME,
        mavlink2.MAV_CMD_NAV_LOITER_UNLIM,
        mavlink2.MAV_CMD_NAV_LOITER_TURNS,
        mavlink2.MAV_CMD_NAV_LAND,
    }
)

# Commands a PX4 multicopter plan may hold that mean nothing for this vehicle, and why; they
# are refused naming the item (the others not in SUPPORTED_COMMANDS are refused as unknown).
MEANINGLESS_COMMANDS = {
    mavlink2.MAV_CMD_DO_SET_SERVO: "this vehicle has no servo outputs for a mission",
    mavlink2.MAV_CMD_DO_SET_RELAY: "this vehicle has no relays",
    mavlink2.MAV_CMD_DO_DIGICAM_CONTROL: "this vehicle has no mission camera",
    mavlink2.MAV_CMD_DO_SET_CAM_TRIGG_DIST: "this vehicle has no mission camera",
    mavlink2.MAV_CMD_IMAGE_START_CAPTURE: "this vehicle has no mission camera",
    mavlink2.MAV_CMD_VIDEO_START_CAPTURE: "this vehicle has no mission camera",
    mavlink2.MAV_CMD_DO_MOUNT_CONTROL: "this vehicle has no gimbal",
    mavlink2.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: "this vehicle has no gimbal",
    mavlink2.MAV_CMD_DO_VTOL_TRANSITION: "this vehicle is no VTOL",
    mavlink2.MAV_CMD_NAV_VTOL_TAKEOFF: "this vehicle is no VTOL",
    mavlink2.MAV_CMD_NAV_VTOL_LAND: "this vehicle is no VTOL",
    mavlink2.MAV_CMD_DO_LAND_START: "this vehicle has no fixed-wing landing sequence",
    mavlink2.MAV_CMD_DO_PARACHUTE: "this vehicle carries no parachute (Mars' air is too thin)",
    mavlink2.MAV_CMD_DO_GRIPPER: "this vehicle has no gripper",
    mavlink2.MAV_CMD_DO_WINCH: "this vehicle has no winch",
}

_INVALID_PARAM = (
    mavlink2.MAV_MISSION_INVALID_PARAM1,
    mavlink2.MAV_MISSION_INVALID_PARAM2,
    mavlink2.MAV_MISSION_INVALID_PARAM3,
    mavlink2.MAV_MISSION_INVALID_PARAM4,
)


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One ``MISSION_ITEM_INT`` (§2.6); field names and meanings are those of the message."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0  # degE7 latitude in global frames, metres x 1e4 in LOCAL_NED
    y: int = 0  # degE7 longitude in global frames, metres x 1e4 in LOCAL_NED
    z: float = 0.0  # metres, in the frame's altitude reference
    mission_type: int = mavlink2.MAV_MISSION_TYPE_MISSION

    @classmethod
    def from_fields(cls, **fields: float) -> MissionItem:
        """Build from message fields by name; unknown names (target ids ...) are ignored.

        Integer fields are coerced to ``int`` and float fields to ``float``, so a decoded
        pymavlink message's ``to_dict()`` can be passed straight in.
        """
        known = {name: fields[name] for name in _FIELD_NAMES if name in fields}
        for name in _INT_FIELDS & known.keys():
            known[name] = int(known[name])
        for name in _FLOAT_FIELDS & known.keys():
            known[name] = float(known[name])
        return cls(**known)

    def to_fields(self) -> dict[str, float]:
        """The message fields by name; ``from_fields(**item.to_fields()) == item``."""
        return asdict(self)

    @property
    def lat_deg(self) -> float:
        """Latitude in degrees (meaningful in global frames only)."""
        return self.x / DEGE7_PER_DEG

    @property
    def lon_deg(self) -> float:
        """Longitude in degrees (meaningful in global frames only)."""
        return self.y / DEGE7_PER_DEG

    def params(self) -> tuple[float, float, float, float]:
        """``(param1, param2, param3, param4)``."""
        return (self.param1, self.param2, self.param3, self.param4)


_FIELD_NAMES = tuple(MissionItem.__dataclass_fields__)
_INT_FIELDS = frozenset(
    {"seq", "frame", "command", "current", "autocontinue", "x", "y", "mission_type"}
)
_FLOAT_FIELDS = frozenset({"param1", "param2", "param3", "param4", "z"})


@dataclass(frozen=True, slots=True)
class MissionResult:
    """A ``MAV_MISSION_RESULT`` code and the reason in one sentence (empty when accepted)."""

    code: int
    reason: str = ""

    @property
    def accepted(self) -> bool:
        """True if the mission may become active."""
        return self.code == mavlink2.MAV_MISSION_ACCEPTED


ACCEPTED = MissionResult(mavlink2.MAV_MISSION_ACCEPTED)


@dataclass(frozen=True, slots=True)
class _ParamRule:
    """How one of param1..4 is checked: NaN allowed as "unset", lower bound, integrality."""

    name: str
    nan_allowed: bool = False
    min_value: float = -math.inf
    min_exclusive: bool = False
    integer: bool = False
    checked: bool = True
    sentinels: tuple[float, ...] = ()  # special values with a meaning of their own


_ANY = _ParamRule("unused", checked=False)  # not used by the command: any value is ignored
_YAW = _ParamRule("yaw", nan_allowed=True)  # NaN = keep the current heading mode (§2.4)

# One row per supported command: the rules for param1..param4 (common.xml meanings).
_PARAM_RULES: dict[int, tuple[_ParamRule, _ParamRule, _ParamRule, _ParamRule]] = {
    mavlink2.MAV_CMD_NAV_WAYPOINT: (
        _ParamRule("hold time", min_value=0.0),
        _ParamRule("acceptance radius", min_value=0.0),
        _ParamRule("pass radius"),
        _YAW,
    ),
    mavlink2.MAV_CMD_NAV_LOITER_TIME: (
        _ParamRule("loiter time", min_value=0.0),
        _ParamRule("heading-required flag", min_value=0.0, integer=True),
        _ParamRule("loiter radius"),
        _ANY,
    ),
    # Land p1 (abort altitude) and p2 (precision-land mode) are optional: NaN means "none".
    mavlink2.MAV_CMD_NAV_LAND: (
        _ParamRule("abort altitude", nan_allowed=True),
        _ParamRule("precision-land mode", nan_allowed=True, min_value=0.0, integer=True),
        _ANY,
        _YAW,
    ),
    # A rotorcraft ignores the takeoff pitch, and MAVSDK sends it as NaN (§2.4).
    mavlink2.MAV_CMD_NAV_TAKEOFF: (
        _ParamRule("pitch", nan_allowed=True),
        _ANY,
        _ANY,
        _YAW,
    ),
    mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH: (_ANY, _ANY, _ANY, _ANY),
    mavlink2.MAV_CMD_NAV_LOITER_UNLIM: (_ANY, _ANY, _ParamRule("loiter radius"), _YAW),
    # p3 radius: its sign is the direction (positive clockwise); 0 holds at the point
    mavlink2.MAV_CMD_NAV_LOITER_TURNS: (
        _ParamRule("turns", min_value=0.0),
        _ANY,
        _ParamRule("loiter radius"),
        _ANY,
    ),
    # p1 -1 waits for a time of day (p2-p4), checked separately: this vehicle has no UTC clock
    mavlink2.MAV_CMD_NAV_DELAY: (_ParamRule("delay", min_value=0.0), _ANY, _ANY, _ANY),
    mavlink2.MAV_CMD_CONDITION_YAW: (
        _ParamRule("target angle"),
        _ParamRule("angular speed", min_value=0.0),
        _ParamRule("direction", min_value=-1.0, integer=True),
        _ParamRule("relative flag", min_value=0.0, integer=True),
    ),
    # ROI p1 is the gimbal device id: no gimbal, the whole vehicle yaws to face the point
    mavlink2.MAV_CMD_DO_SET_ROI_LOCATION: (_ANY, _ANY, _ANY, _ANY),
    mavlink2.MAV_CMD_DO_SET_ROI_NONE: (_ANY, _ANY, _ANY, _ANY),
    mavlink2.MAV_CMD_DO_SET_HOME: (
        _ParamRule("use-current flag", min_value=0.0, integer=True),
        _ANY,
        _ANY,
        _ANY,
    ),
    mavlink2.MAV_CMD_DO_CHANGE_SPEED: (
        _ParamRule("speed type", min_value=0.0, integer=True),
        # -1 = no change, -2 = return to the default speed (common.xml MAV_CMD_DO_CHANGE_SPEED)
        _ParamRule("speed", min_value=0.0, min_exclusive=True, sentinels=(-1.0, -2.0)),
        _ANY,
        _ANY,
    ),
    # The jump target is checked against the mission separately (it needs the item count).
    mavlink2.MAV_CMD_DO_JUMP: (
        _ParamRule("jump target", min_value=0.0, integer=True),
        _ParamRule("repeat count", min_value=0.0, integer=True),
        _ANY,
        _ANY,
    ),
}


def validate_mission(
    items: Sequence[MissionItem], *, max_items: int = DEFAULT_MAX_ITEMS
) -> MissionResult:
    """Check a whole mission; the first problem found decides the result.

    An empty mission is valid: uploading it clears the mission (§2.6, ``count=0``).
    """
    if len(items) > max_items:
        return MissionResult(
            mavlink2.MAV_MISSION_NO_SPACE,
            f"mission has {len(items)} items but at most {max_items} fit",
        )
    for index, item in enumerate(items):
        result = _validate_item(index, item, len(items))
        if not result.accepted:
            return result
    return ACCEPTED


def _validate_item(index: int, item: MissionItem, count: int) -> MissionResult:
    if item.seq != index:
        return MissionResult(
            mavlink2.MAV_MISSION_INVALID_SEQUENCE,
            f"item {index}: seq is {item.seq} but must be {index}",
        )
    if item.mission_type != mavlink2.MAV_MISSION_TYPE_MISSION:
        return MissionResult(
            mavlink2.MAV_MISSION_UNSUPPORTED,
            f"item {index}: mission_type {item.mission_type} is not supported",
        )
    if item.frame not in SUPPORTED_FRAMES:
        return MissionResult(
            mavlink2.MAV_MISSION_UNSUPPORTED_FRAME,
            f"item {index}: frame {item.frame} is not supported",
        )
    if item.command in MEANINGLESS_COMMANDS:
        return MissionResult(
            mavlink2.MAV_MISSION_UNSUPPORTED,
            f"item {index}: command {item.command} is refused: "
            f"{MEANINGLESS_COMMANDS[item.command]}",
        )
    if item.command not in SUPPORTED_COMMANDS:
        return MissionResult(
            mavlink2.MAV_MISSION_UNSUPPORTED,
            f"item {index}: command {item.command} is not supported",
        )
    if item.command == mavlink2.MAV_CMD_NAV_DELAY and item.param1 == -1.0:
        return MissionResult(
            mavlink2.MAV_MISSION_INVALID_PARAM1,
            f"item {index}: param1 delay -1 waits for a time of day, and this vehicle has no"
            " UTC clock (give the delay in seconds)",
        )
    for number, (value, rule) in enumerate(zip(item.params(), _PARAM_RULES[item.command]), start=1):
        problem = _param_problem(value, rule)
        if problem:
            return MissionResult(
                _INVALID_PARAM[number - 1], f"item {index}: param{number} {rule.name} {problem}"
            )
    if item.command == mavlink2.MAV_CMD_DO_JUMP:
        result = _validate_jump(index, item, count)
        if not result.accepted:
            return result
    if item.command == mavlink2.MAV_CMD_CONDITION_YAW:
        result = _validate_condition_yaw(index, item)
        if not result.accepted:
            return result
    if item.command in POSITIONAL_COMMANDS or (
        item.command == mavlink2.MAV_CMD_DO_SET_HOME and item.param1 == 0.0
    ):
        return validate_position(
            index, item, altitude_optional=item.command in ALTITUDE_OPTIONAL_COMMANDS
        )
    return ACCEPTED


def _validate_condition_yaw(index: int, item: MissionItem) -> MissionResult:
    if item.param3 > 1.0:
        return MissionResult(
            mavlink2.MAV_MISSION_INVALID_PARAM3,
            f"item {index}: param3 direction {item.param3:g} must be -1, 0 or 1",
        )
    if item.param4 > 1.0:
        return MissionResult(
            mavlink2.MAV_MISSION_INVALID_PARAM4,
            f"item {index}: param4 relative flag {item.param4:g} must be 0 or 1",
        )
    if item.param4 == 0.0 and not 0.0 <= item.param1 <= 360.0:
        return MissionResult(
            mavlink2.MAV_MISSION_INVALID_PARAM1,
            f"item {index}: param1 absolute heading {item.param1:g} deg must be in 0..360",
        )
    return ACCEPTED


def _param_problem(value: float, rule: _ParamRule) -> str:
    """Why ``value`` breaks ``rule``, as the end of a sentence; empty if it does not."""
    if not rule.checked:
        return ""
    if math.isnan(value):
        return "" if rule.nan_allowed else "is NaN but a number is required"
    if math.isinf(value):
        return f"{value} is not finite"
    if value in rule.sentinels:
        return ""
    if rule.min_exclusive and value <= rule.min_value:
        return f"{value:g} must be greater than {rule.min_value:g}"
    if value < rule.min_value:
        return f"{value:g} must not be less than {rule.min_value:g}"
    if rule.integer and value != int(value):
        return f"{value:g} must be a whole number"
    return ""


def _validate_jump(index: int, item: MissionItem, count: int) -> MissionResult:
    target = int(item.param1)
    if target >= count:
        return MissionResult(
            mavlink2.MAV_MISSION_INVALID_PARAM1,
            f"item {index}: jump target {target} is outside the mission of {count} items",
        )
    if target == index:
        return MissionResult(
            mavlink2.MAV_MISSION_INVALID_PARAM1,
            f"item {index}: jump target {target} is the jump itself",
        )
    return ACCEPTED


def validate_position(
    index: int, item: MissionItem, *, altitude_optional: bool = False
) -> MissionResult:
    """Check the position of an item that needs one (any mission type); ``index`` names it.
    ``altitude_optional``: a NaN altitude in a global frame is "the altitude flown at"."""
    if item.frame == mavlink2.MAV_FRAME_MISSION:
        # frame MISSION is for items without a position (§2.6); a waypoint there has no meaning
        return MissionResult(
            mavlink2.MAV_MISSION_UNSUPPORTED_FRAME,
            f"item {index}: command {item.command} needs a position but frame is MISSION",
        )
    if item.frame in GLOBAL_FRAMES:
        if abs(item.lat_deg) > LAT_LIMIT_DEG:
            return MissionResult(
                mavlink2.MAV_MISSION_INVALID_PARAM5_X,
                f"item {index}: latitude {item.lat_deg:.10g} deg is out of range",
            )
        if abs(item.lon_deg) > LON_LIMIT_DEG:
            return MissionResult(
                mavlink2.MAV_MISSION_INVALID_PARAM6_Y,
                f"item {index}: longitude {item.lon_deg:.10g} deg is out of range",
            )
    if altitude_optional and item.frame in GLOBAL_FRAMES and math.isnan(item.z):
        return ACCEPTED
    if not math.isfinite(item.z):
        return MissionResult(
            mavlink2.MAV_MISSION_INVALID_PARAM7,
            f"item {index}: altitude {item.z} is not finite",
        )
    if abs(item.z) > ALT_LIMIT_M:
        return MissionResult(
            mavlink2.MAV_MISSION_INVALID_PARAM7,
            f"item {index}: altitude {item.z:g} m is beyond ±{ALT_LIMIT_M:g} m",
        )
    return ACCEPTED
