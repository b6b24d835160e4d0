"""MAVLink 2 message signing (mavlink-protocol.md §4.4): the key file, the acceptance policy,
the timestamp rules, and on a live SITL: only signed commands act, rejections are counted,
SETUP_SIGNING installs and removes a key over a trusted link, and the key never reaches the
MCAP log.

The unit tests use pymavlink codecs in memory and two real UDP sockets on loopback; the
end-to-end tests start ``mars-sitl run`` (two processes) at ``--speed max``. Attackers are bare
UDP sockets with a codec of their own: unsigned, signed with another key, or signed with a
clock set back (a stale new stream).
"""

from __future__ import annotations

import hashlib
import itertools
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from mcap.reader import make_reader
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import GroundStation, Sitl, running_sitl

from gcs import cli as gcs_cli
from logs.raw_frame import decode_raw_frame
from sim_bridge.wire.link import LOOPBACK, UdpLink, bind_udp
from sim_bridge.wire.signing import (
    NEW_STREAM_WINDOW,
    TIMESTAMP_UNITS_PER_S,
    LinkSigning,
    SigningCounters,
    SigningKeyError,
    is_signed,
    load_key_file,
    wall_timestamp,
    write_key_file,
)
from sitl import cli as sitl_cli

KEY = hashlib.sha256(b"mars helicopter test passphrase").digest()  # as MAVProxy derives it
OTHER_KEY = hashlib.sha256(b"somebody else").digest()
ARM = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
QUIET_S = 1.5  # how long a rejected command is given to (not) act; ~15 s of flight at max speed


# ---- helpers --------------------------------------------------------------------------------


def codec(
    system: int, component: int, key: bytes | None, *, link_id: int = 0, clock=time.time
) -> tuple[mavlink2.MAVLink, SigningCounters]:
    mav = mavlink2.MAVLink(None, srcSystem=system, srcComponent=component)
    mav.robust_parsing = True
    counters = SigningCounters()
    signing = LinkSigning(mav, counters, link_id=link_id, clock=clock)
    signing.install(key)
    return mav, counters


def heartbeat() -> mavlink2.MAVLink_heartbeat_message:
    return mavlink2.MAVLink_heartbeat_message(mavlink2.MAV_TYPE_GCS, 8, 0, 0, 0, 3)


def arm_command(system: int, arm: bool = True) -> mavlink2.MAVLink_command_long_message:
    return mavlink2.MAVLink_command_long_message(system, 1, ARM, 0, float(arm), 0, 0, 0, 0, 0, 0)


def kinds(messages: list[mavlink2.MAVLink_message]) -> list[str]:
    return [m.get_type() for m in messages]


