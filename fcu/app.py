"""The FCU process: builds the links and the node, runs until SIGINT/SIGTERM.

``python -m fcu`` (started by ``mars-sitl run``): binds the GCS link (18570+i, sends to
``--gcs-port``), the API link (14580+i, sends to ``--api-port``) and an ephemeral port for the
HIL link to the simulator at 4560+i; prints the ports and ``ready``. ``--signing-key FILE``:
the ground links sign and require MAVLink 2 signatures (the path is passed, never the key,
because command lines are visible to every user in ``ps``). Bad input or a taken port:
one sentence on stderr, exit code 2.
"""

from __future__ import annotations

import argparse
import hashlib
import logging
import math
import os
import socket
import sys
from collections.abc import Sequence
from pathlib import Path

from fcu.control.controllers import CONTROLLERS
from fcu.estimation.onboard import NAV_SOURCES
from fcu.fcu_node import AUTOPILOT_COMPONENT_ID, FcuLinks, FcuNode
from fcu.fcu_params import FcuParams, controller_type
from fcu.telemetry.flight_log import FlightLog
from logs.guarded_recorder import GuardedRecorder
from logs.recorder import Recorder
from logs.run_metadata import run_metadata
from sim_bridge.common.gc_tuning import settle_after_startup
from sim_bridge.common.geodesy import LocalTangentPlane
from sim_bridge.common.home import HOME_ENV, home_text, resolve_home
from sim_bridge.common.params import with_params
from sim_bridge.common.stop_signal import stop_on_signals
from sim_bridge.environment.gust_profile import GustProfileError, resolve_gust_profile
from sim_bridge.wire.link import LOOPBACK, PortInUseError, UdpLink, bind_udp
from sim_bridge.wire.param_server import MAV_PARAM_TYPE_INT32, decode_bytewise
from sim_bridge.wire.ports import instance_ports
from sim_bridge.wire.signing import SigningKeyError, load_key_file

EXIT_BAD_INPUT = 2
# MAVLink 2 signing link ids (§4.4: PX4 uses the link's instance); the HIL link is unsigned.
GCS_LINK_ID = 1
API_LINK_ID = 2


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m fcu", description=__doc__.split("\n")[0])
    p.add_argument("--instance", type=int, default=0)
    p.add_argument("--sysid", type=int, default=None, help="system id (default 1+instance)")
    p.add_argument("--rate", type=float, default=400.0, help="control rate in Hz (= sim rate)")
    p.add_argument("--controller", choices=CONTROLLERS, default="feso")
    p.add_argument(
        "--nav",
        choices=NAV_SOURCES,
        default="ekf",
        help="fly on the onboard estimator (ekf, default) or on the simulator's solution (ideal)",
    )
    p.add_argument("--gcs-port", type=int, default=None, help="default 14550")
    p.add_argument("--api-port", type=int, default=None, help="default 14540+instance")
    p.add_argument("--sim-port", type=int, default=None, help="default 4560+instance")
    p.add_argument(
        "--home",
        default=None,
        metavar="LAT,LON,ALT",
        help=f"home on the Mars sphere (deg, deg, m); default {', '.join(HOME_ENV)}, else Jezero",
    )
    p.add_argument("--bind", default=LOOPBACK, help="address to bind (default 127.0.0.1)")
    p.add_argument("--gcs-bind-port", type=int, default=None, help="default 18570+instance")
    p.add_argument("--api-bind-port", type=int, default=None, help="default 14580+instance")
    p.add_argument("--log", type=Path, default=None, help="write the onboard MCAP log here")
    p.add_argument("--seed", type=int, default=0, help="the run's seed (log metadata)")
    p.add_argument("--gusts", default="calm", help="the run's gust profile (log attachment)")
    p.add_argument("--speed", default="1", help="the run's speed (log metadata)")
    p.add_argument(
        "--sim-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a SIM_* value the simulator was started with (log metadata; repeatable)",
    )
    p.add_argument(
        "--signing-key",
        type=Path,
        default=None,
        help="file with the MAVLink 2 signing key (32 raw bytes or 64 hex digits)",
    )
    return p


