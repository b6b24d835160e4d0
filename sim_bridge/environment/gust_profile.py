"""Gust profiles: the JSON document of CONTROL.md §8, its records and its validator.

A profile (``"format": "mars-gust-profile", "version": 1``) holds the mean wind, the Dryden
turbulence, the rotor-disc filter and discrete 1-cos gust events; every vector is an ENU air
velocity in m/s. :func:`parse_gust_profile` and :meth:`GustProfile.to_dict` read and write it
symmetrically. Every refusal is a :class:`GustProfileError` whose message is one sentence naming
the offending field by its path, e.g. ``events[1].rise: must be a non-negative number, got -1``.

The turbulence alternatives ``height`` (for ``L_uvw``) and ``mars_ti`` (for ``sigma_uvw``) are
resolved at parse time, so a written profile always states ``sigma_uvw`` and ``L_uvw``.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from importlib.resources import files
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

from sim_bridge.common.strict_json import DuplicateKeyError, unique_keys

Vec3 = tuple[float, float, float]

FORMAT = "mars-gust-profile"
VERSION = 1
FRAME = "ENU"
TURBULENCE_MODELS = ("dryden",)
EVENT_TYPES = ("1-cos",)
ROTOR_FILTER_ORDERS = range(1, 5)
BUNDLED_PROFILES: tuple[str, ...] = ("S1_light", "S2_moderate", "S3_severe")
CALM_NAMES = ("calm", "none")

FT_PER_M = 1.0 / 0.3048
MIL_LOW_ALTITUDE_MAX_M = 1000.0 / FT_PER_M  # the MIL low-altitude model holds below 1000 ft


class GustProfileError(ValueError):
    """A gust profile was refused; the message is one sentence naming the field by its path."""

    def __init__(self, message: str, path: str | None = None) -> None:
        super().__init__(message)
        self.path = path


@dataclass(frozen=True, slots=True)
class MeanWindPoint:
    """One point of the piecewise-linear mean wind."""

    t_s: float
    vel_enu_mps: Vec3


@dataclass(frozen=True, slots=True)
class Turbulence:
    """Dryden turbulence on the u (along the mean horizontal wind), v (left of it), w (up) axes."""

    model: str
    sigma_uvw_mps: Vec3
    scale_length_uvw_m: Vec3
    v_ref_mps: float  # the speed of Taylor's frozen field: time constants T = L / V_ref


@dataclass(frozen=True, slots=True)
class RotorFilter:
    """The rotor-disc / inflow filter ω^n/(s+ω)^n applied to each ENU axis of the raw wind."""

    order: int = 3
    bandwidth_rad_s: float = 10.0


@dataclass(frozen=True, slots=True)
class GustEvent:
    """A discrete 1-cos gust: rise over ``rise_s``, hold, then 1-cos decay over ``fall_s``."""

    t0_s: float
    kind: str
    amp_enu_mps: Vec3
    rise_s: float
    hold_s: float
    fall_s: float | None  # None: ramp-and-hold, the amplitude stays for good


@dataclass(frozen=True, slots=True)
class GustProfile:
    """A validated gust profile; the default instance is calm (no wind at all)."""

    frame: str = FRAME
    seed: int | None = None
    description: str = ""
    mean_wind: tuple[MeanWindPoint, ...] = (MeanWindPoint(0.0, (0.0, 0.0, 0.0)),)
    turbulence: Turbulence | None = None
    rotor_filter: RotorFilter = field(default_factory=RotorFilter)
    events: tuple[GustEvent, ...] = ()

    @classmethod
    def calm(cls) -> GustProfile:
        """No mean wind, no turbulence, no events."""
        return cls(description="calm: no wind")

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of this profile; ``parse_gust_profile(p.to_dict()) == p``."""
        obj: dict[str, Any] = {"format": FORMAT, "version": VERSION, "frame": self.frame}
        if self.seed is not None:
            obj["seed"] = self.seed
        obj["description"] = self.description
        obj["mean_wind"] = [{"t": p.t_s, "v": list(p.vel_enu_mps)} for p in self.mean_wind]
        if self.turbulence is not None:
            turb = self.turbulence
            obj["turbulence"] = {
                "model": turb.model,
                "sigma_uvw": list(turb.sigma_uvw_mps),
                "L_uvw": list(turb.scale_length_uvw_m),
                "V_ref": turb.v_ref_mps,
            }
        obj["rotor_filter"] = {
            "order": self.rotor_filter.order,
            "bandwidth_rad_s": self.rotor_filter.bandwidth_rad_s,
        }
        obj["events"] = [
            {
                "t0": e.t0_s,
                "type": e.kind,
                "amp": list(e.amp_enu_mps),
                "rise": e.rise_s,
                "hold": e.hold_s,
                "fall": e.fall_s,
            }
            for e in self.events
        ]
        return obj

    def to_json(self) -> str:
        """The profile as JSON text (the inverse of :func:`parse_gust_profile_json`)."""
        return json.dumps(self.to_dict(), indent=1, allow_nan=False)


