"""The ``mars-sitl`` command line.

Every command prints one clear sentence and exits non-zero on bad input, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from fcu.controllers import CONTROLLERS
from fcu.flight_log import FlightLog
from fcu.launcher import LaunchError, run_sitl
from fcu.simulation import SimulationConfig, SimulationReport, simulate
from fcu.trajectory import TrajectoryError, resolve_trajectory
from logs.recorder import Recorder
from logs.run_metadata import run_metadata
from sim_bridge.gust_profile import GustProfile, GustProfileError, resolve_gust_profile
from sim_bridge.ports import VehiclePorts, instance_ports
from sim_bridge.speed_factor import parse_speed

DEFAULT_GUSTS = "S2_moderate"
EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3
EXIT_LAUNCH_FAILED = 1


class CliError(Exception):
    """A user error: printed as one sentence, exit code 2."""


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text!r}")
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"the seed must be >= 0, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mars-sitl",
        description="Software-in-the-loop flight stack for a Mars coaxial-rotor helicopter.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser(
        "simulate",
        help="fly a reference in one process (plant, gusts and controller, no MAVLink)",
        description="Fly a reference trajectory in one process and print the tracking report.",
    )
    sim.add_argument("--controller", choices=CONTROLLERS, default="feso")
    sim.add_argument(
        "--gusts",
        default=DEFAULT_GUSTS,
        help="gust profile: a JSON file, a bundled name (S1_light, S2_moderate, S3_severe) "
        f"or 'calm' (default {DEFAULT_GUSTS})",
    )
    sim.add_argument(
        "--trajectory",
        default="figure8",
        help="'figure8' (the benchmark lemniscate), a bundled name (jezero_survey) or a "
        "mars-trajectory JSON file",
    )
    sim.add_argument(
        "--duration",
        type=_positive_float,
        default=None,
        help="simulated seconds (default: 60 for figure8, else the trajectory's end)",
    )
    sim.add_argument("--rate", type=_positive_float, default=400.0, help="step rate in Hz")
    sim.add_argument(
        "--seed",
        type=_seed,
        default=None,
        help="random seed (default: the gust profile's own seed, else 0)",
    )
    sim.add_argument(
        "--robust",
        action="store_true",
        help="robustness case: 20 ms actuator lag, +50 %% rotational damping, "
        "1 cm smooth navigation error",
    )
    sim.add_argument("--report", type=Path, default=None, help="also write the report as JSON")
    add_log_arguments(sim)
    add_run_parser(sub)
    return parser


def _whole_number_in(low: int, high: int, what: str) -> Callable[[str], int]:
    """An argparse type for a whole number in [low, high], named ``what`` in the error."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{what} must be {low}..{high}, got {value}")
        return value

    return parse


_port = _whole_number_in(1, 65535, "a UDP port")
_instance = _whole_number_in(0, 99, "the instance")
_sysid = _whole_number_in(1, 255, "a system id")


def add_run_parser(sub: argparse._SubParsersAction) -> None:
    run = sub.add_parser(
        "run",
        help="start the simulator and the FCU as two processes talking MAVLink (SITL)",
        description="Start SITL: the simulator (HIL server) and the FCU, in lockstep over UDP.",
    )
    run.add_argument("--speed", type=parse_speed, default=1.0, help="1 (real time), k or max")
    run.add_argument("--rate", type=_positive_float, default=400.0, help="step rate in Hz")
    run.add_argument("--instance", type=_instance, default=0, help="shifts every port by i")
    run.add_argument("--controller", choices=CONTROLLERS, default="feso")
    run.add_argument("--gusts", default="calm", help="gust profile: file, bundled name or calm")
    run.add_argument("--seed", type=_seed, default=0)
    run.add_argument(
        "--duration", type=_positive_float, default=None, help="simulated seconds, then stop"
    )
    run.add_argument("--gcs-port", type=_port, default=None, help="GCS link sends here (14550)")
    run.add_argument("--api-port", type=_port, default=None, help="API link sends here")
    run.add_argument("--sysid", type=_sysid, default=None, help="system id (default 1+instance)")
    run.add_argument("--sim-port", type=_port, default=None, help="HIL port (4560+instance)")
    run.add_argument("--gcs-bind-port", type=_port, default=None, help="default 18570+instance")
    run.add_argument("--api-bind-port", type=_port, default=None, help="default 14580+instance")
    run.add_argument(
        "--truth-csv", type=Path, default=None, help="simulator writes the ground truth here"
    )
    add_log_arguments(run)


