"""The parameter protocol from the ground station (mavlink-protocol.md §2.7), as MAVSDK does it.

* :func:`list_params` sends PARAM_REQUEST_LIST, collects PARAM_VALUE by index until
  ``param_count`` have arrived or 2 s pass without a new one (MAVSDK: 4 x 0.5 s), then asks
  for each missing index with PARAM_REQUEST_READ.
* :func:`get_param` / :func:`set_param` send one request and wait 0.5 s for the PARAM_VALUE,
  resending up to 17 times (MAVSDK's timeout; its 5 retries fail 1.8 % of requests at 30 %
  loss each way, see :data:`PARAM_RETRIES`). A set whose echo carries another value than the
  one asked for raises :class:`ParamError` saying what the vehicle kept and quoting its
  STATUSTEXT refusal when one arrived.
* Non-float values travel bytewise in the float field (the FCU advertises
  MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE); the encoder and decoder are the ones the
  FCU and the simulator use, :mod:`sim_bridge.wire.param_server`.
* :func:`apply_params` loads the rows of a ``.params`` file (:mod:`gcs.params_file`) into the
  vehicle, writing only what differs.

The FCU is component 1; the simulator's SIM_* parameters are component 25 of the same system,
reached through the FCU's routing.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

from gcs.link import (
    AUTOPILOT_COMPONENT_ID,
    SIM_COMPONENT_ID,
    GcsError,
    GcsLink,
    GcsTimeoutError,
    Message,
)
from gcs.params_file import ParamRow, as_float32, value_text
from sim_bridge.common.params import PARAM_NAME_MAX_CHARS
from sim_bridge.wire.param_server import (
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    decode_bytewise,
    encode_bytewise,
)
from sim_bridge.wire.param_service import param_name

PARAM_TIMEOUT_S = 0.5  # MAVSDK mavlink_parameter_client: per get/set attempt
# Resends after the first attempt. MAVSDK makes 5, but a request and its PARAM_VALUE both get
# through a link losing 30 % each way with 0.7^2 = 0.49, so 6 sends all fail with 0.51^6 =
# 1.8 %; 18 sends fail with 0.51^18 = 5.5e-6, and a dead link is declared after 9 s.
PARAM_RETRIES = 17
LIST_SILENCE_S = 4 * PARAM_TIMEOUT_S  # MAVSDK: get-all is complete after 2 s without news
REFUSAL_WAIT_S = 0.5  # the FCU sends its STATUSTEXT right after the echo; loopback needs ~ms
VEHICLE_COMPONENTS = (AUTOPILOT_COMPONENT_ID, SIM_COMPONENT_ID)
SUPPORTED_TYPES = {MAV_PARAM_TYPE_INT32: "INT32", MAV_PARAM_TYPE_REAL32: "REAL32"}  # PX4's two
COMPONENT_NAMES = {AUTOPILOT_COMPONENT_ID: "the autopilot", SIM_COMPONENT_ID: "the simulator"}

Progress = Callable[[int, int], None]


class ParamError(GcsError):
    """A parameter could not be read or written; the message is one sentence."""


class ParamTimeoutError(ParamError, GcsTimeoutError):
    """A parameter request was not answered, after every retry."""


@dataclass(frozen=True, slots=True)
class ParamValue:
    """One parameter of one component: ``value`` is an int for INT32, the float32 for REAL32."""

    name: str
    value: int | float
    param_type: int
    component: int


@dataclass(frozen=True, slots=True)
class ApplyResult:
    """What :func:`apply_params` did with each row of a file."""

    set_count: int
    unchanged_count: int
    refused: tuple[str, ...]  # one sentence per refused row

    @property
    def refused_count(self) -> int:
        return len(self.refused)


# --- pure helpers ------------------------------------------------------------------------------


def _component(system_id: int, component: int) -> str:
    known = COMPONENT_NAMES.get(component)
    return f"component {component}{f' ({known})' if known else ''} of system {system_id}"


def _type_name(param_type: int) -> str:
    return SUPPORTED_TYPES.get(param_type, f"type {param_type}")


def decode_value(msg: Message, component: int) -> ParamValue:
    """A PARAM_VALUE message as a :class:`ParamValue` (ParamError for types PX4 does not use)."""
    name = param_name(msg.param_id)
    if msg.param_type not in SUPPORTED_TYPES:
        raise ParamError(
            f"{name} of component {component} has MAV_PARAM_TYPE {msg.param_type}; this ground"
            " station decodes only INT32 and REAL32 (the types PX4 uses)"
        )
    value = decode_bytewise(msg.param_value, msg.param_type)
    shown: int | float = int(value) if msg.param_type == MAV_PARAM_TYPE_INT32 else value
    return ParamValue(name, shown, msg.param_type, component)


def wanted_value(name: str, value: float, param_type: int) -> tuple[int | float, float]:
    """(the value the vehicle should hold, the float that carries it bytewise) for a set."""
    if param_type not in SUPPORTED_TYPES:
        raise ParamError(f"{name} has MAV_PARAM_TYPE {param_type}; only INT32 and REAL32 are set")
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ParamError(f"{name} must be set to a finite number, not {value!r}")
    if param_type == MAV_PARAM_TYPE_REAL32:
        try:
            f32 = as_float32(value)
        except OverflowError as exc:
            raise ParamError(f"{name} cannot be set: {exc}") from None
        return f32, f32
    if value != int(value) or not -(2**31) <= int(value) < 2**31:
        raise ParamError(f"{name} is INT32 and takes whole numbers in 32 bits, not {value!r}")
    whole = int(value)
    wire = encode_bytewise(whole, param_type)
    # 2^22 INT32 values are signalling-NaN bit patterns; a Python float (a double) quiets them,
    # so they cannot cross pymavlink's float field intact
    if int(decode_bytewise(wire, param_type)) != whole:
        raise ParamError(
            f"{name} = {whole} cannot travel bytewise: its bits are a signalling NaN, which"
            " pymavlink's float field does not carry intact"
        )
    return whole, wire


def to_rows(values: Iterable[ParamValue], system_id: int) -> list[ParamRow]:
    """Parameters as rows of a ``.params`` file of vehicle ``system_id``."""
    return [ParamRow(system_id, v.component, v.name, v.value, v.param_type) for v in values]


# --- talking to the vehicle --------------------------------------------------------------------


def _vehicle_said(link: GcsLink, since: int, name: str) -> str | None:
    """The latest STATUSTEXT after index ``since`` that names ``name``, or None."""
    for text in reversed(link.view.statustexts[since:]):
        if name in text:
            return text
    return None


def _await_refusal(link: GcsLink, since: int, name: str) -> str | None:
    """The vehicle's sentence about ``name``, waiting briefly as it follows the echo."""
    said = _vehicle_said(link, since, name)
    if said is None:
        link.poll(
            "STATUSTEXT",
            lambda m: _vehicle_said(link, since, name) is not None,
            timeout_s=REFUSAL_WAIT_S,
            from_component=None,
        )
        said = _vehicle_said(link, since, name)
    return said