class RawStation:
    """A bare UDP socket talking to the FCU's GCS link with its own codec and signing."""

    def __init__(
        self,
        fcu_port: int,
        *,
        system: int,
        key: bytes | None,
        link_id: int = 7,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.sock = bind_udp(LOOPBACK, 0, "test station")
        self.fcu = (LOOPBACK, fcu_port)
        self.mav, self.counters = codec(system, 190, key, link_id=link_id, clock=clock)
        self.datagrams = 0

    def send(self, msg: mavlink2.MAVLink_message) -> bytes:
        frame = msg.pack(self.mav)
        self.sock.sendto(frame, self.fcu)
        return frame

    def receive(
        self, duration_s: float, until: str | None = None
    ) -> list[mavlink2.MAVLink_message]:
        """Everything that arrives within ``duration_s``, or up to the first ``until`` kind."""
        got: list[mavlink2.MAVLink_message] = []
        deadline = time.monotonic() + duration_s
        for _ in range(100_000):
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                break
            self.sock.settimeout(min(remaining, 0.05))
            try:
                data = self.sock.recv(65535)
            except (TimeoutError, BlockingIOError):
                continue
            self.datagrams += 1
            got += [m for m in self.mav.parse_buffer(data) or () if m.get_type() != "BAD_DATA"]
            if until is not None and until in kinds(got):
                break
        return got

    def close(self) -> None:
        self.sock.close()


# ---- the key file ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "content",
    [KEY, KEY.hex().encode(), KEY.hex().encode() + b"\n", KEY.hex().upper().encode() + b"\r\n"],
    ids=["raw32", "hex64", "hex64-newline", "HEX64-crlf"],
)
def test_key_file_forms_accepted(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "key"
    path.write_bytes(content)
    path.chmod(0o600)
    assert load_key_file(path) == KEY, f"{len(content)}-byte file read as another key"


@pytest.mark.parametrize(
    "content",
    [
        KEY[:31],
        KEY + b"\x00",
        KEY.hex().encode()[:63],
        KEY.hex().encode() + b"0",
        b"zz" + KEY.hex().encode()[2:],
        KEY.hex().encode() + b"\n\n",
        b"",
        bytes(32),
    ],
    ids=["raw31", "raw33", "hex63", "hex65", "not-hex", "two-newlines", "empty", "all-zero"],
)
def test_bad_key_file_refused_in_one_sentence_without_the_key(
    tmp_path: Path, content: bytes
) -> None:
    path = tmp_path / "key"
    path.write_bytes(content)
    path.chmod(0o600)
    with pytest.raises(SigningKeyError) as caught:
        load_key_file(path)
    text = str(caught.value)
    assert "\n" not in text and str(path) in text, f"not one sentence naming the file: {text!r}"
    assert KEY.hex()[:16] not in text.lower(), f"the message shows key material: {text!r}"


def test_missing_key_file_is_one_sentence(tmp_path: Path) -> None:
    with pytest.raises(SigningKeyError, match="cannot read the signing key file"):
        load_key_file(tmp_path / "absent")


@pytest.mark.parametrize("mode, warned", [(0o600, False), (0o400, False), (0o640, True)])
def test_key_file_readable_by_others_is_warned_about(
    tmp_path: Path, mode: int, warned: bool
) -> None:
    path = tmp_path / "key"
    write_key_file(path, KEY)
    path.chmod(mode)
    warnings: list[str] = []
    assert load_key_file(path, warn=warnings.append) == KEY
    assert len(warnings) == (1 if warned else 0), f"mode {mode:o}: warnings {warnings}"
    assert all(KEY.hex() not in w for w in warnings), warnings


# ---- the acceptance policy and the timestamp rules -------------------------------------------


def test_signed_accepted_unsigned_and_other_key_rejected_radio_status_allowed() -> None:
    receiver, counters = codec(1, 1, KEY)
    signed, _ = codec(255, 190, KEY)
    plain, _ = codec(254, 190, None)
    other, _ = codec(253, 190, OTHER_KEY)
    got = []
    got += receiver.parse_buffer(heartbeat().pack(signed)) or []
    got += receiver.parse_buffer(arm_command(1).pack(plain)) or []
    got += receiver.parse_buffer(arm_command(1).pack(other)) or []
    radio = mavlink2.MAVLink_radio_status_message(200, 190, 80, 20, 10, 0, 0)
    got += receiver.parse_buffer(radio.pack(plain)) or []
    assert kinds(got) == ["HEARTBEAT", "BAD_DATA", "BAD_DATA", "RADIO_STATUS"], kinds(got)
    assert counters == SigningCounters(
        signed_ok=1, unsigned_rejected=1, bad_signature_rejected=1, unsigned_accepted=1
    ), counters


def test_replayed_frame_rejected_as_old() -> None:
    receiver, counters = codec(1, 1, KEY)
    sender, _ = codec(255, 190, KEY)
    first = arm_command(1).pack(sender)
    second = arm_command(1).pack(sender)
    got = [receiver.parse_buffer(f)[0] for f in (first, second, first, second)]
    assert kinds(got) == ["COMMAND_LONG", "COMMAND_LONG", "BAD_DATA", "BAD_DATA"], kinds(got)
    assert (counters.signed_ok, counters.old_timestamp_rejected) == (2, 2), counters


@pytest.mark.parametrize(
    "behind_s, accepted", [(0.0, True), (30.0, True), (59.0, True), (61.0, False), (600.0, False)]
)
def test_new_stream_accepted_only_within_a_minute(behind_s: float, accepted: bool) -> None:
    now = time.time()
    receiver, counters = codec(1, 1, KEY, clock=lambda: now)
    sender, _ = codec(255, 190, KEY, clock=lambda: now - behind_s)
    got = receiver.parse_buffer(heartbeat().pack(sender))[0]
    assert (got.get_type() == "HEARTBEAT") is accepted, (
        f"new stream {behind_s} s behind (window {NEW_STREAM_WINDOW / TIMESTAMP_UNITS_PER_S} s):"
        f" {got.get_type()}, counters {counters}"
    )
    assert counters.old_timestamp_rejected == (0 if accepted else 1), counters


def test_forged_future_timestamp_does_not_block_the_genuine_stream() -> None:
    """pymavlink alone records a stream's timestamp before checking the signature, so one
    forged frame stamped far in the future would make every genuine frame 'old'."""
    receiver, counters = codec(1, 1, KEY)
    future = time.time() + 3600.0
    forger, _ = codec(255, 190, OTHER_KEY, link_id=0, clock=lambda: future)
    genuine, _ = codec(255, 190, KEY, link_id=0)
    forged = receiver.parse_buffer(arm_command(1).pack(forger))[0]
    real = receiver.parse_buffer(heartbeat().pack(genuine))[0]
    assert (forged.get_type(), real.get_type()) == ("BAD_DATA", "HEARTBEAT"), counters
    assert (counters.bad_signature_rejected, counters.signed_ok) == (1, 1), counters


def test_outgoing_timestamps_follow_the_clock_and_increase() -> None:
    clock = [time.time()]
    sender, _ = codec(1, 1, KEY, clock=lambda: clock[0])
    stamps = []
    for step in range(50):
        frame = heartbeat().pack(sender)
        stamps.append(int.from_bytes(frame[-12:-6], "little"))
        if step == 25:
            clock[0] += 120.0  # two minutes of telemetry later
    increasing = all(b > a for a, b in itertools.pairwise(stamps))
    assert increasing, f"timestamps not strictly increasing: {stamps[:5]} ... {stamps[-5:]}"
    assert stamps[0] >= wall_timestamp(clock[0] - 120.0), (stamps[0], clock[0])
    assert stamps[-1] >= wall_timestamp(clock[0]), (
        f"after 120 s the timestamp {stamps[-1]} is behind the clock {wall_timestamp(clock[0])}"
    )


def test_forwarded_frame_signed_with_its_header_kept() -> None:
    simulator, _ = codec(1, 25, None)  # the simulator's own, unsigned frame
    frame = mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3).pack(simulator)
    fcu = LinkSigning(mavlink2.MAVLink(None, 1, 1), SigningCounters(), link_id=1)
    fcu.install(KEY)
    signed = fcu.sign_frame(frame)
    assert signed is not None and is_signed(signed) and not is_signed(frame)
    receiver, counters = codec(255, 190, KEY)
    got = receiver.parse_buffer(signed)[0]
    assert got.get_type() == "HEARTBEAT", f"{got.get_type()}, counters {counters}"
    ids = (got.get_srcSystem(), got.get_srcComponent(), got.get_seq(), signed[-13])
    assert ids == (1, 25, frame[4], 1), f"(sys, comp, seq, link_id) = {ids}"
    assert fcu.sign_frame(signed) == signed, "a signed frame is signed again"
    assert fcu.sign_frame(b"\xfe\x09" + bytes(15)) is None, "MAVLink 1 cannot be signed"


