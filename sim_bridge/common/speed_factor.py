"""The ``--speed`` argument shared by the SITL processes and the log replayer."""

from __future__ import annotations

import argparse
import math


def parse_speed(text: str) -> float | None:
    """``max`` -> None (as fast as possible); else a positive finite factor of real time."""
    if text.strip().lower() == "max":
        return None
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"speed must be a number or 'max', got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"speed must be positive and finite, got {text!r}")
    return value
