"""The JSON records of a flight log and their JSON Schemas (pure: dicts in, dicts out).

One function per topic of LOGGING.md that the flight stack fills: what the controller was
asked (``/fcu/ctrl/ref``), what it computed (``/fcu/ctrl/<loop>``, ``/fcu/feso/<axis>``), what
it commanded (the loop records' commands), what its estimator believed (``/fcu/est/state``,
``/fcu/est/innovations``) and what really happened (``/sim/truth/state``, ``/sim/env/gust``).
Both the SITL's FCU and the in-process runner log through these, so the two logs read the
same. Every record carries ``time_usec``, the simulator's clock; all but the estimator's also
carry ``t_s``, the flight clock (simulated seconds since arming, or since the start of an
in-process run), which the estimator does not keep.

The schemas keep to what Foxglove reads (one type per field, no null): a number that is not
finite, and with it a number array holding one, is left out of its message when it is encoded
(:mod:`logs.json_values`), so number fields are optional and say so; a value a record does not
have (the errors of a controller without them) is left out of the record itself.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from fcu.control.control_types import ControlOutput
from fcu.control.flat_controller import FlatController, FlatTrace
from fcu.estimation.estimator import Estimate
from fcu.estimation.measurements import Innovation
from fcu.guidance.reference import FlatReference
from logs.json_values import LEFT_OUT, LEFT_OUT_ARRAY
from sim_bridge.common.state import VehicleState
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.wire import truth_record as tr

Record = dict[str, Any]

_NUMBER = {"type": "number", "description": LEFT_OUT}


def _vector(n: int, description: str = LEFT_OUT_ARRAY) -> dict[str, Any]:
    return {
        "type": "array",
        "items": {"type": "number"},
        "minItems": n,
        "maxItems": n,
        "description": description,
    }


_KINDS: dict[str, dict[str, Any]] = {
    "number": _NUMBER,
    "integer": {"type": "integer"},
    "boolean": {"type": "boolean"},
    "string": {"type": "string"},
    "vec2": _vector(2),
    "vec3": _vector(3),
    "vec4": _vector(4),
}


_OPTIONAL_KINDS = frozenset({"number", "vec2", "vec3", "vec4"})  # left out when not finite


def object_schema(title: str, fields: Mapping[str, str]) -> dict[str, Any]:
    """A JSON Schema (2020-12) for a record whose fields have the given kinds; every field is
    required except the numbers, which are left out when not finite."""
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": {name: _KINDS[kind] for name, kind in fields.items()},
        "required": [name for name, kind in fields.items() if kind not in _OPTIONAL_KINDS],
        "additionalProperties": False,
    }


_STAMP = {"t_s": "number", "time_usec": "integer"}


def _stamp(t_s: float, time_usec: int) -> Record:
    return {"t_s": t_s, "time_usec": time_usec}


# ---- what the controller was asked and what it believed ------------------------------------

REFERENCE_SCHEMA = object_schema(
    "mars.fcu.Reference",
    {
        **_STAMP,
        "pos_enu_m": "vec3",
        "vel_enu_mps": "vec3",
        "acc_enu_mps2": "vec3",
        "jerk_enu_mps3": "vec3",
        "snap_enu_mps4": "vec3",
        "yaw_rad": "number",
        "yaw_rate_rad_s": "number",
        "yaw_acc_rad_s2": "number",
    },
)


def reference_record(t_s: float, time_usec: int, ref: FlatReference) -> Record:
    return {
        **_stamp(t_s, time_usec),
        "pos_enu_m": list(ref.pos_enu_m),
        "vel_enu_mps": list(ref.vel_enu_mps),
        "acc_enu_mps2": list(ref.acc_enu_mps2),
        "jerk_enu_mps3": list(ref.jerk_enu_mps3),
        "snap_enu_mps4": list(ref.snap_enu_mps4),
        "yaw_rad": ref.yaw_rad,
        "yaw_rate_rad_s": ref.yaw_rate_rad_s,
        "yaw_acc_rad_s2": ref.yaw_acc_rad_s2,
    }


STATE_FIELDS = {
    "pos_enu_m": "vec3",
    "vel_enu_mps": "vec3",
    "euler_rad": "vec3",
    "euler_rate_rad_s": "vec3",
}


# ---- what it computed and commanded, one record per loop ------------------------------------
# Each loop record holds the loop's measurement (the navigation solution the controller flew
# on), its outputs after saturation with the flags, and the commands they became; the flat
# controllers add their errors w1..w4 (reference minus the observer's estimate) and virtual
# controls, which other controllers do not have: those fields are left out of their records, as
# is the disturbance estimate of a controller that estimates none.

_FLAT_ONLY = "left out when the controller has none (only the flat controllers do) or not finite"
_FLAT_VEC2 = _vector(2, _FLAT_ONLY)
_FLAT_VEC4 = _vector(4, _FLAT_ONLY)
_FLAT_NUMBER = {"type": "number", "description": _FLAT_ONLY}
_ESTIMATE = "left out when the controller estimates no disturbance or it is not finite"


def _loop_schema(title: str, fields: Mapping[str, Any], required: Sequence[str]) -> dict[str, Any]:
    schema = object_schema(title, {**_STAMP, "controller": "string"})
    schema["properties"].update(fields)
    schema["required"] += required
    return schema


LOOP_SCHEMAS = {
    "xy": _loop_schema(
        "mars.fcu.LoopXY",
        {
            "meas_pos_m": _vector(2),
            "meas_vel_mps": _vector(2),
            "error_x": _FLAT_VEC4,
            "error_y": _FLAT_VEC4,
            "virtual_snap_mps4": _FLAT_VEC2,
            "known_snap_mps4": _FLAT_VEC2,
            "u_roll_pitch_rad_s2": _vector(2),
            "saturated_roll_pitch": {"type": "array", "items": {"type": "boolean"}},
            "cyclic_roll_pitch": _vector(2),
            "disturbance_mps2": _vector(2, _ESTIMATE),
        },
        ["saturated_roll_pitch"],
    ),
    "z": _loop_schema(
        "mars.fcu.LoopZ",
        {
            "meas_pos_m": _NUMBER,
            "meas_vel_mps": _NUMBER,
            "error": _FLAT_VEC2,
            "virtual_acc_mps2": _FLAT_NUMBER,
            "thrust_cmd_mps2": _FLAT_NUMBER,
            "thrust_mps2": _FLAT_NUMBER,
            "u_thrust_mps2": _NUMBER,
            "saturated": {"type": "boolean"},
            "rotors_upper_lower": _vector(2),
            "disturbance_mps2": {"type": "number", "description": _ESTIMATE},
        },
        ["saturated"],
    ),
    "yaw": _loop_schema(
        "mars.fcu.LoopYaw",
        {
            "meas_yaw_rad": _NUMBER,
            "meas_yaw_rate_rad_s": _NUMBER,
            "error": _FLAT_VEC2,
            "virtual_acc_rad_s2": _FLAT_NUMBER,
            "u_yaw_rad_s2": _NUMBER,
            "saturated": {"type": "boolean"},
        },
        ["saturated"],
    ),
}


def loop_records(
    t_s: float,
    time_usec: int,
    controller: str,
    nav: VehicleState,
    out: ControlOutput,
    commands: ActuatorCommands,
    trace: FlatTrace | None,
) -> tuple[Record, Record, Record]:
    """``/fcu/ctrl/xy``, ``/fcu/ctrl/z``, ``/fcu/ctrl/yaw`` of one control step."""
    u = out.inputs
    sat = out.saturated
    pos, vel = nav.pos_enu_m, nav.vel_enu_mps
    xy: Record = {
        "t_s": t_s,
        "time_usec": time_usec,
        "controller": controller,
        "meas_pos_m": [pos[0], pos[1]],
        "meas_vel_mps": [vel[0], vel[1]],
        "u_roll_pitch_rad_s2": [u.u2_rad_s2, u.u3_rad_s2],
        "saturated_roll_pitch": [sat[1], sat[2]],
        "cyclic_roll_pitch": [commands.cyclic_roll_frd, commands.cyclic_pitch_frd],
    }
    z: Record = {
        "t_s": t_s,
        "time_usec": time_usec,
        "controller": controller,
        "meas_pos_m": pos[2],
        "meas_vel_mps": vel[2],
        "u_thrust_mps2": u.u1_mps2,
        "saturated": sat[0],
        "rotors_upper_lower": [commands.upper_rotor, commands.lower_rotor],
    }
    yaw: Record = {
        "t_s": t_s,
        "time_usec": time_usec,
        "controller": controller,
        "meas_yaw_rad": nav.euler_rad[2],
        "meas_yaw_rate_rad_s": nav.euler_rate_rad_s[2],
        "u_yaw_rad_s2": u.u4_rad_s2,
        "saturated": sat[3],
    }
    dist = out.disturbance_acc_enu_mps2
    if dist is not None:
        xy["disturbance_mps2"] = [dist[0], dist[1]]
        z["disturbance_mps2"] = dist[2]
    if trace is not None:
        xy["error_x"] = list(trace.error_x)
        xy["error_y"] = list(trace.error_y)
        xy["virtual_snap_mps4"] = list(trace.virtual_xy_mps4)
        xy["known_snap_mps4"] = list(trace.known_snap_mps4)
        z["error"] = list(trace.error_z)
        z["virtual_acc_mps2"] = trace.virtual_z_mps2
        z["thrust_cmd_mps2"] = trace.thrust_cmd_mps2
        z["thrust_mps2"] = trace.thrust_mps2
        yaw["error"] = list(trace.error_yaw)
        yaw["virtual_acc_rad_s2"] = trace.virtual_yaw_rad_s2
    return xy, z, yaw


OBSERVER_SCHEMA = object_schema(
    "mars.fcu.Observer",
    {**_STAMP, "state": "vec3", "innovation": "number", "disturbance_mps2": "number"},
)


OBSERVER_AXES = ("x", "y", "z", "yaw")  # the keys of observer_records, in order


def observer_records(
    t_s: float, time_usec: int, controller: FlatController, out: ControlOutput
) -> dict[str, Record]:
    """``/fcu/feso/<axis>``: estimated state (position, velocity, acceleration of the axis),
    the innovation and the lumped disturbance estimate at acceleration level."""
    estimate = out.disturbance_acc_enu_mps2 or (0.0, 0.0, 0.0)
    channels = controller.channel_estimates
    if channels is None:
        return {}
    records: dict[str, Record] = {}
    for axis, state, innovation, disturbance in zip(
        OBSERVER_AXES,
        channels,
        controller.estimator.innovations(),
        (estimate[0], estimate[1], estimate[2], channels[3][2]),
        strict=True,
    ):
        records[axis] = {
            "t_s": t_s,
            "time_usec": time_usec,
            "state": [state[0], state[1], state[2]],
            "innovation": innovation,
            "disturbance_mps2": disturbance,
        }
    return records


# ---- what the estimator believed ------------------------------------------------------------
# ``/fcu/est/state`` at the control rate: the estimate the controller reads (the output
# predictor's current state) with the delayed filter's 1-sigma accuracies. ``time_usec`` is
# the control step's (the log_time), ``estimate_time_usec`` the instant the estimate is for.
# ``/fcu/est/innovations``: one message per measurement axis the filter tested, fused or
# rejected, stamped with its fusion time (behind the control step by the fusion horizon).

ESTIMATOR_STATE_SCHEMA = object_schema(
    "mars.fcu.EstimatorState",
    {
        "time_usec": "integer",
        "estimate_time_usec": "integer",
        "pos_enu_m": "vec3",
        "vel_enu_mps": "vec3",
        "euler_rad": "vec3",
        "pos_std_enu_m": "vec3",
        "vel_std_enu_mps": "vec3",
        "aligned": "boolean",
    },
)
INNOVATION_SCHEMA = object_schema(
    "mars.fcu.Innovation",
    {
        "time_usec": "integer",
        "sensor": "string",
        "axis": "integer",
        "innovation": "number",
        "variance": "number",
        "test_ratio": "number",
    },
)
# new dicts: the kinds' schemas are shared by every record
INNOVATION_SCHEMA["properties"]["sensor"] = {
    "type": "string",
    "description": "range, vision_pos, vision_vel, vision_yaw, zero_vel or pad_pos",
}
INNOVATION_SCHEMA["properties"]["test_ratio"] = {
    "type": "number",
    "description": f"innovation^2 / (gate^2 * variance), above 1: rejected; {LEFT_OUT}",
}


def estimator_state_record(time_usec: int, estimate: Estimate) -> Record:
    """``/fcu/est/state``; the estimate's tuples are written as they are (orjson writes a
    tuple as an array), so nothing is copied."""
    state = estimate.state
    return {
        "time_usec": time_usec,
        "estimate_time_usec": estimate.time_usec,
        "pos_enu_m": state.pos_enu_m,
        "vel_enu_mps": state.vel_enu_mps,
        "euler_rad": state.euler_rad,
        "pos_std_enu_m": estimate.pos_std_enu_m,
        "vel_std_enu_mps": estimate.vel_std_enu_mps,
        "aligned": estimate.aligned,
    }


def innovation_record(item: Innovation) -> Record:
    """One ``/fcu/est/innovations`` message."""
    return {
        "time_usec": item.time_usec,
        "sensor": item.sensor,
        "axis": item.axis,
        "innovation": item.innovation,
        "variance": item.variance,
        "test_ratio": item.test_ratio,
    }


# ---- what really happened -------------------------------------------------------------------

TRUTH_SCHEMA = object_schema(
    "mars.sim.TruthState",
    {
        **_STAMP,
        "step": "integer",
        **STATE_FIELDS,
        "rotor_commands": "vec4",
        "disturbance_acc_enu_mps2": "vec3",
    },
)
GUST_SCHEMA = object_schema(
    "mars.sim.Gust",
    {
        **_STAMP,
        "wind_enu_mps": "vec3",
        "wind_raw_enu_mps": "vec3",
        "disturbance_acc_enu_mps2": "vec3",
    },
)


def truth_records(time_usec: int, v: Sequence[float]) -> tuple[Record, Record]:
    """(``/sim/truth/state``, ``/sim/env/gust``) of a ``SIM_TRUTH`` array's values (laid out
    as :mod:`sim_bridge.wire.truth_record` declares); ``t_s`` is the simulator's flight clock."""
    disturbance = list(v[tr.DISTURBANCE_ACC_ENU_MPS2])
    truth = {
        "t_s": v[tr.FLIGHT_TIME_S],
        "time_usec": time_usec,
        "step": int(v[tr.STEP]),
        "pos_enu_m": list(v[tr.POS_ENU_M]),
        "vel_enu_mps": list(v[tr.VEL_ENU_MPS]),
        "euler_rad": list(v[tr.EULER_RAD]),
        "euler_rate_rad_s": list(v[tr.EULER_RATE_RAD_S]),
        "rotor_commands": list(v[tr.ROTOR_COMMANDS]),
        "disturbance_acc_enu_mps2": disturbance,
    }
    gust = {
        "t_s": v[tr.FLIGHT_TIME_S],
        "time_usec": time_usec,
        "wind_enu_mps": list(v[tr.WIND_ENU_MPS]),
        "wind_raw_enu_mps": list(v[tr.WIND_RAW_ENU_MPS]),
        "disturbance_acc_enu_mps2": disturbance,
    }
    return truth, gust