def add_log_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--log-dir", type=Path, default=Path("runs"), help="MCAP logs go here (default runs/)"
    )
    parser.add_argument("--no-log", action="store_true", help="write no log (for benchmarks)")


def new_log_path(log_dir: Path, kind: str, controller: str, seed: int) -> Path:
    """A fresh file name in ``log_dir``: wall-clock start, what flew, the seed."""
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    base = f"{kind}-{stamp}-{controller}-seed{seed}"
    for n in range(1, 1000):  # bounded: a thousand runs in one second is not a real case
        path = log_dir / (base + ("" if n == 1 else f"-{n}") + ".mcap")
        if not path.exists():
            return path
    raise CliError(f"too many logs named {base} in {log_dir}")


def format_report(report: SimulationReport) -> str:
    def mm(v: float) -> str:
        return f"{1e3 * v:9.2f} mm"

    def pct(v: float | None) -> str:
        return "      n/a" if v is None else f"{100 * v:9.3f} %"

    lines = [
        f"mars-sitl simulate: {report.controller} on gusts '{report.gust_profile}'"
        f"{' (robust case)' if report.robust else ''}, seed {report.seed}",
        f"  flight            {report.sim_time_s:9.2f} s at {report.rate_hz:g} Hz"
        f" ({report.steps} steps){'  DIVERGED' if report.diverged else ''}",
        f"  RMSE 3D           {mm(report.rmse_m)}",
        f"  RMSE xy / z       {mm(report.rmse_xy_m)} / {1e3 * report.rmse_z_m:.2f} mm",
        f"  max error         {mm(report.max_error_m)}",
        f"  w_xy estimate err {pct(report.disturbance_estimate_rel_rmse)} of RMS true disturbance",
        f"  w_z estimate err  {pct(report.disturbance_estimate_rel_rmse_z)}",
        f"  actuator activity {report.actuator_activity_rad_s2:9.4f} rad/s^2 per step (u2, u3)",
        f"  saturated steps   {report.saturated_steps:9d}",
        f"  controller        {report.controller_us_per_step:9.1f} us per step",
        f"  wall time         {report.wall_time_s:9.2f} s"
        f" ({report.real_time_factor:.1f}x real time)",
    ]
    return "\n".join(lines)


def run_simulate(args: argparse.Namespace) -> int:
    try:
        profile = resolve_gust_profile(args.gusts)
        trajectory = resolve_trajectory(args.trajectory)
    except (GustProfileError, TrajectoryError) as exc:
        raise CliError(str(exc)) from None
    seed = args.seed if args.seed is not None else (profile.seed or 0)
    duration = args.duration
    if duration is None:
        duration = 60.0 if args.trajectory == "figure8" else trajectory.duration_s
    config = SimulationConfig(
        controller=args.controller,
        trajectory=trajectory,
        gust_profile=profile,
        gust_profile_name=args.gusts,
        duration_s=duration,
        rate_hz=args.rate,
        seed=seed,
        robust=args.robust,
    )
    flight_log = None
    log_path = None
    if not args.no_log:
        log_path = new_log_path(args.log_dir, "simulate", args.controller, seed)
        flight_log = open_simulate_log(log_path, config, profile)
    try:
        report = simulate(config, flight_log)
    finally:
        if flight_log is not None:
            flight_log.close()
    print(format_report(report))
    if log_path is not None:
        print(f"  log               {log_path}")
    if args.report is not None:
        try:
            args.report.write_text(json.dumps(report.to_json(), indent=2, allow_nan=False) + "\n")
        except (OSError, ValueError) as exc:
            raise CliError(f"cannot write the report to {args.report}: {exc}") from None
        print(f"  report written to {args.report}")
    return EXIT_DIVERGED if report.diverged else 0


