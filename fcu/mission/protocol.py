"""Mission upload/download server of mavlink-protocol.md §2.6 as a pure state machine.

The MAVLink process feeds each received mission message to one ``on_*`` call of
:class:`MissionServer` and calls :meth:`MissionServer.tick` regularly; every call returns the
messages to send, as frozen dataclasses, in order. Time is passed in (``now_s``, any monotonic
clock in seconds) so that timeouts are deterministic in tests and follow simulated time in SITL.

Invariants:

* The active mission is replaced only by a completely received mission that passed
  :func:`fcu.mission.items.validate_mission` ("a new mission should be fully uploaded and accepted
  before the old mission is replaced", §2.6). A cancelled, refused or invalid upload keeps it.
* One transaction at a time, with one partner (system id, component id). Another partner's
  mission messages are answered with ``MAV_MISSION_DENIED`` and do not disturb it; a new
  operation from the same partner supersedes its own unfinished one (the client has given up).
* Each ``mission_type`` (MISSION, FENCE, RALLY) is a plan of its own, uploaded, downloaded
  and cleared on its own (``MISSION_CLEAR_ALL`` of type ALL clears the three), as PX4 keeps
  them; each is checked by its validator before it replaces its plan. Other types get
  ``MAV_MISSION_UNSUPPORTED``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

from pymavlink.dialects.v20 import common as mavlink2

from fcu.mission.items import DEFAULT_MAX_ITEMS, MissionItem, MissionResult, validate_mission

# §2.6 "Timeouts / retries", PX4 row: re-request a missing item every 250 ms (the spec's plan-item
# timeout) until the 5 s protocol timeout passes without one, i.e. 20 re-requests, then cancel.
# The spec's 5 retries (1.5 s) gave up before a client re-sending every 1.5 s had a single try,
# and on a lossy link (30 % each way: a request and its item both get through with 0.49) 6
# failed round trips in a row, 0.51^6 = 1.8 % per item, cancelled most 100-item uploads.
# 0.51^21 = 7e-7 per item.
ITEM_TIMEOUT_S = 0.25
PROTOCOL_TIMEOUT_S = 5.0
MAX_RETRIES = round(PROTOCOL_TIMEOUT_S / ITEM_TIMEOUT_S)  # 20
# §2.6, spec row: the default timeout is 1500 ms with 5 retries. During a download the *client*
# re-sends its requests; once a client of that timing would have given up (9 s), so do we.
DEFAULT_TIMEOUT_S = 1.5
CLIENT_RETRIES = 5
DOWNLOAD_IDLE_TIMEOUT_S = DEFAULT_TIMEOUT_S * (CLIENT_RETRIES + 1)

_MISSION = mavlink2.MAV_MISSION_TYPE_MISSION
_FENCE = mavlink2.MAV_MISSION_TYPE_FENCE
_RALLY = mavlink2.MAV_MISSION_TYPE_RALLY
PLAN_TYPES = (_MISSION, _FENCE, _RALLY)
_TYPE_NAMES = {_MISSION: "mission", _FENCE: "fence", _RALLY: "rally points"}

# How a complete upload of one type is checked before it replaces that type's plan.
Validator = Callable[[Sequence[MissionItem]], MissionResult]


@dataclass(frozen=True, slots=True)
class Partner:
    """The other end of a transaction: the sender's system and component id."""

    system_id: int
    component_id: int


# ---- messages to send -----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SendRequestInt:
    """``MISSION_REQUEST_INT(seq)`` to ``target``."""

    target: Partner
    seq: int
    mission_type: int = _MISSION


@dataclass(frozen=True, slots=True)
class SendAck:
    """``MISSION_ACK(type=result)`` to ``target``."""

    target: Partner
    result: int
    mission_type: int = _MISSION


@dataclass(frozen=True, slots=True)
class SendCount:
    """``MISSION_COUNT(count)`` to ``target``."""

    target: Partner
    count: int
    mission_type: int = _MISSION