def mil_low_altitude_scale_lengths(height_m: float) -> Vec3:
    """(L_u, L_v, L_w) in m from the MIL-F-8785C low-altitude formulas (h in ft inside).

    L_w = h and L_u = L_v = h / (0.177 + 0.000823 h)^1.2; at 5 m: L_w = 5 m, L_u = L_v ≈ 36.6 m.
    """
    h_ft = height_m * FT_PER_M
    l_uv_m = h_ft / (0.177 + 0.000823 * h_ft) ** 1.2 / FT_PER_M
    return (l_uv_m, l_uv_m, float(height_m))


def mars_ti_sigmas(ti: float, v_ref_mps: float) -> Vec3:
    """(σ_u, σ_v, σ_w) from a Mars turbulence intensity: σ_u = σ_v = ti V_ref, σ_w = σ_u / 2."""
    sigma_u = ti * v_ref_mps
    return (sigma_u, sigma_u, 0.5 * sigma_u)


# ---------------------------------------------------------------- simple wind settings

STEADY_WIND_HEIGHT_M = 5.0  # MIL scale lengths at 5 m: L_u = L_v = 36.6 m, L_w = 5 m (§8)
STEADY_WIND_MIN_V_REF_MPS = 1.0  # Taylor's frozen field needs a transport speed, also in calm air


def steady_wind_profile(
    speed_mps: float, from_deg: float, turbulence_mps: float = 0.0
) -> GustProfile:
    """The profile of ArduPilot-style wind settings, built as a document and validated.

    ``from_deg`` is where the wind blows from, clockwise from north (meteorological, as
    ArduPilot's SIM_WIND_DIR): the air moves toward ``from_deg + 180``, so the mean ENU air
    velocity is (-speed sin(from), -speed cos(from), 0); from 90 deg (east) it is (-speed, 0, 0).
    A nonzero ``turbulence_mps`` adds Dryden turbulence with sigma_u = sigma_v = turbulence_mps
    and sigma_w = sigma_u / 2 (the CONTROL.md §8 convention), MIL low-altitude scale lengths at
    5 m and V_ref = max(speed, 1 m/s); 0 gives a steady wind. No gust events.
    """
    speed = _number(speed_mps, "wind speed", "non-negative")
    from_rad = math.radians(_number(from_deg, "wind direction"))
    doc: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "frame": FRAME,
        "description": (
            f"steady wind from parameters: {speed:g} m/s from {from_deg:g} deg,"
            f" turbulence {turbulence_mps:g} m/s"
        ),
        "mean_wind": [
            {"t": 0.0, "v": [-speed * math.sin(from_rad), -speed * math.cos(from_rad), 0.0]}
        ],
    }
    if turbulence_mps != 0.0:  # a negative or non-finite value is refused by the validator
        sigma = turbulence_mps
        doc["turbulence"] = {
            "model": TURBULENCE_MODELS[0],
            "sigma_uvw": [sigma, sigma, 0.5 * sigma],
            "height": STEADY_WIND_HEIGHT_M,
            "V_ref": max(speed, STEADY_WIND_MIN_V_REF_MPS),
        }
    return parse_gust_profile(doc)


