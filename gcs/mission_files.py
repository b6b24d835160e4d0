"""Mission files: QGroundControl ``.plan`` JSON and ``QGC WPL 110`` text (mavlink-protocol.md §5).

Parsers take text and return a :class:`MissionFile` of :class:`fcu.mission.items.MissionItem` (the
``MISSION_ITEM_INT`` mirror, §2.6); writers do the reverse. Only :func:`load_mission_file`
touches the file system. Every problem with the input is a :class:`MissionFileError` whose
message is one sentence naming the file, the line or item and the problem.

Coordinates follow ``fcu.mission.items``: in the global frames 0, 3, 5 and 6 the files carry degrees
and the items degE7 integers; in LOCAL_NED the files carry metres and the items metres x 1e4;
in frame MISSION x and y are 0 (the item has no position).

Round trips ``parse_x(to_x(mf)) == mf`` are exact for x and y: a degE7 integer ``n`` has at
most 7 decimals, so ``n / 1e7`` printed with 8 decimals (WPL) or as the shortest repr (JSON)
reads back within ~1e-15 relative of ``n / 1e7``, far inside the 0.5e-7 deg that
``round(deg * 1e7)`` tolerates, and the same integer comes back (likewise metres x 1e4).
Params and altitudes are written as the shortest repr of the float, which reads back exactly.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pymavlink.dialects.v20 import common as mavlink2

from fcu.mission.items import GLOBAL_FRAMES, MissionItem, validate_mission
from gcs.plan_fence import fence_items, plan_sections, rally_items
from gcs.text_files import read_small_text
from sim_bridge.common.geodesy import DEGE7_PER_DEG, GeoPoint, to_degE7
from sim_bridge.common.strict_json import DuplicateKeyError, unique_keys

MAX_FILE_BYTES = 1_000_000  # a 500-item mission is ~60 kB as .plan; larger is not a mission
WPL_HEADER = "QGC WPL 110"
WPL_FIELDS = 12
LOCAL_PER_M = 10_000  # MISSION_ITEM_INT x/y units per metre in local frames (§2.6)
INT32_MAX = 2**31 - 1

_MISSION = mavlink2.MAV_FRAME_MISSION
_LOCAL_NED = mavlink2.MAV_FRAME_LOCAL_NED
_DO_JUMP = mavlink2.MAV_CMD_DO_JUMP

SourceFormat = Literal["plan", "wpl"]


class MissionFileError(ValueError):
    """A mission file that cannot be read, parsed or flown; the message is one sentence."""


@dataclass(frozen=True, slots=True)
class MissionFile:
    """The mission items of a file (seq from 0, first item current) and its planned home;
    a ``.plan``'s geofence and rally points as FENCE and RALLY items (gcs.plan_fence)."""

    items: tuple[MissionItem, ...]
    home: GeoPoint | None
    source_format: SourceFormat
    fence: tuple[MissionItem, ...] = ()
    rally: tuple[MissionItem, ...] = ()


# --- shared conversion -------------------------------------------------------------------------


def _item_xy(frame: int, lat_or_x: float, lon_or_y: float) -> tuple[int, int]:
    """File params 5/6 to ``MISSION_ITEM_INT`` x/y; ValueError with the problem otherwise."""
    if frame == _MISSION:
        return 0, 0
    if frame in GLOBAL_FRAMES:
        return to_degE7(lat_or_x, kind="lat"), to_degE7(lon_or_y, kind="lon")
    if frame == _LOCAL_NED:
        return _local_units(lat_or_x, "x"), _local_units(lon_or_y, "y")
    raise ValueError(f"frame {frame} is not supported")


def _local_units(metres: float, axis: str) -> int:
    if not math.isfinite(metres):
        raise ValueError(f"local {axis} must be finite, got {metres!r}")
    units = round(metres * LOCAL_PER_M)
    if abs(units) > INT32_MAX:
        raise ValueError(f"local {axis} {metres:g} m does not fit MISSION_ITEM_INT")
    return units


def _file_xy(item: MissionItem) -> tuple[float, float]:
    """``MISSION_ITEM_INT`` x/y back to the file's degrees or metres."""
    if item.frame in GLOBAL_FRAMES:
        return item.x / DEGE7_PER_DEG, item.y / DEGE7_PER_DEG
    if item.frame == _LOCAL_NED:
        return item.x / LOCAL_PER_M, item.y / LOCAL_PER_M
    return 0.0, 0.0


