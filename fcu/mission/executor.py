"""The mission executor: flies a validated mission item by item (pure core, simulated time).

Supported items (``fcu.mission.items.SUPPORTED_COMMANDS``):

- NAV_TAKEOFF: climb at the current position to z (param4 yaw); with a position (x or y
  non-zero, or a local frame) then fly there at that altitude.
- NAV_WAYPOINT: fly to the point; param1 hold time (s), param2 acceptance radius (m, 0 means
  NAV_ACC_RAD), param4 yaw (deg, NED, clockwise from north; NaN keeps the heading).
- NAV_LOITER_TIME: fly to the point and stay param1 seconds.
- NAV_LAND: with a position fly there at the current altitude, then land; without one (x == y
  == 0 in a global frame) land where the vehicle is.
- NAV_RETURN_TO_LAUNCH: climb to max(current, NAV_RTL_ALT above home), fly home, land.
- DO_CHANGE_SPEED: param2 cruise speed (m/s) for the following legs; -1 no change, -2 back to
  NAV_SPEED.
- DO_JUMP: go to item param1, param2 times (counted per jump item), then carry on.
- NAV_LOITER_UNLIM: fly to the point and stay there until another mode or item is chosen.
- NAV_LOITER_TURNS: fly to the circle of radius |param3| about the point (positive:
  clockwise), fly param1 turns on it (:mod:`fcu.mission.orbit`), reached back at its entry.
- NAV_DELAY: stay where the vehicle is for param1 seconds.
- CONDITION_YAW: turn in place to param1 deg (param4 1: by param1 deg, param3 the direction:
  1 clockwise, -1 counter-clockwise, 0 the short way), at most at param2 deg/s.
- DO_SET_ROI_LOCATION / DO_SET_ROI_NONE: the legs that follow end facing the point (the
  vehicle has no gimbal: it yaws), until the ROI is cleared; it overrides a waypoint's yaw.
- DO_SET_HOME: param1 1 the point below the vehicle, 0 the item's position becomes home
  (:class:`HomeChanged`), where returns go; the local frame's origin stays at launch.

An item is *reached* when its trajectory has arrived and the navigation position is within the
acceptance radius (3D) of its point; only then :class:`ItemReached` is reported and the hold
time starts. A landing (NAV_LAND, NAV_RETURN_TO_LAUNCH, or the landing after the last item) is
reached at touchdown, as the landed detector reports it; the mission is then complete. Items
after a landing item are not flown: the vehicle is on the ground.

Coordinates: frames 3/6 (global, altitude above home), 0/5 (global, altitude above the Mars
sphere), 1 LOCAL_NED (x/y metres x 1e4 north/east of home, z metres down), 2 MISSION (no
position). Every position becomes world ENU around home with the given tangent plane.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum

from pymavlink.dialects.v20 import common as mavlink2

from fcu.guidance.reference import FlatReference
from fcu.mission.flight_tasks import (
    FlightTask,
    LandTask,
    Plan,
    Step,
    TaskKind,
    brake_step,
    goto_task,
    still,
    takeoff_task,
)
from fcu.mission.items import GLOBAL_FRAMES, MissionItem
from fcu.mission.nav_params import NavParams
from fcu.mission.orbit import orbit_task, turn_steps
from sim_bridge.common.frames import euler_ned_frd_to_enu_flu
from sim_bridge.common.geodesy import GeoPoint, LocalTangentPlane
from sim_bridge.common.state import Vec3, VehicleState

LOCAL_NED_PER_M = 10_000  # MISSION_ITEM_INT x/y in LOCAL_NED are metres x 1e4
# DO items run back to back within one step; more than this many in a row without a navigation
# item is a DO_JUMP loop that would never fly anywhere.
MAX_DO_ITEMS_IN_A_ROW = 10_000

_TAKEOFF = mavlink2.MAV_CMD_NAV_TAKEOFF
_WAYPOINT = mavlink2.MAV_CMD_NAV_WAYPOINT
_LOITER_TIME = mavlink2.MAV_CMD_NAV_LOITER_TIME
_LAND = mavlink2.MAV_CMD_NAV_LAND
_RTL = mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH
_CHANGE_SPEED = mavlink2.MAV_CMD_DO_CHANGE_SPEED
_JUMP = mavlink2.MAV_CMD_DO_JUMP
_LOITER_UNLIM = mavlink2.MAV_CMD_NAV_LOITER_UNLIM
_LOITER_TURNS = mavlink2.MAV_CMD_NAV_LOITER_TURNS
_DELAY = mavlink2.MAV_CMD_NAV_DELAY
_CONDITION_YAW = mavlink2.MAV_CMD_CONDITION_YAW
_ROI = mavlink2.MAV_CMD_DO_SET_ROI_LOCATION
_ROI_NONE = mavlink2.MAV_CMD_DO_SET_ROI_NONE
_SET_HOME = mavlink2.MAV_CMD_DO_SET_HOME
_NAV_COMMANDS = frozenset(
    {
        _TAKEOFF,
        _WAYPOINT,
        _LOITER_TIME,
        _LAND,
        _RTL,
        _LOITER_UNLIM,
        _LOITER_TURNS,
        _DELAY,
        _CONDITION_YAW,
    }
)
# Nearer than this (m) to the ROI horizontally, a bearing to it means nothing: yaw is kept.
ROI_MIN_DISTANCE_M = 1.0
_SPEED_NO_CHANGE = -1.0
_SPEED_DEFAULT = -2.0


@dataclass(frozen=True, slots=True)
class ItemReached:
    """Mission item ``seq`` has been reached (MISSION_ITEM_REACHED)."""

    seq: int


@dataclass(frozen=True, slots=True)
class CurrentChanged:
    """The current mission item is now ``seq`` (MISSION_CURRENT)."""

    seq: int


@dataclass(frozen=True, slots=True)
class StatusText:
    """A sentence for the operator (STATUSTEXT); ``severity`` is a MAV_SEVERITY."""

    severity: int
    text: str


@dataclass(frozen=True, slots=True)
class HomeChanged:
    """DO_SET_HOME: home (where returns go) is now ``pos_enu_m``, on the ground."""

    pos_enu_m: Vec3


NavEvent = ItemReached | CurrentChanged | StatusText | HomeChanged


def home_destination(pos_enu_m: Vec3) -> Vec3:
    """The default return destination: home at the ENU origin, whatever the position."""
    del pos_enu_m
    return (0.0, 0.0, 0.0)


def yaw_enu_from_mission_deg(yaw_ned_deg: float) -> float | None:
    """ENU yaw (rad) of a MAVLink yaw in degrees (NED, clockwise from north); NaN gives None."""
    if not math.isfinite(yaw_ned_deg):
        return None
    return euler_ned_frd_to_enu_flu((0.0, 0.0, math.radians(yaw_ned_deg)))[2]


def has_position(item: MissionItem) -> bool:
    """True if the item names a horizontal position (x == y == 0 in a global frame: 'here')."""
    if item.frame == mavlink2.MAV_FRAME_MISSION:
        return False
    return item.frame not in GLOBAL_FRAMES or item.x != 0 or item.y != 0


def item_position_enu(item: MissionItem, ltp: LocalTangentPlane) -> Vec3 | None:
    """World ENU position (m) of a positional item, None in frame MISSION."""
    frame = item.frame
    if frame == mavlink2.MAV_FRAME_LOCAL_NED:
        return (item.y / LOCAL_NED_PER_M, item.x / LOCAL_NED_PER_M, -item.z)
    if frame in GLOBAL_FRAMES:
        return ltp.to_enu(GeoPoint(item.lat_deg, item.lon_deg, _altitude_msl(item, ltp)))
    return None


def item_goal_enu(item: MissionItem, ltp: LocalTangentPlane, here_enu_m: Vec3) -> Vec3:
    """Where a positional item takes the vehicle from ``here_enu_m``: its position, at the
    altitude flown at (above the sphere) when it gives none (NaN, a global frame); here in
    frame MISSION."""
    if item.frame in GLOBAL_FRAMES and math.isnan(item.z):
        alt_m = ltp.to_geo(here_enu_m).alt_m
        return ltp.to_enu(GeoPoint(item.lat_deg, item.lon_deg, alt_m))
    return item_position_enu(item, ltp) or here_enu_m


def item_altitude_enu(item: MissionItem, ltp: LocalTangentPlane, here_enu_m: Vec3) -> float:
    """ENU z (m) of the item's altitude above the horizontal position ``here_enu_m`` (the
    altitude of ``here_enu_m`` itself for an item without one, NaN in a global frame)."""
    frame = item.frame
    if frame == mavlink2.MAV_FRAME_LOCAL_NED:
        return -item.z
    if math.isnan(item.z):
        return here_enu_m[2]
    here = ltp.to_geo(here_enu_m)
    return ltp.to_enu(GeoPoint(here.lat_deg, here.lon_deg, _altitude_msl(item, ltp)))[2]


def _altitude_msl(item: MissionItem, ltp: LocalTangentPlane) -> float:
    """Altitude above the Mars sphere (m) of a global-frame item."""
    relative = item.frame in (
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    )
    return ltp.home.alt_m + item.z if relative else item.z


class _Phase(Enum):
    IDLE = "idle"  # not started, or paused
    CLIMB = "climb"  # the takeoff inserted before a mission started on the ground
    GO = "go"  # flying to the current item's point
    HOLD = "hold"  # reached; waiting out the hold time
    LAND = "land"  # descending; ends at touchdown
    DONE = "done"


@dataclass(frozen=True, slots=True)
class _Target:
    """Where the current item goes and when it counts as reached."""

    pos_enu_m: Vec3
    radius_m: float
    hold_s: float


class MissionExecutor:
    """Runs one mission. ``params`` may be replaced between steps (parameter server).

    The navigator calls :meth:`start` to begin or resume, :meth:`update` every control step
    while the mission flies, :meth:`pause` when another mode takes over.
    """

    def __init__(
        self,
        items: Sequence[MissionItem],
        ltp: LocalTangentPlane,
        params: NavParams,
        ground_alt_enu_m: float = 0.0,
        current_seq: int = 0,
    ) -> None:
        if not items:
            raise ValueError("a mission executor needs at least one item")
        self.items = tuple(items)
        self.ltp = ltp
        self.params = params
        self.ground_alt_enu_m = ground_alt_enu_m
        self.current_seq = current_seq if 0 <= current_seq < len(self.items) else 0
        self.started = False  # flown at least once since upload (or restart)
        self.finished = False
        self._speed_mps: float | None = None  # DO_CHANGE_SPEED; None follows NAV_SPEED
        self._jumps_done: dict[int, int] = {}
        self._phase = _Phase.IDLE
        self._plan: Plan | None = None
        self._target: _Target | None = None
        self._reached_at_s = 0.0
        self._item_of_phase: int | None = None  # the item a GO/HOLD/LAND phase belongs to
        self._replan = False
        self._events: list[NavEvent] = []
        self.last_reference: FlatReference | None = None
        self._roi_enu_m: Vec3 | None = None  # DO_SET_ROI_LOCATION in force
        # where a return goes from a position (the navigator's: home or the nearest rally)
        self.return_destination: Callable[[Vec3], Vec3] = home_destination

    # -- state --------------------------------------------------------------------------------

    @property
    def speed_mps(self) -> float:
        """Cruise speed of the next leg (m/s)."""
        return self._speed_mps if self._speed_mps is not None else self.params.speed_mps

    @property
    def task_kind(self) -> TaskKind | None:
        """Kind of the task flying now, None when idle or done."""
        return self._plan.kind if self._plan is not None else None

    def climbing(self, t_s: float) -> bool:
        """True while a takeoff climb is under way (MAV_LANDED_STATE_TAKEOFF)."""
        plan = self._plan
        return plan is not None and plan.kind is TaskKind.TAKEOFF and not plan.task.arrived(t_s)

    @property
    def running(self) -> bool:
        return self._phase not in (_Phase.IDLE, _Phase.DONE)

    def restart(self) -> None:
        """Back to the first item with fresh jump counters and speed, as after an upload."""
        self.current_seq = 0
        self.started = False
        self.finished = False
        self._speed_mps = None
        self._jumps_done.clear()
        self._roi_enu_m = None
        self._phase = _Phase.IDLE
        self._plan = None

    @property
    def roi_enu_m(self) -> Vec3 | None:
        """The region of interest in force (DO_SET_ROI_LOCATION), None without one."""
        return self._roi_enu_m

    def reset_progress(self) -> None:
        """Fresh jump counters, and a completed mission becomes flyable again (current kept)."""
        self._jumps_done.clear()
        self.finished = False
        if self._phase is _Phase.DONE:
            self._phase = _Phase.IDLE

    def set_current(self, seq: int) -> None:
        """Make ``seq`` the current item; a running mission turns to it at the next step."""
        if not 0 <= seq < len(self.items):
            raise ValueError(f"seq {seq} is outside the mission of {len(self.items)} items")
        self.finished = False
        if self._phase is _Phase.DONE:
            self._phase = _Phase.IDLE
        if seq != self.current_seq:
            self.current_seq = seq
            self._events.append(CurrentChanged(seq))
        if self.running:
            self._replan = True

    def pause(self) -> None:
        """Another mode takes over; the current item stays current."""
        if self._phase is not _Phase.DONE:
            self._phase = _Phase.IDLE
        self._plan = None

    # -- flying -------------------------------------------------------------------------------

    def start(self, t_s: float, start: FlatReference, *, on_ground: bool) -> None:
        """Begin or resume at the current item from the reference ``start`` (braked first).

        On the ground a takeoff to max(NAV_TKO_ALT, the first navigation item's altitude) is
        flown first unless that item is a takeoff.
        """
        if self.finished:
            self.restart()
        self.started = True
        self._replan = False
        self.last_reference = start
        first = self._run_do_items(t_s, start)
        if first is None:
            return
        item = self.items[first]
        if on_ground and item.command != _TAKEOFF:
            alt = self.ground_alt_enu_m + self.params.takeoff_alt_m
            if item.command in (_WAYPOINT, _LOITER_TIME):
                alt = max(alt, item_altitude_enu(item, self.ltp, start.pos_enu_m))
            self._phase = _Phase.CLIMB
            self._plan = Plan(
                t_s,
                start,
                (lambda t0, ref: takeoff_task(t0, ref, alt, None, self.params),),
            )
            return
        self._begin_item(t_s, start)

    def update(
        self, t_s: float, nav: VehicleState, *, landed: bool
    ) -> tuple[FlatReference, tuple[NavEvent, ...]]:
        """The reference at ``t_s`` and what happened; ``landed`` from the landed detector."""
        if self._replan and self.running:
            self._replan = False
            self._begin_item(t_s, self._reference_now(t_s))
        if self._plan is None:
            ref = self._reference_now(t_s)
            return ref, self.take_events()
        ref = self._plan.reference_at(t_s)
        phase = self._phase
        if phase is _Phase.CLIMB and self._plan.arrived(t_s):
            self._begin_item(t_s, still(ref))
        elif phase is _Phase.GO and self._plan.arrived(t_s) and self._within_target(nav):
            self._events.append(ItemReached(self.current_seq))
            self._phase = _Phase.HOLD
            self._reached_at_s = t_s
        if self._phase is _Phase.HOLD and self._target is not None:
            if t_s - self._reached_at_s >= self._target.hold_s:
                self._advance(t_s, still(ref))
        elif (
            self._phase is _Phase.LAND
            and self._plan is not None
            and self._plan.arrived(t_s)
            and landed
        ):
            if self._item_of_phase is not None:
                self._events.append(ItemReached(self._item_of_phase))
            self._finish()
        if self._plan is not None:
            ref = self._plan.reference_at(t_s)
        self.last_reference = ref
        return ref, self.take_events()

    # -- internals ----------------------------------------------------------------------------

    def take_events(self) -> tuple[NavEvent, ...]:
        """The events queued since the last call (``update`` returns them too)."""
        events = tuple(self._events)
        self._events.clear()
        return events

    def _reference_now(self, t_s: float) -> FlatReference:
        if self._plan is not None:
            return self._plan.reference_at(t_s)
        if self.last_reference is None:
            raise RuntimeError("the mission has not been started")
        return still(self.last_reference)

    def _within_target(self, nav: VehicleState) -> bool:
        if self._target is None:
            return True
        p, q = nav.pos_enu_m, self._target.pos_enu_m
        return math.dist(p, q) <= self._target.radius_m

    def _set_current(self, seq: int) -> None:
        if seq != self.current_seq:
            self.current_seq = seq
            self._events.append(CurrentChanged(seq))

    def _advance(self, t_s: float, start: FlatReference) -> None:
        """Go on after the current item: the next one, or the landing after the last."""
        if self.current_seq + 1 >= len(self.items):
            self._land_at_end(t_s, start)
            return
        self._set_current(self.current_seq + 1)
        self._begin_item(t_s, start)

    def _run_do_items(self, t_s: float, start: FlatReference) -> int | None:
        """Execute DO items from the current one on; the first navigation item's seq, or None
        when the mission ran out (the landing after the end has then begun from ``start``)."""
        for _ in range(MAX_DO_ITEMS_IN_A_ROW):
            if self.current_seq >= len(self.items):
                self.current_seq = len(self.items) - 1
                self._land_at_end(t_s, start)
                return None
            item = self.items[self.current_seq]
            if item.command in _NAV_COMMANDS:
                return self.current_seq
            if item.command == _CHANGE_SPEED:
                self._change_speed(item.param2)
                next_seq = self.current_seq + 1
            elif item.command == _ROI:
                self._roi_enu_m = item_position_enu(item, self.ltp)
                next_seq = self.current_seq + 1
            elif item.command == _ROI_NONE:
                self._roi_enu_m = None
                next_seq = self.current_seq + 1
            elif item.command == _SET_HOME:
                self._set_home(item, start)
                next_seq = self.current_seq + 1
            elif item.command == _JUMP:
                done = self._jumps_done.get(item.seq, 0)
                if done < int(item.param2):
                    self._jumps_done[item.seq] = done + 1
                    next_seq = int(item.param1)
                else:
                    next_seq = self.current_seq + 1
            else:  # validate_mission admits no other command
                next_seq = self.current_seq + 1
            if next_seq >= len(self.items):
                self._land_at_end(t_s, start)
                return None
            self._set_current(next_seq)
        self._events.append(
            StatusText(
                mavlink2.MAV_SEVERITY_ERROR,
                f"mission stopped: {MAX_DO_ITEMS_IN_A_ROW} jump or speed items in a row",
            )
        )
        self._land_at_end(t_s, start)
        return None

    def _set_home(self, item: MissionItem, start: FlatReference) -> None:
        here = start.pos_enu_m
        point = here if item.param1 == 1.0 else item_position_enu(item, self.ltp) or here
        home = (point[0], point[1], self.ground_alt_enu_m)
        self._events.append(HomeChanged(home))
        self._events.append(
            StatusText(
                mavlink2.MAV_SEVERITY_INFO,
                f"home set by item {item.seq}: {home[0]:.1f} m east, {home[1]:.1f} m north",
            )
        )

    def _facing(self, goal_enu_m: Vec3, yaw_rad: float | None) -> float | None:
        """The yaw to end a leg at ``goal_enu_m`` with: facing the ROI if one is in force
        (and not right below it), else ``yaw_rad``."""
        roi = self._roi_enu_m
        if roi is None:
            return yaw_rad
        east, north = roi[0] - goal_enu_m[0], roi[1] - goal_enu_m[1]
        if math.hypot(east, north) < ROI_MIN_DISTANCE_M:
            return yaw_rad
        return math.atan2(north, east)

    def _change_speed(self, speed_mps: float) -> None:
        if speed_mps == _SPEED_NO_CHANGE:
            return
        if speed_mps == _SPEED_DEFAULT:
            self._speed_mps = None
            return
        if speed_mps > 0.0:
            self._speed_mps = speed_mps

    def _begin_item(self, t_s: float, start: FlatReference) -> None:
        """Run DO items, then build the plan of the navigation item they lead to."""
        self.last_reference = start
        seq = self._run_do_items(t_s, start)
        if seq is None:
            return
        item = self.items[seq]
        params = self.params
        brake = brake_step(params)
        here = start.pos_enu_m
        self._item_of_phase = seq
        yaw = yaw_enu_from_mission_deg(item.param4)
        if item.command == _TAKEOFF:
            alt = item_altitude_enu(item, self.ltp, here)
            target = item_position_enu(item, self.ltp) if has_position(item) else None
            xy = (here[0], here[1]) if target is None else (target[0], target[1])
            goal = (xy[0], xy[1], alt)
            self._go(
                t_s,
                start,
                (
                    brake,
                    lambda t0, ref: takeoff_task(t0, ref, alt, yaw, params),
                    lambda t0, ref: goto_task(t0, ref, goal, None, self.speed_mps, params),
                ),
                _Target(goal, params.acceptance_radius_m, 0.0),
            )
        elif item.command in (_WAYPOINT, _LOITER_TIME, _LOITER_UNLIM):
            goal = item_goal_enu(item, self.ltp, here)
            hold = max(item.param1, 0.0)
            if item.command == _WAYPOINT:
                radius = item.param2 if item.param2 > 0.0 else params.acceptance_radius_m
            elif item.command == _LOITER_TIME:
                radius, yaw = params.acceptance_radius_m, None
            else:
                radius, hold = params.acceptance_radius_m, math.inf
            yaw = self._facing(goal, yaw)
            self._go(
                t_s,
                start,
                (brake, lambda t0, ref: goto_task(t0, ref, goal, yaw, self.speed_mps, params)),
                _Target(goal, radius, hold),
            )
        elif item.command == _LOITER_TURNS:
            self._loiter_turns(t_s, start, item)
        elif item.command == _DELAY:
            # anywhere the brake stops counts: the delay is a wait, not a place
            facing = self._facing(here, None)
            steps = [brake]
            if facing is not None:
                steps.append(
                    lambda t0, ref: goto_task(
                        t0, ref, ref.pos_enu_m, facing, self.speed_mps, params
                    )
                )
            self._go(t_s, start, steps, _Target(here, math.inf, max(item.param1, 0.0)))
        elif item.command == _CONDITION_YAW:
            self._go(
                t_s,
                start,
                [brake, *turn_steps(item.params(), params)],
                _Target(here, math.inf, 0.0),
            )
        elif item.command == _LAND:
            steps: list[Step] = [brake]
            if has_position(item):
                point = item_goal_enu(item, self.ltp, here)
                steps.append(
                    lambda t0, ref: goto_task(
                        t0, ref, (point[0], point[1], ref.pos_enu_m[2]), yaw, self.speed_mps, params
                    )
                )
            steps.append(self._land_step())
            self._land(t_s, start, steps, seq)
        elif item.command == _RTL:
            self._land(t_s, start, self.return_steps(), seq)

    def _loiter_turns(self, t_s: float, start: FlatReference, item: MissionItem) -> None:
        params = self.params
        here = start.pos_enu_m
        centre = item_goal_enu(item, self.ltp, here)
        radius = abs(item.param3)
        clockwise = item.param3 >= 0.0
        if radius <= params.acceptance_radius_m or item.param1 == 0.0:
            entry = centre  # no circle to fly: the point itself
        else:
            entry = (centre[0] + radius, centre[1], centre[2])
        yaw = self._facing(entry, None)
        steps: list[Step] = [
            brake_step(params),
            lambda t0, ref: goto_task(t0, ref, entry, yaw, self.speed_mps, params),
        ]
        if entry is not centre:
            steps.append(
                lambda t0, ref: orbit_task(
                    t0, ref, centre, item.param1, clockwise, self.speed_mps, params
                )
            )
        # reached where the circles end (the entry point, or near it for a fraction of a turn)
        self._go(t_s, start, steps, _Target(entry, math.inf, 0.0))

    def return_steps(self) -> list[Step]:
        """The steps of a return at the mission's cruise speed."""
        return return_to_launch_steps(
            self.params, self.ground_alt_enu_m, lambda: self.speed_mps, self.return_destination
        )

    def _land_step(self) -> Step:
        ground = self.ground_alt_enu_m
        return lambda t0, ref: LandTask(t0, ref, ground, self.params)

    def _go(self, t_s: float, start: FlatReference, steps: Sequence[Step], target: _Target) -> None:
        self._phase = _Phase.GO
        self._target = target
        self._plan = Plan(t_s, start, steps)

    def _land(
        self, t_s: float, start: FlatReference, steps: Sequence[Step], seq: int | None
    ) -> None:
        self._phase = _Phase.LAND
        self._target = None
        self._item_of_phase = seq
        self._plan = Plan(t_s, start, steps)

    def _land_at_end(self, t_s: float, start: FlatReference) -> None:
        """After the last item: land where the vehicle is."""
        self._land(t_s, start, (brake_step(self.params), self._land_step()), None)

    def _finish(self) -> None:
        self._phase = _Phase.DONE
        self.finished = True
        self._events.append(StatusText(mavlink2.MAV_SEVERITY_INFO, "mission complete"))


def return_to_launch_steps(
    params: NavParams,
    ground_alt_enu_m: float,
    speed_mps: Callable[[], float],
    destination: Callable[[Vec3], Vec3] = home_destination,
) -> list[Step]:
    """Brake, climb to max(current, NAV_RTL_ALT above home), fly to the destination at that
    altitude, land.

    ``destination`` gives where to land from the position the climb ended at (home, the ENU
    origin, by default; the navigator's picks the nearest rally point); ``speed_mps`` gives
    the cruise speed when each leg is planned.
    """

    def climb(t0_s: float, ref: FlatReference) -> FlightTask:
        x, y, z = ref.pos_enu_m
        alt = max(z, params.rtl_alt_m)
        return goto_task(t0_s, ref, (x, y, alt), None, speed_mps(), params)

    def home(t0_s: float, ref: FlatReference) -> FlightTask:
        east, north, _ = destination(ref.pos_enu_m)
        return goto_task(t0_s, ref, (east, north, ref.pos_enu_m[2]), None, speed_mps(), params)

    def land(t0_s: float, ref: FlatReference) -> FlightTask:
        return LandTask(t0_s, ref, ground_alt_enu_m, params)

    return [brake_step(params), climb, home, land]
