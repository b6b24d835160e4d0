"""Hostile input against a flying vehicle: the mission goes on and every rejection is counted.

One logged SITL at ``--speed 2`` (paced, so the bundled Jezero survey lasts about a minute of
wall time while we attack) flies ``gcs/missions/jezero_survey.plan``, uploaded and started
through the library's :class:`GcsLink` on the GCS link; a thread follows it with the same
watch ``mars-gcs fly`` uses. Attackers are raw UDP sockets of their own (system 200) sending to
the FCU's GCS and API bind ports and to the simulator's HIL port. The inputs are drawn by
hypothesis with ``derandomize=True`` (the same inputs on every run), bounded in count and in
wall time per category:

- random bytes;
- valid frames truncated at every length, with one bit flipped, with a bad CRC;
- valid messages (pymavlink's encoder, correct CRC) with extreme values: COMMAND_LONG and
  COMMAND_INT with NaN / infinities / float32 extremes and unknown command ids, DO_SET_MODE with
  modes that do not exist, ARM_DISARM with a param1 neither 0 nor 1, REQUEST_MESSAGE and
  SET_MESSAGE_INTERVAL with absurd ids and intervals; MISSION_COUNT with 65535 or a wrong
  mission type, MISSION_ITEM_INT with seq gaps and NaN; PARAM_SET / PARAM_REQUEST_READ with
  non-finite values, unknown names and 16-character ids without NUL;
- FILE_TRANSFER_PROTOCOL to the simulator (component 25): paths with ``..``, absolute paths,
  NUL bytes, non-UTF-8, unknown opcodes, sizes above 239, huge offsets;
- valid frames from a foreign address on the HIL port (locked to the FCU: counted, ignored);
- a flood of 2000 valid, harmless commands (REQUEST_MESSAGE, SET_MESSAGE_INTERVAL to the
  default) in a few seconds.

Deliberately NOT sent: anything that legitimately changes the flight — disarm, land, RTL,
takeoff, reposition, DO_SET_MODE to an existing mode, MISSION_START, DO_SET_MISSION_CURRENT,
MISSION_SET_CURRENT, MISSION_CLEAR_ALL, MISSION_COUNT(0) of the mission type (a clear),
a complete mission upload, PARAM_SET of a known parameter to a finite value, stream rates
other than the default. The point is that garbage and extreme values do not disturb the
mission; an operator's valid commands are obeyed, as they must be.

Where each rejection is counted: frames that fail to parse on the ground links are
``SYS_STATUS.errors_comm`` (and ``drop_rate_comm``); valid but refused messages get their
protocol's answer (COMMAND_ACK not ACCEPTED, MISSION_ACK error, FTP NAK, STATUSTEXT for a
refused PARAM_SET); the simulator's refusals (foreign datagrams, FTP malformed / refused paths)
are in its "sim rejected" / "sim FTP" STATUSTEXT summary, forwarded by the FCU and logged.
Datagrams the kernel itself dropped (a full receive buffer, read from /proc/net/udp) are
subtracted from what must have been counted, and reported.
"""

from __future__ import annotations

import math
import re
import socket
import struct
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import GroundStation, Sitl, running_sitl

from fcu.control.flat_gains import FlatGains
from fcu.fcu_params import FcuParams
from fcu.mission.nav_params import NavParams
from gcs.commands import start_mission
from gcs.fly import DEFAULT_MISSION_PATH, _FlightWatch, flown_items
from gcs.mission_client import upload_mission
from gcs.mission_files import load_mission_file
from logs.flight_report import flight_figures
from logs.reader import open_log
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.wire.param_server import ParameterServer

pytestmark = pytest.mark.timeout(240)

ATTACKER_SYSID = 200
ATTACKER_COMPID = 190
SIM_COMPID = 25
SPEED = "1.5"  # the survey lasts ~75 s of wall time: the attack ends well before
FLIGHT_TIMEOUT_S = 150.0  # the survey takes ~55 s of wall time at --speed 2 unattacked
CATEGORY_BUDGET_S = 6.0  # wall time of the sending of one category
COUNT_TIMEOUT_S = 6.0  # SYS_STATUS is streamed at 1 Hz; the sim reports every 5 s at most
# Tracking bound from the log's truth: the unattacked calm survey has a max error of 0.014 m
# (measured, speed 2, seed 0); a hostile input that reached the flight (a lost or late control
# step, a mode or setpoint change) shows as centimetres to metres. 0.1 m is 7x the calm figure.
MAX_TRACKING_ERROR_M = 0.1
BURST = 16  # datagrams between two short pauses: the receivers drain every 5 ms

FLOAT32 = st.floats(width=32, allow_nan=True, allow_infinity=True)
EXTREME_FLOAT32 = st.sampled_from(
    [math.nan, math.inf, -math.inf, 3.4028235e38, -3.4028235e38, 1.4e-45, -0.0, 1e30, -1e30]
)
HOSTILE_FLOAT = st.one_of(EXTREME_FLOAT32, FLOAT32)


# ---- the attacker ----------------------------------------------------------------------------


def udp_drops(port: int) -> int:
    """Datagrams the kernel dropped for the socket bound to 127.0.0.1:``port``."""
    wanted = f"0100007F:{port:04X}"
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        fields = line.split()
        if fields[1] == wanted:
            return int(fields[-1])
    return 0


