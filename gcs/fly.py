"""``fly``: upload a mission (and a gust profile), start it, follow it to touchdown.

The sequence a ground-station operator runs by hand, as one function over a :class:`GcsLink`:
wait for the vehicle, refuse an invalid mission file before anything is sent, upload the gust
profile to the simulator over MAVLink FTP, upload the mission, MISSION_START (which arms and
takes off, as PX4), then follow MISSION_ITEM_REACHED, the heartbeat and EXTENDED_SYS_STATE
until the vehicle has flown, landed and disarmed. Every wait has a wall-clock bound; a vehicle
that falls silent for :data:`SILENCE_TIMEOUT_S` ends the flight with a sentence saying so.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

from fcu.mission.flight_modes import FlightMode
from gcs.commands import heartbeat_armed, heartbeat_mode, start_mission
from gcs.ftp_client import upload_gust_profile
from gcs.link import SIM_COMPONENT_ID, GcsError, GcsLink, GcsTimeoutError
from gcs.mission_client import upload_plan
from gcs.mission_files import MissionFile
from sim_bridge.wire.telemetry_names import TYPE_MASK_ALL_VALID

LANDING_COMMANDS = (mavlink2.MAV_CMD_NAV_LAND, mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH)
DEFAULT_MISSION_PATH = Path(__file__).resolve().parent / "missions" / "jezero_survey.plan"
SILENCE_TIMEOUT_S = 5.0  # the FCU heartbeats at 1 Hz and streams position at 50 Hz
DEFAULT_FLIGHT_TIMEOUT_S = 900.0  # wall clock; a 15-minute mission at --speed 1
ON_GROUND = mavlink2.MAV_LANDED_STATE_ON_GROUND
IN_AIR = (mavlink2.MAV_LANDED_STATE_IN_AIR, mavlink2.MAV_LANDED_STATE_TAKEOFF)

Say = Callable[[str], None]


@dataclass(frozen=True, slots=True)
class FlightOutcome:
    """What the ground station saw of one mission flight."""

    mission_items_total: int
    mission_items_reached: int
    reached_seqs: tuple[int, ...]
    landed: bool
    flew: bool
    wall_time_s: float
    gust_status: str | None
    statustexts: tuple[str, ...]
    tracking_rmse_telemetry_m: float | None

    @property
    def completed(self) -> bool:
        """Every item reached and the vehicle down and disarmed."""
        return self.landed and self.mission_items_reached == self.mission_items_total


@dataclass(slots=True)
class TelemetryTracking:
    """Tracking error seen from the ground: LOCAL_POSITION_NED against the FCU's reference
    POSITION_TARGET_LOCAL_NED of the same ``time_boot_ms`` (the same control step), while a
    reference is flown (type_mask 0). Navigation position, so it includes navigation error;
    the log-based report of ``mars-sitl fly`` uses the simulator's truth instead."""

    KINDS = ("LOCAL_POSITION_NED", "POSITION_TARGET_LOCAL_NED")
    PENDING = 64  # unmatched samples kept per kind (50 Hz each: ~1 s)

    positions: dict[int, tuple[float, float, float]] = field(default_factory=dict)
    targets: dict[int, tuple[float, float, float]] = field(default_factory=dict)
    sum_sq_m2: float = 0.0
    samples: int = 0

    def note(self, msg: mavlink2.MAVLink_message) -> None:
        if msg.get_type() == "LOCAL_POSITION_NED":
            mine, other = self.positions, self.targets
        elif msg.type_mask == TYPE_MASK_ALL_VALID:
            mine, other = self.targets, self.positions
        else:
            return
        t = msg.time_boot_ms
        point = (msg.x, msg.y, msg.z)
        match = other.pop(t, None)
        if match is None:
            mine[t] = point
            if len(mine) > self.PENDING:
                del mine[next(iter(mine))]
            return
        self.sum_sq_m2 += math.dist(point, match) ** 2
        self.samples += 1

    def rmse_m(self) -> float | None:
        return math.sqrt(self.sum_sq_m2 / self.samples) if self.samples else None