def open_simulate_log(path: Path, config: SimulationConfig, profile: GustProfile) -> FlightLog:
    """The in-process run's MCAP log, with its configuration and gust profile."""
    run = {
        "recorded_by": "simulate",
        "controller": config.controller,
        "rate_hz": f"{config.rate_hz:g}",
        "dt_s": repr(1.0 / config.rate_hz),
        "seed": str(config.seed),
        "gusts": config.gust_profile_name,
        "robust": str(config.robust).lower(),
        "duration_s": f"{config.duration_s:g}",
    }
    try:
        recorder = Recorder(path, metadata=run_metadata(run))
    except OSError as exc:
        raise CliError(f"cannot write the log {path}: {exc.strerror or exc}") from None
    flight_log = FlightLog(recorder, udp_ports={})
    flight_log.attach("gust_profile.json", profile.to_json().encode(), "application/json")
    return flight_log


@dataclass(frozen=True, slots=True)
class LaunchPlan:
    """The two child command lines of ``mars-sitl run`` and the banner it prints."""

    ports: VehiclePorts
    sysid: int
    log_path: Path | None
    sim_args: tuple[str, ...]
    fcu_args: tuple[str, ...]
    banner: str


def launch_plan(args: argparse.Namespace) -> LaunchPlan:
    """Ports from ``--instance`` unless given one by one; the children get them explicitly."""
    i = args.instance
    defaults = instance_ports(i)
    ports = VehiclePorts(
        sim=args.sim_port if args.sim_port is not None else defaults.sim,
        gcs_bind=args.gcs_bind_port if args.gcs_bind_port is not None else defaults.gcs_bind,
        gcs_remote=args.gcs_port if args.gcs_port is not None else defaults.gcs_remote,
        api_bind=args.api_bind_port if args.api_bind_port is not None else defaults.api_bind,
        api_remote=args.api_port if args.api_port is not None else defaults.api_remote,
    )
    sysid = args.sysid if args.sysid is not None else 1 + i
    speed = "max" if args.speed is None else f"{args.speed:g}"
    sim_args = [
        f"--sysid={sysid}",
        f"--speed={speed}",
        f"--rate={args.rate:g}",
        f"--gusts={args.gusts}",
        f"--seed={args.seed}",
        f"--port={ports.sim}",
    ]
    if args.truth_csv is not None:
        sim_args.append(f"--truth-csv={args.truth_csv}")
    if args.duration is not None:
        sim_args.append(f"--max-steps={round(args.duration * args.rate)}")
    log_path = None
    if not args.no_log:
        log_path = new_log_path(args.log_dir, "sitl", args.controller, args.seed)
        sim_args.append("--send-truth")
    fcu_args = [
        f"--sysid={sysid}",
        f"--rate={args.rate:g}",
        f"--controller={args.controller}",
        f"--sim-port={ports.sim}",
        f"--gcs-bind-port={ports.gcs_bind}",
        f"--gcs-port={ports.gcs_remote}",
        f"--api-bind-port={ports.api_bind}",
        f"--api-port={ports.api_remote}",
    ]
    if log_path is not None:
        fcu_args += [
            f"--log={log_path}",
            f"--seed={args.seed}",
            f"--gusts={args.gusts}",
            f"--speed={speed}",
        ]
    banner = (
        f"mars-sitl: vehicle {sysid} (instance {i}), {args.controller}, speed {speed},"
        f" {args.rate:g} Hz\n"
        f"  GCS link  udp 127.0.0.1:{ports.gcs_bind} -> 127.0.0.1:{ports.gcs_remote}\n"
        f"  API link  udp 127.0.0.1:{ports.api_bind} -> 127.0.0.1:{ports.api_remote}\n"
        f"  simulator udp 127.0.0.1:{ports.sim} (HIL lockstep)\n"
        f"  log       {log_path if log_path is not None else 'off (--no-log)'}"
    )
    return LaunchPlan(ports, sysid, log_path, tuple(sim_args), tuple(fcu_args), banner)


def run_sitl_command(args: argparse.Namespace) -> int:
    try:
        resolve_gust_profile(args.gusts)  # refuse a bad profile before starting anything
    except GustProfileError as exc:
        raise CliError(str(exc)) from None
    plan = launch_plan(args)
    try:
        return run_sitl(plan.sim_args, plan.fcu_args, plan.banner)
    except LaunchError as exc:
        print(f"mars-sitl: {exc}", file=sys.stderr)
        return EXIT_LAUNCH_FAILED


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == "simulate":
            return run_simulate(args)
        if args.command == "run":
            return run_sitl_command(args)
    except CliError as exc:
        print(f"mars-sitl: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("mars-sitl: interrupted", file=sys.stderr)
        return 130
    return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
