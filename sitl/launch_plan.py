"""What ``mars-sitl run`` and ``fly`` start: their shared options and the launch plan.

The options of a SITL run (timing, controller, gusts, seed, simulator parameters, ports, log),
the log's file name, and the two children's command lines built from them
(:func:`launch_plan`). The command line (``sitl.cli``) and the benchmark (``sitl.bench``) both
start SITL through here.
"""

from __future__ import annotations

import argparse
import os
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from fcu.control.controllers import CONTROLLERS
from fcu.estimation.onboard import NAV_SOURCES
from sim_bridge import arg_types
from sim_bridge.common.geodesy import JEZERO_HOME, GeoPoint
from sim_bridge.common.home import HOME_ENV, home_text, resolve_home
from sim_bridge.common.speed_factor import parse_speed
from sim_bridge.environment.gust_profile import CALM_NAMES
from sim_bridge.sensors.texture_profile import (
    BUNDLED_TEXTURE_PROFILES,
    UNIFORM_NAMES,
    TextureProfileError,
    resolve_texture_profile,
)
from sim_bridge.sim_params import start_values
from sim_bridge.wire.ports import VehiclePorts, instance_ports


class CliError(Exception):
    """A user error: printed as one sentence, exit code 2."""


def add_sitl_arguments(
    parser: argparse.ArgumentParser, *, speed_default: float | None, gusts_default: str
) -> None:
    """The options ``run`` and ``fly`` share: timing, controller, gusts, seed and ports."""
    shown = "max" if speed_default is None else f"{speed_default:g}"
    parser.add_argument(
        "--speed", type=parse_speed, default=speed_default, help=f"1, k or max (default {shown})"
    )
    parser.add_argument(
        "--rate", type=arg_types.positive_float, default=400.0, help="step rate in Hz"
    )
    parser.add_argument(
        "--instance", type=arg_types.instance, default=0, help="shifts every port by i"
    )
    parser.add_argument("--controller", choices=CONTROLLERS, default="feso")
    parser.add_argument(
        "--nav",
        choices=NAV_SOURCES,
        default="ekf",
        help="what the controller flies on: the FCU's estimator on the simulated sensors"
        " (ekf, default) or the simulator's navigation solution (ideal: truth plus its error"
        " model, for controller studies)",
    )
    parser.add_argument(
        "--gusts",
        default=gusts_default,
        help=f"gust profile: file, bundled name or calm (default {gusts_default})",
    )
    parser.add_argument(
        "--texture",
        default="uniform",
        help="ground texture under the visual odometry's camera: uniform (good everywhere,"
        f" the default), a bundled profile ({', '.join(BUNDLED_TEXTURE_PROFILES)}) or a JSON"
        " file of featureless regions, where the odometry gives no fix",
    )
    parser.add_argument("--seed", type=arg_types.seed, default=0)
    parser.add_argument(
        "--home",
        default=None,
        metavar="LAT,LON,ALT",
        help="home on the Mars sphere: latitude and longitude (deg) and altitude above the"
        f" sphere (m), e.g. PX4 SITL's 47.397742,8.545594,488; default {', '.join(HOME_ENV)}"
        f" when set (as PX4 SITL reads them), else Jezero crater"
        f" ({JEZERO_HOME.lat_deg:g},{JEZERO_HOME.lon_deg:g},{JEZERO_HOME.alt_m:g})",
    )
    parser.add_argument(
        "--sim-param",
        type=arg_types.sim_param,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="start the simulator with this SIM_* parameter (repeatable), e.g. SIM_MASS_SCL=1.05"
        " (the true plant's mass over the nominal one); SIM_SEED is --seed",
    )
    parser.add_argument(
        "--gcs-port", type=arg_types.udp_port, default=None, help="GCS link sends here (14550)"
    )
    parser.add_argument(
        "--api-port", type=arg_types.udp_port, default=None, help="API link sends here"
    )
    parser.add_argument(
        "--sysid", type=arg_types.system_id, default=None, help="system id (default 1+instance)"
    )
    parser.add_argument(
        "--sim-port", type=arg_types.udp_port, default=None, help="HIL port (4560+instance)"
    )
    parser.add_argument(
        "--gcs-bind-port", type=arg_types.udp_port, default=None, help="default 18570+instance"
    )
    parser.add_argument(
        "--api-bind-port", type=arg_types.udp_port, default=None, help="default 14580+instance"
    )
    parser.add_argument(
        "--signing-key",
        type=Path,
        default=None,
        metavar="FILE",
        help="MAVLink 2 signing key (32 raw bytes or 64 hex digits): the ground links sign "
        "and accept only signed frames",
    )


def add_log_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--log-dir", type=Path, default=Path("runs"), help="MCAP logs go here (default runs/)"
    )
    parser.add_argument("--no-log", action="store_true", help="write no log (for benchmarks)")


def new_log_path(log_dir: Path, kind: str, controller: str, seed: int) -> Path:
    """A fresh file name in ``log_dir``: wall-clock start, what flew, the seed, and the id of
    the process that starts the run, so that runs started in the same second (two vehicles,
    parallel tests, campaign workers) never share a name. The writer creates the file
    exclusively, so even a name taken in between is never written over."""
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    base = f"{kind}-{stamp}-{controller}-seed{seed}-p{os.getpid()}"
    for n in range(1, 1000):  # bounded: a thousand runs in one second is not a real case
        path = log_dir / (base + ("" if n == 1 else f"-{n}") + ".mcap")
        if not path.exists():
            return path
    raise CliError(f"too many logs named {base} in {log_dir}")


