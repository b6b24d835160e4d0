"""The PX4-style cascaded PID baseline (fcu/control/pid.py) against known answers and in
closed loop.

Closed-loop runs fly the true plant (sim_bridge.plant.dynamics.CoaxialPlant, RK4) through the
FCU mixer
at 400 Hz, as in CONTROL.md §9, with nominal parameters and no wind unless stated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from fcu.control.control_types import Controller, ControlOutput
from fcu.control.mixer import mix
from fcu.control.pid import PID_TUNED, CascadedPid, PidGains, desired_roll_pitch
from fcu.guidance.reference import FlatReference
from sim_bridge.common.params import PARAM_NAME_MAX_CHARS, param_specs, param_values
from sim_bridge.common.state import Vec3, VehicleState
from sim_bridge.plant.dynamics import CoaxialPlant
from sim_bridge.plant.vehicle import VehicleParams

VEHICLE = VehicleParams()
DT_S = 1.0 / 400.0  # control and simulation rate of CONTROL.md §9
G_MPS2 = VEHICLE.gravity_mps2
HOVER_POS_ENU_M = (0.0, 0.0, 3.0)
GAIN_SETS = {"px4_defaults": PidGains(), "tuned": PID_TUNED}
TILT_MAX_RAD = math.radians(PidGains().tilt_max_deg)
# atan2/hypot of a thrust vector scaled exactly onto the cone is off by a few ulps
ANGLE_ROUNDING_RAD = 1e-12

# CONTROL.md §7(a), written out once more so that a changed default is caught here
PX4_DEFAULTS = {
    "MPC_XY_P": 0.95,
    "MPC_XY_VEL_P": 1.8,
    "MPC_XY_VEL_I": 0.4,
    "MPC_XY_VEL_D": 0.2,
    "MPC_Z_P": 1.0,
    "MPC_Z_VEL_P": 4.0,
    "MPC_Z_VEL_I": 2.0,
    "MC_ROLL_P": 6.5,
    "MC_PITCH_P": 6.5,
    "MC_YAW_P": 2.8,
    "MC_ROLLRATE_P": 20.0,
    "MC_ROLLRATE_I": 10.0,
    "MC_PITCHRATE_P": 20.0,
    "MC_PITCHRATE_I": 10.0,
    "MC_YAWRATE_P": 8.0,
    "MC_YAWRATE_I": 4.0,
    "MPC_TILTMAX_AIR": 35.0,
    "MPC_VELD_LP": 5.0,
}
TUNED = {
    "MPC_XY_P": 2.0,
    "MPC_XY_VEL_P": 5.0,
    "MPC_XY_VEL_I": 4.0,
    "MPC_XY_VEL_D": 0.4,
    "MPC_Z_P": 2.0,
    "MPC_Z_VEL_P": 8.0,
    "MPC_Z_VEL_I": 5.0,
    "MC_ROLL_P": 8.0,
    "MC_PITCH_P": 8.0,
    "MC_YAW_P": 3.0,
    "MC_ROLLRATE_P": 25.0,
    "MC_PITCHRATE_P": 25.0,
    "MC_YAWRATE_P": 10.0,
}


def make_pid(gains: PidGains = GAIN_SETS["px4_defaults"]) -> CascadedPid:
    return CascadedPid(gains, VEHICLE, DT_S)


def body_z_enu(euler_rad: Vec3) -> Vec3:
    """b3 = R_z(psi) R_y(theta) R_x(phi) e_z, the thrust direction of model (1)."""
    phi, theta, psi = euler_rad
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    ss, cs = math.sin(psi), math.cos(psi)
    return (cs * st * cp + ss * sp, ss * st * cp - cs * sp, ct * cp)


def tilt_rad(thrust_enu: Vec3) -> float:
    return math.atan2(math.hypot(thrust_enu[0], thrust_enu[1]), thrust_enu[2])


def hold_with_acc(acc_enu_mps2: Vec3) -> FlatReference:
    """Stand at the hover point but ask for a feed-forward acceleration."""
    zero = (0.0, 0.0, 0.0)
    return FlatReference(HOVER_POS_ENU_M, zero, acc_enu_mps2, zero, zero, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Flight:
    """What a closed-loop run recorded, one entry per 400 Hz step (after the step)."""

    times_s: list[float]
    pos_enu_m: list[Vec3]
    tilt_sp_rad: list[float]
    controller: CascadedPid
    plant: CoaxialPlant


def fly(
    gains: PidGains,
    start: VehicleState,
    ref: FlatReference,
    duration_s: float,
    wind_enu_mps: Vec3 = (0.0, 0.0, 0.0),
) -> Flight:
    """Close the loop controller -> FCU mixer -> plant for ``duration_s`` of simulated time."""
    plant = CoaxialPlant(VEHICLE, start)
    ctrl = make_pid(gains)
    times, positions, tilts = [], [], []
    for k in range(round(duration_s / DT_S)):
        state = plant.state
        out = ctrl.update(k * DT_S, state, ref)
        cmd = mix(out.inputs, state.euler_rad, state.euler_rate_rad_s, VEHICLE).commands
        state = plant.step(cmd, wind_enu_mps, DT_S)
        times.append(state.time_s)
        positions.append(state.pos_enu_m)
        tilts.append(tilt_rad(ctrl.thrust_sp_enu_mps2))
    return Flight(times, positions, tilts, ctrl, plant)


def errors_after(flight: Flight, target: Vec3, t_from_s: float) -> list[float]:
    pairs = zip(flight.times_s, flight.pos_enu_m, strict=True)
    return [math.dist(p, target) for t, p in pairs if t >= t_from_s]


# --- the parameter table ----------------------------------------------------------------------


def test_param_table_holds_px4_defaults_and_mavlink_names() -> None:
    """Given the table, when read by name, then defaults are §7(a)'s and names fit MAVLink."""
    specs = param_specs(PidGains)
    assert all(len(spec.name) <= PARAM_NAME_MAX_CHARS for spec in specs)
    assert len({spec.name for spec in specs}) == len(specs)
    values = param_values(PidGains())
    assert {name: values[name] for name in PX4_DEFAULTS} == PX4_DEFAULTS