def _home_point(lat: float, lon: float, alt: float) -> GeoPoint:
    return GeoPoint(lat_deg=float(lat), lon_deg=float(lon), alt_m=float(alt))


# --- QGroundControl .plan ----------------------------------------------------------------------


def _reject_constant(token: str) -> float:
    raise ValueError(f"{token} is not valid JSON")


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def parse_plan(text: str, name: str = "<plan>") -> MissionFile:
    """Parse QGroundControl ``.plan`` JSON (§5.2) into mission items and the planned home.

    Only ``SimpleItem`` entries are accepted. ``null`` params become NaN, except latitude and
    longitude (x/y), which a positioned frame needs. DO_JUMP targets are ``doJumpId`` numbers
    in the file (as QGC writes them) and become mission seq numbers.
    """
    try:
        doc = json.loads(
            text.lstrip("\ufeff"),
            object_pairs_hook=unique_keys,
            parse_constant=_reject_constant,
        )
    except DuplicateKeyError as exc:
        raise MissionFileError(
            f"{name} is not valid plan JSON: duplicate key {exc.key!r}"
        ) from None
    except ValueError as exc:  # json.JSONDecodeError is a ValueError
        raise MissionFileError(f"{name} is not valid plan JSON: {exc}") from None
    except RecursionError:
        raise MissionFileError(f"{name} is not a plan: its JSON is nested too deeply") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise MissionFileError(f'{name} is not a plan file: fileType must be "Plan"')
    try:
        fence, rally = fence_items(doc), rally_items(doc)
    except ValueError as exc:
        raise MissionFileError(f"{name}: {exc}") from None
    mission = doc.get("mission")
    if not isinstance(mission, dict):
        raise MissionFileError(f"{name}: mission must be a JSON object")
    home = _plan_home(mission.get("plannedHomePosition"), name)
    raw_items = mission.get("items")
    if not isinstance(raw_items, list):
        raise MissionFileError(f"{name}: mission.items must be a list")
    fields = [_plan_item_fields(index, raw, name) for index, raw in enumerate(raw_items)]
    jump_ids = {f.pop("doJumpId"): index for index, f in enumerate(fields) if "doJumpId" in f}
    items = []
    for index, f in enumerate(fields):
        if f["command"] == _DO_JUMP and not math.isnan(f["param1"]):
            target = jump_ids.get(f["param1"])
            if target is None:
                raise MissionFileError(
                    f"{name} item {index}: DO_JUMP target {f['param1']:g} is no item's doJumpId"
                )
            f["param1"] = float(target)
        items.append(MissionItem(seq=index, current=int(index == 0), **f))
    return MissionFile(
        items=tuple(items), home=home, source_format="plan", fence=fence, rally=rally
    )


def _plan_home(value: object, name: str) -> GeoPoint | None:
    if value is None:
        return None
    if not (isinstance(value, list) and len(value) == 3 and all(map(_is_number, value))):
        raise MissionFileError(
            f"{name}: plannedHomePosition must be [latitude, longitude, altitude] numbers"
        )
    try:
        return _home_point(*value)
    except ValueError as exc:
        raise MissionFileError(f"{name}: plannedHomePosition is invalid: {exc}") from None


def _plan_item_fields(index: int, raw: object, name: str) -> dict[str, Any]:
    where = f"{name} item {index}"
    if not isinstance(raw, dict):
        raise MissionFileError(f"{where} must be a JSON object")
    kind = raw.get("type")
    if kind == "ComplexItem":
        complex_type = raw.get("complexItemType", "complex")
        raise MissionFileError(f"{where} is a {complex_type} ComplexItem, which is not supported")
    if kind != "SimpleItem":
        raise MissionFileError(f'{where}: type must be "SimpleItem", got {kind!r}')
    command, frame = raw.get("command"), raw.get("frame")
    if not (_is_int(command) and 0 <= command <= 0xFFFF):
        raise MissionFileError(f"{where}: command must be an integer MAV_CMD, got {command!r}")
    if not (_is_int(frame) and 0 <= frame <= 0xFF):
        raise MissionFileError(f"{where}: frame must be an integer MAV_FRAME, got {frame!r}")
    auto_continue = raw.get("autoContinue", True)
    if not isinstance(auto_continue, bool):
        raise MissionFileError(f"{where}: autoContinue must be true or false")
    params = raw.get("params")
    if not (
        isinstance(params, list)
        and len(params) == 7
        and all(p is None or _is_number(p) for p in params)
    ):
        raise MissionFileError(f"{where}: params must be a list of 7 numbers or nulls")
    p = [math.nan if v is None else float(v) for v in params]
    if frame != _MISSION and (math.isnan(p[4]) or math.isnan(p[5])):
        raise MissionFileError(f"{where}: latitude/longitude (params 5 and 6) must not be null")
    try:
        x, y = _item_xy(frame, p[4], p[5])
    except ValueError as exc:
        raise MissionFileError(f"{where}: {exc}") from None
    fields: dict[str, Any] = dict(
        frame=frame,
        command=command,
        autocontinue=int(auto_continue),
        param1=p[0],
        param2=p[1],
        param3=p[2],
        param4=p[3],
        x=x,
        y=y,
        z=p[6],
    )
    if "doJumpId" in raw:
        jump_id = raw["doJumpId"]
        if not _is_int(jump_id):
            raise MissionFileError(f"{where}: doJumpId must be an integer, got {jump_id!r}")
        fields["doJumpId"] = float(jump_id)
    return fields