# ---------------------------------------------------------------- parsing


def _show(value: Any) -> str:
    """A refused value as the user wrote it (JSON spelling), cut to a readable length."""
    if isinstance(value, str):
        text = repr(value)
    else:
        try:
            text = json.dumps(value)
        except (TypeError, ValueError):
            text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _fail(path: str, problem: str) -> GustProfileError:
    return GustProfileError(f"{path}: {problem}", path)


def _object(
    value: Any, path: str, required: tuple[str, ...], optional: tuple[str, ...]
) -> dict[str, Any]:
    """``value`` as a JSON object with all ``required`` keys and no others than ``optional``."""
    if not isinstance(value, dict):
        raise _fail(path, f"must be a JSON object, got {_show(value)}")
    for key in required:
        if key not in value:
            raise _fail(f"{path}.{key}", "missing required key")
    unknown = sorted(str(k) for k in value if k not in required and k not in optional)
    if unknown:
        names = ", ".join(f"{path}.{k}" for k in unknown)
        known = ", ".join(sorted((*required, *optional)))
        plural = "s" if len(unknown) > 1 else ""
        raise GustProfileError(f"{names}: unknown key{plural} (known: {known})", names)
    return value


def _number(value: Any, path: str, sign: str = "") -> float:
    """``value`` as a finite float; ``sign`` is "", "non-negative" or "positive"."""
    what = f"a {sign} number" if sign else "a number"
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail(path, f"must be {what}, got {_show(value)}")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number):
        raise _fail(path, f"must be finite, got {_show(value)}")
    if (sign == "non-negative" and number < 0.0) or (sign == "positive" and number <= 0.0):
        raise _fail(path, f"must be {what}, got {_show(value)}")
    return number


def _vec3(value: Any, path: str, sign: str = "") -> Vec3:
    if not isinstance(value, list) or len(value) != 3:
        raise _fail(path, f"must be a list of 3 numbers, got {_show(value)}")
    x, y, z = (_number(v, f"{path}[{i}]", sign) for i, v in enumerate(value))
    return (x, y, z)


def _string(value: Any, path: str) -> str:
    if not isinstance(value, str):
        raise _fail(path, f"must be a string, got {_show(value)}")
    return value


def _list(value: Any, path: str) -> list[Any]:
    if not isinstance(value, list):
        raise _fail(path, f"must be a list, got {_show(value)}")
    return value


def _mean_wind(value: Any) -> tuple[MeanWindPoint, ...]:
    points = _list(value, "mean_wind")
    if not points:
        raise _fail("mean_wind", "must hold at least one point, got []")
    out: list[MeanWindPoint] = []
    for i, item in enumerate(points):
        path = f"mean_wind[{i}]"
        obj = _object(item, path, ("t", "v"), ())
        t_s = _number(obj["t"], f"{path}.t", "non-negative")
        if out and t_s <= out[-1].t_s:
            previous = f"mean_wind[{i - 1}].t = {out[-1].t_s:g}"
            raise _fail(f"{path}.t", f"must be greater than {previous}, got {_show(obj['t'])}")
        out.append(MeanWindPoint(t_s, _vec3(obj["v"], f"{path}.v")))
    return tuple(out)


def _exactly_one(obj: dict[str, Any], path: str, a: str, b: str) -> str:
    given = [k for k in (a, b) if k in obj]
    if len(given) != 1:
        got = "both" if given else "neither"
        raise GustProfileError(f"{path}: exactly one of {a} and {b} must be given, got {got}", path)
    return given[0]


