"""Where a process's wall time per lockstep step goes: named sections, summed, per step.

Each process of the lockstep times the sections of its step with ``time.perf_counter`` (two
clock reads per section, about 0.1 us) and prints one line at exit; ``mars-sitl bench``
collects the lines of both processes. Wall time only measures; the flight never reads it.

The sections of a process add up to its wall time, except :data:`TURN_AROUND`, which spans
several of them: the time from the end of the wait that brought the peer's frame to the send
of the frame the peer waits for (the FCU: a step in, its answer out; the simulator: an answer
in, the next step out). The two turn-arounds are the lockstep's critical path; what a step
takes beyond their sum is the hops and whichever side's other work outlasts the other's turn.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

TURN_AROUND = "turn-around"  # peer's frame in to our frame out (spans other sections)

_LINE = re.compile(r"^(?P<who>[\w-]+): per step \((?P<steps>\d+) steps\): (?P<body>.*)$")
_ITEM = re.compile(r"^(?P<name>[^,]+) (?P<us>[\d.]+) us$")


@dataclass(slots=True)
class StepCosts:
    """Seconds spent in each named section (names without commas), in the order first seen."""

    seconds: dict[str, float] = field(default_factory=dict)

    def add(self, name: str, seconds: float) -> None:
        self.seconds[name] = self.seconds.get(name, 0.0) + seconds

    def line(self, who: str, steps: int) -> str:
        """``who: per step (N steps): plant 12.3 us, ...``: what :func:`parse_line` reads."""
        per = ", ".join(
            f"{name} {1e6 * total / max(steps, 1):.1f} us" for name, total in self.seconds.items()
        )
        return f"{who}: per step ({steps} steps): {per}"


def parse_line(line: str) -> tuple[str, int, dict[str, float]] | None:
    """``(who, steps, {section: us per step})`` of a :meth:`StepCosts.line`, else None."""
    found = _LINE.match(line.strip())
    if found is None:
        return None
    items = {}
    for part in found["body"].split(", "):
        item = _ITEM.match(part)
        if item is None:
            return None
        items[item["name"]] = float(item["us"])
    return found["who"], int(found["steps"]), items
