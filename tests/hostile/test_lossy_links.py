"""The ground-station protocols complete through their retries on a lossy GCS link.

One real SITL at speed 1 (the vehicle stays on the ground), shared by the module, whose GCS
link runs through :class:`lossy_link.LossyLink`: 30 % of the datagrams are dropped in each
direction and the rest delayed 5-20 ms (uniform jitter, so some are reordered). Each test
reseeds the proxy with its own fixed seed and counts its own figures. Mission upload and
download (the bundled survey and a 40-item mission), a parameter set and read-back and a
gust-profile upload must each complete; every assertion and the printed line carry the
datagrams dropped each way and the re-sends each side made (counted by the proxy: messages
of the request's kind seen beyond the minimum the exchange needs). The seeds fix each
direction's drop sequence by datagram count; which datagrams those are depends on how the
FCU's telemetry interleaves, so runs differ in detail and every message carries its figures.

A first test, without SITL, checks the injector itself drops ~30 % with binomial bounds, so
the other tests cannot pass vacuously on a link that loses nothing.
"""

from __future__ import annotations

import math
import random
import select
import socket
import struct
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import NoReturn

import pytest
from lossy_link import DirectionCounters, Impairment, LossyLink
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import Sitl, SitlPorts, free_udp_ports, mission_item, running_sitl

from fcu.mission.items import MissionItem
from fcu.mission.protocol import (
    ITEM_TIMEOUT_S,
    MAX_RETRIES,
    PROTOCOL_TIMEOUT_S,
    MissionServer,
    Partner,
    SendAck,
    SendRequestInt,
)
from gcs.fly import DEFAULT_MISSION_PATH
from gcs.ftp_client import MAX_RETRIES as FTP_RETRIES
from gcs.ftp_client import REPLY_TIMEOUT_S as FTP_TIMEOUT_S
from gcs.ftp_client import FtpClient, UploadResult, upload_gust_profile
from gcs.link import SIM_COMPONENT_ID, GcsError, GcsLink
from gcs.mission_client import DEFAULT_TIMEOUT_S as MISSION_TIMEOUT_S
from gcs.mission_client import MAX_RETRIES as MISSION_RETRIES
from gcs.mission_client import download_mission, upload_mission
from gcs.mission_files import load_mission_file
from gcs.param_client import PARAM_RETRIES, PARAM_TIMEOUT_S, get_param, set_param
from gcs.params_file import as_float32
from sim_bridge.environment.gust_profile import bundled_profile_path

SURVEY_PLAN = DEFAULT_MISSION_PATH
GUST_PROFILE = bundled_profile_path("S1_light")
LOSS = 0.30
LOSSY = Impairment(loss=LOSS, delay_s=0.005, jitter_s=0.015)
PROXY_LIFETIME_S = 300.0  # the module takes well under a minute; this only bounds a hang
MANY_ITEMS = 40  # 100 took ~55 s at 30 % loss (one 250 ms timeout per loss), over budget
PROTOCOL_PREFIXES = ("MISSION_", "PARAM_", "FILE_TRANSFER", "STATUSTEXT")
# A binomial count of drops among n datagrams has sd sqrt(n p (1 - p)); 5 sd either side is
# left by chance with probability 5.7e-7 (normal tail, which the binomial matches at these n).
SIGMAS = 5.0


def binomial_bounds(n: int, p: float = LOSS, sigmas: float = SIGMAS) -> tuple[float, float]:
    sd = math.sqrt(n * p * (1 - p))
    return n * p - sigmas * sd, n * p + sigmas * sd


def assert_loss_bit(c: DirectionCounters, direction: str, figures: str) -> None:
    """The link really lost ~30 % of this test's datagrams in ``direction``."""
    low, high = binomial_bounds(c.seen)
    assert c.dropped > 0 and low <= c.dropped <= high, (
        f"{direction}: {c.dropped} of {c.seen} datagrams dropped, outside the 5-sigma binomial"
        f" bounds [{low:.0f}, {high:.0f}] of {LOSS:.0%} loss; {figures}"
    )


# ---- the injector itself, without SITL --------------------------------------------------------


PACE_S = 0.0005