@dataclass(slots=True)
class _FlightWatch:
    """Follows one flight from the messages the vehicle sends (pure)."""

    total: int
    reached: list[int]
    armed: bool = False
    mode: FlightMode | None = None
    landed_state: int | None = None
    flew: bool = False
    landed: bool = False
    last_heard_s: float = 0.0
    tracking: TelemetryTracking = field(default_factory=lambda: TelemetryTracking())

    def note(self, msg: mavlink2.MAVLink_message, now_s: float) -> list[str]:
        """Update from ``msg``; returns the lines worth telling the operator."""
        if msg.get_srcComponent() != 1:
            return []
        self.last_heard_s = now_s
        kind = msg.get_type()
        said: list[str] = []
        if kind in TelemetryTracking.KINDS:
            self.tracking.note(msg)
        elif kind == "HEARTBEAT" and msg.type != mavlink2.MAV_TYPE_GCS:
            armed = heartbeat_armed(msg)
            mode = heartbeat_mode(msg)
            if armed != self.armed:
                said.append("armed" if armed else "disarmed")
            if mode != self.mode and mode is not None:
                said.append(f"mode {mode.display_name}")
            self.armed, self.mode = armed, mode
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state
            if msg.landed_state in IN_AIR and not self.flew:
                self.flew = True
                said.append("airborne")
        elif kind == "MISSION_ITEM_REACHED" and msg.seq not in self.reached:
            self.reached.append(msg.seq)
            said.append(f"item {msg.seq} reached ({len(self.reached)}/{self.total})")
        if self.flew and not self.armed and self.landed_state == ON_GROUND and not self.landed:
            self.landed = True
            said.append("landed and disarmed")
        return said


def fly_mission(
    link: GcsLink,
    mission: MissionFile,
    *,
    gusts: Path | None = None,
    say: Say = print,
    timeout_s: float = DEFAULT_FLIGHT_TIMEOUT_S,
    abort: Callable[[], str | None] = lambda: None,
) -> FlightOutcome:
    """Fly ``mission`` (already checked) and return what happened.

    ``abort`` is polled between messages; a sentence from it (e.g. "the simulator died")
    ends the flight with a :class:`GcsError`.
    """
    start = time.monotonic()
    link.wait_vehicle()
    gust_status = None
    if gusts is not None:
        link.wait_component(SIM_COMPONENT_ID)
        result = upload_gust_profile(link, gusts)
        gust_status = result.summary()
        say(f"gusts: {gust_status}")
    total = len(flown_items(mission))
    upload_plan(
        link,
        mission.items,
        mission.fence,
        mission.rally,
        progress=_progress(say, "mission upload"),
    )
    say(f"mission uploaded: {len(mission.items)} items")
    watch = _FlightWatch(total=total, reached=[], last_heard_s=time.monotonic())
    link.wait_armable()
    start_mission(link)
    say("mission started")
    deadline = start + timeout_s
    while not watch.landed:
        reason = abort()
        if reason is not None:
            raise GcsError(f"the flight stopped: {reason}")
        now = time.monotonic()
        if now > deadline:
            raise GcsTimeoutError(
                f"the mission did not finish within {timeout_s:g} s of wall time "
                f"({len(watch.reached)}/{total} items reached, mode "
                f"{watch.mode.display_name if watch.mode else 'unknown'})"
            )
        if now - watch.last_heard_s > SILENCE_TIMEOUT_S:
            raise GcsTimeoutError(
                f"the vehicle fell silent for {now - watch.last_heard_s:.1f} s "
                f"({len(watch.reached)}/{total} items reached)"
            )
        msg = link.receive(0.2)
        if msg is not None:
            for line in watch.note(msg, time.monotonic()):
                say(line)
    return FlightOutcome(
        mission_items_total=total,
        mission_items_reached=len(watch.reached),
        reached_seqs=tuple(sorted(watch.reached)),
        landed=watch.landed,
        flew=watch.flew,
        wall_time_s=time.monotonic() - start,
        gust_status=gust_status,
        statustexts=tuple(link.view.statustexts),
        tracking_rmse_telemetry_m=watch.tracking.rmse_m(),
    )


def flown_items(mission: MissionFile) -> tuple[int, ...]:
    """The items the FCU reports reached: navigation items up to the first landing.

    DO items (DO_CHANGE_SPEED, DO_JUMP ...) get no MISSION_ITEM_REACHED, as in PX4, and items
    after a landing are not flown (the vehicle is on the ground).
    """
    seqs = []
    for item in mission.items:
        if item.command > mavlink2.MAV_CMD_NAV_LAST:  # a condition or DO command
            continue
        seqs.append(item.seq)
        if item.command in LANDING_COMMANDS:
            break
    return tuple(seqs)


def _progress(say: Say, what: str) -> Callable[[int, int], None]:
    """A progress callback that reports at most every 25 % (the caller says when it is done)."""
    shown = [-1]

    def report(done: int, total: int) -> None:
        quarter = 4 * done // max(total, 1)
        if quarter > shown[0]:
            shown[0] = quarter
            if done < total:
                say(f"{what}: {done}/{total}")

    return report
