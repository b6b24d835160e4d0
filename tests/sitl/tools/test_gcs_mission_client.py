"""The mission protocol client (gcs/mission_client.py, mavlink-protocol.md §2.6).

Against one real SITL: mission files from disk go up and come back field by field, clearing
leaves nothing, and a mission the FCU refuses raises MissionError naming the result. Against a
fake autopilot over real UDP (pymavlink on both ends): lost messages are re-sent, and silence
ends in GcsTimeoutError within the bounded retry time.
"""

from __future__ import annotations

import json
import math
import struct
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import pytest
from fake_vehicle import FakeVehicle
from pymavlink.dialects.v20 import common as mavlink2
from sitl_harness import free_udp_ports, running_sitl

from fcu.mission.items import MissionItem
from gcs.link import GcsLink, GcsTimeoutError
from gcs.mission_client import MissionError, clear_mission, download_mission, upload_mission
from gcs.mission_files import MissionFile, MissionFileError, check_mission, load_mission_file
from sim_bridge.common.geodesy import JEZERO_HOME, LocalTangentPlane

NAN = math.nan
REL_ALT = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT  # what QGC writes in .plan and WPL files
TAKEOFF = mavlink2.MAV_CMD_NAV_TAKEOFF
WAYPOINT = mavlink2.MAV_CMD_NAV_WAYPOINT
LOITER_TIME = mavlink2.MAV_CMD_NAV_LOITER_TIME
LAND = mavlink2.MAV_CMD_NAV_LAND

# (command, east m, north m, up m, param1..4) around the default home; NaN = unset (yaw ...)
STEPS = (
    (TAKEOFF, 0.0, 0.0, 3.0, (NAN, 0.0, 0.0, NAN)),
    (WAYPOINT, 4.0, 0.0, 3.0, (0.0, 0.5, 0.0, NAN)),
    (WAYPOINT, 4.0, 4.0, 4.0, (1.0, 0.5, 0.0, NAN)),
    (WAYPOINT, 0.0, 4.0, 4.0, (0.0, 0.5, 0.0, 90.0)),
    (LOITER_TIME, 0.0, 4.0, 4.0, (2.0, 0.0, 0.0, 0.0)),
    (LAND, 0.0, 0.0, 0.0, (NAN, 0.0, 0.0, NAN)),
)


def step_lat_lon(east_m: float, north_m: float) -> tuple[float, float]:
    geo = LocalTangentPlane().to_geo((east_m, north_m, 0.0))
    return geo.lat_deg, geo.lon_deg


def write_plan(path: Path) -> Path:
    """A QGroundControl .plan of STEPS (nulls for unset params, as QGC writes them)."""
    items = []
    for number, (command, east, north, up, params) in enumerate(STEPS, start=1):
        lat, lon = step_lat_lon(east, north)
        values = [None if math.isnan(p) else p for p in params] + [lat, lon, up]
        items.append({"type": "SimpleItem", "command": command, "frame": REL_ALT,
                      "params": values, "autoContinue": True, "doJumpId": number})  # fmt: skip
    home = [JEZERO_HOME.lat_deg, JEZERO_HOME.lon_deg, JEZERO_HOME.alt_m]
    doc = {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {"version": 2, "firmwareType": 0, "vehicleType": 3, "items": items,
                    "plannedHomePosition": home},
        "geoFence": {"version": 2, "circles": [], "polygons": []},
        "rallyPoints": {"version": 2, "points": []},
    }  # fmt: skip
    path.write_text(json.dumps(doc, indent=4))
    return path


def write_wpl(path: Path) -> Path:
    """A ``QGC WPL 110`` file of STEPS; line INDEX 0 is the home, as Mission Planner writes it."""
    home = JEZERO_HOME
    lines = [
        "QGC WPL 110",
        f"0\t1\t0\t16\t0\t0\t0\t0\t{home.lat_deg:.8f}\t{home.lon_deg:.8f}\t0\t1",
    ]
    for index, (command, east, north, up, params) in enumerate(STEPS, start=1):
        lat, lon = step_lat_lon(east, north)
        fields = [index, 0, REL_ALT, command, *params, f"{lat:.8f}", f"{lon:.8f}", up, 1]
        lines.append("\t".join(str(f) for f in fields))
    path.write_text("\n".join(lines) + "\n")
    return path


