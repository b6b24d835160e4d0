"""Every topic of a real flight's log opens in Foxglove, and the shipped layout fits that log.

Foxglove (and Foxglove Studio, Lichtblick) turns a JSON channel's JSON Schema into datatypes
with a small parser and drops the whole topic when the schema leaves its subset. The subset,
as :func:`foxglove_problems` checks it (written here from the parser's documented rules):

- the schema, and every object in it, has ``"type": "object"`` and a ``properties`` mapping;
- every field has exactly one ``type``, a string: ``boolean``, ``string`` (no
  ``contentEncoding``, or ``base64``), ``number``, ``integer``, ``object`` (these rules again)
  or ``array``;
- an array's ``items`` is one schema of type ``boolean``, ``string`` (no ``contentEncoding``),
  ``number``, ``integer`` or ``object`` (no array of arrays);
- ``oneOf`` only as a list of alternatives that each have a numeric ``const`` (an enum, shown
  by the alternatives' titles), and then it stands for the field's type;
- nothing else: no type list such as ``["number", "null"]``, no ``null`` type, no nullable
  array, no ``anyOf``/``allOf``/``not``/``$ref`` in place of a type.

The flight is the main job as a user runs it (``mars-sitl fly``) with a short mission, read
with the official ``mcap`` reader: the same processes, links and topics as the default flight
(the Jezero survey), in a fifth of its time. The in-process runner flying the PX4 cascade adds
the records of a controller without errors or disturbance estimate (fields left out).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jsonschema
import orjson
import pytest
from mcap.reader import make_reader
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import HOP_PLAN
from test_flight_report import simulate_with_log, write_estimated_flight
from test_sitl_fly import FlyRun, fly

from fcu.telemetry import log_records as flight_records
from fcu.telemetry.flight_log import CLOCK_SCHEMA, source_roots
from logs import foxglove_schemas as fox
from logs.flight_report import flight_figures
from logs.json_values import LEFT_OUT
from logs.mavlink_schemas import schema_for

ROOT = Path(__file__).resolve().parents[3]
LAYOUT_PATH = ROOT / "docs" / "foxglove-layout.json"

# --- the subset Foxglove reads ---------------------------------------------------------------

_FIELD_TYPES = frozenset({"boolean", "string", "number", "integer", "object", "array"})
_ITEM_TYPES = frozenset({"boolean", "string", "number", "integer", "object"})
_NOT_A_TYPE = ("anyOf", "allOf", "not", "$ref")  # keywords Foxglove does not read as a type


def _enum_problems(where: str, alternatives: Any) -> list[str]:
    if not isinstance(alternatives, list) or not alternatives:
        return [f"{where}: oneOf must be a non-empty list"]
    problems = []
    for alternative in alternatives:
        const = alternative.get("const") if isinstance(alternative, dict) else None
        if not isinstance(const, int | float) or isinstance(const, bool):
            problems.append(f"{where}: a oneOf alternative has no numeric const ({alternative})")
        elif not isinstance(alternative.get("title"), str):
            problems.append(f"{where}: the oneOf alternative {const} has no title")
    return problems


def _value_problems(where: str, field: Any, allowed: frozenset[str]) -> list[str]:
    """Problems of one field's (or array item's) schema."""
    if not isinstance(field, dict):
        return [f"{where}: not a schema"]
    problems = [f"{where}: uses {key}" for key in _NOT_A_TYPE if key in field]
    kind = field.get("type")
    if not isinstance(kind, str) or kind not in allowed:
        return [*problems, f"{where}: type {kind!r} is not one of {sorted(allowed)}"]
    encoding = field.get("contentEncoding")
    base64_field = allowed is _FIELD_TYPES and encoding == "base64"  # bytes: not as an item
    if kind == "string" and encoding is not None and not base64_field:
        problems.append(f"{where}: string with contentEncoding {encoding!r}")
    if kind == "object":
        problems += foxglove_problems(field, where)
    if kind == "array":
        problems += _value_problems(f"{where}[]", field.get("items"), _ITEM_TYPES)
    return problems


def foxglove_problems(schema: Any, where: str = "$") -> list[str]:
    """Why Foxglove cannot read the object schema ``schema``; empty when it can."""
    if not isinstance(schema, dict) or schema.get("type") != "object":
        return [f"{where}: an object schema needs type 'object'"]
    properties = schema.get("properties")
    if not isinstance(properties, dict):
        return [f"{where}: an object schema needs a properties mapping"]
    problems: list[str] = []
    for name, field in properties.items():
        path = f"{where}.{name}"
        if isinstance(field, dict) and "oneOf" in field:
            problems += _enum_problems(path, field["oneOf"])
        else:
            problems += _value_problems(path, field, _FIELD_TYPES)
    return problems


def _object(**fields: Any) -> dict[str, Any]:
    return {"type": "object", "properties": fields}


@pytest.mark.parametrize(
    ("field", "why"),
    [
        ({"type": ["number", "null"]}, "type list"),
        ({"type": "null"}, "null type"),
        ({"anyOf": [{"type": "number"}, {"type": "null"}]}, "anyOf"),
        ({"type": ["array", "null"], "items": {"type": "number"}}, "nullable array"),
        ({"type": "array", "items": {"type": ["number", "null"]}}, "nullable items"),
        ({"type": "array", "items": {"type": "array", "items": {"type": "number"}}}, "nested"),
        ({"type": "array"}, "array without items"),
        ({"type": "object"}, "object without properties"),
        ({"type": "string", "contentEncoding": "base16"}, "unknown encoding"),
        ({"oneOf": [{"title": "A", "const": "a"}]}, "string enum"),
        ({"oneOf": [{"title": "A", "const": True}]}, "boolean enum"),
        ({"description": "no type"}, "no type"),
        ({"$ref": "#/$defs/x"}, "reference"),
    ],
)
def test_the_checker_refuses_what_foxglove_refuses(field: dict[str, Any], why: str) -> None:
    assert foxglove_problems(_object(ok={"type": "number"}, bad=field)), why
    assert foxglove_problems(_object(nested=_object(bad=field))), f"{why}, one level down"


def test_the_checker_accepts_the_subset() -> None:
    schema = _object(
        flag={"type": "boolean"},
        text={"type": "string", "maxLength": 5},
        data={"type": "string", "contentEncoding": "base64"},
        x={"type": "number", "description": "m"},
        n={"type": "integer", "minimum": 0},
        level={"oneOf": [{"title": "LOW", "const": 0}, {"title": "HIGH", "const": 1}]},
        v={"type": "array", "items": {"type": "number"}, "minItems": 3},
        points={"type": "array", "items": _object(x={"type": "number"})},
        pose=_object(position=_object(x={"type": "number"})),
    )
    assert foxglove_problems(schema) == []
    assert foxglove_problems({"type": "array", "items": {"type": "number"}})  # not an object


# --- every schema the project writes, in memory ------------------------------------------------

PROJECT_SCHEMAS = {
    "foxglove.FrameTransform": fox.FRAME_TRANSFORM_SCHEMA,
    "foxglove.PoseInFrame": fox.POSE_IN_FRAME_SCHEMA,
    "foxglove.Log": fox.LOG_SCHEMA,
    "mars.fcu.Reference": flight_records.REFERENCE_SCHEMA,
    **{schema["title"]: schema for schema in flight_records.LOOP_SCHEMAS.values()},
    "mars.fcu.Observer": flight_records.OBSERVER_SCHEMA,
    "mars.fcu.EstimatorState": flight_records.ESTIMATOR_STATE_SCHEMA,
    "mars.fcu.Innovation": flight_records.INNOVATION_SCHEMA,
    "mars.sim.TruthState": flight_records.TRUTH_SCHEMA,
    "mars.sim.Gust": flight_records.GUST_SCHEMA,
    "mars.fcu.Mode": flight_records.MODE_SCHEMA,
    "mars.fcu.Event": flight_records.EVENT_SCHEMA,
    "mars.sim.Clock": CLOCK_SCHEMA,
}
ALL_MAVLINK = sorted(mavlink2.mavlink_map.values(), key=lambda cls: cls.msgname)


@pytest.mark.parametrize("name", sorted(PROJECT_SCHEMAS))
def test_every_record_schema_is_in_the_subset(name: str) -> None:
    schema = PROJECT_SCHEMAS[name]
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema["title"] == name
    assert foxglove_problems(schema) == []


@pytest.mark.parametrize("cls", ALL_MAVLINK, ids=lambda cls: cls.msgname)
def test_every_mavlink_schema_is_in_the_subset(cls: type) -> None:
    # every message of the dialect, not only those a flight sends: a decoded channel can be
    # regenerated offline from any raw frame
    assert foxglove_problems(schema_for(cls)) == []


def test_a_number_left_out_is_optional_and_says_so() -> None:
    # the NaN rule as the schemas state it (logs/json_values.py)
    attitude = schema_for(mavlink2.MAVLink_attitude_message)
    assert "roll" not in attitude["required"] and "time_boot_ms" in attitude["required"]
    assert LEFT_OUT in attitude["properties"]["roll"]["description"]
    truth = flight_records.TRUTH_SCHEMA
    assert "step" in truth["required"] and "pos_enu_m" not in truth["required"]
    assert "left out" in truth["properties"]["pos_enu_m"]["description"]


# --- the foxglove.* schemas against the Foxglove SDK's documented fields -----------------------
# Written from the SDK's schema reference (FrameTransform, PoseInFrame, Log, and the Time,
# Vector3, Quaternion, Pose and LogLevel they use): field name -> the JSON type, or for a
# nested type its title and fields. The official schemas require every field (their time
# type requires none; ours requires sec and nsec, which every message has); so do ours.

_TIME = ("time", {"sec": "integer", "nsec": "integer"})
_VECTOR3 = ("foxglove.Vector3", {"x": "number", "y": "number", "z": "number"})
_QUATERNION = ("foxglove.Quaternion", {"x": "number", "y": "number", "z": "number", "w": "number"})
DOCUMENTED = {
    "foxglove.FrameTransform": {
        "timestamp": _TIME,
        "parent_frame_id": "string",
        "child_frame_id": "string",
        "translation": _VECTOR3,
        "rotation": _QUATERNION,
    },
    "foxglove.PoseInFrame": {
        "timestamp": _TIME,
        "frame_id": "string",
        "pose": ("foxglove.Pose", {"position": _VECTOR3, "orientation": _QUATERNION}),
    },
    "foxglove.Log": {
        "timestamp": _TIME,
        "level": "foxglove.LogLevel",
        "message": "string",
        "name": "string",
        "file": "string",
        "line": "integer",
    },
}
LOG_LEVELS = {"UNKNOWN": 0, "DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "FATAL": 5}


def _documented_problems(schema: dict[str, Any], fields: dict[str, Any], where: str) -> list[str]:
    problems = []
    properties = schema.get("properties", {})
    if set(properties) != set(fields):
        problems.append(f"{where}: fields {sorted(properties)}, documented {sorted(fields)}")
    if set(schema.get("required", ())) != set(fields):
        problems.append(f"{where}: required {schema.get('required')}, documented all")
    for name, expected in fields.items():
        field = properties.get(name, {})
        if isinstance(expected, tuple):
            title, nested = expected
            if field.get("title") != title or field.get("type") != "object":
                problems.append(f"{where}.{name}: {field.get('title')!r}, documented {title!r}")
            problems += _documented_problems(field, nested, f"{where}.{name}")
        elif expected == "foxglove.LogLevel":
            names = {a.get("title"): a.get("const") for a in field.get("oneOf", [])}
            if field.get("title") != expected or names != LOG_LEVELS:
                problems.append(f"{where}.{name}: {field.get('title')!r} {names}")
        elif field.get("type") != expected:
            problems.append(f"{where}.{name}: {field.get('type')!r}, documented {expected!r}")
    return problems


@pytest.mark.parametrize("name", sorted(DOCUMENTED))
def test_foxglove_schemas_have_the_documented_fields_and_titles(name: str) -> None:
    schema = PROJECT_SCHEMAS[name]
    assert schema["title"] == name
    assert _documented_problems(schema, DOCUMENTED[name], name) == []


def test_log_files_are_named_relative_to_their_package() -> None:
    site = "/opt/venv/lib/python3.11/site-packages"
    roots = (site, "/home/u/mars-sitl", "/usr/lib/python3.11")
    assert fox.source_file("/home/u/mars-sitl/fcu/app.py", roots) == "fcu/app.py"
    assert fox.source_file(f"{site}/pymavlink/mavutil.py", roots) == "pymavlink/mavutil.py"
    assert fox.source_file("/usr/lib/python3.11/asyncio/events.py", roots) == "asyncio/events.py"
    # the deepest root wins: a package inside another root's folder
    nested = ("/home/u", "/home/u/mars-sitl")
    assert fox.source_file("/home/u/mars-sitl/logs/cli.py", nested) == "logs/cli.py"
    # outside every root: the name alone, never the machine's path
    assert fox.source_file("/tmp/scratch/tool.py", roots) == "tool.py"
    assert fox.source_file("gcs/fly.py", roots) == "gcs/fly.py"
    # and this project's own modules, with the roots the FCU uses
    assert fox.source_file(str(ROOT / "fcu" / "app.py"), source_roots()) == "fcu/app.py"


# --- a real flight ----------------------------------------------------------------------------


@dataclass(frozen=True)
class LoggedFlight:
    """A log read with the official reader: per topic its schema and messages."""

    path: Path
    schemas: dict[str, tuple[str, str, bytes]]  # topic -> (name, encoding, data)
    encodings: dict[str, str]  # topic -> message encoding
    messages: dict[str, list[bytes]]  # topic -> payloads in log-time order

    def records(self, topic: str) -> list[dict[str, Any]]:
        return [orjson.loads(data) for data in self.messages[topic]]


def read_log(path: Path) -> LoggedFlight:
    schemas: dict[str, tuple[str, str, bytes]] = {}
    encodings: dict[str, str] = {}
    messages: dict[str, list[bytes]] = {}
    with path.open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None, f"{path} has no summary: the run did not finish its log"
        for channel in summary.channels.values():
            schema = summary.schemas.get(channel.schema_id)
            assert schema is not None, f"{channel.topic} has no schema"
            schemas[channel.topic] = (schema.name, schema.encoding, schema.data)
            encodings[channel.topic] = channel.message_encoding
            messages[channel.topic] = []
        for _, channel, message in reader.iter_messages():
            messages[channel.topic].append(message.data)
    return LoggedFlight(path, schemas, encodings, messages)


@pytest.fixture(scope="module")
def fly_run(tmp_path_factory: pytest.TempPathFactory) -> FlyRun:
    tmp = tmp_path_factory.mktemp("foxglove")
    plan = tmp / "hop.plan"
    plan.write_text(json.dumps(HOP_PLAN))
    run = fly(tmp, "feso", str(plan))  # waits at most test_sitl_fly.FLY_TIMEOUT_S
    assert run.returncode == 0, run.stderr[-2000:]
    return run


@pytest.fixture(scope="module")
def flight(fly_run: FlyRun) -> LoggedFlight:
    (path,) = fly_run.log_dir.glob("*.mcap")
    return read_log(path)


@pytest.fixture(scope="module")
def pid_flight(tmp_path_factory: pytest.TempPathFactory) -> LoggedFlight:
    path = tmp_path_factory.mktemp("foxglove_pid") / "pid.mcap"
    simulate_with_log("pid", "S3_severe", path)  # 10 s of figure-eight in-process
    return read_log(path)


# The topics of the default flight's log (mars-sitl fly, checked on its log): the short mission
# must bring every one of them, or the checks below would pass on a log that lacks some.
DEFAULT_FLIGHT_TOPICS = {
    *(f"/fcu/ctrl/{loop}" for loop in ("ref", "xy", "z", "yaw")),
    *(f"/fcu/feso/{axis}" for axis in ("x", "y", "z", "yaw")),
    "/fcu/mode",
    "/fcu/events",
    "/sim/truth/state",
    "/sim/env/gust",
    "/sim/clock",
    "/tf",
    "/viz/pose_truth",
    "/viz/pose_est",
    "/log",
    *(
        f"/mavlink/1/1/{name}"
        for name in (
            "ACTUATOR_OUTPUT_STATUS",
            "ATTITUDE",
            "ATTITUDE_QUATERNION",
            "EXTENDED_SYS_STATE",
            "GLOBAL_POSITION_INT",
            "HEARTBEAT",
            "HOME_POSITION",
            "LOCAL_POSITION_NED",
            "MISSION_CURRENT",
            "MISSION_ITEM_REACHED",
            "POSITION_TARGET_LOCAL_NED",
            "SERVO_OUTPUT_RAW",
            "STATUSTEXT",
            "SYSTEM_TIME",
            "SYS_STATUS",
        )
    ),
    "/mavlink/1/25/FILE_TRANSFER_PROTOCOL",
    "/mavlink/1/25/HEARTBEAT",
    "/mavlink/1/25/STATUSTEXT",
    *(
        f"/mavlink/255/190/{name}"
        for name in (
            "COMMAND_LONG",
            "FILE_TRANSFER_PROTOCOL",
            "HEARTBEAT",
            "MISSION_COUNT",
            "MISSION_ITEM_INT",
        )
    ),
    *(
        f"/mavlink/raw/{link}"
        for link in ("api_to_fcu", "fcu_to_api", "fcu_to_gcs", "fcu_to_sim", "sim_to_fcu")
    ),
}


def _channel_problems(log: LoggedFlight) -> dict[str, list[str]]:
    problems = {}
    for topic, (name, schema_encoding, data) in log.schemas.items():
        encoding = log.encodings[topic]
        if encoding == "json":
            found = [] if schema_encoding == "jsonschema" else [f"schema is {schema_encoding}"]
            found += foxglove_problems(orjson.loads(data))
        elif encoding == "protobuf":  # the raw frames: a FileDescriptorSet Foxglove decodes
            found = [] if schema_encoding == "protobuf" and data else ["no protobuf schema"]
        else:
            found = [f"message encoding {encoding} is not one Foxglove decodes"]
        if found:
            problems[f"{topic} ({name})"] = found
    return problems


def test_every_channel_of_a_real_flight_opens_in_foxglove(flight: LoggedFlight) -> None:
    missing = DEFAULT_FLIGHT_TOPICS - set(flight.schemas)
    assert not missing, f"the flight's log lacks {sorted(missing)}"
    assert _channel_problems(flight) == {}


def test_every_channel_of_a_pid_flight_opens_in_foxglove(pid_flight: LoggedFlight) -> None:
    assert {"/fcu/ctrl/xy", "/fcu/ctrl/z", "/sim/truth/state", "/tf"} <= set(pid_flight.schemas)
    assert _channel_problems(pid_flight) == {}


# Messages validated per topic: all of a topic with up to SAMPLE of them, else SAMPLE spread
# evenly over the flight plus the last one. The 400 Hz records are built by the same code at
# every step, so what varies is the flight phase (pad, climb, legs, landing) and the values:
# 400 messages of a 20 s hop are one every ~50 ms, every phase many times over. Every low-rate
# topic (modes, events, MAVLink commands, /log) is checked whole.
SAMPLE = 400


def _sample(payloads: list[bytes]) -> list[bytes]:
    if len(payloads) <= SAMPLE:
        return payloads
    stride = len(payloads) / SAMPLE
    return [payloads[int(k * stride)] for k in range(SAMPLE)] + [payloads[-1]]


def _invalid(log: LoggedFlight) -> tuple[dict[str, str], int]:
    failures, checked = {}, 0
    for topic, (_, _, data) in log.schemas.items():
        if log.encodings[topic] != "json":
            continue
        validator = jsonschema.Draft202012Validator(orjson.loads(data))
        for payload in _sample(log.messages[topic]):
            error = next(validator.iter_errors(orjson.loads(payload)), None)
            checked += 1
            if error is not None:
                failures.setdefault(topic, f"{list(error.path)}: {error.message}")
    return failures, checked


def test_a_sample_of_every_topic_validates_against_its_own_schema(flight: LoggedFlight) -> None:
    failures, checked = _invalid(flight)
    assert failures == {}
    # ~40 JSON topics, a dozen of them at 400 Hz: well over 4000 messages checked
    assert checked > 4000, checked


def test_pid_records_validate_with_their_fields_left_out(pid_flight: LoggedFlight) -> None:
    failures, _ = _invalid(pid_flight)
    assert failures == {}
    xy = pid_flight.records("/fcu/ctrl/xy")
    z = pid_flight.records("/fcu/ctrl/z")
    # the cascade has no errors, virtual controls or disturbance estimate: left out, not null
    assert xy and not any(key in r for r in xy for key in ("error_x", "disturbance_mps2"))
    assert not any(key in r for r in z for key in ("error", "thrust_mps2", "disturbance_mps2"))
    # and the report reads the left-out estimate as "none" (no disturbance figure)
    assert flight_figures(pid_flight.path).tracking.disturbance_estimate_rel_rmse is None


def test_the_estimator_topics_open_in_foxglove_and_validate(tmp_path: Path) -> None:
    """A log with the estimator's state and innovations, written through FlightLog (the
    flight's FCU does not log them yet): their channels are in the subset and every message
    validates against its channel's own schema."""
    estimated = read_log(write_estimated_flight(tmp_path / "est.mcap").path)
    assert {"/fcu/est/state", "/fcu/est/innovations", "/viz/pose_est"} <= set(estimated.schemas)
    assert estimated.schemas["/fcu/est/state"][0] == "mars.fcu.EstimatorState"
    assert _channel_problems(estimated) == {}
    failures, _ = _invalid(estimated)
    assert failures == {}


