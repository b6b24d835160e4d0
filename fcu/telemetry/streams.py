"""Telemetry stream scheduling for one GCS-facing link, on the wall clock.

Which message goes out when is a ground-station concern, so the clock is the wall clock, passed
in as ``now_s`` (any monotonic clock in seconds, e.g. ``time.monotonic()``); the content comes
from :mod:`fcu.telemetry.messages` and carries the simulated FCU time. Nothing here reads a
clock or sends anything.

Rate control follows MAV_CMD_SET_MESSAGE_INTERVAL / MESSAGE_INTERVAL (mavlink-protocol.md
§2.8): -1 disables a stream, 0 restores its default, a positive value is the interval in µs.
Requests faster than :data:`MIN_INTERVAL_US` (400 Hz, the FCU control rate: the content cannot
change faster) are accepted and clamped to it; :meth:`StreamScheduler.interval_us` then
reports the interval really used, so a GET_MESSAGE_INTERVAL tells the truth.

Scheduling keeps each stream's phase (no drift when ``due`` is called a little late) but never
catches up: after a pause, a stream is due once and its next slot is one interval later.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from pymavlink.dialects.v20 import common as mavlink2

_US_PER_S = 1_000_000

MIN_INTERVAL_US = 2_500  # 400 Hz: the default FCU control rate (ARCHITECTURE.md --rate 400)
MAX_INTERVAL_US = 0x7FFF_FFFF  # MESSAGE_INTERVAL.interval_us is an int32
INTERVAL_DISABLED = -1  # MESSAGE_INTERVAL: stream disabled
INTERVAL_DEFAULT = 0  # SET_MESSAGE_INTERVAL: back to the default rate
INTERVAL_NOT_AVAILABLE = 0  # MESSAGE_INTERVAL: we cannot send this message


@dataclass(frozen=True, slots=True)
class StreamDefault:
    """Default rate of one stream and where the number comes from."""

    message_id: int
    rate_hz: float
    source: str

    @property
    def interval_us(self) -> int:
        return round(_US_PER_S / self.rate_hz)


_PX4_GCS = "PX4 SITL GCS link extra stream (mavlink-protocol.md §1.2)"

# The default streams of the GCS link, in the order they are offered when due together.
GCS_LINK_STREAMS: tuple[StreamDefault, ...] = (
    StreamDefault(mavlink2.MAVLINK_MSG_ID_ATTITUDE, 50.0, _PX4_GCS),
    StreamDefault(mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, 50.0, _PX4_GCS),
    StreamDefault(mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50.0, _PX4_GCS),
    StreamDefault(mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 50.0, _PX4_GCS),
    StreamDefault(mavlink2.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, 50.0, _PX4_GCS),
    StreamDefault(mavlink2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 50.0, _PX4_GCS),
    StreamDefault(mavlink2.MAVLINK_MSG_ID_SYS_STATUS, 1.0, "PX4-like status rate"),
    StreamDefault(
        mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 1.0, "the rate MAVSDK Action asks for (§2.8)"
    ),
    StreamDefault(mavlink2.MAVLINK_MSG_ID_HOME_POSITION, 0.5, "PX4-like; MAVSDK polls every 2 s"),
    StreamDefault(mavlink2.MAVLINK_MSG_ID_SYSTEM_TIME, 1.0, "PX4-like"),
    StreamDefault(mavlink2.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY, 10.0, "FESO estimate for plots"),
    StreamDefault(mavlink2.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, 10.0, "PX4-like"),
    StreamDefault(mavlink2.MAVLINK_MSG_ID_ESTIMATOR_STATUS, 5.0, "faults seen within 0.2 s"),
)

# Available on request only (MAV_CMD_SET_MESSAGE_INTERVAL), off by default as on PX4's GCS
# link: HIGHRES_IMU, the IMU samples the FCU flies on (MAVSDK's Telemetry.set_rate_imu).
ON_REQUEST_STREAMS: tuple[int, ...] = (mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU,)

DEFAULT_INTERVALS_US: Mapping[int, int] = MappingProxyType(
    {stream.message_id: stream.interval_us for stream in GCS_LINK_STREAMS}
    | dict.fromkeys(ON_REQUEST_STREAMS, INTERVAL_DISABLED)
)


def _as_integer(value: float) -> int | None:
    """``value`` as an int if it is a finite integral number (commands carry floats)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    if not math.isfinite(value) or value != int(value):
        return None
    return int(value)