@dataclass
class Attacker:
    """A raw UDP socket of its own, with a MAVLink encoder and a parser for what comes back."""

    sock: socket.socket = field(init=False)
    mav: mavlink2.MAVLink = field(init=False)
    parser: mavlink2.MAVLink = field(init=False)
    sent: Counter[int] = field(default_factory=Counter)  # datagrams per destination port
    replies: list[mavlink2.MAVLink_message] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.setblocking(False)
        self.mav = mavlink2.MAVLink(None, srcSystem=ATTACKER_SYSID, srcComponent=ATTACKER_COMPID)
        self.parser = mavlink2.MAVLink(None)
        self.parser.robust_parsing = True

    def frame(self, msg: mavlink2.MAVLink_message) -> bytes:
        return bytes(msg.pack(self.mav))

    def send(self, port: int, data: bytes) -> None:
        self.sock.sendto(data, ("127.0.0.1", port))
        self.sent[port] += 1
        if sum(self.sent.values()) % BURST == 0:
            time.sleep(0.002)
            self.drain()

    def drain(self, for_s: float = 0.0) -> None:
        deadline = time.monotonic() + for_s
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    return
                time.sleep(0.005)
                continue
            for msg in self.parser.parse_buffer(data) or ():
                # answers to us; the telemetry every peer of the link gets is not kept
                mine = getattr(msg, "target_system", None) == ATTACKER_SYSID
                if mine or msg.get_type() == "PARAM_VALUE":  # a set's echo goes to all
                    self.replies.append(msg)
            self.parser.buf = bytearray()
            self.parser.buf_index = 0

    def take(self, kind: str) -> list[mavlink2.MAVLink_message]:
        """The replies of ``kind`` addressed to us, removed from the list."""
        mine = [m for m in self.replies if m.get_type() == kind]
        self.replies = [m for m in self.replies if m.get_type() != kind]
        return mine

    def close(self) -> None:
        self.sock.close()


def run_examples(
    strategy: st.SearchStrategy, send: Callable[[object], None], max_examples: int
) -> int:
    """Draw up to ``max_examples`` inputs (deterministically) and ``send`` each, within
    CATEGORY_BUDGET_S of wall time; returns how many were sent."""
    sent = [0]
    deadline = time.monotonic() + CATEGORY_BUDGET_S

    @settings(
        max_examples=max_examples,
        deadline=None,
        derandomize=True,
        database=None,
        phases=(Phase.explicit, Phase.generate),
        suppress_health_check=list(HealthCheck),
    )
    @given(strategy)
    def one(example: object) -> None:
        if time.monotonic() < deadline:
            send(example)
            sent[0] += 1

    one()
    return sent[0]


# ---- the flight --------------------------------------------------------------------------------


@dataclass
class Flight:
    sitl: Sitl
    gs: GroundStation
    watch: _FlightWatch
    attacker: Attacker
    sys_status: list[tuple[float, int, int, int]] = field(default_factory=list)
    stop: threading.Event = field(default_factory=threading.Event)
    thread: threading.Thread | None = None
    expected_bad: int = 0  # unparsable datagrams sent to the ground links, all categories
    errors_after_garbage: int | None = None  # errors_comm once the last garbage was counted
    tried: dict[str, int] = field(default_factory=dict)
    counted: dict[str, str] = field(default_factory=dict)

    def follow(self) -> None:
        """The ground station's side (its own thread): heartbeat, watch, note SYS_STATUS."""
        while not self.stop.is_set():
            msg = self.gs.receive(0.2)
            if msg is None:
                continue
            self.watch.note(msg, time.monotonic())
            if msg.get_type() == "SYS_STATUS" and msg.get_srcComponent() == 1:
                self.sys_status.append(
                    (time.monotonic(), msg.errors_comm, msg.drop_rate_comm, msg.errors_count1)
                )

    @property
    def in_flight(self) -> bool:
        return self.watch.flew and not self.watch.landed

    def ground_drops(self) -> int:
        ports = self.sitl.ports
        return udp_drops(ports.gcs_bind) + udp_drops(ports.api_bind)

    def errors_comm(self, at_least: int, what: str) -> int:
        """The first SYS_STATUS.errors_comm >= ``at_least`` received from now on."""
        start = time.monotonic()
        deadline = start + COUNT_TIMEOUT_S
        seen = None
        while time.monotonic() < deadline:
            fresh = [s for s in self.sys_status if s[0] >= start]
            if fresh:
                seen = fresh[-1][1]
                if seen >= at_least:
                    return seen
            time.sleep(0.1)
        raise AssertionError(
            f"{what}: SYS_STATUS.errors_comm is {seen} after {COUNT_TIMEOUT_S:g} s, expected"
            f" >= {at_least} ({self.expected_bad} unparsable datagrams sent to the ground links,"
            f" {self.ground_drops()} dropped by the kernel)"
        )

    def settled_errors_comm(self) -> int:
        """errors_comm once two consecutive SYS_STATUS agree (nothing in flight any more)."""
        deadline = time.monotonic() + COUNT_TIMEOUT_S
        while time.monotonic() < deadline:
            mark = len(self.sys_status)
            time.sleep(2.5)
            recent = self.sys_status[mark:]
            if len(recent) >= 2 and recent[-1][1] == recent[-2][1]:
                return recent[-1][1]
        raise AssertionError(f"errors_comm did not settle: {self.sys_status[-4:]}")

    def sim_summary(self, pattern: str, at_least: dict[str, int], what: str) -> dict[str, int]:
        """The latest simulator summary STATUSTEXT matching ``pattern`` with every named group
        at least as given."""
        deadline = time.monotonic() + COUNT_TIMEOUT_S + 2.0
        last = None
        while time.monotonic() < deadline:
            for text in reversed(list(self.gs.statustexts)):
                found = re.search(pattern, text)
                if found:
                    last = {k: int(v) for k, v in found.groupdict().items()}
                    break
            if last is not None and all(last[k] >= v for k, v in at_least.items()):
                return last
            time.sleep(0.2)
        raise AssertionError(f"{what}: the simulator reported {last}, expected >= {at_least}")


