"""Waiting for the peer's next lockstep frame: a short spin or the kernel, whichever is faster.

At ``--speed max`` each process of the lockstep waits for the other's frame once per step,
for about as long as the other process computes (a tenth of a millisecond). A blocking
``select`` puts the process to sleep, and waking it again costs tens of microseconds on each
side of an idle machine: as much as the whole codec. Polling the socket without sleeping (a
spin) avoids that, but on a loaded machine a spinning process takes the core its peer needs
and the step gets slower instead.

:class:`SpinWait` therefore measures which is faster here and now: it alternates short trials
of both ways (spin for at most ``spin_s``, then block; or block at once), compares the mean
wait of the waits that got a frame, keeps the faster way for the next stretch of waits, then
tries both again. Spinning must win clearly (``SPIN_MARGIN``) to be kept, so a paced run, whose
waits are as long either way, blocks and costs no CPU.
"""

from __future__ import annotations

import select
import time
from collections.abc import Callable, Sequence
from typing import Any

DEFAULT_SPIN_S = 0.001  # several times a step's compute on either side; bounded waste
TRIAL_WAITS = 200  # waits per trial of each way (half a second of flight at 400 Hz)
KEEP_WAITS = 4000  # waits the faster way is kept before both are tried again
SPIN_MARGIN = 0.9  # spinning is kept only if its mean wait is under 90 % of blocking's


class SpinWait:
    """``select`` for readable sockets: spinning first or blocking, whichever is faster."""

    def __init__(self, spin_s: float = DEFAULT_SPIN_S) -> None:
        self.spin_s = spin_s
        self.spinning = spin_s > 0.0  # the way used now; trials start with spinning
        self._phase_left = TRIAL_WAITS if self.spinning else -1  # -1: never spin
        self._trial = 0  # 0: trying to spin, 1: trying to block, 2: keeping the faster
        self._sum_s = 0.0
        self._samples = 0
        self._spin_mean_s = 0.0
        self.spun_ready = 0  # waits answered while spinning

    def wait(
        self,
        readers: Sequence[Any],
        timeout_s: float,
        idle: Callable[[], bool] | None = None,
    ) -> list[Any]:
        """The readers that are readable within ``timeout_s`` (an empty list: none).

        ``idle()`` is work that may be done meanwhile, a little at a time: it is called between
        polls while it returns True (there is more), and until then before blocking."""
        clock = time.perf_counter
        started = clock()
        poll = select.select
        ready: list[Any] = []
        if idle is not None:
            while not ready and idle():
                ready = poll(readers, (), (), 0.0)[0]
            if ready:
                if self._phase_left >= 0:
                    self._sample(clock() - started)
                return ready
            timeout_s = max(0.0, timeout_s - (clock() - started))
        if self.spinning and timeout_s > 0.0:
            end = clock() + min(self.spin_s, timeout_s)
            while not ready:
                ready = poll(readers, (), (), 0.0)[0]
                if clock() >= end:
                    break
            if ready:
                self.spun_ready += 1
            else:
                timeout_s = max(0.0, timeout_s - self.spin_s)
        if not ready:
            ready = select.select(readers, (), (), timeout_s)[0]
        if ready and self._phase_left >= 0:
            self._sample(clock() - started)
        return ready

    def _sample(self, waited_s: float) -> None:
        self._sum_s += waited_s
        self._samples += 1
        self._phase_left -= 1
        if self._phase_left > 0:
            return
        mean = self._sum_s / self._samples
        self._sum_s, self._samples = 0.0, 0
        if self._trial == 0:  # spinning tried: now blocking
            self._spin_mean_s = mean
            self._trial, self.spinning, self._phase_left = 1, False, TRIAL_WAITS
        elif self._trial == 1:  # both tried: keep the faster
            self.spinning = self._spin_mean_s < SPIN_MARGIN * mean
            self._trial, self._phase_left = 2, KEEP_WAITS
        else:  # kept long enough: try both again
            self._trial, self.spinning, self._phase_left = 0, True, TRIAL_WAITS
