"""What the simulator's truth says about a logged flight: the judge of the navigation tests.

The FCU's own telemetry is what its estimator believes; a navigation fault is judged against
the simulator's truth (``/sim/truth/state``, every step) in the MCAP log, on simulated time
(log_time = the fixed epoch + sim time, logs.topics), as ArduPilot's autotest judges a
flight by the SITL's own state. :class:`TruthTrack` holds the true track; :func:`statustexts`
and :func:`messages` give the sim time at which the FCU said or received something, so that a
test can ask where the vehicle truly was at that moment and how it truly touched down.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from pathlib import Path

import orjson

from logs.reader import open_log
from logs.topics import TOPIC_TRUTH, sim_time_s

# the true height above the pad at which the vehicle counts as on the ground: the skids' rest
# height is 0 in the plant, and a hovering vehicle is never within 5 cm of the ground
GROUND_HEIGHT_M = 0.05


@dataclass(frozen=True, slots=True)
class TruthSample:
    t_s: float  # simulated time (the log's clock)
    pos_enu_m: tuple[float, float, float]
    vel_enu_mps: tuple[float, float, float]
    euler_rad: tuple[float, float, float]

    @property
    def horizontal_speed_mps(self) -> float:
        return math.hypot(self.vel_enu_mps[0], self.vel_enu_mps[1])


@dataclass(frozen=True, slots=True)
class Touchdown:
    """The first true ground contact after ``after_s``, and the worst of the 1 s before it."""

    sample: TruthSample  # the step at which the true height first went below GROUND_HEIGHT_M
    descent_mps: float  # true downward speed at contact (> 0 descending)
    horizontal_mps: float  # true horizontal speed at contact
    max_tilt_deg: float  # largest true roll or pitch in the last second before contact


class TruthTrack:
    """The simulator's true state, every step of a logged flight."""

    def __init__(self, samples: list[TruthSample]) -> None:
        if not samples:
            raise AssertionError("the log has no /sim/truth/state: was --send-truth on?")
        self.samples = samples
        self.times = [s.t_s for s in samples]

    @classmethod
    def read(cls, path: Path) -> TruthTrack:
        samples = []
        for msg in open_log(path).iter_messages([TOPIC_TRUTH]):
            rec = orjson.loads(msg.data)
            samples.append(
                TruthSample(
                    sim_time_s(msg.log_time),
                    tuple(rec["pos_enu_m"]),
                    tuple(rec["vel_enu_mps"]),
                    tuple(rec["euler_rad"]),
                )
            )
        return cls(samples)

    def at(self, t_s: float) -> TruthSample:
        """The last true sample at or before ``t_s``."""
        i = bisect.bisect_right(self.times, t_s) - 1
        if i < 0:
            raise AssertionError(f"no truth at {t_s:.3f} s (the log starts at {self.times[0]} s)")
        return self.samples[i]

    def between(self, start_s: float, end_s: float) -> list[TruthSample]:
        lo = bisect.bisect_left(self.times, start_s)
        hi = bisect.bisect_right(self.times, end_s)
        return self.samples[lo:hi]

    def lift_off_s(self) -> float:
        """When the true height first exceeded GROUND_HEIGHT_M."""
        for s in self.samples:
            if s.pos_enu_m[2] > GROUND_HEIGHT_M:
                return s.t_s
        raise AssertionError(f"the vehicle never left the ground (max height {self.top_m():.3f})")

    def top_m(self) -> float:
        return max(s.pos_enu_m[2] for s in self.samples)

    def touchdown(self, after_s: float) -> Touchdown:
        """The first step after ``after_s`` at which the vehicle is truly on the ground."""
        for i in range(bisect.bisect_right(self.times, after_s), len(self.samples)):
            s = self.samples[i]
            if s.pos_enu_m[2] < GROUND_HEIGHT_M:
                before = self.between(s.t_s - 1.0, s.t_s)
                tilt = max(max(abs(b.euler_rad[0]), abs(b.euler_rad[1])) for b in before)
                return Touchdown(s, -s.vel_enu_mps[2], s.horizontal_speed_mps, math.degrees(tilt))
        last = self.samples[-1]
        raise AssertionError(
            f"no true touchdown after {after_s:.2f} s: the log ends at {last.t_s:.2f} s at "
            f"{last.pos_enu_m[2]:.2f} m"
        )

    def max_tilt_deg(self, start_s: float, end_s: float) -> tuple[float, float]:
        """The largest true |roll| or |pitch| (deg) from ``start_s`` to ``end_s``, and when."""
        worst = max(
            self.between(start_s, end_s),
            key=lambda s: max(abs(s.euler_rad[0]), abs(s.euler_rad[1])),
        )
        tilt = max(abs(worst.euler_rad[0]), abs(worst.euler_rad[1]))
        return math.degrees(tilt), worst.t_s


def messages(path: Path, topic: str) -> list[tuple[float, dict]]:
    """Every message of a decoded topic (e.g. ``/mavlink/1/25/ODOMETRY``) with its sim time;
    none when the log has no such topic (the message never went by)."""
    log = open_log(path)
    if topic not in log.channels:
        return []
    return [(sim_time_s(m.log_time), orjson.loads(m.data)) for m in log.iter_messages([topic])]


def statustexts(path: Path, system_id: int = 1) -> list[tuple[float, str]]:
    """The FCU's STATUSTEXTs with the sim time at which it sent each; a text longer than one
    message (50 characters) comes in chunks of one ``id`` and is put back together."""
    texts: list[tuple[float, str]] = []
    open_id = None
    for t, m in messages(path, f"/mavlink/{system_id}/1/STATUSTEXT"):
        if m["id"] != 0 and m["id"] == open_id and m.get("chunk_seq", 0) > 0:
            texts[-1] = (texts[-1][0], texts[-1][1] + m["text"])
        else:
            texts.append((t, m["text"]))
        open_id = m["id"] if m["id"] != 0 else None
    return texts


def first_text(texts: list[tuple[float, str]], fragment: str) -> float:
    """The sim time of the first STATUSTEXT containing ``fragment``."""
    for t, text in texts:
        if fragment in text:
            return t
    raise AssertionError(f"no STATUSTEXT with {fragment!r} in the log: {texts}")