def _request(
    link: GcsLink,
    send: Callable[[], None],
    matches: Callable[[Message], bool],
    component: int,
    name: str | None,
) -> tuple[Message | None, int, str | None]:
    """Send and wait 0.5 s, up to 1 + PARAM_RETRIES times: (the answer or None, sends made,
    refusal).

    A STATUSTEXT naming ``name`` while no answer comes is the vehicle's refusal (an unknown
    name gets no PARAM_VALUE, §2.7): resending would only repeat it, so the loop stops.
    """
    since = len(link.view.statustexts)
    for attempt in range(1, PARAM_RETRIES + 2):
        send()
        msg = link.poll("PARAM_VALUE", matches, timeout_s=PARAM_TIMEOUT_S, from_component=component)
        if msg is not None:
            return msg, attempt, None
        said = None if name is None else _vehicle_said(link, since, name)
        if said is not None:
            return None, attempt, said
    return None, PARAM_RETRIES + 1, None


def _no_answer(
    link: GcsLink, component: int, what: str, request: str, sends: int, said: str | None
) -> ParamError:
    where = _component(link.target[0], component)
    if said is not None:
        return ParamError(f'{where} refused {what}: "{said}"')
    return ParamTimeoutError(
        f"{where} did not answer {what}: no PARAM_VALUE after {sends} {request}"
        f" ({sends - 1} retries, {PARAM_TIMEOUT_S:g} s each)"
    )


