"""Parameter table of the navigator: cruise limits, acceptance radius, takeoff, landing, return.

The ranges keep the references within what the flat controller can track. It has no tilt
limit of its own, so the acceleration limit is the tilt limit: a horizontal acceleration a
needs a tilt of atan(a / g_m), 15 deg at the default 1 m/s^2 and 28 deg at the 2 m/s^2 maximum
under Mars gravity (3.711 m/s^2).
"""

from __future__ import annotations

from dataclasses import dataclass

from sim_bridge.common.params import param


@dataclass(frozen=True, slots=True)
class NavParams:
    """Limits and set-points of the automatic modes (takeoff, hold, mission, return, land)."""

    speed_mps: float = param(
        2.0,
        name="NAV_SPEED",
        minimum=0.1,
        maximum=10.0,
        unit="m/s",
        description="cruise speed of missions, repositions and returns (Ingenuity flew 10 m/s)",
    )
    accel_mps2: float = param(
        1.0,
        name="NAV_ACCEL",
        minimum=0.1,
        maximum=2.0,
        unit="m/s^2",
        description="acceleration limit of every automatic move; it bounds the tilt",
    )
    yaw_rate_rad_s: float = param(
        0.5,
        name="NAV_YAW_RATE",
        minimum=0.05,
        maximum=2.0,
        unit="rad/s",
        description="yaw-rate limit of every automatic move",
    )
    acceptance_radius_m: float = param(
        0.5,
        name="NAV_ACC_RAD",
        minimum=0.05,
        maximum=20.0,
        unit="m",
        description="waypoint acceptance radius (3D) when a mission item gives none",
    )
    # PX4's MIS_DIST_1WP (mission_params.c: 900 m default, 0 disables), checked as PX4 does
    # against the vehicle's current position, here when the mission is uploaded
    first_wp_dist_max_m: float = param(
        900.0,
        name="MIS_DIST_1WP",
        minimum=0.0,
        maximum=10_000.0,
        unit="m",
        description="largest horizontal distance from the vehicle to the first waypoint of an"
        " uploaded mission (a farther one is refused); 0 disables the check",
    )
    # PX4 has no distance limit on DO_REPOSITION (only its geofence): the same 900 m as
    # MIS_DIST_1WP keeps a goto typed for another planet's coordinates on the ground
    reposition_dist_max_m: float = param(
        900.0,
        name="NAV_REPOS_DIST",
        minimum=0.0,
        maximum=10_000.0,
        unit="m",
        description="largest horizontal distance from the vehicle of a DO_REPOSITION target"
        " (a farther one is denied); 0 disables the check",
    )
    takeoff_alt_m: float = param(
        2.5,
        name="NAV_TKO_ALT",
        minimum=0.5,
        maximum=100.0,
        unit="m",
        description="takeoff altitude above the ground when none is given",
    )
    land_speed_mps: float = param(
        0.5,
        name="NAV_LAND_SPD",
        minimum=0.1,
        maximum=1.0,
        unit="m/s",
        description="descent speed limit of landings (touchdowns above 1 m/s count as hard)",
    )
    rtl_alt_m: float = param(
        5.0,
        name="NAV_RTL_ALT",
        minimum=0.0,
        maximum=100.0,
        unit="m",
        description="return altitude above home; a return climbs to max(current, this) first",
    )
    land_time_s: float = param(
        1.0,
        name="NAV_LAND_T",
        minimum=0.1,
        maximum=10.0,
        unit="s",
        description="time on the ground, still, before a landing is declared complete",
    )