def test_tuned_set_changes_only_the_retuned_gains() -> None:
    """Given PID_TUNED, when compared with the defaults, then only §7(a)'s re-tuned gains differ."""
    tuned = param_values(PID_TUNED)
    defaults = param_values(PidGains())
    assert {name: tuned[name] for name in TUNED} == TUNED
    changed = {name for name in tuned if tuned[name] != defaults[name]}
    assert changed <= set(TUNED)
    # the rate-loop I gains are not part of the re-tune
    for name in ("MC_ROLLRATE_I", "MC_PITCHRATE_I", "MC_YAWRATE_I"):
        assert tuned[name] == defaults[name]


def test_controller_has_the_protocol_shape_and_refuses_a_bad_period() -> None:
    """Given a CascadedPid, when typed as Controller, then it has a name; dt <= 0 is refused."""
    ctrl: Controller = make_pid()
    assert ctrl.name == "pid"
    with pytest.raises(ValueError, match="dt_s"):
        CascadedPid(PidGains(), VEHICLE, 0.0)


# --- known answers of a single step -------------------------------------------------------------


@pytest.mark.parametrize("gain_set", GAIN_SETS)
@pytest.mark.parametrize("yaw_rad", [0.0, 1.0, -3.0])
def test_hover_trim_at_the_reference_is_exact(gain_set: str, yaw_rad: float) -> None:
    """Given the vehicle at rest on a hold reference, when stepped, then u1 = g_m and u2..u4 = 0."""
    ctrl = make_pid(GAIN_SETS[gain_set])
    nav = VehicleState.hover(HOVER_POS_ENU_M, yaw_rad)
    ref = FlatReference.hold(HOVER_POS_ENU_M, yaw_rad)
    for step in range(3):  # the first step and the ones after it (filter and integrators live)
        out = ctrl.update(step * DT_S, nav, ref)
        assert out.inputs.u1_mps2 == G_MPS2
        assert (out.inputs.u2_rad_s2, out.inputs.u3_rad_s2, out.inputs.u4_rad_s2) == (0, 0, 0)
        assert out.saturated == (False, False, False, False)
        assert out.disturbance_acc_enu_mps2 is None


