"""The ``mars-sitl`` command line.

Every command prints one clear sentence and exits non-zero on bad input, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from fcu.control.controllers import CONTROLLERS
from fcu.estimation.onboard import NAV_SOURCES
from fcu.telemetry.flight_log import FlightLog
from gcs.fly import DEFAULT_FLIGHT_TIMEOUT_S, DEFAULT_MISSION_PATH, fly_mission
from gcs.link import GcsError, GcsLink
from gcs.mission_files import MissionFile, MissionFileError, check_mission, load_mission_file
from logs.reader import LogError, open_log
from logs.recorder import Recorder
from logs.run_metadata import run_metadata
from sim_bridge import arg_types
from sim_bridge.environment.gust_profile import (
    BUNDLED_PROFILES,
    CALM_NAMES,
    GustProfile,
    GustProfileError,
    bundled_profile_path,
    resolve_gust_profile,
)
from sim_bridge.wire.signing import SigningKeyError, load_key_file
from sitl.bench import cli as bench_cli
from sitl.fly_report import fly_report, format_fly_report
from sitl.launch_plan import (
    CliError,
    LaunchPlan,
    add_log_arguments,
    add_run_arguments,
    add_sitl_arguments,
    launch_plan,
    new_log_path,
    sim_param_values,
)
from sitl.launcher import (
    STOP_EXIT_CODES,
    LaunchError,
    StopRequested,
    death_sentence,
    run_sitl,
    sitl_children,
    stop_on_sigterm,
)
from sitl.simulation import SimulationConfig, SimulationReport, simulate
from sitl.sweep import cli as sweep_cli
from sitl.sweep.campaign import MAX_DRAWS, CampaignError, draw_run, flight_config, load_campaign
from sitl.trajectory_files import TrajectoryError, resolve_trajectory

DEFAULT_GUSTS = "S2_moderate"
EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3
EXIT_LAUNCH_FAILED = 1
EXIT_MISSION_FAILED = 4
EXIT_LOG_UNREADABLE = 5  # flown, but the log could not be read for the report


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
        default=None,
        help="gust profile: a JSON file, a bundled name (S1_light, S2_moderate, S3_severe) "
        f"or 'calm' (default {DEFAULT_GUSTS})",
    )
    sim.add_argument(
        "--trajectory",
        default=None,
        help="'figure8' (the benchmark lemniscate), a bundled name (jezero_survey) or a "
        "mars-trajectory JSON file",
    )
    sim.add_argument(
        "--duration",
        type=arg_types.positive_float,
        default=None,
        help="simulated seconds (default: 60 for figure8, else the trajectory's end)",
    )
    sim.add_argument(
        "--rate", type=arg_types.positive_float, default=None, help="step rate in Hz (400)"
    )
    sim.add_argument(
        "--seed",
        type=arg_types.seed,
        default=None,
        help="random seed (default: the gust profile's own seed, else 0)",
    )
    sim.add_argument(
        "--robust",
        action="store_true",
        help="robustness case: 20 ms actuator lag, +50 %% rotational damping, "
        "1 cm smooth navigation error",
    )
    sim.add_argument(
        "--nav",
        choices=NAV_SOURCES,
        default="ideal",
        help="what the controller flies on: the simulator's navigation solution (ideal, the"
        " default, whose figure-eight tables stay comparable) or the FCU's estimator on the"
        " simulated IMU, rangefinder and visual odometry (ekf)",
    )
    sim.add_argument("--report", type=Path, default=None, help="also write the report as JSON")
    sim.add_argument(
        "--campaign",
        default=None,
        metavar="FILE",
        help="re-fly run --run N of a sweep campaign (its campaign.json): the draw's wind, "
        "gusts, seed and model errors replace --gusts, --trajectory, --duration, --rate, --seed",
    )
    sim.add_argument(
        "--run",
        type=arg_types.whole_number_in(0, MAX_DRAWS - 1, "--run"),
        default=None,
        metavar="N",
        help="the draw index of the campaign run to fly (with --campaign)",
    )
    add_log_arguments(sim)
    add_run_parser(sub)
    add_fly_parser(sub)
    sweep_cli.add_sweep_parser(sub)
    bench_cli.add_bench_parser(sub)
    return parser


def add_run_parser(sub: argparse._SubParsersAction) -> None:
    run = sub.add_parser(
        "run",
        help="start the simulator and the FCU as two processes talking MAVLink (SITL)",
        description="Start SITL: the simulator (HIL server) and the FCU, in lockstep over UDP.",
    )
    add_run_arguments(run)


def add_fly_parser(sub: argparse._SubParsersAction) -> None:
    fly = sub.add_parser(
        "fly",
        help="the main job: start SITL, fly a mission from the ground station, report",
        description="Start SITL, upload the gust profile and the mission over MAVLink, fly it "
        "to touchdown, then print the tracking report and write the log and its plot.",
    )
    fly.add_argument(
        "mission",
        nargs="?",
        type=Path,
        default=None,
        help="a .plan or QGC WPL 110 file (default: the bundled Jezero survey)",
    )
    add_sitl_arguments(fly, speed_default=None, gusts_default=DEFAULT_GUSTS)
    fly.add_argument("--report", type=Path, default=None, help="also write the report as JSON")
    fly.add_argument(
        "--flight-timeout",
        type=arg_types.positive_float,
        default=DEFAULT_FLIGHT_TIMEOUT_S,
        help=f"wall seconds for the whole flight (default {DEFAULT_FLIGHT_TIMEOUT_S:g})",
    )
    fly.add_argument(
        "--log-dir", type=Path, default=Path("runs"), help="MCAP log and plot go here (runs/)"
    )
    # fly always logs (its report is computed from the log) and stops when the vehicle is down
    fly.set_defaults(no_log=False, duration=None, truth_csv=None)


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
        f"  navigation        {mm(report.nav_rmse_m)} RMS vs truth ({report.nav}),"
        f" control {1e3 * report.control_rmse_m:.2f} mm RMS vs reference",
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


def simulate_config(args: argparse.Namespace) -> SimulationConfig:
    """The flight of ``simulate``'s options (a campaign run with ``--campaign``)."""
    if args.campaign is not None:
        return campaign_run_config(args)
    if args.run is not None:
        raise CliError("--run N needs --campaign FILE")
    gusts = args.gusts if args.gusts is not None else DEFAULT_GUSTS
    trajectory_name = args.trajectory if args.trajectory is not None else "figure8"
    try:
        profile = resolve_gust_profile(gusts)
        trajectory = resolve_trajectory(trajectory_name)
    except (GustProfileError, TrajectoryError) as exc:
        raise CliError(str(exc)) from None
    duration = args.duration
    if duration is None:
        duration = 60.0 if trajectory_name == "figure8" else trajectory.duration_s
    return SimulationConfig(
        controller=args.controller,
        trajectory=trajectory,
        gust_profile=profile,
        gust_profile_name=gusts,
        duration_s=duration,
        rate_hz=args.rate if args.rate is not None else 400.0,
        seed=args.seed if args.seed is not None else (profile.seed or 0),
        robust=args.robust,
        nav=args.nav,
    )


