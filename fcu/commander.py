"""The command protocol's meaning: COMMAND_LONG / COMMAND_INT in, a MAV_RESULT out (pure).

Every command gets exactly one result (mavlink-protocol.md §2.3): ACCEPTED, DENIED or
TEMPORARILY_REJECTED with a sentence saying why (sent as STATUSTEXT), UNSUPPORTED for
commands this vehicle does not implement. Unset parameters arrive as NaN from MAVSDK (§2.3)
and mean "current"/"default" wherever common.xml allows it.

The commander owns the armed state; flight behaviour belongs to the navigator, rates to the
stream scheduler, the mission to the mission server. The MAVLink module sends the ACK, the
STATUSTEXT and the messages listed in :attr:`CommandOutcome.send`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from fcu.mission.distance_limits import reposition_refusal
from fcu.mission.flight_modes import FlightMode, decode_main_sub
from fcu.mission.navigator import Navigator
from fcu.mission.protocol import MissionServer
from fcu.telemetry.streams import StreamScheduler
from sim_bridge.common.frames import euler_ned_frd_to_enu_flu
from sim_bridge.common.geodesy import DEGE7_PER_DEG, GeoPoint, LocalTangentPlane
from sim_bridge.common.state import Vec3, VehicleState

FORCE_MAGIC = 21196  # COMPONENT_ARM_DISARM p2: override checks / disarm in flight (§2.4)
AUTOPILOT_VERSION_ID = mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION
HOME_POSITION_ID = mavlink2.MAVLINK_MSG_ID_HOME_POSITION
MESSAGE_INTERVAL_ID = mavlink2.MAVLINK_MSG_ID_MESSAGE_INTERVAL
HEARTBEAT_ID = mavlink2.MAVLINK_MSG_ID_HEARTBEAT
_UINT16_MAX = 0xFFFF  # a message id field

ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
DENIED = mavlink2.MAV_RESULT_DENIED
TEMPORARILY_REJECTED = mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
UNSUPPORTED = mavlink2.MAV_RESULT_UNSUPPORTED
FAILED = mavlink2.MAV_RESULT_FAILED

_GLOBAL_ABSOLUTE_FRAMES = frozenset({mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_FRAME_GLOBAL_INT})
_GLOBAL_RELATIVE_FRAMES = frozenset(
    {mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
)


@dataclass(frozen=True, slots=True)
class CommandRequest:
    """A decoded COMMAND_LONG (``frame`` None) or COMMAND_INT (x/y are degE7 integers)."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int | None = None

    @property
    def is_int(self) -> bool:
        return self.frame is not None


@dataclass(frozen=True, slots=True)
class SendMessage:
    """A message the MAVLink module must send after the ACK: id and its request param."""

    message_id: int
    param: float = math.nan


@dataclass(frozen=True, slots=True)
class CommandOutcome:
    result: int
    text: str | None = None  # why it was refused (STATUSTEXT), or an event worth reporting
    send: tuple[SendMessage, ...] = ()


@dataclass(frozen=True, slots=True)
class ArmCheck:
    """What arming needs: a navigation solution and the simulator in lockstep."""

    nav_ok: bool
    sim_ok: bool
    nav_reason: str = ""  # why the navigation is not ready (the estimator's reason)

    def refusal(self) -> str | None:
        if not self.nav_ok:
            return f"arm refused: {self.nav_reason or 'no navigation'}"
        if not self.sim_ok:
            return "arm refused: no simulator data"
        return None


def yaw_ned_rad_to_enu_rad(yaw_ned_rad: float) -> float | None:
    """A MAVLink yaw in rad (NED, from north clockwise) as ENU rad; NaN -> None ("current")."""
    if not math.isfinite(yaw_ned_rad):
        return None
    return euler_ned_frd_to_enu_flu((0.0, 0.0, yaw_ned_rad))[2]


def yaw_ned_deg_to_enu_rad(yaw_ned_deg: float) -> float | None:
    """The same for a yaw in degrees (NAV_TAKEOFF's param4)."""
    return yaw_ned_rad_to_enu_rad(math.radians(yaw_ned_deg))


