"""Ground truth and the applied gust, carried from the simulator to the FCU's log.

When the run is logged, the simulator adds one ``DEBUG_FLOAT_ARRAY`` named ``SIM_TRUTH`` to
each step's HIL datagram, so the FCU's single MCAP file holds what really happened next to
what the controller believed (LOGGING.md: one file per run). The layout is fixed here and
read back by :func:`decode_truth`; values travel as float32 (0.1 mm at 1 km).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from sim_bridge.state import Vec3, VehicleState

TRUTH_ARRAY_NAME = "SIM_TRUTH"
TRUTH_ARRAY_ID = 25  # the simulator's component id, so a reader can tell it from others
DEBUG_ARRAY_LEN = 58  # DEBUG_FLOAT_ARRAY.data is float[58]
_FIELDS = 27  # step, flight time, 12 states, 4 commands, 3 x 3 wind and disturbance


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


def decode_truth(time_usec: int, data: Sequence[float]) -> TruthSample:
    """The sample a ``SIM_TRUTH`` array carries; ValueError if it is too short."""
    if len(data) < _FIELDS:
        raise ValueError(f"SIM_TRUTH needs {_FIELDS} values, got {len(data)}")
    v = [float(x) for x in data[:_FIELDS]]
    return TruthSample(
        step=int(v[0]),
        flight_time_s=v[1],
        state=VehicleState(
            time_usec * 1e-6,
            (v[2], v[3], v[4]),
            (v[5], v[6], v[7]),
            (v[8], v[9], v[10]),
            (v[11], v[12], v[13]),
        ),
        rotor_commands=(v[14], v[15], v[16], v[17]),
        wind_enu_mps=(v[18], v[19], v[20]),
        wind_raw_enu_mps=(v[21], v[22], v[23]),
        disturbance_acc_enu_mps2=(v[24], v[25], v[26]),
    )