def _turbulence(value: Any) -> Turbulence:
    path = "turbulence"
    obj = _object(value, path, ("model", "V_ref"), ("sigma_uvw", "mars_ti", "L_uvw", "height"))
    model = _string(obj["model"], f"{path}.model")
    if model not in TURBULENCE_MODELS:
        known = ", ".join(TURBULENCE_MODELS)
        raise _fail(f"{path}.model", f"unknown model {model!r} (known: {known})")
    v_ref = _number(obj["V_ref"], f"{path}.V_ref", "positive")
    if _exactly_one(obj, path, "sigma_uvw", "mars_ti") == "sigma_uvw":
        sigma = _vec3(obj["sigma_uvw"], f"{path}.sigma_uvw", "non-negative")
    else:
        sigma = mars_ti_sigmas(_number(obj["mars_ti"], f"{path}.mars_ti", "non-negative"), v_ref)
    if _exactly_one(obj, path, "L_uvw", "height") == "L_uvw":
        lengths = _vec3(obj["L_uvw"], f"{path}.L_uvw", "positive")
    else:
        height = _number(obj["height"], f"{path}.height", "positive")
        if height > MIL_LOW_ALTITUDE_MAX_M:
            raise _fail(
                f"{path}.height",
                f"must be at most {MIL_LOW_ALTITUDE_MAX_M:g} m (1000 ft, the limit of the MIL"
                f" low-altitude model), got {_show(obj['height'])}",
            )
        lengths = mil_low_altitude_scale_lengths(height)
    return Turbulence(model, sigma, lengths, v_ref)


def _rotor_filter(value: Any) -> RotorFilter:
    path = "rotor_filter"
    obj = _object(value, path, (), ("order", "bandwidth_rad_s"))
    default = RotorFilter()
    order = obj.get("order", default.order)
    if isinstance(order, bool) or not isinstance(order, int) or order not in ROTOR_FILTER_ORDERS:
        raise _fail(f"{path}.order", f"must be an integer in 1..4, got {_show(order)}")
    bandwidth = obj.get("bandwidth_rad_s", default.bandwidth_rad_s)
    return RotorFilter(order, _number(bandwidth, f"{path}.bandwidth_rad_s", "positive"))


def _event(value: Any, path: str) -> GustEvent:
    obj = _object(value, path, ("t0", "type", "amp", "rise", "hold", "fall"), ())
    kind = _string(obj["type"], f"{path}.type")
    if kind not in EVENT_TYPES:
        known = ", ".join(EVENT_TYPES)
        raise _fail(f"{path}.type", f"unknown event type {kind!r} (known: {known})")
    fall = obj["fall"]
    return GustEvent(
        t0_s=_number(obj["t0"], f"{path}.t0", "non-negative"),
        kind=kind,
        amp_enu_mps=_vec3(obj["amp"], f"{path}.amp"),
        rise_s=_number(obj["rise"], f"{path}.rise", "non-negative"),
        hold_s=_number(obj["hold"], f"{path}.hold", "non-negative"),
        fall_s=None if fall is None else _number(fall, f"{path}.fall", "non-negative"),
    )


_TOP_REQUIRED = ("format", "version", "mean_wind")
_TOP_OPTIONAL = ("frame", "seed", "description", "turbulence", "rotor_filter", "events")


def parse_gust_profile(obj: Any) -> GustProfile:
    """Validate a decoded JSON document and build the profile; GustProfileError if refused."""
    if not isinstance(obj, dict):
        raise GustProfileError(f"profile: must be a JSON object, got {_show(obj)}", "")
    for key in _TOP_REQUIRED:
        if key not in obj:
            raise _fail(key, "missing required key")
    if obj["format"] != FORMAT:
        raise _fail("format", f"must be {FORMAT!r}, got {_show(obj['format'])}")
    version = obj["version"]
    if isinstance(version, bool) or not isinstance(version, int) or version != VERSION:
        raise _fail("version", f"unsupported version {_show(version)} (supported: {VERSION})")
    unknown = sorted(str(k) for k in obj if k not in _TOP_REQUIRED + _TOP_OPTIONAL)
    if unknown:
        names = ", ".join(unknown)
        known = ", ".join(sorted(_TOP_REQUIRED + _TOP_OPTIONAL))
        plural = "s" if len(unknown) > 1 else ""
        raise GustProfileError(f"{names}: unknown top-level key{plural} (known: {known})", names)
    frame = obj.get("frame", FRAME)
    if frame != FRAME:
        raise _fail(
            "frame", f"must be {FRAME!r} (vectors are ENU air velocities), got {_show(frame)}"
        )
    seed = obj.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise _fail("seed", f"must be a non-negative integer or null, got {_show(seed)}")
    turbulence = obj.get("turbulence")
    return GustProfile(
        frame=frame,
        seed=seed,
        description=_string(obj.get("description", ""), "description"),
        mean_wind=_mean_wind(obj["mean_wind"]),
        turbulence=None if turbulence is None else _turbulence(turbulence),
        rotor_filter=_rotor_filter(obj.get("rotor_filter", {})),
        events=tuple(
            _event(e, f"events[{i}]") for i, e in enumerate(_list(obj.get("events", []), "events"))
        ),
    )


