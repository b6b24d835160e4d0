"""QGroundControl ``.params`` files: write and parse, pure except the two file-system edges.

The format (QGC ``docs/en/qgc-dev-guide/file_formats/parameters.md``, mavlink-protocol.md §2.7)
is ``#`` comment lines, then one row per parameter::

    <sysid>\\t<compid>\\t<name>\\t<value>\\t<MAV_PARAM_TYPE>

:func:`write_params` and :func:`parse_params` read and write symmetrically: integer types are
written as integers; REAL32 values as the shortest ``%g`` text that reads back to the very
same float32. Parameters travel as float32 on the wire, so a REAL32 value *is* a float32:
printing the Python double (``repr(float32(0.1))`` is ``0.10000000149011612``) would be exact
but noisy, ``'%.9g'`` always reads back but shows ``0.100000001``; the shortest text among
``%.1g`` ... ``%.9g`` that reads back exactly gives ``0.1`` and loses nothing (9 significant
digits always suffice for float32, so the search ends), written as Python's ``repr`` of that
decimal (``10.0``, not ``1e+01``), the same number. The check uses the parser's own
conversion, so the round trip is exact by construction.

Every problem with a file is a :class:`ParamsFileError` whose message is one sentence naming
the file, the line and the problem. Only :func:`load_params_file` and :func:`save_params_file`
touch the file system.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from gcs.text_files import read_small_text
from sim_bridge.common.params import PARAM_NAME_MAX_CHARS
from sim_bridge.wire.param_server import MAV_PARAM_TYPE_REAL32, encode_bytewise

MAX_FILE_BYTES = 1_000_000  # QGC's PX4 table (~1500 rows) is ~50 kB; larger is not a params file
COLUMNS = 5
DEFAULT_STACK = "mars-sitl (PX4-like)"

MAV_PARAM_TYPE_REAL64 = 10
# MAV_PARAM_TYPE (common.xml) of the integer types -> the range the type holds
INTEGER_RANGES = {
    1: (0, 2**8 - 1),  # UINT8
    2: (-(2**7), 2**7 - 1),  # INT8
    3: (0, 2**16 - 1),  # UINT16
    4: (-(2**15), 2**15 - 1),  # INT16
    5: (0, 2**32 - 1),  # UINT32
    6: (-(2**31), 2**31 - 1),  # INT32
    7: (0, 2**64 - 1),  # UINT64
    8: (-(2**63), 2**63 - 1),  # INT64
}
KNOWN_TYPES = frozenset({*INTEGER_RANGES, MAV_PARAM_TYPE_REAL32, MAV_PARAM_TYPE_REAL64})


class ParamsFileError(ValueError):
    """A ``.params`` file that cannot be read, parsed or written; the message is one sentence."""


@dataclass(frozen=True, slots=True)
class ParamRow:
    """One row of a ``.params`` file: ``value`` is an int for integer types, else a float."""

    system_id: int
    component_id: int
    name: str
    value: int | float
    param_type: int


def as_float32(value: float) -> float:
    """``value`` rounded to the nearest float32 (OverflowError beyond float32's range).

    REAL32 travels bytewise, i.e. as the float32 itself, so the shared bytewise encoder is
    exactly this rounding.
    """
    try:
        return encode_bytewise(value, MAV_PARAM_TYPE_REAL32)
    except (OverflowError, struct.error):
        raise OverflowError(f"{value!r} does not fit a 32-bit float") from None


def float32_text(value: float) -> str:
    """The shortest text that reads back (through :func:`as_float32`) to ``value``'s float32."""
    f32 = as_float32(value)
    for digits in range(1, 10):
        text = f"{f32:.{digits}g}"
        try:
            if as_float32(float(text)) == f32:
                return repr(float(text))  # the same number, as Python writes it: 10.0, not 1e+01
        except OverflowError:
            continue  # near float32's largest value a short text rounds beyond it
    raise AssertionError(f"float32 {f32!r} needs more than 9 digits")  # cannot happen


def value_text(value: float, param_type: int) -> str:
    """How ``value`` of ``param_type`` is written in a row (raises ValueError if it cannot be)."""
    if not math.isfinite(value):
        raise ValueError(f"{value!r} is not a finite number")
    if param_type in INTEGER_RANGES:
        low, high = INTEGER_RANGES[param_type]
        if value != int(value) or not low <= int(value) <= high:
            raise ValueError(f"{value!r} is not a whole number in [{low}, {high}]")
        return str(int(value))
    if param_type == MAV_PARAM_TYPE_REAL32:
        return float32_text(value)
    if param_type == MAV_PARAM_TYPE_REAL64:
        return repr(float(value))
    raise ValueError(f"MAV_PARAM_TYPE {param_type} is not a known type")


def write_params(rows: Iterable[ParamRow], *, stack: str = DEFAULT_STACK) -> str:
    """The ``.params`` text of ``rows`` with QGC's header (vehicle = the first row's sysid)."""
    rows = list(rows)
    system_id = rows[0].system_id if rows else 1
    lines = [
        f"# Onboard parameters for Vehicle {system_id}",
        "#",
        f"# Stack: {stack}",
        "#",
        "# Vehicle-Id Component-Id Name Value Type",
    ]
    for row in rows:
        try:
            shown = value_text(row.value, row.param_type)
        except (ValueError, OverflowError) as exc:
            raise ParamsFileError(f"parameter {row.name} cannot be written: {exc}") from None
        fields = (row.system_id, row.component_id, row.name, shown, row.param_type)
        lines.append("\t".join(str(f) for f in fields))
    return "\n".join(lines) + "\n"


def parse_params(text: str, name: str = "<params>") -> list[ParamRow]:
    """The rows of ``.params`` text, in file order; ParamsFileError on the first bad line."""
    rows: list[ParamRow] = []
    seen: dict[tuple[int, int, str], int] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        where = f"{name} line {number}"
        row = _parse_row(stripped, where)
        key = (row.system_id, row.component_id, row.name)
        if key in seen:
            raise ParamsFileError(
                f"{where}: {row.name} of component {row.component_id} is already set on line"
                f" {seen[key]}"
            )
        seen[key] = number
        rows.append(row)
    return rows


def _parse_row(line: str, where: str) -> ParamRow:
    # QGC separates with tabs; names never hold blanks, so any run of blanks separates too
    fields = line.split()
    if len(fields) != COLUMNS:
        raise ParamsFileError(
            f"{where}: expected {COLUMNS} columns (Vehicle-Id Component-Id Name Value Type),"
            f" found {len(fields)}"
        )
    sys_text, comp_text, param_name, value_raw, type_text = fields
    system_id = _id_field(sys_text, "Vehicle-Id", where)
    component_id = _id_field(comp_text, "Component-Id", where)
    if len(param_name) > PARAM_NAME_MAX_CHARS or not param_name.isascii():
        raise ParamsFileError(
            f"{where}: parameter name {param_name!r} is not ASCII of at most"
            f" {PARAM_NAME_MAX_CHARS} characters"
        )
    try:
        param_type = int(type_text)
    except ValueError:
        raise ParamsFileError(
            f"{where}: type {type_text!r} is not a MAV_PARAM_TYPE number"
        ) from None
    if param_type not in KNOWN_TYPES:
        raise ParamsFileError(f"{where}: type {param_type} is not a known MAV_PARAM_TYPE (1-10)")
    value = _value_field(value_raw, param_type, f"{where}: value of {param_name}")
    return ParamRow(system_id, component_id, param_name, value, param_type)


def _id_field(text: str, column: str, where: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise ParamsFileError(f"{where}: {column} {text!r} is not a whole number") from None
    if not 0 <= value <= 255:
        raise ParamsFileError(f"{where}: {column} {value} is outside the MAVLink ids 0-255")
    return value


def _value_field(text: str, param_type: int, what: str) -> int | float:
    try:
        number = float(text)
    except ValueError:
        raise ParamsFileError(f"{what} {text!r} is not a number") from None
    if not math.isfinite(number):
        raise ParamsFileError(f"{what} is {text!r}; parameters must be finite numbers")
    if param_type in INTEGER_RANGES:
        low, high = INTEGER_RANGES[param_type]
        try:
            whole = int(text)  # exact for big integers, which float() would round
        except ValueError:
            if number != int(number):
                raise ParamsFileError(f"{what} {text!r} is not a whole number") from None
            whole = int(number)
        if not low <= whole <= high:
            raise ParamsFileError(f"{what} {whole} is outside [{low}, {high}] for its type")
        return whole
    if param_type == MAV_PARAM_TYPE_REAL64:
        return number
    try:
        return as_float32(number)
    except OverflowError:
        raise ParamsFileError(f"{what} {text!r} does not fit a 32-bit float") from None


# --- edges -------------------------------------------------------------------------------------


def load_params_file(path: str | Path) -> list[ParamRow]:
    """Read and parse a ``.params`` file."""
    text = read_small_text(path, max_bytes=MAX_FILE_BYTES, error=ParamsFileError)
    return parse_params(text, str(path))


def save_params_file(
    path: str | Path, rows: Iterable[ParamRow], *, stack: str = DEFAULT_STACK
) -> None:
    """Write ``rows`` as a ``.params`` file (the text is built before the file is opened)."""
    text = write_params(rows, stack=stack)
    try:
        Path(path).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise ParamsFileError(f"{path} cannot be written: {exc.strerror or exc}") from None
