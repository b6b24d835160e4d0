"""``mars-gcs offboard FILE.csv``: stream a trajectory file in OFFBOARD mode, report the error.

The file has the column layout of MAVSDK-Python's ``offboard_from_csv`` example: a header row
naming ``t`` (s), ``px, py, pz`` (m, local NED), ``vx, vy, vz`` (m/s, NED) and ``ax, ay, az``
(m/s^2, NED); an optional ``yaw`` column (deg, NED heading, as MAVSDK's setpoints take it);
any other column (the example's ``mode``) is ignored. Times start at 0 or later and increase.

The flight, as MAVSDK's Offboard plugin flies it: the first row is streamed as proof of life,
then OFFBOARD is asked for (MAV_CMD_DO_SET_MODE, main mode 6), the vehicle armed if it is not,
and the rows are streamed as SET_POSITION_TARGET_LOCAL_NED with position, velocity and
acceleration (and yaw when the file has it) at ``rate_hz`` of wall time, linearly interpolated
between rows. At the end the vehicle is put in Hold. The tracking error is the distance from
each LOCAL_POSITION_NED the vehicle sends while the trajectory streams to the trajectory at the
moment it arrives (so it includes the link's latency, a few milliseconds).
"""

from __future__ import annotations

import bisect
import csv
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

from fcu.mission.flight_modes import FlightMode
from gcs import commands
from gcs.link import GcsError, GcsLink

DEFAULT_RATE_HZ = 20.0  # MAVSDK's Offboard plugin resends its setpoint every 50 ms
PROOF_OF_LIFE_S = 0.3  # streamed before the switch: several setpoints, far under COM_OF_LOSS_T
MASK_PVA_YAW = 2048  # position, velocity, acceleration and yaw (yaw rate ignored)
MASK_PVA = 2048 | 1024  # the same without yaw
REQUIRED = ("t", "px", "py", "pz", "vx", "vy", "vz", "ax", "ay", "az")

Say = Callable[[str], None]
Vec3 = tuple[float, float, float]


class TrajectoryFileError(ValueError):
    """The trajectory file cannot be flown; the message names the file, row and column."""


@dataclass(frozen=True, slots=True)
class TrajectoryRow:
    t_s: float
    pos_ned_m: Vec3
    vel_ned_mps: Vec3
    acc_ned_mps2: Vec3
    yaw_deg: float | None


def load_trajectory_csv(path: Path) -> tuple[TrajectoryRow, ...]:
    """The rows of ``path``; TrajectoryFileError for an unreadable or invalid file."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise TrajectoryFileError(f"{path}: cannot read it ({exc})") from None
    reader = csv.DictReader(text.splitlines())
    columns = [c.strip() for c in (reader.fieldnames or [])]
    missing = [c for c in REQUIRED if c not in columns]
    if missing:
        raise TrajectoryFileError(f"{path}: no column {', '.join(missing)} in the header")
    reader.fieldnames = columns
    has_yaw = "yaw" in columns
    rows: list[TrajectoryRow] = []
    for line, record in enumerate(reader, start=2):
        values: dict[str, float] = {}
        for name in (*REQUIRED, *(("yaw",) if has_yaw else ())):
            raw = record.get(name)
            try:
                value = float(raw) if raw is not None else math.nan
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise TrajectoryFileError(f"{path}: row {line}, {name} is not a number: {raw!r}")
            values[name] = value
        t = values["t"]
        if t < 0.0 or (rows and t <= rows[-1].t_s):
            raise TrajectoryFileError(f"{path}: row {line}, t {t:g} s does not increase from 0")
        rows.append(
            TrajectoryRow(
                t,
                (values["px"], values["py"], values["pz"]),
                (values["vx"], values["vy"], values["vz"]),
                (values["ax"], values["ay"], values["az"]),
                values["yaw"] if has_yaw else None,
            )
        )
    if not rows:
        raise TrajectoryFileError(f"{path}: no rows")
    return tuple(rows)


def _lerp(a: Vec3, b: Vec3, k: float) -> Vec3:
    return (a[0] + k * (b[0] - a[0]), a[1] + k * (b[1] - a[1]), a[2] + k * (b[2] - a[2]))


def sample(rows: tuple[TrajectoryRow, ...], t_s: float) -> TrajectoryRow:
    """The trajectory at ``t_s``, interpolated linearly; held at its ends."""
    times = [row.t_s for row in rows]
    i = bisect.bisect_right(times, t_s)
    if i == 0:
        return rows[0]
    if i == len(rows):
        return rows[-1]
    a, b = rows[i - 1], rows[i]
    k = (t_s - a.t_s) / (b.t_s - a.t_s)
    yaw = None
    if a.yaw_deg is not None and b.yaw_deg is not None:
        yaw = a.yaw_deg + k * math.remainder(b.yaw_deg - a.yaw_deg, 360.0)
    return TrajectoryRow(
        t_s,
        _lerp(a.pos_ned_m, b.pos_ned_m, k),
        _lerp(a.vel_ned_mps, b.vel_ned_mps, k),
        _lerp(a.acc_ned_mps2, b.acc_ned_mps2, k),
        yaw,
    )


def send_setpoint(link: GcsLink, row: TrajectoryRow, time_boot_ms: int) -> None:
    """One SET_POSITION_TARGET_LOCAL_NED (frame LOCAL_NED) with the row's p, v, a (and yaw)."""
    system, component = link.target
    yaw = math.radians(row.yaw_deg) if row.yaw_deg is not None else 0.0
    link.mav.set_position_target_local_ned_send(
        time_boot_ms & 0xFFFFFFFF,
        system,
        component,
        mavlink2.MAV_FRAME_LOCAL_NED,
        MASK_PVA_YAW if row.yaw_deg is not None else MASK_PVA,
        *row.pos_ned_m,
        *row.vel_ned_mps,
        *row.acc_ned_mps2,
        yaw,
        0.0,
    )


