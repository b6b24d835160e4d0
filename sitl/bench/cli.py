"""``mars-sitl bench``: every step of the lockstep loop against its floor, in one run.

Figures, all measured in the same run on this machine (shared machines are noisy, so each
lockstep figure is given as a ratio to the floor measured minutes before it):

- the floor (sitl/bench/floor.py): two processes exchanging one step's frames with pymavlink's
  stock codec and blocking sockets, no simulation, no control; and the same exchange waiting
  as the stack waits (sim_bridge/wire/lockstep_wait.py), for comparison;
- lockstep SITL (``mars-sitl run --speed max`` at 400 Hz, gusts S2): the bundled survey
  mission flown from the ground station for 60 s of flight, with the MCAP log off and on;
- the in-process runner (``mars-sitl simulate``) on the same mission's trajectory for 60 s;
- per-component costs in microseconds per step, from the sections both SITL processes time
  (sim_bridge/common/step_costs.py) and, for the gusts alone, from the in-process runner's loop;
- the navigation estimator's cost per step over a recorded 30 s flight, next to the FESO
  controller's update on the same flight (sitl/bench/estimator_cost.py).

Every wait is bounded; a run that does not finish is an error naming what did not come.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from gcs.commands import start_mission
from gcs.fly import DEFAULT_MISSION_PATH
from gcs.link import GcsError, GcsLink
from gcs.mission_client import upload_mission
from gcs.mission_files import load_mission_file
from sim_bridge.common.step_costs import TURN_AROUND, parse_line
from sim_bridge.environment.gust_profile import resolve_gust_profile
from sim_bridge.environment.gusts import GustModel
from sim_bridge.wire.ports import free_udp_ports
from sitl.bench import estimator_cost
from sitl.bench.floor import RATE_HZ, FloorFigure, ping_pong
from sitl.launch_plan import add_run_arguments, launch_plan
from sitl.launcher import LaunchError, sitl_children
from sitl.simulation import SimulationConfig, simulate
from sitl.trajectory_files import resolve_trajectory

GUSTS = "S2_moderate"
SEED = 1
FLIGHT_S = 60.0  # the 60 s mission: the survey's first minute of flight
TRAJECTORY = "jezero_survey"  # the survey as the in-process runner flies it
FLOOR_STEPS = 8000
TARGETS = {  # issue 7
    "log_on_ratio_min": 0.60,
    "log_on_rtf_min": 8.0,
    "log_off_ratio_min": 0.80,
    "in_process_rtf_min": 30.0,
}
_FLIGHT_LINE = re.compile(r"in flight ([\d.]+) s simulated at ([\d.]+)x")
_WAITING_LINE = re.compile(r"^(fcu|sim_bridge): waiting: (.*)$")
_WALL_TIMEOUT_S = 300.0


class BenchError(Exception):
    """A benchmark run that could not be completed; the message says why."""


@dataclass(frozen=True, slots=True)
class LockstepFigure:
    label: str
    flight_s: float
    real_time_factor: float
    sim_costs_us: dict[str, float]
    fcu_costs_us: dict[str, float]
    waiting: dict[str, str]  # per process: its waits, and how many a spin answered

    @property
    def steps_per_s(self) -> float:
        return self.real_time_factor * RATE_HZ


def add_bench_parser(sub: argparse._SubParsersAction) -> None:
    bench = sub.add_parser(
        "bench",
        help="benchmark: lockstep SITL and the in-process runner against the floor",
        description="Measure the floor (a bare two-process MAVLink ping-pong), lockstep SITL "
        "with the log off and on, the in-process runner and the cost of each component per "
        "step, in one run.",
    )
    bench.add_argument("--json", type=Path, default=None, help="also write the figures here")
    bench.add_argument(
        "--repeat", type=int, default=1, choices=range(1, 6), help="lockstep runs each (best)"
    )


def lockstep_flight(label: str, log_dir: Path | None) -> LockstepFigure:
    """Fly the survey for FLIGHT_S of flight at ``--speed max``; the processes' own figures."""
    sim, gcs_bind, api_bind, gcs_remote, api_remote = free_udp_ports(5)
    argv = [
        "--speed=max",
        f"--gusts={GUSTS}",
        f"--seed={SEED}",
        f"--sim-port={sim}",
        f"--gcs-bind-port={gcs_bind}",
        f"--api-bind-port={api_bind}",
        f"--gcs-port={gcs_remote}",
        f"--api-port={api_remote}",
        *(["--no-log"] if log_dir is None else [f"--log-dir={log_dir}"]),
    ]
    parser = argparse.ArgumentParser(prog="mars-sitl bench")
    add_run_arguments(parser)
    plan = launch_plan(parser.parse_args(argv))
    mission = load_mission_file(DEFAULT_MISSION_PATH)
    url = f"udpin:127.0.0.1:{api_remote}"
    with (
        sitl_children(plan.sim_args, plan.fcu_args) as (sim_child, fcu_child),
        GcsLink(url, target_system=plan.sysid) as link,
    ):
        link.wait_vehicle(20.0)
        upload_mission(link, mission.items)
        link.wait_armable()
        start_mission(link)
        _follow(link, FLIGHT_S)
    lines = sim_child.lines + fcu_child.lines
    flight = next((m for m in map(_FLIGHT_LINE.search, lines) if m), None)
    costs = {who: items for who, _, items in filter(None, map(parse_line, lines))}
    if flight is None or "sim_bridge" not in costs or "fcu" not in costs:
        raise BenchError(f"{label}: the processes printed no speed figures: {lines[-6:]}")
    waiting = {m[1]: m[2] for m in map(_WAITING_LINE.match, lines) if m}
    return LockstepFigure(
        label, float(flight[1]), float(flight[2]), costs["sim_bridge"], costs["fcu"], waiting
    )


