"""Mission protocol client (mavlink-protocol.md §2.6): upload, download and clear a mission.

Each operation is a few request/reply steps over a :class:`gcs.link.GcsLink`. Every step sends
one message and waits for its answer, re-sending the same message up to ``retries`` times (17:
see below), as the spec asks of "each side that expects a response". The opening step
(MISSION_COUNT, MISSION_REQUEST_LIST, MISSION_CLEAR_ALL) waits ``timeout_s`` (MAVSDK's 0.5 s),
each step of the item loop the spec's plan-item timeout of 250 ms (or ``timeout_s`` if
shorter). The vehicle drives an upload: it requests items by seq, in any order and
as often as it likes, and the client answers each request with that item.

Only replies from component 1 of the target system, addressed to this ground station (or
broadcast) and of the operation's ``mission_type`` (MISSION; FENCE or RALLY for an upload of a
plan's geofence or rally points) count; everything else the FCU streams meanwhile
(MISSION_CURRENT, telemetry ...) is left to the link's view. Failures are :class:`MissionError`
(the vehicle refused: the MAV_MISSION_RESULT by name and the FCU's STATUSTEXT reason) or
:class:`gcs.link.GcsTimeoutError` (what did not arrive, for which item, after how many retries).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Collection, Sequence
from functools import partial

from pymavlink.dialects.v20 import common as mavlink2

from fcu.mission.items import MissionItem
from gcs.link import GcsError, GcsLink, GcsTimeoutError, Message

# §2.6 "Timeouts / retries": the spec's default is 1500 ms with 5 retries, MAVSDK's 0.5 s with
# 5 retries. A download is driven by the client alone, so each lost request or item costs one
# timeout: 1.5 s made a 100-item download at 30 % loss each way take ~150 s. And a step fails
# when every send of it fails; a request and its answer both get through with 0.7^2 = 0.49,
# so 6 sends all fail with 0.51^6 = 1.8 % per step (83 % of 100-item downloads). MAVSDK's
# 0.5 s with 17 retries keeps the spec's 9 s before a dead link is declared (6 x 1.5 s =
# 18 x 0.5 s) but makes 18 tries: 0.51^18 = 5.5e-6 per step at that loss. Within the item
# loop the spec's plan-item timeout (250 ms, the FCU's re-request period too) halves what
# each loss costs; 18 x 0.25 s = 4.5 s without an item is a dead link there.
DEFAULT_TIMEOUT_S = 0.5
ITEM_TIMEOUT_S = 0.25
MAX_RETRIES = 17
# Our FCU sends its STATUSTEXT reason in the same loop pass as a refusing MISSION_ACK, just
# after it; a quarter of a second covers that on a loaded machine without delaying the error.
REASON_GRACE_S = 0.25
STATUSTEXT_CHARS = 50  # a STATUSTEXT chunk shorter than this ends its text (§2.9)

_MISSION = mavlink2.MAV_MISSION_TYPE_MISSION
_ACCEPTED = mavlink2.MAV_MISSION_ACCEPTED
_REQUESTS = ("MISSION_REQUEST_INT", "MISSION_REQUEST")  # the float form is deprecated (§2.6)

Progress = Callable[[int, int], None]
_PLAN_NAMES = {
    _MISSION: "a mission",
    mavlink2.MAV_MISSION_TYPE_FENCE: "a geofence",
    mavlink2.MAV_MISSION_TYPE_RALLY: "rally points",
}


class MissionError(GcsError):
    """The vehicle refused a mission operation, or answered out of protocol."""


def result_name(code: int) -> str:
    """The MAV_MISSION_RESULT name of ``code`` (e.g. ``MAV_MISSION_INVALID_PARAM1``)."""
    entry = mavlink2.enums["MAV_MISSION_RESULT"].get(code)
    return entry.name if entry is not None else f"MAV_MISSION_RESULT {code}"


def upload_mission(
    link: GcsLink,
    items: Sequence[MissionItem],
    *,
    progress: Progress | None = None,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    retries: int = MAX_RETRIES,
    mission_type: int = _MISSION,
) -> None:
    """Upload ``items`` (seq 0..n-1) as the vehicle's mission (or, by ``mission_type``, its
    fence or rally points); return once it accepted them.

    ``progress(done, n)``: ``done`` items confirmed by the vehicle (it asked for the next one),
    ``(n, n)`` on its final MISSION_ACK(ACCEPTED). ``timeout_s`` is the wait for the reply to
    MISSION_COUNT; the replies to items are waited for ``min(timeout_s, ITEM_TIMEOUT_S)``.
    """
    items = tuple(items)
    n = len(items)
    for index, item in enumerate(items):
        if item.seq != index:
            raise MissionError(
                f"mission item {index} has seq {item.seq}; items must be numbered 0 to {n - 1}"
            )
    doing = f"uploading {_PLAN_NAMES.get(mission_type, 'a plan')} of {n} items"
    with _Exchange(link, doing, timeout_s, retries, mission_type) as ex:
        system, component = ex.target
        done = 0
        _report(progress, done, n)
        requests: Counter[int] = Counter()
        sent_last = n == 0  # an ACCEPTED before the last item was sent is a stale one

        send = partial(link.mav.mission_count_send, system, component, n, mission_type)
        what = f"a MISSION_REQUEST for item 0 after MISSION_COUNT({n})"
        wait_s = timeout_s
        while True:
            reply = ex.ask(
                send,
                (*_REQUESTS, "MISSION_ACK") if sent_last else _REQUESTS,
                what,
                cancel_on_timeout=True,
                timeout_s=wait_s,
            )
            wait_s = min(timeout_s, ITEM_TIMEOUT_S)
            if reply.get_type() == "MISSION_ACK":
                _report(progress, n, n)
                return
            seq = reply.seq
            requests[seq] += 1
            problem = ""
            if not 0 <= seq < n:
                problem = f"the vehicle requested item {seq}, which the mission does not have"
            elif requests[seq] > 2 * (retries + 1):  # each of its and our re-sends, twice over
                problem = f"the vehicle requested item {seq} {requests[seq]} times"
            if problem:
                ex.cancel(mavlink2.MAV_MISSION_OPERATION_CANCELLED)
                raise MissionError(f"while {doing}, {problem}")
            if seq > done:
                done = seq
                _report(progress, done, n)
            sent_last = sent_last or seq == n - 1
            # a MISSION_ITEM_INT, also the answer to a legacy MISSION_REQUEST (§2.6)
            send = partial(
                link.mav.mission_item_int_send, system, component, **items[seq].to_fields()
            )
            following = "the final MISSION_ACK" if seq == n - 1 else "a request for the next item"
            what = f"a reply to mission item {seq} ({following})"


def upload_plan(
    link: GcsLink,
    items: Sequence[MissionItem],
    fence: Sequence[MissionItem] = (),
    rally: Sequence[MissionItem] = (),
    *,
    progress: Progress | None = None,
) -> None:
    """Upload a plan's geofence and rally points (when it has them), then its mission: the
    fence first, since the vehicle refuses a mission that leaves the fence in force."""
    if fence:
        upload_mission(link, fence, mission_type=mavlink2.MAV_MISSION_TYPE_FENCE)
    if rally:
        upload_mission(link, rally, mission_type=mavlink2.MAV_MISSION_TYPE_RALLY)
    upload_mission(link, items, progress=progress)


def download_mission(
    link: GcsLink,
    *,
    progress: Progress | None = None,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    retries: int = MAX_RETRIES,
) -> list[MissionItem]:
    """The vehicle's mission, item by item; ``progress(received, count)`` after each item."""
    with _Exchange(link, "downloading the mission", timeout_s, retries) as ex:
        system, component = ex.target
        count = ex.ask(
            partial(link.mav.mission_request_list_send, system, component, _MISSION),
            ("MISSION_COUNT",),
            "MISSION_COUNT in answer to MISSION_REQUEST_LIST",
        ).count
        _report(progress, 0, count)
        items: list[MissionItem] = []
        for seq in range(count):
            ex.doing = f"downloading the mission ({seq} of {count} items received)"
            reply = ex.ask(
                partial(link.mav.mission_request_int_send, system, component, seq, _MISSION),
                ("MISSION_ITEM_INT",),
                f"MISSION_ITEM_INT {seq}",
                accept=lambda m, seq=seq: m.seq == seq,
                cancel_on_timeout=True,
                timeout_s=min(timeout_s, ITEM_TIMEOUT_S),
            )
            items.append(MissionItem.from_fields(**reply.to_dict()))
            _report(progress, seq + 1, count)
        # The spec and MAVSDK end every download, an empty one too, with the client's ACK.
        link.mav.mission_ack_send(system, component, _ACCEPTED, _MISSION)
        return items


