"""OFFBOARD's messages: setpoints in, the proof of life, refusals said, the loss fallback.

SET_POSITION_TARGET_LOCAL_NED and SET_POSITION_TARGET_GLOBAL_INT are decoded by
fcu.offboard.setpoints; a valid one is proof of life (fcu.offboard.signal, wall clock) whatever
the mode, and is handed to the navigator, which flies it only in OFFBOARD. A refused one is
counted and said by STATUSTEXT (each kind at most once a second), never flown, and is no proof
of life; a global one farther than NAV_REPOS_DIST from the vehicle is refused as a
DO_REPOSITION is. SET_ATTITUDE_TARGET with an attitude and a thrust is flown as the
acceleration it asks for; with body rates, as the attitude they turn to
(fcu.offboard.body_rates). Each tick (wall clock) checks the signal in OFFBOARD: older than
COM_OF_LOSS_T, armed, the vehicle falls back (COM_OBL_RC_ACT / NAV_RCL_ACT), says so
(CRITICAL) and heartbeats the new mode at once; not while frames wait unread on a ground link
(this process was descheduled: on a loaded machine it can miss a second, and the setpoints
are there).
"""

from __future__ import annotations

import math
import select

from pymavlink.dialects.v20 import common as mavlink2

from fcu.guidance.setpoint_follower import SetpointTarget
from fcu.mission.distance_limits import reposition_refusal
from fcu.mission.flight_modes import FlightMode
from fcu.offboard.body_rates import RateIntegrator, rates_as_attitude, start_attitude
from fcu.offboard.setpoints import (
    GLOBAL_NAME,
    IGNORE_ATTITUDE,
    AttitudeSetpoint,
    GlobalIntSetpoint,
    LocalNedSetpoint,
    Refusal,
    decode_attitude,
    decode_global_int,
    decode_local_ned,
)
from fcu.offboard.signal import OffboardSignal, fallback_mode
from fcu.services.base import NodeContext
from fcu.services.heartbeat import HeartbeatService
from sim_bridge.common.geodesy import DEGE7_PER_DEG, GeoPoint
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.wire.link import UdpLink