def _follow(link: GcsLink, flight_s: float) -> None:
    """Until the vehicle's clock has run ``flight_s`` past the mission start."""
    start_ms = None
    deadline = time.monotonic() + _WALL_TIMEOUT_S
    while time.monotonic() < deadline:
        msg = link.receive(1.0)
        boot_ms = getattr(msg, "time_boot_ms", None)
        if boot_ms is None:
            continue
        start_ms = boot_ms if start_ms is None else start_ms
        if boot_ms - start_ms >= flight_s * 1e3:
            return
    raise BenchError(
        f"the flight did not reach {flight_s:g} s within {_WALL_TIMEOUT_S:g} s of wall time"
    )


@dataclass(frozen=True, slots=True)
class InProcessFigure:
    real_time_factor: float
    controller_us: float
    loop_us: float
    gusts_us: float


def in_process() -> InProcessFigure:
    profile = resolve_gust_profile(GUSTS)
    config = SimulationConfig(
        "feso", resolve_trajectory(TRAJECTORY), profile, GUSTS, FLIGHT_S, RATE_HZ, SEED
    )
    report = simulate(config)
    # the gusts alone: the same model stepped along the same number of steps
    gusts = GustModel(profile, 1.0 / RATE_HZ, np.random.default_rng(SEED))
    steps = report.steps
    t0 = time.perf_counter()
    for k in range(steps):
        gusts.wind_at(k / RATE_HZ, (0.0, 0.0, 3.0))
    gusts_us = 1e6 * (time.perf_counter() - t0) / steps
    return InProcessFigure(
        report.real_time_factor,
        report.controller_us_per_step,
        1e6 * report.wall_time_s / steps,
        gusts_us,
    )


def components(figure: LockstepFigure, gusts_us: float) -> dict[str, float]:
    """The issue's components, microseconds per step, from both processes' sections."""
    sim, fcu = figure.sim_costs_us, figure.fcu_costs_us
    return {
        "plant (simulator)": sim.get("plant", 0.0),
        "gusts (in-process model)": gusts_us,
        "gusts, navigation error and IMU (simulator)": sim.get("gusts+navigation+IMU", 0.0),
        "controller (FCU)": fcu.get("controller", 0.0),
        "navigator and mission (FCU)": fcu.get("navigator", 0.0),
        "MAVLink pack (both)": sim.get("MAVLink pack", 0.0) + fcu.get("MAVLink pack", 0.0),
        "ground truth frames, packed and sent after the step's (simulator)": sim.get(
            "ground truth", 0.0
        ),
        "MAVLink parse (both)": sim.get("MAVLink parse", 0.0) + fcu.get("MAVLink parse", 0.0),
        "UDP send (both)": sim.get("send", 0.0) + fcu.get("send", 0.0),
        "routing and telemetry (FCU)": fcu.get("routing", 0.0) + fcu.get("telemetry", 0.0),
        "logging (FCU)": fcu.get("logging", 0.0),
        "simulator waiting for the FCU": sim.get("waiting for the FCU", 0.0),
        "FCU waiting for the simulator (and ground links)": fcu.get("waiting", 0.0),
        **critical_path(fcu, sim),
    }


def critical_path(fcu: dict[str, float], sim: dict[str, float]) -> dict[str, float]:
    """The lockstep's critical path per step (us): the FCU's turn-around (a step's frame in,
    its answer out), the simulator's (the answer in, the next step out), and the rest of the
    step, the FCU's loop time less the two: the UDP hops plus whichever side's work besides
    its turn-around (the FCU's logging, the simulator's ground truth) outlasts the other's."""
    step_us = sum(us for name, us in fcu.items() if name != TURN_AROUND)
    fcu_turn, sim_turn = fcu.get(TURN_AROUND, 0.0), sim.get(TURN_AROUND, 0.0)
    return {
        "critical path: FCU, step in to answer out": fcu_turn,
        "critical path: simulator, answer in to next step out": sim_turn,
        "critical path: the rest of the FCU's loop per step": step_us - fcu_turn - sim_turn,
    }


