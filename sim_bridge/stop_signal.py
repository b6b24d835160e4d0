"""Ctrl-C and SIGTERM as a flag the process loops poll (both SITL processes use this)."""

from __future__ import annotations

import signal
from collections.abc import Callable


def stop_on_signals() -> Callable[[], bool]:
    """Install SIGINT/SIGTERM handlers; the returned function says whether one arrived."""
    received: list[int] = []

    def handler(signum: int, frame: object) -> None:
        del frame
        received.append(signum)

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    return lambda: bool(received)
