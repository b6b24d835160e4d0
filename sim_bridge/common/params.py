"""Declared parameter tables.

A parameter table is a frozen dataclass whose fields are declared with :func:`param`: each field
carries its MAVLink name (at most 16 characters), default, range, unit and description. The
dataclass is the only source of defaults, and :func:`param_specs` / :func:`with_params` are the
only way values are read from or written to it by name (the MAVLink parameter protocol will
use exactly these two functions).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

T = TypeVar("T")

PARAM_NAME_MAX_CHARS = 16  # MAVLink PARAM_VALUE.param_id is char[16]


class ParamError(ValueError):
    """A parameter name or value was refused; the message is one sentence naming it."""


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One row of a parameter table."""

    name: str
    field: str
    default: float
    minimum: float
    maximum: float
    unit: str
    description: str
    integer: bool = False  # sent as MAV_PARAM_TYPE_INT32 (enums, flags, counts)

    def check(self, value: float) -> float:
        """Return ``value`` as a float, or raise :class:`ParamError` saying why it is refused."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ParamError(f"parameter {self.name} must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ParamError(f"parameter {self.name} must be finite, got {value}")
        if self.integer and value != round(value):
            raise ParamError(f"parameter {self.name} takes whole numbers, got {value:g}")
        if not self.minimum <= value <= self.maximum:
            raise ParamError(
                f"parameter {self.name} = {value:g} is outside [{self.minimum:g}, {self.maximum:g}]"
                f" {self.unit}"
            )
        return value


def param(
    default: float,
    *,
    name: str,
    minimum: float,
    maximum: float,
    unit: str,
    description: str,
    integer: bool = False,
) -> Any:
    """Declare a dataclass field as a parameter-table row."""
    if len(name) > PARAM_NAME_MAX_CHARS:
        raise ValueError(f"parameter name {name!r} is longer than {PARAM_NAME_MAX_CHARS} chars")
    if not minimum <= default <= maximum:
        raise ValueError(f"default of {name} is outside its own range")
    meta = {
        "name": name,
        "min": minimum,
        "max": maximum,
        "unit": unit,
        "doc": description,
        "integer": integer,
    }
    return dataclasses.field(default=default, metadata={"param": meta})


def param_specs(table: type | object) -> tuple[ParamSpec, ...]:
    """All rows of a parameter table (a class or an instance), in declaration order."""
    rows = []
    for f in dataclasses.fields(table):  # type: ignore[arg-type]
        meta = f.metadata.get("param")
        if meta is None:
            continue
        rows.append(
            ParamSpec(
                name=meta["name"],
                field=f.name,
                default=float(f.default),
                minimum=meta["min"],
                maximum=meta["max"],
                unit=meta["unit"],
                description=meta["doc"],
                integer=meta["integer"],
            )
        )
    return tuple(rows)


def param_values(table: object) -> dict[str, float]:
    """The current values of a table instance, by parameter name."""
    return {spec.name: float(getattr(table, spec.field)) for spec in param_specs(table)}


def with_params(table: T, values: Mapping[str, float]) -> T:
    """A copy of ``table`` with the named parameters set, each checked against its row."""
    by_name = {spec.name: spec for spec in param_specs(table)}
    changes = {}
    for name, value in values.items():
        spec = by_name.get(name)
        if spec is None:
            raise ParamError(f"unknown parameter {name!r}")
        changes[spec.field] = spec.check(value)
    return dataclasses.replace(table, **changes)  # type: ignore[type-var]
