"""Where the ground has too little texture for visual odometry: a small JSON scenario file.

MAVeN lost its way over featureless sand (Ingenuity flights 71 and 72, navigation.md §1.4).
A texture profile says where that ground lies, as the gust profiles say when the wind blows:

.. code-block:: json

    {"name": "sand strip",
     "regions": [{"east_m": [20.0, 40.0], "north_m": [-100.0, 100.0], "texture": 0.0}]}

Each region is an axis-aligned rectangle of the ENU ground plane around home (east and north
bounds in metres, lower first) with a ``texture`` from 0 (featureless: no fix at all) to 1
(good texture). Ground outside every region has texture 1; where regions overlap the poorest
one counts. What the texture does to the fixes is the VIO's business
(:mod:`sim_bridge.sensors.vio`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from sim_bridge.common.strict_json import DuplicateKeyError, unique_keys

GOOD_TEXTURE = 1.0
BUNDLED_TEXTURE_PROFILES = ("sand_strip",)
UNIFORM_NAMES = ("uniform", "none")  # good texture everywhere


class TextureProfileError(ValueError):
    """A texture profile was refused; the message is one sentence naming the problem."""


@dataclass(frozen=True, slots=True)
class TextureRegion:
    """A rectangle of ground (ENU, m) and its texture (0 featureless .. 1 good)."""

    east_m: tuple[float, float]
    north_m: tuple[float, float]
    texture: float

    def contains(self, east_m: float, north_m: float) -> bool:
        return self.east_m[0] <= east_m <= self.east_m[1] and (
            self.north_m[0] <= north_m <= self.north_m[1]
        )


@dataclass(frozen=True, slots=True)
class TextureProfile:
    """The texture of the ground: good everywhere but in ``regions``."""

    name: str = "uniform"
    regions: tuple[TextureRegion, ...] = ()

    def texture_at(self, east_m: float, north_m: float) -> float:
        """The texture under the point (``east_m``, ``north_m``) of the ground plane."""
        texture = GOOD_TEXTURE
        for region in self.regions:
            if region.contains(east_m, north_m):
                texture = min(texture, region.texture)
        return texture


def _bounds(region: dict[str, Any], key: str, where: str) -> tuple[float, float]:
    value = region.get(key)
    ok = isinstance(value, list) and len(value) == 2
    if ok:
        ok = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    if not ok or not all(math.isfinite(v) for v in value) or value[0] > value[1]:
        raise TextureProfileError(f"{where}: {key} must be [low, high] in metres, low first")
    return (float(value[0]), float(value[1]))


def parse_texture_profile(text: str | bytes, source: str = "texture profile") -> TextureProfile:
    """The profile in the JSON ``text``; TextureProfileError naming ``source`` if refused."""
    try:
        doc = json.loads(text, object_pairs_hook=unique_keys)
    except (ValueError, DuplicateKeyError) as exc:
        raise TextureProfileError(f"{source}: not JSON ({exc})") from None
    if not isinstance(doc, dict) or set(doc) - {"name", "regions"}:
        raise TextureProfileError(f"{source}: must be an object with 'name' and 'regions'")
    name = doc.get("name", "unnamed")
    regions = doc.get("regions", [])
    if not isinstance(name, str) or not isinstance(regions, list):
        raise TextureProfileError(f"{source}: 'name' must be a string, 'regions' a list")
    parsed = []
    for i, region in enumerate(regions):
        where = f"{source}: region {i}"
        if not isinstance(region, dict) or set(region) != {"east_m", "north_m", "texture"}:
            raise TextureProfileError(f"{where} needs exactly east_m, north_m and texture")
        texture = region["texture"]
        if isinstance(texture, bool) or not isinstance(texture, (int, float)):
            raise TextureProfileError(f"{where}: texture must be a number from 0 to 1")
        if not 0.0 <= texture <= 1.0:
            raise TextureProfileError(f"{where}: texture must be from 0 to 1, got {texture}")
        parsed.append(
            TextureRegion(
                _bounds(region, "east_m", where), _bounds(region, "north_m", where), float(texture)
            )
        )
    return TextureProfile(name, tuple(parsed))


def resolve_texture_profile(arg: str) -> TextureProfile:
    """A profile from a command-line argument: "uniform", a bundled name or a file path."""
    if arg.strip().lower() in UNIFORM_NAMES:
        return TextureProfile()
    if arg in BUNDLED_TEXTURE_PROFILES:
        resource = resources.files(__package__).joinpath("texture_profiles", f"{arg}.json")
        return parse_texture_profile(resource.read_bytes(), f"{arg}.json")
    path = Path(arg)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise TextureProfileError(
            f"texture profile {arg}: cannot read it ({exc.strerror}), and it is not a bundled"
            f" name ({', '.join(BUNDLED_TEXTURE_PROFILES)}, uniform)"
        ) from None
    return parse_texture_profile(data, path.name)
