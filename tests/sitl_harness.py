"""Live-SITL fixtures for the end-to-end tests: real processes, real UDP, pymavlink as the GCS.

:class:`Sitl` starts ``mars-sitl run`` on free loopback ports; :class:`GroundStation` is a
pymavlink ``udpin`` connection on the port the FCU's GCS link sends to, with waits named as
verbs that fail with the measured value when their timeout expires. The ground station
heartbeats (type GCS, 1 Hz wall clock) while it waits, as QGroundControl does, unless told to
fall silent.
"""

from __future__ import annotations

import contextlib
import math
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink2

from gcs.link import GcsLink, GcsTimeoutError
from sim_bridge.common.geodesy import LocalTangentPlane, to_degE7
from sim_bridge.wire.ports import free_udp_ports

START_TIMEOUT_S = 30.0  # two Python processes importing numpy/scipy on a loaded 2-core machine


@dataclass
class SitlPorts:
    sim: int
    gcs_bind: int
    api_bind: int
    gcs_remote: int
    api_remote: int

    @classmethod
    def free(cls) -> SitlPorts:
        return cls(*free_udp_ports(5))


@dataclass
class Sitl:
    """A running ``mars-sitl run`` and everything it printed."""

    process: subprocess.Popen[str]
    ports: SitlPorts
    sysid: int
    log_dir: Path | None = None
    lines: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    ready: threading.Event = field(default_factory=threading.Event)

    def _pump(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.lines.append(line.rstrip("\n"))
            if line.strip() == "ready":
                self.ready.set()

    def _pump_errors(self) -> None:
        assert self.process.stderr is not None
        for line in self.process.stderr:
            self.errors.append(line.rstrip("\n"))

    @property
    def log_path(self) -> Path:
        """The MCAP file the run announced (``  log       <path>`` in its banner)."""
        for line in self.lines:
            if line.startswith("  log ") and line.split()[-1].endswith(".mcap"):
                return Path(line.split()[-1])
        raise AssertionError(f"the run printed no log path: {self.lines[:12]}")

    def stop(self) -> int:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(15)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(5)
        return self.process.returncode


def run_study(script: str, out: Path, timeout_s: float, *args: str) -> subprocess.CompletedProcess:
    """Run ``benchmarks/<script> --quick --out OUT`` from the repository root; the caller
    checks the exit code and the files (``timeout_s`` raises TimeoutExpired, a failure)."""
    repo = Path(__file__).resolve().parents[1]
    return subprocess.run(
        [sys.executable, str(repo / "benchmarks" / script), "--quick", "--out", str(out), *args],
        cwd=repo,
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
    )


def mars_sitl_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "sitl.cli", *args]


def start_sitl(
    *,
    speed: str = "max",
    sysid: int = 1,
    seed: int = 0,
    gusts: str = "calm",
    extra: Sequence[str] = (),
    ports: SitlPorts | None = None,
    log_dir: Path | None = None,
) -> Sitl:
    """Start ``mars-sitl run``; logging is off unless ``log_dir`` is given (tests that need
    the log pass their tmp_path, so no test writes into the checkout's runs/)."""
    ports = ports or SitlPorts.free()
    logging = ["--no-log"] if log_dir is None else [f"--log-dir={log_dir}"]
    cmd = mars_sitl_command(
        "run",
        f"--speed={speed}",
        f"--sysid={sysid}",
        f"--seed={seed}",
        f"--gusts={gusts}",
        f"--sim-port={ports.sim}",
        f"--gcs-bind-port={ports.gcs_bind}",
        f"--api-bind-port={ports.api_bind}",
        f"--gcs-port={ports.gcs_remote}",
        f"--api-port={ports.api_remote}",
        *logging,
        *extra,
    )
    process = subprocess.Popen(
        cmd,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=Path(__file__).resolve().parents[1],
    )
    sitl = Sitl(process, ports, sysid, log_dir)
    threading.Thread(target=sitl._pump, daemon=True).start()
    threading.Thread(target=sitl._pump_errors, daemon=True).start()
    if not sitl.ready.wait(START_TIMEOUT_S):
        sitl.stop()
        raise AssertionError(
            f"mars-sitl run was not ready within {START_TIMEOUT_S:g} s; "
            f"stdout {sitl.lines[-5:]}, stderr {sitl.errors[-5:]}"
        )
    return sitl


@contextlib.contextmanager
def running_sitl(**kwargs: object) -> Iterator[Sitl]:
    sitl = start_sitl(**kwargs)  # type: ignore[arg-type]
    try:
        yield sitl
    finally:
        sitl.stop()


