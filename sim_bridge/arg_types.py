"""argparse types shared by the command lines (``mars-sitl``, ``mars-gcs``): each turns one
argument into a value or an ``ArgumentTypeError`` sentence naming what was wrong."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

from sim_bridge.sim_params import SEED_MAX


def finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive_float(text: str) -> float:
    value = finite_float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text!r}")
    return value


def whole_number_in(low: int, high: int, what: str) -> Callable[[str], int]:
    """An argparse type for a whole number in [low, high], named ``what`` in the error."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{what} must be {low}..{high}, got {value}")
        return value

    return parse


udp_port = whole_number_in(1, 65535, "a UDP port")
instance = whole_number_in(0, 99, "the instance")
system_id = whole_number_in(1, 255, "a system id")
seed = whole_number_in(0, SEED_MAX, "the seed")  # SIM_SEED is an INT32 parameter
