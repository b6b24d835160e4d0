"""The simulator process: wiring of the plant, gusts, sensors and the HIL server.

``python -m sim_bridge`` (started by ``mars-sitl run``) binds UDP 127.0.0.1:4560+i, prints
``ready`` when the FCU can connect, runs the lockstep loop until SIGINT/SIGTERM, and prints its
counters on exit. Bad input or a taken port: one sentence on stderr, exit code 2. An FCU that
died or hung mid-run (its stalls are reported on stderr): one sentence on stderr, exit code 3.

``--param NAME=VALUE`` (repeatable) starts the ``SIM_*`` table with that value, as if it had
been set on the pad before anything else happened: the true plant's model errors, the
navigation error, the sensor noise or a steady wind (``SIM_WIND_*``, with ``--gusts calm``).
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sim_bridge import arg_types
from sim_bridge.common.gc_tuning import settle_after_startup
from sim_bridge.common.geodesy import LocalTangentPlane
from sim_bridge.common.home import HOME_ENV, resolve_home
from sim_bridge.common.params import with_params
from sim_bridge.common.speed_factor import parse_speed
from sim_bridge.common.stop_signal import stop_on_signals
from sim_bridge.environment.gust_profile import (
    CALM_NAMES,
    GustProfile,
    GustProfileError,
    resolve_gust_profile,
    steady_wind_profile,
)
from sim_bridge.hil_server import SIM_COMPONENT_ID, HilServer
from sim_bridge.plant.vehicle import VehicleParams
from sim_bridge.sensors.texture_profile import resolve_texture_profile
from sim_bridge.sim_core import SimCore
from sim_bridge.sim_params import SEED_MAX, SEED_PARAM, WIND_PARAMS, SimParams, start_values
from sim_bridge.wire.ftp_server import FtpServer
from sim_bridge.wire.link import LOOPBACK, PortInUseError, UdpLink, bind_udp
from sim_bridge.wire.param_server import ParameterServer
from sim_bridge.wire.ports import instance_ports

EXIT_BAD_INPUT = 2
EXIT_FCU_LOST = 3


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m sim_bridge", description=__doc__.split("\n")[0])
    p.add_argument("--instance", type=int, default=0)
    p.add_argument("--sysid", type=int, default=None, help="system id (default 1+instance)")
    p.add_argument("--speed", type=parse_speed, default=1.0, help="1, k or max")
    p.add_argument("--rate", type=float, default=400.0, help="step rate in Hz")
    p.add_argument("--gusts", default="calm")
    p.add_argument(
        "--texture",
        default="uniform",
        help="ground texture for the visual odometry: uniform, sand_strip or a JSON file",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--param",
        type=arg_types.sim_param,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="start with this SIM_* parameter value (repeatable; SIM_SEED is --seed)",
    )
    p.add_argument(
        "--home",
        default=None,
        metavar="LAT,LON,ALT",
        help=f"home on the Mars sphere (deg, deg, m); default {', '.join(HOME_ENV)}, else Jezero",
    )
    p.add_argument("--bind", default=LOOPBACK, help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=None, help="HIL port (default 4560+instance)")
    p.add_argument("--max-steps", type=int, default=None, help="stop after this many steps")
    p.add_argument(
        "--gust-dir",
        type=Path,
        default=None,
        help="the folder FTP uploads of gust profiles go to (default: a fresh temporary one)",
    )
    p.add_argument(
        "--send-truth",
        action="store_true",
        help="add the ground truth to every HIL step for the FCU's log",
    )
    p.add_argument(
        "--truth-csv", type=Path, default=None, help="write the ground truth of every step here"
    )
    return p


def start_settings(args: argparse.Namespace) -> tuple[SimParams, GustProfile]:
    """The ``SIM_*`` table and the gust profile the simulator starts with.

    ``SIM_SEED`` is ``--seed``; each ``--param`` is set as if on the pad before anything else
    happened, so a ``SIM_WIND_*`` (allowed with ``--gusts calm`` only) starts the steady wind
    it describes. ValueError or GustProfileError, one sentence, for what cannot start.
    """
    start = start_values(args.param, calm_start=args.gusts.strip().lower() in CALM_NAMES)
    sim_params = with_params(SimParams(), {SEED_PARAM: args.seed, **start})
    profile = resolve_gust_profile(args.gusts)
    if any(name in start for name in WIND_PARAMS):
        w = sim_params
        profile = steady_wind_profile(w.wind_speed_mps, w.wind_from_deg, w.wind_turbulence_mps)
    return sim_params, profile


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    stop_requested = stop_on_signals()
    try:
        if not (math.isfinite(args.rate) and 10.0 <= args.rate <= 2000.0):
            raise ValueError(f"rate must be between 10 and 2000 Hz, got {args.rate:g}")
        if args.seed < 0:
            raise ValueError(f"the seed must be >= 0, got {args.seed}")
        if args.seed > SEED_MAX:
            raise ValueError(f"the seed must be at most {SEED_MAX} (SIM_SEED), got {args.seed}")
        sim_params, profile = start_settings(args)
        home = resolve_home(args.home, os.environ)
        port = args.port if args.port is not None else instance_ports(args.instance).sim
        sock = bind_udp(args.bind, port, "simulator HIL")
        texture = resolve_texture_profile(args.texture)
    except (GustProfileError, PortInUseError, ValueError) as exc:
        print(f"sim_bridge: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    system_id = args.sysid if args.sysid is not None else 1 + args.instance
    ltp = LocalTangentPlane(home)
    core = SimCore(
        VehicleParams(),
        sim_params,
        profile,
        args.rate,
        np.random.default_rng(args.seed),
        texture=texture,
    )
    params = ParameterServer([sim_params], guard=core.param_refusal)  # SIM_SEED: not in flight
    link = UdpLink(
        "hil", sock, remote=None, source_system=system_id, source_component=SIM_COMPONENT_ID
    )
    server = HilServer(core, link, params, ltp, speed=args.speed, system_id=system_id)
    if args.truth_csv is not None:
        server.truth_rows = []
    server.send_truth = args.send_truth
    own_gust_dir = args.gust_dir is None  # a temporary folder is removed at exit
    gust_dir = args.gust_dir or Path(tempfile.mkdtemp(prefix="mars-sitl-gusts-"))
    try:
        gust_dir.mkdir(parents=True, exist_ok=True)
        (gust_dir / "active.json").write_text(profile.to_json())
        server.ftp = FtpServer(gust_dir, on_written=server.gust_file_written)
    except OSError as exc:
        print(f"sim_bridge: cannot use the gust folder {gust_dir}: {exc.strerror}", file=sys.stderr)
        link.close()
        return EXIT_BAD_INPUT
    print(f"sim_bridge: HIL on udp {args.bind}:{link.local_port}", flush=True)
    settle_after_startup()
    print("ready", flush=True)
    counters = server.run(stop_requested, max_steps=args.max_steps)
    print(
        f"sim_bridge: {counters.steps} steps ({core.step * core.dt_s:.2f} s simulated),"
        f" {counters.stalls} stalls, {counters.stale_answers} stale answers,"
        f" {server.real_time_factor():.3f}x real time",
        flush=True,
    )
    print(server.costs.line("sim_bridge", counters.steps), flush=True)
    print(f"sim_bridge: waiting: {server.waiter.summary()}", flush=True)
    flight = server.flight_real_time_factor()
    if flight is not None:
        print(
            f"sim_bridge: in flight {flight[0]:.2f} s simulated at {flight[1]:.3f}x real time",
            flush=True,
        )
    link.close()
    if own_gust_dir:
        shutil.rmtree(gust_dir, ignore_errors=True)
    if server.truth_rows is not None:
        try:
            write_truth_csv(args.truth_csv, server.truth_rows)
        except OSError as exc:
            print(f"sim_bridge: cannot write {args.truth_csv}: {exc.strerror}", file=sys.stderr)
            return EXIT_BAD_INPUT
    if server.fcu_lost is not None:
        print(f"sim_bridge: stopped: {server.fcu_lost}", file=sys.stderr, flush=True)
        return EXIT_FCU_LOST
    return 0


TRUTH_COLUMNS = (
    "step,time_usec,flight_time_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps,"
    "roll_rad,pitch_rad,yaw_rad,roll_rate_rad_s,pitch_rate_rad_s,yaw_rate_rad_s"
)


def write_truth_csv(path: Path, rows: list[tuple[float, ...]]) -> None:
    """Ground truth (ENU/FLU) with full float precision (repr), one row per step."""
    with path.open("w", encoding="ascii") as out:
        out.write(TRUTH_COLUMNS + "\n")
        for row in rows:
            out.write(",".join(map(repr, row)) + "\n")