def test_forward_acceleration_demand_pitches_nose_down_without_roll() -> None:
    """Given a pure +x acceleration demand at yaw 0, when stepped, then pitch > 0 and roll = 0.

    ENU/FLU, ZYX: positive pitch tilts b3 toward +x (the sθ term of ẍ in model (1)).
    """
    ctrl = make_pid()
    out = ctrl.update(0.0, VehicleState.hover(HOVER_POS_ENU_M), hold_with_acc((1.0, 0.0, 0.0)))
    phi_d, theta_d, _ = ctrl.attitude_sp_rad
    assert theta_d == pytest.approx(math.atan2(1.0, G_MPS2), abs=ANGLE_ROUNDING_RAD)
    assert phi_d == 0.0
    assert out.inputs.u3_rad_s2 > 0.0
    assert out.inputs.u2_rad_s2 == 0.0


def test_leftward_acceleration_demand_rolls_negative_without_pitch() -> None:
    """Given a pure +y acceleration demand at yaw 0, when stepped, then roll < 0 and pitch = 0.

    Positive roll tilts thrust toward -y in ENU (the −cψ sφ term of ÿ), so +y needs negative roll.
    """
    ctrl = make_pid()
    out = ctrl.update(0.0, VehicleState.hover(HOVER_POS_ENU_M), hold_with_acc((0.0, 1.0, 0.0)))
    phi_d, theta_d, _ = ctrl.attitude_sp_rad
    assert phi_d == pytest.approx(-math.atan2(1.0, G_MPS2), abs=ANGLE_ROUNDING_RAD)
    assert theta_d == 0.0
    assert out.inputs.u2_rad_s2 < 0.0
    assert out.inputs.u3_rad_s2 == 0.0


@pytest.mark.parametrize("yaw_rad", [0.0, 0.7, -2.5, math.pi])
@pytest.mark.parametrize("thrust_enu", [(1.0, 0.0, 3.7), (-0.4, 1.3, 3.0), (2.0, -2.0, 2.5)])
def test_desired_attitude_points_body_z_along_thrust(yaw_rad: float, thrust_enu: Vec3) -> None:
    """Given a thrust vector and a yaw, when inverted to roll and pitch, then b3 is along F."""
    phi_d, theta_d = desired_roll_pitch(thrust_enu, yaw_rad)
    b3 = body_z_enu((phi_d, theta_d, yaw_rad))
    norm = math.hypot(*thrust_enu)
    assert b3 == pytest.approx(tuple(f / norm for f in thrust_enu), abs=1e-12)


def test_yaw_error_takes_the_short_way_across_pi() -> None:
    """Given ψ_r = π − 0.025, ψ = −π + 0.025, when stepped, then yaw acts on −0.05 rad, not 2π."""
    across = make_pid().update(
        0.0,
        VehicleState.hover(HOVER_POS_ENU_M, -math.pi + 0.025),
        FlatReference.hold(HOVER_POS_ENU_M, math.pi - 0.025),
    )
    plain = make_pid().update(
        0.0, VehicleState.hover(HOVER_POS_ENU_M, 0.05), FlatReference.hold(HOVER_POS_ENU_M, 0.0)
    )
    # 0.05 rad * MC_YAW_P 2.8 * MC_YAWRATE_P 8 = 1.12 rad/s^2, inside the 4 rad/s^2 limit
    assert plain.inputs.u4_rad_s2 == pytest.approx(-1.12)
    assert across.inputs.u4_rad_s2 == pytest.approx(plain.inputs.u4_rad_s2, abs=1e-9)