def _pump(
    proxy: LossyLink,
    fcu: socket.socket,
    gcs: socket.socket,
    count: int,
) -> tuple[list[int], list[int], list[float]]:
    """Send ``count`` numbered datagrams each way; (indices received up, down, latencies s)."""
    got: dict[socket.socket, list[int]] = {fcu: [], gcs: []}
    latencies: list[float] = []

    def drain(timeout_s: float) -> None:
        ready, _, _ = select.select([fcu, gcs], [], [], timeout_s)
        for sock in ready:
            while True:
                try:
                    data = sock.recv(64)
                except BlockingIOError:
                    break
                index, sent_s = struct.unpack("<Id", data)
                got[sock].append(index)
                latencies.append(time.monotonic() - sent_s)

    to_proxy_fcu_side = ("127.0.0.1", proxy.fcu_port)
    # where a udpin GcsLink answers: the address the proxy's downlink comes from
    to_proxy_gcs_side = proxy.gcs_sock.getsockname()
    start_s = time.monotonic()
    for index in range(count):
        fcu.sendto(struct.pack("<Id", index, time.monotonic()), to_proxy_fcu_side)
        gcs.sendto(struct.pack("<Id", index, time.monotonic()), to_proxy_gcs_side)
        # paced at 2 datagrams per ms each way: ~40 in flight at 20 ms, far below what the
        # loopback buffers hold, so the proxy and not the kernel decides what is lost
        while (ahead_s := start_s + (index + 1) * PACE_S - time.monotonic()) > 0:
            drain(ahead_s)
    # the last delayed datagrams: until 0.2 s pass with nothing new (20 ms is the most delay)
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        before = len(latencies)
        drain(0.2)
        if len(latencies) == before:
            break
    return got[fcu], got[gcs], latencies


def test_the_injector_drops_thirty_percent_each_way_reproducibly() -> None:
    """Given 2000 datagrams each way through the proxy at 30 % loss and 5-20 ms delay, then
    each direction drops within 5 sd of 600, delivers the rest after at least 5 ms, and the
    same seed drops the same datagrams again."""
    count = 2000
    runs = []
    for _ in range(2):
        fcu_port, gcs_port = free_udp_ports(2)
        with (
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as fcu,
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs,
        ):
            for sock, port in ((fcu, fcu_port), (gcs, gcs_port)):
                # room for ~800 datagrams, in case this loaded machine stalls the reader
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
                sock.bind(("127.0.0.1", port))
                sock.setblocking(False)
            with LossyLink(
                fcu_port=0,
                fcu_bind_port=fcu_port,
                gcs_port=gcs_port,
                rng=random.Random(20261214),
                up=LOSSY,
                down=LOSSY,
                lifetime_s=30.0,
            ) as proxy:
                up_got, down_got, latencies = _pump(proxy, fcu, gcs, count)
                up, down = proxy.snapshot()
        runs.append((up_got, down_got))
        figures = f"FCU->GCS {down.summary()}; GCS->FCU {up.summary()}"
        print(f"injector: {figures}; latency min {min(latencies) * 1e3:.1f} ms")
        low, high = binomial_bounds(count)
        assert down.seen == count, f"the proxy saw {down.seen} of {count} downlink datagrams"
        assert up.seen == count, f"the proxy saw {up.seen} of {count} uplink datagrams"
        for name, c, received in (("down", down, down_got), ("up", up, up_got)):
            assert low <= c.dropped <= high, (
                f"{name}: {c.dropped} of {c.seen} dropped, outside [{low:.0f}, {high:.0f}]"
            )
            # what was not dropped arrived: the proxy, not the kernel, decides the loss
            assert len(received) == c.seen - c.dropped == c.forwarded, (
                f"{name}: {len(received)} received, {c.seen - c.dropped} not dropped,"
                f" {c.forwarded} forwarded"
            )
            assert c.delayed == c.forwarded, f"{name}: {c.delayed} of {c.forwarded} delayed"
        assert min(latencies) >= LOSSY.delay_s, f"latency {min(latencies) * 1e3:.2f} ms < 5 ms"
    assert set(runs[0][0]) == set(runs[1][0]), "the same seed dropped other uplink datagrams"
    assert set(runs[0][1]) == set(runs[1][1]), "the same seed dropped other downlink datagrams"


