"""MAVLink 2 message signing: the key file, the acceptance policy and the timestamp rules.

mavlink-protocol.md §4.4. A signed frame carries ``link_id``, a 48-bit timestamp (10 µs units
since 2015-01-01 UTC) and the first 6 bytes of SHA-256(key + frame). pymavlink signs and checks
frames once ``mav.signing.secret_key`` is set; :class:`LinkSigning` plugs into one pymavlink
codec and changes three things:

* the signature is checked *before* the timestamp is believed: pymavlink records a stream's
  timestamp before it compares signatures, so one forged frame with a far-future timestamp
  would make every genuine frame of that stream "old" (a denial of service without the key);
* outgoing timestamps never fall behind the wall clock (:class:`ClockedSigning`): pymavlink
  only adds 1 per frame, so after two minutes of telemetry a freshly started ground station
  would see our "new stream" more than a minute in the past and reject all of it;
* every rejection is counted by its reason (:class:`SigningCounters`).

Unsigned frames are accepted only for :data:`UNSIGNED_ALLOWED` (RADIO_STATUS, as PX4,
ArduPilot and MAVProxy do: radios inject it unsigned). The key is never printed or logged.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import stat
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

KEY_LEN_B = 32
EPOCH_2015_UNIX_S = 1_420_070_400
TIMESTAMP_UNITS_PER_S = 100_000  # 10 µs
NEW_STREAM_WINDOW = 60 * TIMESTAMP_UNITS_PER_S  # a new stream may be at most 1 min behind us
SIGNATURE_BLOCK_LEN_B = 13  # link_id (1) + timestamp (6) + signature (6)
UNSIGNED_ALLOWED = frozenset({mavlink2.MAVLINK_MSG_ID_RADIO_STATUS})
SETUP_SIGNING_ID = mavlink2.MAVLINK_MSG_ID_SETUP_SIGNING
_V2_HEADER_LEN_B = 10
_MAX_STREAMS = 1024  # streams are created only by frames that carry a good signature


class SigningKeyError(Exception):
    """A key file that cannot be used; the message is one sentence and never shows the key."""


def load_key_file(path: Path, *, warn: Callable[[str], None] | None = None) -> bytes:
    """The 32-byte key in ``path``: 32 raw bytes, or 64 hex digits and an optional newline.

    ``warn`` gets one sentence when group or others may read the file (as ssh warns).
    """
    try:
        data = path.read_bytes()
        mode = path.stat().st_mode
    except OSError as exc:
        raise SigningKeyError(
            f"cannot read the signing key file {path}: {exc.strerror or exc}"
        ) from None
    key = _parse_key(data)
    if key is None:
        raise SigningKeyError(
            f"the signing key file {path} must hold 32 raw bytes or 64 hex digits "
            f"(it holds {len(data)} bytes)"
        )
    if not any(key):
        raise SigningKeyError(
            f"the signing key file {path} holds an all-zero key, which means 'no signing'"
        )
    if warn is not None and mode & (stat.S_IRWXG | stat.S_IRWXO):
        warn(
            f"warning: the signing key file {path} is accessible by group or others "
            f"(mode {stat.S_IMODE(mode):03o}); chmod 600 it"
        )
    return key


def _parse_key(data: bytes) -> bytes | None:
    if len(data) == KEY_LEN_B:
        return data
    text = data[:-2] if data.endswith(b"\r\n") else data[:-1] if data.endswith(b"\n") else data
    if len(text) != 2 * KEY_LEN_B:
        return None
    try:
        return bytes.fromhex(text.decode("ascii"))
    except (UnicodeDecodeError, ValueError):
        return None


def write_key_file(path: Path, key: bytes) -> None:
    """``key`` as 64 hex digits in a new file readable by its owner only (mode 600)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as out:
        out.write(key.hex() + "\n")


def wall_timestamp(unix_s: float) -> int:
    """``unix_s`` as a signing timestamp (10 µs units since 2015-01-01 UTC)."""
    return max(0, int((unix_s - EPOCH_2015_UNIX_S) * TIMESTAMP_UNITS_PER_S))


@dataclass(slots=True)
class SigningCounters:
    """What the signing check decided, frame by frame."""

    signed_ok: int = 0  # good signature, timestamp in order
    unsigned_rejected: int = 0
    bad_signature_rejected: int = 0  # signed with another key, or altered
    old_timestamp_rejected: int = 0  # replayed / older than its stream, or new stream > 1 min old
    unsigned_accepted: int = 0  # unsigned (or badly signed) frames of UNSIGNED_ALLOWED
    tx_unsignable: int = 0  # frames not sent on a signing link because they cannot be signed

    @property
    def rejected(self) -> int:
        return self.unsigned_rejected + self.bad_signature_rejected + self.old_timestamp_rejected

    def as_strings(self) -> dict[str, str]:
        names = (
            "signed_ok",
            "unsigned_rejected",
            "bad_signature_rejected",
            "old_timestamp_rejected",
            "unsigned_accepted",
            "tx_unsignable",
        )
        return {name: str(getattr(self, name)) for name in names}


class ClockedSigning(mavlink2.MAVLinkSigning):
    """pymavlink's signing state with a timestamp that never falls behind the wall clock.

    pymavlink reads ``timestamp`` to sign a frame and to judge a new stream, and writes it
    (+1 per frame sent, max with each good frame received); reading here gives
    max(stored, now), so outgoing timestamps follow the clock and stay strictly increasing.
    """

    def __init__(self, clock: Callable[[], float] = time.time) -> None:
        self._clock = clock
        self._timestamp = 0
        super().__init__()

    @property  # type: ignore[override]
    def timestamp(self) -> int:
        return max(self._timestamp, wall_timestamp(self._clock()))

    @timestamp.setter
    def timestamp(self, value: int) -> None:
        self._timestamp = value