def test_yaw_error_of_exactly_half_a_turn_is_plus_pi() -> None:
    """Given ψ_r − ψ = −π exactly, when stepped, then it is wrapped to +π, as is +π itself.

    (−π, π] makes the half-turn choice independent of which side the numbers come from.
    """
    from_below = make_pid().update(
        0.0,
        VehicleState.hover(HOVER_POS_ENU_M, 0.5 * math.pi),
        FlatReference.hold(HOVER_POS_ENU_M, -0.5 * math.pi),
    )
    from_above = make_pid().update(
        0.0,
        VehicleState.hover(HOVER_POS_ENU_M, -0.5 * math.pi),
        FlatReference.hold(HOVER_POS_ENU_M, 0.5 * math.pi),
    )
    # π * 2.8 * 8 = 70 rad/s^2 demand: both clip at +4 rad/s^2
    assert (
        from_below.inputs.u4_rad_s2 == from_above.inputs.u4_rad_s2 == VEHICLE.ang_acc_max_yaw_rad_s2
    )


@pytest.mark.parametrize("gain_set", GAIN_SETS)
@pytest.mark.parametrize("target_enu_m", [(1e4, 0.0, 3.0), (-3e3, 7e3, 3.0), (0.0, -1e6, 3.0)])
def test_tilt_limit_holds_for_a_huge_position_error(gain_set: str, target_enu_m: Vec3) -> None:
    """Given a target kilometres away, when stepped, then F and the attitude tilt at most 35 deg.

    Vertical priority: the vertical thrust still holds the weight, only the horizontal part is cut.
    """
    ctrl = make_pid(GAIN_SETS[gain_set])
    out = ctrl.update(0.0, VehicleState.hover(HOVER_POS_ENU_M), FlatReference.hold(target_enu_m))
    thrust = ctrl.thrust_sp_enu_mps2
    assert tilt_rad(thrust) == pytest.approx(TILT_MAX_RAD, abs=ANGLE_ROUNDING_RAD)
    assert thrust[2] == G_MPS2
    phi_d, theta_d, _ = ctrl.attitude_sp_rad
    assert math.acos(math.cos(phi_d) * math.cos(theta_d)) <= TILT_MAX_RAD + ANGLE_ROUNDING_RAD
    assert ctrl.tilt_limited_steps == 1
    # level now and asked to tilt hard: the roll/pitch acceleration demand exceeds 10 rad/s^2
    assert out.saturated[1] or out.saturated[2]
    assert not out.saturated[0]  # the collective is the hover value, inside its range


@pytest.mark.parametrize("gain_set", GAIN_SETS)
def test_tilt_limit_holds_in_a_long_closed_loop_dash(gain_set: str) -> None:
    """Given a target 1 km east, when flown for 10 s, then the commanded tilt never exceeds 35 deg.

    The altitude holds within 2 cm (measured 0.7-1.7 cm): the horizontal part is what gives way.
    """
    start = VehicleState.hover(HOVER_POS_ENU_M)
    flight = fly(GAIN_SETS[gain_set], start, FlatReference.hold((1000.0, 0.0, 3.0)), 10.0)
    assert max(flight.tilt_sp_rad) <= TILT_MAX_RAD + ANGLE_ROUNDING_RAD
    altitude_dev_m = max(abs(p[2] - HOVER_POS_ENU_M[2]) for p in flight.pos_enu_m)
    assert altitude_dev_m < 0.02, f"altitude deviated {altitude_dev_m:.4f} m"
    assert flight.pos_enu_m[-1][0] > 50.0  # it did go (2.6 m/s^2 for 10 s, speed capped at 12)


def test_saturated_collective_is_flagged_and_its_integrator_stops() -> None:
    """Given a target far above, when held there, then u1 is flagged and z does not integrate."""
    ctrl = make_pid()
    nav = VehicleState.hover(HOVER_POS_ENU_M)
    ref = FlatReference.hold((0.0, 0.0, 500.0))
    for step in range(400):
        out = ctrl.update(step * DT_S, nav, ref)
    assert out.saturated[0]
    assert out.inputs.u1_mps2 == VEHICLE.u1_max_mps2
    assert ctrl.velocity_integrator_enu_mps2[2] == 0.0


