"""Waiting for the peer's next lockstep frame: a short spin or the kernel, whichever is faster.

At ``--speed max`` each process of the lockstep waits for the other's frame once per step,
for about as long as the other process computes (a tenth of a millisecond). A blocking
``select`` puts the process to sleep, and waking it again costs tens of microseconds on each
side of an idle machine: as much as the whole codec. Polling the socket without sleeping (a
spin) avoids that, but on a loaded machine a spinning process takes the core its peer needs
and the step gets slower instead.

:class:`SpinWait` therefore measures which is faster here and now. A trial alternates short
blocks of waits of either way (spin for at most ``spin_s``, then block; or block at once), so a
machine that gets faster or slower during the trial weighs on both alike; the faster way is
kept for the next stretch of waits, then both are tried again. Spinning must win clearly
(``SPIN_MARGIN``) to be kept, so a paced run, whose waits are as long either way, blocks and
costs no CPU. Readiness is checked with one ``poll`` system call on descriptors registered
once, which costs less than ``select`` over objects.
"""

from __future__ import annotations

import select
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

DEFAULT_SPIN_S = 0.001  # several times a step's compute on either side; bounded waste
TRIAL_BLOCK_WAITS = 50  # waits of one way in a row during a trial
TRIAL_BLOCKS = 8  # blocks of a trial, alternately spinning and blocking: 400 waits in all
KEEP_WAITS = 4000  # waits the faster way is kept before both are tried again
# Spinning is kept only if its waits take under 95 % of blocking's. At --speed max it saves
# the sleeping process's wake-up, 15-30 % of a wait on this class of machine; a paced run's
# waits are the same either way (to within a few per cent).
SPIN_MARGIN = 0.95


class SpinWait:
    """``select`` for readable sockets: spinning first or blocking, whichever is faster."""

    def __init__(self, spin_s: float = DEFAULT_SPIN_S) -> None:
        self.spin_s = spin_s
        self.spinning = spin_s > 0.0  # the way used now; a trial starts with spinning
        self._trying = self.spinning  # in a trial (False: keeping a way, or never spinning)
        # timed waits left in this block (or kept stretch); -1: never spinning, never timed
        self._left = TRIAL_BLOCK_WAITS if self.spinning else -1
        self._blocks_left = TRIAL_BLOCKS
        self._waited_s: tuple[list[float], list[float]] = ([], [])  # [blocking, spinning]
        self.trial_medians_s: tuple[float, float] | None = None  # last trial: (spin, block)
        self.spun_ready = 0  # waits answered while spinning
        self.waits = 0  # waits that got a frame
        self.already_there = 0  # of them, those whose frame had come before the wait
        self._polled: Sequence[Any] | None = None  # the readers _poll checks
        self._polled_list: list[Any] = []
        self._poll: Callable[[], list[Any]] = list

    def wait(
        self,
        readers: Sequence[Any],
        timeout_s: float,
    ) -> list[Any]:
        """The readers that are readable within ``timeout_s`` (an empty list: none)."""
        clock = time.perf_counter
        started = clock()
        poll = self._poll_now(readers)
        ready = poll()
        if ready:  # already there: neither way of waiting had a part in it, nothing to time
            self.waits += 1
            self.already_there += 1
            return ready
        if self.spinning and timeout_s > 0.0:
            end = clock() + min(self.spin_s, timeout_s)
            while not ready:
                ready = poll()
                if clock() >= end:
                    break
            if ready:
                self.spun_ready += 1
            else:
                timeout_s = max(0.0, timeout_s - self.spin_s)
        if not ready:
            ready = select.select(readers, (), (), timeout_s)[0]
        if ready:
            self.waits += 1
            if self._left > 0:
                self._sample(clock() - started)
        return ready

    def summary(self) -> str:
        """How many waits, how many found their frame already there, how many of the others
        a spin answered, and the last trial's median waits."""
        waited = self.waits - self.already_there
        share = 100.0 * self.spun_ready / waited if waited else 0.0
        text = (
            f"{self.waits} waits, {self.already_there} with the frame already there,"
            f" {share:.0f} % of the others answered while spinning"
        )
        if self.trial_medians_s is not None:
            spin_us, block_us = (1e6 * median for median in self.trial_medians_s)
            text += (
                f" (last trial, median wait: {spin_us:.0f} us spinning, {block_us:.0f} blocking)"
            )
        return text

    def _poll_now(self, readers: Sequence[Any]) -> Callable[[], list[Any]]:
        """A non-blocking readiness check of ``readers`` (in their order): one ``poll``
        system call on descriptors registered once, cheaper than ``select`` over objects."""
        if readers is self._polled:
            return self._poll
        if list(readers) == self._polled_list:  # the same readers in a new sequence
            self._polled = readers
            return self._poll
        poller = select.poll()
        by_fd = {}
        for reader in readers:
            fd = reader.fileno()
            poller.register(fd, select.POLLIN)
            by_fd[fd] = reader
        order = {fd: i for i, fd in enumerate(by_fd)}

        def poll() -> list[Any]:
            events = poller.poll(0)
            if not events:
                return []
            if len(events) == 1:
                return [by_fd[events[0][0]]]
            return [by_fd[fd] for fd in sorted((fd for fd, _ in events), key=order.get)]

        self._polled, self._polled_list, self._poll = readers, list(readers), poll
        return self._poll

    def _sample(self, waited_s: float) -> None:
        if self._trying:
            self._waited_s[self.spinning].append(waited_s)
        self._left -= 1
        if self._left > 0:
            return
        if not self._trying:  # kept long enough: a new trial, spinning first
            self._trying, self.spinning = True, True
            self._blocks_left, self._left = TRIAL_BLOCKS, TRIAL_BLOCK_WAITS
            self._waited_s = ([], [])
            return
        self._blocks_left -= 1
        if self._blocks_left > 0:  # the next block, the other way
            self.spinning = not self.spinning
            self._left = TRIAL_BLOCK_WAITS
            return
        # medians: a peer's occasional long step (the FCU closing a log chunk takes 2 ms)
        # falls into a block of either way by chance and would swing a mean
        blocking_s, spinning_s = (statistics.median(waits) for waits in self._waited_s)
        self.trial_medians_s = (spinning_s, blocking_s)
        self.spinning = spinning_s < SPIN_MARGIN * blocking_s
        self._trying, self._left = False, KEEP_WAITS