# ---- modes and events -----------------------------------------------------------------------

MODE_SCHEMA = object_schema(
    "mars.fcu.Mode",
    {**_STAMP, "armed": "boolean", "mode": "string", "landed_state": "integer"},
)
EVENT_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mars.fcu.Event",
    "type": "object",
    "properties": {
        "t_s": _NUMBER,
        "time_usec": {"type": "integer"},
        "kind": {"type": "string"},
        "seq": {"type": "integer", "description": "item_reached and current only"},
        "pos_enu_m": _vector(3, f"item_reached only; {LEFT_OUT_ARRAY}"),
        "text": {"type": "string", "description": "text only"},
    },
    "required": ["time_usec", "kind"],
}


def mode_record(t_s: float, time_usec: int, armed: bool, mode: str, landed_state: int) -> Record:
    return {**_stamp(t_s, time_usec), "armed": armed, "mode": mode, "landed_state": landed_state}


def event_record(
    t_s: float,
    time_usec: int,
    kind: str,
    *,
    seq: int | None = None,
    pos_enu_m: Sequence[float] | None = None,
    text: str | None = None,
) -> Record:
    """A mission or failsafe event: ``item_reached`` (seq, pos), ``current`` (seq), ``text``."""
    record: Record = {**_stamp(t_s, time_usec), "kind": kind}
    if seq is not None:
        record["seq"] = seq
    if pos_enu_m is not None:
        record["pos_enu_m"] = list(pos_enu_m)
    if text is not None:
        record["text"] = text
    return record
