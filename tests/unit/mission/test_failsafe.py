"""The link-presence monitor behind the GCS and simulator failsafes (mavlink-protocol.md §6).

Times are plain numbers passed in, so every boundary is exact: the watch declares the link
lost when the silence reaches the timeout, fires once per outage, and not before the peer
was ever heard.
"""

from __future__ import annotations

import pytest

from fcu.mission.failsafe import LinkWatch

TIMEOUT_S = 5.0  # ArduPilot's FS_GCS_TIMEOUT default (§6.3); any positive value would do


def test_nothing_is_lost_before_the_peer_was_first_heard() -> None:
    """Given a watch that never saw the peer, when time runs far past the timeout, then no
    loss is declared (a GCS that never connected cannot be lost) and no silence is reported."""
    watch = LinkWatch(TIMEOUT_S)
    assert not any(watch.check(t) for t in (0.0, TIMEOUT_S, 10 * TIMEOUT_S, 1e6))
    assert not watch.lost
    assert watch.outages == 0
    assert watch.silence_s(100.0) is None


@pytest.mark.parametrize(
    ("silence_s", "lost"),
    [(TIMEOUT_S - 1e-9, False), (TIMEOUT_S, True), (TIMEOUT_S + 1e-9, True)],
)
def test_loss_is_declared_when_the_silence_reaches_the_timeout(
    silence_s: float, lost: bool
) -> None:
    """Given a peer last heard at t = 10 s, when checked after ``silence_s`` of silence, then
    the loss is declared exactly from the timeout on (the boundary itself counts as lost)."""
    watch = LinkWatch(TIMEOUT_S)
    watch.seen(10.0)
    assert watch.check(10.0 + silence_s) is lost
    assert watch.lost is lost
    assert watch.silence_s(10.0 + silence_s) == pytest.approx(silence_s)


def test_a_loss_fires_once_per_outage() -> None:
    """Given a lost link, when checked again and again during the same outage (a bounded
    sweep of 100 checks over 100 s), then only the first check reports it and one outage is
    counted."""
    watch = LinkWatch(TIMEOUT_S)
    watch.seen(0.0)
    fired = [watch.check(TIMEOUT_S + k) for k in range(100)]
    assert fired[0] is True
    assert fired.count(True) == 1
    assert watch.outages == 1
    assert watch.lost


def test_hearing_the_peer_again_ends_the_outage_and_rearms_the_watch() -> None:
    """Given a lost link, when the peer is heard again, then ``seen`` says the link was
    regained, the watch is no longer lost, and a second silence is a second outage."""
    watch = LinkWatch(TIMEOUT_S)
    watch.seen(0.0)
    assert watch.check(TIMEOUT_S)

    assert watch.seen(20.0) is True
    assert not watch.lost
    assert watch.check(20.0 + TIMEOUT_S - 0.5) is False

    assert watch.check(20.0 + TIMEOUT_S) is True
    assert watch.outages == 2


def test_regular_messages_keep_the_link_alive() -> None:
    """Given a peer heard every second (a 1 Hz heartbeat) for 60 s, then no loss is ever
    declared and ``seen`` never reports a regain."""
    watch = LinkWatch(TIMEOUT_S)
    regained = []
    for second in range(60):
        regained.append(watch.seen(float(second)))
        assert not watch.check(second + 0.999)
    assert not any(regained)
    assert watch.outages == 0