def _live_children(sitl: Sitl) -> list[int]:
    """Pids of the live children of ``mars-sitl run`` (the simulator and the FCU)."""
    children = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == sitl.process.pid and fields[0] not in ("Z", "X"):
            children.append(int(stat.parent.name))
    return children


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Flight]:
    log_dir = tmp_path_factory.mktemp("hostile_log")
    # the simulator's navigation solution (--nav ideal): the attacks are on the MAVLink
    # links, and the tracking bound below is the controller's, which on the estimator would
    # also carry the dead-reckoned climb through the odometry's first metre (up to ~0.2 m);
    # bad sensor data reaching the estimator is the failure-injection tests' subject
    with running_sitl(speed=SPEED, log_dir=log_dir, extra=("--nav=ideal",)) as sitl:
        gs = GroundStation(sitl)
        attacker = Attacker()
        mission = load_mission_file(DEFAULT_MISSION_PATH)
        gs.wait_vehicle()
        upload_mission(gs, mission.items)
        watch = _FlightWatch(total=len(flown_items(mission)), reached=[])
        watch.last_heard_s = time.monotonic()
        start_mission(gs)
        f = Flight(sitl, gs, watch, attacker)
        f.thread = threading.Thread(target=f.follow, daemon=True)
        f.thread.start()
        deadline = time.monotonic() + 30.0
        while not watch.flew and time.monotonic() < deadline:
            time.sleep(0.1)
        assert watch.flew, f"the vehicle did not take off within 30 s: {gs.statustexts[-5:]}"
        try:
            yield f
        finally:
            f.stop.set()
            f.thread.join(5.0)
            attacker.close()
            gs.close()


# ---- categories --------------------------------------------------------------------------------


def test_random_bytes(flight: Flight) -> None:
    """Given random datagrams of 0..300 bytes, when sent to the GCS, API and HIL ports, then
    each one is counted in errors_comm (ground) or rx_foreign (HIL), and the vehicle flies on."""
    f, a, ports = flight, flight.attacker, flight.sitl.ports
    before = f.sys_status[-1][1] if f.sys_status else 0
    assert before == 0, f"errors_comm is {before} before any hostile input"
    drops_before = f.ground_drops()
    sim_foreign_before = a.sent[ports.sim]

    def send(data: object) -> None:
        assert isinstance(data, bytes)
        for port in (ports.gcs_bind, ports.api_bind, ports.sim):
            a.send(port, data)

    assert f.in_flight, "not flying before the attack"
    n = run_examples(st.binary(min_size=0, max_size=300), send, 400)
    a.drain(0.2)
    f.expected_bad += 2 * n
    drops = f.ground_drops() - drops_before
    after = f.errors_comm(before + 2 * n - drops, "random bytes")
    f.tried["random bytes"] = 3 * n
    f.counted["random bytes"] = (
        f"errors_comm +{after - before} for {2 * n} ground datagrams ({drops} kernel drops);"
        f" {a.sent[ports.sim] - sim_foreign_before} to HIL"
    )
    assert n >= 100, f"only {n} random inputs tried in {CATEGORY_BUDGET_S} s"


def _sample_frames(a: Attacker) -> list[bytes]:
    return [
        a.frame(
            mavlink2.MAVLink_heartbeat_message(
                mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
            )
        ),
        a.frame(
            mavlink2.MAVLink_command_long_message(
                1, 1, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0
            )
        ),
        a.frame(mavlink2.MAVLink_param_request_read_message(1, 1, b"MPC_XY_VEL_MAX", -1)),
        a.frame(
            mavlink2.MAVLink_mission_item_int_message(
                1, 1, 0, 6, 16, 0, 1, 0, 0, 0, math.nan, 184447000, 774508000, 5.0, 0
            )
        ),
    ]