# ---- the server and client figures the lossy link needs, without SITL --------------------------


def test_the_fcu_re_requests_a_lost_item_for_px4s_5_s_before_cancelling() -> None:
    """Given an upload whose item 1 stops arriving, then the FCU re-requests it every 250 ms for
    PX4's 5 s protocol timeout (20 times; the spec's 5 retries gave up after 1.5 s, 0.51^6 =
    1.8 % of items at 30 % loss each way), and an item arriving after 19 re-requests is taken."""
    assert (ITEM_TIMEOUT_S, MAX_RETRIES, PROTOCOL_TIMEOUT_S) == (0.25, 20, 5.0)
    items = many_waypoints(3)
    server = MissionServer()
    partner = Partner(255, 190)
    assert server.on_count(0.0, partner, 3) == (SendRequestInt(partner, 0),)
    server.on_item_int(0.0, partner, items[0])
    now_s = 0.0
    for _ in range(19):
        now_s += ITEM_TIMEOUT_S
        assert server.tick(now_s) == (SendRequestInt(partner, 1),), f"at {now_s} s"
    assert server.on_item_int(now_s, partner, items[1]) == (SendRequestInt(partner, 2),)
    for _ in range(MAX_RETRIES):  # the count starts again for item 2
        now_s += ITEM_TIMEOUT_S
        assert server.tick(now_s) == (SendRequestInt(partner, 2),), f"at {now_s} s"
    now_s += ITEM_TIMEOUT_S
    cancel = server.tick(now_s)
    assert cancel[0] == SendAck(partner, mavlink2.MAV_MISSION_OPERATION_CANCELLED), cancel
    assert server.counters.uploads_cancelled == 1 and server.mission == ()


def test_a_profile_whose_close_was_acked_counts_as_applied_without_its_statustext() -> None:
    """The simulator ACKs the close of a .json only after applying it; its STATUSTEXT may be
    lost on the link, which must not make a completed upload look unapplied."""
    result = UploadResult("/gust/S1_light.json", 549, 3, 4, 3.0, status_text=None)
    assert result.applied
    assert not UploadResult("/gust/notes.txt", 10, 1, 0, 0.1, status_text=None).applied


def test_client_retries_outlast_30_percent_loss_each_way() -> None:
    """Each client step fails only if all its sends fail; at 30 % loss each way a round trip
    survives with 0.49, so 1 + retries sends must fail together with < 1e-5, within 9 s."""
    for name, retries, timeout_s in (
        ("mission", MISSION_RETRIES, MISSION_TIMEOUT_S),
        ("param", PARAM_RETRIES, PARAM_TIMEOUT_S),
        ("ftp", FTP_RETRIES, FTP_TIMEOUT_S),
    ):
        fails = (1 - (1 - LOSS) ** 2) ** (retries + 1)
        assert fails < 1e-5, f"{name}: {retries} retries fail {fails:.1e} of steps"
        assert (retries + 1) * timeout_s <= 9.0, f"{name}: gives up after >9 s"


# ---- against a real SITL -----------------------------------------------------------------------


@dataclass
class Rig:
    sitl: Sitl
    proxy: LossyLink
    link: GcsLink


@pytest.fixture(scope="module")
def rig() -> Iterator[Rig]:
    sim, gcs_bind, api_bind, gcs_remote, api_remote, ground = free_udp_ports(6)
    ports = SitlPorts(sim, gcs_bind, api_bind, gcs_remote, api_remote)
    with (
        LossyLink(
            fcu_port=gcs_remote,
            fcu_bind_port=gcs_bind,
            gcs_port=ground,
            rng=random.Random(1),
            up=LOSSY,
            down=LOSSY,
            lifetime_s=PROXY_LIFETIME_S,
        ) as proxy,
        running_sitl(speed="1", ports=ports) as sitl,
        GcsLink(f"udpin:127.0.0.1:{ground}", target_system=sitl.sysid) as link,
    ):
        link.wait_vehicle(timeout_s=15.0)
        yield Rig(sitl, proxy, link)
        assert not proxy.expired, f"the proxy outlived its {PROXY_LIFETIME_S:g} s lifetime"


