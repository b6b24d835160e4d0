"""The fast MAVLink 2 codec gives pymavlink's bytes and messages, and defers to it otherwise.

The lockstep hot path packs and parses HIL frames with sim_bridge/wire/codec.py. Every
frame must stay valid MAVLink 2 that pymavlink parses, byte for byte what pymavlink packs (but
for the sequence number, which now counts frames), and anything not plainly valid must be left
to pymavlink's parser so that malformed input is counted exactly as before.
"""

from __future__ import annotations

import random
import socket
import threading
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from sim_bridge.wire import codec as mavlink_codec
from sim_bridge.wire.link import UdpLink
from sim_bridge.wire.lockstep_wait import TRIAL_BLOCK_WAITS, TRIAL_BLOCKS, SpinWait

HIL_MESSAGES = (
    mavlink2.MAVLink_odometry_message,
    mavlink2.MAVLink_hil_state_quaternion_message,
    mavlink2.MAVLink_hil_sensor_message,
    mavlink2.MAVLink_hil_actuator_controls_message,
    mavlink2.MAVLink_debug_float_array_message,
)


def random_fields(cls: type, rng: random.Random) -> dict[str, object]:
    """Field values of ``cls`` from a random payload, with runs of zeros so that MAVLink 2
    truncation is exercised, and non-finite floats where the bits say so."""
    size = cls.unpacker.size
    payload = bytearray(rng.randrange(256) for _ in range(size))
    cut = rng.randrange(1, size + 1)
    payload[cut:] = bytes(size - cut)
    layout = mavlink_codec.layout(cls.id)
    assert layout is not None
    return dict(zip(cls.fieldnames, layout.decode_payload(bytes(payload)), strict=True))


def pymavlink_frame(cls: type, fields: dict[str, object], seq: int) -> bytes:
    mav = mavlink2.MAVLink(None, srcSystem=7, srcComponent=25)
    mav.seq = seq
    return cls(**fields).pack(mav)


@pytest.mark.parametrize("msg_id", sorted(mavlink2.mavlink_map))
def test_every_message_packs_as_pymavlink_packs(msg_id: int) -> None:
    cls = mavlink2.mavlink_map[msg_id]
    rng = random.Random(msg_id)
    layout = mavlink_codec.layout(msg_id)
    assert layout is not None
    for _ in range(20):
        fields = random_fields(cls, rng)
        seq = rng.randrange(256)
        mav = mavlink2.MAVLink(None, srcSystem=7, srcComponent=25)
        mav.seq = seq
        assert mavlink_codec.pack_frame(mav, layout, fields) == pymavlink_frame(cls, fields, seq)
        assert mav.seq == (seq + 1) % 256  # the sequence number counts frames


@pytest.mark.parametrize("msg_id", sorted(mavlink2.mavlink_map))
def test_every_message_parses_as_pymavlink_parses(msg_id: int) -> None:
    cls = mavlink2.mavlink_map[msg_id]
    rng = random.Random(1000 + msg_id)
    frames = [pymavlink_frame(cls, random_fields(cls, rng), i) for i in range(5)]
    datagram = b"".join(frames)
    reference = mavlink2.MAVLink(None)
    reference.robust_parsing = True
    want = reference.parse_buffer(datagram)
    got = mavlink_codec.parse_datagram(datagram)
    assert got is not None
    assert len(got) == len(want) == 5
    for a, b in zip(got, want, strict=True):
        assert type(a) is type(b)
        # the object built without __init__ has every attribute __init__ gives it
        attributes = sorted((k, repr(v)) for k, v in vars(a).items() if k != "_header")
        assert attributes == sorted((k, repr(v)) for k, v in vars(b).items() if k != "_header")
        assert repr(a.to_dict()) == repr(b.to_dict())  # repr: NaN fields compare equal
        assert a.get_msgbuf() == b.get_msgbuf()
        assert (a.get_srcSystem(), a.get_srcComponent(), a.get_seq()) == (
            b.get_srcSystem(),
            b.get_srcComponent(),
            b.get_seq(),
        )


def _hil_datagram() -> bytes:
    rng = random.Random(3)
    return b"".join(pymavlink_frame(c, random_fields(c, rng), 9) for c in HIL_MESSAGES)


def test_anything_but_plain_valid_frames_is_left_to_pymavlink() -> None:
    good = _hil_datagram()
    assert mavlink_codec.parse_datagram(good) is not None
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0x01
    signed = bytearray(good)
    signed[2] = mavlink2.MAVLINK_IFLAG_SIGNED
    v1 = mavlink2.MAVLink_heartbeat_message(1, 2, 3, 4, 5, 3)
    v1_mav = mavlink2.MAVLink(None)
    unknown = bytearray(good[: 12 + good[1]])
    unknown[7] = 0xEE  # message id 0x..EE: not in the dialect
    for name, data in {
        "empty": b"",
        "bad CRC": bytes(bad_crc),
        "truncated": good[:-3],
        "trailing garbage": good + b"\x00\x01",
        "leading garbage": b"\x55" + good,
        "signed flag": bytes(signed),
        "MAVLink 1": v1.pack(v1_mav, force_mavlink1=True),
        "unknown id": bytes(unknown),
    }.items():
        assert mavlink_codec.parse_datagram(data) is None, name