def _has_null(value: Any) -> bool:
    if isinstance(value, dict):
        return any(map(_has_null, value.values()))
    if isinstance(value, list):
        return any(map(_has_null, value))
    return value is None


def test_a_nan_is_left_out_never_written_as_null(flight: LoggedFlight, fly_run: FlyRun) -> None:
    # every message of every JSON topic: no null anywhere
    with_null = [
        topic
        for topic, payloads in flight.messages.items()
        if flight.encodings[topic] == "json"
        and any(_has_null(orjson.loads(p)) for p in payloads if b"null" in p)
    ]
    assert with_null == []
    # the NaNs MAVLink really carries here are left out: the plan's unset yaw (param4 of each
    # mission item) and the unset parameters 3..7 of the ground station's MAV_CMD_MISSION_START
    items = flight.records("/mavlink/255/190/MISSION_ITEM_INT")
    assert len(items) == len(HOP_PLAN["mission"]["items"])
    assert all("param4" not in item and item["param1"] == 0.0 for item in items)
    (command,) = flight.records("/mavlink/255/190/COMMAND_LONG")
    assert command["command"] == mavlink2.MAV_CMD_MISSION_START
    assert "param7" not in command and command["param1"] == 0.0
    # and the fly report, computed from this log, has its figures: the hop tracks to a few
    # centimetres under S2 (0.06 m RMSE measured); 0.2 m is a bound only a broken join exceeds
    report = fly_run.report
    assert report["rmse_m"] < 0.2, report
    assert isinstance(report["disturbance_estimate_rel_rmse"], float), report


