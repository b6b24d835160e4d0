"""Trajectory generators and the trajectory file format: the one module callers import.

Generators live in :mod:`fcu.guidance.figure8` (the §9 benchmark) and
:mod:`fcu.guidance.waypoints`; this module re-exports them and reads and writes waypoint files:

    {"format": "mars-trajectory", "version": 1,
     "speed_max_mps": 2.0, "accel_max_mps2": 1.0,          # required, > 0
     "yaw_rate_max_deg_s": 28.6,                          # optional, default 0.5 rad/s
     "waypoints": [                                       # at least 2
       {"pos_enu_m": [0, 0, 3],                           # required, world ENU, m
        "yaw_deg": 0,                                     # optional, from east CCW; omitted: keep
        "hold_s": 0,                                      # optional, >= 0, rest waypoints only
        "pass_through": false},                           # optional; first and last must be false
       ...]}

Unknown keys, duplicate keys, NaN and infinities are rejected, each with one sentence that names
the field (``waypoints[2].pos_enu_m: must be 3 finite numbers``); file errors name the file.
"""

from __future__ import annotations

import importlib.resources
import json
import math
import os
import re
from collections.abc import Mapping
from pathlib import Path

from fcu.guidance.base import (
    SMOOTHSTEP_D1_PEAK,
    SMOOTHSTEP_D2_PEAK,
    TrajectoryError,
    c4_step,
    smoothstep_c4,
    smoothstep_c4_integral,
)
from fcu.guidance.figure8 import FigureEight
from fcu.guidance.reference import Trajectory
from fcu.guidance.waypoints import Waypoint, WaypointTrajectory
from sim_bridge.common.state import Vec3
from sim_bridge.common.strict_json import DuplicateKeyError, unique_keys

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "SMOOTHSTEP_D1_PEAK",
    "SMOOTHSTEP_D2_PEAK",
    "FigureEight",
    "TrajectoryError",
    "Waypoint",
    "WaypointTrajectory",
    "bundled_trajectory_names",
    "bundled_trajectory_path",
    "c4_step",
    "load_trajectory",
    "parse_trajectory",
    "resolve_trajectory",
    "smoothstep_c4",
    "smoothstep_c4_integral",
    "trajectory_to_obj",
]

FORMAT_NAME = "mars-trajectory"
FORMAT_VERSION = 1
FIGURE_EIGHT_NAME = "figure8"

_TOP_REQUIRED = ("format", "version", "speed_max_mps", "accel_max_mps2", "waypoints")
_TOP_OPTIONAL = ("yaw_rate_max_deg_s",)
_WP_REQUIRED = ("pos_enu_m",)
_WP_OPTIONAL = ("yaw_deg", "hold_s", "pass_through")
_DEFAULT_YAW_RATE_RAD_S = 0.5
_NAME_RE = re.compile(r"[A-Za-z0-9_-]+")


# -- parsing ---------------------------------------------------------------------------------


def _check_keys(
    obj: Mapping[str, object], where: str, required: tuple[str, ...], optional: tuple[str, ...]
) -> None:
    prefix = f"{where}." if where else ""
    for key in obj:
        if key not in required and key not in optional:
            expected = ", ".join((*required, *optional))
            raise TrajectoryError(f"{prefix}{key}: unknown key (expected one of {expected})")
    for key in required:
        if key not in obj:
            raise TrajectoryError(f"{prefix}{key}: missing required key")


