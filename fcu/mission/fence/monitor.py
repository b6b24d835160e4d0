"""The flight against the fence: a breach is reported once, when the vehicle leaves it.

Checked on the navigation position at every control step in the air (simulated time, the
same steps for the same flight). A breach fires on the step the vehicle goes from inside to
outside; it fires again only after the vehicle has been back inside, as PX4's geofence
does, so the failsafe it triggers is not re-entered on every step while it acts.
"""

from __future__ import annotations

from dataclasses import dataclass

from fcu.mission.fence.checks import violation
from fcu.mission.fence.fence_items import Fence
from fcu.mission.fence.fence_params import GeofenceParams
from sim_bridge.common.state import Vec3


@dataclass(frozen=True, slots=True)
class Breach:
    """The vehicle has just left the fence at ``pos_enu_m``; ``reason`` says how."""

    t_s: float
    pos_enu_m: Vec3
    reason: str


class FenceMonitor:
    """Breach detection over a fence and the GF_* limits (both replaceable between steps)."""

    def __init__(self, fence: Fence | None = None) -> None:
        self.fence = fence or Fence()
        self.breaches = 0
        self._outside = False

    def active(self, params: GeofenceParams) -> bool:
        """True if there is anything to check."""
        return not self.fence.empty or params.max_hor_dist_m > 0.0 or params.max_ver_dist_m > 0.0

    @property
    def outside(self) -> bool:
        """True from a breach until the vehicle is back inside (or the monitor is reset)."""
        return self._outside

    def reset(self) -> None:
        """Forget a breach in progress (on the ground, or with a new fence)."""
        self._outside = False

    def check(
        self,
        t_s: float,
        pos_enu_m: Vec3,
        params: GeofenceParams,
        home_enu_m: Vec3 = (0.0, 0.0, 0.0),
    ) -> Breach | None:
        """The breach that begins at this step, or None."""
        if not self.active(params):
            self._outside = False
            return None
        reason = violation(self.fence, params, pos_enu_m, home_enu_m)
        if not reason:
            self._outside = False
            return None
        if self._outside:
            return None
        self._outside = True
        self.breaches += 1
        return Breach(t_s, pos_enu_m, reason)
