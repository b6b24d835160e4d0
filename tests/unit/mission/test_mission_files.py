"""Mission file parsers and writers: .plan JSON and QGC WPL 110 (mavlink-protocol.md §5)."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fcu.mission.items import MissionItem
from gcs.mission_files import (
    MAX_FILE_BYTES,
    MissionFile,
    MissionFileError,
    check_mission,
    load_mission_file,
    parse_mission_text,
    parse_plan,
    parse_wpl,
    to_plan,
    to_wpl,
)
from sim_bridge.common.geodesy import JEZERO_HOME, to_degE7

NAN = math.nan
REL_ALT = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT
HOME_LAT_E7 = to_degE7(JEZERO_HOME.lat_deg, kind="lat")
HOME_LON_E7 = to_degE7(JEZERO_HOME.lon_deg, kind="lon")


def same(a: MissionFile, b: MissionFile) -> bool:
    """Equality with NaN equal to NaN (a NaN param means "unset" in both files)."""

    def key(item: MissionItem) -> tuple:
        return tuple("nan" if isinstance(v, float) and math.isnan(v) else v
                     for v in item.to_fields().values())  # fmt: skip

    return (a.home, a.source_format, [key(i) for i in a.items]) == (
        b.home,
        b.source_format,
        [key(i) for i in b.items],
    )


def every_kind_of_item() -> tuple[MissionItem, ...]:
    """Takeoff, waypoints in global, local and awkward coordinates, speed, jump, RTL, land."""
    lat, lon = HOME_LAT_E7, HOME_LON_E7
    return (
        MissionItem(0, REL_ALT, mavlink2.MAV_CMD_NAV_TAKEOFF, current=1,
                    param1=NAN, param4=NAN, x=lat, y=lon, z=10.0),
        MissionItem(1, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink2.MAV_CMD_NAV_WAYPOINT,
                    param1=2.5, param2=0.1, param4=NAN, x=lat + 1, y=lon - 1, z=1 / 3),
        MissionItem(2, mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_CMD_NAV_WAYPOINT,
                    x=-899_999_999, y=1_799_999_999, z=-12.345678901),
        MissionItem(3, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_CMD_NAV_WAYPOINT,
                    x=123_457, y=-98_765, z=-4.0),
        MissionItem(4, mavlink2.MAV_FRAME_MISSION, mavlink2.MAV_CMD_DO_CHANGE_SPEED,
                    param1=1.0, param2=3.0, param3=-1.0),
        MissionItem(5, mavlink2.MAV_FRAME_MISSION, mavlink2.MAV_CMD_DO_JUMP,
                    param1=1.0, param2=2.0),
        MissionItem(6, mavlink2.MAV_FRAME_GLOBAL_INT, mavlink2.MAV_CMD_NAV_LOITER_TIME,
                    autocontinue=0, param1=5.0, x=lat, y=lon + 7, z=3.0),
        MissionItem(7, mavlink2.MAV_FRAME_MISSION, mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH),
        MissionItem(8, REL_ALT, mavlink2.MAV_CMD_NAV_LAND, param1=NAN, param2=NAN,
                    param4=NAN, x=lat, y=lon, z=0.0),
    )  # fmt: skip


MAVSDK_PLAN = {
    "fileType": "Plan",
    "version": 1,
    "groundStation": "QGroundControl",
    "geoFence": {"circles": [], "polygons": [], "version": 2},
    "rallyPoints": {"points": [], "version": 2},
    "mission": {
        "version": 2,
        "firmwareType": 0,
        "vehicleType": 2,
        "cruiseSpeed": 15,
        "hoverSpeed": 5,
        "globalPlanAltitudeMode": 1,
        "plannedHomePosition": [JEZERO_HOME.lat_deg, JEZERO_HOME.lon_deg, JEZERO_HOME.alt_m],
        "items": [
            {"type": "SimpleItem", "command": 22, "frame": 3, "doJumpId": 1,
             "autoContinue": True, "AMSLAltAboveTerrain": None, "Altitude": 10,
             "AltitudeMode": 1, "params": [0, 0, 0, None, 18.4447, 77.4508, 10]},
            {"type": "SimpleItem", "command": 16, "frame": 3, "doJumpId": 2,
             "autoContinue": True, "params": [0, 0, 0, None, 18.4448, 77.4509, 10]},
            {"type": "SimpleItem", "command": 21, "frame": 3, "doJumpId": 3,
             "autoContinue": True, "params": [0, 0, 0, None, 18.4448, 77.4509, 0]},
        ],
    },
}  # fmt: skip

WPL_TEXT = (
    "QGC WPL 110\n"
    "0\t1\t0\t16\t0\t0\t0\t0\t18.44470000\t77.45080000\t0.0\t1\n"
    "# climb\n"
    "1\t0\t3\t22\t0\t0\t0\tnan\t18.44470000\t77.45080000\t10.0\t1\n"
    "2 0 3 16 0 0 0 nan 18.44480000 77.45090000 10.0 1\n"
    "\n"
    "3\t0\t3\t21\t0\t0\t0\tnan\t18.44480000\t77.45090000\t0.0\t1\n"
)


def plan_text(**mission_changes) -> str:
    doc = json.loads(json.dumps(MAVSDK_PLAN))
    doc["mission"].update(mission_changes)
    return json.dumps(doc)


def plan_with_item(item: dict) -> str:
    return plan_text(items=[item])


# --- round trips -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("write", "parse", "fmt"), [(to_plan, parse_plan, "plan"), (to_wpl, parse_wpl, "wpl")]
)
@pytest.mark.parametrize("home", [JEZERO_HOME, None])
def test_round_trip_is_exact(write, parse, fmt, home):
    # Given a mission with every supported command and frame, degE7 extremes and odd floats
    mf = MissionFile(items=every_kind_of_item(), home=home, source_format=fmt)
    # When it is written and parsed back
    back = parse(write(mf))
    # Then every integer and float is identical (NaN stays NaN)
    assert same(back, mf)


def test_plan_to_wpl_and_back_keeps_the_mission():
    plan = parse_plan(to_plan(MissionFile(every_kind_of_item(), JEZERO_HOME, "plan")))
    wpl = parse_wpl(to_wpl(plan))
    assert same(replace(wpl, source_format="plan"), plan)


def test_written_plan_has_qgc_structure():
    doc = json.loads(to_plan(MissionFile(every_kind_of_item(), JEZERO_HOME, "plan")))
    assert doc["fileType"] == "Plan"
    items = doc["mission"]["items"]
    assert [i["doJumpId"] for i in items] == list(range(1, 10))
    # DO_JUMP to seq 1 is written as QGC's doJumpId 2
    assert items[5]["command"] == mavlink2.MAV_CMD_DO_JUMP
    assert items[5]["params"][0] == 2
    assert items[0]["params"][3] is None  # NaN yaw as null
    assert doc["mission"]["plannedHomePosition"] == [18.4447, 77.4508, 0.0]


# --- .plan -------------------------------------------------------------------------------------


def test_mavsdk_style_plan_gives_frame3_dege7_items_and_home():
    mf = parse_plan(plan_text(), "three.plan")
    assert mf.source_format == "plan"
    assert mf.home == JEZERO_HOME
    assert [i.command for i in mf.items] == [22, 16, 21]
    assert [i.frame for i in mf.items] == [REL_ALT] * 3
    assert [i.seq for i in mf.items] == [0, 1, 2]
    assert [i.current for i in mf.items] == [1, 0, 0]
    assert (mf.items[0].x, mf.items[0].y) == (184_447_000, 774_508_000)
    assert (mf.items[1].x, mf.items[1].y) == (184_448_000, 774_509_000)
    assert all(isinstance(i.x, int) and isinstance(i.y, int) for i in mf.items)
    assert all(math.isnan(i.param4) for i in mf.items)
    assert [i.z for i in mf.items] == [10.0, 10.0, 0.0]
    check_mission(mf, "three.plan")  # the FCU would accept it


def test_plan_frame_mission_item_has_no_position():
    item = {"type": "SimpleItem", "command": 178, "frame": 2, "autoContinue": True,
            "params": [1, 3, -1, 0, 55.5, None, 0]}  # fmt: skip
    (parsed,) = parse_plan(plan_with_item(item)).items
    assert (parsed.x, parsed.y) == (0, 0)


def test_plan_local_ned_metres_become_units_of_1e_minus4_m():
    item = {"type": "SimpleItem", "command": 16, "frame": 1, "autoContinue": False,
            "params": [0, 0, 0, 0, 12.34567, -0.5, -3]}  # fmt: skip
    (parsed,) = parse_plan(plan_with_item(item)).items
    assert (parsed.x, parsed.y, parsed.z, parsed.autocontinue) == (123_457, -5_000, -3.0, 0)


def test_plan_jump_target_is_translated_from_do_jump_id():
    items = [
        {"type": "SimpleItem", "command": 16, "frame": 3, "doJumpId": 7, "autoContinue": True,
         "params": [0, 0, 0, 0, 18.4447, 77.4508, 10]},
        {"type": "SimpleItem", "command": 177, "frame": 2, "doJumpId": 8, "autoContinue": True,
         "params": [7, 2, 0, 0, 0, 0, 0]},
    ]  # fmt: skip
    assert parse_plan(plan_text(items=items)).items[1].param1 == 0.0
    items[1]["params"][0] = 5
    with pytest.raises(MissionFileError, match=r"j\.plan item 1: DO_JUMP target 5"):
        parse_plan(plan_text(items=items), "j.plan")


def test_plan_without_home_is_allowed():
    doc = json.loads(plan_text())
    del doc["mission"]["plannedHomePosition"]
    assert parse_plan(json.dumps(doc)).home is None


GOOD_ITEM = MAVSDK_PLAN["mission"]["items"][1]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("{not json", r"^bad\.plan is not valid plan JSON: "),
        ('{"fileType": "Plan", "fileType": "Plan"}', r"duplicate key 'fileType'"),
        ('{"fileType": "Plan", "mission": {"items": [], "x": NaN}}', r"NaN is not valid JSON"),
        ("[1, 2]", r'^bad\.plan is not a plan file: fileType must be "Plan"$'),
        ('{"fileType": "Plan", "mission": []}', r"mission must be a JSON object"),
        (plan_text(items={}), r"mission\.items must be a list"),
        (plan_text(plannedHomePosition=[1, 2]), r"plannedHomePosition must be"),
        (plan_text(plannedHomePosition=[95, 2, 0]), r"plannedHomePosition is invalid"),
        (
            plan_with_item({"type": "ComplexItem", "complexItemType": "survey"}),
            r"^bad\.plan item 0 is a survey ComplexItem, which is not supported$",
        ),
        (plan_with_item({**GOOD_ITEM, "type": "Other"}), r"item 0: type must be"),
        (plan_with_item({**GOOD_ITEM, "command": "16"}), r"item 0: command must be an integer"),
        (plan_with_item({**GOOD_ITEM, "command": True}), r"item 0: command must be an integer"),
        (plan_with_item({**GOOD_ITEM, "frame": 3.0}), r"item 0: frame must be an integer"),
        (plan_with_item({**GOOD_ITEM, "autoContinue": 1}), r"item 0: autoContinue must be"),
        (plan_with_item({**GOOD_ITEM, "params": [0] * 6}), r"item 0: params must be a list of 7"),
        (plan_with_item({**GOOD_ITEM, "params": [0, 0, 0, 0, "18", 77, 0]}), r"params must be"),
        (
            plan_with_item({**GOOD_ITEM, "params": [0, 0, 0, 0, None, 77.45, 10]}),
            r"^bad\.plan item 0: latitude/longitude \(params 5 and 6\) must not be null$",
        ),
        (plan_with_item({**GOOD_ITEM, "params": [0, 0, 0, 0, 91, 77, 0]}), r"item 0: lat 91"),
        (
            plan_with_item({**GOOD_ITEM, "params": [0, 0, 0, 0, "X", 7, 0]}).replace(
                '"X"', "1e400"
            ),
            r"item 0: lat must be finite",
        ),
        (plan_with_item({**GOOD_ITEM, "frame": 11}), r"item 0: frame 11 is not supported"),
        (plan_text(items=[GOOD_ITEM, {**GOOD_ITEM, "frame": -1}]), r"item 1: frame must be"),
        (
            plan_text(
                items=[GOOD_ITEM, {**GOOD_ITEM, "frame": 1, "params": [0, 0, 0, 0, 3e5, 0, 0]}]
            ),
            r"item 1: local x 300000 m does not fit MISSION_ITEM_INT",
        ),
        (
            plan_text().replace('"polygons": []', '"polygons": [{"polygon": []}]'),
            r"geoFence polygon 0: inclusion must be true or false",
        ),
        (
            plan_text().replace('"points": []', '"points": [[1, 2]]'),
            r"rally point 0 must be \[latitude, longitude, altitude\] numbers",
        ),
    ],
)
def test_bad_plan_is_one_sentence_naming_file_and_item(text, message):
    with pytest.raises(MissionFileError, match=message) as caught:
        parse_plan(text, "bad.plan")
    assert str(caught.value).startswith("bad.plan")
    assert "\n" not in str(caught.value)


def test_deeply_nested_json_is_refused_without_a_traceback():
    with pytest.raises(MissionFileError, match=r"^deep\.plan is not a plan: .*nested too deeply"):
        parse_plan("[" * 200_000, "deep.plan")


def test_infinite_param_cannot_be_written_as_plan():
    items = (MissionItem(0, REL_ALT, mavlink2.MAV_CMD_NAV_WAYPOINT, param1=math.inf),)
    with pytest.raises(MissionFileError, match=r"^item 0 has an infinite value"):
        to_plan(MissionFile(items, None, "plan"))


# --- QGC WPL 110 -------------------------------------------------------------------------------


def test_wpl_home_line_is_home_not_item_zero():
    mf = parse_wpl(WPL_TEXT, "m.waypoints")
    assert mf.source_format == "wpl"
    assert mf.home == JEZERO_HOME
    assert [i.command for i in mf.items] == [22, 16, 21]
    assert [i.seq for i in mf.items] == [0, 1, 2]
    assert [i.current for i in mf.items] == [1, 0, 0]
    assert (mf.items[1].x, mf.items[1].y) == (184_448_000, 774_509_000)
    assert math.isnan(mf.items[1].param4)
    check_mission(mf, "m.waypoints")


def test_wpl_matches_the_equivalent_plan():
    wpl = parse_wpl(WPL_TEXT)
    plan = parse_plan(plan_text())
    assert same(replace(wpl, source_format="plan"), plan)


def test_wpl_with_only_a_header_is_an_empty_mission():
    assert parse_wpl("QGC WPL 110\n") == MissionFile((), None, "wpl")


def test_wpl_all_zero_home_line_means_no_home():
    text = "QGC WPL 110\n0 1 0 16 0 0 0 0 0 0 0 1\n"
    assert parse_wpl(text).home is None


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("QGC WPL 100\n", r"^w\.txt line 1: the header must be exactly 'QGC WPL 110'$"),
        ("", r"line 1: the header must be exactly"),
        (
            WPL_TEXT.replace("2 0 3 16 0 0 0 nan ", "2 0 3 16 0 0 nan "),
            r"^w\.txt line 5: expected 12 fields but found 11$",
        ),
        (WPL_TEXT.replace("2 0 3 16", "2 0 3 1x"), r"line 5: every field must be a number"),
        (WPL_TEXT.replace("2 0 3 16", "2 0 3.5 16"), r"line 5: field 3 must be a non-negative"),
        (WPL_TEXT.replace("2 0 3 16", "7 0 3 16"), r"line 5: INDEX is 7 but must be 2"),
        (WPL_TEXT.replace("2 0 3 16", "2 0 4 16"), r"line 5 \(item 1\): frame 4 is not supported"),
        (WPL_TEXT.replace("18.44480000 77.45090000 10.0", "nan 77.4 10"), r"line 5 \(item 1\)"),
        (
            WPL_TEXT.replace("18.44470000\t77.45080000\t0.0", "100\t77\t0"),
            r"line 2: the home position is invalid",
        ),
    ],
)
def test_bad_wpl_is_one_sentence_naming_file_and_line(text, message):
    with pytest.raises(MissionFileError, match=message) as caught:
        parse_wpl(text, "w.txt")
    assert "\n" not in str(caught.value)


# --- check_mission -----------------------------------------------------------------------------


def test_check_mission_refuses_unsupported_command_with_its_reason():
    items = json.loads(plan_text())["mission"]["items"]
    items[1]["command"] = 31  # NAV_LOITER_TO_ALT: not flown by this FCU
    mf = parse_plan(plan_text(items=items), "loiter.plan")
    with pytest.raises(
        MissionFileError,
        match=r"^loiter\.plan would be refused: item 1: command 31 is not supported$",
    ):
        check_mission(mf, "loiter.plan")


def test_check_mission_accepts_every_supported_item():
    check_mission(MissionFile(every_kind_of_item(), JEZERO_HOME, "plan"))


# --- files -------------------------------------------------------------------------------------


def test_load_dispatches_by_content(tmp_path):
    plan = tmp_path / "a.txt"  # the name does not decide the format
    plan.write_text(plan_text(), encoding="utf-8")
    wpl = tmp_path / "b.plan"
    wpl.write_bytes(b"\xef\xbb\xbf" + WPL_TEXT.replace("\n", "\r\n").encode())
    assert load_mission_file(plan).source_format == "plan"
    loaded = load_mission_file(wpl)
    assert loaded.source_format == "wpl"
    assert len(loaded.items) == 3


def test_missing_file_is_one_sentence(tmp_path):
    path = tmp_path / "nowhere.plan"
    with pytest.raises(MissionFileError) as caught:
        load_mission_file(path)
    assert str(caught.value) == f"{path} cannot be read: No such file or directory"


def test_directory_is_refused(tmp_path):
    with pytest.raises(MissionFileError, match="cannot be read"):
        load_mission_file(tmp_path)


def test_too_big_file_is_refused(tmp_path):
    path = tmp_path / "big.plan"
    path.write_bytes(b" " * (MAX_FILE_BYTES + 1))
    with pytest.raises(MissionFileError, match=rf"big\.plan is larger than {MAX_FILE_BYTES}"):
        load_mission_file(path)


def test_binary_file_is_refused(tmp_path):
    path = tmp_path / "bin.plan"
    path.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(MissionFileError, match=r"bin\.plan is not UTF-8 text"):
        load_mission_file(path)


@pytest.mark.parametrize("text", ["", "hello\n", "QGC\n", "mission: 1\n"])
def test_unknown_format_is_refused(text):
    with pytest.raises(MissionFileError, match=r"^x is neither a \.plan JSON object nor a QGC"):
        parse_mission_text(text, "x")