def to_plan(mf: MissionFile) -> str:
    """The mission as QGroundControl ``.plan`` JSON (NaN params as ``null``, doJumpId seq+1).

    Items are numbered by position. Raises MissionFileError for an infinite param, which
    JSON cannot carry (such an item would be refused by ``check_mission`` anyway).
    """
    items = []
    for seq, item in enumerate(mf.items):
        lat_or_x, lon_or_y = _file_xy(item)
        param1 = item.param1
        if item.command == _DO_JUMP and math.isfinite(param1):
            param1 += 1.0  # QGC's DO_JUMP target is the doJumpId, which is seq + 1 here
        values = (param1, item.param2, item.param3, item.param4, lat_or_x, lon_or_y, item.z)
        if any(math.isinf(v) for v in values):
            raise MissionFileError(f"item {seq} has an infinite value, which JSON cannot hold")
        items.append(
            {
                "type": "SimpleItem",
                "command": item.command,
                "frame": item.frame,
                "params": [None if math.isnan(v) else v for v in values],
                "autoContinue": bool(item.autocontinue),
                "doJumpId": seq + 1,
            }
        )
    mission: dict[str, Any] = {
        "version": 2,
        "firmwareType": mavlink2.MAV_AUTOPILOT_GENERIC,
        "vehicleType": mavlink2.MAV_TYPE_COAXIAL,
        "items": items,
    }
    if mf.home is not None:
        mission["plannedHomePosition"] = [mf.home.lat_deg, mf.home.lon_deg, mf.home.alt_m]
    doc = {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "mars-sitl",
        "mission": mission,
    }
    doc["geoFence"], doc["rallyPoints"] = plan_sections(mf.fence, mf.rally)
    return json.dumps(doc, indent=4, allow_nan=False) + "\n"


# --- QGC WPL 110 -------------------------------------------------------------------------------


def parse_wpl(text: str, name: str = "<wpl>") -> MissionFile:
    """Parse ``QGC WPL 110`` text (§5.1): line INDEX 0 is the home, the rest the mission.

    Fields may be separated by tabs or spaces; blank lines and ``#`` lines are skipped. INDEX
    must count up from 0; mission items are renumbered from seq 0 (WPL INDEX 1 is item 0), and
    the first one is current. A home line of exactly 0, 0, 0 means no planned home.
    """
    lines = text.lstrip("\ufeff").splitlines()
    if not lines or lines[0].strip() != WPL_HEADER:
        raise MissionFileError(f"{name} line 1: the header must be exactly {WPL_HEADER!r}")
    rows: list[tuple[int, list[float]]] = []
    for number, line in enumerate(lines[1:], start=2):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        rows.append((number, _wpl_values(stripped, number, len(rows), name)))
    if not rows:
        return MissionFile(items=(), home=None, source_format="wpl")
    home = _wpl_home(rows[0], name)
    items = tuple(
        _wpl_item(seq, number, values, name) for seq, (number, values) in enumerate(rows[1:])
    )
    return MissionFile(items=items, home=home, source_format="wpl")


