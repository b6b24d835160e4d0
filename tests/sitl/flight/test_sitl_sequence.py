"""Sequence numbers on a real ``mars-sitl run``: what a ground station counts as lost.

pymavlink (as QGroundControl and MAVProxy) counts every gap in a sender's (system, component)
sequence numbers as lost frames. On loopback nothing is lost, so each link must read 0 %: the
FCU's own frames (telemetry, answers, STATUSTEXT), the simulator's frames the FCU forwards, and a
ground station's frames forwarded to the other ground link, each numbered contiguously on each
link, unsigned and signed; on the HIL link the simulator's frames and the FCU's answers too.

Why zero is the right threshold, not a small share: loopback UDP drops a datagram only when the
receiving socket's buffer overflows. The default buffer (~200 kB, of which the kernel charges
each datagram its overhead) holds some hundreds of datagrams, about a second of the ~330
frames/s each link carries; the listeners read continuously from the first frame (the API one on
a thread of its own), so a real loss would need a listener descheduled for about a second.
A single non-contiguous pair is a numbering bug.
"""

from __future__ import annotations

import itertools
import re
import threading
import time
from collections.abc import Iterable
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import GroundStation, SitlPorts, running_sitl
from test_gcs_cli import gcs as mars_gcs

from logs.reader import open_log, raw_frame_payload
from sim_bridge.wire.signing import write_key_file

LISTEN_S = 3.0  # ~1,000 frames per link, and 3 of the simulator's 1 Hz heartbeats
REQUEST_PERIOD_S = 0.1  # the ground station's PARAM_REQUEST_READs: never forwarded to the API
KEY = bytes(range(1, 33))
Source = tuple[int, int]


def gaps(seqs_by_source: dict[Source, list[int]]) -> dict[Source, list[tuple[int, int]]]:
    """Each source's non-contiguous (previous, next) sequence pairs; empty when none."""
    found: dict[Source, list[tuple[int, int]]] = {}
    for source, seqs in seqs_by_source.items():
        pairs = [(a, b) for a, b in itertools.pairwise(seqs) if (b - a) % 256 != 1]
        if pairs:
            found[source] = pairs[:5]
    return found


def note(seen: dict[Source, list[int]], msg: mavlink2.MAVLink_message) -> None:
    seen.setdefault((msg.get_srcSystem(), msg.get_srcComponent()), []).append(msg.get_seq())


class Listener(threading.Thread):
    """A ground station that only listens (pymavlink, as MAVProxy), on a thread of its own so
    that it reads from the first frame on, whatever the test waits for meanwhile; it checks
    signatures with ``key`` (frames unsigned or signed otherwise come as BAD_DATA)."""

    def __init__(self, port: int, key: bytes | None) -> None:
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="common")
        if key is not None:
            self.conn.setup_signing(key, sign_outgoing=False)
        self.seen: dict[Source, list[int]] = {}
        self.bad = 0
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.05)
            if msg is None:
                continue
            if msg.get_type() == "BAD_DATA":
                self.bad += 1
            else:
                note(self.seen, msg)

    def stop(self) -> None:
        self.done.set()
        self.join(5.0)
        self.conn.close()


def hil_seqs(path: Path, topic: str) -> dict[Source, list[int]]:
    """Sequence numbers per source of the frames the log recorded on one HIL direction."""
    seen: dict[Source, list[int]] = {}
    parser = mavlink2.MAVLink(None)
    for message in open_log(path).iter_messages([topic]):
        for msg in parser.parse_buffer(raw_frame_payload(message.data)) or ():
            note(seen, msg)
    return seen


def signing_args(tmp_path: Path, signed: bool) -> tuple[bytes | None, list[str]]:
    """The key and the ``mars-sitl run`` arguments of a signed run; none for an unsigned one."""
    if not signed:
        return None, []
    key_file = tmp_path / "vehicle.key"
    write_key_file(key_file, KEY)
    return KEY, [f"--signing-key={key_file}"]