class LinkSigning:
    """The signing of one pymavlink codec: off until :meth:`install` gets a key."""

    def __init__(
        self,
        mav: mavlink2.MAVLink,
        counters: SigningCounters,
        *,
        link_id: int,
        clock: Callable[[], float] = time.time,
        allow_unsigned: frozenset[int] = UNSIGNED_ALLOWED,
    ) -> None:
        if not 0 <= link_id <= 255:
            raise ValueError(f"link_id {link_id} is outside 0..255")
        self.mav = mav
        self.counters = counters
        self.link_id = link_id
        self.allow_unsigned = allow_unsigned
        self.state = ClockedSigning(clock)
        self.state.link_id = link_id
        self._streams: dict[tuple[int, int, int], int] = {}
        self._pending: str | None = None
        mav.signing = self.state
        mav.check_signature = self._check  # type: ignore[method-assign]

    @property
    def active(self) -> bool:
        return self.state.secret_key is not None

    def install(self, key: bytes | None, initial_timestamp: int = 0) -> None:
        """Sign with ``key`` and require signed frames from now on; None: signing off."""
        state = self.state
        self._streams.clear()
        self._pending = None
        if key is None:
            state.secret_key = None
            state.sign_outgoing = False
            state.allow_unsigned_callback = None
            return
        if len(key) != KEY_LEN_B:
            raise ValueError(f"a signing key has {KEY_LEN_B} bytes, not {len(key)}")
        state.secret_key = bytes(key)
        state.sign_outgoing = True
        state.allow_unsigned_callback = self._allow_unsigned
        state.timestamp = max(state.timestamp, int(initial_timestamp))

    def _check(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        """Replaces ``MAVLink.check_signature``: signature first, then the timestamp rules."""
        key = self.state.secret_key
        assert key is not None
        signature = hashlib.sha256(key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(signature, bytes(msgbuf[-6:])):
            self._pending = "bad_signature"
            return False
        link_id = msgbuf[-SIGNATURE_BLOCK_LEN_B]
        low, high = struct.unpack("<IH", msgbuf[-12:-6])
        timestamp = low | (high << 32)
        stream = (link_id, src_system, src_component)
        last = self._streams.get(stream)
        if last is not None:
            if timestamp <= last:
                self._pending = "old_timestamp"
                return False
        elif timestamp + NEW_STREAM_WINDOW < self.state.timestamp:
            self._pending = "old_timestamp"
            return False
        elif len(self._streams) >= _MAX_STREAMS:
            self._streams.pop(next(iter(self._streams)))
        self._streams[stream] = timestamp
        self.state.timestamp = max(self.state.timestamp, timestamp)
        self.counters.signed_ok += 1
        return True

    def _allow_unsigned(self, mav: mavlink2.MAVLink, msg_id: int) -> bool:
        """pymavlink asks this for every unsigned frame and every failed signed one."""
        del mav
        reason = self._pending or "unsigned"
        self._pending = None
        counters = self.counters
        if msg_id in self.allow_unsigned:
            counters.unsigned_accepted += 1
            return True
        if reason == "bad_signature":
            counters.bad_signature_rejected += 1
        elif reason == "old_timestamp":
            counters.old_timestamp_rejected += 1
        else:
            counters.unsigned_rejected += 1
        return False

    def sign_frame(self, frame: bytes) -> bytes | None:
        """``frame`` (an unsigned MAVLink 2 frame packed elsewhere: the simulator's, forwarded)
        signed with our key, link id and timestamp, its header (ids, seq) kept; None if it
        cannot be signed (MAVLink 1, truncated, or a message id we do not know the CRC of)."""
        key = self.state.secret_key
        assert key is not None
        if len(frame) < _V2_HEADER_LEN_B + 2 or frame[0] != mavlink2.PROTOCOL_MARKER_V2:
            return None
        if frame[2] & mavlink2.MAVLINK_IFLAG_SIGNED:
            return frame
        payload_len = frame[1]
        if len(frame) != _V2_HEADER_LEN_B + payload_len + 2:
            return None
        msg_id = frame[7] | (frame[8] << 8) | (frame[9] << 16)
        message_class = mavlink2.mavlink_map.get(msg_id)
        if message_class is None:
            return None
        body = bytearray(frame[: _V2_HEADER_LEN_B + payload_len])
        body[2] |= mavlink2.MAVLINK_IFLAG_SIGNED
        crc = mavlink2.x25crc(body[1:])
        crc.accumulate(struct.pack("B", message_class.crc_extra))
        body += struct.pack("<H", crc.crc)
        state = self.state
        timestamp = state.timestamp
        state.timestamp = timestamp + 1
        body += struct.pack("<BQ", state.link_id, timestamp)[:7]
        body += hashlib.sha256(key + bytes(body)).digest()[:6]
        return bytes(body)


def is_signed(frame: bytes) -> bool:
    """True for a MAVLink 2 frame with the signed flag."""
    return (
        len(frame) > 2
        and frame[0] == mavlink2.PROTOCOL_MARKER_V2
        and bool(frame[2] & mavlink2.MAVLINK_IFLAG_SIGNED)
    )


def frame_message_id(frame: bytes) -> int | None:
    """The message id in a MAVLink 1 or 2 frame's header, None if too short."""
    if len(frame) >= _V2_HEADER_LEN_B and frame[0] == mavlink2.PROTOCOL_MARKER_V2:
        return frame[7] | (frame[8] << 8) | (frame[9] << 16)
    if len(frame) >= 6 and frame[0] == mavlink2.PROTOCOL_MARKER_V1:
        return frame[5]
    return None
