"""Same seed, same flight: bit for bit on one machine, within a stated tolerance on any other.

What this guards: speed work on the lockstep loop and the in-process runner (faster codec, work
moved off the critical path, batched logging, written-out loops) must not change what is
computed, and a user who flies a seed must get the flight that seed names.

The cases cover both navigation paths: the in-process flights on the simulator's navigation
solution (``nav="ideal"``) and one on the FCU's estimator fed by the simulated IMU,
rangefinder and visual odometry (``mars-sitl simulate --nav ekf``), and the lockstep flight,
the real FCU process on its default ``--nav ekf`` against the HIL server.

Three checks, each true on any CPU:

1. **Same run, same machine, bit for bit.** Every case below is flown twice in the test and the
   two flights must hash alike, every float of every step. For the lockstep flight this also
   proves the flight does not depend on wall-clock timing (the two runs are timed differently
   by the machine). The fast paths are checked bit for bit against the reference code they
   replace, in the same run, in their own tests: the codec against pymavlink
   (test_mavlink_codec.py), the written-out observer prediction against its loop
   (test_observer.py), the coloured-noise recursion against lfilter (test_colored_noise.py),
   the fast MCAP path against the official writer (test_recorder.py), the slot ``__init__``
   against the generated one (test_fast_init.py). A change that alters one computed bit of a
   fast path fails there, on any machine.
2. **Against the recorded reference flights, bit for bit, when this machine computes as the
   recording machine did.** ``tests/data/reference_flights.json`` holds, per flight, the hash of
   every float of every step and a sample of the states, and the numeric fingerprint of the
   machine that recorded them (tests/numeric_fingerprint.py: numpy and its SIMD dispatch
   level, the BLAS kernel family OpenBLAS chose, libc, Python). The last bits of a flight are a
   property of those kernels, not only of the code: on an AVX2-only CPU OpenBLAS runs its
   Haswell kernels instead of SkylakeX ones and the design-time matrix work (discretisation,
   gain design) differs in the 16th digit, which the closed loop carries into every state.
3. **Against the recorded flights within a tolerance, on any other machine.** Where the
   fingerprint differs, every sampled state must lie within ``TOLERANCE`` of the recorded one
   (``LOCKSTEP_TOLERANCE`` for the flight that takes off from the ground; see there for the
   figures and why). A change to what the flight computes moves the states by far more, and
   fails here too.

CI flies these tests a second time under a reduced ``NPY_DISABLE_CPU_FEATURES`` set (.ci/run),
so a recording that only one CPU can reproduce fails in CI, not on a user's machine.

Re-record (``python tests/sitl/flight/test_determinism.py --record``) only for a change that
is meant to change the flight, and say so in its commit.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import struct
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pytest

# run as a script (--record, --compare) neither the repository nor the support modules beside
# tests/conftest.py are on the path pytest gives: both are appended, the repository first, so
# that the folder tests/sitl never stands in for the sitl package
for _folder in Path(__file__).resolve().parents[3], Path(__file__).resolve().parents[2]:
    if str(_folder) not in sys.path:
        sys.path.append(str(_folder))
from numeric_fingerprint import numeric_fingerprint
from sitl_harness import HOP_PLAN, SitlPorts

from fcu.control.controllers import CONTROLLERS
from gcs import commands as gcs_commands
from gcs.link import GcsLink
from gcs.mission_client import upload_mission
from gcs.mission_files import parse_plan
from gcs.param_client import set_param
from sim_bridge.common.geodesy import LocalTangentPlane
from sim_bridge.common.params import with_params
from sim_bridge.common.state import VehicleState
from sim_bridge.environment.gust_profile import resolve_gust_profile
from sim_bridge.hil_server import SIM_COMPONENT_ID, HilServer
from sim_bridge.plant.actuators import ActuatorCommands
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.sim_core import SimCore
from sim_bridge.sim_params import SEED_PARAM, SimParams
from sim_bridge.wire.link import UdpLink, bind_udp
from sim_bridge.wire.param_server import ParameterServer
from sitl.simulation import SimulationConfig, simulate
from sitl.trajectory_files import FigureEight, resolve_trajectory

REFERENCE_PATH = Path(__file__).resolve().parents[2] / "data" / "reference_flights.json"
CHECKPOINT_STEPS = 1000
SAMPLE_STEPS = 100  # a sampled state every 0.25 s at 400 Hz: 40 to 80 rows per flight
ROOT = Path(__file__).resolve().parents[3]

# Cross-machine tolerance on every sampled value (|got - recorded| <= TOLERANCE * max(1, |v|)):
# metres, m/s, radians, rad/s and the rotor commands alike. Flown on one CPU with every other
# kernel set it can run (OpenBLAS's Haswell, Zen and Sandybridge kernels against SkylakeX;
# numpy's SIMD dispatch at X86_V2 and X86_V3 against X86_V4), the flights stayed within
# MEASURED_SPREAD of the recorded ones (``python tests/sitl/flight/test_determinism.py
# --compare`` prints the figure; the largest is the FESO figure-eight's rotor command, where
# the finite-time terms amplify a 16th-digit difference). A real change is far larger: a true
# mass 1 ppm off moves every case by about 1e-6 within 10 s, the estimator's too (1.0e-6)
# (test_the_tolerance_sees_a_one_ppm_change). The tolerance sits a hundred times above the
# spread and a hundred times below that change.
MEASURED_SPREAD = 1e-10
TOLERANCE = 1e-8
# The lockstep flight crosses the wire in MAVLink's fields, and the FCU flies it on its own
# estimator: now and then a 16th-digit difference in the simulator's double state flips the
# rounding of one of them. A float32 flip (HIL_SENSOR's IMU, the odometry's ODOMETRY, one ulp:
# about 6e-8 relative) moves the flight little once the estimator has filtered it: one flip
# injected in an accelerometer sample moved it by 3.9e-8 at most, one in an odometry position
# by 6.5e-8. But DISTANCE_SENSOR carries whole centimetres: a distance that two machines put on
# either side of a half centimetre is read 1 cm apart, and one such flip injected in the climb
# moved the flight by 3.1e-2 (a pitch rate, rad/s, right after it). Such a flip needs the two
# machines' distances to straddle a rounding boundary, so it is rare, but a machine may meet
# it; the kernel sets above met none (4.2e-15 at most, OpenBLAS Sandybridge). So across
# machines the lockstep flight is held to 0.1 (three times the centimetre flip): the
# cross-machine check of the wire path catches gross changes only (a true mass 1 % off moves
# this flight by 0.17 and fails it, 0.1 % off by 0.048 and passes, 1 ppm off by 4.2e-6); a
# change to what the estimator computes is caught across machines by the in-process
# estimator case, held to TOLERANCE (test_the_tolerance_sees_a_one_ppm_change), and the
# lockstep flight's strict guards are the bit-exact checks (same run; the recording machine's
# kernels).
LOCKSTEP_MEASURED_SPREAD = 3.1e-2  # one centimetre flip of the rangefinder, injected
LOCKSTEP_TOLERANCE = 0.1

# (name, controller, trajectory, gusts, seconds, seed, robust, nav): "ideal" flies on the
# simulator's navigation solution, "ekf" on the FCU's estimator fed by the simulator's IMU,
# rangefinder and visual odometry at their SIM_* defaults (``mars-sitl simulate --nav ekf``)
IN_PROCESS_CASES = [
    *(
        (f"{c}_figure8_S2", c, "figure8", "S2_moderate", 10.0, 5, False, "ideal")
        for c in CONTROLLERS
    ),
    ("feso_figure8_S3_robust", "feso", "figure8", "S3_severe", 10.0, 9, True, "ideal"),
    ("ladrc_jezero_S1", "ladrc", "jezero_survey", "S1_light", 10.0, 2, False, "ideal"),
    ("feso_figure8_S2_ekf", "feso", "figure8", "S2_moderate", 10.0, 5, False, "ekf"),
]
LOCKSTEP_NAME = "lockstep_feso_mission_S2"
LOCKSTEP_SEED = 4
LOCKSTEP_GUSTS = "S2_moderate"
# The FCU flies on its own estimator (``python -m fcu`` defaults to ``--nav ekf``), fed by the
# simulator's IMU, rangefinder and visual odometry; it is ready to arm once it has levelled
# and settled on the pad (EKF2_ALIGN_T + fcu.estimation.onboard.SETTLE_S, 3 s of simulated
# time), so the mission starts after about 3.5 s on the ground, at a step fixed in advance (a
# start that waited for the ready report would start at a step the wall clock picks). The step
# is off the 10 Hz grid of the FCU's navigation check: a start on it (step 1400) lands at once
# on a false "IMU lost", the estimator's last IMU stamp being the end of its hold on the pad
# (a known FCU fault, to be fixed there; this flight is about determinism, not about it).
LOCKSTEP_START_STEP = 1410  # MISSION_START between step 1410 and 1411 (3.525 s on the ground)
LOCKSTEP_STEPS = LOCKSTEP_START_STEP + 7600  # 19 s: take-off, one waypoint and most of the way back
# Wall time the simulator waits for an answer before it counts a stall (SIM_STALL_MS): a stall
# re-sends the step and the FCU counts it in its health, so on a loaded machine the default
# 1 s would fail the flight for a reason that is not the code's
LOCKSTEP_STALL_MS = 20_000
# and the FCU's wall-clock watches: FS_SIM_TIMEOUT, the silence after which it reports the
# simulator lost and refuses to arm (0.5 s by default), and FS_GCS_TIMEOUT, the heartbeat
# loss after which it flies home (5 s); the ground station here heartbeats between chunks, so
# a chunk slowed down by a loaded machine would fly RTL, a flight the wall clock chose
LOCKSTEP_WATCHES = {"FS_SIM_TIMEOUT": 30.0, "FS_GCS_TIMEOUT": 120.0}


class FlightDigest:
    """SHA-256 of every float of every step, a checkpoint hash every 1000 steps, and every
    ``SAMPLE_STEPS``-th row kept as it is."""

    def __init__(self) -> None:
        self._all = hashlib.sha256()
        self._window = hashlib.sha256()
        self.steps = 0
        self.checkpoints: list[str] = []
        self.samples: list[tuple[float, ...]] = []

    def add(self, row: Sequence[float]) -> None:
        data = struct.pack(f"<{len(row)}d", *row)
        self._all.update(data)
        self._window.update(data)
        self.steps += 1
        if self.steps % SAMPLE_STEPS == 0:
            self.samples.append(tuple(map(float, row)))
        if self.steps % CHECKPOINT_STEPS == 0:
            self.checkpoints.append(self._window.hexdigest()[:16])
            self._window = hashlib.sha256()

    @property
    def sha256(self) -> str:
        return self._all.hexdigest()

    def to_json(self) -> dict[str, object]:
        # json writes a float as its repr, which reads back to the same bits
        return {
            "steps": self.steps,
            "sha256": self.sha256,
            "checkpoints": self.checkpoints,
            "sample_steps": SAMPLE_STEPS,
            "samples": [list(row) for row in self.samples],
        }


def in_process_digest(
    controller: str,
    trajectory: str,
    gusts: str,
    seconds: float,
    seed: int,
    robust: bool,
    nav: str,
    mass_scale: float = 1.0,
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
        controller,
        shape,
        resolve_gust_profile(gusts),
        gusts,
        seconds,
        seed=seed,
        robust=robust,
        mass_scale=mass_scale,
        nav=nav,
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
    sim_params = with_params(
        SimParams(), {SEED_PARAM: LOCKSTEP_SEED, "SIM_STALL_MS": LOCKSTEP_STALL_MS}
    )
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
        gcs.wait_vehicle(60.0)  # the FCU process imports numpy and scipy: slow on a busy CPU
        # the simulator pauses between the chunks below and while the ground station waits
        # for the pre-arm checks: the FCU must not take the pause for a lost simulator
        for name, value in LOCKSTEP_WATCHES.items():
            set_param(gcs, name, value)
        upload_mission(gcs, _mission_items())
        stop_at = _give_up_after(120.0)
        for chunk_end in (*range(400, LOCKSTEP_START_STEP, 400), LOCKSTEP_START_STEP):
            server.run(stop_at, max_steps=chunk_end)
            gcs.receive(0.0)  # heartbeats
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


def reference() -> dict[str, object]:
    return json.loads(REFERENCE_PATH.read_text())


def first_difference(got: FlightDigest, want: dict[str, object]) -> str:
    pairs = zip(got.checkpoints, want["checkpoints"])  # type: ignore[call-overload]
    first = next((i for i, (a, b) in enumerate(pairs) if a != b), None)
    if first is None:
        return f"{got.steps} steps vs {want['steps']} recorded"
    return (
        f"first differing window: steps {first * CHECKPOINT_STEPS}-{(first + 1) * CHECKPOINT_STEPS}"
    )


def largest_deviation(got: FlightDigest, want: dict[str, object]) -> tuple[float, int, int]:
    """The largest scaled difference of a sampled value, with its sample and column."""
    rows = want["samples"]
    assert len(got.samples) == len(rows), (  # type: ignore[arg-type]
        f"{len(got.samples)} sampled rows vs {len(rows)} recorded"  # type: ignore[arg-type]
    )
    worst = (0.0, -1, -1)
    for i, (a_row, b_row) in enumerate(zip(got.samples, rows)):  # type: ignore[call-overload]
        for j, (a, b) in enumerate(zip(a_row, b_row)):
            d = abs(a - b) / max(1.0, abs(b))
            if not d <= worst[0]:  # a NaN is the worst of all
                worst = (d if math.isfinite(d) else math.inf, i, j)
    return worst


def assert_matches_reference(name: str, got: FlightDigest, tolerance: float = TOLERANCE) -> None:
    """Bit for bit where this machine computes as the recording one did, else within
    ``tolerance``."""
    recorded = reference()
    want = recorded["flights"][name]  # type: ignore[index]
    here = numeric_fingerprint()
    if here == recorded["fingerprint"]:
        assert got.sha256 == want["sha256"], (
            f"{name}: not bit-identical to the recorded flight on a machine that computes as the"
            f" recording one did ({first_difference(got, want)}); fingerprint {here}"
        )
        return
    deviation, row, column = largest_deviation(got, want)
    assert deviation <= tolerance, (
        f"{name}: sampled value {column} of row {row} (step {(row + 1) * SAMPLE_STEPS}) is"
        f" {deviation:.3g} (scaled) from the recorded flight, over the cross-machine tolerance"
        f" {tolerance:g}; here {here}, recorded on {recorded['fingerprint']}"
    )


@pytest.mark.parametrize("case", IN_PROCESS_CASES, ids=[c[0] for c in IN_PROCESS_CASES])
def test_in_process_flight_is_reproducible(case: tuple) -> None:
    name, *args = case
    first, second = in_process_digest(*args), in_process_digest(*args)
    assert first.sha256 == second.sha256, (
        f"{name}: two flights of the same seed in one run differ"
        f" ({first_difference(first, second.to_json())})"
    )
    assert_matches_reference(name, first)


def test_lockstep_flight_is_reproducible(tmp_path: Path) -> None:
    first = lockstep_digest(tmp_path / "first.mcap")
    second = lockstep_digest(tmp_path / "second.mcap")
    assert first.sha256 == second.sha256, (
        f"two lockstep flights of the same seed in one run differ"
        f" ({first_difference(first, second.to_json())})"
    )
    assert_matches_reference(LOCKSTEP_NAME, first, LOCKSTEP_TOLERANCE)


ONE_PPM_CASES = ["feso_figure8_S2", "feso_figure8_S2_ekf"]


@pytest.mark.parametrize("name", ONE_PPM_CASES)
def test_the_tolerance_sees_a_one_ppm_change(name: str) -> None:
    """A change to what is computed, however small, is outside the cross-machine tolerance:
    the FESO figure-eight, on the ideal navigation and on the estimator, with the true mass
    1 ppm heavier than the nominal one."""
    _, *args = next(case for case in IN_PROCESS_CASES if case[0] == name)
    changed = in_process_digest(*args, mass_scale=1.0 + 1e-6)
    deviation, _, _ = largest_deviation(changed, reference()["flights"][name])  # type: ignore[index]
    assert deviation > 10 * TOLERANCE, (
        f"a 1 ppm mass change moved {name} by only {deviation:.3g} (scaled), within"
        f" 10 x the tolerance {TOLERANCE:g}: the tolerance would hide real changes"
    )


def test_the_fingerprint_follows_numpys_disabled_features() -> None:
    """The reduced-feature run of CI computes with other kernels and must be seen as another
    machine (so it checks the tolerance path, not the bit-exact one)."""
    disabled = set(os.environ.get("NPY_DISABLE_CPU_FEATURES", "").replace(",", " ").split())
    found = set(numeric_fingerprint()["numpy_simd"])  # type: ignore[arg-type]
    assert not disabled & found, f"numpy still dispatches to {sorted(disabled & found)}"


def record() -> None:
    flights: dict[str, object] = {}
    for name, *args in IN_PROCESS_CASES:
        flights[name] = in_process_digest(*args).to_json()
    scratch = ROOT / "runs" / "reference_flight_record.mcap"
    scratch.parent.mkdir(exist_ok=True)
    scratch.unlink(missing_ok=True)
    flights[LOCKSTEP_NAME] = lockstep_digest(scratch).to_json()
    scratch.unlink(missing_ok=True)
    REFERENCE_PATH.parent.mkdir(exist_ok=True)
    REFERENCE_PATH.write_text(
        json.dumps({"fingerprint": numeric_fingerprint(), "flights": flights}, indent=1) + "\n"
    )
    print(f"recorded {len(flights)} flights in {REFERENCE_PATH}")


def compare() -> None:
    """Print how far this machine's flights are from the recorded ones (the spread figure)."""
    recorded = reference()
    print(f"here:     {numeric_fingerprint()}\nrecorded: {recorded['fingerprint']}")
    for name, *args in IN_PROCESS_CASES:
        got = in_process_digest(*args)
        want = recorded["flights"][name]  # type: ignore[index]
        same = "bit-identical" if got.sha256 == want["sha256"] else "differs"
        print(f"{name:26s} {same:13s} largest deviation {largest_deviation(got, want)[0]:.3g}")
    scratch = ROOT / "runs" / "reference_flight_compare.mcap"
    scratch.parent.mkdir(exist_ok=True)
    scratch.unlink(missing_ok=True)
    got = lockstep_digest(scratch)
    scratch.unlink(missing_ok=True)
    want = recorded["flights"][LOCKSTEP_NAME]  # type: ignore[index]
    same = "bit-identical" if got.sha256 == want["sha256"] else "differs"
    print(f"{LOCKSTEP_NAME:26s} {same:13s} largest deviation {largest_deviation(got, want)[0]:.3g}")


if __name__ == "__main__":
    if sys.argv[1:] == ["--record"]:
        record()
    elif sys.argv[1:] == ["--compare"]:
        compare()
    else:
        raise SystemExit("usage: python tests/sitl/flight/test_determinism.py --record | --compare")
