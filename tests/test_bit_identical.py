"""The same seed gives the same flight, bit for bit, as the recorded reference flights.

The speed work on the lockstep loop and the in-process runner (faster codec, work moved off the
critical path, batched logging) must not change what is computed. These flights were recorded
with the code as it was before that work (``tests/data/bit_identical.json``); every float of
every step's true state is hashed, so one changed bit anywhere fails the test. The checkpoint
hashes (every 1000 steps) say where a difference starts.

- In-process runner (``mars-sitl simulate``): every controller, the robustness case and the
  Jezero survey trajectory, under gusts.
- Lockstep SITL: the real FCU process against the simulator's HIL server over real UDP, with
  its MCAP log and the truth frames on. The ground station uploads a mission before the first
  step and starts it at a fixed step while the lockstep waits, so the flight does not depend on
  wall-clock timing.

Re-record (``python tests/test_bit_identical.py --record``) only for a change that is meant to
change the flight, and say so in its commit.
"""

from __future__ import annotations

import hashlib
import json
import platform
import struct
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from sitl_harness import HOP_PLAN, SitlPorts

from fcu.controllers import CONTROLLERS
from fcu.simulation import SimulationConfig, simulate
from fcu.trajectory import FigureEight, resolve_trajectory
from gcs import commands as gcs_commands
from gcs.link import GcsLink
from gcs.mission_client import upload_mission
from gcs.mission_files import parse_plan
from sim_bridge.actuators import ActuatorCommands
from sim_bridge.geodesy import LocalTangentPlane
from sim_bridge.gust_profile import resolve_gust_profile
from sim_bridge.hil_server import SIM_COMPONENT_ID, HilServer
from sim_bridge.mavlink_link import UdpLink, bind_udp
from sim_bridge.param_server import ParameterServer
from sim_bridge.params import with_params
from sim_bridge.sim_core import SimCore
from sim_bridge.sim_params import SEED_PARAM, SimParams
from sim_bridge.state import VehicleState
from sim_bridge.vehicle import VehicleParams

GOLDEN_PATH = Path(__file__).resolve().parent / "data" / "bit_identical.json"
CHECKPOINT_STEPS = 1000
ROOT = Path(__file__).resolve().parents[1]

# (name, controller, trajectory, gusts, seconds, seed, robust)
IN_PROCESS_CASES = [
    *((f"{c}_figure8_S2", c, "figure8", "S2_moderate", 10.0, 5, False) for c in CONTROLLERS),
    ("feso_figure8_S3_robust", "feso", "figure8", "S3_severe", 10.0, 9, True),
    ("ladrc_jezero_S1", "ladrc", "jezero_survey", "S1_light", 10.0, 2, False),
]

LOCKSTEP_SEED = 4
LOCKSTEP_GUSTS = "S2_moderate"
LOCKSTEP_START_STEP = 400  # MISSION_START between step 400 and 401 (1 s on the ground)
LOCKSTEP_STEPS = 8000  # 20 s: take-off, one waypoint and most of the way back


class FlightDigest:
    """SHA-256 of every float of every step, with a checkpoint hash every 1000 steps."""

    def __init__(self) -> None:
        self._all = hashlib.sha256()
        self._window = hashlib.sha256()
        self.steps = 0
        self.checkpoints: list[str] = []
        self.last_row: tuple[float, ...] = ()

    def add(self, row: Sequence[float]) -> None:
        data = struct.pack(f"<{len(row)}d", *row)
        self._all.update(data)
        self._window.update(data)
        self.steps += 1
        self.last_row = tuple(row)
        if self.steps % CHECKPOINT_STEPS == 0:
            self.checkpoints.append(self._window.hexdigest()[:16])
            self._window = hashlib.sha256()

    def to_json(self) -> dict[str, object]:
        return {
            "steps": self.steps,
            "sha256": self._all.hexdigest(),
            "checkpoints": self.checkpoints,
            "last_row": [repr(v) for v in self.last_row],
        }


def in_process_digest(
    controller: str, trajectory: str, gusts: str, seconds: float, seed: int, robust: bool
) -> FlightDigest:
    digest = FlightDigest()

    def on_step(truth: VehicleState, c: ActuatorCommands) -> None:
        digest.add(
            (
                *truth.to_vector(),
                c.upper_rotor,
                c.lower_rotor,
                c.cyclic_roll_frd,
                c.cyclic_pitch_frd,
            )
        )

    shape = FigureEight() if trajectory == "figure8" else resolve_trajectory(trajectory)
    config = SimulationConfig(
        controller, shape, resolve_gust_profile(gusts), gusts, seconds, seed=seed, robust=robust
    )
    simulate(config, on_step=on_step)
    return digest


def _mission_items() -> tuple:
    return parse_plan(json.dumps(HOP_PLAN), "hop.plan").items