def campaign_run_config(args: argparse.Namespace) -> SimulationConfig:
    """Run ``--run`` of ``--campaign`` with ``--controller``, as the sweep flew it."""
    given = [
        f"--{name}"
        for name in ("gusts", "trajectory", "duration", "rate", "seed")
        if getattr(args, name) is not None
    ] + (["--robust"] if args.robust else [])
    if given:
        raise CliError(f"--campaign sets the flight: {', '.join(given)} cannot go with it")
    if args.run is None:
        raise CliError("--campaign FILE needs --run N (the draw index of the run)")
    try:
        campaign = load_campaign(args.campaign)
    except CampaignError as exc:
        raise CliError(str(exc)) from None
    if args.run >= campaign.draws:
        raise CliError(f"--run {args.run}: {args.campaign} has draws 0..{campaign.draws - 1} only")
    try:
        return flight_config(campaign, draw_run(campaign, args.run), args.controller)
    except TrajectoryError as exc:
        raise CliError(str(exc)) from None


def run_simulate(args: argparse.Namespace) -> int:
    config = simulate_config(args)
    profile, seed = config.gust_profile, config.seed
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
    if config.mass_scale != 1.0 or config.damping_scale != 1.0 or config.nav_sigma_m != 0.0:
        print(
            f"  model errors      mass x{config.mass_scale:.4f}, rotor damping"
            f" x{config.damping_scale:.4f}, navigation {1e3 * config.nav_sigma_m:.2f} mm sigma"
        )
    if config.nav_pos_noise_sigma_m != 0.0:
        print(f"  fix noise         {1e3 * config.nav_pos_noise_sigma_m:.2f} mm white per axis")
    if log_path is not None:
        print(f"  log               {log_path}")
    if args.report is not None:
        write_report(args.report, report.to_json())
    return EXIT_DIVERGED if report.diverged else 0


def write_report(path: Path, report: dict[str, object]) -> None:
    """The report as JSON (non-finite figures are already null)."""
    try:
        path.write_text(json.dumps(report, indent=2, allow_nan=False) + "\n")
    except (OSError, ValueError) as exc:
        raise CliError(f"cannot write the report to {path}: {exc}") from None
    print(f"  report written to {path}")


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
        "mass_scale": repr(config.mass_scale),
        "damping_scale": repr(config.damping_scale),
        "nav_sigma_m": repr(config.nav_sigma_m),
    }
    if config.nav_pos_noise_sigma_m != 0.0:  # a sweep draw's nav_white_sigma_m
        run["nav_pos_noise_sigma_m"] = repr(config.nav_pos_noise_sigma_m)
    try:
        recorder = Recorder(path, metadata=run_metadata(run))
    except OSError as exc:
        raise CliError(f"cannot write the log {path}: {exc.strerror or exc}") from None
    flight_log = FlightLog(recorder, udp_ports={})
    flight_log.attach("gust_profile.json", profile.to_json().encode(), "application/json")
    return flight_log