@dataclass(frozen=True, slots=True)
class OffboardOutcome:
    duration_s: float  # wall time the trajectory streamed
    setpoints: int
    samples: int  # LOCAL_POSITION_NED compared
    rmse_m: float | None
    max_error_m: float | None

    def summary(self) -> str:
        if self.rmse_m is None or self.max_error_m is None:
            error = "no position received to compare"
        else:
            error = (
                f"tracking error RMS {self.rmse_m:.3f} m, max {self.max_error_m:.3f} m"
                f" over {self.samples} positions"
            )
        return f"streamed {self.setpoints} setpoints in {self.duration_s:.1f} s; {error}"


def _stream_for(link: GcsLink, row: TrajectoryRow, duration_s: float, period_s: float) -> int:
    sent = 0
    end = time.monotonic() + duration_s
    while True:
        send_setpoint(link, row, 0)
        sent += 1
        remaining = end - time.monotonic()
        if remaining <= 0:
            return sent
        _listen(link, min(period_s, remaining))


def _listen(link: GcsLink, duration_s: float) -> list[mavlink2.MAVLink_message]:
    """Every message of the next ``duration_s`` (wall time)."""
    got = []
    deadline = time.monotonic() + duration_s
    while (remaining := deadline - time.monotonic()) > 0:
        msg = link.receive(remaining)
        if msg is not None:
            got.append(msg)
    return got


def fly_offboard(
    link: GcsLink,
    rows: tuple[TrajectoryRow, ...],
    *,
    rate_hz: float = DEFAULT_RATE_HZ,
    say: Say = lambda text: None,
) -> OffboardOutcome:
    """Switch to OFFBOARD, arm if needed, stream ``rows``, hold; the tracking error."""
    period = 1.0 / rate_hz
    heartbeat = link.view.latest.get("HEARTBEAT")
    if heartbeat is None or not commands.heartbeat_armed(heartbeat):
        link.wait_armable()
    _stream_for(link, rows[0], PROOF_OF_LIFE_S, period)
    say("offboard: switching to OFFBOARD")
    commands.set_mode(link, FlightMode.OFFBOARD)
    heartbeat = link.view.latest.get("HEARTBEAT")
    if heartbeat is None or not commands.heartbeat_armed(heartbeat):
        send_setpoint(link, rows[0], 0)
        say("offboard: arming")
        commands.send_command(link, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0)
    say(f"offboard: streaming {rows[-1].t_s:g} s of trajectory at {rate_hz:g} Hz")
    squares = 0.0
    worst = 0.0
    samples = 0
    sent = 0
    start = time.monotonic()
    next_send = start
    end = start + rows[-1].t_s
    while (now := time.monotonic()) <= end:
        if now >= next_send:
            send_setpoint(link, sample(rows, now - start), round(1e3 * (now - start)))
            sent += 1
            next_send += period
            if next_send < now:  # fell behind (a descheduled process): no burst to catch up
                next_send = now + period
        msg = link.receive(max(0.0, min(next_send, end) - time.monotonic()))
        if msg is None or msg.get_type() != "LOCAL_POSITION_NED" or msg.get_srcComponent() != 1:
            continue
        here = sample(rows, time.monotonic() - start).pos_ned_m
        error = math.dist((msg.x, msg.y, msg.z), here)
        squares += error * error
        worst = max(worst, error)
        samples += 1
    duration = time.monotonic() - start
    say("offboard: trajectory done, holding")
    try:
        commands.hold(link)
    except GcsError as exc:
        raise GcsError(f"the trajectory was flown but Hold was refused: {exc}") from None
    return OffboardOutcome(
        duration,
        sent,
        samples,
        math.sqrt(squares / samples) if samples else None,
        worst if samples else None,
    )
