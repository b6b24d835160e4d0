"""Monte Carlo campaign files and their reproducible draws (``mars-sitl sweep``).

A campaign file (``"format": "mars-sweep-campaign", "version": 1``)::

    {"format": "mars-sweep-campaign", "version": 1,
     "name": "feso_vs_pid",              # optional: the file's stem
     "description": "FESO vs LADRC vs PID on the Jezero survey",   # optional
     "trajectory": "jezero_survey",      # figure8, a bundled name or a trajectory file
     "duration_s": 84,                   # optional: 60 for figure8, else the trajectory's end
     "rate_hz": 400,                     # optional, default 400
     "controllers": ["feso", "ladrc", "pid"],
     "draws": 20,                        # draws per controller: runs = draws x controllers
     "seed": 2026,                       # the campaign seed
     "ranges": {                         # optional; each a number (fixed) or [low, high]
       "wind_speed_mps": [0, 8], "wind_from_deg": [0, 360], "turbulence_sigma_mps": [0.3, 2],
       "gust_events": [0, 2], "gust_amp_mps": [2, 7], "gust_length_s": [1.5, 4],
       "mass_scale": [0.95, 1.05], "damping_scale": [0.7, 1.5], "nav_sigma_m": [0, 0.01],
       "nav_white_sigma_m": [0, 0.005]},
     "nav": "ideal",                     # optional: "ideal" (default) or "ekf"
     "udp_mission": "short_hop"}          # optional: the mission of --transport udp

Draw ``i`` comes from ``numpy.random.default_rng(SeedSequence([seed, i]))`` alone, so it does
not depend on the worker, the order or the number of runs; every controller flies the same
draws (common random numbers: a difference between controllers is not a difference of luck).
Every refusal is a :class:`CampaignError` whose one sentence names the file and the key.

``nav_sigma_m`` is the smooth navigation error per axis (3rd-order Gauss-Markov, corner
:data:`~sim_bridge.sensors.navigation.ROBUST_BANDWIDTH_RAD_S`), ``nav_white_sigma_m`` white
position noise per axis on every fix (one fix per step): both are the error of the ideal
navigation path (``"nav": "ideal"``, the default), where the controller flies on the truth plus
that error.

With ``"nav": "ekf"`` the controller flies on the FCU's estimator fed by the simulator's IMU,
rangefinder and visual odometry, and the sensor keys (:data:`SENSOR_KEYS`) draw the sensor
models' ``SIM_*`` values: each key is the :class:`~sim_bridge.sim_params.SimParams` field of
its row (``vio_vel_sigma_mps`` is SIM_VIO_VEL ...), its default and allowed interval are the
row's, and a key not given flies at the row's default. ``nav_sigma_m`` and
``nav_white_sigma_m`` are refused with ``ekf`` (the estimator's error is what the sensors
make of it) and the sensor keys without it (the ideal path reads no sensor model).

A key added later is drawn after all the others, so a campaign without it draws exactly what
it drew before the key existed.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from dataclasses import asdict, dataclass
from importlib.resources import files
from pathlib import Path
from typing import Any

import numpy as np

from fcu.control.controllers import CONTROLLERS
from fcu.estimation.onboard import NAV_SOURCES
from fcu.guidance.reference import Trajectory
from sim_bridge.common.params import param_specs
from sim_bridge.common.strict_json import DuplicateKeyError, unique_keys
from sim_bridge.environment.gust_profile import GustEvent, GustProfile, steady_wind_profile
from sim_bridge.sim_params import SEED_MAX, SimParams
from sitl.simulation import SimulationConfig
from sitl.trajectory_files import FIGURE_EIGHT_NAME, TrajectoryError, resolve_trajectory

FORMAT = "mars-sweep-campaign"
VERSION = 1
MAX_FILE_BYTES = 1_000_000
MAX_DRAWS = 100_000
DEFAULT_RATE_HZ = 400.0
FIGURE_EIGHT_DURATION_S = 60.0  # as ``mars-sitl simulate``
GUST_RISE, GUST_HOLD, GUST_FALL = 0.4, 0.2, 0.4  # shares of a gust event's length

# key: (default, lowest allowed, highest allowed, whole numbers only)
RANGE_KEYS: dict[str, tuple[float, float, float, bool]] = {
    "wind_speed_mps": (0.0, 0.0, 40.0, False),
    "wind_from_deg": (0.0, -360.0, 720.0, False),
    "turbulence_sigma_mps": (0.0, 0.0, 10.0, False),
    "gust_events": (0, 0, 20, True),
    "gust_amp_mps": (0.0, 0.0, 30.0, False),
    "gust_length_s": (2.0, 0.1, 60.0, False),
    "mass_scale": (1.0, 0.5, 1.5, False),
    "damping_scale": (1.0, 0.0, 5.0, False),
    "nav_sigma_m": (0.0, 0.0, 1.0, False),
    "nav_white_sigma_m": (0.0, 0.0, 1.0, False),
}
# the sensor models' SIM_* rows a campaign flown on the estimator draws, in draw order, by
# their SimParams field: visual odometry white noise and drift, rangefinder noise, IMU white
# noise, turn-on bias and bias random walk
SENSOR_KEYS = (
    "vio_pos_sigma_m",  # SIM_VIO_POS
    "vio_vel_sigma_mps",  # SIM_VIO_VEL
    "vio_pos_walk",  # SIM_VIO_PRW
    "vio_yaw_walk",  # SIM_VIO_YRW
    "range_noise_m",  # SIM_RNG_NOISE
    "accel_noise_mps2",  # SIM_ACC_RND
    "gyro_noise_rad_s",  # SIM_GYR_RND
    "accel_bias_mps2",  # SIM_ACC_BIAS
    "accel_bias_walk",  # SIM_ACC_BRW
    "gyro_bias_rad_s",  # SIM_GYR_BIAS
    "gyro_bias_walk",  # SIM_GYR_BRW
)
SENSOR_SPECS = {
    key: next(spec for spec in param_specs(SimParams) if spec.field == key) for key in SENSOR_KEYS
}
RANGE_KEYS.update(
    {key: (spec.default, spec.minimum, spec.maximum, False) for key, spec in SENSOR_SPECS.items()}
)
DEFAULT_SENSORS = tuple((key, float(spec.default)) for key, spec in SENSOR_SPECS.items())
IDEAL_NAV_KEYS = ("nav_sigma_m", "nav_white_sigma_m")  # the ideal path's error: not with ekf
TOP_KEYS = {
    "format",
    "name",
    "version",
    "description",
    "trajectory",
    "duration_s",
    "rate_hz",
    "controllers",
    "draws",
    "seed",
    "ranges",
    "udp_mission",
    "nav",
}
REQUIRED_KEYS = ("format", "version", "trajectory", "controllers", "draws", "seed")


class CampaignError(ValueError):
    """A campaign file was refused; the message is one sentence naming the file and the key."""


@dataclass(frozen=True, slots=True)
class Span:
    """A closed interval to draw uniformly from; ``low == high`` is a fixed value."""

    low: float
    high: float


@dataclass(frozen=True, slots=True)
class Campaign:
    """A validated campaign; ``source`` is its JSON with file paths made absolute."""

    name: str
    description: str
    trajectory: str
    duration_s: float  # the file's, else the trajectory's end (60 s for figure8)
    rate_hz: float
    controllers: tuple[str, ...]
    draws: int
    seed: int
    ranges: dict[str, Span]
    udp_mission: str | None
    source: str
    nav: str = "ideal"  # what the controller flies on: fcu.estimation.onboard.NAV_SOURCES

    @property
    def runs(self) -> int:
        return self.draws * len(self.controllers)


@dataclass(frozen=True, slots=True)
class GustDraw:
    """One drawn 1-cos gust event: start, horizontal amplitude and direction, length."""

    t0_s: float
    amp_mps: float
    toward_deg: float  # direction the gust pushes the air, clockwise from north
    length_s: float


@dataclass(frozen=True, slots=True)
class RunDraw:
    """What draw ``index`` of a campaign flies in; the same for every controller."""

    index: int
    seed: int  # the flight's own seed: turbulence and navigation noise
    wind_speed_mps: float
    wind_from_deg: float
    turbulence_sigma_mps: float
    mass_scale: float
    damping_scale: float
    nav_sigma_m: float  # smooth navigation error per axis
    gusts: tuple[GustDraw, ...]
    nav_white_sigma_m: float = 0.0  # white position noise per axis and fix
    # the sensor models' values (SENSOR_KEYS order, field and value; the rows' defaults when
    # the campaign does not draw them)
    sensors: tuple[tuple[str, float], ...] = DEFAULT_SENSORS

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, obj: dict[str, Any]) -> RunDraw:
        gusts = tuple(GustDraw(**g) for g in obj["gusts"])
        sensors = tuple((str(k), float(v)) for k, v in obj.get("sensors", DEFAULT_SENSORS))
        return cls(**{**obj, "gusts": gusts, "sensors": sensors})

    @property
    def sensor_values(self) -> dict[str, float]:
        """The sensor models' drawn values by SimParams field."""
        return dict(self.sensors)

    def sensor_params(self) -> SimParams:
        """The simulator's parameters with the drawn sensor values, the rest at defaults."""
        return dataclasses.replace(SimParams(), **self.sensor_values)


