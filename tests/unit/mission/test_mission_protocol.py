"""The mission upload/download state machine against the transfers of mavlink-protocol.md §2.6."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from fcu.mission.items import MissionItem, validate_mission
from fcu.mission.protocol import (
    DOWNLOAD_IDLE_TIMEOUT_S,
    ITEM_TIMEOUT_S,
    MAX_RETRIES,
    MissionServer,
    Partner,
    SendAck,
    SendCount,
    SendCurrent,
    SendItem,
    SendRequestInt,
    SendStatusText,
)

GCS = Partner(255, 190)
OTHER_GCS = Partner(245, 190)
NAN = float("nan")
ACCEPTED = mavlink2.MAV_MISSION_ACCEPTED
FENCE = mavlink2.MAV_MISSION_TYPE_FENCE


def mission(count: int, *, z: float = 10.0) -> tuple[MissionItem, ...]:
    """``count`` valid waypoints, the first flagged current as MAVSDK requires."""
    return tuple(
        MissionItem(
            seq=i,
            frame=mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            command=mavlink2.MAV_CMD_NAV_WAYPOINT,
            current=int(i == 0),
            param4=NAN,
            x=184_446_000 + 1000 * i,
            y=774_451_000,
            z=z + i,
        )
        for i in range(count)
    )


def upload(server: MissionServer, items, *, now_s: float = 0.0, partner: Partner = GCS):
    """Run a loss-free upload; return the outputs of the last item (or of the count)."""
    outputs = server.on_count(now_s, partner, len(items))
    for item in items:
        assert outputs[0] == SendRequestInt(partner, item.seq)
        outputs = server.on_item_int(now_s, partner, item)
    return outputs


def download(server: MissionServer, *, partner: Partner = GCS) -> list[MissionItem]:
    """Run a loss-free download and the client's final ACK; return the items received."""
    (count_msg,) = server.on_request_list(0.0, partner)
    assert isinstance(count_msg, SendCount)
    received = []
    for seq in range(count_msg.count):
        (item_msg,) = server.on_request_int(0.0, partner, seq)
        assert isinstance(item_msg, SendItem)
        assert item_msg.target == partner
        received.append(item_msg.item)
    assert server.on_ack(0.0, partner, ACCEPTED) == ()
    return received


def nan_safe(items):
    """Items as field tuples with NaN replaced, so that equal missions compare equal."""
    return [tuple("nan" if v != v else v for v in i.to_fields().values()) for i in items]


def test_upload_of_five_items_then_download_is_equal_item_by_item():
    """Given an upload of 5 items, when downloaded, then each item equals the one uploaded."""
    server = MissionServer()
    items = mission(5)
    outputs = upload(server, items)
    assert outputs == (SendAck(GCS, ACCEPTED), SendCurrent(0, 5))
    assert nan_safe(server.mission) == nan_safe(items)
    assert nan_safe(download(server)) == nan_safe(items)
    assert server.counters.uploads_accepted == 1
    assert server.counters.downloads_completed == 1
    assert not server.busy


def test_download_marks_the_current_item():
    """Given current seq 2, when downloaded, then only item 2 has current=1."""
    server = MissionServer()
    upload(server, mission(4))
    assert server.on_set_current(0.0, GCS, 2) == (SendCurrent(2, 4),)
    assert [item.current for item in download(server)] == [0, 0, 1, 0]


def test_the_item_flagged_current_becomes_current_seq():
    """Given an upload whose item 1 is flagged current, then current_seq is 1."""
    server = MissionServer()
    items = tuple(replace(item, current=int(item.seq == 1)) for item in mission(3))
    assert upload(server, items)[-1] == SendCurrent(1, 3)
    assert server.current_seq == 1


def test_invalid_upload_keeps_the_old_mission():
    """Given an active mission, when a complete but invalid mission arrives, then the precise
    error is ACKed, the reason is reported and the old mission stays active."""
    server = MissionServer()
    old = mission(3)
    upload(server, old)
    bad = (*mission(2, z=50.0), replace(mission(3)[2], x=951_000_000))
    outputs = upload(server, bad)
    assert outputs[0] == SendAck(GCS, mavlink2.MAV_MISSION_INVALID_PARAM5_X)
    assert isinstance(outputs[1], SendStatusText)
    assert "item 2: latitude 95.1 deg" in outputs[1].text
    assert nan_safe(server.mission) == nan_safe(old)
    assert server.counters.uploads_rejected == 1


