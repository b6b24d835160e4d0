"""The offboard signal: proof of life on the wall clock, refusals counted, the loss fallback.

PX4 (offboard.md §2.1, §2.6): OFFBOARD is available while the last *valid* setpoint message is
younger than ``COM_OF_LOSS_T``; one message is enough, there is no minimum rate. The timeout is
wall-clock time whatever the simulation speed (PX4 SITL scales it by the speed factor for the
same reason): a planner streams at its own wall-clock rate. A refused message is no proof of
life. When the signal is lost in OFFBOARD, armed, the vehicle falls back at once to
``COM_OBL_RC_ACT``; this vehicle has no manual control, so the manual modes that action may
name (Position, Altitude, Stabilized) give way to ``NAV_RCL_ACT``, as PX4 does without RC.
"""

from __future__ import annotations

from collections import Counter

from fcu.mission.flight_modes import FlightMode

REPORT_PERIOD_S = 1.0
"""A refusal of one kind is reported (STATUSTEXT) at most once per second of wall time: a
planner streaming a bad mask at 20 Hz would otherwise flood the link; every one is counted."""

# COM_OBL_RC_ACT: 0 Position, 1 Altitude, 2 Stabilized, 3 Return, 4 Land, 5 Hold
_OBL_ACTIONS: dict[int, FlightMode | None] = {
    0: None,  # manual modes: no manual control here, NAV_RCL_ACT instead
    1: None,
    2: None,
    3: FlightMode.RTL,
    4: FlightMode.LAND,
    5: FlightMode.HOLD,
}
# NAV_RCL_ACT: 1 Hold, 2 Return, 3 Land
_RCL_ACTIONS = {1: FlightMode.HOLD, 2: FlightMode.RTL, 3: FlightMode.LAND}


def fallback_mode(obl_rc_act: int, rcl_act: int) -> FlightMode:
    """The mode OFFBOARD falls back to when its signal is lost (an unknown value: Return)."""
    mode = _OBL_ACTIONS.get(int(obl_rc_act))
    if mode is not None:
        return mode
    return _RCL_ACTIONS.get(int(rcl_act), FlightMode.RTL)


class OffboardSignal:
    """The proof of life and the counts of what came (wall clock ``now_s``, seconds)."""

    def __init__(self) -> None:
        self.last_valid_s: float | None = None
        self.accepted = 0
        self.refused: Counter[str] = Counter()  # by Refusal.kind
        self.losses = 0  # fallbacks taken
        self._reported_s: dict[str, float] = {}

    def accept(self, now_s: float) -> None:
        self.accepted += 1
        self.last_valid_s = now_s

    def refuse(self, kind: str, now_s: float) -> bool:
        """Count a refusal; True if it should be reported now (see REPORT_PERIOD_S)."""
        self.refused[kind] += 1
        last = self._reported_s.get(kind)
        if last is not None and now_s - last < REPORT_PERIOD_S:
            return False
        self._reported_s[kind] = now_s
        return True

    def available(self, now_s: float, loss_timeout_s: float) -> bool:
        """A valid setpoint came within ``loss_timeout_s`` of ``now_s``."""
        return self.last_valid_s is not None and now_s - self.last_valid_s < loss_timeout_s

    def age_s(self, now_s: float) -> float | None:
        return None if self.last_valid_s is None else now_s - self.last_valid_s
