"""``mars-gcs monitor``: a live one-screen status of the vehicle.

:class:`StatusBoard` is the pure part: it keeps the latest of the messages it shows and renders
them as text. Tracking error is the distance between the position the FCU reports
(LOCAL_POSITION_NED) and its active reference (POSITION_TARGET_LOCAL_NED, every field valid
while a reference is flown), both NED; the disturbance estimate is the FCU's FESO output
(DEBUG_FLOAT_ARRAY ``FESO_DIST``, NED m/s^2); link quality is the share of the frames lost on
the way (the gaps in each sender's MAVLink sequence numbers, counted by pymavlink) and the FCU's
own ``SYS_STATUS.drop_rate_comm``.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from typing import TextIO

from pymavlink.dialects.v20 import common as mavlink2

from gcs.commands import heartbeat_armed, heartbeat_mode
from gcs.link import AUTOPILOT_COMPONENT_ID, GcsLink, Message
from sim_bridge.wire.telemetry_names import FESO_DEBUG_NAME, TYPE_MASK_ALL_VALID

REFRESH_S = 0.5
STALE_S = 3.0  # a value older than this is shown as stale: the stream stopped

_LANDED = {
    mavlink2.MAV_LANDED_STATE_UNDEFINED: "undefined",
    mavlink2.MAV_LANDED_STATE_ON_GROUND: "on ground",
    mavlink2.MAV_LANDED_STATE_IN_AIR: "in air",
    mavlink2.MAV_LANDED_STATE_TAKEOFF: "taking off",
    mavlink2.MAV_LANDED_STATE_LANDING: "landing",
}


@dataclass
class StatusBoard:
    """The latest shown values, updated message by message (pure)."""

    latest: dict[str, tuple[float, Message]] = field(default_factory=dict)
    last_text: str = ""
    reached: int | None = None

    def note(self, msg: Message, now_s: float) -> None:
        if msg.get_srcComponent() != AUTOPILOT_COMPONENT_ID:
            return
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.type == mavlink2.MAV_TYPE_GCS:
            return
        if kind == "DEBUG_FLOAT_ARRAY" and msg.name != FESO_DEBUG_NAME:
            return
        if kind == "STATUSTEXT":
            self.last_text = msg.text
        elif kind == "MISSION_ITEM_REACHED":
            self.reached = msg.seq
        self.latest[kind] = (now_s, msg)

    def _get(self, kind: str, now_s: float) -> Message | None:
        entry = self.latest.get(kind)
        if entry is None or now_s - entry[0] > STALE_S:
            return None
        return entry[1]

    def tracking_error_m(self, now_s: float) -> float | None:
        pos = self._get("LOCAL_POSITION_NED", now_s)
        target = self._get("POSITION_TARGET_LOCAL_NED", now_s)
        if pos is None or target is None or target.type_mask != TYPE_MASK_ALL_VALID:
            return None
        return math.dist((pos.x, pos.y, pos.z), (target.x, target.y, target.z))

    def render(self, now_s: float, loss_pct: float) -> str:
        hb = self._get("HEARTBEAT", now_s)
        if hb is None:
            head = "vehicle: no heartbeat"
        else:
            mode = heartbeat_mode(hb)
            head = (
                f"vehicle {hb.get_srcSystem()}: {'ARMED' if heartbeat_armed(hb) else 'disarmed'}"
                f", mode {mode.display_name if mode else f'unknown ({hb.custom_mode:#x})'}"
            )
        ext = self._get("EXTENDED_SYS_STATE", now_s)
        if ext is not None:
            head += f", {_LANDED.get(ext.landed_state, str(ext.landed_state))}"
        lines = [head]
        pos = self._get("LOCAL_POSITION_NED", now_s)
        if pos is None:
            lines.append("position: none")
        else:
            lines.append(
                f"position NED   {pos.x:8.2f} {pos.y:8.2f} {pos.z:8.2f} m"
                f"   velocity {math.hypot(pos.vx, pos.vy, pos.vz):5.2f} m/s"
            )
        current = self._get("MISSION_CURRENT", now_s)
        item = "none" if current is None else f"{current.seq}"
        if current is not None and getattr(current, "total", 0):
            item += f" of {current.total}"
        reached = "none" if self.reached is None else str(self.reached)
        lines.append(f"mission item   {item}   last reached {reached}")
        err = self.tracking_error_m(now_s)
        lines.append(
            "tracking error "
            + ("no reference" if err is None else f"{1e3 * err:8.1f} mm (to the FCU reference)")
        )
        dist = self._get("DEBUG_FLOAT_ARRAY", now_s)
        if dist is None:
            lines.append("disturbance    no estimate")
        else:
            d = dist.data[:3]
            lines.append(f"disturbance    {d[0]:7.3f} {d[1]:7.3f} {d[2]:7.3f} m/s^2 NED (FESO)")
        status = self._get("SYS_STATUS", now_s)
        drop = "n/a" if status is None else f"{status.drop_rate_comm / 100:.1f} %"
        lines.append(f"link           {loss_pct:.1f} % frames lost to us, FCU drop rate {drop}")
        lines.append(f"last message   {self.last_text}")
        return "\n".join(lines)


def loss_percent(link: GcsLink) -> float:
    """Share of the frames lost on the way to us: pymavlink's ``packet_loss()``, the gaps in
    each sender's (system, component) sequence numbers over the frames received plus those
    gaps, summed over the senders heard on this link, as QGroundControl and MAVProxy count."""
    return float(link.conn.packet_loss())


def run_monitor(link: GcsLink, duration_s: float | None = None, out: TextIO = sys.stdout) -> int:
    """Show the board until Ctrl-C or ``duration_s`` (wall seconds); redraws in place on a tty."""
    board = StatusBoard()
    link.listeners.append(lambda m: board.note(m, time.monotonic()))
    link.wait_vehicle()
    start = time.monotonic()
    tty = out.isatty()
    while duration_s is None or time.monotonic() - start < duration_s:
        until = time.monotonic() + REFRESH_S
        while time.monotonic() < until:
            link.receive(until - time.monotonic())
        screen = board.render(time.monotonic(), loss_percent(link))
        if tty:
            out.write("\x1b[H\x1b[2J" + screen + "\n")
        else:
            out.write(screen + "\n\n")
        out.flush()
    return 0