def _check_name(name: str) -> bytes:
    raw = name.encode("ascii", errors="replace")
    if not name or len(raw) > PARAM_NAME_MAX_CHARS:
        raise ParamError(f"parameter name {name!r} is not 1-{PARAM_NAME_MAX_CHARS} characters")
    return raw


def get_param(link: GcsLink, name: str, component: int = AUTOPILOT_COMPONENT_ID) -> ParamValue:
    """Read one parameter by name (PARAM_REQUEST_READ, 0.5 s timeout, 17 retries)."""
    raw = _check_name(name)
    system_id = link.target[0]
    msg, sends, said = _request(
        link,
        lambda: link.mav.param_request_read_send(system_id, component, raw, -1),
        lambda m: param_name(m.param_id) == name,
        component,
        name,
    )
    if msg is None:
        raise _no_answer(link, component, f"the read of {name}", "PARAM_REQUEST_READ", sends, said)
    return decode_value(msg, component)


def _read_index(link: GcsLink, component: int, index: int) -> Message | None:
    system_id = link.target[0]
    msg, _, _ = _request(
        link,
        lambda: link.mav.param_request_read_send(system_id, component, b"", index),
        lambda m: m.param_index == index,
        component,
        None,
    )
    return msg


def set_param(
    link: GcsLink,
    name: str,
    value: float,
    component: int = AUTOPILOT_COMPONENT_ID,
    param_type: int | None = None,
) -> ParamValue:
    """Write one parameter and return the value the vehicle echoed (which equals ``value``).

    Without ``param_type`` the parameter is read first to learn its type (MAVSDK does so for
    autopilots other than PX4). The PARAM_SET is resent when no echo comes within 0.5 s, up to
    17 times; an echo with another value raises :class:`ParamError`.
    """
    raw = _check_name(name)
    if param_type is None:
        param_type = get_param(link, name, component).param_type
    wanted, wire = wanted_value(name, value, param_type)
    system_id = link.target[0]
    since = len(link.view.statustexts)
    msg, sends, said = _request(
        link,
        lambda: link.mav.param_set_send(system_id, component, raw, wire, param_type),
        lambda m: param_name(m.param_id) == name,
        component,
        name,
    )
    if msg is None:
        asked = value_text(wanted, param_type)
        raise _no_answer(link, component, f"setting {name} to {asked}", "PARAM_SET", sends, said)
    echo = decode_value(msg, component)
    if echo.value != wanted:
        said = _await_refusal(link, since, name)
        reason = f': "{said}"' if said is not None else " (it sent no reason)"
        kept, asked = (value_text(v, param_type) for v in (echo.value, wanted))
        raise ParamError(
            f"{_component(system_id, component)} kept {name} = {kept} instead of {asked}{reason}"
        )
    return echo