def test_log_messages_name_the_file_relative_to_the_package(flight: LoggedFlight) -> None:
    entries = flight.records("/log")
    files = {entry["file"] for entry in entries}
    assert not any(f.startswith("/") for f in files), files
    # the FCU's "flight log ... opened" record comes from Python logging in fcu/app.py
    assert "fcu/app.py" in files and (ROOT / "fcu" / "app.py").is_file()


# --- the shipped layout -----------------------------------------------------------------------

_SEGMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


def _resolve(record: Any, field_path: str) -> Any:
    """The value at ``a.b[0]`` in ``record`` (a Foxglove message path after its topic)."""
    value = record
    for segment in field_path.split("."):
        match = _SEGMENT.match(segment)
        assert match, f"cannot read the message path segment {segment!r}"
        if not isinstance(value, dict) or match[1] not in value:
            return None
        value = value[match[1]]
        for index in re.findall(r"\[(\d+)\]", match[2]):
            if not isinstance(value, list) or int(index) >= len(value):
                return None
            value = value[int(index)]
    return value


def _panels(node: Any) -> Iterator[str]:
    if isinstance(node, str):
        yield node
    else:
        yield from _panels(node["first"])
        yield from _panels(node["second"])


@pytest.fixture(scope="module")
def layout() -> dict[str, Any]:
    return json.loads(LAYOUT_PATH.read_text())