class Measure:
    """The proxy's counts over one step of a test: ``up``/``down`` after :meth:`stop`."""

    def __init__(self, proxy: LossyLink) -> None:
        self.proxy = proxy
        self.up0, self.down0 = proxy.snapshot()
        self.start_s = time.monotonic()

    def stop(self) -> Measure:
        up, down = self.proxy.snapshot()
        self.up, self.down = up.minus(self.up0), down.minus(self.down0)
        self.duration_s = time.monotonic() - self.start_s
        return self

    def link_figures(self) -> str:
        return f"FCU->GCS {self.down.summary()}; GCS->FCU {self.up.summary()}"

    def protocol_figures(self) -> str:
        """Every kind the GCS sent and the FCU's protocol replies: sent/lost."""

        def shown(c: DirectionCounters, names: Iterable[str]) -> str:
            return ", ".join(f"{n} {c.seen_msgs[n]}/{c.lost(n)}" for n in sorted(names))

        replies = [n for n in self.down.seen_msgs if n.startswith(PROTOCOL_PREFIXES)]
        return (
            f"sent/lost by the GCS: {shown(self.up, self.up.seen_msgs)};"
            f" by the vehicle: {shown(self.down, replies)}"
        )

    def resends(self, direction: str, name: str, minimum: int) -> str:
        c = self.up if direction == "up" else self.down
        seen = c.seen_msgs[name]
        return f"{name} {seen} sent ({seen - minimum} re-sent, {c.lost(name)} lost)"


def reseed(rig: Rig, seed: int) -> None:
    rig.proxy.reseed(random.Random(seed))


def fail(what: str, exc: Exception, measure: Measure) -> NoReturn:
    measure.stop()
    pytest.fail(
        f"{what} did not complete: {exc}; after {measure.duration_s:.1f} s,"
        f" {measure.link_figures()}; {measure.protocol_figures()}",
        pytrace=False,
    )


def stored(item: MissionItem) -> tuple[object, ...]:
    """The fields the vehicle keeps, as MISSION_ITEM_INT carries them (float32 params and z;
    NaN as a string so it compares equal); ``current`` is the vehicle's, not the file's."""

    def f32(value: float) -> object:
        wire = struct.unpack("<f", struct.pack("<f", value))[0]
        return "nan" if math.isnan(wire) else wire

    return (item.seq, item.frame, item.command, item.autocontinue,
            *(f32(p) for p in item.params()), item.x, item.y, f32(item.z),
            item.mission_type)  # fmt: skip