def clear_mission(
    link: GcsLink, *, timeout_s: float = DEFAULT_TIMEOUT_S, retries: int = MAX_RETRIES
) -> None:
    """Delete the vehicle's mission: MISSION_CLEAR_ALL until MISSION_ACK(ACCEPTED)."""
    with _Exchange(link, "clearing the mission", timeout_s, retries) as ex:
        system, component = ex.target
        ex.ask(
            partial(link.mav.mission_clear_all_send, system, component, _MISSION),
            ("MISSION_ACK",),
            "MISSION_ACK in answer to MISSION_CLEAR_ALL",
        )


# ---- one exchange -----------------------------------------------------------------------------


class _Exchange:
    """Send-and-wait steps of one operation, and the autopilot's STATUSTEXTs heard meanwhile."""

    def __init__(
        self,
        link: GcsLink,
        doing: str,
        timeout_s: float,
        retries: int,
        mission_type: int = _MISSION,
    ) -> None:
        self.link = link
        self.mission_type = mission_type
        self.doing = doing
        self.timeout_s = timeout_s
        self.retries = retries
        self._texts: dict[int, str] = {}  # index in link.view.statustexts -> joined text
        self._text_complete = False

    def __enter__(self) -> _Exchange:
        if self.link.target_system is None:
            self.link.wait_vehicle()
        self.target = self.link.target
        self.link.listeners.append(self._note)
        return self

    def __exit__(self, *_exc: object) -> None:
        self.link.listeners.remove(self._note)

    def ask(
        self,
        send: Callable[[], None],
        kinds: Collection[str],
        what: str,
        *,
        accept: Callable[[Message], bool] = lambda m: True,
        cancel_on_timeout: bool = False,
        timeout_s: float | None = None,
    ) -> Message:
        """``send()`` until a reply of ``kinds`` passes ``accept``; a refusing ACK raises.

        ``what`` names the awaited reply in the GcsTimeoutError after the last retry; each send
        waits ``timeout_s`` (the exchange's own by default).
        """
        wait_s = self.timeout_s if timeout_s is None else timeout_s
        for _attempt in range(self.retries + 1):
            send()
            deadline = time.monotonic() + wait_s
            while (remaining := deadline - time.monotonic()) > 0:
                msg = self.link.receive(remaining)
                if msg is None or not self._is_reply(msg):
                    continue
                kind = msg.get_type()
                if kind == "MISSION_ACK" and msg.type != _ACCEPTED:
                    raise self._refusal(msg.type)
                if kind in kinds and accept(msg):
                    return msg
        if cancel_on_timeout:
            self.cancel(mavlink2.MAV_MISSION_OPERATION_CANCELLED)
        raise GcsTimeoutError(
            f"while {self.doing}, {what} did not arrive; the message asking for it was sent "
            f"{self.retries + 1} times, {wait_s:g} s apart "
            f"({self.retries} {'retry' if self.retries == 1 else 'retries'})"
        )

    def cancel(self, result: int) -> None:
        """End the vehicle's side of the transfer (§2.6: any side may abort with an ACK)."""
        self.link.mav.mission_ack_send(*self.target, result, self.mission_type)

    def _is_reply(self, msg: Message) -> bool:
        if (msg.get_srcSystem(), msg.get_srcComponent()) != self.target:
            return False
        if getattr(msg, "mission_type", _MISSION) != self.mission_type:
            return False
        own = self.link.mav
        return getattr(msg, "target_system", 0) in (0, own.srcSystem) and getattr(
            msg, "target_component", 0
        ) in (0, own.srcComponent)

    def _note(self, msg: Message) -> None:
        if (
            msg.get_type() == "STATUSTEXT"
            and (msg.get_srcSystem(), msg.get_srcComponent()) == self.target
        ):
            texts = self.link.view.statustexts  # joins chunks into its last entry
            self._texts[len(texts) - 1] = texts[-1]
            self._text_complete = len(msg.text) < STATUSTEXT_CHARS or msg.id == 0

    def _refusal(self, code: int) -> MissionError:
        deadline = time.monotonic() + REASON_GRACE_S
        while not self._text_complete and (remaining := deadline - time.monotonic()) > 0:
            self.link.receive(remaining)
        said = f': "{self._texts[max(self._texts)]}"' if self._texts else ""
        return MissionError(f"while {self.doing}, the vehicle answered {result_name(code)}{said}")


def _report(progress: Progress | None, done: int, total: int) -> None:
    if progress is not None:
        progress(done, total)