def _check_port(value: int, what: str) -> int:
    if not 1 <= value <= 65535:
        raise ValueError(f"{what} {value} is not a UDP port (1..65535)")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    stop_requested = stop_on_signals()
    i = args.instance
    system_id = args.sysid if args.sysid is not None else 1 + i
    sockets = []
    try:
        if not 0 <= i <= 99:
            raise ValueError(f"instance {i} is outside 0..99")
        if not 1 <= system_id <= 255:
            raise ValueError(f"system id {system_id} is outside 1..255")
        if not (math.isfinite(args.rate) and 10.0 <= args.rate <= 2000.0):
            raise ValueError(f"rate must be between 10 and 2000 Hz, got {args.rate:g}")
        home = resolve_home(args.home, os.environ)
        signing_key = None
        if args.signing_key is not None:
            signing_key = load_key_file(
                args.signing_key, warn=lambda text: print(f"fcu: {text}", file=sys.stderr)
            )
        defaults = instance_ports(i)

        def chosen(value: int | None, default: int, flag: str) -> int:
            return _check_port(default if value is None else value, flag)

        gcs_remote = chosen(args.gcs_port, defaults.gcs_remote, "--gcs-port")
        api_remote = chosen(args.api_port, defaults.api_remote, "--api-port")
        sim_port = chosen(args.sim_port, defaults.sim, "--sim-port")
        gcs_bind = chosen(args.gcs_bind_port, defaults.gcs_bind, "--gcs-bind-port")
        api_bind = chosen(args.api_bind_port, defaults.api_bind, "--api-bind-port")
        gcs_sock = bind_udp(args.bind, gcs_bind, "FCU GCS link")
        sockets.append(gcs_sock)
        api_sock = bind_udp(args.bind, api_bind, "FCU API link")
        sockets.append(api_sock)
        hil_sock = bind_udp(args.bind, 0, "FCU HIL link")
        sockets.append(hil_sock)
    except (PortInUseError, ValueError, SigningKeyError) as exc:
        for sock in sockets:
            sock.close()
        print(f"fcu: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    sim_host = LOOPBACK if args.bind in ("0.0.0.0", "") else args.bind

    def link(name: str, sock: socket.socket, remote: tuple[str, int], link_id: int) -> UdpLink:
        return UdpLink(
            name,
            sock,
            remote=remote,
            source_system=system_id,
            source_component=AUTOPILOT_COMPONENT_ID,
            link_id=link_id,
        )

    links = FcuLinks(
        hil=link("hil", hil_sock, (sim_host, sim_port), 0),
        gcs=link("gcs", gcs_sock, (LOOPBACK, gcs_remote), GCS_LINK_ID),
        api=link("api", api_sock, (LOOPBACK, api_remote), API_LINK_ID),
    )
    fcu_params = with_params(FcuParams(), {"CTRL_TYPE": controller_type(args.controller)})
    flight_log = None
    if args.log is not None:
        try:
            flight_log = open_flight_log(
                args, system_id, links, home_text(home), signed=signing_key is not None
            )
        except (OSError, GustProfileError) as exc:
            for each in links.all():
                each.close()
            print(f"fcu: cannot write the log {args.log}: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
    node = FcuNode(
        links,
        system_id=system_id,
        rate_hz=args.rate,
        fcu_params=fcu_params,
        ltp=LocalTangentPlane(home),
        flight_log=flight_log,
        signing_key=signing_key,
        nav_source=args.nav,
    )
    del signing_key  # the links hold it; nothing else may
    if flight_log is not None:
        flight_log.attach("parameters.params", parameter_file(node, system_id), "text/plain")
        root = logging.getLogger()
        root.setLevel(logging.INFO)
        root.addHandler(flight_log.python_log_handler())
        logging.getLogger("fcu").info("flight log %s opened", args.log)
    print(
        f"fcu: system {system_id}, home {home_text(home)};"
        f" GCS link udp {args.bind}:{links.gcs.local_port} -> {gcs_remote};"
        f" API link udp {args.bind}:{links.api.local_port} -> {api_remote};"
        f" simulator udp {sim_host}:{sim_port}",
        flush=True,
    )
    settle_after_startup()
    print("ready", flush=True)
    counters = node.run(stop_requested)
    print(
        f"fcu: {counters.steps} control steps, {counters.stalls} stalls,"
        f" {counters.commands} commands, {counters.forwarded} forwarded",
        flush=True,
    )
    print(node.costs.line("fcu", counters.steps), flush=True)
    print(f"fcu: waiting: {node.waiter.summary()}", flush=True)
    signing = node.signing.summary()
    if signing["signing"] == "on" or counters.signing_changes:
        rejected = sum(link.counters.signing.rejected for link in links.ground())
        print(
            f"fcu: signing {signing['signing']}, {rejected} unsigned or badly signed frames"
            f" rejected, {counters.signing_changes} key changes",
            flush=True,
        )
    for each in links.all():
        each.close()
    if flight_log is not None:
        flight_log.attach("parameters-final.params", parameter_file(node, system_id), "text/plain")
        flight_log.metadata("signing", signing)
        flight_log.close()
        print(f"fcu: log {args.log}", flush=True)
    return 0


def open_flight_log(
    args: argparse.Namespace,
    system_id: int,
    links: FcuLinks,
    home: str,
    *,
    signed: bool = False,
) -> FlightLog:
    """The run's MCAP file with its metadata and the gust profile attached."""
    profile = resolve_gust_profile(args.gusts)
    config = {
        "recorded_by": "fcu",
        "system_id": str(system_id),
        "controller": args.controller,
        "nav": args.nav,
        "rate_hz": f"{args.rate:g}",
        "dt_s": repr(1.0 / args.rate),
        "seed": str(args.seed),
        "speed": args.speed,
        "gusts": args.gusts,
        "gust_profile_sha256": hashlib.sha256(profile.to_json().encode()).hexdigest(),
        "home": home,  # LAT,LON,ALT on the Mars sphere: the local frame's origin
    }
    if args.sim_param:  # the true plant, navigation error ... the simulator started with
        config["sim_params"] = " ".join(args.sim_param)
    if signed:
        config["signing"] = "on"  # never the key nor its file's name
    recorder = Recorder(args.log, metadata=run_metadata(config))
    udp = {
        name: f"{link.sock.getsockname()[0]}:{link.local_port}"
        + (f"->{link.remote[0]}:{link.remote[1]}" if link.remote else "")
        for name, link in (("gcs", links.gcs), ("api", links.api), ("hil", links.hil))
    }
    # a failing write (a full disk) stops the log, not the flight (logs/guarded_recorder.py)
    flight_log = FlightLog(GuardedRecorder(recorder), udp_ports=udp)
    flight_log.attach("gust_profile.json", profile.to_json().encode(), "application/json")
    return flight_log


def parameter_file(node: FcuNode, system_id: int) -> bytes:
    """The parameter set as a QGroundControl ``.params`` file (§2.7)."""
    lines = ["# Onboard parameters for vehicle " + str(system_id), "# sysid compid name value type"]
    for value in node.params.list_all():
        decoded = decode_bytewise(value.wire_value, value.param_type)
        shown = f"{int(decoded)}" if value.param_type == MAV_PARAM_TYPE_INT32 else repr(decoded)
        lines.append(f"{system_id}\t1\t{value.name}\t{shown}\t{value.param_type}")
    return ("\n".join(lines) + "\n").encode()