def lockstep_digest(log_path: Path) -> FlightDigest:
    """The real FCU process flies the mission against the HIL server run here."""
    ports = SitlPorts.free()
    sock = bind_udp("127.0.0.1", ports.sim, "simulator HIL")
    fcu = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "fcu",
            "--sysid=1",
            "--rate=400",
            "--controller=feso",
            f"--sim-port={ports.sim}",
            f"--gcs-bind-port={ports.gcs_bind}",
            f"--gcs-port={ports.gcs_remote}",
            f"--api-bind-port={ports.api_bind}",
            f"--api-port={ports.api_remote}",
            f"--log={log_path}",
            f"--seed={LOCKSTEP_SEED}",
            f"--gusts={LOCKSTEP_GUSTS}",
        ],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    gcs = GcsLink(f"udpin:127.0.0.1:{ports.gcs_remote}", target_system=1)
    sim_params = with_params(SimParams(), {SEED_PARAM: LOCKSTEP_SEED})
    core = SimCore(
        VehicleParams(),
        sim_params,
        resolve_gust_profile(LOCKSTEP_GUSTS),
        400.0,
        np.random.default_rng(LOCKSTEP_SEED),
    )
    link = UdpLink("hil", sock, remote=None, source_system=1, source_component=SIM_COMPONENT_ID)
    server = HilServer(
        core, link, ParameterServer([sim_params]), LocalTangentPlane(), speed=None, system_id=1
    )
    server.truth_rows = []
    server.send_truth = True
    try:
        gcs.wait_vehicle(20.0)
        upload_mission(gcs, _mission_items())
        stop_at = _give_up_after(60.0)
        server.run(stop_at, max_steps=LOCKSTEP_START_STEP)
        ack = gcs_commands.start_mission(gcs)
        assert ack.result == 0, f"MISSION_START refused: {ack}"
        for chunk_end in range(LOCKSTEP_START_STEP + 400, LOCKSTEP_STEPS + 1, 400):
            server.run(stop_at, max_steps=chunk_end)
            gcs.receive(0.0)  # the ground station's heartbeat keeps the GCS link alive
        assert server.counters.steps == LOCKSTEP_STEPS, (
            f"the lockstep stopped at step {server.counters.steps} of {LOCKSTEP_STEPS}"
            f" ({server.counters.stalls} stalls)"
        )
        assert server.counters.stalls == 0, f"{server.counters.stalls} stalls"
    finally:
        gcs.close()
        link.close()
        fcu.terminate()
        _, errors = fcu.communicate(timeout=20)
    assert "Traceback" not in errors, errors
    digest = FlightDigest()
    for row in server.truth_rows:
        digest.add(row)
    return digest


def _give_up_after(seconds: float) -> Callable[[], bool]:
    """A ``stop()`` for HilServer.run: true once ``seconds`` of wall time have passed."""
    deadline = time.monotonic() + seconds
    return lambda: time.monotonic() > deadline


def golden() -> dict[str, dict[str, object]]:
    return json.loads(GOLDEN_PATH.read_text())["flights"]


def _assert_same(name: str, digest: FlightDigest) -> None:
    want = golden()[name]
    got = digest.to_json()
    if got["sha256"] == want["sha256"]:
        return
    first = next(
        (
            i
            for i, (a, b) in enumerate(zip(got["checkpoints"], want["checkpoints"]))  # type: ignore[arg-type]
            if a != b
        ),
        None,
    )
    where = (
        f"first differing window: steps {first * CHECKPOINT_STEPS}-{(first + 1) * CHECKPOINT_STEPS}"
        if first is not None
        else f"steps {got['steps']} vs recorded {want['steps']}"
    )
    raise AssertionError(
        f"{name}: the flight is not bit-identical to the recorded one ({where}); last state"
        f" {got['last_row'][:6]} vs recorded {want['last_row'][:6]}; recorded on"
        f" {json.loads(GOLDEN_PATH.read_text())['platform']}, now {_platform()}"
    )


def _platform() -> str:
    return f"{platform.machine()} {platform.system()}, numpy {np.__version__}"


@pytest.mark.parametrize("case", IN_PROCESS_CASES, ids=[c[0] for c in IN_PROCESS_CASES])
def test_in_process_flight_is_bit_identical(case: tuple) -> None:
    name, *args = case
    _assert_same(name, in_process_digest(*args))


def test_lockstep_flight_is_bit_identical(tmp_path: Path) -> None:
    _assert_same("lockstep_feso_mission_S2", lockstep_digest(tmp_path / "fcu.mcap"))


def record(names: Iterable[str] | None = None) -> None:
    flights: dict[str, object] = {}
    for name, *args in IN_PROCESS_CASES:
        flights[name] = in_process_digest(*args).to_json()
    scratch = ROOT / "runs" / "bit_identical_record.mcap"
    scratch.parent.mkdir(exist_ok=True)
    flights["lockstep_feso_mission_S2"] = lockstep_digest(scratch).to_json()
    scratch.unlink(missing_ok=True)
    GOLDEN_PATH.parent.mkdir(exist_ok=True)
    GOLDEN_PATH.write_text(
        json.dumps({"platform": _platform(), "flights": flights}, indent=1) + "\n"
    )
    print(f"recorded {len(flights)} flights in {GOLDEN_PATH}")


if __name__ == "__main__":
    if sys.argv[1:] != ["--record"]:
        raise SystemExit("usage: python tests/test_bit_identical.py --record")
    record()