def test_corrupted_frames(flight: Flight) -> None:
    """Given valid frames, when sent truncated at every length, with one bit flipped (all
    detected by the CRC-16) or with a wrong CRC, then every datagram is counted as bad."""
    f, a, ports = flight, flight.attacker, flight.sitl.ports
    before = f.settled_errors_comm()
    drops_before = f.ground_drops()
    frames = _sample_frames(a)
    corrupted: list[bytes] = []
    for frame in frames:
        corrupted += [frame[:cut] for cut in range(len(frame))]  # truncated at every length
        crc = struct.unpack_from("<H", frame, len(frame) - 2)[0]
        for delta in (1, 0x8000, 0xFFFF):
            corrupted.append(frame[:-2] + struct.pack("<H", crc ^ delta))
    truncated_and_crc = len(corrupted)

    def flip(choice: object) -> None:
        index, bit = choice  # type: ignore[misc]
        frame = bytearray(frames[index % len(frames)])
        frame[(bit // 8) % len(frame)] ^= 1 << (bit % 8)
        for port in (ports.gcs_bind, ports.api_bind, ports.sim):
            a.send(port, bytes(frame))

    assert f.in_flight, "not flying before the attack"
    for data in corrupted:
        for port in (ports.gcs_bind, ports.api_bind, ports.sim):
            a.send(port, data)
    flips = run_examples(st.tuples(st.integers(0, 3), st.integers(0, 8 * 80)), flip, 300)
    a.drain(0.2)
    n = truncated_and_crc + flips
    f.expected_bad += 2 * n
    drops = f.ground_drops() - drops_before
    after = f.errors_comm(before + 2 * n - drops, "corrupted frames")
    f.errors_after_garbage = f.settled_errors_comm()  # only valid frames are sent from now on
    f.tried["corrupted frames"] = 3 * n
    f.counted["corrupted frames"] = (
        f"errors_comm +{after - before} for {2 * n} ground datagrams ({truncated_and_crc}"
        f" truncated/bad-CRC + {flips} bit flips, per link; {drops} kernel drops)"
    )


_HANDLED = frozenset(
    {
        mavlink2.MAV_CMD_COMPONENT_ARM_DISARM,
        mavlink2.MAV_CMD_NAV_TAKEOFF,
        mavlink2.MAV_CMD_NAV_LAND,
        mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH,
        mavlink2.MAV_CMD_MISSION_START,
        mavlink2.MAV_CMD_DO_SET_MODE,
        mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT,
        mavlink2.MAV_CMD_DO_REPOSITION,
        mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
        mavlink2.MAV_CMD_REQUEST_MESSAGE,
        mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    }
)
UNKNOWN_COMMAND = st.integers(0, 65535).filter(lambda c: c not in _HANDLED)
STREAM_IDS = frozenset({0, 1, 24, 30, 31, 32, 33, 36, 74, 83, 85, 105, 147, 230, 245, 350})


def _not_a_valid_request(message_id: float, interval: float) -> bool:
    """SET_MESSAGE_INTERVAL values a PX4 FCU refuses (or that name no message): never -1/0
    or a positive interval for a real stream, which would legitimately change telemetry."""
    if not (math.isfinite(message_id) and math.isfinite(interval)):
        return True
    return interval < -1 or interval > 2**31 or message_id != int(message_id) or message_id < 0


def _uint16(value: float) -> bool:
    return math.isfinite(value) and value == int(value) and 0 <= value <= 0xFFFF


def _absurd_request(params: tuple[float, ...]) -> bool:
    """REQUEST_MESSAGE that no FCU can serve: the id is not an integer, or it is
    MESSAGE_INTERVAL (244) about an id that is not a uint16."""
    message_id, about = params[0], params[1]
    if message_id == 244.0:
        return not _uint16(about)
    return not (math.isfinite(message_id) and message_id == int(message_id))


def _command_strategy() -> st.SearchStrategy:
    seven = st.tuples(*[HOSTILE_FLOAT] * 7)
    unknown = st.tuples(st.just("unknown"), UNKNOWN_COMMAND, seven)
    set_mode = st.tuples(
        st.just("mode"),
        st.just(mavlink2.MAV_CMD_DO_SET_MODE),
        st.tuples(
            st.one_of(HOSTILE_FLOAT, st.just(1.0)),
            st.one_of(HOSTILE_FLOAT, st.integers(7, 255).map(float)),
            st.one_of(HOSTILE_FLOAT, st.integers(9, 255).map(float)),
            *[HOSTILE_FLOAT] * 4,
        ),
    )
    arm = st.tuples(
        st.just("arm"),
        st.just(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM),
        st.tuples(HOSTILE_FLOAT.filter(lambda p: p not in (0.0, 1.0)), *[HOSTILE_FLOAT] * 6),
    )
    request = st.tuples(
        st.just("request"),
        st.just(mavlink2.MAV_CMD_REQUEST_MESSAGE),
        st.tuples(
            st.one_of(HOSTILE_FLOAT, st.just(244.0)), HOSTILE_FLOAT, *[HOSTILE_FLOAT] * 5
        ).filter(_absurd_request),
    )
    interval = st.tuples(
        st.just("interval"),
        st.just(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL),
        st.tuples(
            st.one_of(HOSTILE_FLOAT, st.sampled_from(sorted(STREAM_IDS)).map(float)),
            HOSTILE_FLOAT,
            *[HOSTILE_FLOAT] * 5,
        ).filter(lambda p: _not_a_valid_request(p[0], p[1])),
    )
    return st.tuples(
        st.one_of(unknown, set_mode, arm, request, interval),
        st.booleans(),  # COMMAND_INT instead of COMMAND_LONG
        st.integers(-(2**31), 2**31 - 1),
        st.integers(0, 255),  # frame of a COMMAND_INT
        st.sampled_from([0, 1]),  # target component: broadcast or the autopilot
    )


def _mode_is_real(params: tuple[float, ...]) -> bool:
    from fcu.mission.flight_modes import decode_main_sub

    base, main, sub = params[0], params[1], params[2]
    custom = math.isfinite(base) and int(base) & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    return bool(custom) and decode_main_sub(main, sub) is not None


def test_extreme_commands(flight: Flight) -> None:
    """Given COMMAND_LONG / COMMAND_INT with unknown ids, NaN, infinities and float32 extremes,
    non-existent modes, absurd message requests and intervals, then each gets a COMMAND_ACK
    that is not ACCEPTED (the refusal the GCS sees) and none is counted as a bad frame."""
    f, a, ports = flight, flight.attacker, flight.sitl.ports
    a.take("COMMAND_ACK")
    sent: Counter[str] = Counter()

    def send(example: object) -> None:
        (kind, command, params), as_int, xy, frame, compid = example  # type: ignore[misc]
        if kind == "mode" and _mode_is_real(params):
            return
        if as_int:
            msg = mavlink2.MAVLink_command_int_message(
                1, compid, frame, command, 0, 0, *params[:4], xy, -xy - 1, params[6]
            )
        else:
            msg = mavlink2.MAVLink_command_long_message(1, compid, command, 0, *params)
        a.send(ports.gcs_bind if sent.total() % 2 == 0 else ports.api_bind, a.frame(msg))
        sent[kind] += 1

    assert f.in_flight, "not flying before the attack"
    run_examples(_command_strategy(), send, 600)
    a.drain(1.0)
    acks = a.take("COMMAND_ACK")
    results = Counter(mavlink2.enums["MAV_RESULT"][m.result].name for m in acks)
    accepted = [m for m in acks if m.result == mavlink2.MAV_RESULT_ACCEPTED]
    total = sent.total()
    f.tried["extreme commands"] = total
    f.counted["extreme commands"] = f"{len(acks)} COMMAND_ACK {dict(results)}; sent {dict(sent)}"
    assert not accepted, f"hostile commands accepted: {[(m.command, m.result) for m in accepted]}"
    # an ACK lost on loopback is not a refusal missed; a missing one beyond 1 % is
    assert len(acks) >= 0.99 * total, f"{len(acks)} COMMAND_ACK for {total} commands: {results}"


def _mission_strategy() -> st.SearchStrategy:
    mission = st.just(mavlink2.MAV_MISSION_TYPE_MISSION)
    # not an upload's type: ALL (3, for clearing only) and unknown ones. FENCE (1) and RALLY (2)
    # are upload types, and an empty one is a valid upload (it clears that plan, as on PX4);
    # their items' validation is tests/unit/mission/test_fence_geometry.py's
    wrong_type = st.sampled_from([3, 7, 200, 254])
    count = st.one_of(
        # an upload the attacker never completes: its items come with gaps
        st.tuples(st.just("count"), st.integers(100, 500), mission),
        # above the FCU's limit of 500: refused NO_SPACE
        st.tuples(
            st.just("count"),
            st.one_of(st.sampled_from([65535, 65534, 501]), st.integers(501, 65535)),
            mission,
        ),
        st.tuples(st.just("count"), st.integers(0, 65535), wrong_type),
    )
    wrong_type_zero = st.tuples(st.just("count"), st.just(0), st.sampled_from([3, 7, 254]))
    item = st.tuples(
        st.just("item"),
        st.integers(0, 65535),  # seq: a gap, or 0 of an upload of >= 100 items
        st.tuples(*[HOSTILE_FLOAT] * 4, st.integers(-(2**31), 2**31 - 1), HOSTILE_FLOAT),
        st.integers(0, 255),  # frame
        st.integers(0, 65535),  # command
        st.sampled_from([0, 0, 0, 1, 2, 255]),  # mission type
    )
    request = st.tuples(st.just("request"), st.integers(0, 65535), st.sampled_from([0, 1, 2, 255]))
    return st.one_of(count, wrong_type_zero, item, request)


def test_extreme_mission_messages(flight: Flight) -> None:
    """Given MISSION_COUNT of 100..65535 items or of a wrong type, MISSION_ITEM_INT with seq
    gaps, NaN and out-of-range fields, MISSION_REQUEST_INT out of range, then the vehicle
    answers each upload attempt with a MISSION_ACK refusal or a request for the item it
    expects, never replaces its mission, and flies on."""
    f, a, ports = flight, flight.attacker, flight.sitl.ports
    for kind in ("MISSION_ACK", "MISSION_REQUEST_INT", "MISSION_ITEM_INT"):
        a.take(kind)
    sent: Counter[str] = Counter()

    def send(example: object) -> None:
        kind = example[0]  # type: ignore[index]
        if kind == "count":
            _, count, mtype = example  # type: ignore[misc]
            msg = mavlink2.MAVLink_mission_count_message(1, 1, count, mtype)
        elif kind == "item":
            _, seq, (p1, p2, p3, p4, x, z), frame, command, mtype = example  # type: ignore[misc]
            msg = mavlink2.MAVLink_mission_item_int_message(
                1, 1, seq, frame, command, 0, 1, p1, p2, p3, p4, x, -x - 1, z, mtype
            )
        else:
            _, seq, mtype = example  # type: ignore[misc]
            msg = mavlink2.MAVLink_mission_request_int_message(1, 1, seq, mtype)
        a.send(ports.gcs_bind, a.frame(msg))
        sent[kind] += 1

    assert f.in_flight, "not flying before the attack"
    reached_before = list(f.watch.reached)
    run_examples(_mission_strategy(), send, 500)
    # end our upload session: an error ACK from the client cancels it (§2.6)
    a.send(ports.gcs_bind, a.frame(mavlink2.MAVLink_mission_ack_message(1, 1, 1, 0)))
    a.drain(1.0)
    acks = a.take("MISSION_ACK")
    requests = a.take("MISSION_REQUEST_INT")
    results = Counter(mavlink2.enums["MAV_MISSION_RESULT"][m.type].name for m in acks)
    f.tried["mission messages"] = sent.total()
    f.counted["mission messages"] = (
        f"{len(acks)} MISSION_ACK {dict(results)}, {len(requests)} MISSION_REQUEST_INT;"
        f" sent {dict(sent)}"
    )
    accepted = results.get("MAV_MISSION_ACCEPTED", 0)
    assert accepted == 0, f"a hostile upload was accepted: {results}"
    items = len(load_mission_file(DEFAULT_MISSION_PATH).items)
    current = f.gs.latest["MISSION_CURRENT"]
    assert current.total == items, f"the vehicle's mission has {current.total} items, not {items}"
    assert len(acks) + len(requests) >= sent["count"], (
        f"{sent['count']} MISSION_COUNT got {len(acks)} ACK + {len(requests)} requests"
    )
    assert f.watch.reached[: len(reached_before)] == reached_before


def _param_names() -> list[str]:
    server = ParameterServer([FcuParams(), VehicleParams(), FlatGains(), NavParams()])
    return [v.name for v in server.list_all()]


def test_extreme_params(flight: Flight) -> None:
    """Given PARAM_SET of known names to NaN / infinities (any type byte), of unknown names
    (16 characters without NUL, non-ASCII bytes), and PARAM_REQUEST_READ of absurd indices,
    then no value changes: every set is refused (a STATUSTEXT and the unchanged echo)."""
    f, a, ports = flight, flight.attacker, flight.sitl.ports
    names = _param_names()
    name_bytes = st.one_of(
        st.sampled_from(names).map(str.encode),
        st.binary(min_size=16, max_size=16).filter(lambda b: b"\0" not in b),
        st.text("ABCDEFGHIJKLMNOPQRSTUVWXYZ_0123456789", min_size=1, max_size=16).map(str.encode),
    )
    known = {n.encode() for n in names}
    sent: Counter[str] = Counter()
    refused_texts = len([t for t in f.gs.statustexts if "unknown parameter" in t or "refused" in t])

    def send(example: object) -> None:
        kind, name, value, ptype, index, compid = example  # type: ignore[misc]
        if kind == "set":
            if name.rstrip(b"\0") in known:
                # a known name only as a float with a value no table accepts
                value = value if not math.isfinite(value) else math.nan
                ptype = mavlink2.MAV_PARAM_TYPE_REAL32
            msg = mavlink2.MAVLink_param_set_message(1, compid, name, value, ptype)
        else:
            msg = mavlink2.MAVLink_param_request_read_message(1, compid, name, index)
        a.send(ports.gcs_bind, a.frame(msg))
        sent[kind] += 1

    strategy = st.tuples(
        st.sampled_from(["set", "set", "read"]),
        name_bytes,
        HOSTILE_FLOAT,
        st.integers(0, 255),
        st.integers(-32768, 32767),
        st.sampled_from([0, 1]),
    )
    assert f.in_flight, "not flying before the attack"
    run_examples(strategy, send, 400)
    a.drain(1.0)
    values = a.take("PARAM_VALUE")
    non_finite = [v for v in values if not math.isfinite(v.param_value) and v.param_type == 9]
    refused_now = len([t for t in f.gs.statustexts if "unknown parameter" in t or "refused" in t])
    f.tried["parameters"] = sent.total()
    f.counted["parameters"] = (
        f"{refused_now - refused_texts} refusal STATUSTEXTs, {len(values)} PARAM_VALUE echoes;"
        f" sent {dict(sent)}"
    )
    assert not non_finite, f"a parameter took a non-finite value: {non_finite[:3]}"
    assert refused_now - refused_texts >= sent["set"] * 0.9, (
        f"{refused_now - refused_texts} refusals for {sent['set']} hostile PARAM_SET"
    )


def _ftp_payload(seq: int, session: int, opcode: int, size: int, offset: int, data: bytes) -> list:
    header = struct.pack("<HBBBBBxI", seq & 0xFFFF, session, opcode, size, 0, 0, offset)
    return list((header + data).ljust(251, b"\0")[:251])


_RANDOM_NAME = st.binary(max_size=60)
# Paths the server must refuse (FileProtected): a ".." part, a NUL inside, not UTF-8, a "\\".
REFUSED_PATHS = st.one_of(
    st.sampled_from(
        [
            b"..",
            b"../etc/passwd",
            b"/gust/../../etc/passwd",
            b"a/../../b",
            b"active.json\0../x",
            b"\0x",
            b"\xff\xfe",
            b"..\\..\\x",
        ]
    ),
    st.tuples(_RANDOM_NAME, _RANDOM_NAME).map(lambda t: t[0] + b"/../" + t[1]),
    st.tuples(_RANDOM_NAME, _RANDOM_NAME).map(lambda t: t[0] + b"\0x" + t[1]),
    _RANDOM_NAME.map(lambda t: b"\xff" + t),
)
# Absolute paths outside the folder: served relative to it, where they do not exist.
ABSOLUTE_PATHS = st.sampled_from(
    [b"/etc/passwd", b"/proc/self/environ", b"/root/.ssh/id_rsa", b"/dev/zero/x"]
)


def test_hostile_ftp(flight: Flight) -> None:
    """Given FTP requests to the simulator (through the FCU's routing) with escaping, absolute,
    NUL-carrying or non-UTF-8 paths, unknown opcodes, sizes above 239 and huge offsets, then
    each is answered NAK and the simulator's counters (malformed, refused paths) report them."""
    f, a, ports = flight, flight.attacker, flight.sitl.ports
    a.take("FILE_TRANSFER_PROTOCOL")
    sent: Counter[str] = Counter()
    seq = [1000]

    def ftp(opcode: int, size: int, offset: int, data: bytes, session: int = 0) -> None:
        seq[0] += 1
        payload = _ftp_payload(seq[0], session, opcode, size, offset, data)
        msg = mavlink2.MAVLink_file_transfer_protocol_message(0, 1, SIM_COMPID, payload)
        a.send(ports.gcs_bind, a.frame(msg))

    def send(example: object) -> None:
        kind, path, absolute, opcode, offset, size = example  # type: ignore[misc]
        if kind in ("path", "absolute"):
            name = (path if kind == "path" else absolute)[:239]
            op = [3, 4, 6, 8, 9, 14][opcode % 6]  # list, open, create, remove, mkdir, crc
            ftp(op, len(name), 0, name)
        elif kind == "opcode":
            ftp(opcode, 0, offset, b"")
        elif kind == "size":
            ftp(4, size, 0, b"active.json")
        else:  # huge offsets on sessions that are not ours or do not exist
            ftp([5, 7, 15][opcode % 3], 4, offset, b"abcd", session=opcode % 256)
        sent[kind] += 1

    known_ops = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 14, 15}
    strategy = st.tuples(
        st.sampled_from(["path", "path", "absolute", "opcode", "size", "offset"]),
        REFUSED_PATHS,
        ABSOLUTE_PATHS,
        st.integers(0, 255).filter(lambda op: op not in known_ops),
        st.sampled_from([2**32 - 1, 2**31, 0xFFFF_FF00, 65536]),
        st.integers(240, 255),
    )
    assert f.in_flight, "not flying before the attack"
    run_examples(strategy, send, 300)
    # huge offsets on a session of our own: open the active profile read-only, read past it
    ftp(4, len(b"active.json"), 0, b"active.json")
    a.drain(0.5)
    replies = a.take("FILE_TRANSFER_PROTOCOL")
    opened = [m for m in replies if m.payload[3] == 128]
    session = opened[-1].payload[2] if opened else 0
    for offset in (2**32 - 1, 2**31, 10**6):
        ftp(5, 239, offset, b"", session=session)
        ftp(7, 4, offset, b"abcd", session=session)  # a write on a read-only session
        sent["offset"] += 2
    ftp(1, 0, 0, b"", session=session)  # terminate our session
    a.drain(1.0)
    replies += a.take("FILE_TRANSFER_PROTOCOL")
    naks = [m for m in replies if m.payload[3] == 129]
    acks = [m for m in replies if m.payload[3] == 128]
    nak_codes = Counter(m.payload[12] for m in naks)
    total = sent.total()
    f.tried["FTP"] = total
    summary = f.sim_summary(
        r"sim FTP: (?P<naks>\d+) NAK (?P<malformed>\d+) malformed (?P<paths>\d+) paths",
        {"malformed": sent["size"], "paths": sent["path"]},
        "FTP",
    )
    f.counted["FTP"] = (
        f"{len(naks)} NAK (codes {dict(nak_codes)}), {len(acks)} ACK; sim reports {summary};"
        f" sent {dict(sent)}"
    )
    assert len(naks) >= 0.99 * total, f"{len(naks)} NAK for {total} hostile FTP requests"
    # every ACK is our own open (or its terminate), never a hostile request
    assert len(acks) <= 2, f"hostile FTP requests acknowledged: {[m.payload[:12] for m in acks]}"


def test_hil_port_foreign_frames(flight: Flight) -> None:
    """Given valid frames from a foreign address on the HIL port (actuator commands, an
    autopilot heartbeat, a SIM_* PARAM_SET, FTP), then the simulator, locked to its FCU,
    counts them as foreign (its STATUSTEXT summary) and ignores them."""
    f, a, ports = flight, flight.attacker, flight.sitl.ports

    def send(example: object) -> None:
        kind, values, t = example  # type: ignore[misc]
        if kind == "actuators":
            msg = mavlink2.MAVLink_hil_actuator_controls_message(
                t, [*values, *([0.0] * 12)][:16], 1, 0
            )
        elif kind == "heartbeat":
            msg = mavlink2.MAVLink_heartbeat_message(2, 12, 128, 0, 4, 3)
        elif kind == "param":
            msg = mavlink2.MAVLink_param_set_message(1, SIM_COMPID, b"SIM_WIND_SPD", 30.0, 9)
        else:
            msg = mavlink2.MAVLink_file_transfer_protocol_message(
                0, 1, SIM_COMPID, _ftp_payload(1, 0, 8, 11, 0, b"active.json")
            )
        a.send(ports.sim, a.frame(msg))

    strategy = st.tuples(
        st.sampled_from(["actuators", "heartbeat", "param", "ftp"]),
        st.lists(HOSTILE_FLOAT, min_size=4, max_size=16),
        st.integers(0, 2**64 - 1),
    )
    assert f.in_flight, "not flying before the attack"
    n = run_examples(strategy, send, 300)
    total_to_sim = a.sent[ports.sim]
    drops = udp_drops(ports.sim)
    # every datagram of every category that reached the simulator's socket is counted there as
    # foreign (its summary STATUSTEXT comes at most every 5 s: wait for one that covers them)
    summary = f.sim_summary(
        r"sim rejected: (?P<foreign>\d+) foreign, (?P<bad>\d+) bad",
        {"foreign": total_to_sim - drops},
        "HIL port",
    )
    f.tried["HIL port (valid frames)"] = n
    f.counted["HIL port (all categories)"] = (
        f"{total_to_sim} datagrams sent to the HIL port: the sim counted {summary['foreign']}"
        f" foreign, {drops} dropped on a full buffer; {summary['bad']} bad frames from the FCU"
    )
    assert summary["foreign"] + drops >= total_to_sim, f.counted["HIL port (all categories)"]
    assert summary["bad"] == 0, f"the FCU's own HIL frames were refused: {summary}"


def test_command_flood(flight: Flight) -> None:
    """Given 2000 valid, harmless COMMAND_LONG (REQUEST_MESSAGE of the heartbeat or the
    autopilot version, SET_MESSAGE_INTERVAL to a stream's default) within a few seconds, then
    each is acknowledged, and the lockstep does not stall."""
    f, a, ports = flight, flight.attacker, flight.sitl.ports
    a.take("COMMAND_ACK")
    stalls_before = f.sys_status[-1][3] if f.sys_status else 0
    commands = [
        (mavlink2.MAV_CMD_REQUEST_MESSAGE, (0.0, 0, 0, 0, 0, 0, 0)),
        (mavlink2.MAV_CMD_REQUEST_MESSAGE, (148.0, 0, 0, 0, 0, 0, 0)),
        (mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, (30.0, 0, 0, 0, 0, 0, 0)),
        (mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, (245.0, 0, 0, 0, 0, 0, 0)),
    ]
    n = 2000
    assert f.in_flight, "not flying before the flood"
    start = time.monotonic()
    for i in range(n):
        command, params = commands[i % len(commands)]
        msg = mavlink2.MAVLink_command_long_message(1, 1, command, 0, *params)
        a.send(ports.gcs_bind if i % 2 == 0 else ports.api_bind, a.frame(msg))
        if time.monotonic() - start > 2 * CATEGORY_BUDGET_S:
            n = i + 1
            break
    elapsed = time.monotonic() - start
    a.drain(1.5)
    acks = a.take("COMMAND_ACK")
    accepted = sum(1 for m in acks if m.result == mavlink2.MAV_RESULT_ACCEPTED)
    drops = f.ground_drops()
    stalls = f.sys_status[-1][3] - stalls_before
    f.tried["command flood"] = n
    f.counted["command flood"] = (
        f"{len(acks)} COMMAND_ACK ({accepted} accepted) for {n} commands in {elapsed:.1f} s,"
        f" {stalls} lockstep stalls, {drops} kernel drops on the ground ports (all categories)"
    )
    assert n == 2000, f"only {n} commands sent in {elapsed:.1f} s"
    assert accepted >= n - drops, f.counted["command flood"]


def test_mission_completes_and_everything_is_counted(flight: Flight) -> None:
    """Then: the mission completes (every item reached, landed, disarmed) within a bound;
    both processes lived through it and stop with exit 0 on SIGTERM; no traceback anywhere;
    SYS_STATUS reports the comm errors; the log opens, is complete, and its truth shows a
    tracking error within the calm-air bound."""
    f = flight
    assert f.tried, "run the whole module: the attack categories come first"
    deadline = time.monotonic() + FLIGHT_TIMEOUT_S
    while not f.watch.landed and time.monotonic() < deadline:
        time.sleep(0.2)
    w = f.watch
    assert w.landed, (
        f"not landed within {FLIGHT_TIMEOUT_S:g} s: {len(w.reached)}/{w.total} items reached,"
        f" mode {w.mode}; recent STATUSTEXT {f.gs.statustexts[-6:]}"
    )
    assert sorted(w.reached) == list(range(w.total)), f"items reached {w.reached} of {w.total}"
    errors = f.errors_comm(f.expected_bad - f.ground_drops(), "after the attack")
    assert errors == f.errors_after_garbage, (
        f"errors_comm grew from {f.errors_after_garbage} to {errors} while only valid frames"
        " were sent: valid frames must not count as comm errors"
    )
    drop_rate = f.sys_status[-1][2]
    children = _live_children(f.sitl)
    assert len(children) == 2, f"mars-sitl run has {len(children)} live children: {children}"
    f.stop.set()
    assert f.thread is not None
    f.thread.join(5.0)
    code = f.sitl.stop()
    assert code == 0, f"mars-sitl run exited {code}; stderr {f.sitl.errors[-8:]}"
    output = f.sitl.lines + f.sitl.errors
    tracebacks = [line for line in output if "Traceback" in line]
    assert not tracebacks, f"tracebacks in the SITL output: {f.sitl.errors[-30:]}"
    internal = [t for t in f.gs.statustexts if "internal error" in t or "sim error on" in t]
    assert not internal, f"handler errors reported: {internal[:5]}"
    log = open_log(f.sitl.log_path)
    assert log.duration_s > 50.0, f"the log covers only {log.duration_s:.1f} s"
    figures = flight_figures(log)
    t = figures.tracking
    report = "; ".join(f"{k}: tried {f.tried.get(k, '-')}, {v}" for k, v in f.counted.items())
    print(
        f"\nhostile input: {report}\nSYS_STATUS errors_comm {errors}, drop_rate_comm"
        f" {drop_rate / 100:.2f} %; tracking max {t.max_error_m:.4f} m, rmse {t.rmse_m:.4f} m,"
        f" {figures.skipped_steps} skipped steps"
    )
    assert not t.diverged and t.max_error_m < MAX_TRACKING_ERROR_M, (
        f"tracking max error {t.max_error_m:.4f} m (limit {MAX_TRACKING_ERROR_M} m),"
        f" rmse {t.rmse_m:.4f} m; {report}"
    )
    assert figures.skipped_steps == 0, f"{figures.skipped_steps} control steps missing in the log"