def signing_key(args: argparse.Namespace) -> bytes | None:
    """The ``--signing-key`` file's key (checked before anything starts), or None."""
    if args.signing_key is None:
        return None
    try:
        return load_key_file(
            args.signing_key, warn=lambda text: print(f"mars-sitl: {text}", file=sys.stderr)
        )
    except SigningKeyError as exc:
        raise CliError(str(exc)) from None


def run_sitl_command(args: argparse.Namespace) -> int:
    try:
        resolve_gust_profile(args.gusts)  # refuse a bad profile before starting anything
    except GustProfileError as exc:
        raise CliError(str(exc)) from None
    signing_key(args)  # a bad key file is refused here; the FCU reads the file itself
    plan = launch_plan(args)
    try:
        return run_sitl(plan.sim_args, plan.fcu_args, plan.banner)
    except LaunchError as exc:
        print(f"mars-sitl: {exc}", file=sys.stderr)
        return EXIT_LAUNCH_FAILED


def gust_file(arg: str) -> Path | None:
    """The file ``fly`` uploads for ``--gusts``: None for calm, the bundled file for a name."""
    resolve_gust_profile(arg)  # GustProfileError for anything that is not a valid profile
    if arg.strip().lower() in CALM_NAMES:
        return None
    if arg in BUNDLED_PROFILES:
        return bundled_profile_path(arg)
    return Path(arg)


def run_fly(args: argparse.Namespace) -> int:
    mission_path = args.mission if args.mission is not None else DEFAULT_MISSION_PATH
    try:
        mission = load_mission_file(mission_path)
        check_mission(mission, mission_path.name)
        gusts = gust_file(args.gusts)
    except (MissionFileError, GustProfileError) as exc:
        raise CliError(str(exc)) from None
    key = signing_key(args)
    plan = launch_plan(args, sim_gusts="calm")
    assert plan.log_path is not None  # fly always logs
    print(plan.banner, flush=True)
    try:
        with stop_on_sigterm():
            return fly_and_report(args, plan, mission, gusts, key)
    except (KeyboardInterrupt, StopRequested) as stop:
        # the children are stopped (sitl_children) and have closed the log
        what = "Ctrl-C" if isinstance(stop, KeyboardInterrupt) else "SIGTERM"
        print(f"mars-sitl: stopped by {what}; {log_state(plan.log_path)}", file=sys.stderr)
        return STOP_EXIT_CODES[type(stop)]


def fly_and_report(
    args: argparse.Namespace,
    plan: LaunchPlan,
    mission: MissionFile,
    gusts: Path | None,
    key: bytes | None,
) -> int:
    """``fly`` once its input is checked: SITL, the flight, the report."""
    assert plan.log_path is not None
    wall0 = time.perf_counter()
    try:
        with sitl_children(plan.sim_args, plan.fcu_args) as (sim, fcu):
            url = f"udpin:127.0.0.1:{plan.ports.api_remote}"
            with GcsLink(url, target_system=plan.sysid, signing_key=key) as link:
                outcome = fly_mission(
                    link,
                    mission,
                    gusts=gusts,
                    say=lambda text: print(f"  {text}", flush=True),
                    timeout_s=args.flight_timeout,
                    abort=lambda: death_sentence(sim, fcu),
                )
    except LaunchError as exc:
        print(f"mars-sitl: {exc}", file=sys.stderr)
        return EXIT_LAUNCH_FAILED
    except GcsError as exc:
        print(f"mars-sitl: {exc}", file=sys.stderr)
        return EXIT_MISSION_FAILED
    report = fly_report(
        controller=args.controller,
        seed=args.seed,
        gusts=args.gusts,
        rate_hz=args.rate,
        log_path=plan.log_path,
        outcome=outcome,
        wall_time_s=time.perf_counter() - wall0,
        sim_params=sim_param_values(args),
        nav=args.nav,
    )
    print(format_fly_report(report))
    if args.report is not None:
        write_report(args.report, report)
    if not outcome.completed:
        return EXIT_MISSION_FAILED
    return EXIT_LOG_UNREADABLE if "log_error" in report else 0


def log_state(path: Path) -> str:
    """One sentence on what a stopped run left in its log."""
    try:
        log = open_log(path)
    except LogError as exc:
        return f"no readable log: {exc}"
    if log.complete:
        return f"the log is complete ({log.message_count} messages): {path}"
    return (
        f"the log has no summary; its {log.message_count} messages in completed chunks"
        f" can be read: {path}"
    )


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == "simulate":
            return run_simulate(args)
        if args.command == "run":
            return run_sitl_command(args)
        if args.command == "fly":
            return run_fly(args)
        if args.command == "sweep":
            return sweep_cli.run_sweep(args)
        if args.command == "bench":
            return bench_cli.run_bench(args)
    except CliError as exc:
        print(f"mars-sitl: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("mars-sitl: interrupted", file=sys.stderr)
        return 130
    return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