def sim_param_values(args: argparse.Namespace) -> dict[str, float]:
    """The ``--sim-param`` values by name (each checked against the simulator's table by its
    argparse type); a name given twice, or a steady wind against a ``--gusts`` profile, is a
    :class:`CliError`."""
    calm = args.gusts.strip().lower() in CALM_NAMES
    try:
        return start_values(getattr(args, "sim_param", []), calm_start=calm)
    except ValueError as exc:
        raise CliError(f"--sim-param {exc}") from None


def home_of(args: argparse.Namespace) -> GeoPoint:
    """The run's home: ``--home``, else the ``PX4_HOME_*`` environment, else Jezero; a
    :class:`CliError` naming the bad value otherwise."""
    flag = getattr(args, "home", None)
    try:
        return resolve_home(flag, os.environ)
    except ValueError as exc:
        raise CliError(f"--home: {exc}" if flag is not None else str(exc)) from None


@dataclass(frozen=True, slots=True)
class LaunchPlan:
    """The two child command lines of ``mars-sitl run`` and the banner it prints."""

    ports: VehiclePorts
    sysid: int
    home: GeoPoint
    log_path: Path | None
    sim_args: tuple[str, ...]
    fcu_args: tuple[str, ...]
    banner: str


def launch_plan(args: argparse.Namespace, *, sim_gusts: str | None = None) -> LaunchPlan:
    """Ports from ``--instance`` unless given one by one; the children get them explicitly.

    ``sim_gusts`` starts the simulator with another profile than ``--gusts`` (``fly`` starts it
    calm and uploads ``--gusts`` over MAVLink FTP); the log still names ``--gusts``. The
    ``--sim-param`` values go to the simulator (as exact as typed: ``repr`` of the float) and,
    for the log's metadata, to the FCU.
    """
    sim_params = sim_param_values(args)
    home = home_of(args)
    texture = getattr(args, "texture", "uniform")
    try:
        resolve_texture_profile(texture)  # refused here, before anything starts
    except TextureProfileError as exc:
        raise CliError(f"--texture: {exc}") from None
    if texture not in BUNDLED_TEXTURE_PROFILES and texture.strip().lower() not in UNIFORM_NAMES:
        texture = str(Path(texture).resolve())  # the simulator need not share our folder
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
        f"--gusts={args.gusts if sim_gusts is None else sim_gusts}",
        f"--seed={args.seed}",
        f"--port={ports.sim}",
        f"--texture={texture}",
        f"--home={home_text(home)}",
    ]
    assignments = [f"{name}={value!r}" for name, value in sim_params.items()]
    sim_args += [f"--param={a}" for a in assignments]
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
        f"--nav={args.nav}",
        f"--sim-port={ports.sim}",
        f"--gcs-bind-port={ports.gcs_bind}",
        f"--gcs-port={ports.gcs_remote}",
        f"--api-bind-port={ports.api_bind}",
        f"--api-port={ports.api_remote}",
        f"--home={home_text(home)}",
    ]
    if getattr(args, "signing_key", None) is not None:
        # the path, not the key: command lines are visible to every user in ps
        fcu_args.append(f"--signing-key={args.signing_key.resolve()}")
    if log_path is not None:
        fcu_args += [
            f"--log={log_path}",
            f"--seed={args.seed}",
            f"--gusts={args.gusts}",
            f"--speed={speed}",
        ]
        fcu_args += [f"--sim-param={a}" for a in assignments]
    banner = (
        f"mars-sitl: vehicle {sysid} (instance {i}), {args.controller}, nav {args.nav},"
        f" speed {speed},"
        f" {args.rate:g} Hz\n"
        f"  GCS link  udp 127.0.0.1:{ports.gcs_bind} -> 127.0.0.1:{ports.gcs_remote}\n"
        f"  API link  udp 127.0.0.1:{ports.api_bind} -> 127.0.0.1:{ports.api_remote}\n"
        f"  simulator udp 127.0.0.1:{ports.sim} (HIL lockstep)\n"
        + (f"  sim params {' '.join(assignments)}\n" if assignments else "")
        + (f"  texture   {texture}\n" if texture != "uniform" else "")
        + (f"  home      {home_text(home)}\n" if home != JEZERO_HOME else "")
        + (
            "  signing   on: the GCS and API links sign and require MAVLink 2 signatures\n"
            if getattr(args, "signing_key", None) is not None
            else ""
        )
        + f"  log       {log_path if log_path is not None else 'off (--no-log)'}"
    )
    return LaunchPlan(ports, sysid, home, log_path, tuple(sim_args), tuple(fcu_args), banner)


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``mars-sitl run``."""
    add_sitl_arguments(parser, speed_default=1.0, gusts_default="calm")
    parser.add_argument(
        "--duration",
        type=arg_types.positive_float,
        default=None,
        help="simulated seconds, then stop",
    )
    parser.add_argument(
        "--truth-csv", type=Path, default=None, help="simulator writes the ground truth here"
    )
    add_log_arguments(parser)
