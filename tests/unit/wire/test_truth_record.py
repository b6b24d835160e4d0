"""The FCU's log reads the simulator's SIM_TRUTH array straight from its frame.

The FCU never decodes the truth array into a message: it reads the values from the frame it
keeps for the raw log (``truth_from_frame``). What it reads must be exactly what pymavlink's
decoder gives for the same frame, for every frame the simulator can send (MAVLink 2 truncates
the array's trailing zeros), signed or not, and nothing for any other frame.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink2

from sim_bridge.common.state import VehicleState
from sim_bridge.wire import truth_record as tr
from sim_bridge.wire.truth_record import (
    TRUTH_ARRAY_ID,
    TRUTH_ARRAY_NAME,
    TRUTH_FIELDS,
    TruthSample,
    encode_truth,
    truth_from_frame,
)


def _sample(step: int) -> TruthSample:
    k = float(step)
    return TruthSample(
        step=step,
        flight_time_s=0.0025 * k,
        state=VehicleState(
            0.0025 * k,
            (1.5 + k, -2.25, 3.0),
            (0.1, 0.0, -0.3),
            (0.01, -0.02, math.pi / 3),
            (0.0, 0.5, -0.5),
        ),
        rotor_commands=(0.61, 0.59, -0.02, 0.0),
        wind_enu_mps=(4.0, -1.0, 0.0),
        wind_raw_enu_mps=(4.5, -1.25, 0.125),
        disturbance_acc_enu_mps2=(0.0, 0.0, 0.0),  # zeros at the end: the frame is truncated
    )


def _frame(sample: TruthSample, time_usec: int, name: str = TRUTH_ARRAY_NAME, **signing) -> bytes:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=25)
    if signing:
        mav.signing.secret_key = signing["key"]
        mav.signing.link_id = 0
        mav.signing.timestamp = 1
        mav.signing.sign_outgoing = True
    msg = mavlink2.MAVLink_debug_float_array_message(
        time_usec, name.encode(), TRUTH_ARRAY_ID, encode_truth(sample)
    )
    return bytes(msg.pack(mav))


def _pymavlink_decode(frame: bytes) -> mavlink2.MAVLink_message:
    mav = mavlink2.MAVLink(None)
    mav.robust_parsing = True
    (msg,) = mav.parse_buffer(frame)
    return msg


def test_the_values_are_what_pymavlink_decodes_from_the_same_frame() -> None:
    for step in (0, 1, 7498, 2**20):
        frame = _frame(_sample(step), 1_000 + step)
        decoded = _pymavlink_decode(frame)
        found = truth_from_frame(frame)
        assert found is not None, f"step {step}: a SIM_TRUTH frame was not recognised"
        time_usec, values = found
        assert time_usec == decoded.time_usec == 1_000 + step
        assert len(values) == TRUTH_FIELDS
        # bit for bit (float32 on the wire, read back as the same doubles)
        assert values == tuple(decoded.data[:TRUTH_FIELDS])
        assert values[0] == float(step)


def test_a_signed_frame_is_read_the_same() -> None:
    sample = _sample(3)
    signed = _frame(sample, 42, key=bytes(range(32)))
    assert signed[2] & mavlink2.MAVLINK_IFLAG_SIGNED
    assert truth_from_frame(signed) == truth_from_frame(_frame(sample, 42))


def test_other_frames_are_not_truth() -> None:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=25)
    other_array = _frame(_sample(1), 5, name="FESO_EST")
    heartbeat = bytes(mavlink2.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(mav))
    for frame in (other_array, heartbeat, b"", b"\xfd\x00", bytes(12)):
        assert truth_from_frame(frame) is None, frame[:12].hex()


def test_the_declared_layout_is_where_encode_truth_puts_each_quantity() -> None:
    sample = _sample(12)
    values = encode_truth(sample)
    assert len(values) == tr.DEBUG_ARRAY_LEN and not any(values[TRUTH_FIELDS:])
    st = sample.state
    assert values[tr.STEP] == 12.0 and values[tr.FLIGHT_TIME_S] == sample.flight_time_s
    read = {
        "pos": (tr.POS_ENU_M, st.pos_enu_m),
        "vel": (tr.VEL_ENU_MPS, st.vel_enu_mps),
        "euler": (tr.EULER_RAD, st.euler_rad),
        "euler rate": (tr.EULER_RATE_RAD_S, st.euler_rate_rad_s),
        "rotors": (tr.ROTOR_COMMANDS, sample.rotor_commands),
        "wind": (tr.WIND_ENU_MPS, sample.wind_enu_mps),
        "raw wind": (tr.WIND_RAW_ENU_MPS, sample.wind_raw_enu_mps),
        "disturbance": (tr.DISTURBANCE_ACC_ENU_MPS2, sample.disturbance_acc_enu_mps2),
    }
    for name, (at, want) in read.items():
        assert tuple(values[at]) == tuple(want), name
    assert max(at.stop for at, _ in read.values()) == TRUTH_FIELDS