def test_udp_link_signs_everything_and_answers_only_key_holders() -> None:
    """Two real UdpLinks on loopback: the keyed one ignores an unsigned sender (not even
    remembered as a peer), accepts a signed one, and signs a foreign unsigned frame it sends."""
    sock_a = bind_udp(LOOPBACK, 0, "a")
    sock_b = bind_udp(LOOPBACK, 0, "b")
    port_b = sock_b.getsockname()[1]
    a = UdpLink("a", sock_a, remote=None, source_system=1, source_component=1, link_id=3)
    b = UdpLink("b", sock_b, remote=None, source_system=2, source_component=1)
    unsigned_peer = bind_udp(LOOPBACK, 0, "c")
    try:
        a.set_signing_key(KEY)
        plain, _ = codec(9, 190, None)
        unsigned_peer.sendto(heartbeat().pack(plain), sock_a.getsockname())
        b.set_signing_key(KEY)
        b.remote = sock_a.getsockname()
        b.send(heartbeat())
        got = []
        deadline = time.monotonic() + 5.0
        while len(got) < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
            got += a.receive_with_senders()
        c = a.counters
        assert [m.get_type() for m, _ in got] == ["HEARTBEAT"], (got, c)
        assert (c.signing.unsigned_rejected, c.signing.signed_ok, c.rx_bad) == (1, 1, 0), c
        assert a.peers == [(LOOPBACK, port_b)], f"peers {a.peers}: the unsigned sender is one"
        a.send_bytes(heartbeat().pack(plain))  # e.g. the simulator's frame, forwarded
        echoed = []
        deadline = time.monotonic() + 5.0
        while not echoed and time.monotonic() < deadline:
            time.sleep(0.01)
            echoed += b.receive()
        assert [m.get_type() for m in echoed] == ["HEARTBEAT"], b.counters
        assert echoed[0].get_signed() and echoed[0].get_srcSystem() == 9, echoed[0]
    finally:
        for s in (a, b):
            s.close()
        unsigned_peer.close()


# ---- the command lines ---------------------------------------------------------------------