def _wpl_values(line: str, number: int, expected_index: int, name: str) -> list[float]:
    fields = line.split()
    if len(fields) != WPL_FIELDS:
        raise MissionFileError(
            f"{name} line {number}: expected {WPL_FIELDS} fields but found {len(fields)}"
        )
    try:
        values = [float(field) for field in fields]
    except ValueError:
        raise MissionFileError(f"{name} line {number}: every field must be a number") from None
    for column in (0, 1, 2, 3, 11):  # INDEX, CURRENT_WP, FRAME, COMMAND, AUTOCONTINUE
        if not (values[column].is_integer() and values[column] >= 0):
            raise MissionFileError(
                f"{name} line {number}: field {column + 1} must be a non-negative integer, "
                f"got {fields[column]}"
            )
    if int(values[0]) != expected_index:
        raise MissionFileError(
            f"{name} line {number}: INDEX is {int(values[0])} but must be {expected_index}"
        )
    return values


def _wpl_home(row: tuple[int, list[float]], name: str) -> GeoPoint | None:
    number, values = row
    lat, lon, alt = values[8:11]
    if lat == lon == alt == 0.0:
        return None
    try:
        return _home_point(lat, lon, alt)
    except ValueError as exc:
        raise MissionFileError(
            f"{name} line {number}: the home position is invalid: {exc}"
        ) from None


def _wpl_item(seq: int, number: int, values: list[float], name: str) -> MissionItem:
    frame, command = int(values[2]), int(values[3])
    try:
        x, y = _item_xy(frame, values[8], values[9])
    except ValueError as exc:
        raise MissionFileError(f"{name} line {number} (item {seq}): {exc}") from None
    return MissionItem(
        seq=seq,
        frame=frame,
        command=command,
        current=int(seq == 0),
        autocontinue=int(values[11] != 0),
        param1=values[4],
        param2=values[5],
        param3=values[6],
        param4=values[7],
        x=x,
        y=y,
        z=values[10],
    )


def to_wpl(mf: MissionFile) -> str:
    """The mission as ``QGC WPL 110`` text, tab-separated, home as line INDEX 0.

    Degrees are written with 8 decimals (exact for degE7, §module docstring); params and
    altitudes as the shortest float repr. Without a planned home, line 0 is all zeros.
    """
    home = mf.home
    home_values = (home.lat_deg, home.lon_deg, home.alt_m) if home else (0.0, 0.0, 0.0)
    lines = [
        WPL_HEADER,
        _wpl_line(0, 1, mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_CMD_NAV_WAYPOINT,
                  (0.0, 0.0, 0.0, 0.0), *home_values, 1),
    ]  # fmt: skip
    for seq, item in enumerate(mf.items):
        lat_or_x, lon_or_y = _file_xy(item)
        lines.append(
            _wpl_line(seq + 1, 0, item.frame, item.command, item.params(),
                      lat_or_x, lon_or_y, item.z, item.autocontinue)
        )  # fmt: skip
    return "\n".join(lines) + "\n"


def _wpl_line(
    index: int,
    current: int,
    frame: int,
    command: int,
    params: Sequence[float],
    x: float,
    y: float,
    z: float,
    autocontinue: int,
) -> str:
    fields = [str(index), str(current), str(frame), str(command)]
    fields += [repr(float(p)) for p in params]
    fields += [f"{x:.8f}", f"{y:.8f}", repr(float(z)), str(int(autocontinue))]
    return "\t".join(fields)


# --- edges -------------------------------------------------------------------------------------


def load_mission_file(path: str | Path) -> MissionFile:
    """Read a ``.plan`` or ``QGC WPL`` file, telling the format from the content."""
    text = read_small_text(path, max_bytes=MAX_FILE_BYTES, error=MissionFileError)
    return parse_mission_text(text, str(path))


def parse_mission_text(text: str, name: str = "<mission>") -> MissionFile:
    """Parse ``.plan`` JSON (text starting with ``{``) or ``QGC WPL`` text by its content."""
    start = text.lstrip("\ufeff \t\r\n")
    if start.startswith("{"):
        return parse_plan(text, name)
    if start.startswith("QGC WPL"):
        return parse_wpl(text, name)
    raise MissionFileError(f"{name} is neither a .plan JSON object nor a QGC WPL file")


def check_mission(mf: MissionFile, name: str = "<mission>") -> None:
    """Refuse a mission the FCU would refuse (``fcu.mission.items.validate_mission``) before upload.

    Item numbers in the message are mission seq numbers (for WPL: the line INDEX minus 1).
    """
    result = validate_mission(mf.items)
    if not result.accepted:
        raise MissionFileError(f"{name} would be refused: {result.reason}")
