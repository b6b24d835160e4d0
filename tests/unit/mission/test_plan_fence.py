"""A ``.plan``'s geofence and rally points as FENCE and RALLY items, and back (gcs.plan_fence).

The items are those the vehicle validates (fcu.mission.fence.fence_items): the parsed fence
of a good plan must pass that validator, and a round trip through the file must give the
same items (degE7 integers survive the 7-decimal degrees exactly, as in mission_files).
"""

from __future__ import annotations

import json

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fcu.mission.fence.fence_items import validate_fence, validate_rally
from gcs.mission_files import MissionFileError, parse_plan, to_plan
from sim_bridge.common.geodesy import LocalTangentPlane

LTP = LocalTangentPlane()
LAT, LON = 18.4447, 77.4508


def plan(fence: dict | None = None, rally: list | None = None) -> str:
    doc = {
        "fileType": "Plan",
        "version": 1,
        "mission": {
            "version": 2,
            "items": [
                {
                    "type": "SimpleItem",
                    "command": 22,
                    "frame": 3,
                    "params": [0, 0, 0, None, LAT, LON, 3],
                    "autoContinue": True,
                    "doJumpId": 1,
                }
            ],
        },
        "geoFence": fence or {"version": 2, "circles": [], "polygons": []},
        "rallyPoints": {"version": 2, "points": rally or []},
    }
    return json.dumps(doc)


FENCE = {
    "version": 2,
    "polygons": [
        {
            "inclusion": True,
            "version": 1,
            "polygon": [
                [LAT - 1e-4, LON - 1e-4],
                [LAT - 1e-4, LON + 1e-4],
                [LAT + 1e-4, LON + 1e-4],
                [LAT + 1e-4, LON - 1e-4],
            ],
        }
    ],
    "circles": [
        {"inclusion": False, "version": 1, "circle": {"center": [LAT, LON + 5e-5], "radius": 1.5}}
    ],
}
RALLY = [[LAT + 5e-5, LON, 4.0]]


def test_a_plans_fence_and_rally_points_become_the_items_the_vehicle_takes():
    mf = parse_plan(plan(FENCE, RALLY), "fenced.plan")
    assert [i.command for i in mf.fence] == [
        *[mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION] * 4,
        mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    ]
    assert [i.param1 for i in mf.fence] == [4.0, 4.0, 4.0, 4.0, 1.5]
    assert all(i.mission_type == mavlink2.MAV_MISSION_TYPE_FENCE for i in mf.fence)
    assert [i.seq for i in mf.fence] == list(range(5))
    assert validate_fence(mf.fence, LTP).accepted
    (point,) = mf.rally
    assert point.command == mavlink2.MAV_CMD_NAV_RALLY_POINT and point.z == 4.0
    assert point.frame == mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    assert validate_rally(mf.rally).accepted


def test_fence_and_rally_round_trip_through_the_file():
    mf = parse_plan(plan(FENCE, RALLY), "fenced.plan")
    again = parse_plan(to_plan(mf), "again.plan")
    assert again.fence == mf.fence and again.rally == mf.rally


@pytest.mark.parametrize(
    ("fence", "rally", "message"),
    [
        (
            {"polygons": [{"inclusion": True, "polygon": [[LAT, LON], [95.0, LON]]}]},
            None,
            r"geoFence polygon 0 vertex 1: latitude 95, longitude 77.4508 are out of range",
        ),
        (
            {"circles": [{"inclusion": True, "circle": {"center": [LAT, LON]}}]},
            None,
            r"geoFence circle 0: radius must be a number of metres",
        ),
        ({"polygons": [{"inclusion": 1, "polygon": []}]}, None, r"inclusion must be true or"),
        (None, [[LAT, LON, None]], r"rally point 0 must be"),
    ],
)
def test_bad_fence_or_rally_is_one_sentence_naming_the_part(fence, rally, message):
    with pytest.raises(MissionFileError, match=message) as caught:
        parse_plan(plan(fence, rally), "bad.plan")
    assert str(caught.value).startswith("bad.plan: ")