def test_partial_upload_is_not_active_until_the_last_item():
    """Given an upload in progress, then the old mission is active until it is complete."""
    server = MissionServer()
    old = mission(2)
    upload(server, old)
    new = mission(3, z=70.0)
    server.on_count(0.0, GCS, 3)
    server.on_item_int(0.0, GCS, new[0])
    server.on_item_int(0.0, GCS, new[1])
    assert server.uploading
    assert nan_safe(server.mission) == nan_safe(old)
    server.on_item_int(0.0, GCS, new[2])
    assert nan_safe(server.mission) == nan_safe(new)


@pytest.mark.parametrize("wrong_seq", [0, 2, 3, 99])
def test_out_of_order_or_duplicate_item_re_requests_the_expected_one(wrong_seq):
    """Given items 0 received and 1 expected, when item ``wrong_seq`` arrives, then it is dropped
    and item 1 is requested again (§2.6)."""
    server = MissionServer()
    items = mission(4)
    server.on_count(0.0, GCS, 4)
    server.on_item_int(0.0, GCS, items[0])
    assert server.on_item_int(0.1, GCS, replace(items[1], seq=wrong_seq)) == (
        SendRequestInt(GCS, 1),
    )
    assert server.counters.rerequests == 1
    for item in items[1:]:
        outputs = server.on_item_int(0.2, GCS, item)
    assert outputs[0] == SendAck(GCS, ACCEPTED)


def test_lost_items_are_re_requested_after_the_timeout_and_the_upload_cancelled_after_retries():
    """Given an upload whose item 1 never arrives, when time passes, then item 1 is requested
    again every ITEM_TIMEOUT_S, MAX_RETRIES times, then the upload is cancelled, old kept."""
    server = MissionServer()
    old = mission(2)
    upload(server, old)
    server.on_count(10.0, GCS, 3)
    server.on_item_int(10.0, GCS, mission(3)[0])
    now_s = 10.0
    assert server.tick(now_s + 0.9 * ITEM_TIMEOUT_S) == ()  # not yet: timeouts are not errors
    for _ in range(MAX_RETRIES):
        now_s += ITEM_TIMEOUT_S
        assert server.tick(now_s) == (SendRequestInt(GCS, 1),)
        assert server.tick(now_s + 0.5 * ITEM_TIMEOUT_S) == ()
    now_s += ITEM_TIMEOUT_S
    outputs = server.tick(now_s)
    assert outputs[0] == SendAck(GCS, mavlink2.MAV_MISSION_OPERATION_CANCELLED)
    assert not server.busy
    assert nan_safe(server.mission) == nan_safe(old)
    assert server.counters.uploads_cancelled == 1
    assert server.tick(now_s + 10.0) == ()


def test_a_late_item_resets_the_retry_count():
    """Given an item that arrives after two re-requests, then the next item gets full retries."""
    server = MissionServer()
    items = mission(3)
    server.on_count(0.0, GCS, 3)
    server.tick(ITEM_TIMEOUT_S)
    server.tick(2 * ITEM_TIMEOUT_S)
    now_s = 2 * ITEM_TIMEOUT_S
    server.on_item_int(now_s, GCS, items[0])
    for _ in range(MAX_RETRIES):
        now_s += ITEM_TIMEOUT_S
        assert server.tick(now_s) == (SendRequestInt(GCS, 1),)


def test_lost_final_ack_is_repeated_when_the_last_item_comes_again():
    """Given a completed upload, when the client repeats its last item, then the ACK again."""
    server = MissionServer()
    items = mission(3)
    upload(server, items)
    assert server.on_item_int(1.0, GCS, items[2]) == (SendAck(GCS, ACCEPTED),)
    assert server.on_item_int(1.0, GCS, items[1]) == ()
    assert server.counters.ignored == 1


@pytest.mark.parametrize(
    "call",
    [
        lambda s: s.on_count(0.5, OTHER_GCS, 2),
        lambda s: s.on_item_int(0.5, OTHER_GCS, mission(1)[0]),
        lambda s: s.on_request_list(0.5, OTHER_GCS),
        lambda s: s.on_request_int(0.5, OTHER_GCS, 0),
        lambda s: s.on_clear_all(0.5, OTHER_GCS),
    ],
    ids=["count", "item", "request-list", "request-int", "clear-all"],
)
def test_another_partner_is_denied_during_an_upload(call):
    """Given an upload by one GCS, when another GCS sends a mission message, then it is DENIED
    and the upload continues undisturbed."""
    server = MissionServer()
    items = mission(2)
    server.on_count(0.0, GCS, 2)
    server.on_item_int(0.0, GCS, items[0])
    (reply,) = call(server)
    assert reply.target == OTHER_GCS
    assert reply.result == mavlink2.MAV_MISSION_DENIED
    assert server.on_item_int(0.6, GCS, items[1])[0] == SendAck(GCS, ACCEPTED)


