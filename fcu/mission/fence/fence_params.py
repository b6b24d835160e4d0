"""The geofence's parameter table (GF_*), with PX4's names, units and defaults where PX4 has
them (its navigator's geofence parameters)."""

from __future__ import annotations

from dataclasses import dataclass

from sim_bridge.common.params import param

# GF_ACTION values, numbered as PX4's (4, PX4's flight termination, would drop a Mars
# helicopter without a parachute out of the sky: here it lands).
GF_ACTION_NONE = 0
GF_ACTION_WARN = 1
GF_ACTION_HOLD = 2
GF_ACTION_RETURN = 3
GF_ACTION_TERMINATE = 4
GF_ACTION_LAND = 5


@dataclass(frozen=True, slots=True)
class GeofenceParams:
    """What a breach of the fence does, the distance limits around home and the margin."""

    action: int = param(
        GF_ACTION_HOLD,
        name="GF_ACTION",
        minimum=0,
        maximum=5,
        unit="enum",
        description="on a fence breach in the air: 0 none, 1 warn, 2 hold, 3 return, 4 land"
        " (terminate in PX4), 5 land",
        integer=True,
    )
    max_hor_dist_m: float = param(
        0.0,
        name="GF_MAX_HOR_DIST",
        minimum=0.0,
        maximum=10_000.0,
        unit="m",
        description="largest horizontal distance from home; 0 disables the limit",
    )
    max_ver_dist_m: float = param(
        0.0,
        name="GF_MAX_VER_DIST",
        minimum=0.0,
        maximum=10_000.0,
        unit="m",
        description="largest height above home; 0 disables the limit",
    )
    # PX4 has no margin of its own (ArduPilot's FENCE_MARGIN is 2 m): the default flight's
    # largest error (truth against reference) is 0.19 m in the README, so 1 m keeps a tracked
    # path off the fence with room for the braking of a hold
    margin_m: float = param(
        1.0,
        name="GF_MARGIN",
        minimum=0.0,
        maximum=100.0,
        unit="m",
        description="distance a mission's path must keep inside the fence at upload",
    )