def run_bench(args: argparse.Namespace) -> int:
    say = print
    try:
        say("mars-sitl bench: 400 Hz, gusts S2_moderate, the survey's first 60 s of flight")
        floor = ping_pong(FLOOR_STEPS)
        spin_floor = ping_pong(FLOOR_STEPS, spin=True)
        say(_floor_line("floor, pymavlink codec, blocking sockets", floor))
        say(_floor_line("floor, pymavlink codec, the stack's waiting", spin_floor))
        runs: dict[str, list[LockstepFigure]] = {"log off": [], "log on": []}
        with tempfile.TemporaryDirectory(prefix="mars-sitl-bench-") as scratch:
            for _ in range(args.repeat):  # alternately, so that machine noise hits both alike
                runs["log off"].append(lockstep_flight("log off", None))
                runs["log on"].append(lockstep_flight("log on", Path(scratch)))
        best = {k: max(v, key=lambda f: f.real_time_factor) for k, v in runs.items()}
        floor_after = ping_pong(FLOOR_STEPS)
        say(_floor_line("floor again, after the flights", floor_after))
        floor_rtf = (floor.real_time_factor + floor_after.real_time_factor) / 2
        for label, fig in best.items():
            say(
                f"lockstep SITL, {label:<7}  {fig.steps_per_s:8.0f} steps/s"
                f"  {fig.real_time_factor:6.2f}x real time"
                f"  {fig.real_time_factor / floor_rtf:6.0%} of the floor"
                f"  ({fig.flight_s:.1f} s of flight)"
            )
            for who, text in sorted(fig.waiting.items()):
                say(f"  {who} waiting: {text}")
        fast = in_process()
        say(
            f"in-process runner (feso)  {fast.real_time_factor * RATE_HZ:8.0f} steps/s"
            f"  {fast.real_time_factor:6.2f}x real time  ({fast.loop_us:.1f} us per step,"
            f" controller {fast.controller_us:.1f} us)"
        )
        nav = estimator_cost.measure()
        say(
            f"navigation estimator        {nav.estimator_us:8.1f} us per step"
            f"  ({nav.ratio:.2f}x the FESO update's {nav.controller_us:.1f} us, recorded"
            f" {nav.steps / RATE_HZ:g} s flight)"
        )
        parts = components(best["log on"], fast.gusts_us)
        say("per step, lockstep with the log on (us):")
        for name, us in parts.items():
            say(f"  {name:<50} {us:7.1f}")
        checks = _targets(best, floor_rtf, fast.real_time_factor)
        for text, ok in checks:
            say(f"target {'met' if ok else 'MISSED'}: {text}")
    except (BenchError, LaunchError, GcsError, OSError, TimeoutError) as exc:
        print(f"mars-sitl bench: {exc}", file=sys.stderr)
        return 1
    if args.json is not None:
        figures = {
            "rate_hz": RATE_HZ,
            "floor": _floor_json(floor),
            "floor_after": _floor_json(floor_after),
            "floor_spin_wait": _floor_json(spin_floor),
            "lockstep": {
                label: {
                    **asdict(fig),
                    "steps_per_s": fig.steps_per_s,
                    "ratio_to_floor": fig.real_time_factor / floor_rtf,
                }
                for label, fig in best.items()
            },
            "in_process": {**asdict(fast), "steps_per_s": fast.real_time_factor * RATE_HZ},
            "components_us_per_step": parts,
            "estimator_us_per_step": {**asdict(nav), "ratio_to_controller": nav.ratio},
            "targets": {text: ok for text, ok in checks},
        }
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
        say(f"figures written to {args.json}")
    return 0 if all(ok for _, ok in checks) else 4


def _targets(
    best: dict[str, LockstepFigure], floor_rtf: float, in_process_rtf: float
) -> list[tuple[str, bool]]:
    on, off = best["log on"].real_time_factor, best["log off"].real_time_factor
    t = TARGETS
    return [
        (f"log on >= {t['log_on_ratio_min']:.0%} of the floor",
         on >= t["log_on_ratio_min"] * floor_rtf),
        (f"log on >= {t['log_on_rtf_min']:g}x real time", on >= t["log_on_rtf_min"]),
        (f"log off >= {t['log_off_ratio_min']:.0%} of the floor",
         off >= t["log_off_ratio_min"] * floor_rtf),
        (f"in-process >= {t['in_process_rtf_min']:g}x real time",
         in_process_rtf >= t["in_process_rtf_min"]),
    ]  # fmt: skip


def _floor_line(label: str, fig: FloorFigure) -> str:
    return (
        f"{label:<46} {fig.steps_per_s:8.0f} steps/s  {fig.real_time_factor:6.2f}x real time"
        f"  ({1e6 / fig.steps_per_s:.0f} us per step)"
    )


def _floor_json(fig: FloorFigure) -> dict[str, float]:
    return {**asdict(fig), "steps_per_s": fig.steps_per_s, "real_time_factor": fig.real_time_factor}