def test_the_link_counts_bad_datagrams_as_before_and_numbers_its_frames() -> None:
    rx_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx_sock.bind(("127.0.0.1", 0))
    rx_sock.setblocking(False)
    tx_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx_sock.bind(("127.0.0.1", 0))
    tx_sock.setblocking(False)
    rx = UdpLink("rx", rx_sock, remote=None, source_system=1, source_component=1)
    tx = UdpLink("tx", tx_sock, remote=rx_sock.getsockname(), source_system=1, source_component=25)
    try:
        good = _hil_datagram()
        for data in (good, good[:-3], b"", good):
            tx.sock.sendto(data, rx_sock.getsockname())
        for _ in range(3):
            tx.send(mavlink2.MAVLink_heartbeat_message(1, 2, 3, 4, 5, 3))
        got: list[mavlink2.MAVLink_message] = []
        deadline = time.monotonic() + 5.0
        whole = 2 * len(HIL_MESSAGES) + (len(HIL_MESSAGES) - 1) + 3  # the cut one is lost
        while len(got) < whole and time.monotonic() < deadline:
            got.extend(rx.receive())
        assert len(got) == whole, f"{len(got)} messages received in 5 s, {whole} sent whole"
        assert rx.counters.rx_bad == 2, rx.counters  # the cut frame and the empty datagram
        assert [m.get_seq() for m in got[-3:]] == [0, 1, 2]
    finally:
        rx.close()
        tx.close()


def test_spin_wait_times_out_and_blocks_for_a_paced_peer() -> None:
    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    waiter = SpinWait()
    start = time.perf_counter()
    assert waiter.wait((a,), 0.05) == []
    waited = time.perf_counter() - start
    assert 0.045 <= waited < 0.5, f"a 50 ms wait took {waited * 1e3:.1f} ms"

    stop = threading.Event()

    def paced_peer() -> None:  # a step every 3 ms, as a run paced below real time
        while not stop.wait(0.003):
            b.send(b"x")

    peer = threading.Thread(target=paced_peer, daemon=True)
    peer.start()
    try:
        for _ in range(TRIAL_BLOCKS * TRIAL_BLOCK_WAITS + 50):  # a whole trial, into the kept way
            assert waiter.wait((a,), 1.0) == [a], "the paced peer's frame did not come in 1 s"
            a.recv(16)
        # spinning saves nothing when every wait is a 3 ms pause: the waiter blocks
        assert waiter.trial_medians_s is not None
        spin_ms, block_ms = (1e3 * median for median in waiter.trial_medians_s)
        assert not waiter.spinning, (
            f"spinning kept: waits {spin_ms:.2f} ms, blocking {block_ms:.2f}"
        )
    finally:
        stop.set()
        peer.join(2.0)
        a.close()
        b.close()


def test_undecoded_frames_are_checked_counted_and_tapped_in_order_but_not_returned() -> None:
    """The FCU leaves HIL_STATE_QUATERNION (ground truth it only logs) undecoded: the frame is
    still CRC-checked, counted and given to the log's tap in its place, byte for byte."""
    good = _hil_datagram()
    state_id = mavlink2.MAVLINK_MSG_ID_HIL_STATE_QUATERNION
    parsed = mavlink_codec.parse_datagram(good, undecoded={state_id})
    assert parsed is not None
    frames = [m if isinstance(m, bytes) else bytes(m.get_msgbuf()) for m in parsed]
    assert b"".join(frames) == good  # every frame, in order, exactly
    assert [isinstance(m, bytes) for m in parsed] == [cls.id == state_id for cls in HIL_MESSAGES]
    bad = bytearray(good)
    second_end = len(frames[0]) + len(frames[1])  # the HIL_STATE_QUATERNION frame's CRC
    bad[second_end - 1] ^= 0x01
    assert mavlink_codec.parse_datagram(bytes(bad), undecoded={state_id}) is None

    rx_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx_sock.bind(("127.0.0.1", 0))
    rx_sock.setblocking(False)
    rx = UdpLink("rx", rx_sock, remote=None, source_system=1, source_component=1)
    rx.undecoded = frozenset({state_id})
    tapped: list[bytes] = []
    rx.tap_rx = tapped.append
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            tx.sendto(good, rx_sock.getsockname())
            got: list[mavlink2.MAVLink_message] = []
            deadline = time.monotonic() + 5.0
            while not got and time.monotonic() < deadline:
                got = rx.receive()
        assert [m.get_type() for m in got] == [
            cls.msgname for cls in HIL_MESSAGES if cls.id != state_id
        ]
        assert [bytes(t) for t in tapped] == frames
        assert rx.counters.rx_messages == len(HIL_MESSAGES)
    finally:
        rx.close()
