"""When a SITL process should stop: Ctrl-C, SIGTERM, or its launcher gone.

Both processes poll the function :func:`stop_on_signals` returns. Besides the signals it
watches the parent process: if ``mars-sitl run`` dies without stopping its children (even by
SIGKILL), they are re-parented and notice it here, instead of running on at full speed.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable


def stop_on_signals(*, with_parent: bool = True) -> Callable[[], bool]:
    """Install SIGINT/SIGTERM handlers; the returned function says whether to stop."""
    received: list[int] = []
    parent = os.getppid()

    def handler(signum: int, frame: object) -> None:
        del frame
        received.append(signum)

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)

    def should_stop() -> bool:
        return bool(received) or (with_parent and os.getppid() != parent)

    return should_stop
