"""Failsafe monitors (pure; times are passed in).

* GCS link loss (mavlink-protocol.md §6): a HEARTBEAT of type GCS refreshes the link, from any
  system, as in PX4. The loss is declared once the link has been seen and then stays silent for
  ``FS_GCS_TIMEOUT`` seconds of *wall-clock* time (ARCHITECTURE.md: timeouts that concern a
  GCS are wall-clock, which also keeps the failsafe honest at ``--speed max``, the problem
  ArduPilot and PX4 users hit with speed-ups, §6.2-6.3). It fires once per loss.
* Simulator data loss: no HIL sensor frame for ``FS_SIM_TIMEOUT`` wall seconds.
* Attitude failure (PX4's failure detector, FD_FAIL_R / FD_FAIL_P and their _TTRI times): the
  estimated roll or pitch beyond its limit for its time in the air, on the simulated clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(slots=True)
class LinkWatch:
    """Presence of a peer from its last message time; ``lost`` fires once per outage."""

    timeout_s: float
    last_seen_s: float | None = None
    lost: bool = False
    outages: int = 0

    def seen(self, now_s: float) -> bool:
        """Record a message; True if this ends an outage (the link is regained)."""
        regained = self.lost
        if self.last_seen_s is not None and now_s < self.last_seen_s:
            return False  # a clock that went back must not shorten the next timeout
        self.last_seen_s = now_s
        self.lost = False
        return regained

    def check(self, now_s: float) -> bool:
        """True exactly once when the link has just been declared lost."""
        if self.lost or self.last_seen_s is None:
            return False
        if now_s - self.last_seen_s >= self.timeout_s:
            self.lost = True
            self.outages += 1
            return True
        return False

    def silence_s(self, now_s: float) -> float | None:
        return None if self.last_seen_s is None else now_s - self.last_seen_s


@dataclass(slots=True)
class NavWatch:
    """The estimator's health in the air, checked on the simulated clock (the same flight
    for the same seed): which fault, if any, the failsafe must act on now.

    Each fault is reported once, on the first check that sees it in the air: the IMU's
    (``imu_lost``, ESTIMATOR_STATUS's ACCEL_ERROR: land at once), then the position aiding's
    (``vision_lost``: no odometry fused for EKF2_EV_TOUT; ``vision_rejected``: its fixes
    rejected for EKF2_EV_REJ_T, e.g. camera and IMU out of sync: FS_NAV_ACTION). A fault that
    clears and comes back is reported again.
    """

    reported: set[str] = field(default_factory=set)

    def check(
        self, *, in_air: bool, imu_lost: bool, vision_lost: bool, vision_rejected: bool
    ) -> str | None:
        """The fault to act on now ("imu", "vision lost", "vision rejected") or None."""
        faults = {"imu": imu_lost, "vision lost": vision_lost, "vision rejected": vision_rejected}
        for name, present in faults.items():
            if not present:
                self.reported.discard(name)
        if not in_air:
            return None
        for name, present in faults.items():
            if present and name not in self.reported:
                self.reported.add(name)
                return name
        return None


@dataclass(slots=True)
class AttitudeFailure:
    """Roll or pitch held beyond its limit: reported once per time in the air."""

    since_s: list[float | None] = field(default_factory=lambda: [None, None])  # roll, pitch
    reported: bool = False

    def reset(self) -> None:
        """On the ground: the next flight starts clean."""
        self.since_s[:] = [None, None]
        self.reported = False

    def check(
        self,
        t_s: float,
        roll_rad: float,
        pitch_rad: float,
        limits_deg: tuple[float, float],
        times_s: tuple[float, float],
    ) -> str | None:
        """What failed ("roll 75 deg > 60", short enough for one STATUSTEXT with its
        sentence), once, or None. A limit of 0 disables its axis."""
        if self.reported:
            return None
        for axis, (name, angle) in enumerate((("roll", roll_rad), ("pitch", pitch_rad))):
            limit = limits_deg[axis]
            beyond = limit > 0.0 and not abs(math.degrees(angle)) <= limit  # NaN is beyond
            if not beyond:
                self.since_s[axis] = None
                continue
            since = self.since_s[axis]
            if since is None:
                self.since_s[axis] = since = t_s
            if t_s - since >= times_s[axis] - 1e-9:
                self.reported = True
                return f"{name} {math.degrees(angle):.0f} deg > {limit:g}"
        return None
