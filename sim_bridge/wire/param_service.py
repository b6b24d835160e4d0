"""The parameter protocol on the wire, shared by the FCU and the simulator (§2.7).

:class:`sim_bridge.wire.param_server.ParameterServer` holds the semantics; this module only turns
decoded ``PARAM_*`` messages into its calls and its answers into ``PARAM_VALUE`` messages, so
both processes speak the protocol the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from sim_bridge.wire.param_server import ParameterServer, ParamValue

PARAM_MESSAGES = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"})


@dataclass(frozen=True, slots=True)
class ParamReply:
    """What to send for one parameter request, and why a write was refused (or None)."""

    messages: tuple[mavlink2.MAVLink_message, ...]
    refusal: str | None = None
    changed: str | None = None  # the name of a parameter whose value was changed


def param_name(raw: str | bytes) -> str:
    """``param_id`` as text: NUL-terminated unless it fills all 16 characters (§2.7)."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0]


def param_value_message(value: ParamValue) -> mavlink2.MAVLink_param_value_message:
    return mavlink2.MAVLink_param_value_message(
        value.name.encode(), value.wire_value, value.param_type, value.count, value.index
    )


def addressed_to(msg: mavlink2.MAVLink_message, system_id: int, component_id: int) -> bool:
    """True if ``msg`` targets this component or broadcasts (QGC queries component 0)."""
    return msg.target_system in (0, system_id) and msg.target_component in (0, component_id)


def handle_param_message(server: ParameterServer, msg: mavlink2.MAVLink_message) -> ParamReply:
    """The answer to one decoded ``PARAM_REQUEST_LIST`` / ``_READ`` / ``PARAM_SET``.

    An unknown name on a read gets no PARAM_VALUE (there is none to send) but a refusal
    sentence the caller reports by STATUSTEXT (§2.9).
    """
    kind = msg.get_type()
    if kind not in PARAM_MESSAGES:
        raise ValueError(f"not a parameter message: {kind}")
    if kind == "PARAM_REQUEST_LIST":
        return ParamReply(tuple(param_value_message(v) for v in server.list_all()))
    name = param_name(msg.param_id)
    if kind == "PARAM_REQUEST_READ":
        value = server.read(name, msg.param_index)
        if value is None:
            what = repr(name) if msg.param_index < 0 else f"index {msg.param_index}"
            return ParamReply((), f"unknown parameter {what}")
        return ParamReply((param_value_message(value),))
    outcome = server.set(name, msg.param_value, msg.param_type)  # PARAM_SET
    messages = () if outcome.echo is None else (param_value_message(outcome.echo),)
    return ParamReply(messages, outcome.refusal, None if outcome.refusal else name)