def test_item_of_another_mission_type_aborts_the_upload():
    """Given an upload, when a fence item arrives from the partner, then UNSUPPORTED ends it."""
    server = MissionServer()
    server.on_count(0.0, GCS, 2)
    fence_item = replace(mission(1)[0], mission_type=FENCE)
    assert server.on_item_int(0.0, GCS, fence_item) == (
        SendAck(GCS, mavlink2.MAV_MISSION_UNSUPPORTED, FENCE),
    )
    assert not server.busy
    assert server.mission == ()


RALLY = mavlink2.MAV_MISSION_TYPE_RALLY


def plan_of(mission_type: int, count: int) -> tuple[MissionItem, ...]:
    """``count`` items of ``mission_type`` (their content is the validators' business)."""
    return tuple(replace(item, mission_type=mission_type, current=0) for item in mission(count))


def upload_typed(server: MissionServer, items, mission_type: int):
    outputs = server.on_count(0.0, GCS, len(items), mission_type)
    for item in items:
        assert outputs[0] == SendRequestInt(GCS, item.seq, mission_type)
        outputs = server.on_item_int(0.0, GCS, item)
    return outputs


@pytest.mark.parametrize("mission_type", [FENCE, RALLY])
def test_fence_and_rally_are_plans_of_their_own(mission_type):
    """Given a mission, when a fence (rally) plan is uploaded, then it is ACKed with its type,
    downloaded as sent, and the mission and its MISSION_CURRENT are untouched."""
    server = MissionServer()
    upload(server, mission(2))
    items = plan_of(mission_type, 3)
    assert upload_typed(server, items, mission_type) == (SendAck(GCS, ACCEPTED, mission_type),)
    assert server.plans[mission_type] == items
    assert len(server.mission) == 2
    assert server.on_request_list(0.0, GCS, mission_type) == (SendCount(GCS, 3, mission_type),)
    got = [server.on_request_int(0.0, GCS, seq, mission_type)[0].item for seq in range(3)]
    assert got == list(items)
    server.on_ack(0.0, GCS, ACCEPTED, mission_type)
    assert server.on_clear_all(0.0, GCS, mission_type) == (SendAck(GCS, ACCEPTED, mission_type),)
    assert server.plans[mission_type] == ()
    assert len(server.mission) == 2


def test_a_validator_refuses_a_fence_with_its_result_and_reason():
    """Given a fence validator that refuses, then its result is ACKed with the fence's type,
    a STATUSTEXT names the plan and the reason, and the old fence stays."""
    from fcu.mission.items import MissionResult

    server = MissionServer(
        validators={FENCE: lambda items: MissionResult(mavlink2.MAV_MISSION_INVALID, "bad")}
    )
    assert upload_typed(server, plan_of(FENCE, 1), FENCE) == (
        SendAck(GCS, mavlink2.MAV_MISSION_INVALID, FENCE),
        SendStatusText("fence rejected: bad"),
    )
    assert server.plans[FENCE] == ()


def test_clear_all_of_type_all_clears_the_three_plans():
    server = MissionServer()
    upload(server, mission(2))
    upload_typed(server, plan_of(FENCE, 2), FENCE)
    upload_typed(server, plan_of(RALLY, 1), RALLY)
    server.on_clear_all(0.0, GCS, mavlink2.MAV_MISSION_TYPE_ALL)
    assert all(plan == () for plan in server.plans.values())


def test_an_unknown_mission_type_is_unsupported():
    """Given mission_type 7 (no such plan), then MAV_MISSION_UNSUPPORTED with that type."""
    server = MissionServer()
    for call in (
        lambda: server.on_count(0.0, GCS, 3, 7),
        lambda: server.on_request_list(0.0, GCS, 7),
        lambda: server.on_request_int(0.0, GCS, 0, 7),
        lambda: server.on_clear_all(0.0, GCS, 7),
    ):
        assert call() == (SendAck(GCS, mavlink2.MAV_MISSION_UNSUPPORTED, 7),)


def test_count_beyond_capacity_is_no_space():
    """Given max_items 3, when a count of 4 arrives, then NO_SPACE and no item is requested."""
    server = MissionServer(max_items=3)
    assert server.on_count(0.0, GCS, 4) == (SendAck(GCS, mavlink2.MAV_MISSION_NO_SPACE),)
    assert not server.busy