def list_params(
    link: GcsLink,
    component: int = AUTOPILOT_COMPONENT_ID,
    *,
    progress: Progress | None = None,
) -> list[ParamValue]:
    """Every parameter of ``component``, in index order (see the module docstring)."""
    system_id = link.target[0]
    where = _component(system_id, component)
    first, sends, _ = _request(
        link,
        lambda: link.mav.param_request_list_send(system_id, component),
        lambda m: True,
        component,
        None,
    )
    if first is None:
        raise ParamTimeoutError(
            f"{where} sent no PARAM_VALUE after {sends} PARAM_REQUEST_LIST ({sends - 1} retries,"
            f" {PARAM_TIMEOUT_S:g} s each); is it running?"
        )
    count = first.param_count
    by_index: dict[int, Message] = {}

    def store(msg: Message) -> bool:
        # PX4 sends a hash at index INT16_MAX and echoes of sets may carry no index: skip them
        if not 0 <= msg.param_index < count:
            return False
        if msg.param_count != count:
            raise ParamError(
                f"{where} changed its parameter count from {count} to {msg.param_count} during"
                " the download"
            )
        new = msg.param_index not in by_index
        by_index[msg.param_index] = msg
        if new and progress is not None:
            progress(len(by_index), count)
        return new

    store(first)
    last_news_s = time.monotonic()
    while len(by_index) < count:
        remaining = last_news_s + LIST_SILENCE_S - time.monotonic()
        msg = link.poll("PARAM_VALUE", timeout_s=remaining, from_component=component)
        if msg is None:
            break
        if store(msg):
            last_news_s = time.monotonic()
    missing = [i for i in range(count) if i not in by_index]
    lost = []
    for index in missing:
        msg = _read_index(link, component, index)
        if msg is None:
            lost.append(index)
        else:
            store(msg)
    if lost:
        shown = ", ".join(str(i) for i in lost[:10]) + (" ..." if len(lost) > 10 else "")
        raise ParamTimeoutError(
            f"{where} sent {count - len(lost)} of its {count} parameters; indices {shown} did not"
            f" arrive after {PARAM_RETRIES + 1} PARAM_REQUEST_READ each"
        )
    return [decode_value(by_index[i], component) for i in range(count)]


def list_all(
    link: GcsLink,
    components: Sequence[int] = VEHICLE_COMPONENTS,
    *,
    progress: Progress | None = None,
) -> list[ParamValue]:
    """The parameters of the autopilot and the simulator (or ``components``), in that order.

    A component that does not answer is a :class:`ParamTimeoutError` naming it: in SITL the
    simulator always exists, so its silence is a fault, not something to skip.
    """
    values: list[ParamValue] = []
    for component in components:
        values += list_params(link, component, progress=progress)
    return values


def apply_params(
    link: GcsLink,
    rows: Sequence[ParamRow],
    *,
    progress: Progress | None = None,
    any_system: bool = False,
) -> ApplyResult:
    """Write every row whose value differs from the vehicle's; refused rows are reported.

    The vehicle's parameters are listed first (per component named in ``rows``). A row for a
    parameter the vehicle lacks, of another type than the vehicle's, or whose set the vehicle
    refuses counts as refused with its sentence. Rows of another system id are refused as a
    whole (nothing is written) unless ``any_system``, when they go to the link's vehicle.
    """
    system_id = link.target[0]
    foreign = [row for row in rows if row.system_id != system_id]
    if foreign and not any_system:
        others = ", ".join(str(s) for s in sorted({row.system_id for row in foreign}))
        raise ParamError(
            f"{len(foreign)} of {len(rows)} rows are for system {others} (first"
            f" {foreign[0].name}) but the vehicle is system {system_id}; nothing was written"
            " (pass any_system=True to apply them to this vehicle)"
        )
    vehicle: dict[tuple[int, str], ParamValue] = {}
    for component in dict.fromkeys(row.component_id for row in rows):
        for value in list_params(link, component):
            vehicle[(component, value.name)] = value
    set_count = unchanged = 0
    refused: list[str] = []
    for done, row in enumerate(rows, start=1):
        current = vehicle.get((row.component_id, row.name))
        if current is None:
            refused.append(f"{_component(system_id, row.component_id)} has no {row.name}")
        elif current.param_type != row.param_type:
            refused.append(
                f"{row.name} is {_type_name(row.param_type)} in the file but"
                f" {_type_name(current.param_type)} on the vehicle"
            )
        else:
            try:
                wanted, _ = wanted_value(row.name, row.value, row.param_type)
                if wanted == current.value:
                    unchanged += 1
                else:
                    set_param(link, row.name, wanted, row.component_id, row.param_type)
                    set_count += 1
            except ParamError as exc:
                refused.append(str(exc))
        if progress is not None:
            progress(done, len(rows))
    return ApplyResult(set_count, unchanged, tuple(refused))