def test_integrators_do_not_wind_up_while_the_outputs_saturate() -> None:
    """Given a huge xy error held for 1 s, when stepped, then saturated loops do not integrate."""
    ctrl = make_pid()
    nav = VehicleState.hover(HOVER_POS_ENU_M)
    ref = FlatReference.hold((1e4, 0.0, 3.0))
    for step in range(400):
        out = ctrl.update(step * DT_S, nav, ref)
    assert out.saturated[2]  # u3 at +10 rad/s^2
    assert ctrl.tilt_limited_steps == 400
    assert ctrl.velocity_integrator_enu_mps2[0] == 0.0
    assert ctrl.rate_integrator_rad_s2[1] == 0.0


def test_rate_integrator_is_clamped_at_its_limit() -> None:
    """Given a small rate error that saturates nothing, when held 10 s, then I stops at its limit.

    Roll-rate error 0.05 rad/s * MC_ROLLRATE_I 10 = 0.5 rad/s^2 per second reaches the 3 rad/s^2
    limit after 6 s; u2 = 20 * 0.05 + 3 = 4 rad/s^2 stays inside the 10 rad/s^2 limit.
    """
    ctrl = make_pid()
    nav = VehicleState(0.0, HOVER_POS_ENU_M, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (-0.05, 0.0, 0.0))
    ref = FlatReference.hold(HOVER_POS_ENU_M)
    for step in range(4000):
        out = ctrl.update(step * DT_S, nav, ref)
    assert ctrl.rate_integrator_rad_s2[0] == PidGains().roll_int_lim_rad_s2
    assert not out.saturated[1]


# --- bad numbers --------------------------------------------------------------------------------


def _with_nan(state: VehicleState, field: str) -> VehicleState:
    values = list(getattr(state, field))
    values[1] = math.nan
    return VehicleState(
        **{
            "time_s": state.time_s,
            "pos_enu_m": state.pos_enu_m,
            "vel_enu_mps": state.vel_enu_mps,
            "euler_rad": state.euler_rad,
            "euler_rate_rad_s": state.euler_rate_rad_s,
            field: tuple(values),
        }
    )


@pytest.mark.parametrize("field", ["pos_enu_m", "vel_enu_mps", "euler_rad", "euler_rate_rad_s"])
def test_nan_navigation_holds_the_last_command_and_is_counted(field: str) -> None:
    """Given a controller mid-flight, when a nav sample holds a NaN, then the last command is held.

    The rejected sample leaves no trace: afterwards the controller matches a twin that never saw it.
    """
    ctrl, twin = make_pid(), make_pid()
    ref = FlatReference.hold((0.5, -0.2, 3.3), 0.3)
    nav = VehicleState(0.0, (0.1, 0.0, 3.0), (0.2, -0.1, 0.05), (0.02, 0.01, 0.2), (0.0, 0.1, 0.0))
    for step in range(10):
        held = ctrl.update(step * DT_S, nav, ref)
        twin.update(step * DT_S, nav, ref)
    out = ctrl.update(10 * DT_S, _with_nan(nav, field), ref)
    assert out == held
    assert ctrl.rejected_inputs == 1
    assert all(math.isfinite(u) for u in (out.inputs.u1_mps2, out.inputs.u2_rad_s2))
    assert ctrl.update(11 * DT_S, nav, ref) == twin.update(10 * DT_S, nav, ref)


def test_nan_on_the_first_step_gives_hover_trim() -> None:
    """Given a fresh controller, when the first nav sample is NaN, then it commands hover trim."""
    ctrl = make_pid()
    nav = _with_nan(VehicleState.hover(HOVER_POS_ENU_M), "pos_enu_m")
    out = ctrl.update(0.0, nav, FlatReference.hold(HOVER_POS_ENU_M))
    assert out == ControlOutput(ctrl.hover_output().inputs, (False,) * 4, None)
    assert out.inputs.u1_mps2 == G_MPS2
    assert ctrl.rejected_inputs == 1


def test_infinite_reference_is_rejected_too() -> None:
    """Given a reference with an infinite velocity, when stepped, then it is refused and counted."""
    ctrl = make_pid()
    zero = (0.0, 0.0, 0.0)
    ref = FlatReference(HOVER_POS_ENU_M, (math.inf, 0.0, 0.0), zero, zero, zero, 0.0, 0.0, 0.0)
    out = ctrl.update(0.0, VehicleState.hover(HOVER_POS_ENU_M), ref)
    assert out.inputs.u1_mps2 == G_MPS2
    assert ctrl.rejected_inputs == 1