def test_count_zero_clears():
    """Given an active mission, when MISSION_COUNT(0) arrives, then it is cleared (§2.6)."""
    server = MissionServer()
    upload(server, mission(3))
    assert server.on_count(0.0, GCS, 0) == (SendAck(GCS, ACCEPTED), SendCurrent(0, 0))
    assert server.mission == ()


@pytest.mark.parametrize("mission_type", [0, mavlink2.MAV_MISSION_TYPE_ALL])
def test_clear_all_clears_and_acks_accepted(mission_type):
    """Given an active mission, when MISSION_CLEAR_ALL (MISSION or ALL), then cleared, ACCEPTED."""
    server = MissionServer()
    upload(server, mission(3))
    server.on_set_current(0.0, GCS, 2)
    assert server.on_clear_all(0.0, GCS, mission_type) == (
        SendAck(GCS, ACCEPTED, mission_type),
        SendCurrent(0, 0),
    )
    assert server.mission == ()
    assert server.current_seq == 0


@pytest.mark.parametrize("seq", [-1, 3, 100])
def test_download_of_out_of_range_seq_is_invalid_sequence(seq):
    """Given a 3-item mission, when item ``seq`` is requested, then ACK INVALID_SEQUENCE."""
    server = MissionServer()
    upload(server, mission(3))
    server.on_request_list(0.0, GCS)
    assert server.on_request_int(0.0, GCS, seq) == (
        SendAck(GCS, mavlink2.MAV_MISSION_INVALID_SEQUENCE),
    )
    assert not server.busy


def test_download_of_empty_mission_is_a_zero_count():
    """Given no mission, when the list is requested, then COUNT 0 and no transaction is left."""
    server = MissionServer()
    assert server.on_request_list(0.0, GCS) == (SendCount(GCS, 0),)
    assert not server.busy


def test_silent_download_client_is_dropped_after_the_idle_timeout():
    """Given a download whose client goes quiet, when the idle timeout passes, then another GCS
    may start a transaction again."""
    server = MissionServer()
    upload(server, mission(2))
    server.on_request_list(0.0, GCS)
    server.tick(DOWNLOAD_IDLE_TIMEOUT_S * 0.99)
    assert server.busy
    server.tick(DOWNLOAD_IDLE_TIMEOUT_S)
    assert not server.busy
    assert server.counters.downloads_abandoned == 1
    assert server.on_request_list(20.0, OTHER_GCS) == (SendCount(OTHER_GCS, 2),)


def test_client_ack_during_upload_aborts_it():
    """Given an upload, when the client sends an error ACK, then the old mission is kept."""
    server = MissionServer()
    old = mission(1)
    upload(server, old)
    server.on_count(0.0, GCS, 3)
    assert server.on_ack(0.0, GCS, mavlink2.MAV_MISSION_OPERATION_CANCELLED) == ()
    assert not server.busy
    assert nan_safe(server.mission) == nan_safe(old)
    assert server.counters.uploads_aborted == 1


def test_a_late_accepted_ack_of_a_download_does_not_end_the_next_upload():
    """Given a download whose final ACK is overtaken by the next upload's COUNT (a lossy link
    reorders datagrams), when that ACCEPTED ACK arrives, then the upload goes on."""
    server = MissionServer()
    upload(server, mission(2))
    server.on_request_list(0.0, GCS)
    server.on_request_int(0.0, GCS, 0)
    server.on_request_int(0.0, GCS, 1)
    assert server.on_count(1.0, GCS, 3) == (SendRequestInt(GCS, 0),)
    assert server.on_ack(1.0, GCS, ACCEPTED) == ()  # the download's, late
    assert server.uploading
    new = mission(3)
    assert server.on_item_int(1.0, GCS, new[0]) == (SendRequestInt(GCS, 1),)
    server.on_item_int(1.0, GCS, new[1])
    assert server.on_item_int(1.0, GCS, new[2])[0] == SendAck(GCS, ACCEPTED)
    assert nan_safe(server.mission) == nan_safe(new)


def test_new_count_from_the_same_partner_restarts_the_upload():
    """Given an unfinished upload, when the same GCS sends a new COUNT, then it starts over."""
    server = MissionServer()
    server.on_count(0.0, GCS, 5)
    server.on_item_int(0.0, GCS, mission(5)[0])
    assert upload(server, mission(2))[0] == SendAck(GCS, ACCEPTED)
    assert len(server.mission) == 2