ARMING_COMMANDS = frozenset(
    {
        mavlink2.MAV_CMD_COMPONENT_ARM_DISARM,
        mavlink2.MAV_CMD_MISSION_START,
        mavlink2.MAV_CMD_NAV_TAKEOFF,
    }
)
# the estimator is ready after 2 s of simulated time: 2 s of wall time at --speed 1, ten
# times that for a loaded machine
ARMABLE_TIMEOUT_S = 20.0


class GroundStation(GcsLink):
    """The library's ground-station link, bound where the FCU's GCS link sends, plus what the
    tests inspect: every MISSION_ITEM_REACHED with the position at that moment, and (when
    ``capture_frames``) every frame received, byte for byte."""

    def __init__(self, sitl: Sitl) -> None:
        super().__init__(f"udpin:127.0.0.1:{sitl.ports.gcs_remote}", target_system=sitl.sysid)
        self.sitl = sitl
        self.reached: list[tuple[int, tuple[float, float, float] | None]] = []
        self.frames: list[bytes] = []
        self.capture_frames = False
        self.listeners.append(self._note)

    @property
    def latest(self) -> dict[str, mavlink2.MAVLink_message]:
        return self.view.latest

    @property
    def statustexts(self) -> list[str]:
        return self.view.statustexts

    def _note(self, msg: mavlink2.MAVLink_message) -> None:
        if self.capture_frames:
            self.frames.append(bytes(msg.get_msgbuf()))
        if msg.get_type() == "MISSION_ITEM_REACHED" and msg.get_srcComponent() == 1:
            pos = self.latest.get("LOCAL_POSITION_NED")
            self.reached.append((msg.seq, None if pos is None else (pos.x, pos.y, pos.z)))

    def wait(
        self,
        kind: str,
        predicate: Callable[[mavlink2.MAVLink_message], bool] = lambda m: True,
        *,
        timeout_s: float,
        what: str,
        from_component: int | None = 1,
    ) -> mavlink2.MAVLink_message:
        """:meth:`GcsLink.wait`, failing the test with the recent STATUSTEXTs on timeout."""
        try:
            return super().wait(
                kind, predicate, timeout_s=timeout_s, what=what, from_component=from_component
            )
        except GcsTimeoutError as exc:
            raise AssertionError(f"{exc}; recent STATUSTEXT: {self.statustexts[-5:]}") from None

    def wait_statustext(self, fragment: str, timeout_s: float = 5.0) -> str:
        """A STATUSTEXT containing ``fragment``, already received or arriving in time."""
        deadline = time.monotonic() + timeout_s
        while True:
            for text in self.statustexts:
                if fragment in text:
                    return text
            if time.monotonic() >= deadline:
                raise AssertionError(
                    f"no STATUSTEXT with {fragment!r} within {timeout_s:g} s; "
                    f"got {self.statustexts[-8:]}"
                )
            self.receive(0.05)

    def wait_heartbeat(self, timeout_s: float = 10.0) -> mavlink2.MAVLink_message:
        return self.wait(
            "HEARTBEAT",
            lambda m: m.get_srcSystem() == self.target_system,
            timeout_s=timeout_s,
            what="the FCU heartbeat",
        )

    # ---- commands -----------------------------------------------------------------------

    def command(
        self, command: int, *params: float, timeout_s: float = 5.0, when_armable: bool = True
    ) -> mavlink2.MAVLink_message:
        """COMMAND_LONG (unset params NaN, as MAVSDK sends) and its COMMAND_ACK.

        A command that arms (ARM with param1 1, MISSION_START, NAV_TAKEOFF) first waits for the
        pre-arm checks, as a ground station does (the FCU's estimator levels on the pad for
        2 s of simulated time after start); ``when_armable`` False sends it at once (to see
        a refusal)."""
        arming = command in ARMING_COMMANDS and (
            command != mavlink2.MAV_CMD_COMPONENT_ARM_DISARM or (params and params[0] == 1)
        )
        if arming and when_armable:
            self.wait_armable(ARMABLE_TIMEOUT_S)
        values = list(params) + [math.nan] * (7 - len(params))
        self.mav.command_long_send(self.target_system, self.target_component, command, 0, *values)
        return self.wait(
            "COMMAND_ACK",
            lambda m: m.command == command,
            timeout_s=timeout_s,
            what=f"COMMAND_ACK for command {command}",
        )

    def set_mode(self, main_mode: int, sub_mode: int) -> mavlink2.MAVLink_message:
        return self.command(
            mavlink2.MAV_CMD_DO_SET_MODE,
            mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            main_mode,
            sub_mode,
        )

    # ---- missions -----------------------------------------------------------------------

    def upload_mission(self, items: Sequence[dict[str, float]], timeout_s: float = 10.0) -> int:
        """Upload ``items`` (MISSION_ITEM_INT fields) and return the final MISSION_ACK type."""
        self.mav.mission_count_send(self.target_system, self.target_component, len(items), 0)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = self.receive(deadline - time.monotonic())
            if msg is None:
                continue
            kind = msg.get_type()
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                self.mav.mission_item_int_send(
                    self.target_system, self.target_component, **items[msg.seq]
                )
            elif kind == "MISSION_ACK":
                return msg.type
        raise AssertionError(
            f"mission upload of {len(items)} items: no MISSION_ACK in {timeout_s} s"
        )

    def download_mission(self, timeout_s: float = 10.0) -> list[mavlink2.MAVLink_message]:
        self.mav.mission_request_list_send(self.target_system, self.target_component, 0)
        count_msg = self.wait(
            "MISSION_COUNT", timeout_s=timeout_s, what="MISSION_COUNT of a download"
        )
        items = []
        for seq in range(count_msg.count):
            self.mav.mission_request_int_send(self.target_system, self.target_component, seq, 0)
            items.append(
                self.wait(
                    "MISSION_ITEM_INT",
                    lambda m, seq=seq: m.seq == seq,
                    timeout_s=timeout_s,
                    what=f"mission item {seq}",
                )
            )
        self.mav.mission_ack_send(
            self.target_system, self.target_component, mavlink2.MAV_MISSION_ACCEPTED, 0
        )
        return items

    # ---- parameters ---------------------------------------------------------------------

    def param_set(self, name: str, value: float, param_type: int) -> mavlink2.MAVLink_message:
        """PARAM_SET (bytewise encoding) and the PARAM_VALUE echo of the FCU."""
        import struct

        wire = value
        if param_type == mavlink2.MAV_PARAM_TYPE_INT32:
            wire = struct.unpack("<f", struct.pack("<i", int(value)))[0]
        self.mav.param_set_send(
            self.target_system, self.target_component, name.encode(), wire, param_type
        )
        return self.wait(
            "PARAM_VALUE",
            lambda m: m.param_id == name,
            timeout_s=5.0,
            what=f"PARAM_VALUE echo of {name}",
        )