def many_waypoints(count: int) -> tuple[MissionItem, ...]:
    """Take off, ``count - 2`` waypoints on a 2 m grid spiral, land."""
    fields = [mission_item(0, mavlink2.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 3.0)]
    for seq in range(1, count - 1):
        east, north = 2.0 * (seq % 10), 2.0 * (seq // 10)
        fields.append(mission_item(seq, mavlink2.MAV_CMD_NAV_WAYPOINT, east, north, 3.0 + seq % 3))
    fields.append(mission_item(count - 1, mavlink2.MAV_CMD_NAV_LAND, 0.0, 0.0, 0.0))
    return tuple(MissionItem.from_fields(**f) for f in fields)


def round_trip(rig: Rig, items: tuple[MissionItem, ...], label: str) -> None:
    n = len(items)
    up = Measure(rig.proxy)
    try:
        upload_mission(rig.link, items)
    except GcsError as exc:
        fail(f"the upload of {label} ({n} items)", exc, up)
    up.stop()
    down = Measure(rig.proxy)
    try:
        downloaded = download_mission(rig.link)
    except GcsError as exc:
        fail(f"the download of {label} ({n} items)", exc, down)
    down.stop()
    figures = (
        f"{label}, {n} items. Upload in {up.duration_s:.1f} s: {up.link_figures()};"
        f" GCS {up.resends('up', 'MISSION_COUNT', 1)}, {up.resends('up', 'MISSION_ITEM_INT', n)};"
        f" FCU {up.resends('down', 'MISSION_REQUEST_INT', n)}."
        f" Download in {down.duration_s:.1f} s: {down.link_figures()};"
        f" GCS {down.resends('up', 'MISSION_REQUEST_LIST', 1)},"
        f" {down.resends('up', 'MISSION_REQUEST_INT', n)};"
        f" FCU {down.resends('down', 'MISSION_ITEM_INT', n)}"
    )
    print(figures)
    assert [stored(i) for i in downloaded] == [stored(i) for i in items], (
        f"the downloaded mission differs from the uploaded one; {figures}"
    )
    for m in (up, down):
        assert_loss_bit(m.up, "GCS->FCU", figures)
        assert_loss_bit(m.down, "FCU->GCS", figures)


@pytest.mark.timeout(120)
def test_survey_mission_upload_and_download_complete_at_30_percent_loss(rig: Rig) -> None:
    reseed(rig, 101)
    items = load_mission_file(SURVEY_PLAN).items
    round_trip(rig, tuple(items), SURVEY_PLAN.name)


@pytest.mark.timeout(180)
def test_a_40_item_mission_round_trips_at_30_percent_loss(rig: Rig) -> None:
    reseed(rig, 102)
    round_trip(rig, many_waypoints(MANY_ITEMS), f"{MANY_ITEMS} waypoints")


@pytest.mark.timeout(120)
def test_a_parameter_set_and_read_back_complete_at_30_percent_loss(rig: Rig) -> None:
    reseed(rig, 103)
    name, wanted = "FS_GCS_TIMEOUT", 7.3
    m = Measure(rig.proxy)
    try:
        before = get_param(rig.link, name)
        echo = set_param(rig.link, name, wanted)  # reads the type first: 2 reads, 1 set
        back = get_param(rig.link, name)
        set_param(rig.link, name, before.value, param_type=before.param_type)
    except GcsError as exc:
        fail(f"setting and reading {name}", exc, m)
    m.stop()
    figures = (
        f"{name} {before.value} -> {wanted} -> {before.value} in {m.duration_s:.1f} s:"
        f" {m.link_figures()}; GCS {m.resends('up', 'PARAM_REQUEST_READ', 3)},"
        f" {m.resends('up', 'PARAM_SET', 2)}; FCU {m.resends('down', 'PARAM_VALUE', 5)}"
    )
    print(figures)
    assert echo.value == back.value == as_float32(wanted), (
        f"echo {echo.value}, read back {back.value}, wanted {as_float32(wanted)}; {figures}"
    )
    assert_loss_bit(m.up, "GCS->FCU", figures)
    assert_loss_bit(m.down, "FCU->GCS", figures)


@pytest.mark.timeout(120)
def test_a_gust_profile_upload_completes_at_30_percent_loss(rig: Rig) -> None:
    reseed(rig, 104)
    # the FCU routes to the simulator only once it heard it; its 1 Hz heartbeat is lossy too
    rig.link.wait_component(SIM_COMPONENT_ID, timeout_s=25.0)
    data = GUST_PROFILE.read_bytes()
    m = Measure(rig.proxy)
    try:
        result = upload_gust_profile(rig.link, GUST_PROFILE)
        reader = FtpClient(rig.link)
        stored_bytes = reader.read_file(result.remote_path)
    except GcsError as exc:
        fail(f"the upload of {GUST_PROFILE.name}", exc, m)
    m.stop()
    figures = (
        f"{GUST_PROFILE.name}, {result.size_b} B in {result.chunks} chunks, uploaded in"
        f" {result.duration_s:.1f} s with {result.retries} client retries, read back with"
        f" {reader.retries} retries, all in"
        f" {m.duration_s:.1f} s: {m.link_figures()};"
        f" FTP requests {m.up.seen_msgs['FILE_TRANSFER_PROTOCOL']} sent"
        f" ({m.up.lost('FILE_TRANSFER_PROTOCOL')} lost), replies"
        f" {m.down.seen_msgs['FILE_TRANSFER_PROTOCOL']} ({m.down.lost('FILE_TRANSFER_PROTOCOL')}"
        f" lost); confirmation {result.status_text!r}"
    )
    print(figures)
    assert result.applied, f"the simulator did not apply the profile; {figures}"
    assert stored_bytes == data, (
        f"read back {len(stored_bytes)} B, not the {len(data)} B; {figures}"
    )
    assert_loss_bit(m.up, "GCS->FCU", figures)
    assert_loss_bit(m.down, "FCU->GCS", figures)
