"""Sequence numbers per link and per sender (sim_bridge.wire.codec.FrameHeader and
UdpLink.forward): a routed frame renumbered with a valid CRC, one counter per source, the wrap
at 255, and signed frames renumbered only where this end may sign them again.

A receiver counts the gaps in each (system, component)'s sequence numbers as lost frames
(pymavlink's ``packet_loss``, QGroundControl, MAVProxy), so every check here is "contiguous".
Sockets are real loopback ones; every wait is bounded by RECEIVE_TIMEOUT_S (loopback delivers in
microseconds: the limit is only reached when something is broken).
"""

from __future__ import annotations

import socket
from collections.abc import Iterator

import pytest
from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import common as mavlink2

from sim_bridge.wire.codec import FrameHeader, layout_of, pack_frame
from sim_bridge.wire.link import LOOPBACK, UdpLink, bind_udp

RECEIVE_TIMEOUT_S = 2.0
KEY = bytes(range(100, 132))
FCU = (1, 1)
SIM = (1, 25)
GCS = (255, 190)


def heartbeat() -> mavlink2.MAVLink_heartbeat_message:
    return mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
    )


def statustext() -> mavlink2.MAVLink_statustext_message:
    # trailing zeros of the payload are truncated on the wire: a short frame
    return mavlink2.MAVLink_statustext_message(6, b"hello", 0, 0)


def param_value() -> mavlink2.MAVLink_param_value_message:
    return mavlink2.MAVLink_param_value_message(b"MC_ROLL_P", 6.5, 9, 120, 7)


def codec(ids: tuple[int, int], seq: int = 0, key: bytes | None = None) -> mavlink2.MAVLink:
    mav = mavlink2.MAVLink(None, srcSystem=ids[0], srcComponent=ids[1])
    mav.seq = seq
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 7
        mav.signing.timestamp = 1_000
    return mav


def parsed(frame: bytes, key: bytes | None = None) -> mavlink2.MAVLink_message:
    """``frame`` as a fresh pymavlink codec parses it (checking the signature with ``key``)."""
    mav = mavlink2.MAVLink(None)
    if key is not None:
        mav.signing.secret_key = key
    messages = mav.parse_buffer(frame)
    assert messages is not None and len(messages) == 1, messages
    msg = messages[0]
    assert msg.get_type() != "BAD_DATA", msg
    return msg


# ---- the header and its renumbering (pure) ---------------------------------------------------


@pytest.mark.parametrize("make", [heartbeat, statustext, param_value])
@pytest.mark.parametrize("seq", [0, 1, 128, 255])
def test_renumbered_frame_parses_with_the_new_seq_and_everything_else_kept(make, seq) -> None:
    frame = make().pack(codec(SIM, seq=77))
    header = FrameHeader.of(frame)
    assert header is not None and header.source == SIM and not header.signed
    out = header.renumbered(frame, seq)
    msg = parsed(out)  # pymavlink checks the CRC (with the CRC_EXTRA): a bad one is BAD_DATA
    assert msg.get_seq() == seq
    assert (msg.get_srcSystem(), msg.get_srcComponent()) == SIM
    assert msg.to_dict() == parsed(frame).to_dict()
    assert len(out) == len(frame) and out[:4] == frame[:4] and out[5:-2] == frame[5:-2]


def test_mavlink1_frame_renumbered_too() -> None:
    mav = mavlink1.MAVLink(None, srcSystem=GCS[0], srcComponent=GCS[1])
    mav.seq = 9
    frame = mavlink1.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav)
    header = FrameHeader.of(frame)
    assert header is not None and header.source == GCS
    msg = parsed(header.renumbered(frame, 200))
    assert (msg.get_seq(), msg.get_type()) == (200, "HEARTBEAT")


def test_signed_frame_renumbered_comes_unsigned_with_a_valid_crc() -> None:
    frame = heartbeat().pack(codec(GCS, seq=5, key=KEY))
    header = FrameHeader.of(frame)
    assert header is not None and header.signed
    out = header.renumbered(frame, 42)
    assert len(out) == len(frame) - mavlink2.MAVLINK_SIGNATURE_BLOCK_LEN
    assert not out[2] & mavlink2.MAVLINK_IFLAG_SIGNED
    msg = parsed(out)
    assert msg.get_seq() == 42 and not msg.get_signed()


@pytest.mark.parametrize(
    "frame",
    [
        b"",
        b"\xfd",
        heartbeat().pack(codec(GCS))[:-1],  # cut short
        heartbeat().pack(codec(GCS)) + b"\x00",  # a byte too many (or a second frame)
        bytes([0xFD, 0, 0x02, 0, 0, 1, 1, 0, 0, 0, 0, 0]),  # an unknown incompatibility flag
        bytes([0xFD, 0, 0, 0, 0, 1, 1, 0xFF, 0xFF, 0xFF, 0, 0]),  # an unknown message id
        b"garbage that is no frame",
    ],
)
def test_header_of_anything_but_one_whole_known_frame_is_none(frame: bytes) -> None:
    assert FrameHeader.of(frame) is None


