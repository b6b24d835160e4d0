"""When a SITL process should stop: Ctrl-C, SIGTERM, or its launcher gone.

Both processes poll the function :func:`stop_on_signals` returns. Besides the signals it
watches the parent process: if ``mars-sitl run`` dies without stopping its children (even by
SIGKILL), they are re-parented and notice it here, instead of running on at full speed.
"""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Callable

PARENT_CHECK_S = 0.02  # a launcher's death is noticed within this, plus one poll


def stop_on_signals(*, with_parent: bool = True) -> Callable[[], bool]:
    """Install SIGINT/SIGTERM handlers; the returned function says whether to stop."""
    received: list[int] = []
    parent = os.getppid()

    def handler(signum: int, frame: object) -> None:
        del frame
        received.append(signum)

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)

    next_check_s = 0.0

    def should_stop() -> bool:
        # called several times per lockstep step: the parent (a system call) is looked at
        # at most every PARENT_CHECK_S of wall time
        nonlocal next_check_s
        if received:
            return True
        if not with_parent:
            return False
        now = time.monotonic()
        if now < next_check_s:
            return False
        next_check_s = now + PARENT_CHECK_S
        return os.getppid() != parent

    return should_stop