def test_the_layout_is_a_foxglove_layout(layout: dict[str, Any]) -> None:
    assert {"configById", "globalVariables", "userNodes", "layout"} <= set(layout)
    shown = list(_panels(layout["layout"]))
    assert sorted(shown) == sorted(layout["configById"])  # every panel placed, none twice
    kinds = sorted(panel_id.split("!")[0] for panel_id in shown)
    assert kinds == ["3D", "Plot", "Plot", "Plot", "RosOut"]


def test_the_layout_names_only_topics_frames_and_fields_the_log_has(
    layout: dict[str, Any], flight: LoggedFlight
) -> None:
    configs = layout["configById"]
    (scene,) = (c for panel_id, c in configs.items() if panel_id.startswith("3D!"))
    # the 3D view: /tf and both poses, with the frames the transforms really name
    assert {"/tf", "/viz/pose_truth", "/viz/pose_est"} <= set(scene["topics"])
    assert set(scene["topics"]) <= set(flight.schemas)
    transforms = flight.records("/tf")
    frames = {t["parent_frame_id"] for t in transforms} | {t["child_frame_id"] for t in transforms}
    named = {scene["followTf"], *(key.removeprefix("frame:") for key in scene["transforms"])}
    named |= {layer["frameId"] for layer in scene["layers"].values()}
    assert named <= frames, (named, frames)
    # the log panel reads the foxglove.Log topic
    (log_panel,) = (c for panel_id, c in configs.items() if panel_id.startswith("RosOut!"))
    assert flight.schemas[log_panel["topicToRender"]][0] == fox.SCHEMA_LOG
    # every plotted message path resolves to a finite number in every sampled message of its
    # topic (the plotted fields are all present at every step of a FESO flight)
    paths = [p["value"] for c in configs.values() for p in c.get("paths", [])]
    assert len(paths) >= 10
    for message_path in paths:
        topic, _, field_path = message_path.partition(".")
        assert topic in flight.schemas, f"{message_path}: the log has no topic {topic}"
        records = [orjson.loads(p) for p in _sample(flight.messages[topic])]
        values = [_resolve(record, field_path) for record in records]
        bad = [v for v in values if not isinstance(v, float | int) or not math.isfinite(v)]
        assert records and not bad, f"{message_path}: {len(bad)} of {len(values)} not numbers"


def test_the_layout_shows_tracking_disturbance_and_rotor_commands(layout: dict[str, Any]) -> None:
    paths = {p["value"] for c in layout["configById"].values() for p in c.get("paths", [])}
    assert {"/fcu/ctrl/xy.error_x[0]", "/fcu/ctrl/xy.error_y[0]", "/fcu/ctrl/z.error[0]"} <= paths
    for axis, index in (("x", 0), ("y", 1), ("z", 2)):
        assert f"/fcu/feso/{axis}.disturbance_mps2" in paths
        assert f"/sim/truth/state.disturbance_acc_enu_mps2[{index}]" in paths
    assert {f"/sim/truth/state.rotor_commands[{i}]" for i in range(4)} <= paths