# ---- a link's counters (real sockets) ---------------------------------------------------------


@pytest.fixture
def pair() -> Iterator[tuple[UdpLink, socket.socket]]:
    """A link (the FCU's ids) that sends to a raw socket, and that socket."""
    listener = bind_udp(LOOPBACK, 0, "listener")
    link = UdpLink(
        "gcs",
        bind_udp(LOOPBACK, 0, "link"),
        remote=listener.getsockname(),
        source_system=FCU[0],
        source_component=FCU[1],
        link_id=3,
    )
    try:
        yield link, listener
    finally:
        link.close()
        listener.close()


def received(listener: socket.socket, count: int) -> list[bytes]:
    frames: list[bytes] = []
    listener.settimeout(RECEIVE_TIMEOUT_S)
    while len(frames) < count:
        try:
            frames.append(listener.recv(65535))
        except TimeoutError:
            raise AssertionError(
                f"{len(frames)} of {count} frames arrived within {RECEIVE_TIMEOUT_S:g} s"
            ) from None
    return frames


def seqs_by_source(frames: list[bytes], key: bytes | None = None) -> dict[tuple[int, int], list]:
    out: dict[tuple[int, int], list[int]] = {}
    for frame in frames:
        msg = parsed(frame, key)
        out.setdefault((msg.get_srcSystem(), msg.get_srcComponent()), []).append(msg.get_seq())
    return out


def test_each_source_numbered_from_zero_by_its_own_counter(pair) -> None:
    link, listener = pair
    sim, gcs = codec(SIM, seq=77), codec(GCS, seq=200)
    link.forward(heartbeat().pack(sim))
    link.send(heartbeat())  # our own: the codec's counter
    sim.seq = 142  # the simulator's frames on its own link count its 400 Hz lockstep too
    link.forward(heartbeat().pack(sim))
    link.forward(statustext().pack(gcs))
    link.send(param_value())
    link.forward(heartbeat().pack(codec(FCU, seq=9)))  # a sender claiming our ids: our counter
    link.forward(heartbeat().pack(sim))
    got = seqs_by_source(received(listener, 7))
    assert got == {SIM: [0, 1, 2], FCU: [0, 1, 2], GCS: [0]}, got
    assert link.mav.seq == 3


def test_forwarded_seq_wraps_at_255(pair) -> None:
    link, listener = pair
    sim = codec(SIM)
    frames = []
    for _ in range(258):
        link.forward(heartbeat().pack(sim))
        frames += received(listener, 1)  # one at a time: the socket buffer is never a factor
    seqs = seqs_by_source(frames)[SIM]
    assert seqs[254:] == [254, 255, 0, 1], seqs[250:]
    assert seqs == [n % 256 for n in range(258)]


def test_signing_link_renumbers_then_signs_an_unsigned_frame(pair) -> None:
    link, listener = pair
    link.set_signing_key(KEY)
    link.forward(heartbeat().pack(codec(SIM, seq=99)))
    (frame,) = received(listener, 1)
    msg = parsed(frame, KEY)  # a bad signature would be BAD_DATA
    assert msg.get_signed() and msg.get_seq() == 0 and frame[-13] == 3  # our link id


def test_checked_signed_frame_is_renumbered_and_signed_again_by_a_signing_link(pair) -> None:
    link, listener = pair
    link.set_signing_key(KEY)
    gcs = codec(GCS, seq=50, key=KEY)
    link.forward(heartbeat().pack(gcs), signature_checked=True)
    link.forward(heartbeat().pack(gcs), signature_checked=True)
    frames = received(listener, 2)
    assert seqs_by_source(frames, KEY) == {GCS: [0, 1]}
    assert [frame[-13] for frame in frames] == [3, 3]  # signed by this link, not the origin's 7


@pytest.mark.parametrize("link_signs, checked", [(True, False), (False, True), (False, False)])
def test_other_signed_frames_go_unchanged(pair, link_signs: bool, checked: bool) -> None:
    """A signature this end did not check (it came by a link without the key), or a link
    that does not sign: renumbering would break the signature, and re-signing would vouch
    for what was not verified. The frame keeps its origin's numbering and signature."""
    link, listener = pair
    if link_signs:
        link.set_signing_key(KEY)
    frame = heartbeat().pack(codec(GCS, seq=50, key=KEY))
    link.forward(frame, signature_checked=checked)
    assert received(listener, 1) == [frame]
    assert parsed(frame, KEY).get_seq() == 50


def test_own_frames_and_the_hot_path_share_one_counter(pair) -> None:
    """pack_frame (the lockstep answer) and send() number with the same ``mav.seq``."""
    link, listener = pair
    layout = layout_of(mavlink2.MAVLink_heartbeat_message)
    fields = heartbeat().to_dict()
    link.send_bytes(pack_frame(link.mav, layout, fields))
    link.send(heartbeat())
    link.send_bytes(pack_frame(link.mav, layout, fields))
    assert seqs_by_source(received(listener, 3)) == {FCU: [0, 1, 2]}