class Commander:
    """Dispatches commands; owns the armed state."""

    def __init__(
        self,
        navigator: Navigator,
        missions: MissionServer,
        streams: StreamScheduler,
        ltp: LocalTangentPlane,
        arm_check: Callable[[], ArmCheck],
        offboard_available: Callable[[], bool] = lambda: False,
    ) -> None:
        self.navigator = navigator
        # a valid offboard setpoint younger than COM_OF_LOSS_T (fcu.offboard.signal)
        self.offboard_available = offboard_available
        self.missions = missions
        self.streams = streams
        self.ltp = ltp
        self.arm_check = arm_check
        self.armed = False
        self.rejected = 0  # commands answered with anything but ACCEPTED
        self._handlers: dict[int, Callable[[float, VehicleState, CommandRequest], CommandOutcome]]
        self._handlers = {
            mavlink2.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            mavlink2.MAV_CMD_NAV_TAKEOFF: self._takeoff,
            mavlink2.MAV_CMD_NAV_LAND: self._mode_command(FlightMode.LAND),
            mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH: self._mode_command(FlightMode.RTL),
            mavlink2.MAV_CMD_MISSION_START: self._mission_start,
            mavlink2.MAV_CMD_DO_SET_MODE: self._set_mode,
            mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT: self._set_mission_current,
            mavlink2.MAV_CMD_DO_REPOSITION: self._reposition,
            mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_message_interval,
            mavlink2.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._request_capabilities,
        }

    def handle(self, t_s: float, nav: VehicleState, request: CommandRequest) -> CommandOutcome:
        """The outcome of one command at simulated time ``t_s`` with navigation ``nav``."""
        handler = self._handlers.get(request.command)
        outcome = CommandOutcome(UNSUPPORTED) if handler is None else handler(t_s, nav, request)
        if outcome.result != ACCEPTED:
            self.rejected += 1
        return outcome

    # ---- arming -------------------------------------------------------------------------

    def arm(self, force: bool = False) -> str | None:
        """Arm unless a check refuses (``force`` skips the checks, as PX4's 21196)."""
        if self.armed:
            return None
        if not force:
            refusal = self.arm_check().refusal() or self.navigator.arm_refusal()
            if refusal:
                return refusal
        self.armed = True
        return None

    def _offboard_unavailable(self) -> bool:
        """Arming in OFFBOARD without its signal (PX4's "No offboard signal"), unless armed."""
        return (
            not self.armed
            and self.navigator.mode is FlightMode.OFFBOARD
            and not self.offboard_available()
        )

    def disarm(self) -> None:
        if self.armed:
            self.armed = False
            self.navigator.on_disarmed()

    def _arm_disarm(self, t_s: float, nav: VehicleState, req: CommandRequest) -> CommandOutcome:
        del t_s, nav
        p1, p2 = req.params[0], req.params[1]
        force = p2 == FORCE_MAGIC
        if p1 == 1.0:
            if self._offboard_unavailable():
                return CommandOutcome(TEMPORARILY_REJECTED, "arm refused: no offboard signal")
            refusal = self.arm(force)
            return CommandOutcome(DENIED, refusal) if refusal else CommandOutcome(ACCEPTED)
        if p1 == 0.0:
            if self.armed and not self.navigator.on_ground and not force:
                return CommandOutcome(DENIED, "disarm refused: in air (force with 21196)")
            self.disarm()
            return CommandOutcome(ACCEPTED)
        return CommandOutcome(DENIED, f"arm/disarm refused: param1 {p1:g} is not 0 or 1")

    # ---- flight -------------------------------------------------------------------------

    def _takeoff(self, t_s: float, nav: VehicleState, req: CommandRequest) -> CommandOutcome:
        if not self.armed:
            return CommandOutcome(TEMPORARILY_REJECTED, "takeoff refused: disarmed")
        altitude = req.params[6]
        if math.isfinite(altitude) and altitude <= 0.0:
            return CommandOutcome(DENIED, f"takeoff refused: altitude {altitude:g} m <= 0")
        refusal = self.navigator.takeoff(
            t_s,
            nav,
            altitude if math.isfinite(altitude) else None,
            yaw_ned_deg_to_enu_rad(req.params[3]),
            armed=self.armed,
        )
        return _from_refusal(refusal)

    def _mode_command(
        self, mode: FlightMode
    ) -> Callable[[float, VehicleState, CommandRequest], CommandOutcome]:
        def handler(t_s: float, nav: VehicleState, req: CommandRequest) -> CommandOutcome:
            del req
            return _from_refusal(self.navigator.request_mode(t_s, nav, mode, armed=self.armed))

        return handler

    def _mission_start(self, t_s: float, nav: VehicleState, req: CommandRequest) -> CommandOutcome:
        count = len(self.missions.mission)
        if count == 0:
            return CommandOutcome(DENIED, "mission start refused: no mission uploaded")
        first = req.params[0]
        use_first = math.isfinite(first) and first != -1.0
        if use_first and (first != int(first) or not 0 <= first < count):
            return CommandOutcome(
                DENIED, f"mission start refused: first item {first:g} not in 0..{count - 1}"
            )
        # PX4 arms on MISSION_START (§2.4) so that one command starts a flight
        refusal = self.arm()
        if refusal:
            return CommandOutcome(DENIED, refusal)
        if use_first:
            refusal = self._set_current(int(first))
            if refusal:
                return CommandOutcome(DENIED, refusal)
        return _from_refusal(
            self.navigator.request_mode(t_s, nav, FlightMode.MISSION, armed=self.armed)
        )

    def _set_mode(self, t_s: float, nav: VehicleState, req: CommandRequest) -> CommandOutcome:
        base, main, sub = req.params[0], req.params[1], req.params[2]
        if not (math.isfinite(base) and int(base) & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return CommandOutcome(
                UNSUPPORTED, "set mode refused: only custom modes (PX4 layout) are supported"
            )
        mode = decode_main_sub(main, sub)
        if mode is None:
            return CommandOutcome(DENIED, f"set mode refused: mode {main:g}.{sub:g} unsupported")
        if mode is FlightMode.MISSION and not self.missions.mission:
            return CommandOutcome(DENIED, "mission refused: no mission uploaded")
        if mode is FlightMode.OFFBOARD and self.armed and not self.offboard_available():
            # PX4: disarmed the switch is always accepted; armed it needs the signal
            return CommandOutcome(TEMPORARILY_REJECTED, "offboard refused: no offboard signal")
        return _from_refusal(self.navigator.request_mode(t_s, nav, mode, armed=self.armed))

    def _set_mission_current(
        self, t_s: float, nav: VehicleState, req: CommandRequest
    ) -> CommandOutcome:
        """p1 the item (-1 keeps it), p2 = 1 resets jump counters and a completed mission.

        common.xml: an out-of-range item (also: no mission at all) is ``FAILED``.
        """
        del t_s, nav
        seq, reset = req.params[0], req.params[1]
        count = len(self.missions.mission)
        if count == 0:
            return CommandOutcome(FAILED, "mission set current refused: no mission uploaded")
        keep = not math.isfinite(seq) or seq == -1.0
        if not keep and (seq != int(seq) or not 0 <= seq < count):
            return CommandOutcome(
                FAILED, f"mission set current refused: seq {seq:g} not in 0..{count - 1}"
            )
        if reset == 1.0:
            self.navigator.reset_mission_progress()
        if keep:
            return CommandOutcome(ACCEPTED)
        return _from_refusal(self._set_current(int(seq)))

    def _set_current(self, seq: int) -> str | None:
        refusal = self.navigator.set_mission_current(seq)
        if refusal is None:
            self.missions.current_seq = seq
        return refusal

    def _reposition(self, t_s: float, nav: VehicleState, req: CommandRequest) -> CommandOutcome:
        if not self.armed:
            return CommandOutcome(TEMPORARILY_REJECTED, "reposition refused: disarmed")
        target = self._position_target(nav, req)
        if isinstance(target, str):
            return CommandOutcome(DENIED, target)
        # DO_REPOSITION's yaw is in radians (PX4 and MAVSDK), NED like every wire angle
        refusal = self.navigator.goto(
            t_s, nav, target, yaw_ned_rad_to_enu_rad(req.params[3]), armed=self.armed
        )
        return _from_refusal(refusal)

    def _position_target(self, nav: VehicleState, req: CommandRequest) -> Vec3 | str:
        """DO_REPOSITION's p5/p6/p7 as ENU; NaN (or 0/0 in COMMAND_INT) keeps the current."""
        p5, p6, alt = req.params[4], req.params[5], req.params[6]
        here = nav.pos_enu_m
        frame = req.frame if req.frame is not None else mavlink2.MAV_FRAME_GLOBAL
        if frame not in _GLOBAL_ABSOLUTE_FRAMES | _GLOBAL_RELATIVE_FRAMES:
            return f"reposition refused: frame {frame} unsupported"
        if req.is_int:
            keep_xy = p5 == 0 and p6 == 0
            lat, lon = p5 / DEGE7_PER_DEG, p6 / DEGE7_PER_DEG
        else:
            keep_xy = not (math.isfinite(p5) and math.isfinite(p6))
            lat, lon = p5, p6
        if keep_xy:
            east, north = here[0], here[1]
        else:
            try:
                east, north, _ = self.ltp.to_enu(GeoPoint(lat, lon, self.ltp.home.alt_m))
            except ValueError as exc:
                return f"reposition refused: {exc}"
            limit_m = self.navigator.params.reposition_dist_max_m
            too_far = reposition_refusal(GeoPoint(lat, lon, 0.0), self.ltp.to_geo(here), limit_m)
            if too_far is not None:
                return too_far
        if not math.isfinite(alt):
            up = here[2]
        elif frame in _GLOBAL_RELATIVE_FRAMES:
            up = alt
        else:
            up = alt - self.ltp.home.alt_m
        return (east, north, up)

    # ---- messages -----------------------------------------------------------------------

    def _set_message_interval(
        self, t_s: float, nav: VehicleState, req: CommandRequest
    ) -> CommandOutcome:
        del t_s, nav
        # the scheduler checks the id and the interval (NaN, negative ...) and answers
        message_id, interval_us = req.params[0], req.params[1]
        result = self.streams.set_interval(message_id, interval_us)
        if result != DENIED:
            return CommandOutcome(result)
        if not math.isfinite(interval_us):
            return CommandOutcome(DENIED, "message interval refused: interval is not a number")
        return CommandOutcome(
            DENIED, f"message interval refused: {interval_us:g} us for message {message_id:g}"
        )

    def _request_message(
        self, t_s: float, nav: VehicleState, req: CommandRequest
    ) -> CommandOutcome:
        del t_s, nav
        message_id = req.params[0]
        if not (math.isfinite(message_id) and message_id == int(message_id)):
            return CommandOutcome(DENIED, f"request message refused: id {message_id!r}")
        wanted = int(message_id)
        if wanted in (AUTOPILOT_VERSION_ID, HOME_POSITION_ID, HEARTBEAT_ID) or (
            wanted in self.streams.message_ids
        ):
            return CommandOutcome(ACCEPTED, send=(SendMessage(wanted),))
        if wanted == MESSAGE_INTERVAL_ID:
            # param2 names the message whose interval is asked: a uint16 id on the wire
            about = req.params[1]
            if not (math.isfinite(about) and about == int(about) and 0 <= about <= _UINT16_MAX):
                return CommandOutcome(
                    DENIED, f"request message refused: interval of message id {about!r}"
                )
            return CommandOutcome(ACCEPTED, send=(SendMessage(wanted, about),))
        return CommandOutcome(UNSUPPORTED)

    def _request_capabilities(
        self, t_s: float, nav: VehicleState, req: CommandRequest
    ) -> CommandOutcome:
        del t_s, nav
        if req.params[0] != 1.0:
            return CommandOutcome(ACCEPTED)  # param1 0: "do not send"
        return CommandOutcome(ACCEPTED, send=(SendMessage(AUTOPILOT_VERSION_ID),))


def _from_refusal(refusal: str | None) -> CommandOutcome:
    """A navigator answer: None is ACCEPTED; a refusal is DENIED (the states a vehicle leaves
    by itself, disarmed, are checked here first and answered TEMPORARILY_REJECTED)."""
    if refusal is None:
        return CommandOutcome(ACCEPTED)
    return CommandOutcome(DENIED, refusal)
