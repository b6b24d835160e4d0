"""The flight task of OFFBOARD mode: the streamed setpoints through the setpoint follower.

The navigator runs it as the one step of the OFFBOARD plan. It starts from the reference the
vehicle was flying (or standing on), so the reference stays continuous at the switch, and
holds that reference (braking it to rest within the limits) until the first setpoint after
the switch arrives, as PX4 does. Setpoints are pushed with the simulated time of their
arrival; the limits are the navigator's (NAV_SPEED, NAV_ACCEL, NAV_YAW_RATE), the vertical
acceleration within VERTICAL_ACCEL_MPS2 as take-offs are, for the thrust margin the tilt into
the wind needs. It never arrives: it runs until the mode changes.
"""

from __future__ import annotations

from fcu.guidance.reference import FlatReference
from fcu.guidance.setpoint_follower import FollowerLimits, SetpointFollower, SetpointTarget
from fcu.mission.flight_tasks import VERTICAL_ACCEL_MPS2, TaskKind
from fcu.mission.nav_params import NavParams


def follower_limits(params: NavParams) -> FollowerLimits:
    """The limits of the offboard reference: the automatic modes' own."""
    return FollowerLimits(
        speed_mps=params.speed_mps,
        accel_xy_mps2=params.accel_mps2,
        accel_z_mps2=min(params.accel_mps2, VERTICAL_ACCEL_MPS2),
        yaw_rate_rad_s=params.yaw_rate_rad_s,
    )


class OffboardTask:
    """Follows the setpoints pushed into it; a :class:`fcu.mission.flight_tasks.FlightTask`."""

    __slots__ = ("follower",)

    def __init__(self, t0_s: float, start: FlatReference, params: NavParams) -> None:
        self.follower = SetpointFollower(t0_s, start, follower_limits(params))

    @property
    def kind(self) -> TaskKind:
        return TaskKind.MOVE

    def push(self, t_s: float, target: SetpointTarget) -> None:
        self.follower.set_target(t_s, target)

    def reference_at(self, t_s: float) -> FlatReference:
        return self.follower.update(t_s)

    def arrived(self, t_s: float) -> bool:
        return False