def test_the_fcu_child_gets_the_key_file_path_not_the_key(tmp_path: Path) -> None:
    path = tmp_path / "vehicle.key"
    write_key_file(path, KEY)
    args = sitl_cli.build_parser().parse_args(["run", "--no-log", f"--signing-key={path}"])
    plan = sitl_cli.launch_plan(args)
    command_line = " ".join(plan.fcu_args)
    assert f"--signing-key={path.resolve()}" in plan.fcu_args, plan.fcu_args
    assert KEY.hex() not in command_line.lower() and "signing   on" in plan.banner, command_line


@pytest.mark.parametrize("program", ["mars-sitl", "mars-gcs"])
def test_bad_key_file_exits_2_with_one_sentence(
    tmp_path: Path, program: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.key"
    path.write_bytes(b"0123")
    if program == "mars-sitl":
        code = sitl_cli.main(["run", "--no-log", f"--signing-key={path}"])
    else:
        code = gcs_cli.main([f"--signing-key={path}", "--timeout=0.1", "hold"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, f"exit {code}, stderr {err!r}"
    assert "32 raw bytes or 64 hex digits" in err, err


# ---- live SITL ------------------------------------------------------------------------------


def read_log(path: Path) -> tuple[dict[str, dict[str, str]], list[bytes], bytes]:
    """(metadata by name, raw MAVLink frames of every raw channel, the whole file)."""
    data = path.read_bytes()
    frames: list[bytes] = []
    with path.open("rb") as stream:
        reader = make_reader(stream)
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    with path.open("rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            if channel.topic.startswith("/mavlink/raw/"):
                frames.append(decode_raw_frame(message.data))
    return metadata, frames, data


def assert_key_absent(data: bytes, key: bytes, where: str) -> None:
    for form in (key, key.hex().encode(), key.hex().upper().encode()):
        assert form not in data, f"the key ({len(form)}-byte form) is in {where}"


def armed(gcs: GroundStation) -> bool:
    hb = gcs.wait_heartbeat()
    return bool(hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)


def signed_station(sitl: Sitl, key: bytes) -> GroundStation:
    gcs = GroundStation(sitl)
    gcs.use_signing_key(key)
    gcs.capture_frames = True
    gcs.wait_heartbeat(timeout_s=15.0)
    return gcs


def test_keyed_vehicle_obeys_only_correctly_signed_frames(tmp_path: Path) -> None:
    key_file = tmp_path / "vehicle.key"
    write_key_file(key_file, KEY)
    with running_sitl(log_dir=tmp_path, extra=[f"--signing-key={key_file}"]) as sitl:
        gcs = signed_station(sitl, KEY)
        gcs.wait_component(25, timeout_s=15.0)  # the simulator's heartbeat, forwarded
        port = sitl.ports.gcs_bind
        unsigned = RawStation(port, system=240, key=None)
        wrong_key = RawStation(port, system=241, key=OTHER_KEY)
        stale = RawStation(port, system=242, key=KEY, clock=lambda: time.time() - 120.0)
        attackers = (unsigned, wrong_key, stale)
        try:
            # given three stations without the right key, or with a clock 2 min behind
            for station in attackers:
                station.send(heartbeat())
                station.send(arm_command(sitl.sysid))
            unsigned.send(mavlink2.MAVLink_setup_signing_message(sitl.sysid, 1, OTHER_KEY, 0))
            # then none of their commands acts and none of them is even answered
            ack = gcs.poll("COMMAND_ACK", timeout_s=QUIET_S)
            assert ack is None, f"a rejected ARM was answered: {ack}"
            assert not armed(gcs), "an unsigned or badly signed ARM armed the vehicle"
            heard = [station.receive(0.2) for station in attackers]
            datagrams = [station.datagrams for station in attackers]
            assert not any(datagrams), f"rejected stations got {datagrams} datagrams: {heard}"
            report = gcs.wait_statustext("signing: gcs link rejected", timeout_s=5.0)
            # when the keyed ground station arms, with the vehicle key still in force
            frame = arm_command(sitl.sysid).pack(gcs.mav)
            gcs.conn.write(frame)
            ack = gcs.wait("COMMAND_ACK", lambda m: m.command == ARM, timeout_s=5.0, what="ACK")
            assert ack.result == ACCEPTED and armed(gcs), f"signed ARM: {ack}"
            assert gcs.command(ARM, 0).result == ACCEPTED and not armed(gcs)
            # a replay of its signed ARM frame is rejected as old
            gcs.conn.write(frame)
            replay_ack = gcs.poll("COMMAND_ACK", timeout_s=QUIET_S)
            assert replay_ack is None and not armed(gcs), f"the replayed ARM acted: {replay_ack}"
            # a keyed station whose clock is 30 s behind is a valid new stream
            late = RawStation(port, system=243, key=KEY, clock=lambda: time.time() - 30.0)
            late.send(arm_command(sitl.sysid))
            late_acks = [
                m for m in late.receive(5.0, "COMMAND_ACK") if m.get_type() == "COMMAND_ACK"
            ]
            late.close()
            assert late_acks and late_acks[0].result == ACCEPTED, f"30 s behind: {late_acks}"
            assert gcs.command(ARM, 0).result == ACCEPTED
            # everything the ground station heard was signed, the simulator's frames too
            frames = list(gcs.frames)
            components = {f[6] for f in frames}
            unsigned_frames = [f for f in frames if not is_signed(f)]
            assert frames and not unsigned_frames, f"{len(unsigned_frames)}/{len(frames)} unsigned"
            assert {1, 25} <= components, f"components heard {components}"
            assert gcs.signing.counters.rejected == 0, gcs.signing.counters
        finally:
            for station in attackers:
                station.close()
            gcs.close()
    metadata, raw, data = read_log(sitl.log_path)
    counts = metadata.get("signing", {})
    expected_min = {
        "gcs_unsigned_rejected": 3,  # HEARTBEAT, ARM, SETUP_SIGNING
        "gcs_bad_signature_rejected": 2,
        "gcs_old_timestamp_rejected": 3,  # the stale station's two frames and the replay
    }
    short = {k: counts.get(k) for k, v in expected_min.items() if int(counts.get(k, -1)) < v}
    assert not short, f"signing counters in the log {counts}, expected at least {expected_min}"
    assert metadata["run"].get("signing") == "on", metadata["run"]
    assert counts["signing_changes"] == "0", f"the unsigned SETUP_SIGNING acted: {counts}"
    assert_key_absent(data, KEY, "the MCAP log")
    assert not [f for f in raw if f[0] == 0xFD and f[7:10] == b"\x00\x01\x00"], "SETUP_SIGNING"
    print(
        f"\nrejection report {report!r}; {len(frames)} frames heard, all signed;"
        f" counters in the log {counts}"
    )


def test_setup_signing_installs_then_removes_the_key_and_never_logs_it(tmp_path: Path) -> None:
    with running_sitl(log_dir=tmp_path) as sitl:
        gcs = GroundStation(sitl)
        try:
            gcs.wait_heartbeat(timeout_s=15.0)
            # a key for the simulator (component 25) is neither installed nor forwarded
            gcs.mav.setup_signing_send(sitl.sysid, 25, OTHER_KEY, 0)
            # given a vehicle without a key, any ground link is trusted: install one
            gcs.send_setup_signing(KEY)
            gcs.wait_statustext("signing key installed", timeout_s=5.0)  # signed: we check
            outsider = RawStation(sitl.ports.gcs_bind, system=240, key=None)
            outsider.send(arm_command(sitl.sysid))
            outsider_heard = outsider.receive(QUIET_S)
            outsider.close()
            assert not outsider_heard and not armed(gcs), f"outsider heard {kinds(outsider_heard)}"
            assert gcs.command(ARM, 1).result == ACCEPTED and armed(gcs)
            assert gcs.command(ARM, 0).result == ACCEPTED
            signed_before = gcs.signing.counters.signed_ok
            # then removing it over the now signed link turns signing off
            gcs.send_setup_signing(None)
            gcs.wait_statustext("signing disabled", timeout_s=5.0)
            hb = gcs.poll("HEARTBEAT", timeout_s=3.0)
            assert hb is not None and not hb.get_signed(), f"heartbeat after removal: {hb}"
        finally:
            gcs.close()
    metadata, raw, data = read_log(sitl.log_path)
    counts = metadata.get("signing", {})
    assert counts.get("signing_changes") == "2", counts
    assert counts.get("setup_signing_refused") == "1", f"SETUP_SIGNING for component 25: {counts}"
    assert int(counts.get("gcs_unsigned_rejected", 0)) >= 1, counts
    assert "signing" not in metadata["run"], metadata["run"]
    assert_key_absent(data, KEY, "the MCAP log")
    assert_key_absent(data, OTHER_KEY, "the MCAP log")
    setup = [f for f in raw if f[0] == 0xFD and f[7:10] == b"\x00\x01\x00"]
    assert not setup, f"{len(setup)} SETUP_SIGNING frames in the raw log"
    print(f"\n{signed_before} signed frames heard while keyed; counters {counts}")
