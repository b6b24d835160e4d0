"""ESTIMATOR_STATUS and the SYS_STATUS bits of the onboard estimator.

The estimator's health (``fcu.estimation.health.EstimatorStatus``) reaches a ground station as
ESTIMATOR_STATUS (its flags, test ratios and accuracies) and as SYS_STATUS's VISION_POSITION and
LASER_POSITION bits, which MAVSDK reads for ``is_local_position_ok`` (offboard.md §4.1).
"""

from __future__ import annotations

import dataclasses

from pymavlink.dialects.v20 import common as mavlink2

from fcu.estimation.health import EstimatorFlags, EstimatorStatus
from fcu.mission.flight_modes import FlightMode
from fcu.telemetry.messages import TelemetrySnapshot, build, sys_status_bits
from sim_bridge.common.geodesy import LocalTangentPlane
from sim_bridge.common.state import VehicleState
from sim_bridge.plant.actuators import ActuatorCommands

AIDED = (
    EstimatorFlags.ATTITUDE
    | EstimatorFlags.VELOCITY_HORIZ
    | EstimatorFlags.VELOCITY_VERT
    | EstimatorFlags.POS_HORIZ_REL
    | EstimatorFlags.POS_VERT_AGL
    | EstimatorFlags.PRED_POS_HORIZ_REL
)
STATUS = EstimatorStatus(
    time_usec=5_000_000,
    flags=AIDED,
    vel_ratio=0.01,
    pos_horiz_ratio=0.02,
    pos_vert_ratio=0.03,
    hagl_ratio=0.04,
    mag_ratio=0.05,
    tas_ratio=0.0,
    pos_horiz_accuracy=0.12,
    pos_vert_accuracy=0.02,
    vision_lost=False,
    vision_rejected=False,
    imu_lost=False,
    dead_reckoning=False,
)
VISION = mavlink2.MAV_SYS_STATUS_SENSOR_VISION_POSITION
LASER = mavlink2.MAV_SYS_STATUS_SENSOR_LASER_POSITION
GYRO = mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO


def _snapshot(estimator: EstimatorStatus | None, nav_ok: bool = True) -> TelemetrySnapshot:
    return TelemetrySnapshot(
        time_usec=5_000_000,
        nav=VehicleState.hover((0.0, 0.0, 3.0)),
        reference=None,
        ltp=LocalTangentPlane(),
        armed=True,
        mode=FlightMode.MISSION,
        landed_state=mavlink2.MAV_LANDED_STATE_IN_AIR,
        system_status=mavlink2.MAV_STATE_ACTIVE,
        actuators=ActuatorCommands.idle(),
        disturbance_acc_enu_mps2=None,
        nav_ok=nav_ok,
        imu_ok=True,
        sim_link_ok=True,
        arming_checks_ok=True,
        stalls=0,
        estimator=estimator,
    )


def test_estimator_status_carries_the_estimators_flags_ratios_and_accuracies():
    name, fields = build(mavlink2.MAVLINK_MSG_ID_ESTIMATOR_STATUS, _snapshot(STATUS))
    assert name == "ESTIMATOR_STATUS"
    assert fields["flags"] == int(AIDED)
    assert (fields["vel_ratio"], fields["pos_horiz_ratio"], fields["pos_vert_ratio"]) == (
        0.01,
        0.02,
        0.03,
    )
    assert (fields["hagl_ratio"], fields["mag_ratio"]) == (0.04, 0.05)
    assert (fields["pos_horiz_accuracy"], fields["pos_vert_accuracy"]) == (0.12, 0.02)
    mavlink2.MAVLink_estimator_status_message(**fields).pack(mavlink2.MAVLink(None, 1, 1))


def test_the_ideal_path_reports_every_solution_flag_and_no_error():
    _, fields = build(mavlink2.MAVLINK_MSG_ID_ESTIMATOR_STATUS, _snapshot(None))
    assert fields["flags"] == int(AIDED)
    assert fields["pos_horiz_accuracy"] == fields["pos_vert_accuracy"] == 0.0


def test_vision_and_laser_bits_follow_the_aids_the_estimator_fuses():
    present, enabled, health = sys_status_bits(_snapshot(STATUS))
    assert present & VISION and present & LASER and enabled & VISION and enabled & LASER
    assert health & VISION and health & LASER
    no_vision = dataclasses.replace(STATUS, flags=AIDED & ~EstimatorFlags.POS_HORIZ_REL)
    _, _, health = sys_status_bits(_snapshot(no_vision))
    assert not health & VISION and health & LASER
    _, _, health = sys_status_bits(_snapshot(STATUS, nav_ok=False))  # not ready yet
    assert not health & (VISION | LASER)


def test_an_imu_fault_clears_the_imu_health_bits():
    _, _, health = sys_status_bits(_snapshot(dataclasses.replace(STATUS, imu_lost=True)))
    assert not health & GYRO


def test_the_ideal_path_has_no_vision_or_laser_bits():
    present, _, _ = sys_status_bits(_snapshot(None))
    assert not present & (VISION | LASER)