def parse_gust_profile_json(text: str | bytes, source: str = "<json>") -> GustProfile:
    """Decode and validate JSON text; errors name ``source`` (e.g. the file name)."""
    try:
        if isinstance(text, bytes):
            text = text.decode("utf-8")
        obj = json.loads(text, object_pairs_hook=unique_keys)
    except DuplicateKeyError as exc:
        raise GustProfileError(f"gust profile {source}: {exc}", exc.key) from exc
    except UnicodeDecodeError as exc:
        raise GustProfileError(f"gust profile {source}: is not UTF-8 text ({exc.reason})") from exc
    except json.JSONDecodeError as exc:
        raise GustProfileError(
            f"gust profile {source}: invalid JSON at line {exc.lineno} column {exc.colno}"
            f" ({exc.msg})"
        ) from exc
    except GustProfileError as exc:
        raise GustProfileError(f"gust profile {source}: {exc}", exc.path) from exc
    try:
        return parse_gust_profile(obj)
    except GustProfileError as exc:
        raise GustProfileError(f"gust profile {source}: {exc}", exc.path) from exc


def load_gust_profile(path: str | os.PathLike[str]) -> GustProfile:
    """Read and validate a gust-profile file; GustProfileError naming the file if refused."""
    try:
        data = Path(path).read_bytes()
    except IsADirectoryError as exc:
        raise GustProfileError(f"gust profile {os.fspath(path)}: is a directory") from exc
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise GustProfileError(
            f"gust profile {os.fspath(path)}: cannot be read ({reason})"
        ) from exc
    return parse_gust_profile_json(data, os.fspath(path))


# ---------------------------------------------------------------- bundled profiles


def _bundled_name(name: str) -> str | None:
    """The bundled profile ``name`` refers to ("S2_moderate", "moderate", "S2", any case)."""
    key = name.strip().lower()
    for bundled in BUNDLED_PROFILES:
        short, _, long = bundled.lower().partition("_")
        if key in (bundled.lower(), short, long):
            return bundled
    return None


def bundled_profile_path(name: str) -> Traversable:
    """The packaged JSON file of a bundled profile; GustProfileError for an unknown name."""
    bundled = _bundled_name(name)
    if bundled is None:
        known = ", ".join(BUNDLED_PROFILES)
        raise GustProfileError(f"gust profile {name!r}: not a bundled profile (bundled: {known})")
    return files("sim_bridge.environment") / "gust_profiles" / f"{bundled}.json"


def resolve_gust_profile(arg: str | os.PathLike[str]) -> GustProfile:
    """A profile from a command-line argument: a bundled name, "calm"/"none", or a file path."""
    if isinstance(arg, str):
        if arg.strip().lower() in CALM_NAMES:
            return GustProfile.calm()
        if _bundled_name(arg) is not None:
            resource = bundled_profile_path(arg)
            return parse_gust_profile_json(resource.read_bytes(), resource.name)
    path = Path(arg)
    if not path.exists():
        known = ", ".join((*BUNDLED_PROFILES, *CALM_NAMES))
        raise GustProfileError(
            f"gust profile {os.fspath(arg)}: no such file, and not a bundled profile name"
            f" (bundled: {known})"
        )
    return load_gust_profile(path)