def mission_item(
    seq: int, command: int, east_m: float, north_m: float, up_m: float, **params: float
) -> dict[str, float]:
    """MISSION_ITEM_INT fields in frame GLOBAL_RELATIVE_ALT_INT (degE7) at ENU (east, north, up)
    around the default home, as QGroundControl and MAVSDK send them (§2.6)."""
    geo = LocalTangentPlane().to_geo((east_m, north_m, 0.0))
    fields = {
        "seq": seq,
        "frame": mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        "command": command,
        "current": int(seq == 0),
        "autocontinue": 1,
        "param1": 0.0,
        "param2": 0.0,
        "param3": 0.0,
        "param4": math.nan,
        "x": to_degE7(geo.lat_deg, kind="lat"),
        "y": to_degE7(geo.lon_deg, kind="lon"),
        "z": up_m,
        "mission_type": mavlink2.MAV_MISSION_TYPE_MISSION,
    }
    fields.update(params)
    return fields


# A short hop: take-off to 2 m at home, 5 m east at 3 m, land at home (~20 s of flight).
HOP_PLAN = {
    "fileType": "Plan",
    "version": 1,
    "groundStation": "mars-sitl",
    "mission": {
        "version": 2,
        "firmwareType": 0,
        "vehicleType": 3,
        "plannedHomePosition": [18.4447, 77.4508, 0.0],
        "items": [
            {"type": "SimpleItem", "command": cmd, "frame": 6, "autoContinue": True,
             "doJumpId": i + 1, "params": [0.0, 0.0, 0.0, None, lat, lon, alt]}
            for i, (cmd, lat, lon, alt) in enumerate(
                [(22, 18.4447, 77.4508, 2.0), (16, 18.4447, 77.45085, 3.0),
                 (21, 18.4447, 77.4508, 0.0)]
            )
        ],
    },
    "geoFence": {"version": 2, "circles": [], "polygons": []},
    "rallyPoints": {"version": 2, "points": []},
}  # fmt: skip


def children_of(pid: int) -> dict[str, int]:
    """The launcher's children by module (``sim_bridge``, ``fcu``), from /proc."""
    found: dict[str, int] = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        for child in (task / "children").read_text().split():
            argv = Path(f"/proc/{child}/cmdline").read_bytes().split(b"\0")
            if b"-m" in argv:
                found[argv[argv.index(b"-m") + 1].decode()] = int(child)
    assert set(found) >= {"sim_bridge", "fcu"}, f"children of {pid}: {found}"
    return found