@dataclass(frozen=True, slots=True)
class SendItem:
    """``MISSION_ITEM_INT`` to ``target``; ``item.current`` marks the current item."""

    target: Partner
    item: MissionItem


@dataclass(frozen=True, slots=True)
class SendCurrent:
    """``MISSION_CURRENT(seq, total)``, broadcast; sent whenever the mission or seq changes."""

    seq: int
    total: int


@dataclass(frozen=True, slots=True)
class SendStatusText:
    """``STATUSTEXT``; §2.6 says set-current failures are reported this way."""

    text: str


Outgoing = SendRequestInt | SendAck | SendCount | SendItem | SendCurrent | SendStatusText


@dataclass(slots=True)
class MissionCounters:
    """Counted protocol events, for telemetry and the log (nothing fails silently)."""

    uploads_accepted: int = 0
    uploads_rejected: int = 0  # complete but invalid, or refused at MISSION_COUNT
    uploads_cancelled: int = 0  # our retries ran out
    uploads_aborted: int = 0  # client sent an ACK, or superseded its own upload
    downloads_completed: int = 0
    downloads_abandoned: int = 0  # client went quiet, aborted or superseded the download
    downloads_unacknowledged: int = 0  # every item sent, no ACK, another partner came
    rerequests: int = 0  # out-of-order, duplicate or timed-out items requested again
    denied: int = 0  # messages from a second partner during a transaction
    ignored: int = 0  # stray items and ACKs outside any transaction


# ---- transaction states ---------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Upload:
    partner: Partner
    count: int
    items: tuple[MissionItem, ...]
    last_request_s: float
    retries: int = 0
    mission_type: int = _MISSION

    @property
    def expected_seq(self) -> int:
        return len(self.items)


@dataclass(frozen=True, slots=True)
class _Download:
    partner: Partner
    last_activity_s: float
    sent_last: bool = False  # the last item went out; only the client's ACK is missing
    mission_type: int = _MISSION


@dataclass(frozen=True, slots=True)
class _FinishedUpload:
    """The last upload's final ACK, re-sent if the client repeats the last item (ACK lost)."""

    partner: Partner
    last_seq: int
    result: int
    mission_type: int = _MISSION