class StreamScheduler:
    """Per-message intervals of one link and which messages are due at a given time.

    ``defaults_us`` maps each supported message id to its default interval (µs, > 0, or -1
    for "available but off by default"); it defaults to :data:`DEFAULT_INTERVALS_US`, whose
    order is the order ``due`` returns ids in.
    """

    def __init__(self, defaults_us: Mapping[int, int] = DEFAULT_INTERVALS_US) -> None:
        for message_id, interval in defaults_us.items():
            if interval != INTERVAL_DISABLED and not MIN_INTERVAL_US <= interval <= MAX_INTERVAL_US:
                raise ValueError(
                    f"default interval of message {message_id} is {interval} us; it must be -1 "
                    f"or in [{MIN_INTERVAL_US}, {MAX_INTERVAL_US}] us"
                )
        self._defaults_us = dict(defaults_us)
        self._intervals_us = dict(defaults_us)
        # next slot per stream in integer µs of the caller's clock; None = due at the next call
        self._next_us: dict[int, int | None] = dict.fromkeys(defaults_us)
        self._last_now_us: int | None = None

    @property
    def message_ids(self) -> tuple[int, ...]:
        """Every message id this link can stream, enabled or not."""
        return tuple(self._defaults_us)

    def set_interval(self, message_id: float, interval_us: float) -> int:
        """Apply MAV_CMD_SET_MESSAGE_INTERVAL (param1 ``message_id``, param2 ``interval_us``).

        Returns the MAV_RESULT for the COMMAND_ACK: UNSUPPORTED for a message id we do not
        stream, DENIED for a non-integral id or an interval that is NaN, infinite, negative
        other than -1 or longer than int32 µs, ACCEPTED otherwise (shorter than 2500 µs is
        clamped). The new interval starts with a message at the next ``due`` call.
        """
        msg_id = _as_integer(message_id)
        if msg_id is None:
            return mavlink2.MAV_RESULT_DENIED
        if msg_id not in self._defaults_us:
            return mavlink2.MAV_RESULT_UNSUPPORTED
        if isinstance(interval_us, bool) or not isinstance(interval_us, int | float):
            return mavlink2.MAV_RESULT_DENIED
        if not math.isfinite(interval_us):
            return mavlink2.MAV_RESULT_DENIED
        if interval_us == INTERVAL_DISABLED:
            new_interval = INTERVAL_DISABLED
        elif interval_us == INTERVAL_DEFAULT:
            new_interval = self._defaults_us[msg_id]
        elif 0 < interval_us <= MAX_INTERVAL_US:
            new_interval = max(MIN_INTERVAL_US, round(interval_us))
        else:
            return mavlink2.MAV_RESULT_DENIED
        self._intervals_us[msg_id] = new_interval
        self._next_us[msg_id] = None
        return mavlink2.MAV_RESULT_ACCEPTED

    def interval_us(self, message_id: int) -> int:
        """MESSAGE_INTERVAL.interval_us: the interval in use (µs), -1 if disabled, 0 if the
        message is not available on this link."""
        msg_id = _as_integer(message_id)
        if msg_id is None or msg_id not in self._intervals_us:
            return INTERVAL_NOT_AVAILABLE
        return self._intervals_us[msg_id]

    def due(self, now_s: float) -> tuple[int, ...]:
        """Message ids to send now, each at most once, in table order.

        ``now_s`` must be finite and must not go backwards (ValueError otherwise). A stream
        is due when its slot has come; its next slot is one interval after the previous one,
        or one interval after ``now_s`` if that slot has already passed too (no burst).
        """
        if not math.isfinite(now_s):
            raise ValueError(f"now_s must be finite, got {now_s!r}")
        now_us = round(now_s * _US_PER_S)
        if self._last_now_us is not None and now_us < self._last_now_us:
            raise ValueError(
                f"the clock went backwards: {now_s} s after {self._last_now_us / _US_PER_S} s"
            )
        self._last_now_us = now_us
        ready: list[int] = []
        for msg_id, interval in self._intervals_us.items():
            if interval <= 0:
                continue
            slot = self._next_us[msg_id]
            if slot is not None and now_us < slot:
                continue
            ready.append(msg_id)
            following = now_us + interval if slot is None else slot + interval
            if following <= now_us:
                following = now_us + interval
            self._next_us[msg_id] = following
        return tuple(ready)