def _finite(value: object) -> float | None:
    """``value`` as a finite float, or None if it is not a finite JSON number (bools are not)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        number = float(value)
    except OverflowError:  # an integer beyond the float range
        return None
    return number if math.isfinite(number) else None


def _vec3(value: object) -> Vec3 | None:
    """``value`` as 3 finite floats, or None if it is not a list of 3 finite JSON numbers."""
    if not isinstance(value, list) or len(value) != 3:
        return None
    x, y, z = (_finite(c) for c in value)
    if x is None or y is None or z is None:
        return None
    return (x, y, z)


def _positive(obj: Mapping[str, object], key: str) -> float:
    number = _finite(obj[key])
    if number is None or number <= 0.0:
        raise TrajectoryError(f"{key}: must be a positive finite number, got {obj[key]!r}")
    return number


def _parse_waypoint(obj: object, where: str) -> Waypoint:
    if not isinstance(obj, Mapping):
        raise TrajectoryError(f"{where}: must be an object with at least pos_enu_m")
    _check_keys(obj, where, _WP_REQUIRED, _WP_OPTIONAL)
    raw_pos = obj["pos_enu_m"]
    pos = _vec3(raw_pos)
    if pos is None:
        raise TrajectoryError(f"{where}.pos_enu_m: must be 3 finite numbers, got {raw_pos!r}")
    yaw_rad = None
    if "yaw_deg" in obj:
        yaw_deg = _finite(obj["yaw_deg"])
        if yaw_deg is None:
            raise TrajectoryError(f"{where}.yaw_deg: must be a finite number of degrees")
        yaw_rad = math.radians(yaw_deg)
    hold_s = _finite(obj.get("hold_s", 0.0))
    if hold_s is None or hold_s < 0.0:
        raise TrajectoryError(f"{where}.hold_s: must be a finite number of seconds >= 0")
    pass_through = obj.get("pass_through", False)
    if not isinstance(pass_through, bool):
        raise TrajectoryError(f"{where}.pass_through: must be true or false")
    return Waypoint(pos, yaw_rad, hold_s, pass_through)


def parse_trajectory(obj: object) -> WaypointTrajectory:
    """Build a :class:`WaypointTrajectory` from a decoded trajectory document.

    Raises :class:`TrajectoryError` with one sentence naming the offending field.
    """
    if not isinstance(obj, Mapping):
        raise TrajectoryError(f"document: must be a JSON object with format {FORMAT_NAME!r}")
    _check_keys(obj, "", _TOP_REQUIRED, _TOP_OPTIONAL)
    if obj["format"] != FORMAT_NAME:
        raise TrajectoryError(f"format: must be {FORMAT_NAME!r}, got {obj['format']!r}")
    version = obj["version"]
    if isinstance(version, bool) or version != FORMAT_VERSION:
        raise TrajectoryError(f"version: must be {FORMAT_VERSION}, got {version!r}")
    speed_max = _positive(obj, "speed_max_mps")
    accel_max = _positive(obj, "accel_max_mps2")
    yaw_rate_max = _DEFAULT_YAW_RATE_RAD_S
    if "yaw_rate_max_deg_s" in obj:
        yaw_rate_max = math.radians(_positive(obj, "yaw_rate_max_deg_s"))
    raw = obj["waypoints"]
    if not isinstance(raw, list):
        raise TrajectoryError("waypoints: must be a list of waypoint objects")
    waypoints = [_parse_waypoint(wp, f"waypoints[{i}]") for i, wp in enumerate(raw)]
    return WaypointTrajectory(waypoints, speed_max, accel_max, yaw_rate_max)


def trajectory_to_obj(trajectory: WaypointTrajectory) -> dict[str, object]:
    """The trajectory document of ``trajectory``; ``parse_trajectory`` reads it back."""
    waypoints: list[dict[str, object]] = []
    for wp in trajectory.waypoints:
        item: dict[str, object] = {"pos_enu_m": list(wp.pos_enu_m)}
        if wp.yaw_rad is not None:
            item["yaw_deg"] = math.degrees(wp.yaw_rad)
        item["hold_s"] = wp.hold_s
        item["pass_through"] = wp.pass_through
        waypoints.append(item)
    return {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "speed_max_mps": trajectory.speed_max_mps,
        "accel_max_mps2": trajectory.accel_max_mps2,
        "yaw_rate_max_deg_s": math.degrees(trajectory.yaw_rate_max_rad_s),
        "waypoints": waypoints,
    }


def load_trajectory(path: str | os.PathLike[str]) -> WaypointTrajectory:
    """Read a trajectory file; every error is a :class:`TrajectoryError` naming the file."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise TrajectoryError(
            f"{path}: cannot read trajectory file ({exc.strerror or exc})"
        ) from exc
    except UnicodeDecodeError as exc:
        raise TrajectoryError(f"{path}: trajectory file is not UTF-8 text") from exc
    try:
        obj = json.loads(text, object_pairs_hook=unique_keys)
        return parse_trajectory(obj)
    except DuplicateKeyError as exc:
        raise TrajectoryError(f"{path}: {exc.key}: duplicate key in a JSON object") from exc
    except json.JSONDecodeError as exc:
        raise TrajectoryError(
            f"{path}: invalid JSON at line {exc.lineno} column {exc.colno} ({exc.msg})"
        ) from exc
    except TrajectoryError as exc:
        raise TrajectoryError(f"{path}: {exc}") from exc


# -- bundled files and the command-line argument ---------------------------------------------


def _bundled_dir() -> Path:
    # fcu is a regular on-disk package (setuptools installs it unzipped), so this is a Path.
    return Path(str(importlib.resources.files("sitl").joinpath("trajectories")))


def bundled_trajectory_names() -> tuple[str, ...]:
    """Names of the trajectory files shipped in ``fcu/trajectories``, sorted."""
    return tuple(sorted(p.stem for p in _bundled_dir().glob("*.json")))


def bundled_trajectory_path(name: str) -> Path:
    """Path of the bundled trajectory ``name`` (without ``.json``)."""
    path = _bundled_dir() / f"{name}.json"
    if not _NAME_RE.fullmatch(name) or not path.is_file():
        available = ", ".join(bundled_trajectory_names()) or "none"
        raise TrajectoryError(f"{name}: no such bundled trajectory (available: {available})")
    return path


def resolve_trajectory(arg: str) -> Trajectory:
    """``"figure8"``, a bundled name such as ``"jezero_survey"``, or a trajectory file path."""
    if arg == FIGURE_EIGHT_NAME:
        return FigureEight()
    if _NAME_RE.fullmatch(arg) and arg in bundled_trajectory_names():
        return load_trajectory(bundled_trajectory_path(arg))
    if not Path(arg).is_file():
        choices = ", ".join((FIGURE_EIGHT_NAME, *bundled_trajectory_names()))
        raise TrajectoryError(
            f"{arg}: not a trajectory name ({choices}) nor an existing trajectory file"
        )
    return load_trajectory(arg)
