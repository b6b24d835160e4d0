"""Ground truth and the applied gust, carried from the simulator to the FCU's log.

When the run is logged, the simulator adds one ``DEBUG_FLOAT_ARRAY`` named ``SIM_TRUTH`` to
each step's ground-truth datagram, so the FCU's single MCAP file holds what really happened next to
what the controller believed (LOGGING.md: one file per run). The layout is fixed here and
read back from the frame by :func:`truth_from_frame`; values travel as float32 (0.1 mm at
1 km).
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from sim_bridge.common.fast_init import fast_init
from sim_bridge.common.state import Vec3, VehicleState
from sim_bridge.wire.codec import layout_of
from sim_bridge.wire.signing import frame_message_id

TRUTH_ARRAY_NAME = "SIM_TRUTH"
TRUTH_ARRAY_ID = 25  # the simulator's component id, so a reader can tell it from others
DEBUG_ARRAY_LEN = 58  # DEBUG_FLOAT_ARRAY.data is float[58]

# Where each quantity sits in the array: what encode_truth writes and the log's records read.
STEP = 0
FLIGHT_TIME_S = 1
POS_ENU_M = slice(2, 5)
VEL_ENU_MPS = slice(5, 8)
EULER_RAD = slice(8, 11)
EULER_RATE_RAD_S = slice(11, 14)
ROTOR_COMMANDS = slice(14, 18)
WIND_ENU_MPS = slice(18, 21)
WIND_RAW_ENU_MPS = slice(21, 24)
DISTURBANCE_ACC_ENU_MPS2 = slice(24, 27)
TRUTH_FIELDS = 27  # step, flight time, 12 states, 4 commands, 3 x 3 wind and disturbance


@fast_init
@dataclass(frozen=True, slots=True)
class TruthSample:
    """The true state at the start of a step and what acted on the vehicle over the last one."""

    step: int
    flight_time_s: float  # the environment's clock: 0 until lift-off
    state: VehicleState
    rotor_commands: tuple[float, float, float, float]  # upper, lower, cyclic roll, pitch (clamped)
    wind_enu_mps: Vec3  # wind on the rotor disc (after the rotor filter)
    wind_raw_enu_mps: Vec3  # mean + turbulence + events before the rotor filter
    disturbance_acc_enu_mps2: Vec3  # the lumped disturbance -c (v - v_w) actually applied


def encode_truth(sample: TruthSample) -> list[float]:
    """``DEBUG_FLOAT_ARRAY.data`` for ``sample`` (padded to 58 values)."""
    st = sample.state
    values = [
        float(sample.step),
        sample.flight_time_s,
        *st.pos_enu_m,
        *st.vel_enu_mps,
        *st.euler_rad,
        *st.euler_rate_rad_s,
        *sample.rotor_commands,
        *sample.wind_enu_mps,
        *sample.wind_raw_enu_mps,
        *sample.disturbance_acc_enu_mps2,
    ]
    return values + [0.0] * (DEBUG_ARRAY_LEN - len(values))


# DEBUG_FLOAT_ARRAY on the wire (pymavlink's layout): time_usec, array_id, name[10], and the
# extension field data[58] (whose trailing zeros MAVLink 2 truncates)
_ARRAY = layout_of(mavlink2.MAVLink_debug_float_array_message)
if _ARRAY.names_in_wire_order != ("time_usec", "array_id", "name", "data"):
    raise RuntimeError(f"DEBUG_FLOAT_ARRAY is laid out as {_ARRAY.names_in_wire_order}")
_PAYLOAD = _ARRAY.payload
_NAME_AT = 2  # index of ``name`` in the unpacked payload; ``data`` follows it
_TRUTH_NAME_B = TRUTH_ARRAY_NAME.encode("ascii")
_V2_HEADER_LEN = 10  # a MAVLink 2 frame's payload starts here (its length is byte 1)


def truth_from_frame(frame: bytes) -> tuple[int, tuple[float, ...]] | None:
    """``(time_usec, the TRUTH_FIELDS values)`` of a ``SIM_TRUTH`` DEBUG_FLOAT_ARRAY frame (a
    whole, CRC-checked MAVLink 2 frame, signed or not), None for any other frame.

    The FCU logs the truth from the frame it already keeps for the raw log, without decoding a
    message object: the same float32 values, read with pymavlink's own payload layout."""
    if frame_message_id(frame) != _ARRAY.msg_id:  # (a MAVLink 1 id is below 256)
        return None
    payload = frame[_V2_HEADER_LEN : _V2_HEADER_LEN + frame[1]]
    if len(payload) < _PAYLOAD.size:
        payload += bytes(_PAYLOAD.size - len(payload))  # MAVLink 2 truncated zeros
    values = _PAYLOAD.unpack_from(payload)
    if values[_NAME_AT].rstrip(b"\x00") != _TRUTH_NAME_B:
        return None
    return values[0], values[_NAME_AT + 1 : _NAME_AT + 1 + TRUTH_FIELDS]