class OffboardService:
    messages = frozenset(
        {"SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT", "SET_ATTITUDE_TARGET"}
    )

    def __init__(
        self, node: NodeContext, signal: OffboardSignal, heartbeat: HeartbeatService
    ) -> None:
        self._node = node
        self.signal = signal
        self._heartbeat = heartbeat
        self._rates = RateIntegrator()

    def handle(self, link: UdpLink, msg: mavlink2.MAVLink_message, now_s: float) -> None:
        del link
        node = self._node
        kind = msg.get_type()
        if kind == "SET_ATTITUDE_TARGET":
            gravity = node.params.table(VehicleParams).gravity_mps2
            setpoint: AttitudeSetpoint | Refusal = AttitudeSetpoint(
                msg.type_mask,
                (msg.q[0], msg.q[1], msg.q[2], msg.q[3]),
                (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate),
                msg.thrust,
            )
            if msg.type_mask & IGNORE_ATTITUDE:  # body rates: the attitude they turn to
                flying = node.nav_out.reference if node.nav_out is not None else None
                start = start_attitude(flying, node.nav, gravity)
                tilt_max = math.atan(node.navigator.params.accel_mps2 / gravity)
                setpoint = rates_as_attitude(setpoint, self._rates, node.t_s, start, tilt_max)
            decoded = (
                setpoint
                if isinstance(setpoint, Refusal)
                else decode_attitude(setpoint, gravity, node.fcu_params.hover_thrust)
            )
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            euler = node.nav.euler_rad if node.nav is not None else (0.0, 0.0, 0.0)
            decoded = decode_local_ned(
                LocalNedSetpoint(
                    msg.coordinate_frame,
                    msg.type_mask,
                    (msg.x, msg.y, msg.z),
                    (msg.vx, msg.vy, msg.vz),
                    (msg.afx, msg.afy, msg.afz),
                    msg.yaw,
                    msg.yaw_rate,
                ),
                euler,
            )
        else:
            decoded = decode_global_int(
                GlobalIntSetpoint(
                    msg.coordinate_frame,
                    msg.type_mask,
                    msg.lat_int,
                    msg.lon_int,
                    msg.alt,
                    (msg.vx, msg.vy, msg.vz),
                    (msg.afx, msg.afy, msg.afz),
                    msg.yaw,
                    msg.yaw_rate,
                ),
                node.navigator.ltp,
                node.navigator.ground_alt_enu_m,
            )
            if not isinstance(decoded, Refusal):
                decoded = self._within_reach(decoded, msg.lat_int, msg.lon_int)
        if isinstance(decoded, Refusal):
            self._refuse(decoded, now_s)
            return
        self.signal.accept(now_s)
        node.navigator.offboard_setpoint(node.t_s, decoded)

    def _within_reach(
        self, target: SetpointTarget, lat_e7: int, lon_e7: int
    ) -> SetpointTarget | Refusal:
        """A global setpoint's position (``lat_e7``, ``lon_e7``, degE7) no farther than
        NAV_REPOS_DIST from the vehicle, along the sphere: the limit a DO_REPOSITION has (PX4
        has none: coordinates meant for another planet would send the vehicle thousands of
        kilometres across this one)."""
        node = self._node
        if target.pos_enu_m is None or node.nav is None:
            return target
        too_far = reposition_refusal(
            GeoPoint(lat_e7 / DEGE7_PER_DEG, lon_e7 / DEGE7_PER_DEG, 0.0),
            node.navigator.ltp.to_geo(node.nav.pos_enu_m),
            node.navigator.params.reposition_dist_max_m,
            what=GLOBAL_NAME,
        )
        return target if too_far is None else Refusal("distance", too_far)

    def _refuse(self, refusal: Refusal, now_s: float) -> None:
        if self.signal.refused[refusal.kind] == 0 and self._node.flight_log is not None:
            self._node.flight_log.event(self._node.t_s, "offboard_refused", text=refusal.text)
        if self.signal.refuse(refusal.kind, now_s):
            count = self.signal.refused[refusal.kind]
            self._node.status(mavlink2.MAV_SEVERITY_CRITICAL, f"{refusal.text} ({count} so far)")

    def _ground_data_waiting(self) -> bool:
        """Frames from a ground link wait unread: the silence is this process's own."""
        ready, _, _ = select.select(list(self._node.links.ground()), [], [], 0.0)
        return bool(ready)

    def tick(self, now_s: float) -> None:
        node = self._node
        if node.navigator.mode is not FlightMode.OFFBOARD or not node.commander.armed:
            return
        timeout_s = node.fcu_params.offboard_loss_s
        if self.signal.available(now_s, timeout_s) or node.nav is None:
            return
        if self._ground_data_waiting():
            return  # this process was descheduled: the setpoints wait unread in the socket
        params = node.fcu_params
        mode = fallback_mode(params.offboard_loss_action, params.manual_loss_action)
        age = self.signal.age_s(now_s)
        self.signal.losses += 1
        refusal = node.navigator.request_mode(node.t_s, node.nav, mode, armed=True)
        since = "no setpoint yet" if age is None else f"last setpoint {age:.2f} s ago"
        if node.flight_log is not None:
            node.flight_log.event(
                node.t_s, "failsafe", text=f"offboard signal lost ({since}): {mode.px4_name}"
            )
        node.status(
            mavlink2.MAV_SEVERITY_CRITICAL,
            f"failsafe: offboard signal lost ({since}), {mode.px4_name}"
            + (f" refused: {refusal}" if refusal else ""),
        )
        if refusal is not None and node.navigator.mode is FlightMode.OFFBOARD:
            # never stay in OFFBOARD without setpoints: hold where the reference stops
            node.navigator.request_mode(node.t_s, node.nav, FlightMode.HOLD, armed=True)
        self._heartbeat.send_now(now_s)
