"""MissionItem field round trip and validate_mission result codes (mavlink-protocol.md §2.6)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from fcu.mission.items import MissionItem, MissionResult, validate_mission

NAN = float("nan")
# Jezero crater, as degE7 (the numbers only need to be a plausible global position)
LAT_E7 = 184_446_000
LON_E7 = 774_451_000
REL_ALT = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def waypoint(seq: int, **changes) -> MissionItem:
    """A valid waypoint 10 m up, yaw unset (NaN) as QGC and MAVSDK send it."""
    item = MissionItem(
        seq=seq,
        frame=REL_ALT,
        command=mavlink2.MAV_CMD_NAV_WAYPOINT,
        param4=NAN,
        x=LAT_E7 + 1000 * seq,
        y=LON_E7,
        z=10.0,
    )
    return replace(item, **changes)


def valid_mission() -> list[MissionItem]:
    """Takeoff, two waypoints, speed change, loiter, jump, RTL, land: every supported command."""
    return [
        MissionItem(
            0,
            mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
            mavlink2.MAV_CMD_NAV_TAKEOFF,
            current=1,
            param1=NAN,
            param4=NAN,
            x=LAT_E7,
            y=LON_E7,
            z=5.0,
        ),
        waypoint(1),
        MissionItem(2, mavlink2.MAV_FRAME_MISSION, mavlink2.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 1, 2.0),
        waypoint(3, frame=mavlink2.MAV_FRAME_GLOBAL_INT, z=120.0),
        MissionItem(
            4, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_CMD_NAV_LOITER_TIME, param1=5.0, z=-3.0
        ),
        MissionItem(5, mavlink2.MAV_FRAME_MISSION, mavlink2.MAV_CMD_DO_JUMP, param1=1, param2=2),
        MissionItem(6, mavlink2.MAV_FRAME_MISSION, mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH),
        MissionItem(
            7,
            mavlink2.MAV_FRAME_GLOBAL,
            mavlink2.MAV_CMD_NAV_LAND,
            param1=NAN,
            param2=NAN,
            param4=NAN,
            x=LAT_E7,
            y=LON_E7,
        ),
    ]


def with_item(index: int, **changes) -> list[MissionItem]:
    """The valid mission with item ``index`` changed."""
    items = valid_mission()
    items[index] = replace(items[index], **changes)
    return items


def test_item_fields_round_trip():
    """Given an item, when written to fields and read back, then it is equal."""
    item = waypoint(3, current=1, param1=2.5, z=-4.25)
    assert MissionItem.from_fields(**item.to_fields()) == item


def test_from_fields_ignores_message_extras_and_coerces_types():
    """Given a decoded MISSION_ITEM_INT dict with target ids, then those are ignored."""
    fields = {**waypoint(0).to_fields(), "target_system": 1, "mavpackettype": "MISSION_ITEM_INT"}
    fields["x"] = float(fields["x"])
    fields["param1"] = 1
    item = MissionItem.from_fields(**fields)
    assert isinstance(item.x, int)
    assert isinstance(item.param1, float)
    assert item == waypoint(0, param1=1.0)


@given(
    seq=st.integers(0, 65535),
    params=st.lists(st.floats(allow_nan=False, width=32), min_size=5, max_size=5),
    xy=st.tuples(st.integers(-(2**31), 2**31 - 1), st.integers(-(2**31), 2**31 - 1)),
)
@settings(max_examples=100, deadline=None)
def test_field_round_trip_for_any_values(seq, params, xy):
    """Given arbitrary field values, when round-tripped through fields, then equal."""
    item = MissionItem(seq, 6, 16, 0, 1, *params[:4], x=xy[0], y=xy[1], z=params[4])
    assert MissionItem.from_fields(**item.to_fields()) == item


def test_the_valid_mission_is_accepted():
    """Given a mission using every supported command and frame, then ACCEPTED, no reason."""
    result = validate_mission(valid_mission())
    assert result == MissionResult(mavlink2.MAV_MISSION_ACCEPTED, "")
    assert result.accepted


def test_empty_mission_is_valid():
    """Given no items (an upload of count 0 clears), then ACCEPTED."""
    assert validate_mission([]).accepted


@pytest.mark.parametrize(
    ("items", "code", "reason_part"),
    [
        pytest.param(
            with_item(3, frame=mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT),
            mavlink2.MAV_MISSION_UNSUPPORTED_FRAME,
            "item 3: frame 11",
            id="terrain-frame",
        ),
        pytest.param(
            with_item(1, frame=mavlink2.MAV_FRAME_MISSION),
            mavlink2.MAV_MISSION_UNSUPPORTED_FRAME,
            "item 1: command 16 needs a position",
            id="waypoint-in-mission-frame",
        ),
        pytest.param(
            with_item(1, command=mavlink2.MAV_CMD_DO_REPOSITION),
            mavlink2.MAV_MISSION_UNSUPPORTED,
            "item 1: command 192",
            id="unsupported-command",
        ),
        pytest.param(
            with_item(1, mission_type=mavlink2.MAV_MISSION_TYPE_FENCE),
            mavlink2.MAV_MISSION_UNSUPPORTED,
            "item 1: mission_type 1",
            id="fence-item",
        ),
        pytest.param(
            with_item(1, param1=NAN),
            mavlink2.MAV_MISSION_INVALID_PARAM1,
            "item 1: param1 hold time is NaN",
            id="nan-hold-time",
        ),
        pytest.param(
            with_item(1, param1=-1.0),
            mavlink2.MAV_MISSION_INVALID_PARAM1,
            "item 1: param1 hold time -1",
            id="negative-hold-time",
        ),
        pytest.param(
            with_item(4, param1=-0.5),
            mavlink2.MAV_MISSION_INVALID_PARAM1,
            "item 4: param1 loiter time",
            id="negative-loiter-time",
        ),
        pytest.param(
            with_item(1, param2=-2.0),
            mavlink2.MAV_MISSION_INVALID_PARAM2,
            "item 1: param2 acceptance radius",
            id="negative-acceptance-radius",
        ),
        pytest.param(
            with_item(1, param3=math.inf),
            mavlink2.MAV_MISSION_INVALID_PARAM3,
            "item 1: param3 pass radius inf is not finite",
            id="infinite-pass-radius",
        ),
        pytest.param(
            with_item(2, param2=0.0),
            mavlink2.MAV_MISSION_INVALID_PARAM2,
            "item 2: param2 speed 0 must be greater than 0",
            id="zero-speed",
        ),
        pytest.param(
            with_item(2, param2=-0.5),
            mavlink2.MAV_MISSION_INVALID_PARAM2,
            "item 2: param2 speed",
            id="negative-speed",
        ),
        pytest.param(
            with_item(2, param2=NAN),
            mavlink2.MAV_MISSION_INVALID_PARAM2,
            "item 2: param2 speed is NaN",
            id="nan-speed",
        ),
        pytest.param(
            with_item(5, param1=8.0),
            mavlink2.MAV_MISSION_INVALID_PARAM1,
            "item 5: jump target 8 is outside the mission of 8 items",
            id="jump-past-end",
        ),
        pytest.param(
            with_item(5, param1=5.0),
            mavlink2.MAV_MISSION_INVALID_PARAM1,
            "item 5: jump target 5 is the jump itself",
            id="jump-to-itself",
        ),
        pytest.param(
            with_item(5, param1=1.5),
            mavlink2.MAV_MISSION_INVALID_PARAM1,
            "whole number",
            id="fractional-jump-target",
        ),
        pytest.param(
            with_item(5, param2=NAN),
            mavlink2.MAV_MISSION_INVALID_PARAM2,
            "item 5: param2 repeat count is NaN",
            id="nan-repeat-count",
        ),
        pytest.param(
            with_item(3, x=951_000_000),
            mavlink2.MAV_MISSION_INVALID_PARAM5_X,
            "item 3: latitude 95.1 deg is out of range",
            id="latitude",
        ),
        pytest.param(
            with_item(7, x=-900_000_001),
            mavlink2.MAV_MISSION_INVALID_PARAM5_X,
            "item 7: latitude -90.0000001 deg is out of range",
            id="latitude-just-below-south-pole",
        ),
        pytest.param(
            with_item(1, y=1_800_000_001),
            mavlink2.MAV_MISSION_INVALID_PARAM6_Y,
            "item 1: longitude 180.0000001 deg is out of range",
            id="longitude",
        ),
        pytest.param(
            with_item(0, z=NAN),
            mavlink2.MAV_MISSION_INVALID_PARAM7,
            "item 0: altitude nan is not finite",
            id="nan-altitude",
        ),
        pytest.param(
            with_item(4, z=NAN),
            mavlink2.MAV_MISSION_INVALID_PARAM7,
            "item 4: altitude nan is not finite",
            id="nan-altitude-in-a-local-frame",
        ),
        pytest.param(
            with_item(4, z=-10_000.5),
            mavlink2.MAV_MISSION_INVALID_PARAM7,
            "item 4: altitude -10000.5 m is beyond",
            id="altitude-below-10-km",
        ),
        pytest.param(
            with_item(1, z=12_000.0),
            mavlink2.MAV_MISSION_INVALID_PARAM7,
            "item 1: altitude 12000 m",
            id="altitude-above-10-km",
        ),
        pytest.param(
            with_item(2, seq=3),
            mavlink2.MAV_MISSION_INVALID_SEQUENCE,
            "item 2: seq is 3 but must be 2",
            id="sequence-gap",
        ),
        pytest.param(
            [waypoint(0)] * 2,
            mavlink2.MAV_MISSION_INVALID_SEQUENCE,
            "item 1: seq is 0",
            id="duplicate-seq",
        ),
        pytest.param(
            [waypoint(i) for i in range(501)],
            mavlink2.MAV_MISSION_NO_SPACE,
            "501 items but at most 500",
            id="too-many-items",
        ),
    ],
)
def test_each_invalid_mission_gets_its_result_code(items, code, reason_part):
    """Given a mission with one kind of fault, then its MAV_MISSION_RESULT and a naming reason."""
    result = validate_mission(items)
    assert result.code == code, result.reason
    assert reason_part in result.reason
    assert not result.accepted


@pytest.mark.parametrize(
    "items",
    [
        pytest.param(with_item(1, param4=NAN), id="nan-waypoint-yaw"),
        pytest.param(with_item(0, param1=NAN, param4=NAN), id="nan-takeoff-pitch-and-yaw"),
        pytest.param(with_item(7, param1=NAN, param2=NAN), id="nan-land-options"),
        pytest.param(with_item(6, param1=NAN, x=2**31 - 1, z=NAN), id="rtl-ignores-everything"),
        pytest.param(with_item(2, param3=NAN), id="nan-throttle-is-no-change"),
        pytest.param(with_item(3, x=900_000_000, y=-1_800_000_000), id="pole-and-antimeridian"),
        pytest.param(with_item(1, z=-10_000.0), id="altitude-at-minus-10-km"),
        # QGC's null altitude (a terrain altitude it could not compute): flown level
        pytest.param(with_item(1, z=NAN), id="waypoint-without-altitude"),
        pytest.param(with_item(4, x=2**31 - 1), id="local-frame-x-not-a-latitude"),
    ],
)
def test_edge_values_that_are_valid(items):
    """Given NaN where MAVLink means "unset", or values on the limits, then ACCEPTED."""
    result = validate_mission(items)
    assert result.accepted, result.reason


def test_max_items_is_a_parameter():
    """Given a limit of 3, when 4 items arrive, then NO_SPACE; 3 items are accepted."""
    items = [waypoint(i) for i in range(4)]
    assert validate_mission(items, max_items=3).code == mavlink2.MAV_MISSION_NO_SPACE
    assert validate_mission(items[:3], max_items=3).accepted


def test_first_fault_decides():
    """Given two faulty items, then the result names the earlier one."""
    items = with_item(1, z=math.inf)
    items[3] = replace(items[3], x=951_000_000)
    assert validate_mission(items).reason.startswith("item 1:")


@pytest.mark.parametrize(("speed", "accepted"), [(-1.0, True), (-2.0, True), (-3.0, False)])
def test_change_speed_sentinels_are_accepted(speed: float, accepted: bool) -> None:
    """DO_CHANGE_SPEED speed -1 means "no change" and -2 "default" (common.xml): missions
    from other tools use them; any other non-positive speed is refused as INVALID_PARAM2."""
    items = [
        MissionItem(0, mavlink2.MAV_FRAME_MISSION, mavlink2.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 1, speed)
    ]
    result = validate_mission(items)
    assert result.accepted is accepted
    if not accepted:
        assert result.code == mavlink2.MAV_MISSION_INVALID_PARAM2