def run_id(index: int, controller: str) -> str:
    """The name of one run in the results: draw index and controller (``0007-feso``)."""
    return f"{index:04d}-{controller}"


# ---------------------------------------------------------------- draws


def draw_run(campaign: Campaign, index: int) -> RunDraw:
    """Draw ``index`` from ``SeedSequence([campaign.seed, index])``, always in the same order."""
    rng = np.random.default_rng(np.random.SeedSequence([campaign.seed, index]))
    r = campaign.ranges

    def uniform(key: str) -> float:
        return float(rng.uniform(r[key].low, r[key].high))

    wind_speed = uniform("wind_speed_mps")
    wind_from = uniform("wind_from_deg")
    sigma = uniform("turbulence_sigma_mps")
    mass = uniform("mass_scale")
    damping = uniform("damping_scale")
    nav = uniform("nav_sigma_m")
    seed = int(rng.integers(0, SEED_MAX, endpoint=True))
    count = int(rng.integers(int(r["gust_events"].low), int(r["gust_events"].high), endpoint=True))
    duration = campaign.duration_s
    gusts = []
    for _ in range(count):
        length = uniform("gust_length_s")
        gusts.append(
            GustDraw(
                t0_s=float(rng.uniform(0.0, max(duration - length, 0.0))),
                amp_mps=uniform("gust_amp_mps"),
                toward_deg=float(rng.uniform(0.0, 360.0)),
                length_s=length,
            )
        )
    nav_white = uniform("nav_white_sigma_m")  # drawn after: older keys draw as they always did
    sensors = tuple((key, uniform(key)) for key in SENSOR_KEYS)  # and these after it
    return RunDraw(
        index,
        seed,
        wind_speed,
        wind_from,
        sigma,
        mass,
        damping,
        nav,
        tuple(gusts),
        nav_white_sigma_m=nav_white,
        sensors=sensors,
    )