def stored(item: MissionItem) -> tuple[object, ...]:
    """The fields the vehicle keeps, as the wire carries them: params and z are float32 in
    MISSION_ITEM_INT, so the expected value is the float32 rounding; NaN compares as a string.
    ``current`` is left out: on download it says which item is the vehicle's current one, not
    what the uploader flagged (checked separately)."""

    def f32(value: float) -> object:
        wire = struct.unpack("<f", struct.pack("<f", value))[0]
        return "nan" if math.isnan(wire) else wire

    return (item.seq, item.frame, item.command, item.autocontinue,
            *(f32(p) for p in item.params()), item.x, item.y, f32(item.z),
            item.mission_type)  # fmt: skip


# ---- against a real SITL ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def link() -> Iterator[GcsLink]:
    # logging is off unless a log_dir is given (sitl_harness.start_sitl)
    with (
        running_sitl(speed="max") as sitl,
        GcsLink(f"udpin:127.0.0.1:{sitl.ports.gcs_remote}") as gcs,
    ):
        gcs.wait_vehicle()
        yield gcs


@pytest.mark.parametrize("writer", [write_plan, write_wpl], ids=["plan", "wpl"])
def test_mission_file_round_trip(link: GcsLink, tmp_path: Path, writer) -> None:
    mission = load_mission_file(writer(tmp_path / "mission.txt"))
    assert [item.command for item in mission.items] == [step[0] for step in STEPS]
    check_mission(mission)  # a mission the FCU must accept
    n = len(mission.items)
    up_progress: list[tuple[int, int]] = []
    down_progress: list[tuple[int, int]] = []

    upload_mission(link, mission.items, progress=lambda *p: up_progress.append(p))
    downloaded = download_mission(link, progress=lambda *p: down_progress.append(p))

    assert [stored(item) for item in downloaded] == [stored(item) for item in mission.items]
    # Nothing has flown yet, so the vehicle's current item is the first one.
    assert [item.current for item in downloaded] == [1] + [0] * (n - 1)
    for reports in (up_progress, down_progress):
        assert reports[-1] == (n, n)
        assert [done for done, _ in reports] == sorted(done for done, _ in reports)


def test_clear_then_download_gives_no_items(link: GcsLink, tmp_path: Path) -> None:
    upload_mission(link, load_mission_file(write_plan(tmp_path / "m.plan")).items)
    clear_mission(link)
    progress: list[tuple[int, int]] = []
    assert download_mission(link, progress=lambda *p: progress.append(p)) == []
    assert progress == [(0, 0)]


def test_refused_mission_raises_with_result_and_reason(link: GcsLink, tmp_path: Path) -> None:
    good = load_mission_file(write_plan(tmp_path / "m.plan"))
    upload_mission(link, good.items)
    n = len(good.items)
    jump = MissionItem(seq=n, frame=mavlink2.MAV_FRAME_MISSION, command=mavlink2.MAV_CMD_DO_JUMP,
                       param1=n + 5, param2=1.0)  # fmt: skip
    bad = MissionFile((*good.items, jump), good.home, good.source_format)
    # check_mission runs the FCU's own validation, so it catches this before any upload;
    # the bad items go straight to upload_mission to see the FCU's refusal on the wire.
    with pytest.raises(MissionFileError):
        check_mission(bad)

    with pytest.raises(MissionError) as refused:
        upload_mission(link, bad.items)

    message = str(refused.value)
    assert "MAV_MISSION_INVALID_PARAM1" in message
    assert f"jump target {n + 5}" in message  # the FCU's STATUSTEXT reason is included
    # §2.6: a refused upload leaves the old mission in place
    assert [stored(i) for i in download_mission(link)] == [stored(i) for i in good.items]


# ---- against a fake autopilot over real UDP ---------------------------------------------------


