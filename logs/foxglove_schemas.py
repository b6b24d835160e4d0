"""The Foxglove schemas the log uses, as JSON Schemas, and builders for their messages.

Foxglove recognises a schema only by its exact name (``foxglove.FrameTransform``,
``foxglove.PoseInFrame``, ``foxglove.Log``), for JSON channels as for protobuf ones. The schemas
below are written from the documented fields of those types (Foxglove SDK schema reference),
limited to the fields this project fills. Time fields are ``{"sec": int, "nsec": int}`` on the
log_time base (the 3D panel looks transforms up by the in-message timestamp, mcap.md §2.1).

Every field is required, as in Foxglove's own schemas, so the writer publishes a transform or
pose only when all of its numbers are finite (a non-finite number has no JSON form and is left
out, :mod:`logs.json_values`). A log message names its source file relative to the folder that
holds its package (``fcu/app.py``), never as an absolute path of the machine that ran.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import PurePath
from typing import Any

__all__ = [
    "FRAME_BASE_FRD",
    "FRAME_BASE_FRD_EST",
    "FRAME_MAP_ENU",
    "FRAME_MAP_NED",
    "FRAME_TRANSFORM_SCHEMA",
    "LOG_LEVEL_DEBUG",
    "LOG_LEVEL_ERROR",
    "LOG_LEVEL_FATAL",
    "LOG_LEVEL_FROM_MAV_SEVERITY",
    "LOG_LEVEL_INFO",
    "LOG_LEVEL_UNKNOWN",
    "LOG_LEVEL_WARNING",
    "LOG_SCHEMA",
    "MAP_ENU_TO_MAP_NED_ROTATION_XYZW",
    "POSE_IN_FRAME_SCHEMA",
    "SCHEMA_FRAME_TRANSFORM",
    "SCHEMA_LOG",
    "SCHEMA_POSE_IN_FRAME",
    "finite_pose",
    "foxglove_time",
    "frame_transform",
    "log_entry",
    "log_level_from_mav_severity",
    "log_level_from_python",
    "pose_in_frame",
    "source_file",
    "static_map_enu_to_map_ned",
]

SCHEMA_FRAME_TRANSFORM = "foxglove.FrameTransform"
SCHEMA_POSE_IN_FRAME = "foxglove.PoseInFrame"
SCHEMA_LOG = "foxglove.Log"

# Frame names of the 3D scene: the world in ENU (Foxglove's z-up view) and in NED (the wire),
# the true body and the body the FCU estimates, both FRD.
FRAME_MAP_ENU = "map_enu"
FRAME_MAP_NED = "map_ned"
FRAME_BASE_FRD = "base_frd"
FRAME_BASE_FRD_EST = "base_frd_est"

_NS_PER_S = 1_000_000_000

# --- schemas -------------------------------------------------------------------------------

_TIME = {
    "title": "time",
    "type": "object",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
    },
    "required": ["sec", "nsec"],
}
_VECTOR3 = {
    "title": "foxglove.Vector3",
    "type": "object",
    "properties": {axis: {"type": "number"} for axis in ("x", "y", "z")},
    "required": ["x", "y", "z"],
}
_QUATERNION = {
    "title": "foxglove.Quaternion",
    "type": "object",
    "properties": {axis: {"type": "number"} for axis in ("x", "y", "z", "w")},
    "required": ["x", "y", "z", "w"],
}

FRAME_TRANSFORM_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": SCHEMA_FRAME_TRANSFORM,
    "description": "Position and orientation of a child frame within a parent frame",
    "type": "object",
    "properties": {
        "timestamp": {**_TIME, "description": "Timestamp of transform"},
        "parent_frame_id": {"type": "string", "description": "Name of the parent frame"},
        "child_frame_id": {"type": "string", "description": "Name of the child frame"},
        "translation": {
            **_VECTOR3,
            "description": "Position of the child frame's origin in the parent frame (m)",
        },
        "rotation": {
            **_QUATERNION,
            "description": "Orientation of the child frame in the parent frame",
        },
    },
    "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"],
}

POSE_IN_FRAME_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": SCHEMA_POSE_IN_FRAME,
    "description": "A timestamped pose for an object or reference frame in 3D space",
    "type": "object",
    "properties": {
        "timestamp": {**_TIME, "description": "Timestamp of pose"},
        "frame_id": {"type": "string", "description": "Frame of reference for pose position"},
        "pose": {
            "title": "foxglove.Pose",
            "type": "object",
            "properties": {
                "position": {**_VECTOR3, "description": "Point denoting position in space (m)"},
                "orientation": {**_QUATERNION, "description": "Orientation in space"},
            },
            "required": ["position", "orientation"],
        },
    },
    "required": ["timestamp", "frame_id", "pose"],
}

# foxglove.LogLevel
LOG_LEVEL_UNKNOWN = 0
LOG_LEVEL_DEBUG = 1
LOG_LEVEL_INFO = 2
LOG_LEVEL_WARNING = 3
LOG_LEVEL_ERROR = 4
LOG_LEVEL_FATAL = 5
_LOG_LEVEL_NAMES = ("UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL")

LOG_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": SCHEMA_LOG,
    "description": "A log message",
    "type": "object",
    "properties": {
        "timestamp": {**_TIME, "description": "Timestamp of log message"},
        "level": {
            "title": "foxglove.LogLevel",
            "description": "Log level",
            "oneOf": [{"title": name, "const": i} for i, name in enumerate(_LOG_LEVEL_NAMES)],
        },
        "message": {"type": "string", "description": "Log message"},
        "name": {"type": "string", "description": "Process or node name"},
        "file": {"type": "string", "description": "Filename"},
        "line": {"type": "integer", "minimum": 0, "description": "Line number in the file"},
    },
    "required": ["timestamp", "level", "message", "name", "file", "line"],
}

# MAV_SEVERITY (0 EMERGENCY ... 7 DEBUG) onto foxglove.LogLevel. Foxglove has no levels above
# FATAL, so EMERGENCY, ALERT and CRITICAL all become FATAL; NOTICE and INFO both become INFO.
LOG_LEVEL_FROM_MAV_SEVERITY: Mapping[int, int] = {
    0: LOG_LEVEL_FATAL,  # MAV_SEVERITY_EMERGENCY: system is unusable
    1: LOG_LEVEL_FATAL,  # MAV_SEVERITY_ALERT: action must be taken immediately
    2: LOG_LEVEL_FATAL,  # MAV_SEVERITY_CRITICAL: critical conditions
    3: LOG_LEVEL_ERROR,  # MAV_SEVERITY_ERROR
    4: LOG_LEVEL_WARNING,  # MAV_SEVERITY_WARNING
    5: LOG_LEVEL_INFO,  # MAV_SEVERITY_NOTICE: normal but significant
    6: LOG_LEVEL_INFO,  # MAV_SEVERITY_INFO
    7: LOG_LEVEL_DEBUG,  # MAV_SEVERITY_DEBUG
}


def log_level_from_mav_severity(severity: int) -> int:
    """foxglove.LogLevel of a MAV_SEVERITY; UNKNOWN for a value outside 0..7."""
    return LOG_LEVEL_FROM_MAV_SEVERITY.get(severity, LOG_LEVEL_UNKNOWN)


def log_level_from_python(levelno: int) -> int:
    """foxglove.LogLevel of a Python ``logging`` level number (custom levels round down)."""
    if levelno >= logging.CRITICAL:
        return LOG_LEVEL_FATAL
    if levelno >= logging.ERROR:
        return LOG_LEVEL_ERROR
    if levelno >= logging.WARNING:
        return LOG_LEVEL_WARNING
    if levelno >= logging.INFO:
        return LOG_LEVEL_INFO
    if levelno > logging.NOTSET:
        return LOG_LEVEL_DEBUG
    return LOG_LEVEL_UNKNOWN


# The static transform map_enu -> map_ned: the orientation of the NED axes in ENU, a 180 deg
# rotation about (1, 1, 0)/sqrt 2, (x, y, z, w) = (sqrt 1/2, sqrt 1/2, 0, 0). It maps
# N -> +y (north), E -> +x (east), D -> -z (down), so NED data is published as it is and
# Foxglove's z-up view chains the frames (mcap.md §2.1).
MAP_ENU_TO_MAP_NED_ROTATION_XYZW: tuple[float, float, float, float] = (
    math.sqrt(0.5),
    math.sqrt(0.5),
    0.0,
    0.0,
)


# --- builders ------------------------------------------------------------------------------


def foxglove_time(timestamp_ns: int) -> dict[str, int]:
    """``{"sec", "nsec"}`` of a non-negative time in ns."""
    if timestamp_ns < 0:
        raise ValueError(f"foxglove time must not be negative, got {timestamp_ns} ns")
    sec, nsec = divmod(timestamp_ns, _NS_PER_S)
    return {"sec": sec, "nsec": nsec}


def frame_transform(
    timestamp_ns: int,
    parent: str,
    child: str,
    translation: Sequence[float],
    rotation_xyzw: Sequence[float],
) -> dict[str, Any]:
    """A ``foxglove.FrameTransform``: the pose of frame ``child`` in frame ``parent``
    (translation in m, rotation as an (x, y, z, w) unit quaternion)."""
    return {
        "timestamp": foxglove_time(timestamp_ns),
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": {
            "x": float(translation[0]),
            "y": float(translation[1]),
            "z": float(translation[2]),
        },
        "rotation": {
            "x": float(rotation_xyzw[0]),
            "y": float(rotation_xyzw[1]),
            "z": float(rotation_xyzw[2]),
            "w": float(rotation_xyzw[3]),
        },
    }


def finite_pose(translation: Sequence[float], rotation_xyzw: Sequence[float]) -> bool:
    """True when every number of a pose is finite, so its transform or pose can be written."""
    return all(map(math.isfinite, translation)) and all(map(math.isfinite, rotation_xyzw))


def static_map_enu_to_map_ned(timestamp_ns: int) -> dict[str, Any]:
    """The ``map_enu -> map_ned`` transform (no translation), published once at the start."""
    return frame_transform(
        timestamp_ns,
        FRAME_MAP_ENU,
        FRAME_MAP_NED,
        (0.0, 0.0, 0.0),
        MAP_ENU_TO_MAP_NED_ROTATION_XYZW,
    )


def pose_in_frame(
    timestamp_ns: int,
    frame_id: str,
    position: Sequence[float],
    orientation_xyzw: Sequence[float],
) -> dict[str, Any]:
    """A ``foxglove.PoseInFrame``: position (m) and (x, y, z, w) orientation in ``frame_id``."""
    return {
        "timestamp": foxglove_time(timestamp_ns),
        "frame_id": frame_id,
        "pose": {
            "position": {
                "x": float(position[0]),
                "y": float(position[1]),
                "z": float(position[2]),
            },
            "orientation": {
                "x": float(orientation_xyzw[0]),
                "y": float(orientation_xyzw[1]),
                "z": float(orientation_xyzw[2]),
                "w": float(orientation_xyzw[3]),
            },
        },
    }


def source_file(pathname: str, roots: Iterable[str]) -> str:
    """The ``file`` of a log message: ``pathname`` (a Python log record's, absolute on the
    machine that ran) relative to the deepest of ``roots`` (folders that hold packages) that
    holds it, with ``/`` separators: ``/home/u/mars-sitl/fcu/app.py`` -> ``fcu/app.py``. A file
    under none of them gives its name alone; a relative ``pathname`` is kept as it is."""
    path = PurePath(pathname)
    if not path.is_absolute():
        return path.as_posix()
    best: PurePath | None = None
    for root in roots:
        base = PurePath(root)
        if path.is_relative_to(base) and (best is None or len(base.parts) > len(best.parts)):
            best = base
    return path.name if best is None else path.relative_to(best).as_posix()


def log_entry(
    timestamp_ns: int, level: int, message: str, name: str, file: str = "", line: int = 0
) -> dict[str, Any]:
    """A ``foxglove.Log`` message; ``level`` is a foxglove.LogLevel (0..5)."""
    if not LOG_LEVEL_UNKNOWN <= level <= LOG_LEVEL_FATAL:
        raise ValueError(f"foxglove log level must be 0..5, got {level}")
    return {
        "timestamp": foxglove_time(timestamp_ns),
        "level": level,
        "message": message,
        "name": name,
        "file": file,
        "line": line,
    }