def gust_profile(draw: RunDraw) -> GustProfile:
    """The drawn wind as a gust profile: steady mean wind, Dryden turbulence, 1-cos events."""
    steady = steady_wind_profile(draw.wind_speed_mps, draw.wind_from_deg, draw.turbulence_sigma_mps)
    events = tuple(
        GustEvent(
            t0_s=g.t0_s,
            kind="1-cos",
            amp_enu_mps=(
                g.amp_mps * math.sin(math.radians(g.toward_deg)),
                g.amp_mps * math.cos(math.radians(g.toward_deg)),
                0.0,
            ),
            rise_s=GUST_RISE * g.length_s,
            hold_s=GUST_HOLD * g.length_s,
            fall_s=GUST_FALL * g.length_s,
        )
        for g in draw.gusts
    )
    return GustProfile(
        seed=draw.seed,
        description=f"campaign draw {draw.index}: {steady.description}, {len(events)} gusts",
        mean_wind=steady.mean_wind,
        turbulence=steady.turbulence,
        rotor_filter=steady.rotor_filter,
        events=events,
    )


def flight_config(campaign: Campaign, draw: RunDraw, controller: str) -> SimulationConfig:
    """The in-process flight of ``draw`` with ``controller`` (sweep task and re-fly alike): on
    the estimator, the sensor models fly the draw's values."""
    return SimulationConfig(
        controller=controller,
        trajectory=cached_trajectory(campaign.trajectory),
        gust_profile=gust_profile(draw),
        gust_profile_name=f"{campaign.name} draw {draw.index}",
        duration_s=campaign.duration_s,
        rate_hz=campaign.rate_hz,
        seed=draw.seed,
        mass_scale=draw.mass_scale,
        damping_scale=draw.damping_scale,
        nav_sigma_m=draw.nav_sigma_m,
        nav_pos_noise_sigma_m=draw.nav_white_sigma_m,
        nav=campaign.nav,
        sensors=draw.sensor_params() if campaign.nav == "ekf" else None,
    )