@pytest.mark.parametrize("signed", [False, True], ids=["unsigned", "signed"])
def test_every_link_numbers_each_component_contiguously(tmp_path: Path, signed: bool) -> None:
    key, extra = signing_args(tmp_path, signed)
    ports = SitlPorts.free()
    api = Listener(ports.api_remote, key)
    api.start()
    on_gcs: dict[Source, list[int]] = {}
    # real time: 400 lockstep steps/s are plenty, and the wall-clock telemetry is the same
    with running_sitl(speed="1", ports=ports, log_dir=tmp_path, extra=extra) as sitl:
        gcs = GroundStation(sitl)  # heartbeats at 1 Hz (forwarded to the API link)
        gcs.listeners.append(lambda m: note(on_gcs, m))
        if key is not None:
            gcs.use_signing_key(key)
        gcs.wait_heartbeat(timeout_s=15.0)
        gcs.wait_component(25, timeout_s=15.0)
        requests = 0
        next_request_s = start_s = time.monotonic()
        while time.monotonic() - start_s < LISTEN_S:
            if time.monotonic() >= next_request_s:
                # to the FCU only: answered on the GCS link, a frame the API link never sees
                gcs.mav.param_request_read_send(sitl.sysid, 1, b"MC_ROLL_P", -1)
                requests += 1
                next_request_s += REQUEST_PERIOD_S
            gcs.receive(0.005)
        gcs_loss, gcs_count = gcs.conn.packet_loss(), gcs.conn.mav_count
        gcs_bad = gcs.signing.counters.rejected
        gcs.close()
    api.stop()
    on_api, api_loss = api.seen, api.conn.packet_loss()
    vehicle, sim, station = (sitl.sysid, 1), (sitl.sysid, 25), (255, 190)
    assert gcs_loss == 0.0 and not gaps(on_gcs), (gcs_loss, gcs_count, gaps(on_gcs))
    assert api_loss == 0.0 and not gaps(on_api), (api_loss, gaps(on_api))
    assert (gcs_bad, api.bad) == (0, 0), "frames refused by the signature check"
    # what was heard: the FCU's telemetry, the simulator's heartbeats (1 Hz) on both links, and
    # on the API link the ground station's heartbeats, whose numbering skips its requests
    assert len(on_gcs[vehicle]) > 300 and len(on_api[vehicle]) > 300, (on_gcs, on_api)
    assert len(on_gcs[sim]) >= 2 and len(on_api[sim]) >= 2, (on_gcs.keys(), on_api.keys())
    assert requests >= 10 and len(on_api.get(station, ())) >= 2, (requests, on_api.keys())
    # the HIL link, as the FCU's log recorded it: 400 steps/s, the simulator sending three or
    # four frames a step and the FCU one, so the > 3 s listened give > 1,200 frames each way;
    # 1,000 is several wraps at 255
    from_sim = hil_seqs(sitl.log_path, "/mavlink/raw/sim_to_fcu")
    to_sim = hil_seqs(sitl.log_path, "/mavlink/raw/fcu_to_sim")
    assert set(from_sim) == {sim} and len(from_sim[sim]) > 1000, {
        s: len(v) for s, v in from_sim.items()
    }
    assert vehicle in to_sim and len(to_sim[vehicle]) > 1000, {s: len(v) for s, v in to_sim.items()}
    assert not gaps(from_sim) and not gaps(to_sim), (gaps(from_sim), gaps(to_sim))


def loss_figures(lines: Iterable[str]) -> list[float]:
    return [
        float(m.group(1)) for line in lines if (m := re.search(r"([\d.]+) % frames lost", line))
    ]


def test_monitor_reports_no_loss_on_an_idle_run() -> None:
    with running_sitl(speed="1") as sitl:
        done = mars_gcs(sitl, "monitor", "--duration=2")
    assert done.returncode == 0, (done.stdout, done.stderr)
    figures = loss_figures(done.stdout.splitlines())
    assert len(figures) >= 3 and set(figures) == {0.0}, done.stdout[-600:]
