"""When a slow sensor captures a sample on the simulator's step grid, and when it arrives.

A sensor of rate ``rate_hz`` on a loop of step ``dt_s`` captures sample j at the first grid
index k with k dt >= j / rate (:func:`sim_bridge.sensors.measurement_noise.fix_index`), and its
sample reaches the FCU ``latency_steps`` steps later: the latency is rounded to whole steps,
because a sample is taken of a simulated state and the simulator has states only on its grid.

The grid index restarts at lift-off. Before it, it is the step number; from the first step in
flight on, it counts flight steps from 0. So the captures in flight fall on the same flight
steps, and draw the same noise, however long the vehicle sat on the pad (the pad time depends
on how soon a ground station started the mission: wall-clock time).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Generic, TypeVar

from sim_bridge.sensors.measurement_noise import fix_index

T = TypeVar("T")


def whole_steps(duration_s: float, dt_s: float) -> int:
    """``duration_s`` as the nearest whole number of ``dt_s`` steps (>= 0)."""
    if not (math.isfinite(duration_s) and duration_s >= 0.0):
        raise ValueError(f"a latency must be finite and >= 0 s, got {duration_s}")
    return round(duration_s / dt_s)


class SampleSchedule(Generic[T]):
    """The capture grid and the latency delay line of one sensor.

    Call :meth:`capture_due` once per step, in step order, with the step's grid index and
    whether it is in flight; hand each captured sample to :meth:`send_later`; then
    :meth:`arrived` gives the sample (at most one) that reaches the FCU at this step.
    """

    def __init__(self, rate_hz: float, dt_s: float, latency_s: float) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f"a sensor rate must be finite and > 0 Hz, got {rate_hz}")
        self.rate_hz = float(rate_hz)
        self.dt_s = float(dt_s)
        self.latency_steps = whole_steps(latency_s, dt_s)
        self._last: tuple[bool, int] | None = None  # (in flight, index of the last capture)
        self._pending: deque[tuple[int, T]] = deque()  # (arrival step, sample), in order
        self._step = -1

    def capture_due(self, step: int, grid_index: int, in_flight: bool) -> bool:
        """Whether the sensor captures a sample at ``step`` (grid index ``grid_index``); the
        first step on the pad and the first in flight always capture."""
        self._step = step
        j = fix_index(grid_index, self.rate_hz, self.dt_s)
        key = (in_flight, j)
        if self._last is not None and self._last == key:
            return False
        self._last = key
        return True

    def send_later(self, sample: T) -> None:
        """Queue ``sample``, captured at the current step, for its arrival step."""
        self._pending.append((self._step + self.latency_steps, sample))

    def arrived(self) -> T | None:
        """The sample whose latency ends at the current step, or None."""
        if self._pending and self._pending[0][0] <= self._step:
            return self._pending.popleft()[1]
        return None