@functools.lru_cache(maxsize=8)
def cached_trajectory(name: str) -> Trajectory:
    """A worker flies the same trajectory many times: build it once (trajectories are pure)."""
    return resolve_trajectory(name)


# ---------------------------------------------------------------- files


def bundled_campaign_names() -> tuple[str, ...]:
    root = files("sitl.sweep") / "campaigns"
    return tuple(
        sorted(p.name[: -len(".json")] for p in root.iterdir() if p.name.endswith(".json"))
    )


def campaign_path(arg: str) -> Path:
    """A bundled campaign's name (``controllers_default_mission``) or a file path."""
    if "/" not in arg and not arg.endswith(".json") and arg in bundled_campaign_names():
        return Path(str(files("sitl.sweep") / "campaigns" / f"{arg}.json"))
    return Path(arg)


def load_campaign(arg: str | Path) -> Campaign:
    """Read and validate the campaign file ``arg`` (a path or a bundled name)."""
    path = campaign_path(str(arg))
    try:
        data = path.read_bytes()[: MAX_FILE_BYTES + 1]
    except OSError as exc:
        raise CampaignError(f"{path}: cannot be read: {exc.strerror or exc}") from None
    if len(data) > MAX_FILE_BYTES:
        raise CampaignError(f"{path}: larger than {MAX_FILE_BYTES} bytes")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise CampaignError(f"{path}: not UTF-8 text (byte {exc.start} is invalid)") from None
    return parse_campaign(text, str(path), base_dir=path.parent)


def _non_finite(name: str) -> float:
    """NaN and Infinity are read as numbers so the key's own check refuses them by name."""
    return float(name)


def parse_campaign(text: str, name: str, base_dir: Path | None = None) -> Campaign:
    """Validate campaign JSON ``text``; ``name`` is the file named in every refusal.

    A trajectory or mission file named relative to the campaign file is resolved against
    ``base_dir``, the campaign file's folder.
    """
    try:
        obj = json.loads(text, object_pairs_hook=unique_keys, parse_constant=_non_finite)
    except DuplicateKeyError as exc:
        raise CampaignError(f"{name}: key {exc.key!r} appears twice") from None
    except ValueError as exc:
        raise CampaignError(f"{name}: not valid JSON ({exc})") from None
    if not isinstance(obj, dict):
        raise CampaignError(f"{name}: must be a JSON object")

    def fail(key: str, problem: str) -> CampaignError:
        return CampaignError(f"{name}: {key}: {problem}")

    unknown = sorted(set(obj) - TOP_KEYS)
    if unknown:
        raise fail(unknown[0], f"unknown key (known: {', '.join(sorted(TOP_KEYS))})")
    for key in REQUIRED_KEYS:
        if key not in obj:
            raise fail(key, "missing")
    if obj["format"] != FORMAT:
        raise fail("format", f"must be {FORMAT!r}, got {obj['format']!r}")
    if obj["version"] != VERSION or isinstance(obj["version"], bool):
        raise fail("version", f"must be {VERSION}, got {obj['version']!r}")
    trajectory = _file_or_name(obj["trajectory"], "trajectory", base_dir, fail)
    udp_mission = (
        None
        if obj.get("udp_mission") is None
        else _file_or_name(obj["udp_mission"], "udp_mission", base_dir, fail)
    )
    # the text kept with the results names files by absolute path: it reads the same anywhere
    title = _text(obj.get("name", Path(name).stem), "name", fail)
    resolved = {"format": obj["format"], "version": obj["version"], "name": title, **obj}
    resolved["trajectory"] = trajectory
    if udp_mission is not None:
        resolved["udp_mission"] = udp_mission
    nav = obj.get("nav", "ideal")
    if nav not in NAV_SOURCES:
        raise fail("nav", f"must be one of {', '.join(NAV_SOURCES)}, got {json.dumps(nav)}")
    ranges = _ranges(obj.get("ranges", {}), fail)
    _check_nav_keys(nav, ranges, fail)
    return Campaign(
        name=title,
        description=_text(obj.get("description", ""), "description", fail),
        trajectory=trajectory,
        duration_s=(
            _trajectory_duration(trajectory, fail)
            if obj.get("duration_s") is None
            else _number(obj["duration_s"], "duration_s", fail, low=1e-3, high=3600.0)
        ),
        rate_hz=_number(obj.get("rate_hz", DEFAULT_RATE_HZ), "rate_hz", fail, low=10.0, high=5e3),
        controllers=_controllers(obj["controllers"], fail),
        draws=int(_number(obj["draws"], "draws", fail, low=1, high=MAX_DRAWS, whole=True)),
        seed=int(_number(obj["seed"], "seed", fail, low=0, high=SEED_MAX, whole=True)),
        ranges=ranges,
        udp_mission=udp_mission,
        source=json.dumps(resolved, indent=1) + "\n",
        nav=nav,
    )