@pytest.mark.parametrize("seq", [-1, 3])
def test_set_current_out_of_range_is_reported_and_ignored(seq):
    """Given a 3-item mission at seq 1, when set current ``seq``, then STATUSTEXT and seq 1."""
    server = MissionServer()
    upload(server, mission(3))
    server.on_set_current(0.0, GCS, 1)
    status, current = server.on_set_current(0.0, GCS, seq)
    assert isinstance(status, SendStatusText)
    assert current == SendCurrent(1, 3)
    assert server.current_seq == 1


# ---- random call sequences ------------------------------------------------------------------

# Weighted towards one well-behaved GCS so that complete uploads happen often; the rest is noise.
PARTNERS = st.sampled_from([GCS, GCS, GCS, OTHER_GCS])
MISSION_TYPES = st.sampled_from([0, 0, 0, FENCE])
CANDIDATES = [mission(1), mission(3, z=20.0), (*mission(2), replace(mission(3)[2], z=math.inf))]
ITEMS = st.builds(
    lambda candidate, index, seq, mission_type: replace(
        candidate[index % len(candidate)], seq=seq, mission_type=mission_type
    ),
    st.sampled_from(CANDIDATES),
    st.integers(0, 2),
    st.integers(-1, 4),
    MISSION_TYPES,
)
# "answer" is a well-behaved client: it sends the item it was last asked for, from a candidate.
ANSWER = st.tuples(st.just("answer"), PARTNERS, st.integers(0, len(CANDIDATES) - 1))
COUNT = st.tuples(st.just("count"), PARTNERS, st.integers(-1, 4), MISSION_TYPES)
NOISE = st.one_of(
    st.tuples(st.just("item"), PARTNERS, ITEMS),
    st.tuples(st.just("list"), PARTNERS, MISSION_TYPES),
    st.tuples(st.just("request"), PARTNERS, st.integers(-1, 4), MISSION_TYPES),
    st.tuples(st.just("ack"), PARTNERS, st.sampled_from([0, 1, 15])),
    st.tuples(st.just("clear"), PARTNERS, MISSION_TYPES),
    st.tuples(st.just("set_current"), PARTNERS, st.integers(-1, 4)),
    st.tuples(st.just("tick"), st.floats(0.0, 3.0 * ITEM_TIMEOUT_S)),
    st.tuples(st.just("tick"), st.floats(0.0, 2.0 * DOWNLOAD_IDLE_TIMEOUT_S)),
)
# repeating a branch in one_of did not raise its share, so the weights come from a roll
CALLS = st.integers(0, 99).flatmap(
    lambda roll: ANSWER if roll < 50 else COUNT if roll < 65 else NOISE
)


def _apply(server: MissionServer, now_s: float, call, requested: dict[Partner, int]):
    kind, *args = call
    if kind == "tick":
        return server.tick(now_s)
    if kind == "answer":
        partner, candidate_index = args
        candidate = CANDIDATES[candidate_index]
        seq = requested.get(partner, 0)
        item = replace(candidate[seq % len(candidate)], seq=seq)
        return server.on_item_int(now_s, partner, item)
    handler = {
        "count": server.on_count,
        "item": server.on_item_int,
        "list": server.on_request_list,
        "request": server.on_request_int,
        "ack": server.on_ack,
        "clear": server.on_clear_all,
        "set_current": server.on_set_current,
    }[kind]
    return handler(now_s, *args)


@given(calls=st.lists(CALLS, min_size=5, max_size=60))
@settings(max_examples=300, deadline=None)
def test_random_call_sequences_never_raise_nor_activate_a_partial_mission(calls):
    """Given any sequence of protocol calls, when applied, then no call raises, and the active
    mission changes only to a complete valid upload (after its ACCEPTED) or to empty."""
    server = MissionServer(max_items=3)
    now_s = 0.0
    announced: dict[Partner, int] = {}
    requested: dict[Partner, int] = {}
    for call in calls:
        if call[0] == "tick":
            now_s += call[1]
        before = server.mission
        outputs = _apply(server, now_s, call, requested)
        assert isinstance(outputs, tuple)
        for message in outputs:
            if isinstance(message, SendRequestInt):
                requested[message.target] = message.seq
        if call[0] == "count" and call[3] == 0:
            announced[call[1]] = call[2]
        if server.mission is before:
            continue
        if server.mission == ():
            assert call[0] in ("clear", "count")
            continue
        assert call[0] in ("item", "answer")
        assert SendAck(call[1], ACCEPTED) in outputs
        assert len(server.mission) == announced[call[1]]
        assert validate_mission(server.mission).accepted
        assert [item.seq for item in server.mission] == list(range(len(server.mission)))
    assert 0 <= server.current_seq <= max(len(server.mission) - 1, 0)