# --- closed loop on the plant -------------------------------------------------------------------

STEP_SETTLE_BY_S = 10.0
STEP_TOLERANCE_M = 0.02
STEP_RUN_S = 15.0  # 5 s beyond the settling deadline, to see that it stays settled


@pytest.mark.parametrize("gain_set", GAIN_SETS)
@pytest.mark.parametrize(("axis", "yaw_rad"), [(0, 0.0), (1, 0.0), (2, 0.0), (0, 1.0)])
def test_one_metre_step_settles_within_ten_seconds(
    gain_set: str, axis: int, yaw_rad: float
) -> None:
    """Given hover, when the reference steps 1 m along x, y or z, then |e| < 2 cm from t = 10 s on.

    Measured: settled to 2 cm by 5.1-5.3 s (defaults) and 1.4-2.9 s (tuned); overshoot <= 9 %.
    The overshoot bound of 25 % and the tilt bound of 45 deg only catch a divergence.
    """
    target = list(HOVER_POS_ENU_M)
    target[axis] += 1.0
    target_enu_m = (target[0], target[1], target[2])
    start = VehicleState.hover(HOVER_POS_ENU_M, yaw_rad)
    ref = FlatReference.hold(target_enu_m, yaw_rad)
    flight = fly(GAIN_SETS[gain_set], start, ref, STEP_RUN_S)

    late = errors_after(flight, target_enu_m, STEP_SETTLE_BY_S)
    assert max(late) < STEP_TOLERANCE_M, f"error {max(late):.4f} m after {STEP_SETTLE_BY_S} s"
    overshoot_m = max(p[axis] for p in flight.pos_enu_m) - target_enu_m[axis]
    assert overshoot_m < 0.25, f"overshoot {overshoot_m:.3f} m"
    final = flight.plant.state
    assert math.acos(math.cos(final.euler_rad[0]) * math.cos(final.euler_rad[1])) < 0.01
    assert max(flight.tilt_sp_rad) <= TILT_MAX_RAD + ANGLE_ROUNDING_RAD
    assert flight.controller.rejected_inputs == 0


WIND_ENU_MPS = (3.0, 0.0, 0.0)


@pytest.mark.parametrize("gain_set", GAIN_SETS)
def test_constant_wind_is_rejected_by_the_integrators(gain_set: str) -> None:
    """Given hover in a steady 3 m/s east wind, when flown 25 s, then |e| < 1 cm from t = 20 s on.

    First the disturbance is shown to arrive (d = c_x v_w = 0.45 m/s^2 at rest, and the vehicle is
    pushed downwind). Measured after 20 s: 3.6 mm (defaults), < 0.1 mm (tuned).
    """
    start = VehicleState.hover(HOVER_POS_ENU_M)
    ref = FlatReference.hold(HOVER_POS_ENU_M)
    probe = CoaxialPlant(VEHICLE, start)
    disturbance = probe.translational_disturbance_mps2(WIND_ENU_MPS)
    assert disturbance[0] == pytest.approx(VEHICLE.drag_xy_per_s * WIND_ENU_MPS[0])
    assert disturbance[0] > 0.0

    flight = fly(GAIN_SETS[gain_set], start, ref, 25.0, WIND_ENU_MPS)
    pushed_m = max(p[0] for t, p in zip(flight.times_s, flight.pos_enu_m, strict=True) if t <= 5.0)
    assert pushed_m > 0.01, f"the wind moved the vehicle only {pushed_m:.4f} m downwind"

    late = errors_after(flight, HOVER_POS_ENU_M, 20.0)
    assert max(late) < 0.01, f"steady error {max(late):.4f} m after 20 s"
    # at rest the integrator alone cancels the drag: -c_x v_w, 2 % for the remaining transient
    integrator_x = flight.controller.velocity_integrator_enu_mps2[0]
    assert integrator_x == pytest.approx(-disturbance[0], rel=0.02)
