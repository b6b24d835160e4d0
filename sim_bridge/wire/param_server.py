"""The MAVLink parameter protocol over declared parameter tables (pure core, no I/O).

Both processes serve their tables through this one class: the FCU its vehicle model and
gains, the simulator its SIM_* settings. Messages are plain values here; the process's MAVLink
module packs them. Semantics follow mavlink-protocol.md §2.7: every PARAM_SET is answered with
a PARAM_VALUE carrying the current value, also when the write was refused; the set of names and
their indices never changes after start-up; non-float values travel bytewise in the float
field (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE, as PX4 and MAVSDK do).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from sim_bridge.common.params import ParamError, ParamSpec, param_specs, with_params

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9


def encode_bytewise(value: float, param_type: int) -> float:
    """The float that carries ``value`` in PARAM_VALUE.param_value for ``param_type``."""
    if param_type == MAV_PARAM_TYPE_INT32:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(struct.unpack("<f", struct.pack("<f", value))[0])


def decode_bytewise(wire: float, param_type: int) -> float:
    """The value a PARAM_SET.param_value of ``param_type`` carries."""
    if param_type == MAV_PARAM_TYPE_INT32:
        return float(struct.unpack("<i", struct.pack("<f", wire))[0])
    return float(wire)


@dataclass(frozen=True, slots=True)
class ParamValue:
    """One PARAM_VALUE message: ``wire_value`` is already bytewise-encoded."""

    name: str
    wire_value: float
    param_type: int
    count: int
    index: int


@dataclass(frozen=True, slots=True)
class SetOutcome:
    """The answer to a PARAM_SET: the echo to send, and why the write was refused (or None)."""

    echo: ParamValue | None
    refusal: str | None


# A veto on a write: returns a sentence when the change is not allowed now (e.g. in flight).
SetGuard = Callable[[str, float], str | None]


class ParameterServer:
    """Serves the rows of several parameter tables under one index space."""

    def __init__(self, tables: Sequence[Any], guard: SetGuard | None = None) -> None:
        self._tables: list[Any] = list(tables)
        self._rows: list[tuple[int, ParamSpec]] = []
        for table_index, table in enumerate(self._tables):
            for spec in param_specs(table):
                self._rows.append((table_index, spec))
        names = [spec.name for _, spec in self._rows]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"parameter names declared twice: {', '.join(duplicates)}")
        self._index_of = {spec.name: i for i, (_, spec) in enumerate(self._rows)}
        self._guard = guard
        self.refused_sets = 0

    @property
    def count(self) -> int:
        return len(self._rows)

    def table(self, cls: type) -> Any:
        """The current instance of the table of type ``cls``."""
        for table in self._tables:
            if isinstance(table, cls):
                return table
        raise KeyError(cls.__name__)

    def _value(self, index: int) -> ParamValue:
        table_index, spec = self._rows[index]
        value = getattr(self._tables[table_index], spec.field)
        ptype = MAV_PARAM_TYPE_INT32 if spec.integer else MAV_PARAM_TYPE_REAL32
        return ParamValue(spec.name, encode_bytewise(value, ptype), ptype, self.count, index)

    def list_all(self) -> list[ParamValue]:
        """PARAM_REQUEST_LIST: every parameter, in index order."""
        return [self._value(i) for i in range(self.count)]

    def read(self, name: str, index: int = -1) -> ParamValue | None:
        """PARAM_REQUEST_READ: by ``index`` when >= 0, else by ``name``; None if unknown."""
        if index >= 0:
            return self._value(index) if index < self.count else None
        i = self._index_of.get(name)
        return None if i is None else self._value(i)

    def set(self, name: str, wire_value: float, param_type: int) -> SetOutcome:
        """PARAM_SET: check and apply; the echo carries the value in force afterwards."""
        i = self._index_of.get(name)
        if i is None:
            self.refused_sets += 1
            return SetOutcome(None, f"unknown parameter {name!r}")
        table_index = self._rows[i][0]
        value = decode_bytewise(wire_value, param_type)
        refusal = None
        if self._guard is not None and math.isfinite(value):
            refusal = self._guard(name, value)
        if refusal is None:
            try:
                self._tables[table_index] = with_params(self._tables[table_index], {name: value})
            except ParamError as exc:
                refusal = str(exc)
        if refusal is not None:
            self.refused_sets += 1
        return SetOutcome(self._value(i), refusal)
