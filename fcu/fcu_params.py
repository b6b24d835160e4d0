"""The FCU's own parameter table: controller choice, failsafes and failure injection.

The other FCU tables are the nominal vehicle model
(:class:`sim_bridge.plant.vehicle.VehicleParams`), the flat controllers' gains
(:class:`fcu.control.flat_gains.FlatGains`) and the navigator's limits
(:class:`fcu.mission.nav_params.NavParams`); the parameter server serves all of them.
"""

from __future__ import annotations

from dataclasses import dataclass

from fcu.control.controllers import CONTROLLERS
from sim_bridge.common.params import param

# FS_GCS_ACTION values, numbered as PX4's NAV_DLL_ACT (mavlink-protocol.md §6.2).
GCS_ACTION_NONE = 0
GCS_ACTION_HOLD = 1
GCS_ACTION_RTL = 2
GCS_ACTION_LAND = 3

# FS_NAV_ACTION values: what the vehicle does in the air when the estimator loses its position
# aiding (no visual odometry fix fused for its timeout). An IMU loss is not covered by it:
# without the IMU there is no attitude, and the vehicle always lands at once.
NAV_ACTION_WARN = 0
NAV_ACTION_LAND = 1


@dataclass(frozen=True, slots=True)
class FcuParams:
    """Controller selection and failsafe settings."""

    controller_type: int = param(
        0,
        name="CTRL_TYPE",
        minimum=0,
        maximum=len(CONTROLLERS) - 1,
        unit="enum",
        description="controller: 0 FESO, 1 LADRC, 2 PID (PX4 defaults), 3 PID re-tuned;"
        " changes only on the ground",
        integer=True,
    )
    gcs_timeout_s: float = param(
        5.0,
        name="FS_GCS_TIMEOUT",
        minimum=2.0,
        maximum=120.0,
        unit="s",
        description="GCS heartbeat loss (wall clock) before FS_GCS_ACTION (ArduPilot default 5 s)",
    )
    gcs_action: int = param(
        GCS_ACTION_RTL,
        name="FS_GCS_ACTION",
        minimum=0,
        maximum=3,
        unit="enum",
        description="action on GCS loss when airborne: 0 none, 1 hold, 2 RTL, 3 land",
        integer=True,
    )
    # 0.5 s, not PX4's 1 s poll: a dead simulator must be reported CRITICAL (STATUSTEXT and
    # HEARTBEAT) within 1 s of wall time, and detection alone would use up a 1 s timeout.
    # 0.5 s is still 200 steps at 400 Hz and several times the longest scheduling pause of a
    # loaded 2-core machine; a sim stall (SIM_STALL_MS, 1 s) is reported as a loss either way.
    sim_timeout_s: float = param(
        0.5,
        name="FS_SIM_TIMEOUT",
        minimum=0.1,
        maximum=30.0,
        unit="s",
        description="wall time without simulator data before it is reported lost (CRITICAL)",
    )
    nav_action: int = param(
        NAV_ACTION_LAND,
        name="FS_NAV_ACTION",
        minimum=0,
        maximum=1,
        unit="enum",
        description="action on loss of position aiding in the air: 0 warn only, 1 land on"
        " dead reckoning (IMU and rangefinder); an IMU loss always lands at once",
        integer=True,
    )
    # OFFBOARD (offboard.md §2.1, §2.6): PX4's names, units and defaults. COM_OF_LOSS_T is
    # wall time at any --speed (PX4 SITL scales it by its speed factor for the same reason).
    offboard_loss_s: float = param(
        1.0,
        name="COM_OF_LOSS_T",
        minimum=0.0,
        maximum=60.0,
        unit="s",
        description="offboard signal timeout (wall clock): a valid setpoint younger than this"
        " makes OFFBOARD available; older, in OFFBOARD, the COM_OBL_RC_ACT fallback is taken",
    )
    # PX4's 6 Terminate and 7 Disarm are left out: in the air either drops the vehicle
    offboard_loss_action: int = param(
        0,
        name="COM_OBL_RC_ACT",
        minimum=0,
        maximum=5,
        unit="enum",
        description="offboard loss fallback: 0 Position, 1 Altitude, 2 Stabilized (without manual"
        " control these three take NAV_RCL_ACT), 3 Return, 4 Land, 5 Hold",
        integer=True,
    )
    # PX4's 0 Disabled, 5 Terminate and 6 Disarm are left out, as above
    manual_loss_action: int = param(
        2,
        name="NAV_RCL_ACT",
        minimum=1,
        maximum=3,
        unit="enum",
        description="action when manual control is missing (always on this vehicle), taken"
        " for an offboard loss that asks for a manual mode: 1 Hold, 2 Return, 3 Land",
        integer=True,
    )
    # PX4's hover thrust: SET_ATTITUDE_TARGET's normalised thrust is thrust / MPC_THR_HOVER
    # times g_m along the body's up axis (fcu.offboard.setpoints.decode_attitude)
    hover_thrust: float = param(
        0.5,
        name="MPC_THR_HOVER",
        minimum=0.1,
        maximum=0.8,
        unit="norm",
        description="collective thrust (0..1) that hovers, for offboard attitude setpoints",
    )
    # PX4's SYS_FAILURE_EN (default 0; PX4 wants a reboot, here it acts at once): MAVSDK's
    # Failure plugin reads it before it sends MAV_CMD_INJECT_FAILURE
    failure_injection: int = param(
        0,
        name="SYS_FAILURE_EN",
        minimum=0,
        maximum=1,
        unit="bool",
        description="1 accepts MAV_CMD_INJECT_FAILURE (simulated sensor failures); 0 refuses it"
        " and clears every failure in force",
        integer=True,
    )
    # PX4's failure detector's attitude check (FD_FAIL_R / FD_FAIL_P, 60 deg; FD_FAIL_R_TTRI /
    # FD_FAIL_P_TTRI, 0.3 s), acted on as ArduPilot's crash check acts: the motors are
    # disarmed, so that a rolled-over vehicle does not drive itself along the ground
    fail_roll_deg: float = param(
        60.0,
        name="FD_FAIL_R",
        minimum=0.0,
        maximum=180.0,
        unit="deg",
        description="estimated roll beyond which, held FD_FAIL_R_TTRI in the air, the vehicle"
        " is disarmed as crashed; 0 disables",
    )
    fail_pitch_deg: float = param(
        60.0,
        name="FD_FAIL_P",
        minimum=0.0,
        maximum=180.0,
        unit="deg",
        description="estimated pitch beyond which, held FD_FAIL_P_TTRI in the air, the vehicle"
        " is disarmed as crashed; 0 disables",
    )
    fail_roll_time_s: float = param(
        0.3,
        name="FD_FAIL_R_TTRI",
        minimum=0.02,
        maximum=5.0,
        unit="s",
        description="time (simulated) the roll must stay beyond FD_FAIL_R",
    )
    fail_pitch_time_s: float = param(
        0.3,
        name="FD_FAIL_P_TTRI",
        minimum=0.02,
        maximum=5.0,
        unit="s",
        description="time (simulated) the pitch must stay beyond FD_FAIL_P",
    )


def controller_name(params: FcuParams) -> str:
    """The registry name of the controller CTRL_TYPE selects."""
    return CONTROLLERS[int(params.controller_type)]


def controller_type(name: str) -> int:
    """CTRL_TYPE for the controller registered as ``name``."""
    return CONTROLLERS.index(name)