class FakeMissionVehicle(FakeVehicle):
    """An autopilot (system 1, component 1) that serves uploads, losing what it is told to lose.

    It never re-requests on its own, so only the client's re-sends can recover a loss. It also
    streams MISSION_CURRENT and, from component 2, a refusing MISSION_ACK and a request for a
    missing item, which the client must ignore. It stops after ``run_s`` whatever happens.
    """

    system_status = mavlink2.MAV_STATE_STANDBY

    def __init__(
        self,
        gcs_port: int,
        *,
        answer: bool = True,
        drop_first_count: bool = False,
        drop_first_request_of: int | None = None,
        run_s: float = 10.0,
    ) -> None:
        super().__init__(gcs_port, lifetime_s=run_s)
        self.answer = answer
        self.drop_count = drop_first_count
        self.drop_request_of = drop_first_request_of
        self.received: Counter[str] = Counter()
        self.item_receipts: Counter[int] = Counter()
        self.items: list[MissionItem] = []
        self.count = 0

    def handle(self, msg: mavlink2.MAVLink_message) -> None:
        self.received[msg.get_type()] += 1
        if self.answer:
            self._serve(msg)

    def beat(self) -> None:
        super().beat()
        mav = self.conn.mav
        mav.mission_current_send(0, len(self.items))
        mav.srcComponent = 2  # another component of the vehicle: not the mission server
        mav.mission_ack_send(255, 190, mavlink2.MAV_MISSION_DENIED, 0)
        mav.mission_request_int_send(255, 190, 99, 0)
        mav.srcComponent = 1

    def _serve(self, msg: mavlink2.MAVLink_message) -> None:
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            if self.drop_count:
                self.drop_count = False
                return
            self.count, self.items = msg.count, []
            self._request(0)
        elif kind == "MISSION_ITEM_INT":
            self.item_receipts[msg.seq] += 1
            if msg.seq == len(self.items):
                self.items.append(MissionItem.from_fields(**msg.to_dict()))
            if len(self.items) == self.count:
                self.conn.mav.mission_ack_send(255, 190, mavlink2.MAV_MISSION_ACCEPTED, 0)
            else:
                self._request(len(self.items))

    def _request(self, seq: int) -> None:
        if seq == self.drop_request_of:
            self.drop_request_of = None
            return
        if seq == self.count - 1:  # the deprecated float form, still to be answered (§2.6)
            self.conn.mav.mission_request_send(255, 190, seq, 0)
        else:
            self.conn.mav.mission_request_int_send(255, 190, seq, 0)


def three_items() -> list[MissionItem]:
    return [
        MissionItem(seq, REL_ALT, WAYPOINT, current=int(seq == 0), x=184_447_000 + seq,
                    y=774_508_000, z=3.0)
        for seq in range(3)
    ]  # fmt: skip


@pytest.fixture
def fake_link() -> Iterator[tuple[GcsLink, int]]:
    (port,) = free_udp_ports(1)
    with GcsLink(f"udpin:127.0.0.1:{port}") as gcs:
        yield gcs, port


def test_upload_survives_lost_count_and_lost_request(fake_link: tuple[GcsLink, int]) -> None:
    link, port = fake_link
    items = three_items()
    progress: list[tuple[int, int]] = []
    with FakeMissionVehicle(port, drop_first_count=True, drop_first_request_of=1) as vehicle:
        link.wait_vehicle(timeout_s=5.0)
        upload_mission(link, items, progress=lambda *p: progress.append(p), timeout_s=0.3)

    assert vehicle.items == items
    assert vehicle.received["MISSION_COUNT"] == 2  # the lost one was sent again
    assert vehicle.item_receipts[0] == 2  # item 0 re-sent when no request for item 1 came
    assert progress[-1] == (3, 3)


def test_silent_vehicle_times_out_with_retry_count(fake_link: tuple[GcsLink, int]) -> None:
    link, port = fake_link
    timeout_s, retries = 0.2, 3
    with FakeMissionVehicle(port, answer=False) as vehicle:
        link.wait_vehicle(timeout_s=5.0)
        started = time.monotonic()
        with pytest.raises(GcsTimeoutError) as timed_out:
            upload_mission(link, three_items(), timeout_s=timeout_s, retries=retries)
        elapsed_s = time.monotonic() - started
        time.sleep(0.1)  # let the vehicle read the cancelling ACK

    # (retries + 1) waits of timeout_s, plus 0.5 s for a loaded machine's scheduling
    assert elapsed_s < (retries + 1) * timeout_s + 0.5
    message = str(timed_out.value)
    assert "item 0" in message and f"{retries} retries" in message
    assert vehicle.received["MISSION_COUNT"] == retries + 1
    assert vehicle.received["MISSION_ACK"] == 1  # the client cancelled its side
