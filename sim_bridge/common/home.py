"""Where home is: ``--home LAT,LON,ALT`` and PX4 SITL's ``PX4_HOME_*`` environment variables.

Home is the origin of the local ENU frame and the vehicle's pad; it stays on the Mars sphere
(:mod:`sim_bridge.common.geodesy`): latitude and longitude in degrees, altitude in metres above
the sphere (what PX4 calls AMSL). By default it is Jezero crater.

As PX4 SITL does, each of ``PX4_HOME_LAT``, ``PX4_HOME_LON`` and ``PX4_HOME_ALT`` replaces its
own component of the default home (an unset or empty one keeps it); ``--home`` wins over all
three. A value that is not a number, out of range or not finite is a ValueError with one
sentence naming it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from sim_bridge.common.geodesy import JEZERO_HOME, GeoPoint

HOME_ENV_LAT = "PX4_HOME_LAT"
HOME_ENV_LON = "PX4_HOME_LON"
HOME_ENV_ALT = "PX4_HOME_ALT"
HOME_ENV = (HOME_ENV_LAT, HOME_ENV_LON, HOME_ENV_ALT)

# Mars's surface lies between the floor of Hellas Planitia (about -8.2 km) and the summit of
# Olympus Mons (about +21.9 km) above the datum; a home outside this band is a unit mistake
# (feet, millimetres), not a landing site.
HOME_ALT_MIN_M = -9_000.0
HOME_ALT_MAX_M = 22_000.0


def _number(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{what} must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{what} must be finite, got {text!r}")
    return value


def home_point(lat_deg: float, lon_deg: float, alt_m: float, what: str = "home") -> GeoPoint:
    """A checked home: |lat| <= 90, |lon| <= 180, altitude within Mars's surface band."""
    if not HOME_ALT_MIN_M <= alt_m <= HOME_ALT_MAX_M:
        raise ValueError(
            f"{what} altitude {alt_m:g} m is outside Mars's surface,"
            f" {HOME_ALT_MIN_M:g}..{HOME_ALT_MAX_M:g} m above the datum"
        )
    try:
        return GeoPoint(lat_deg, lon_deg, alt_m)
    except ValueError as exc:
        raise ValueError(f"{what} {exc}") from None


def parse_home(text: str) -> GeoPoint:
    """``LAT,LON,ALT`` (degrees, degrees, metres) as a home point."""
    parts = [part.strip() for part in text.split(",")]
    if len(parts) != 3:
        raise ValueError(f"home must be LAT,LON,ALT (three numbers), got {text!r}")
    lat, lon, alt = (_number(p, name) for p, name in zip(parts, ("latitude", "longitude", "alt")))
    return home_point(lat, lon, alt)


def home_from_environment(environ: Mapping[str, str], default: GeoPoint = JEZERO_HOME) -> GeoPoint:
    """The home the ``PX4_HOME_*`` variables of ``environ`` describe over ``default``."""
    values = [default.lat_deg, default.lon_deg, default.alt_m]
    for index, name in enumerate(HOME_ENV):
        text = environ.get(name, "").strip()
        if text:
            values[index] = _number(text, name)
    return home_point(*values, what="PX4_HOME_LAT/LON/ALT")


def resolve_home(flag: str | None, environ: Mapping[str, str]) -> GeoPoint:
    """``--home`` if given, else the environment's home, else Jezero."""
    if flag is not None:
        return parse_home(flag)
    return home_from_environment(environ)


def home_text(home: GeoPoint) -> str:
    """``LAT,LON,ALT`` that :func:`parse_home` reads back exactly (``repr`` of each float)."""
    return f"{home.lat_deg!r},{home.lon_deg!r},{home.alt_m!r}"
