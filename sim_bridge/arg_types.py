"""argparse types shared by the command lines (``mars-sitl``, ``mars-gcs``): each turns one
argument into a value or an ``ArgumentTypeError`` sentence naming what was wrong."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

from sim_bridge.common.params import ParamError, param_specs
from sim_bridge.sim_params import SEED_MAX, SEED_PARAM, SimParams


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


def sim_param(text: str) -> tuple[str, float]:
    """``NAME=VALUE`` of a simulator parameter (``SIM_*``), checked against its table row.

    ``SIM_SEED`` is refused: ``--seed`` sets it, and one run has one seed.
    """
    name, sep, value_text = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    specs = {spec.name: spec for spec in param_specs(SimParams)}
    spec = specs.get(name)
    if spec is None:
        known = ", ".join(n for n in specs if n != SEED_PARAM)
        raise argparse.ArgumentTypeError(f"unknown simulator parameter {name!r} (known: {known})")
    if name == SEED_PARAM:
        raise argparse.ArgumentTypeError(f"{SEED_PARAM} is set by --seed")
    try:
        value = float(value_text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"parameter {name} must be a number, got {value_text!r}"
        ) from None
    try:
        return name, spec.check(value)
    except ParamError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