def _check_nav_keys(nav: str, ranges: dict[str, Span], fail: Any) -> None:
    """The ideal path's error keys only with ``ideal``, the sensor keys only with ``ekf``."""
    if nav == "ekf":
        for key in IDEAL_NAV_KEYS:
            if ranges[key] != Span(0.0, 0.0):
                raise fail(
                    f"ranges.{key}",
                    "is the ideal navigation's error, not with nav ekf (the estimator's error"
                    " comes from the sensor keys)",
                )
        return
    for key in SENSOR_KEYS:
        default = RANGE_KEYS[key][0]
        if ranges[key] != Span(default, default):
            raise fail(
                f"ranges.{key}",
                f'draws a sensor model the estimator reads: it needs "nav": "ekf", not {nav}',
            )


def _text(value: Any, key: str, fail: Any) -> str:
    if not isinstance(value, str):
        raise fail(key, f"must be a string, got {json.dumps(value)}")
    return value


def _file_or_name(value: Any, key: str, base_dir: Path | None, fail: Any) -> str:
    """A bundled name stays a name; a relative file path is resolved against ``base_dir``."""
    text = _text(value, key, fail)
    if not text:
        raise fail(key, "must not be empty")
    looks_like_file = "/" in text or text.endswith((".json", ".plan"))
    if looks_like_file and base_dir is not None and not Path(text).is_absolute():
        return str((base_dir / text).resolve())
    return text


def _trajectory_duration(trajectory: str, fail: Any) -> float:
    """The flight length ``mars-sitl simulate`` uses: 60 s of figure8, else the end."""
    try:
        shape = resolve_trajectory(trajectory)
    except TrajectoryError as exc:
        raise fail("trajectory", str(exc)) from None
    return FIGURE_EIGHT_DURATION_S if trajectory == FIGURE_EIGHT_NAME else shape.duration_s


def _number(
    value: Any, key: str, fail: Any, *, low: float, high: float, whole: bool = False
) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise fail(key, f"must be a number, got {json.dumps(value)}")
    if not math.isfinite(value):
        raise fail(key, f"must be finite, got {value}")
    if whole and value != int(value):
        raise fail(key, f"must be a whole number, got {value}")
    if not low <= value <= high:
        raise fail(key, f"must be in [{low:g}, {high:g}], got {value:g}")
    return float(value)


def _controllers(value: Any, fail: Any) -> tuple[str, ...]:
    if not isinstance(value, list) or not value:
        raise fail("controllers", "must be a non-empty list of controller names")
    for i, c in enumerate(value):
        if c not in CONTROLLERS:
            raise fail(
                f"controllers[{i}]",
                f"unknown controller {json.dumps(c)} (known: {', '.join(CONTROLLERS)})",
            )
    if len(set(value)) != len(value):
        raise fail("controllers", "names a controller twice")
    return tuple(value)


def _ranges(value: Any, fail: Any) -> dict[str, Span]:
    if not isinstance(value, dict):
        raise fail("ranges", "must be an object of draw ranges")
    unknown = sorted(set(value) - set(RANGE_KEYS))
    if unknown:
        raise fail(f"ranges.{unknown[0]}", f"unknown key (known: {', '.join(RANGE_KEYS)})")
    spans = {}
    for key, (default, low, high, whole) in RANGE_KEYS.items():
        spans[key] = _span(value.get(key, default), f"ranges.{key}", low, high, whole, fail)
    return spans


def _span(value: Any, key: str, low: float, high: float, whole: bool, fail: Any) -> Span:
    """A number (a fixed value) or ``[low, high]`` inside the key's allowed interval."""
    ends = value if isinstance(value, list) else [value, value]
    if len(ends) != 2:
        raise fail(key, f"must be a number or [low, high], got {json.dumps(value)}")
    a, b = (_number(v, key, fail, low=low, high=high, whole=whole) for v in ends)
    if a > b:
        raise fail(key, f"low {a:g} is above high {b:g}")
    return Span(a, b)
