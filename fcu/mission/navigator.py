"""The navigator: flight modes, takeoff, hold, reposition, return, land and missions.

The FCU app calls :meth:`Navigator.update` once per control step with the navigation state and
the arming state, and gets the reference for the controller (or None on the ground), the mode,
the landed state, the mission progress and the events to report. Commands from the ground
station arrive through :meth:`Navigator.request_mode`, :meth:`Navigator.takeoff`,
:meth:`Navigator.goto`, :meth:`Navigator.set_mission` and :meth:`Navigator.set_mission_current`;
each answers None when accepted or one sentence saying why not.

Behaviour, after PX4's:

- Disarmed, a mode change is only recorded. Arming in MISSION (an unfinished mission) starts
  it, arming in TAKEOFF takes off; other recorded modes wait on the ground.
- Armed on the ground: MISSION starts the mission (a takeoff first), TAKEOFF takes off to
  NAV_TKO_ALT, HOLD, LAND and RTL are accepted and leave the vehicle where it is.
- In the air: HOLD brakes and holds, MISSION resumes at the current item, RTL climbs to
  max(altitude, NAV_RTL_ALT above home), flies home and lands, LAND descends where it is.
- OFFBOARD: the streamed setpoints (:meth:`Navigator.offboard_setpoint`) through the
  setpoint follower (fcu.mission.offboard_task); armed on the ground it takes off when a
  setpoint asks to climb, as PX4 does, and a setpoint brought down to the ground lands it
  (touchdown as any landing's). Setpoints that came before the switch are not flown.
- A landing ends at touchdown (landed detector): ``request_disarm`` is set once and the
  reference holds the ground point until the app disarms; the mode stays what it was.

- Geofence (:mod:`fcu.mission.fence`): every step in the air the position is checked
  against the uploaded fence and the GF_* limits; a breach is said once (STATUSTEXT) and acted
  on as GF_ACTION says (warn, hold, return, land). A mission is checked against the fence
  before it may replace the active one (:meth:`Navigator.check_mission`).
- A return (RTL mode, or a mission's NAV_RETURN_TO_LAUNCH) goes to the nearest of home and the
  rally points, horizontally from where its climb ends, and lands there (PX4's RTL_TYPE 0).

Yaw is ENU (rad from east, counter-clockwise) everywhere here; the app converts MAVLink's.
Time is the simulated time passed in, never the wall clock.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from fcu.guidance.reference import FlatReference
from fcu.guidance.setpoint_follower import SetpointTarget
from fcu.mission.executor import (
    CurrentChanged,
    HomeChanged,
    ItemReached,
    MissionExecutor,
    NavEvent,
    StatusText,
    return_to_launch_steps,
)
from fcu.mission.fence.checks import check_mission, violation
from fcu.mission.fence.fence_items import Fence, fence_from_items, rally_points_enu
from fcu.mission.fence.fence_params import (
    GF_ACTION_HOLD,
    GF_ACTION_LAND,
    GF_ACTION_NONE,
    GF_ACTION_RETURN,
    GF_ACTION_TERMINATE,
    GF_ACTION_WARN,
    GeofenceParams,
)
from fcu.mission.fence.monitor import Breach, FenceMonitor
from fcu.mission.flight_modes import FlightMode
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
from fcu.mission.items import MissionItem, MissionResult
from fcu.mission.landing_detector import ALT_MARGIN_M, LandingDetector
from fcu.mission.nav_params import NavParams
from fcu.mission.offboard_task import OffboardTask, follower_limits
from sim_bridge.common.fast_init import fast_init
from sim_bridge.common.geodesy import LocalTangentPlane
from sim_bridge.common.state import Vec3, VehicleState

__all__ = [
    "CurrentChanged",
    "HomeChanged",
    "ItemReached",
    "NavEvent",
    "Navigator",
    "NavigatorOutput",
    "StatusText",
]

LANDED_ON_GROUND = mavlink2.MAV_LANDED_STATE_ON_GROUND
LANDED_IN_AIR = mavlink2.MAV_LANDED_STATE_IN_AIR
LANDED_TAKEOFF = mavlink2.MAV_LANDED_STATE_TAKEOFF
LANDED_LANDING = mavlink2.MAV_LANDED_STATE_LANDING

MISSION_NO_MISSION = mavlink2.MISSION_STATE_NO_MISSION
MISSION_NOT_STARTED = mavlink2.MISSION_STATE_NOT_STARTED
MISSION_ACTIVE = mavlink2.MISSION_STATE_ACTIVE
MISSION_PAUSED = mavlink2.MISSION_STATE_PAUSED
MISSION_COMPLETE = mavlink2.MISSION_STATE_COMPLETE


# What a breach does for each GF_ACTION (PX4's numbering): the mode to enter and its words.
# PX4's 4, flight termination, would drop a helicopter without a parachute: it lands.
_BREACH_ACTIONS: dict[int, tuple[FlightMode | None, str]] = {
    GF_ACTION_WARN: (None, "warning only"),
    GF_ACTION_HOLD: (FlightMode.HOLD, "holding"),
    GF_ACTION_RETURN: (FlightMode.RTL, "returning"),
    GF_ACTION_TERMINATE: (FlightMode.LAND, "landing (no flight termination on this vehicle)"),
    GF_ACTION_LAND: (FlightMode.LAND, "landing"),
}

# An offboard reference this close to the ground (m) lands the vehicle: the control loop idles
# the rotors there (fcu.control.loop.GROUND_REF_M), and PX4 disarms a landed offboard vehicle.
OFFBOARD_GROUND_REF_M = 0.02

# Asked again in the air, these modes carry on; HOLD brakes again (it also stops a reposition).
_KEEP_WHEN_REPEATED = frozenset({FlightMode.MISSION, FlightMode.RTL, FlightMode.LAND})


@fast_init
@dataclass(frozen=True, slots=True)
class NavigatorOutput:
    """What one navigator step hands the app."""

    reference: FlatReference | None  # None: idle on the ground (idle rotors, controller reset)
    mode: FlightMode
    landed_state: int  # MAV_LANDED_STATE
    mission_seq: int  # current mission item (0 without a mission)
    mission_state: int  # MISSION_STATE
    events: tuple[NavEvent, ...]
    request_disarm: bool  # True once, at the touchdown of a landing


class Navigator:
    """Turns modes and commands into a reference, one control step at a time."""

    def __init__(
        self, params: NavParams, ltp: LocalTangentPlane, ground_alt_enu_m: float = 0.0
    ) -> None:
        self.params = params  # replaceable: the parameter server swaps the whole table
        self.ltp = ltp
        self.ground_alt_enu_m = ground_alt_enu_m
        self._mode = FlightMode.HOLD
        self._on_ground = True
        self._ground_ref: FlatReference | None = None  # after a touchdown, until disarmed
        self._plan: Plan | None = None
        self._executor: MissionExecutor | None = None
        self._last_ref: FlatReference | None = None
        self._detector = LandingDetector(ground_alt_enu_m, params.land_time_s)
        self._events: list[NavEvent] = []
        self._was_armed = False
        self.fence_params = GeofenceParams()  # replaceable, as ``params``
        self.fence_monitor = FenceMonitor()
        self.rally_points_enu: tuple[Vec3, ...] = ()
        self.home_enu_m: Vec3 = (0.0, 0.0, ground_alt_enu_m)  # where returns go (DO_SET_HOME)
        self._pos_enu_m: Vec3 | None = None  # the navigation position at the last step
        self._offboard: OffboardTask | None = None  # the task of the OFFBOARD plan
        self._offboard_target: tuple[float, SetpointTarget] | None = None  # latest, in OFFBOARD

    # -- state --------------------------------------------------------------------------------

    @property
    def mode(self) -> FlightMode:
        return self._mode

    @property
    def on_ground(self) -> bool:
        """True while idle on the ground or landed and waiting to be disarmed."""
        return self._on_ground

    @property
    def mission(self) -> tuple[MissionItem, ...]:
        return self._executor.items if self._executor is not None else ()

    # -- commands -----------------------------------------------------------------------------

    def set_mission(
        self, items: tuple[MissionItem, ...], current_seq: int, t_s: float, nav: VehicleState
    ) -> None:
        """Make ``items`` (validated) the mission; a mission in flight gives way to HOLD."""
        self._sync_params()
        flying_mission = self._mode is FlightMode.MISSION and not self._on_ground
        self._executor = (
            MissionExecutor(items, self.ltp, self.params, self.ground_alt_enu_m, current_seq)
            if items
            else None
        )
        if self._executor is not None:
            self._executor.return_destination = self.return_destination
        if flying_mission:
            self._start_plan(t_s, nav, FlightMode.HOLD, [brake_step(self.params)])
            self._events.append(
                StatusText(mavlink2.MAV_SEVERITY_WARNING, "mission replaced in flight: holding")
            )

    def set_fence(self, items: Sequence[MissionItem]) -> None:
        """Make the validated FENCE items the fence (none: no fence); a breach in progress is
        forgotten, so a new fence that the vehicle is outside of is reported at once."""
        self.fence_monitor.fence = fence_from_items(items, self.ltp) if items else Fence()
        self.fence_monitor.reset()

    def set_rally_points(self, items: Sequence[MissionItem]) -> None:
        """Make the validated RALLY items the rally points returns may go to."""
        self.rally_points_enu = rally_points_enu(items, self.ltp)

    def check_mission(self, items: Sequence[MissionItem]) -> MissionResult:
        """Does the mission's path stay inside the fence (GF_MARGIN to spare)?"""
        return check_mission(
            items,
            self.fence_monitor.fence,
            self.fence_params,
            self.ltp,
            self.home_enu_m,
            self.ground_alt_enu_m,
        )

    def arm_refusal(self) -> str | None:
        """Why arming is refused by the fence (as PX4's pre-arm check, unless GF_ACTION is 0:
        a vehicle outside its fence would breach it at lift-off), or None."""
        pos = self._pos_enu_m
        if pos is None or int(self.fence_params.action) == GF_ACTION_NONE:
            return None
        if not self.fence_monitor.active(self.fence_params):
            return None
        reason = violation(self.fence_monitor.fence, self.fence_params, pos, self.home_enu_m)
        return f"arm refused: outside the geofence ({reason})" if reason else None

    def return_destination(self, pos_enu_m: Vec3) -> Vec3:
        """Where a return from ``pos_enu_m`` lands: the horizontally nearest of home and the
        rally points (home wins a tie)."""
        best = self.home_enu_m
        best_m = math.hypot(best[0] - pos_enu_m[0], best[1] - pos_enu_m[1])
        for point in self.rally_points_enu:
            distance = math.hypot(point[0] - pos_enu_m[0], point[1] - pos_enu_m[1])
            if distance < best_m:
                best, best_m = point, distance
        return best

    def set_mission_current(self, seq: int) -> str | None:
        """Make ``seq`` the current item; None, or why not."""
        if self._executor is None:
            return "mission current refused: no mission uploaded"
        count = len(self._executor.items)
        if not 0 <= seq < count:
            return f"mission current refused: seq {seq} is outside the mission of {count} items"
        self._executor.set_current(seq)
        return None

    def reset_mission_progress(self) -> None:
        """DO_SET_MISSION_CURRENT's reset: fresh jump counters, a completed mission re-armed."""
        if self._executor is not None:
            self._executor.reset_progress()

    def request_mode(
        self, t_s: float, nav: VehicleState, mode: FlightMode, *, armed: bool
    ) -> str | None:
        """Switch to ``mode``; None, or one sentence saying why not."""
        self._sync_params()
        if mode is FlightMode.POSITION:
            return "position mode refused: this vehicle has no manual control input"
        if mode is FlightMode.MISSION and self._executor is None:
            return "mission refused: no mission uploaded"
        if not armed or self._on_ground:
            if armed and mode is FlightMode.MISSION:
                self._start_mission(t_s, nav, on_ground=True)
                return None
            if armed and mode is FlightMode.TAKEOFF:
                return self._takeoff(t_s, nav, self.params.takeoff_alt_m, None)
            self._mode = mode  # recorded; on the ground LAND and RTL have nothing to do
            self._offboard_target = None
            return None
        if mode is self._mode and mode in _KEEP_WHEN_REPEATED:
            return None  # already doing it
        if mode is FlightMode.TAKEOFF:
            return "takeoff refused: already flying"
        if mode is FlightMode.OFFBOARD:
            self._start_offboard(t_s, nav)
            return None
        if mode is FlightMode.HOLD:
            self._start_plan(t_s, nav, mode, [brake_step(self.params)])
        elif mode is FlightMode.MISSION:
            self._start_mission(t_s, nav, on_ground=False)
        elif mode is FlightMode.RTL:
            params = self.params
            steps = return_to_launch_steps(
                params, self.ground_alt_enu_m, lambda: params.speed_mps, self.return_destination
            )
            self._start_plan(t_s, nav, mode, steps)
        elif mode is FlightMode.LAND:
            self._start_plan(t_s, nav, mode, [brake_step(self.params), self._land_step()])
        return None

    def takeoff(
        self,
        t_s: float,
        nav: VehicleState,
        altitude_rel_m: float | None,
        yaw_rad: float | None,
        *,
        armed: bool,
    ) -> str | None:
        """Climb to ``altitude_rel_m`` above the ground (None: NAV_TKO_ALT), then HOLD."""
        self._sync_params()
        if not armed:
            return "takeoff refused: disarmed"
        if not self._on_ground:
            return "takeoff refused: already flying"
        altitude = self.params.takeoff_alt_m if altitude_rel_m is None else altitude_rel_m
        if not altitude > 0.0:
            return f"takeoff refused: altitude {altitude:g} m is not above the ground"
        return self._takeoff(t_s, nav, altitude, yaw_rad)

    def goto(
        self,
        t_s: float,
        nav: VehicleState,
        target_enu_m: Vec3,
        yaw_rad: float | None,
        *,
        armed: bool,
    ) -> str | None:
        """Fly to ``target_enu_m`` (DO_REPOSITION) and hold there; refused on the ground."""
        self._sync_params()
        if not armed:
            return "reposition refused: disarmed"
        if self._on_ground:
            return "reposition refused: on the ground"
        params = self.params
        target = (float(target_enu_m[0]), float(target_enu_m[1]), float(target_enu_m[2]))

        def fly(t0_s: float, ref: FlatReference) -> FlightTask:
            return goto_task(t0_s, ref, target, yaw_rad, params.speed_mps, params)

        self._start_plan(t_s, nav, FlightMode.HOLD, [brake_step(params), fly])
        return None

    def offboard_setpoint(self, t_s: float, target: SetpointTarget) -> None:
        """A valid offboard setpoint received at ``t_s``: flown in OFFBOARD, else dropped."""
        if self._mode is not FlightMode.OFFBOARD:
            return
        self._offboard_target = (t_s, target)
        task = self._offboard
        if task is not None and self._plan is not None and self._plan.task is task:
            task.follower.limits = follower_limits(self.params)
            task.push(t_s, target)

    def on_disarmed(self) -> None:
        """Disarmed: idle on the ground; the mission keeps its current item."""
        self.fence_monitor.reset()
        self._on_ground = True
        self._ground_ref = None
        self._plan = None
        self._last_ref = None
        self._detector.reset()
        self._was_armed = False
        if self._executor is not None:
            self._executor.pause()

    # -- the step -----------------------------------------------------------------------------

    def update(self, t_s: float, nav: VehicleState, *, armed: bool) -> NavigatorOutput:
        """One control step at simulated time ``t_s`` (s)."""
        self._sync_params()
        self._pos_enu_m = nav.pos_enu_m
        if not armed and (self._was_armed or self._ground_ref is not None or not self._on_ground):
            self.on_disarmed()
        if armed and not self._was_armed and self._on_ground and self._ground_ref is None:
            self._on_armed(t_s, nav)
        self._was_armed = armed
        request_disarm = False
        if self._on_ground and armed and self._mode is FlightMode.OFFBOARD:
            self._offboard_takeoff(t_s, nav)
        if self._on_ground:
            reference = self._ground_ref
            landed_state = LANDED_ON_GROUND
        else:
            breach = self.fence_monitor.check(
                t_s, nav.pos_enu_m, self.fence_params, self.home_enu_m
            )
            if breach is not None:
                self._on_breach(t_s, nav, breach)
            landed = self._detector.update(t_s, nav)
            if self._mode is FlightMode.MISSION and self._executor is not None:
                reference, events = self._executor.update(t_s, nav, landed=landed)
                self._events.extend(events)
                kind = self._executor.task_kind
                climbing = self._executor.climbing(t_s)
                touchdown = self._executor.finished
            else:
                plan = self._plan
                if plan is None:  # not reachable: every airborne mode has a plan
                    plan = self._plan = Plan(t_s, self._hold_ref(nav), [brake_step(self.params)])
                reference = plan.reference_at(t_s)
                kind = plan.kind
                arrived = plan.arrived(t_s)
                climbing = kind is TaskKind.TAKEOFF and not plan.task.arrived(t_s)
                touchdown = (kind is TaskKind.LAND and arrived and landed) or (
                    self._mode is FlightMode.OFFBOARD and landed and self._at_ground(reference)
                )
                if self._mode is FlightMode.TAKEOFF and arrived:
                    self._mode = FlightMode.HOLD
            self._last_ref = reference
            if touchdown:
                self._touchdown(reference)
                request_disarm = True
                landed_state = LANDED_ON_GROUND
            elif climbing:
                landed_state = LANDED_TAKEOFF
            elif kind is TaskKind.LAND:
                landed_state = LANDED_LANDING
            else:
                landed_state = LANDED_IN_AIR
        events = tuple(self._events)
        self._events.clear()
        if self._executor is not None:
            events = events + self._executor.take_events()
        for event in events:
            if isinstance(event, HomeChanged):
                self.home_enu_m = event.pos_enu_m
        return NavigatorOutput(
            reference=reference,
            mode=self._mode,
            landed_state=landed_state,
            mission_seq=self._executor.current_seq if self._executor is not None else 0,
            mission_state=self._mission_state(),
            events=events,
            request_disarm=request_disarm,
        )

    # -- internals ----------------------------------------------------------------------------

    def _on_breach(self, t_s: float, nav: VehicleState, breach: Breach) -> None:
        """Say the breach and act on it as GF_ACTION says (PX4's numbering)."""
        action = int(self.fence_params.action)
        if action == GF_ACTION_NONE:
            return
        mode, doing = _BREACH_ACTIONS.get(action, (FlightMode.LAND, "landing"))
        self._events.append(
            StatusText(
                mavlink2.MAV_SEVERITY_CRITICAL, f"geofence breached: {breach.reason}: {doing}"
            )
        )
        if mode is not None:
            refusal = self.request_mode(t_s, nav, mode, armed=True)
            if refusal is not None:
                self._events.append(StatusText(mavlink2.MAV_SEVERITY_CRITICAL, refusal))

    def _sync_params(self) -> None:
        self._detector.hold_s = self.params.land_time_s
        self._detector.ground_alt_enu_m = self.ground_alt_enu_m
        if self._executor is not None:
            self._executor.params = self.params
            self._executor.ground_alt_enu_m = self.ground_alt_enu_m

    def _hold_ref(self, nav: VehicleState) -> FlatReference:
        """Where a new plan starts: the last reference in the air, the vehicle on the ground."""
        if self._last_ref is not None and not self._on_ground:
            return self._last_ref
        if self._ground_ref is not None:
            return self._ground_ref
        return FlatReference.hold(nav.pos_enu_m, nav.euler_rad[2])

    def _land_step(self) -> Step:
        params, ground = self.params, self.ground_alt_enu_m
        return lambda t0_s, ref: LandTask(t0_s, ref, ground, params)

    def _start_plan(
        self, t_s: float, nav: VehicleState, mode: FlightMode, steps: Sequence[Step]
    ) -> None:
        start = self._hold_ref(nav)
        if self._mode is FlightMode.MISSION and self._executor is not None:
            self._executor.pause()
        self._mode = mode
        self._plan = Plan(t_s, start, steps)
        self._detector.reset()

    def _takeoff(
        self, t_s: float, nav: VehicleState, altitude_rel_m: float, yaw_rad: float | None
    ) -> str | None:
        params = self.params
        alt = self.ground_alt_enu_m + altitude_rel_m
        start = FlatReference.hold(nav.pos_enu_m, nav.euler_rad[2])
        self._leave_ground(start)
        self._mode = FlightMode.TAKEOFF
        self._plan = Plan(t_s, start, [lambda t0, ref: takeoff_task(t0, ref, alt, yaw_rad, params)])
        return None

    def _start_offboard(self, t_s: float, nav: VehicleState) -> None:
        """OFFBOARD in the air: follow the setpoints from the reference being flown."""
        params = self.params
        self._offboard_target = None  # PX4 flies the first setpoint after the switch

        def follow(t0_s: float, ref: FlatReference) -> OffboardTask:
            self._offboard = OffboardTask(t0_s, ref, params)
            return self._offboard

        self._start_plan(t_s, nav, FlightMode.OFFBOARD, [follow])

    def _at_ground(self, reference: FlatReference) -> bool:
        """An offboard reference that has come down to the ground (the control loop's
        GROUND_REF_M) and is not climbing: a touchdown once the landing detector agrees."""
        return (
            reference.pos_enu_m[2] - self.ground_alt_enu_m <= OFFBOARD_GROUND_REF_M
            and reference.vel_enu_mps[2] <= 0.0
        )

    def _offboard_takeoff(self, t_s: float, nav: VehicleState) -> None:
        """Armed on the ground in OFFBOARD: leave it when the setpoint asks to climb."""
        latest = self._offboard_target
        if latest is None or not latest[1].wants_climb(nav.pos_enu_m, ALT_MARGIN_M):
            return
        start = FlatReference.hold(nav.pos_enu_m, nav.euler_rad[2])
        self._leave_ground(start)
        self._start_offboard(t_s, nav)
        assert self._offboard is not None
        self._offboard.push(latest[0], latest[1])
        self._offboard_target = latest

    def _start_mission(self, t_s: float, nav: VehicleState, *, on_ground: bool) -> None:
        assert self._executor is not None
        if on_ground:
            start = FlatReference.hold(nav.pos_enu_m, nav.euler_rad[2])
            self._leave_ground(start)
        else:
            start = self._hold_ref(nav)
        self._mode = FlightMode.MISSION
        self._plan = None
        self._detector.reset()
        self._executor.start(t_s, start, on_ground=on_ground)

    def _on_armed(self, t_s: float, nav: VehicleState) -> None:
        """Arming in MISSION (unfinished) or TAKEOFF mode starts it, as PX4 does."""
        executor = self._executor
        if self._mode is FlightMode.MISSION and executor is not None and not executor.finished:
            self._start_mission(t_s, nav, on_ground=True)
        elif self._mode is FlightMode.TAKEOFF:
            self._takeoff(t_s, nav, self.params.takeoff_alt_m, None)

    def _leave_ground(self, start: FlatReference) -> None:
        self._on_ground = False
        self._ground_ref = None
        self._last_ref = start
        self._detector.reset()

    def _touchdown(self, reference: FlatReference) -> None:
        self._on_ground = True
        self._ground_ref = still(reference)
        self._plan = None
        self._events.append(StatusText(mavlink2.MAV_SEVERITY_INFO, "landed"))

    def _mission_state(self) -> int:
        executor = self._executor
        if executor is None:
            return MISSION_NO_MISSION
        if executor.finished:
            return MISSION_COMPLETE
        if self._mode is FlightMode.MISSION and executor.running:
            return MISSION_ACTIVE
        if executor.started:
            return MISSION_PAUSED
        return MISSION_NOT_STARTED