class MissionServer:
    """The FCU side of the mission protocol for the MISSION, FENCE and RALLY plans.

    ``validators`` check a complete upload of a type other than MISSION (without one, that
    type is accepted as received); a MISSION upload passes
    :func:`fcu.mission.items.validate_mission` and then ``mission_check`` (the FCU sets it to
    the geofence's check), which may be replaced at any time.
    """

    def __init__(
        self,
        *,
        max_items: int = DEFAULT_MAX_ITEMS,
        validators: dict[int, Validator] | None = None,
    ) -> None:
        self.max_items = max_items
        self.plans: dict[int, tuple[MissionItem, ...]] = {kind: () for kind in PLAN_TYPES}
        self.validators: dict[int, Validator] = dict(validators or {})
        self.mission_check: Validator | None = None
        self.current_seq = 0
        self.counters = MissionCounters()
        self._transaction: _Upload | _Download | None = None
        self._finished: _FinishedUpload | None = None

    @property
    def mission(self) -> tuple[MissionItem, ...]:
        """The active mission (``mission_type`` MISSION)."""
        return self.plans[_MISSION]

    @mission.setter
    def mission(self, items: tuple[MissionItem, ...]) -> None:
        self.plans[_MISSION] = items

    @property
    def busy(self) -> bool:
        """True while an upload or download is in progress."""
        return self._transaction is not None

    @property
    def uploading(self) -> bool:
        """True while an upload is in progress (its items are not active yet)."""
        return isinstance(self._transaction, _Upload)

    # ---- upload -------------------------------------------------------------------------

    def on_count(
        self, now_s: float, partner: Partner, count: int, mission_type: int = _MISSION
    ) -> tuple[Outgoing, ...]:
        """``MISSION_COUNT``: start an upload and request item 0 (``count=0`` clears)."""
        refusal = self._refuse_other_partner(partner, mission_type)
        if refusal:
            return refusal
        if mission_type not in PLAN_TYPES:
            self.counters.uploads_rejected += 1
            return (SendAck(partner, mavlink2.MAV_MISSION_UNSUPPORTED, mission_type),)
        self._end_own_transaction()
        self._finished = None
        if count < 0:
            self.counters.uploads_rejected += 1
            return (SendAck(partner, mavlink2.MAV_MISSION_ERROR, mission_type),)
        if count > self.max_items:
            self.counters.uploads_rejected += 1
            return (SendAck(partner, mavlink2.MAV_MISSION_NO_SPACE, mission_type),)
        if count == 0:
            self.counters.uploads_accepted += 1
            return (
                SendAck(partner, mavlink2.MAV_MISSION_ACCEPTED, mission_type),
                *self._activate((), mission_type),
            )
        self._transaction = _Upload(
            partner, count, (), last_request_s=now_s, mission_type=mission_type
        )
        return (SendRequestInt(partner, 0, mission_type),)

    def on_item_int(
        self, now_s: float, partner: Partner, item: MissionItem
    ) -> tuple[Outgoing, ...]:
        """``MISSION_ITEM_INT``: store the expected item and request the next, or finish."""
        upload = self._transaction
        if not isinstance(upload, _Upload):
            return self._stray_item(partner, item)
        if partner != upload.partner:
            self.counters.denied += 1
            return (SendAck(partner, mavlink2.MAV_MISSION_DENIED, item.mission_type),)
        kind = upload.mission_type
        if item.mission_type != kind:
            # An error ACK ends the transfer on the client too (§2.6), so end ours.
            self._transaction = None
            self.counters.uploads_rejected += 1
            return (SendAck(partner, mavlink2.MAV_MISSION_UNSUPPORTED, item.mission_type),)
        if item.seq != upload.expected_seq:
            # §2.6: out-of-order items are dropped and the expected one is requested again.
            # Not a retry: the partner is alive, only a message was lost or duplicated.
            self.counters.rerequests += 1
            self._transaction = replace(upload, last_request_s=now_s)
            return (SendRequestInt(partner, upload.expected_seq, kind),)
        items = (*upload.items, item)
        if len(items) < upload.count:
            self._transaction = replace(upload, items=items, last_request_s=now_s, retries=0)
            return (SendRequestInt(partner, len(items), kind),)
        return self._finish_upload(upload.partner, items, kind)

    def validate(self, items: Sequence[MissionItem], mission_type: int) -> MissionResult:
        """The verdict on a complete upload of ``mission_type``."""
        if mission_type != _MISSION:
            validator = self.validators.get(mission_type)
            return validator(items) if validator is not None else validate_mission(())
        result = validate_mission(items, max_items=self.max_items)
        if result.accepted and self.mission_check is not None:
            result = self.mission_check(items)
        return result

    def _finish_upload(
        self, partner: Partner, items: tuple[MissionItem, ...], mission_type: int = _MISSION
    ) -> tuple[Outgoing, ...]:
        self._transaction = None
        result = self.validate(items, mission_type)
        self._finished = _FinishedUpload(partner, len(items) - 1, result.code, mission_type)
        ack = SendAck(partner, result.code, mission_type)
        if not result.accepted:
            self.counters.uploads_rejected += 1
            name = _TYPE_NAMES[mission_type]
            return (ack, SendStatusText(f"{name} rejected: {result.reason}"))
        self.counters.uploads_accepted += 1
        return (ack, *self._activate(items, mission_type))

    def _stray_item(self, partner: Partner, item: MissionItem) -> tuple[Outgoing, ...]:
        finished = self._finished
        if (
            finished
            and finished.partner == partner
            and finished.last_seq == item.seq
            and finished.mission_type == item.mission_type
        ):
            # Our final ACK was lost and the client repeats its last item: answer again.
            return (SendAck(partner, finished.result, finished.mission_type),)
        self.counters.ignored += 1
        return ()

    # ---- download -----------------------------------------------------------------------

    def on_request_list(
        self, now_s: float, partner: Partner, mission_type: int = _MISSION
    ) -> tuple[Outgoing, ...]:
        """``MISSION_REQUEST_LIST``: start a download by sending the item count."""
        refusal = self._refuse_other_partner(partner, mission_type)
        if refusal:
            return refusal
        if mission_type not in PLAN_TYPES:
            return (SendAck(partner, mavlink2.MAV_MISSION_UNSUPPORTED, mission_type),)
        self._end_own_transaction()
        plan = self.plans[mission_type]
        # An empty plan needs no further messages, so there is nothing to wait for.
        self._transaction = _Download(partner, now_s, mission_type=mission_type) if plan else None
        return (SendCount(partner, len(plan), mission_type),)

    def on_request_int(
        self, now_s: float, partner: Partner, seq: int, mission_type: int = _MISSION
    ) -> tuple[Outgoing, ...]:
        """``MISSION_REQUEST_INT`` (or the deprecated ``MISSION_REQUEST``): send item ``seq``."""
        refusal = self._refuse_other_partner(partner, mission_type)
        if refusal:
            return refusal
        if mission_type not in PLAN_TYPES:
            return (SendAck(partner, mavlink2.MAV_MISSION_UNSUPPORTED, mission_type),)
        if isinstance(self._transaction, _Upload):
            self._end_own_transaction()  # the client stopped uploading and reads instead
        plan = self.plans[mission_type]
        if not 0 <= seq < len(plan):
            if self._transaction is not None:
                self.counters.downloads_abandoned += 1
            self._transaction = None  # an error ACK ends the transfer (§2.6)
            return (SendAck(partner, mavlink2.MAV_MISSION_INVALID_SEQUENCE, mission_type),)
        # Requests without a preceding REQUEST_LIST are served too: reading is harmless.
        self._transaction = _Download(
            partner, now_s, sent_last=seq == len(plan) - 1, mission_type=mission_type
        )
        current = mission_type == _MISSION and seq == self.current_seq
        item = replace(plan[seq], current=int(current))
        return (SendItem(partner, item),)

    def on_ack(
        self, now_s: float, partner: Partner, result: int, mission_type: int = _MISSION
    ) -> tuple[Outgoing, ...]:
        """``MISSION_ACK`` from the client: ends a download, or aborts its upload (§2.6)."""
        del now_s, mission_type  # an ACK is matched by partner alone
        transaction = self._transaction
        if transaction is None or transaction.partner != partner:
            self.counters.ignored += 1
            return ()
        if isinstance(transaction, _Upload) and result == mavlink2.MAV_MISSION_ACCEPTED:
            # A client cancels an upload with an error result (OPERATION_CANCELLED, §2.6);
            # an ACCEPTED one is the late ACK of its previous download, overtaken on a lossy,
            # reordering link by this upload's MISSION_COUNT: it must not end the upload.
            self.counters.ignored += 1
            return ()
        self._transaction = None
        if isinstance(transaction, _Upload):
            self.counters.uploads_aborted += 1
        elif result == mavlink2.MAV_MISSION_ACCEPTED:
            self.counters.downloads_completed += 1
        else:
            self.counters.downloads_abandoned += 1
        return ()

    # ---- clear and set current ----------------------------------------------------------

    def on_clear_all(
        self, now_s: float, partner: Partner, mission_type: int = _MISSION
    ) -> tuple[Outgoing, ...]:
        """``MISSION_CLEAR_ALL``: clear the mission and ACK ACCEPTED."""
        del now_s
        refusal = self._refuse_other_partner(partner, mission_type)
        if refusal:
            return refusal
        if mission_type == mavlink2.MAV_MISSION_TYPE_ALL:
            cleared: tuple[int, ...] = PLAN_TYPES
        elif mission_type in PLAN_TYPES:
            cleared = (mission_type,)
        else:
            return (SendAck(partner, mavlink2.MAV_MISSION_UNSUPPORTED, mission_type),)
        self._end_own_transaction()
        self._finished = None
        out: list[Outgoing] = [SendAck(partner, mavlink2.MAV_MISSION_ACCEPTED, mission_type)]
        for kind in cleared:
            out.extend(self._activate((), kind))
        return tuple(out)

    def on_set_current(self, now_s: float, partner: Partner, seq: int) -> tuple[Outgoing, ...]:
        """``MISSION_SET_CURRENT``: make ``seq`` current and report it with MISSION_CURRENT.

        An invalid seq is reported with STATUSTEXT (§2.6) and the unchanged MISSION_CURRENT,
        which is what a client waiting for MISSION_CURRENT needs to notice the refusal.
        """
        del now_s, partner
        total = len(self.mission)
        if not 0 <= seq < total:
            return (
                SendStatusText(f"mission set current rejected: seq {seq} not in 0..{total - 1}"),
                SendCurrent(self.current_seq, total),
            )
        self.current_seq = seq
        return (SendCurrent(seq, total),)

    # ---- time ---------------------------------------------------------------------------

    def tick(self, now_s: float) -> tuple[Outgoing, ...]:
        """Re-request a lost item, cancel an upload whose retries ran out, drop a dead download."""
        transaction = self._transaction
        if isinstance(transaction, _Upload):
            if now_s - transaction.last_request_s < ITEM_TIMEOUT_S:
                return ()
            if transaction.retries >= MAX_RETRIES:
                self._transaction = None
                self.counters.uploads_cancelled += 1
                kind = transaction.mission_type
                return (
                    SendAck(transaction.partner, mavlink2.MAV_MISSION_OPERATION_CANCELLED, kind),
                    SendStatusText(f"{_TYPE_NAMES[kind]} upload cancelled: items stopped arriving"),
                )
            self.counters.rerequests += 1
            self._transaction = replace(
                transaction, last_request_s=now_s, retries=transaction.retries + 1
            )
            return (
                SendRequestInt(
                    transaction.partner, transaction.expected_seq, transaction.mission_type
                ),
            )
        if (
            isinstance(transaction, _Download)
            and now_s - transaction.last_activity_s >= DOWNLOAD_IDLE_TIMEOUT_S
        ):
            # The client has stopped asking; nothing to send, the mission is unchanged.
            self._transaction = None
            self.counters.downloads_abandoned += 1
        return ()

    # ---- helpers ------------------------------------------------------------------------

    def _refuse_other_partner(self, partner: Partner, mission_type: int) -> tuple[Outgoing, ...]:
        transaction = self._transaction
        # MAVProxy 1.8 never ACKs a download (§2.6 says it should): with every item sent
        # nothing is left to protect, so another partner need not wait out the 9 s idle
        # timeout. The same client re-requesting an item keeps its transaction.
        if (
            isinstance(transaction, _Download)
            and transaction.sent_last
            and transaction.partner != partner
        ):
            self.counters.downloads_unacknowledged += 1
            self._transaction = None
            return ()
        if transaction is not None and transaction.partner != partner:
            self.counters.denied += 1
            return (SendAck(partner, mavlink2.MAV_MISSION_DENIED, mission_type),)
        return ()

    def _end_own_transaction(self) -> None:
        """Drop the partner's unfinished transaction because it started a new operation."""
        if isinstance(self._transaction, _Upload):
            self.counters.uploads_aborted += 1
        elif isinstance(self._transaction, _Download):
            self.counters.downloads_abandoned += 1
        self._transaction = None

    def _activate(
        self, items: tuple[MissionItem, ...], mission_type: int = _MISSION
    ) -> tuple[Outgoing, ...]:
        """Make ``items`` the plan of ``mission_type``; a mission's current item is the one
        flagged current."""
        self.plans[mission_type] = items
        if mission_type != _MISSION:
            return ()
        flagged = [item.seq for item in items if item.current]
        self.current_seq = flagged[0] if flagged else 0
        return (SendCurrent(self.current_seq, len(items)),)
